//! Extension beyond the paper: tightening policies for the cell rows (12).
//!
//! Every policy tightens cell row `h_j` at horizon step `l`, with the 2 × 2
//! position covariance `P_l` and mean `m_l` of
//! [`crate::eq17_closed_form_bound`], by
//!
//! $$ b\_{l s + j} = -\kappa\_{j,l}\\, \sqrt{h\_j^\top P\_l\\, h\_j} - h\_j^\top m\_l ; $$
//!
//! only the number of standard deviations `κ` differs:
//!
//! | [`Tightening`] | `κ` | guarantee | module |
//! |---|---|---|---|
//! | `paper` (default) | `√α`, `α = χ²⁻¹_{(n+p)N_p}(P)` (13) | joint over the horizon | [`crate::eq17_closed_form_bound`] |
//! | `positions` | `√χ²⁻¹_{2N_p}(P)` | joint | [`positions`] |
//! | `bonferroni` | `Φ⁻¹(1 − (1 − P)/(s N_p))` | joint | [`bonferroni`] |
//! | `risk_allocation` | `Φ⁻¹(1 − δ_{j,l})`, `Σ δ_{j,l} ≤ 1 − P`, iterated | joint | [`risk_allocation`] |
//! | `individual` | `Φ⁻¹(P)` | **each row alone, not joint** | [`individual`] |
//!
//! "Joint": *any* cell row of the horizon is violated with probability at
//! most `1 − P`. On the §4 data (`s = 4`, `N_p = 10`, `P = 0.999`) the `κ`
//! are 9.98, 6.73, 4.06, 4.06 to about 3.3 on active rows, and 3.09
//! (costs and comparison: `docs/tightening.md`).

pub mod bonferroni;
pub mod individual;
pub mod paper;
pub mod positions;
pub mod risk_allocation;

use nalgebra::{DMatrix, DVector};

use crate::eq17_closed_form_bound::row_forms;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal};
use thiserror::Error;

use crate::eq13_chi_squared::ChanceError;
use crate::linalg::InputError;

pub use risk_allocation::{RiskAllocationReport, RiskAllocationSettings};

/// The tightening policy of the cell rows (12) (extension beyond the paper);
/// `Paper` by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tightening {
    /// The paper's ellipsoid over all of `Ξ`, (13)–(17): `κ = √α`, joint.
    #[default]
    Paper,
    /// The ellipsoid over the `2 N_p` predicted positions, joint ([`positions`]).
    Positions,
    /// Boole's inequality, the risk split evenly over `s N_p` rows, joint
    /// ([`bonferroni`]).
    Bonferroni,
    /// Ono & Williams' iterative risk allocation, joint ([`risk_allocation`]).
    RiskAllocation,
    /// `Φ⁻¹(P)`: each row alone holds with probability `P`; **not** joint
    /// ([`individual`]).
    Individual,
}

impl Tightening {
    /// The name used in scenario files (`"paper"`, `"positions"`, …).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Tightening::Paper => "paper",
            Tightening::Positions => "positions",
            Tightening::Bonferroni => "bonferroni",
            Tightening::RiskAllocation => "risk_allocation",
            Tightening::Individual => "individual",
        }
    }

    /// Whether the guarantee is joint (all but [`Tightening::Individual`]).
    #[must_use]
    pub const fn is_joint(self) -> bool {
        !matches!(self, Tightening::Individual)
    }

    /// Returns the policy's [`TighteningRule`].
    #[must_use]
    pub fn rule(self) -> &'static dyn TighteningRule {
        match self {
            Tightening::Paper => &paper::Paper,
            Tightening::Positions => &positions::Positions,
            Tightening::Bonferroni => &bonferroni::Bonferroni,
            Tightening::RiskAllocation => &risk_allocation::RiskAllocation,
            Tightening::Individual => &individual::Individual,
        }
    }
}

/// The level data a policy's back-off depends on besides the cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    /// The probability level `P` of (10d).
    pub P: f64,
    /// The horizon `N_p`.
    pub N_p: usize,
    /// The degrees of freedom `(n + p) N_p` of (13).
    pub dof: usize,
    /// `α = χ²⁻¹_{dof}(P)` of (13).
    pub alpha: f64,
}

impl Level {
    /// Builds the level and computes its `α` (13).
    ///
    /// # Errors
    /// [`TighteningError::Chance`] unless `0 < P < 1` and `dof ≥ 1`.
    pub fn new(P: f64, N_p: usize, dof: usize) -> Result<Self, TighteningError> {
        let alpha = crate::eq13_chi_squared::alpha(dof, P)?;
        Ok(Self { P, N_p, dof, alpha })
    }
}

/// A step's tightening: a bound `b` of (12), or the row statistics for
/// [`risk_allocation::allocate`].
#[derive(Debug, Clone, PartialEq)]
pub enum RowBound {
    /// The bound `b`, one entry per row of (12).
    Fixed(DVector<f64>),
    /// The statistics the risk allocation iterates on.
    Allocated(RowMoments),
}

/// A tightening policy of the cell rows (12), as the controller and the
/// safeguard use it; a new policy is one such type in its own file and one
/// arm of [`Tightening::rule`].
pub trait TighteningRule: Sync + std::fmt::Debug {
    /// The uniform back-off `κ` at `level` for a cell of `rows` rows.
    ///
    /// # Errors
    /// The policy's refusal of `level` or of `rows`.
    fn kappa(&self, level: &Level, rows: usize) -> Result<f64, TighteningError>;

    /// Returns the level `P` whose back-off is `kappa`: the inverse of
    /// [`TighteningRule::kappa`] in `P`, clamped to `[0, 1]`.
    fn confidence(&self, N_p: usize, dof: usize, kappa: f64, rows: usize) -> f64;

    /// Computes the step's bound for this rule's `kappa`; by default
    /// `b = −κ σ − mean` ([`RowMoments::bound_uniform`]).
    ///
    /// # Errors
    /// [`TighteningError::Input`] for malformed statistics.
    fn bound(
        &self,
        level: &Level,
        cell: &CellStatistics<'_>,
        kappa: f64,
    ) -> Result<RowBound, TighteningError> {
        let _ = level; // the default rule's back-off is `kappa` alone
        let rows = RowMoments::new(cell.H_W, cell.covariances, cell.means)?;
        Ok(RowBound::Fixed(rows.bound_uniform(kappa)))
    }
}

/// The data of a step's bound: the cell `H_W` (`s × 2`) and, per horizon
/// step, `P_l` and `m_l`.
#[derive(Debug, Clone, Copy)]
pub struct CellStatistics<'a> {
    /// The cell's rows `H_W`.
    pub H_W: &'a DMatrix<f64>,
    /// `P_l`, `l = 1 … N_p`.
    pub covariances: &'a [[[f64; 2]; 2]],
    /// `m_l`, `l = 1 … N_p`.
    pub means: &'a [[f64; 2]],
}

/// The level `F_{χ²(dof)}(κ²)` of a χ² back-off `κ`, in `[0, 1]`.
fn chi_squared_level(dof: usize, kappa: f64) -> f64 {
    use statrs::distribution::ChiSquared;
    let k = kappa.max(0.0);
    ChiSquared::new(dof as f64)
        .map(|d| d.cdf(k * k))
        .unwrap_or(0.0)
        .clamp(0.0, 1.0)
}

impl std::fmt::Display for Tightening {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// A tightening that cannot be computed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TighteningError {
    /// Invalid chance level or degrees of freedom.
    #[error(transparent)]
    Chance(#[from] ChanceError),
    /// Malformed matrices, or a parameter out of its range.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A risk split over no rows.
    #[error("the risk 1 − P cannot be split over {s} cell rows × {N_p} horizon steps: expected at least one row and one step")]
    NoRows {
        /// The number of cell rows.
        s: usize,
        /// The horizon.
        N_p: usize,
    },
}

/// Computes the upper-tail quantile `Φ⁻¹(1 − δ) = −Φ⁻¹(δ)` of the standard
/// normal law, accurate for small `δ` (it never forms `1 − δ`): within a unit
/// or two in the last place of Wichura's AS 241 on the tested values.
///
/// # Errors
/// [`InputError::OutOfRange`] unless `0 < δ < 1`.
///
/// # Example
/// ```
/// use ccmpc::ext_tightening::upper_quantile;
/// // Φ⁻¹(0.975) = 1.959963984540054 (Abramowitz & Stegun, Table 26.5).
/// assert!((upper_quantile(0.025).unwrap() - 1.959_963_984_540_054).abs() < 1e-14);
/// assert!(upper_quantile(0.0).is_err());
/// ```
pub fn upper_quantile(delta: f64) -> Result<f64, InputError> {
    if !(delta > 0.0 && delta < 1.0) {
        return Err(InputError::OutOfRange {
            name: "delta".to_owned(),
            value: delta,
            expected: "a risk in (0, 1)".to_owned(),
        });
    }
    // No Newton refinement (unlike eq13's `alpha`): statrs' normal cdf is
    // less accurate (about 4e-11 relative at δ = 1e-3) than its inverse.
    Ok(-Normal::standard().inverse_cdf(delta))
}

/// Computes the upper-tail probability `Φ̄(z) = 1 − Φ(z)` of the standard
/// normal law.
#[must_use]
pub fn upper_tail(z: f64) -> f64 {
    Normal::standard().sf(z)
}

/// The `s N_p` row statistics every policy shares, in the order of (12)
/// (row `l s + j`: facet `j` at step `l + 1`): `σ_{l s + j} = √(h_jᵀ P_l h_j)`
/// and the mean `h_jᵀ m_l`.
#[derive(Debug, Clone, PartialEq)]
pub struct RowMoments {
    /// `σ_{l s + j}`.
    pub sd: DVector<f64>,
    /// `h_jᵀ m_l`.
    pub mean: DVector<f64>,
    /// The number of cell rows `s`.
    pub s: usize,
}

impl RowMoments {
    /// Computes the row statistics of `H_W` (`s × 2`), one `P_l`, `m_l` per
    /// horizon step.
    ///
    /// # Errors
    /// [`InputError`] if `H_W` is not `s × 2` and finite, the slices differ
    /// in length, or some `h_jᵀ P_l h_j` is negative or not finite (`Σ_Ξ` not
    /// positive semidefinite).
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::ext_tightening::RowMoments;
    /// // x ≤ θ, P = diag(4, 1), m = (0.5, 0): σ = 2, mean 0.5 (by hand).
    /// let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    /// let r = RowMoments::new(&h, &[[[4.0, 0.0], [0.0, 1.0]]], &[[0.5, 0.0]]).unwrap();
    /// assert!((r.sd[0] - 2.0).abs() < 1e-15 && (r.mean[0] - 0.5).abs() < 1e-15);
    /// // b = −κ σ − mean.
    /// assert!((r.bound_uniform(3.0)[0] + 6.5).abs() < 1e-15);
    /// ```
    pub fn new(
        H_W: &DMatrix<f64>,
        covariances: &[[[f64; 2]; 2]],
        means: &[[f64; 2]],
    ) -> Result<Self, InputError> {
        // The quadratic forms exactly as the block route of (17) computes
        // them (one implementation, `eq17_closed_form_bound::row_forms`).
        let (q, mean) = row_forms(H_W, covariances, means)?;
        let (sd, s) = (q.map(f64::sqrt), H_W.nrows());
        Ok(Self { sd, mean, s })
    }

    /// The number of rows `s N_p`.
    #[must_use]
    pub fn len(&self) -> usize {
        self.sd.len()
    }

    /// Whether there are no rows.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.sd.is_empty()
    }

    /// The horizon `N_p` (0 for a cell without rows).
    #[must_use]
    pub fn N_p(&self) -> usize {
        self.len().checked_div(self.s).unwrap_or(0)
    }

    /// `b_i = −κ σ_i − mean_i` with one `κ` for every row.
    #[must_use]
    pub fn bound_uniform(&self, kappa: f64) -> DVector<f64> {
        DVector::from_fn(self.len(), |i, _| -kappa * self.sd[i] - self.mean[i])
    }

    /// `b_i = −κ_i σ_i − mean_i`, `κ_i = Φ⁻¹(1 − δ_i)`: each row at its own
    /// risk `δ_i`.
    ///
    /// # Errors
    /// [`InputError`] unless `delta` has one entry per row, each in `(0, 1)`.
    pub fn bound_for_risks(&self, delta: &DVector<f64>) -> Result<DVector<f64>, InputError> {
        crate::linalg::check_vec_len("delta", delta, self.len())?;
        let mut b = DVector::zeros(self.len());
        for i in 0..self.len() {
            b[i] = -upper_quantile(delta[i])? * self.sd[i] - self.mean[i];
        }
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    // Each variant's rule is its policy's module: the back-off of the
    // module's own function (and √α for the paper, the Bonferroni split for
    // the risk allocation), the level that inverts it, and its step's bound
    // (the paper's (17) with α; the allocation's statistics).
    #[test]
    fn each_rule_is_its_policys_module() {
        let level = Level::new(0.999, 10, 60).unwrap();
        let alpha = crate::eq13_chi_squared::alpha(60, 0.999).unwrap();
        let rows = 7;
        for (policy, kappa) in [
            (Tightening::Paper, alpha.sqrt()),
            (Tightening::Positions, positions::kappa(10, 0.999).unwrap()),
            (
                Tightening::Bonferroni,
                bonferroni::kappa(0.999, rows, 10).unwrap(),
            ),
            (
                Tightening::RiskAllocation,
                bonferroni::kappa(0.999, rows, 10).unwrap(),
            ),
            (Tightening::Individual, individual::kappa(0.999).unwrap()),
        ] {
            let rule = policy.rule();
            let k = rule.kappa(&level, rows).unwrap();
            assert_relative_eq!(k, kappa, max_relative = 0.0);
            assert_relative_eq!(rule.confidence(10, 60, k, rows), 0.999, max_relative = 1e-9);
        }
        // One row at one step: b = −κ σ − mean, σ = 2, mean 0.5.
        let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let cell = CellStatistics {
            H_W: &h,
            covariances: &[[[4.0, 0.0], [0.0, 1.0]]],
            means: &[[0.5, 0.0]],
        };
        let paper = Tightening::Paper.rule().bound(&level, &cell, 0.0).unwrap();
        assert_eq!(
            paper,
            RowBound::Fixed(DVector::from_vec(vec![-(alpha * 4.0).sqrt() - 0.5]))
        );
        let uniform = Tightening::Bonferroni
            .rule()
            .bound(&level, &cell, 3.0)
            .unwrap();
        assert_eq!(uniform, RowBound::Fixed(DVector::from_vec(vec![-6.5])));
        let allocated = Tightening::RiskAllocation
            .rule()
            .bound(&level, &cell, 3.0)
            .unwrap();
        let RowBound::Allocated(r) = allocated else {
            panic!("the risk allocation iterates on the statistics, got {allocated:?}");
        };
        assert_eq!(
            (r.sd, r.mean),
            (DVector::from_vec(vec![2.0]), DVector::from_vec(vec![0.5]))
        );
    }

    #[test]
    fn upper_quantiles_match_published_tables() {
        // Reference values: Python 3.11's statistics.NormalDist().inv_cdf,
        // Wichura's algorithm AS 241 (accurate to about 1e-16), an
        // implementation independent of statrs; 3.090232306 and 1.959963985
        // are also Abramowitz & Stegun (1964), Table 26.5.
        let cases = [
            (0.001, 3.090_232_306_167_813),
            (2.5e-5, 4.055_626_981_122_401),
            (0.975, -1.959_963_984_540_053_6),
            (1e-10, 6.361_340_902_404_056),
        ];
        for (d, expected) in cases {
            assert_relative_eq!(upper_quantile(d).unwrap(), expected, max_relative = 1e-14);
        }
        assert_relative_eq!(upper_quantile(0.5).unwrap(), 0.0, epsilon = 1e-15);
        // Self-consistency with statrs' tail, whose own accuracy is about
        // 1e-10 relative here.
        let k = upper_quantile(2.5e-5).unwrap();
        assert_relative_eq!(upper_tail(k), 2.5e-5, max_relative = 1e-9);
        for d in [0.0, 1.0, -1e-3, f64::NAN] {
            assert!(upper_quantile(d).is_err());
        }
    }

    #[test]
    fn serde_names_are_snake_case() {
        for (t, name) in [
            (Tightening::Paper, "paper"),
            (Tightening::Positions, "positions"),
            (Tightening::Bonferroni, "bonferroni"),
            (Tightening::RiskAllocation, "risk_allocation"),
            (Tightening::Individual, "individual"),
        ] {
            assert_eq!(serde_json::to_string(&t).unwrap(), format!("\"{name}\""));
            assert_eq!(t.to_string(), name);
            assert_eq!(t.is_joint(), t != Tightening::Individual);
        }
        assert_eq!(Tightening::default(), Tightening::Paper);
        assert!(serde_json::from_str::<Tightening>("\"ellipsoid\"").is_err());
    }

    #[test]
    fn row_moments_follow_the_order_of_12() {
        // Two facets, two steps; by hand: σ_{l s + j}² = h_jᵀ P_l h_j.
        let H = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.6, 0.8]);
        let P = [[[1.0, 0.0], [0.0, 4.0]], [[9.0, 0.0], [0.0, 16.0]]];
        let m = [[1.0, 2.0], [3.0, 4.0]];
        let r = RowMoments::new(&H, &P, &m).unwrap();
        let sd_expected = [
            1.0,
            (0.36_f64 + 2.56).sqrt(),
            3.0,
            (3.24_f64 + 10.24).sqrt(),
        ];
        let mean_expected = [1.0, 2.2, 3.0, 5.0];
        for i in 0..4 {
            assert_relative_eq!(r.sd[i], sd_expected[i], max_relative = 1e-15);
            assert_relative_eq!(r.mean[i], mean_expected[i], max_relative = 1e-15);
        }
        assert_eq!((r.len(), r.N_p()), (4, 2));
        assert!(RowMoments::new(&H, &P, &m[..1]).is_err());
        let bad = [[[1.0, 2.0], [2.0, 1.0]]];
        let h = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
        assert!(RowMoments::new(&h, &bad, &[[0.0, 0.0]]).is_err());
    }
}
