//! Tests of the filter DARE solver: closed forms of scalar problems and
//! the documented errors.

use super::*;
use approx::assert_relative_eq;
use nalgebra::DVector;

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// Positive root of c² p² + (r − q c² − a² r) p − q r = 0, the scalar DARE
/// multiplied out by (c² p + r) (hand derivation).
fn scalar_dare(a: f64, c: f64, q: f64, r: f64) -> f64 {
    let b = r - q * c * c - a * a * r;
    (-b + (b * b + 4.0 * c * c * q * r).sqrt()) / (2.0 * c * c)
}

#[test]
fn scalar_cases_match_the_closed_form() {
    for &(a, c, q, r) in &[
        (2.0, 1.0, 1.0, 1.0),
        (0.5, 2.0, 0.1, 3.0),
        (-1.3, 0.7, 5.0, 0.2),
        (1.0, 1.0, 1e-3, 1.0),
        (0.0, 1.0, 1.0, 1.0),
    ] {
        let sol = solve_filter_dare(&scalar(a), &scalar(c), &scalar(q), &scalar(r)).unwrap();
        assert_relative_eq!(sol.P[(0, 0)], scalar_dare(a, c, q, r), max_relative = 1e-12);
        assert!(sol.relative_residual < 1e-13);
    }
}

#[test]
fn stable_system_with_zero_q_has_zero_solution() {
    // Q = 0 and ρ(A) < 1: P = 0 is the stabilising solution (A − 0·C stable).
    let A = DMatrix::from_diagonal(&DVector::from_row_slice(&[0.5, -0.2]));
    let C = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    let sol = solve_filter_dare(&A, &C, &DMatrix::zeros(2, 2), &scalar(1.0)).unwrap();
    assert!(sol.P.amax() < 1e-300);
}

#[test]
fn undetectable_unstable_mode_is_an_error() {
    // Mode 2 of A = diag(2, 0.5) is unstable and invisible to C = [0 1]:
    // no gain can stabilise it.
    let A = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, 0.5]));
    let C = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let err = solve_filter_dare(&A, &C, &DMatrix::identity(2, 2), &scalar(1.0)).unwrap_err();
    assert!(
        matches!(
            err,
            DareError::NotConverged { .. }
                | DareError::Breakdown { .. }
                | DareError::NotStabilising { .. }
        ),
        "{err}"
    );
}

#[test]
fn bad_weights_are_rejected_with_their_values() {
    let A = DMatrix::identity(2, 2);
    let C = DMatrix::identity(2, 2);
    let Q = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, -0.5]));
    let err = solve_filter_dare(&A, &C, &Q, &DMatrix::identity(2, 2)).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("Q is not positive semidefinite: smallest eigenvalue -5e-1"),
        "{err}"
    );
    let R = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 0.0]));
    let err = solve_filter_dare(&A, &C, &DMatrix::identity(2, 2), &R).unwrap_err();
    assert!(
        err.to_string().starts_with("R is not positive definite"),
        "{err}"
    );
    let err =
        solve_filter_dare(&A, &C, &DMatrix::identity(3, 3), &DMatrix::identity(2, 2)).unwrap_err();
    assert_eq!(err.to_string(), "Q is 3×3, expected 2×2");
}
