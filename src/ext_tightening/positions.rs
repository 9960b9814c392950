//! Extension beyond the paper: the ellipsoid over the predicted positions
//! only.
//!
//! $$ \kappa = \sqrt{\chi^2\_{2N\_p}{}^{-1}(P)}, \qquad
//!    b\_{l s + j} = -\kappa \sqrt{h\_j^\top P\_l h\_j} - h\_j^\top m\_l . $$
//!
//! **Guarantee: joint over the horizon**: the argument of (14)–(17)
//! (Gavilan et al., 2012, §4) on the `2 N_p` predicted positions `Z` of
//! [`crate::eq17_closed_form_bound::PositionRows`] instead of on `Ξ`, with
//! `2 N_p` instead of `(n + p) N_p` degrees of freedom (§4: 20 instead of
//! 60, `κ = 6.73` instead of 9.98 at `P = 0.999`); the proof, and when
//! `Σ_Z` may be singular: `docs/tightening.md#why-positions-is-joint`.

use crate::eq13_chi_squared::{alpha, ChanceError};

use super::{chi_squared_level, Level, RowMoments, TighteningError, TighteningRule};

/// The rule of [`super::Tightening::Positions`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Positions;

impl TighteningRule for Positions {
    fn kappa(&self, level: &Level, _rows: usize) -> Result<f64, TighteningError> {
        Ok(kappa(level.N_p, level.P)?)
    }

    fn confidence(&self, N_p: usize, _dof: usize, kappa: f64, _rows: usize) -> f64 {
        chi_squared_level(2 * N_p, kappa)
    }
}

/// `κ = √χ²⁻¹_{2N_p}(P)`.
///
/// # Errors
/// [`ChanceError`] unless `0 < P < 1` and `N_p ≥ 1`.
///
/// # Example
/// ```
/// // χ²⁻¹_{20}(0.999) = 45.3147 (tables print 45.315; proofs_tests/tightening.rs
/// // checks it by bisection on the closed-form χ²(20) tail).
/// let k = ccmpc::ext_tightening::positions::kappa(10, 0.999).unwrap();
/// assert!((k * k - 45.3147).abs() < 1e-4);
/// ```
pub fn kappa(N_p: usize, P: f64) -> Result<f64, ChanceError> {
    Ok(alpha(2 * N_p, P)?.sqrt())
}

/// Computes the policy's bound `b` for `rows`.
///
/// # Errors
/// As [`kappa`].
pub fn bound(rows: &RowMoments, P: f64) -> Result<nalgebra::DVector<f64>, ChanceError> {
    Ok(rows.bound_uniform(kappa(rows.N_p(), P)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn one_step_is_the_chi_squared_2_closed_form() {
        // χ²(2) is exponential of mean 2: κ² = −2 ln(1 − P) (by hand).
        for P in [0.5, 0.9, 0.999] {
            let k = kappa(1, P).unwrap();
            assert_relative_eq!(k * k, -2.0 * (-P).ln_1p(), max_relative = 1e-12);
        }
        assert!(kappa(0, 0.9).is_err());
        assert!(kappa(3, 1.0).is_err());
    }
}
