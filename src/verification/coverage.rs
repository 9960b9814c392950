//! Per-row miss probabilities, joint-coverage bounds and frequencies of a
//! linear bound `b ≤ −M Ξ`.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use statrs::distribution::{ContinuousCDF, Normal};

use crate::linalg::{check_finite, check_finite_vec, check_shape, check_vec_len, InputError};

use super::statistics::{BinomialCount, Gaussian};
use super::VerificationError;

fn row_moments(
    M: &DMatrix<f64>,
    Sigma: &DMatrix<f64>,
    mu: &DVector<f64>,
) -> Result<(DVector<f64>, DVector<f64>), VerificationError> {
    let d = Sigma.nrows();
    check_shape("Sigma", Sigma, d, d)?;
    check_shape("M", M, M.nrows(), d)?;
    check_vec_len("mu", mu, d)?;
    check_finite("M", M)?;
    check_finite("Sigma", Sigma)?;
    check_finite_vec("mu", mu)?;
    let MS = M * Sigma;
    let mut sd = DVector::zeros(M.nrows());
    for l in 0..M.nrows() {
        let q = MS.row(l).dot(&M.row(l));
        if q < 0.0 {
            return Err(InputError::NotPositiveDefinite {
                name: "Sigma".to_owned(),
                min_eigenvalue: q / M.row(l).norm_squared(),
                margin: 0.0,
            }
            .into());
        }
        sd[l] = q.sqrt();
    }
    Ok((M * mu, sd))
}

/// Tightens each row by `z` standard deviations: `b_l = −z σ_l − M_l μ`,
/// `σ_l = √(M_l Σ M_lᵀ)`.
///
/// `z = √α` is the closed form (17); `z = Φ⁻¹(P)` the per-row Gaussian
/// quantile (each row holds with probability `P`, the joint event with
/// less); `z = Φ⁻¹(1 − (1 − P)/r)` for `r` rows the Bonferroni bound (the
/// joint event holds with probability at least `P`).
///
/// # Errors
/// [`VerificationError::Input`] for mismatched shapes, non-finite entries,
/// a negative `M_l Σ M_lᵀ`, or `z` not finite.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::verification::quantile_bound;
/// let M = DMatrix::from_row_slice(1, 2, &[3.0, 4.0]);
/// let b = quantile_bound(&M, &DMatrix::identity(2, 2), &DVector::zeros(2), 2.0).unwrap();
/// assert!((b[0] + 10.0).abs() < 1e-14); // σ = 5
/// ```
pub fn quantile_bound(
    M: &DMatrix<f64>,
    Sigma: &DMatrix<f64>,
    mu: &DVector<f64>,
    z: f64,
) -> Result<DVector<f64>, VerificationError> {
    if !z.is_finite() {
        return Err(InputError::OutOfRange {
            name: "z".to_owned(),
            value: z,
            expected: "a finite number of standard deviations".to_owned(),
        }
        .into());
    }
    let (mean, sd) = row_moments(M, Sigma, mu)?;
    Ok(-(sd * z) - mean)
}

/// The exact probability that row `l` of `b ≤ −M Ξ` fails, `Ξ ∼ N(μ, Σ)`:
///
/// $$ \mathbb P\big(M_l \Xi > -b_l\big) = 1 - \Phi\Big(\frac{-b_l - M_l \mu}{\sigma_l}\Big),
///    \qquad \sigma_l = \sqrt{M_l \Sigma M_l^\top}, $$
///
/// (0 or 1 for `σ_l = 0`). For `b` from (17), `(−b_l − M_l μ)/σ_l = √α`:
/// every row misses with probability `1 − Φ(√α)`.
///
/// # Errors
/// As [`quantile_bound`], and for `b` of the wrong length.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::verification::row_miss_probabilities;
/// let M = DMatrix::identity(1, 1);
/// let b = DVector::from_vec(vec![0.0]); // 0 ≤ −Ξ, Ξ ~ N(0, 1): half the time
/// let miss = row_miss_probabilities(&M, &DMatrix::identity(1, 1), &DVector::zeros(1), &b).unwrap();
/// assert!((miss[0] - 0.5).abs() < 1e-15);
/// ```
pub fn row_miss_probabilities(
    M: &DMatrix<f64>,
    Sigma: &DMatrix<f64>,
    mu: &DVector<f64>,
    b: &DVector<f64>,
) -> Result<DVector<f64>, VerificationError> {
    check_vec_len("b", b, M.nrows())?;
    check_finite_vec("b", b)?;
    let (mean, sd) = row_moments(M, Sigma, mu)?;
    let std_normal = Normal::standard();
    Ok(DVector::from_fn(M.nrows(), |l, _| {
        let slack = -b[l] - mean[l];
        if sd[l] > 0.0 {
            std_normal.sf(slack / sd[l])
        } else if slack >= 0.0 {
            0.0
        } else {
            1.0
        }
    }))
}

/// Bounds on the probability that every row holds at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageBounds {
    /// `max(0, 1 − Σ_l miss_l)` (Boole's inequality).
    pub lower: f64,
    /// `1 − max_l miss_l` (the joint event implies each row).
    pub upper: f64,
}

/// The Fréchet bounds `1 − Σ_l m_l ≤ P(every row holds) ≤ 1 − max_l m_l`
/// from per-row miss probabilities `m_l` ([`row_miss_probabilities`]),
/// whatever the correlation between rows.
///
/// # Example
/// ```
/// use nalgebra::DVector;
/// use ccmpc::verification::joint_coverage_bounds;
/// let b = joint_coverage_bounds(&DVector::from_vec(vec![0.01, 0.02]));
/// assert!((b.lower - 0.97).abs() < 1e-15 && (b.upper - 0.98).abs() < 1e-15);
/// ```
#[must_use]
pub fn joint_coverage_bounds(miss: &DVector<f64>) -> CoverageBounds {
    CoverageBounds {
        lower: (1.0 - miss.sum()).max(0.0),
        upper: 1.0 - miss.iter().copied().fold(0.0, f64::max),
    }
}

/// Monte Carlo counts of the joint event and of each row.
#[derive(Debug, Clone, PartialEq)]
pub struct JointCoverage {
    /// Draws in which every row of `b ≤ −M Ξ` held.
    pub joint: BinomialCount,
    /// Draws in which row `l` held.
    pub per_row: Vec<BinomialCount>,
}

/// Counts how often `b ≤ −M Ξ` holds over `samples` draws `Ξ ∼ law`, every
/// row at once and row by row: the event (17) promises with probability at
/// least `P`.
///
/// # Errors
/// [`VerificationError::Input`] if `M` is not `r × d` (`d = law.dim()`),
/// `b` not of length `r`, or an entry not finite;
/// [`VerificationError::NoSamples`] for `samples = 0`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use rand::SeedableRng;
/// use ccmpc::verification::{joint_coverage, Gaussian};
/// let law = Gaussian::new(DVector::zeros(2), &DMatrix::identity(2, 2)).unwrap();
/// let M = DMatrix::identity(2, 2);
/// let b = DVector::from_vec(vec![-100.0, -100.0]); // Ξ ≤ 100: always
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
/// let c = joint_coverage(&M, &law, &b, 100, &mut rng).unwrap();
/// assert_eq!((c.joint.hits, c.joint.trials), (100, 100));
/// ```
pub fn joint_coverage(
    M: &DMatrix<f64>,
    law: &Gaussian,
    b: &DVector<f64>,
    samples: usize,
    rng: &mut impl Rng,
) -> Result<JointCoverage, VerificationError> {
    check_shape("M", M, M.nrows(), law.dim())?;
    check_vec_len("b", b, M.nrows())?;
    check_finite("M", M)?;
    check_finite_vec("b", b)?;
    if samples == 0 {
        return Err(VerificationError::NoSamples {
            what: "joint_coverage".to_owned(),
        });
    }
    let mut joint = BinomialCount::default();
    let mut per_row = vec![BinomialCount::default(); M.nrows()];
    for _ in 0..samples {
        let v = M * law.sample(rng);
        let mut all = true;
        for (l, row) in per_row.iter_mut().enumerate() {
            let ok = b[l] <= -v[l];
            row.record(ok);
            all &= ok;
        }
        joint.record(all);
    }
    Ok(JointCoverage { joint, per_row })
}
