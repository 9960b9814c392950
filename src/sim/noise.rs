//! §4.1, §4.4: the additive process-noise sample on the position subsystem
//! and the noisy position measurement of one agent.
//!
//! $$ [x, v\_x, y, v\_y]^\top\_{k+1} \mathrel{+}= \delta\_k, \quad
//!    \delta\_k \sim \mathcal N(\mu\_\delta, \Sigma\_\delta), \qquad
//!    y\_k = [x\_k, y\_k]^\top + \gamma\_k, \quad \gamma\_k \sim \mathcal N(0, \Sigma\_\gamma). $$
//!
//! `Σ_δ`, `μ_δ` are those of one inner step `T_s^in`, computed by the caller
//! from `Σ_d`, `μ_d` (`docs/errata.md#c4`, `docs/errata.md#c5`). A sample is
//! `μ + S z`, `S Sᵀ = Σ`, `z` independent standard normals (rand_distr
//! `StandardNormal`) from the caller's generator (a seeded one gives a
//! reproducible run). They are drawn even when `Σ = 0`, so runs differing only
//! in noise level share the random stream.

use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector2, Vector4};
use rand::Rng;
use rand_distr::StandardNormal;

use super::SimError;
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_vec_len, cholesky_certificate,
};

/// `N(μ, S Sᵀ)` in `ℝ^N`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gaussian<const N: usize> {
    mean: SVector<f64, N>,
    factor: SMatrix<f64, N, N>,
}

impl<const N: usize> Gaussian<N> {
    fn mean_from(name: &str, mean: &DVector<f64>) -> Result<SVector<f64, N>, SimError> {
        check_vec_len(name, mean, N)?;
        check_finite_vec(name, mean)?;
        Ok(SVector::from_iterator(mean.iter().copied()))
    }

    fn factor_from(name: &str, factor: &DMatrix<f64>) -> Result<SMatrix<f64, N, N>, SimError> {
        check_shape(name, factor, N, N)?;
        check_finite(name, factor)?;
        Ok(SMatrix::from_iterator(factor.iter().copied()))
    }

    fn factor_of_covariance(
        name: &str,
        covariance: &DMatrix<f64>,
    ) -> Result<SMatrix<f64, N, N>, SimError> {
        check_shape(name, covariance, N, N)?;
        let cert = cholesky_certificate(name, covariance)?;
        Ok(SMatrix::from_iterator(cert.cholesky_factor.iter().copied()))
    }

    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> SVector<f64, N> {
        let z = SVector::<f64, N>::from_fn(|_, _| rng.sample(StandardNormal));
        self.mean + self.factor * z
    }
}

/// The process-noise sample `δ ~ N(μ_δ, Σ_δ)` added to `[x, v_x, y, v_y]`
/// after each inner step.
///
/// # Example
/// ```
/// use ccmpc::sim::ProcessNoise;
/// use nalgebra::{DMatrix, DVector};
/// use rand::SeedableRng;
/// let mu = DVector::from_vec(vec![0.0, 2e-3, 0.0, 2e-3]);
/// let sigma = DMatrix::from_diagonal(&DVector::from_vec(vec![1e-6, 2.5e-5, 1e-6, 2.5e-5]));
/// let noise = ProcessNoise::from_covariance(&mu, &sigma).unwrap();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
/// let d = noise.sample(&mut rng);
/// assert!((d[1] - 2e-3).abs() < 10.0 * 5e-3); // within ten standard deviations
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    inner: Gaussian<4>,
}

impl ProcessNoise {
    /// From the mean `μ_δ` (length 4) and a positive definite covariance
    /// `Σ_δ` (4×4), factored by Cholesky.
    ///
    /// # Errors
    /// [`SimError::Input`]: wrong length or shape, a non-finite entry, or
    /// `Σ_δ` not symmetric positive definite ([`cholesky_certificate`]; give a
    /// singular one through [`ProcessNoise::from_factor`]).
    pub fn from_covariance(
        mu_delta: &DVector<f64>,
        Sigma_delta: &DMatrix<f64>,
    ) -> Result<Self, SimError> {
        Ok(Self {
            inner: Gaussian {
                mean: Gaussian::mean_from("mu_delta", mu_delta)?,
                factor: Gaussian::factor_of_covariance("Sigma_delta", Sigma_delta)?,
            },
        })
    }

    /// From the mean `μ_δ` and any square factor `S` with `Σ_δ = S Sᵀ` (a
    /// Cholesky factor, a symmetric square root, or zero).
    ///
    /// # Errors
    /// [`SimError::Input`]: wrong length or shape, or a non-finite entry.
    pub fn from_factor(mu_delta: &DVector<f64>, S_delta: &DMatrix<f64>) -> Result<Self, SimError> {
        Ok(Self {
            inner: Gaussian {
                mean: Gaussian::mean_from("mu_delta", mu_delta)?,
                factor: Gaussian::factor_from("S_delta", S_delta)?,
            },
        })
    }

    /// No process noise: `μ_δ = 0`, `Σ_δ = 0`.
    #[must_use]
    pub fn none() -> Self {
        Self {
            inner: Gaussian {
                mean: Vector4::zeros(),
                factor: SMatrix::zeros(),
            },
        }
    }

    /// The same covariance with another mean (e.g. the §4.4 gust switching on).
    ///
    /// # Errors
    /// [`SimError::Input`]: wrong length or a non-finite entry.
    pub fn with_mean(&self, mu_delta: &DVector<f64>) -> Result<Self, SimError> {
        Ok(Self {
            inner: Gaussian {
                mean: Gaussian::mean_from("mu_delta", mu_delta)?,
                factor: self.inner.factor,
            },
        })
    }

    /// One sample `δ = μ_δ + S z`, `z ~ N(0, I₄)`, in the order
    /// `[x, v_x, y, v_y]`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vector4<f64> {
        self.inner.sample(rng)
    }

    /// The mean `μ_δ`.
    #[must_use]
    pub fn mean(&self) -> Vector4<f64> {
        self.inner.mean
    }

    /// The covariance `Σ_δ = S Sᵀ`.
    #[must_use]
    pub fn covariance(&self) -> SMatrix<f64, 4, 4> {
        self.inner.factor * self.inner.factor.transpose()
    }
}

/// The measurement noise `γ ~ N(0, Σ_γ)` on the position `[x, y]`.
///
/// # Example
/// ```
/// use ccmpc::sim::MeasurementNoise;
/// use nalgebra::DMatrix;
/// let noise = MeasurementNoise::from_covariance(&(DMatrix::identity(2, 2) * 0.0011)).unwrap();
/// assert!((noise.covariance()[(1, 1)] - 0.0011).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementNoise {
    inner: Gaussian<2>,
}

impl MeasurementNoise {
    /// From a positive definite covariance `Σ_γ` (2×2).
    ///
    /// # Errors
    /// [`SimError::Input`]: wrong shape, a non-finite entry, or `Σ_γ` not
    /// symmetric positive definite.
    pub fn from_covariance(Sigma_gamma: &DMatrix<f64>) -> Result<Self, SimError> {
        Ok(Self {
            inner: Gaussian {
                mean: Vector2::zeros(),
                factor: Gaussian::factor_of_covariance("Sigma_gamma", Sigma_gamma)?,
            },
        })
    }

    /// From any square factor `S` with `Σ_γ = S Sᵀ`.
    ///
    /// # Errors
    /// [`SimError::Input`]: wrong shape or a non-finite entry.
    pub fn from_factor(S_gamma: &DMatrix<f64>) -> Result<Self, SimError> {
        Ok(Self {
            inner: Gaussian {
                mean: Vector2::zeros(),
                factor: Gaussian::factor_from("S_gamma", S_gamma)?,
            },
        })
    }

    /// No measurement noise.
    #[must_use]
    pub fn none() -> Self {
        Self {
            inner: Gaussian {
                mean: Vector2::zeros(),
                factor: SMatrix::zeros(),
            },
        }
    }

    /// One sample `γ = S z`, `z ~ N(0, I₂)`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vector2<f64> {
        self.inner.sample(rng)
    }

    /// The covariance `Σ_γ = S Sᵀ`.
    #[must_use]
    pub fn covariance(&self) -> SMatrix<f64, 2, 2> {
        self.inner.factor * self.inner.factor.transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn covariance_round_trips_through_the_cholesky_factor() {
        let sigma = DMatrix::from_row_slice(
            4,
            4,
            &[
                4.0, 1.0, 0.0, 0.5, 1.0, 3.0, 0.2, 0.0, 0.0, 0.2, 2.0, 0.1, 0.5, 0.0, 0.1, 1.0,
            ],
        );
        let n = ProcessNoise::from_covariance(&DVector::zeros(4), &sigma).unwrap();
        let back = DMatrix::from_iterator(4, 4, n.covariance().iter().copied());
        assert_relative_eq!(back, sigma, epsilon = 1e-14);
    }

    #[test]
    fn bad_inputs_are_named_errors() {
        let e = ProcessNoise::from_covariance(&DVector::zeros(3), &DMatrix::identity(4, 4))
            .unwrap_err();
        assert_eq!(e.to_string(), "mu_delta is 3×1, expected 4×1");
        let mut s = DMatrix::identity(4, 4);
        s[(3, 3)] = -1.0;
        let e = ProcessNoise::from_covariance(&DVector::zeros(4), &s).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("Sigma_delta is not positive definite"),
            "{e}"
        );
        let e = MeasurementNoise::from_factor(&DMatrix::identity(3, 3)).unwrap_err();
        assert_eq!(e.to_string(), "S_gamma is 3×3, expected 2×2");
        let mut mu = DVector::zeros(4);
        mu[2] = f64::NAN;
        let e = ProcessNoise::none().with_mean(&mu).unwrap_err();
        assert_eq!(e.to_string(), "mu_delta[2,0] = NaN is not finite");
    }

    #[test]
    fn zero_noise_returns_the_mean_and_still_consumes_the_stream() {
        let mu = DVector::from_vec(vec![1.0, 2.0, 3.0, 4.0]);
        let n = ProcessNoise::none().with_mean(&mu).unwrap();
        let mut a = ChaCha8Rng::seed_from_u64(1);
        let mut b = ChaCha8Rng::seed_from_u64(1);
        assert_relative_eq!(n.sample(&mut a), Vector4::new(1.0, 2.0, 3.0, 4.0));
        let _: [f64; 4] = std::array::from_fn(|_| b.sample(StandardNormal));
        // both generators are now at the same point of the stream
        let (x, y): (f64, f64) = (a.sample(StandardNormal), b.sample(StandardNormal));
        assert_relative_eq!(x, y);
    }
}
