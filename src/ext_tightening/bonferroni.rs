//! Extension beyond the paper: Boole's inequality, the risk split evenly
//! over the rows of the horizon.
//!
//! $$ \delta = \frac{1 - P}{s\\,N\_p}, \qquad \kappa = \Phi^{-1}(1 - \delta), \qquad
//!    b\_{l s + j} = -\kappa \sqrt{h\_j^\top P\_l h\_j} - h\_j^\top m\_l . $$
//!
//! **Guarantee: joint over the horizon.** Row `l s + j`,
//! `h_jᵀ Z_l ∼ N(h_jᵀ m_l, h_jᵀ P_l h_j)`, is violated with probability
//! exactly `1 − Φ(κ) = δ`, so by Boole's inequality some row is
//! violated with probability at most `s N_p δ = 1 − P`, whatever the
//! correlation (Blackmore & Ono, "Convex chance constrained predictive
//! control without sampling", AIAA GNC 2009, §III; Ono & Williams, AAAI
//! 2008). §4 (`s = 4`, `N_p = 10`, `P = 0.999`): `δ = 2.5e-5`,
//! `κ = 4.0556`.

use nalgebra::DVector;

use super::{upper_quantile, upper_tail, Level, RowMoments, TighteningError, TighteningRule};
use crate::eq13_chi_squared::alpha;

/// The rule of [`super::Tightening::Bonferroni`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Bonferroni;

impl TighteningRule for Bonferroni {
    fn kappa(&self, level: &Level, rows: usize) -> Result<f64, TighteningError> {
        kappa(level.P, rows, level.N_p)
    }

    fn confidence(&self, N_p: usize, _dof: usize, kappa: f64, rows: usize) -> f64 {
        level_of(kappa, rows, N_p)
    }
}

/// `1 − rows N_p Φ̄(κ)` in `[0, 1]`: the level of the split with back-off `κ`.
pub(super) fn level_of(kappa: f64, rows: usize, N_p: usize) -> f64 {
    (1.0 - (rows * N_p) as f64 * upper_tail(kappa.max(0.0))).clamp(0.0, 1.0)
}

/// The risk per row, `δ = (1 − P)/(s N_p)`.
///
/// # Errors
/// [`TighteningError::Chance`] unless `0 < P < 1`,
/// [`TighteningError::NoRows`] if `s N_p = 0`.
///
/// # Example
/// ```
/// let d = ccmpc::ext_tightening::bonferroni::risk_per_row(0.999, 4, 10).unwrap();
/// assert!((d - 2.5e-5).abs() < 1e-18);
/// ```
pub fn risk_per_row(P: f64, s: usize, N_p: usize) -> Result<f64, TighteningError> {
    alpha(1, P)?; // validates P ∈ (0, 1)
    if s == 0 || N_p == 0 {
        return Err(TighteningError::NoRows { s, N_p });
    }
    Ok((1.0 - P) / (s * N_p) as f64)
}

/// `κ = Φ⁻¹(1 − (1 − P)/(s N_p))`.
///
/// # Errors
/// As [`risk_per_row`].
///
/// # Example
/// ```
/// // §4: 4 facets × 10 steps at P = 0.999: Φ⁻¹(1 − 2.5e-5) = 4.0556.
/// let k = ccmpc::ext_tightening::bonferroni::kappa(0.999, 4, 10).unwrap();
/// assert!((k - 4.0556).abs() < 1e-4);
/// ```
pub fn kappa(P: f64, s: usize, N_p: usize) -> Result<f64, TighteningError> {
    Ok(upper_quantile(risk_per_row(P, s, N_p)?)?)
}

/// Computes the policy's bound `b` for `rows`.
///
/// # Errors
/// As [`risk_per_row`], with `s`, `N_p` those of `rows`.
pub fn bound(rows: &RowMoments, P: f64) -> Result<DVector<f64>, TighteningError> {
    Ok(rows.bound_uniform(kappa(P, rows.s, rows.N_p())?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn one_row_one_step_is_the_individual_quantile() {
        for P in [0.6, 0.9, 0.999] {
            assert_relative_eq!(
                kappa(P, 1, 1).unwrap(),
                super::super::individual::kappa(P).unwrap(),
                max_relative = 1e-14
            );
        }
    }

    #[test]
    fn more_rows_give_a_larger_kappa_and_invalid_input_is_an_error() {
        let (k4, k6) = (kappa(0.999, 4, 10).unwrap(), kappa(0.999, 6, 10).unwrap());
        assert!(k6 > k4, "more rows, less risk each, larger κ");
        assert_eq!(
            kappa(0.999, 0, 10).unwrap_err().to_string(),
            "the risk 1 − P cannot be split over 0 cell rows × 10 horizon steps: expected at least one row and one step"
        );
        assert!(matches!(kappa(1.0, 4, 10), Err(TighteningError::Chance(_))));
    }
}
