//! Eq. (17): the closed-form tightening bound `b`.
//!
//! $$ (b\_i(k))\_l = -\sqrt{\alpha\\,(M\_i)\_l\\, \Sigma\_\Xi(k)\\, (M\_i)\_l^\top} -
//!    (M\_i)\_l\\, \mu\_\Xi(k) $$
//!
//! It is the minimum of the linear function `−(M_i)_l Ξ` over the ellipsoid
//! `(Ξ − μ_Ξ)ᵀ Σ_Ξ⁻¹ (Ξ − μ_Ξ) ≤ α` of (14): with `Ξ = μ_Ξ + Σ_Ξ^{1/2} z`,
//! `‖z‖₂ ≤ √α`, Cauchy–Schwarz gives the minimum `−M_l μ_Ξ − √α ‖Σ_Ξ^{1/2}
//! M_lᵀ‖₂`, reached at `z ∝ Σ_Ξ^{1/2} M_lᵀ` (Gavilan et al., 2012, §4). The
//! paper's bold `α` in (17) is the scalar of (13) (`docs/errata.md`).
//! [`crate::eq14_bound_socp`] solves (14) numerically as an independent
//! check of this formula.

use nalgebra::{DMatrix, DVector};

use crate::linalg::{check_finite, check_finite_vec, check_shape, check_vec_len, InputError};

/// The bound `b` of Eq. (17), one entry per row of `M`, by the dense
/// formula: `q_l = M_l Σ_Ξ M_lᵀ` from the product `M Σ_Ξ`.
///
/// # Errors
/// [`InputError`] on mismatched dimensions, non-finite entries,
/// `α ≤ 0`, or a negative quadratic form `M_l Σ_Ξ M_lᵀ` (which means
/// `Σ_Ξ` is not positive semidefinite: certify it with
/// [`crate::prop2_positive_definite`] first).
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// // One row, Σ = 4 I₂, μ = 0, M = [1, 0], α = 9: b = −√(9·4) = −6.
/// let b = ccmpc::eq17_closed_form_bound::closed_form_bound(
///     &DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
///     &(DMatrix::identity(2, 2) * 4.0),
///     &DVector::zeros(2),
///     9.0,
/// ).unwrap();
/// assert!((b[0] + 6.0).abs() < 1e-12);
/// ```
pub fn closed_form_bound(
    M: &DMatrix<f64>,
    Sigma_Xi: &DMatrix<f64>,
    mu_Xi: &DVector<f64>,
    alpha: f64,
) -> Result<DVector<f64>, InputError> {
    let d = Sigma_Xi.nrows();
    check_shape("Sigma_Xi", Sigma_Xi, d, d)?;
    check_shape("M", M, M.nrows(), d)?;
    check_vec_len("mu_Xi", mu_Xi, d)?;
    check_finite("M", M)?;
    check_finite("Sigma_Xi", Sigma_Xi)?;
    check_finite_vec("mu_Xi", mu_Xi)?;
    if !(alpha > 0.0 && alpha.is_finite()) {
        return Err(InputError::OutOfRange {
            name: "alpha".to_owned(),
            value: alpha,
            expected: "(0, ∞)".to_owned(),
        });
    }
    let MS = M * Sigma_Xi;
    let mut b = -(M * mu_Xi);
    for l in 0..M.nrows() {
        let q = MS.row(l).dot(&M.row(l));
        if q < 0.0 {
            return Err(InputError::NotPositiveDefinite {
                name: "Sigma_Xi".to_owned(),
                min_eigenvalue: q / M.row(l).norm_squared(),
                margin: 0.0,
            });
        }
        b[l] -= (alpha * q).sqrt();
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn hand_derived_correlated_case() {
        // Σ = [[2, 1], [1, 2]], μ = (1, −1), α = 4, rows M₁ = (1, 1),
        // M₂ = (1, −1): M Σ Mᵀ = diag(6, 2), M μ = (0, 2), so
        // b = (−√24, −√8 − 2) (by hand).
        let M = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]);
        let S = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let mu = DVector::from_vec(vec![1.0, -1.0]);
        let b = closed_form_bound(&M, &S, &mu, 4.0).unwrap();
        assert_relative_eq!(b[0], -(24.0_f64).sqrt(), max_relative = 1e-14);
        assert_relative_eq!(b[1], -(8.0_f64).sqrt() - 2.0, max_relative = 1e-14);
    }

    #[test]
    fn an_indefinite_covariance_is_an_error_not_a_nan() {
        let M = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
        let S = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let err = closed_form_bound(&M, &S, &DVector::zeros(2), 1.0).unwrap_err();
        assert!(matches!(err, InputError::NotPositiveDefinite { .. }));
        assert!(closed_form_bound(&M, &DMatrix::identity(2, 2), &DVector::zeros(2), 0.0).is_err());
    }
}
