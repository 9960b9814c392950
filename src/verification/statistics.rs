//! Seeded Gaussian draws, binomial counts, the Kolmogorov–Smirnov test.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use statrs::function::beta::checked_beta_reg;

use crate::linalg::{
    check_finite_vec, check_shape, check_vec_len, cholesky_certificate, InputError,
};

use super::{check_open_unit, VerificationError};

/// The Gaussian law `N(μ, Σ)`, `Σ = L Lᵀ` certified: seeded draws and the
/// statistic (13).
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    mean: DVector<f64>,
    factor: DMatrix<f64>,
}

impl Gaussian {
    /// Builds `N(mean, Sigma)`, `Σ` certified positive definite by
    /// [`cholesky_certificate`].
    ///
    /// # Errors
    /// [`VerificationError::Input`], naming `mean` or `Sigma`: `mean` not
    /// finite, or `Sigma` not `d × d` (`d = mean.len()`), symmetric or
    /// certified positive definite.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use rand::SeedableRng;
    /// use ccmpc::verification::Gaussian;
    /// let law = Gaussian::new(DVector::zeros(3), &DMatrix::identity(3, 3)).unwrap();
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    /// let x = law.sample(&mut rng);
    /// // With Σ = I the statistic (13) is the squared norm.
    /// assert!((law.statistic_13(&x).unwrap() - x.norm_squared()).abs() < 1e-12);
    /// assert!(Gaussian::new(DVector::zeros(2), &DMatrix::zeros(2, 2)).is_err());
    /// ```
    pub fn new(mean: DVector<f64>, Sigma: &DMatrix<f64>) -> Result<Self, VerificationError> {
        let d = mean.len();
        check_finite_vec("mean", &mean)?;
        check_shape("Sigma", Sigma, d, d)?;
        let cert = cholesky_certificate("Sigma", Sigma)?;
        Ok(Self {
            mean,
            factor: cert.cholesky_factor,
        })
    }

    /// Dimension `d`.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The mean `μ`.
    #[must_use]
    pub fn mean(&self) -> &DVector<f64> {
        &self.mean
    }

    /// The lower Cholesky factor `L` of `Σ`.
    #[must_use]
    pub fn factor(&self) -> &DMatrix<f64> {
        &self.factor
    }

    /// One draw `μ + L z`, `z` independent standard normals from `rng` (seed
    /// a `rand_chacha::ChaCha8Rng` to reproduce).
    pub fn sample(&self, rng: &mut impl Rng) -> DVector<f64> {
        let z = DVector::from_fn(self.mean.len(), |_, _| rng.sample::<f64, _>(StandardNormal));
        &self.mean + &self.factor * z
    }

    /// The statistic (13), `Y = (Ξ − μ)ᵀ Σ⁻¹ (Ξ − μ) = ‖L⁻¹ (Ξ − μ)‖²`.
    ///
    /// # Errors
    /// [`VerificationError::Input`] if `Xi` has the wrong length or a
    /// non-finite entry.
    pub fn statistic_13(&self, Xi: &DVector<f64>) -> Result<f64, VerificationError> {
        check_vec_len("Xi", Xi, self.dim())?;
        check_finite_vec("Xi", Xi)?;
        let w = self
            .factor
            .solve_lower_triangular(&(Xi - &self.mean))
            .ok_or_else(|| InputError::NotPositiveDefinite {
                name: "Sigma".to_owned(),
                min_eigenvalue: 0.0,
                margin: 0.0,
            })?;
        Ok(w.norm_squared())
    }
}

/// Hits out of independent trials, and what they say about the hit
/// probability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BinomialCount {
    /// Trials in which the event held.
    pub hits: u64,
    /// Trials.
    pub trials: u64,
}

impl BinomialCount {
    /// A count of `hits` out of `trials`.
    ///
    /// # Errors
    /// [`VerificationError::BadCount`] if `hits > trials`.
    pub fn new(hits: u64, trials: u64) -> Result<Self, VerificationError> {
        if hits > trials {
            return Err(VerificationError::BadCount { hits, trials });
        }
        Ok(Self { hits, trials })
    }

    /// Adds one trial.
    pub fn record(&mut self, hit: bool) {
        self.trials += 1;
        self.hits += u64::from(hit);
    }

    /// Trials in which the event failed.
    #[must_use]
    pub fn misses(&self) -> u64 {
        self.trials - self.hits
    }

    /// The frequency `hits / trials`, `None` without trials.
    #[must_use]
    pub fn frequency(&self) -> Option<f64> {
        (self.trials > 0).then(|| self.hits as f64 / self.trials as f64)
    }

    fn check(&self) -> Result<(), VerificationError> {
        if self.trials == 0 {
            return Err(VerificationError::NoSamples {
                what: "a binomial test".to_owned(),
            });
        }
        if self.hits > self.trials {
            return Err(VerificationError::BadCount {
                hits: self.hits,
                trials: self.trials,
            });
        }
        Ok(())
    }

    /// The p-value of `f` misses in `N` trials against "hit probability
    /// `≥ P`": the probability of `≥ f` misses at miss probability `1 − P`,
    ///
    /// $$ \mathbb P\big(\mathrm{Bin}(N, 1 - P) \ge f\big) = I_{1-P}(f, N - f + 1), $$
    ///
    /// (`I` the regularised incomplete beta function; 1 for `f = 0`). More
    /// misses are less likely at a larger hit probability, so this is the
    /// largest over the hypothesis: rejecting below `a` raises a false alarm
    /// with probability at most `a` whatever the true coverage `≥ P`.
    ///
    /// # Errors
    /// [`VerificationError`] if `P ∉ (0, 1)` or the count is empty.
    ///
    /// # Example
    /// ```
    /// use ccmpc::verification::BinomialCount;
    /// // 3 misses in 1000 trials against P = 0.999: P(Bin(1000, 0.001) ≥ 3)
    /// // = 1 − (1 + 1 + ½) e^{−1} ≈ 0.0803 (Poisson limit, by hand).
    /// let c = BinomialCount::new(997, 1000).unwrap();
    /// assert!((c.p_value_at_least(0.999).unwrap() - 0.0802).abs() < 1e-3);
    /// assert!((BinomialCount::new(10, 10).unwrap().p_value_at_least(0.5).unwrap() - 1.0).abs() < 1e-15);
    /// ```
    pub fn p_value_at_least(&self, P: f64) -> Result<f64, VerificationError> {
        check_open_unit("P", P)?;
        self.check()?;
        let f = self.misses();
        if f == 0 {
            return Ok(1.0);
        }
        let n = self.trials;
        beta_reg(f as f64, (n - f + 1) as f64, 1.0 - P)
    }

    /// The p-value of `k` hits against "hit probability `≤ P`":
    /// `I_P(k, N − k + 1)` (1 for `k = 0`); with
    /// [`BinomialCount::p_value_at_least`], a two-sided test of "it is `P`".
    ///
    /// # Errors
    /// As [`BinomialCount::p_value_at_least`].
    pub fn p_value_at_most(&self, P: f64) -> Result<f64, VerificationError> {
        check_open_unit("P", P)?;
        self.check()?;
        let k = self.hits;
        if k == 0 {
            return Ok(1.0);
        }
        beta_reg(k as f64, (self.trials - k + 1) as f64, P)
    }

    /// The one-sided Clopper–Pearson lower bound `p_L` on the hit probability
    /// at level `confidence`: `P(Bin(N, p_L) ≥ k) = 1 − confidence` (0 when
    /// `k = 0`).
    ///
    /// # Errors
    /// As [`BinomialCount::p_value_at_least`], for `confidence ∉ (0, 1)`.
    ///
    /// # Example
    /// ```
    /// use ccmpc::verification::BinomialCount;
    /// // All N trials hit: p_L = (1 − confidence)^{1/N} (closed form).
    /// let c = BinomialCount::new(1000, 1000).unwrap();
    /// let p_l = c.clopper_pearson_lower(0.99).unwrap();
    /// assert!((p_l - 0.01_f64.powf(1e-3)).abs() < 1e-12);
    /// ```
    pub fn clopper_pearson_lower(&self, confidence: f64) -> Result<f64, VerificationError> {
        check_open_unit("confidence", confidence)?;
        self.check()?;
        let (k, n) = (self.hits, self.trials);
        if k == 0 {
            return Ok(0.0);
        }
        let (a, b) = (k as f64, (n - k + 1) as f64);
        // I_p(a, b) increases with p from 0 to 1.
        bisect(|p| beta_reg(a, b, p).map(|v| v - (1.0 - confidence)))
    }

    /// The one-sided Clopper–Pearson upper bound `p_U`:
    /// `P(Bin(N, p_U) ≤ k) = 1 − confidence` (1 when `k = N`).
    ///
    /// # Errors
    /// As [`BinomialCount::clopper_pearson_lower`].
    pub fn clopper_pearson_upper(&self, confidence: f64) -> Result<f64, VerificationError> {
        check_open_unit("confidence", confidence)?;
        self.check()?;
        let (k, n) = (self.hits, self.trials);
        if k == n {
            return Ok(1.0);
        }
        // P(Bin ≤ k) = 1 − I_p(k + 1, N − k), decreasing in p.
        let (a, b) = (k as f64 + 1.0, (n - k) as f64);
        bisect(|p| beta_reg(a, b, p).map(|v| v - confidence))
    }
}

fn beta_reg(a: f64, b: f64, x: f64) -> Result<f64, VerificationError> {
    checked_beta_reg(a, b, x).map_err(|e| {
        VerificationError::Input(InputError::OutOfRange {
            name: "incomplete beta argument".to_owned(),
            value: x,
            expected: format!("a valid argument ({e})"),
        })
    })
}

/// The root in `[0, 1]` of an increasing function, to `f64` resolution.
fn bisect(g: impl Fn(f64) -> Result<f64, VerificationError>) -> Result<f64, VerificationError> {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if g(mid)? < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// The Kolmogorov–Smirnov statistic `D = sup_x |F_N(x) − F(x)|` of a sample
/// against a continuous cdf `F`: with the sorted sample `x_(1) ≤ … ≤ x_(N)`,
/// `D = max_i max(i/N − F(x_(i)), F(x_(i)) − (i−1)/N)`.
///
/// # Errors
/// [`VerificationError::NoSamples`] for an empty sample;
/// [`VerificationError::Input`] for a non-finite entry.
///
/// # Example
/// ```
/// use ccmpc::verification::ks_statistic;
/// // One point at the median of the uniform law: D = 1/2.
/// let d = ks_statistic(&[0.5], |x| x.clamp(0.0, 1.0)).unwrap();
/// assert!((d - 0.5).abs() < 1e-15);
/// ```
pub fn ks_statistic(samples: &[f64], cdf: impl Fn(f64) -> f64) -> Result<f64, VerificationError> {
    if samples.is_empty() {
        return Err(VerificationError::NoSamples {
            what: "the Kolmogorov–Smirnov statistic".to_owned(),
        });
    }
    check_finite_vec("samples", &DVector::from_column_slice(samples))?;
    let mut x = samples.to_vec();
    x.sort_by(f64::total_cmp);
    let n = x.len() as f64;
    Ok(x.iter().enumerate().fold(0.0_f64, |d, (i, &v)| {
        let f = cdf(v);
        d.max((i as f64 + 1.0) / n - f).max(f - i as f64 / n)
    }))
}

/// The critical value `ε = √(ln(2/a) / (2N))` of the Kolmogorov–Smirnov
/// statistic at false-alarm rate `a`.
///
/// By the Dvoretzky–Kiefer–Wolfowitz inequality with Massart's constant
/// (Massart, 1990, *Ann. Probab.* 18(3), Thm. 1),
/// `P(sup_x |F_N(x) − F(x)| > ε) ≤ 2 exp(−2 N ε²) = a` for `N` independent
/// draws from a continuous `F`, every `N`: a bound, unlike Kolmogorov's
/// asymptotic quantile.
///
/// # Errors
/// [`VerificationError`] if `N = 0` or `a ∉ (0, 1)`.
///
/// # Example
/// ```
/// use ccmpc::verification::dkw_critical_value;
/// let eps = dkw_critical_value(20_000, 1e-6).unwrap();
/// assert!((2.0 * (-2.0 * 20_000.0 * eps * eps).exp() - 1e-6).abs() < 1e-18);
/// ```
pub fn dkw_critical_value(n: usize, false_alarm: f64) -> Result<f64, VerificationError> {
    check_open_unit("false_alarm", false_alarm)?;
    if n == 0 {
        return Err(VerificationError::NoSamples {
            what: "the DKW critical value".to_owned(),
        });
    }
    Ok(((2.0 / false_alarm).ln() / (2.0 * n as f64)).sqrt())
}

/// The outcome of a goodness-of-fit test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoodnessOfFit {
    /// The Kolmogorov–Smirnov statistic `D`.
    pub statistic: f64,
    /// The critical value it is compared with ([`dkw_critical_value`]).
    pub critical_value: f64,
    /// The false-alarm rate the critical value was computed for.
    pub false_alarm: f64,
    /// Sample size `N`.
    pub samples: usize,
}

impl GoodnessOfFit {
    /// `D ≤` critical value: the sample is consistent with the law.
    #[must_use]
    pub fn passes(&self) -> bool {
        self.statistic <= self.critical_value
    }
}

/// Tests the claim of Eq. (13), `Y ∼ χ²((n+p)N_p)`: Kolmogorov–Smirnov of a
/// sample of `Y` against `χ²(dof)` (statrs' cdf) at the DKW–Massart critical
/// value for `false_alarm`.
///
/// # Errors
/// [`VerificationError`] for an empty sample, a non-finite entry,
/// `dof = 0` or `false_alarm ∉ (0, 1)`.
///
/// # Example
/// ```
/// use ccmpc::verification::chi_squared_fit;
/// // The deciles of χ²(2) (α = −2 ln(1 − P)) fit χ²(2) and not χ²(4).
/// let y: Vec<f64> = (0..999).map(|i| -2.0 * (1.0 - (i as f64 + 0.5) / 999.0).ln()).collect();
/// assert!(chi_squared_fit(&y, 2, 1e-3).unwrap().passes());
/// assert!(!chi_squared_fit(&y, 4, 1e-3).unwrap().passes());
/// ```
pub fn chi_squared_fit(
    y: &[f64],
    dof: usize,
    false_alarm: f64,
) -> Result<GoodnessOfFit, VerificationError> {
    let law = ChiSquared::new(dof as f64).map_err(|_| InputError::OutOfRange {
        name: "dof".to_owned(),
        value: dof as f64,
        expected: "at least 1 degree of freedom".to_owned(),
    })?;
    let critical_value = dkw_critical_value(y.len(), false_alarm)?;
    let statistic = ks_statistic(y, |x| law.cdf(x))?;
    Ok(GoodnessOfFit {
        statistic,
        critical_value,
        false_alarm,
        samples: y.len(),
    })
}
