//! Extension beyond the paper: each row tightened for the level `P` alone.
//!
//! $$ \kappa = \Phi^{-1}(P), \qquad
//!    b\_{l s + j} = -\kappa \sqrt{h\_j^\top P\_l h\_j} - h\_j^\top m\_l . $$
//!
//! **Guarantee: per row only.** Each row alone is violated with probability
//! exactly `1 − P`. **Not joint**: some row may be violated with probability
//! up to `s N_p (1 − P)` (Boole), well above `1 − P` on the §4 cells
//! (`proofs_tests/tightening.rs`, Monte Carlo). The least conservative
//! policy (§4: `κ = 3.09` at `P = 0.999`); Blackmore & Ono (AIAA GNC 2009)
//! contrast it with the joint constraint.

use nalgebra::DVector;

use super::{upper_quantile, upper_tail, Level, RowMoments, TighteningError, TighteningRule};
use crate::eq13_chi_squared::alpha;

/// The rule of [`super::Tightening::Individual`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Individual;

impl TighteningRule for Individual {
    fn kappa(&self, level: &Level, _rows: usize) -> Result<f64, TighteningError> {
        kappa(level.P)
    }

    fn confidence(&self, _N_p: usize, _dof: usize, kappa: f64, _rows: usize) -> f64 {
        (1.0 - upper_tail(kappa.max(0.0))).clamp(0.0, 1.0)
    }
}

/// `κ = Φ⁻¹(P)`.
///
/// # Errors
/// [`TighteningError::Chance`] unless `0 < P < 1`.
///
/// # Example
/// ```
/// // Φ⁻¹(0.999) = 3.090232 (Abramowitz & Stegun, Table 26.5).
/// let k = ccmpc::ext_tightening::individual::kappa(0.999).unwrap();
/// assert!((k - 3.090_232).abs() < 1e-6);
/// ```
pub fn kappa(P: f64) -> Result<f64, TighteningError> {
    // Validates P ∈ (0, 1). Then 1 − P is exact for P ≥ ½ (Sterbenz);
    // below, upper_quantile works on the other tail.
    alpha(1, P)?;
    Ok(upper_quantile(1.0 - P)?)
}

/// Computes the policy's bound `b` for `rows`.
///
/// # Errors
/// As [`kappa`].
pub fn bound(rows: &RowMoments, P: f64) -> Result<DVector<f64>, TighteningError> {
    Ok(rows.bound_uniform(kappa(P)?))
}
