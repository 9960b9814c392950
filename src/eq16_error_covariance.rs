//! Eq. (16): the covariance `Σ_E` of the stacked estimation error.
//!
//! $$ \Sigma\_E(k) = F\_\varepsilon \Sigma\_\varepsilon(k-1) F\_\varepsilon^\top +
//!    G\_\delta^\varepsilon \Sigma\_\Delta G\_\delta^{\varepsilon\top} +
//!    G\_\gamma^\varepsilon \Sigma\_\Gamma G\_\gamma^{\varepsilon\top}, \qquad
//!    \Sigma\_\Gamma = I\_{N\_p} \otimes \Sigma\_\gamma, \quad
//!    \Sigma\_\Delta = I\_{N\_p} \otimes \Sigma\_\delta $$
//!
//! It follows from (8) at `k − 1`,
//! `E(k) = F_ε ε(k−1) + G_δ^ε Δ(k−1) − G_γ^ε Γ(k−1)`, three independent
//! terms.

use nalgebra::DMatrix;

use crate::eq08_error_prediction::ErrorPrediction;
use crate::eq09_block_toeplitz::check_horizon;
use crate::linalg::{check_finite, check_shape, check_symmetric, InputError};

/// The block-structured noise covariances over the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct StackedNoise {
    /// `Σ_Δ = I_{N_p} ⊗ Σ_δ` (`n N_p × n N_p`).
    pub Sigma_Delta: DMatrix<f64>,
    /// `Σ_Γ = I_{N_p} ⊗ Σ_γ` (`p N_p × p N_p`).
    pub Sigma_Gamma: DMatrix<f64>,
    /// `Σ_{Γ,L} = Cov(Γ(k−1), Γ(k))` of (15): `Σ_γ` at block `(l, l−1)`,
    /// `l > 1` (1-indexed), zero elsewhere (`p N_p × p N_p`).
    pub Sigma_Gamma_L: DMatrix<f64>,
}

/// `I_{N_p} ⊗ S`, the block-diagonal repetition of `S`.
#[must_use]
pub fn block_diagonal(S: &DMatrix<f64>, N_p: usize) -> DMatrix<f64> {
    DMatrix::identity(N_p, N_p).kronecker(S)
}

impl StackedNoise {
    /// Builds `Σ_Δ`, `Σ_Γ` and `Σ_{Γ,L}` from `Σ_δ` and `Σ_γ` (definiteness
    /// is certified where those are built).
    ///
    /// # Errors
    /// [`InputError`] if a matrix is not square, not symmetric or not
    /// finite, or `N_p = 0`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq16_error_covariance::StackedNoise;
    /// let s = StackedNoise::new(&DMatrix::identity(1, 1), &DMatrix::from_element(1, 1, 2.0), 3).unwrap();
    /// // Σ_γ sits one block below the diagonal.
    /// assert_eq!(s.Sigma_Gamma_L, DMatrix::from_row_slice(3, 3, &[0., 0., 0., 2., 0., 0., 0., 2., 0.]));
    /// ```
    pub fn new(
        Sigma_delta: &DMatrix<f64>,
        Sigma_gamma: &DMatrix<f64>,
        N_p: usize,
    ) -> Result<Self, InputError> {
        check_horizon(N_p)?;
        for (name, m) in [("Sigma_delta", Sigma_delta), ("Sigma_gamma", Sigma_gamma)] {
            check_finite(name, m)?;
            check_symmetric(name, m)?;
        }
        let p = Sigma_gamma.nrows();
        let mut Sigma_Gamma_L = DMatrix::zeros(p * N_p, p * N_p);
        for l in 1..N_p {
            Sigma_Gamma_L
                .view_mut((l * p, (l - 1) * p), (p, p))
                .copy_from(Sigma_gamma);
        }
        Ok(Self {
            Sigma_Delta: block_diagonal(Sigma_delta, N_p),
            Sigma_Gamma: block_diagonal(Sigma_gamma, N_p),
            Sigma_Gamma_L,
        })
    }
}

/// `Σ_E(k)` of Eq. (16), with its constant noise part precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorCovariance {
    /// `G_δ^ε Σ_Δ G_δ^{εᵀ} + G_γ^ε Σ_Γ G_γ^{εᵀ}`, independent of `k`.
    pub noise_part: DMatrix<f64>,
}

impl ErrorCovariance {
    /// Precomputes the noise part of (16).
    ///
    /// # Errors
    /// [`InputError::Shape`] if `noise` does not match `pred`'s dimensions.
    pub fn new(pred: &ErrorPrediction, noise: &StackedNoise) -> Result<Self, InputError> {
        let (nN, pN) = (pred.G_delta_eps.nrows(), pred.G_gamma_eps.ncols());
        check_shape("Sigma_Delta", &noise.Sigma_Delta, nN, nN)?;
        check_shape("Sigma_Gamma", &noise.Sigma_Gamma, pN, pN)?;
        let G_d = &pred.G_delta_eps;
        let G_g = &pred.G_gamma_eps;
        let noise_part =
            G_d * &noise.Sigma_Delta * G_d.transpose() + G_g * &noise.Sigma_Gamma * G_g.transpose();
        Ok(Self {
            noise_part: crate::linalg::symmetrize(&noise_part),
        })
    }

    /// Computes `Σ_E(k)` of Eq. (16) from `Σ_ε(k−1)`.
    ///
    /// # Errors
    /// [`InputError`] if `Sigma_eps_prev` is not `n × n`, symmetric and finite.
    pub fn sigma_E(
        &self,
        pred: &ErrorPrediction,
        Sigma_eps_prev: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, InputError> {
        let n = pred.n();
        check_shape("Sigma_eps", Sigma_eps_prev, n, n)?;
        check_finite("Sigma_eps", Sigma_eps_prev)?;
        check_symmetric("Sigma_eps", Sigma_eps_prev)?;
        let F = &pred.F_eps;
        let mut S = F * Sigma_eps_prev * F.transpose() + &self.noise_part;
        // Exact symmetry for the Cholesky factorisation downstream.
        S = crate::linalg::symmetrize(&S);
        Ok(S)
    }
}
