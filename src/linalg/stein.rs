//! Stein (discrete Lyapunov) equation `X = A X Aᵀ + Q`, by Smith's doubling.
//!
//! $$ X = A X A^\top + Q, \qquad \rho(A) < 1, \qquad
//!    X = \sum\_{j \ge 0} A^j Q A^{j\top} . $$
//!
//! Used for the steady-state error covariance of Proposition 1 and the
//! Riccati solver's Newton polish.

use nalgebra::DMatrix;
use thiserror::Error;

use crate::linalg::{check_finite, check_shape, check_square, check_symmetric, spectral_radius};
use crate::linalg::{symmetrize, InputError, Num};
use crate::prec::{DOUBLING_MAX_ITER, DOUBLING_STEP_REL, STABILITY_MARGIN, STEIN_RESIDUAL_REL};

/// Why the Stein equation could not be solved.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SteinError {
    /// `A` or `Q` is malformed.
    #[error(transparent)]
    Input(#[from] InputError),
    /// `ρ(A) ≥` [`STABILITY_MARGIN`]: `A` is not (numerically) stable.
    #[error(
        "A has spectral radius {spectral_radius}, expected < 1 − {gap} for the Stein equation",
        spectral_radius = Num(*spectral_radius),
        gap = Num(1.0 - *margin)
    )]
    NotStable {
        /// `ρ(A)` as computed.
        spectral_radius: f64,
        /// [`STABILITY_MARGIN`].
        margin: f64,
    },
    /// The doubling iteration did not settle within [`DOUBLING_MAX_ITER`] steps.
    #[error(
        "Smith doubling did not converge in {iterations} steps (last relative change {relative_change})",
        relative_change = Num(*relative_change)
    )]
    NotConverged {
        /// Steps taken.
        iterations: usize,
        /// Last relative change of the iterate.
        relative_change: f64,
    },
    /// The converged iterate does not satisfy the equation to tolerance.
    #[error(
        "Stein residual ‖X − A X Aᵀ − Q‖_F / max(1, ‖X‖_F) = {relative_residual} exceeds {tolerance}",
        relative_residual = Num(*relative_residual),
        tolerance = Num(*tolerance)
    )]
    Residual {
        /// The relative residual reached.
        relative_residual: f64,
        /// [`STEIN_RESIDUAL_REL`].
        tolerance: f64,
    },
}

/// Relative residual `‖X − A X Aᵀ − Q‖_F / max(1, ‖X‖_F)` of a candidate solution.
#[must_use]
pub fn stein_residual(A: &DMatrix<f64>, Q: &DMatrix<f64>, X: &DMatrix<f64>) -> f64 {
    let mut R = X - Q;
    R.quadform_tr(-1.0, A, X, 1.0);
    R.norm() / X.norm().max(1.0)
}

/// Smith's doubling without input checks or residual test: the sum
/// `Σ_{j<2^k} A^j Q A^{jᵀ}` once its increment is at rounding level.
///
/// # Errors
/// [`SteinError::NotConverged`] if the increment does not settle within
/// [`DOUBLING_MAX_ITER`] steps or overflows.
pub(crate) fn smith_doubling(
    A: &DMatrix<f64>,
    Q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, SteinError> {
    let n = A.nrows();
    let mut X = symmetrize(Q);
    let mut Ak = A.clone();
    let mut increment = DMatrix::zeros(n, n);
    let mut relative_change = f64::INFINITY;
    for iteration in 1..=DOUBLING_MAX_ITER {
        increment.quadform_tr(1.0, &Ak, &X, 0.0);
        X += &increment;
        X = symmetrize(&X);
        let scale = X.norm();
        relative_change = if scale > 0.0 {
            increment.norm() / scale
        } else {
            0.0
        };
        if !scale.is_finite() || !relative_change.is_finite() {
            return Err(SteinError::NotConverged {
                iterations: iteration,
                relative_change,
            });
        }
        if relative_change <= DOUBLING_STEP_REL {
            return Ok(X);
        }
        Ak = &Ak * &Ak;
    }
    Err(SteinError::NotConverged {
        iterations: DOUBLING_MAX_ITER,
        relative_change,
    })
}

/// Solves the Stein equation `X = A X Aᵀ + Q` for a stable `A` and symmetric `Q`.
///
/// Smith's doubling (Smith, 1968, *SIAM J. Appl. Math.* 16(1)):
///
/// $$ X\_0 = Q,\\; A\_0 = A, \qquad X\_{k+1} = X\_k + A\_k X\_k A\_k^\top,\\; A\_{k+1} = A\_k^2, $$
///
/// so that `X_k = Σ_{j<2^k} A^j Q A^{jᵀ}`, stopped at [`DOUBLING_STEP_REL`] and
/// accepted if the relative residual is at most [`STEIN_RESIDUAL_REL`]. `X` is
/// symmetric, and `⪰ 0` when `Q ⪰ 0`.
///
/// # Errors
/// [`SteinError::Input`] (`A` not square, `Q` not its size, non-finite or
/// asymmetric); [`SteinError::NotStable`]; [`SteinError::NotConverged`];
/// [`SteinError::Residual`].
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::linalg::stein::solve_stein;
/// // Scalar: x = a² x + q  ⇒  x = q / (1 − a²).
/// let x = solve_stein(&DMatrix::from_element(1, 1, 0.5), &DMatrix::from_element(1, 1, 3.0)).unwrap();
/// assert!((x[(0, 0)] - 4.0).abs() < 1e-14);
/// ```
pub fn solve_stein(A: &DMatrix<f64>, Q: &DMatrix<f64>) -> Result<DMatrix<f64>, SteinError> {
    check_square("A", A)?;
    let n = A.nrows();
    check_shape("Q", Q, n, n)?;
    check_finite("A", A)?;
    check_finite("Q", Q)?;
    check_symmetric("Q", Q)?;
    let rho = spectral_radius("A", A)?;
    if rho >= STABILITY_MARGIN {
        return Err(SteinError::NotStable {
            spectral_radius: rho,
            margin: STABILITY_MARGIN,
        });
    }
    let mut X = smith_doubling(A, Q)?;
    let mut relative_residual = stein_residual(A, Q, &X);
    // Iterative refinement: the correction D solves D = A D Aᵀ + R with the
    // residual R = A X Aᵀ + Q − X, the same (linear) equation, so one or
    // two passes bring a near-marginally stable case down to rounding.
    for _ in 0..2 {
        if relative_residual <= STEIN_RESIDUAL_REL * 1e-3 {
            break;
        }
        let mut R = Q - &X;
        R.quadform_tr(1.0, A, &X, 1.0);
        let R = crate::linalg::symmetrize(&R);
        let D = smith_doubling(A, &R)?;
        let candidate = crate::linalg::symmetrize(&(&X + D));
        let r = stein_residual(A, Q, &candidate);
        if r <= relative_residual {
            X = candidate;
            relative_residual = r;
        } else {
            break;
        }
    }
    if relative_residual <= STEIN_RESIDUAL_REL {
        Ok(X)
    } else {
        Err(SteinError::Residual {
            relative_residual,
            tolerance: STEIN_RESIDUAL_REL,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::DVector;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_residual_is_relative_to_the_candidate() {
        // The residual of a candidate, by hand: for `a = ½`, `q = 3` the
        // solution `x = 4` has residual 0, `x = 0` has `|0 − 0 − 3| / 1 = 3`,
        // and `x = 8` has `|8 − 2 − 3| / 8 = 3/8`.
        let (a, q) = (
            DMatrix::from_element(1, 1, 0.5),
            DMatrix::from_element(1, 1, 3.0),
        );
        let r = |x: f64| stein_residual(&a, &q, &DMatrix::from_element(1, 1, x));
        assert!(r(4.0).abs() < 1e-15);
        assert!((r(0.0) - 3.0).abs() < 1e-15);
        assert!((r(8.0) - 0.375).abs() < 1e-15);
    }

    #[test]
    fn diagonal_case_matches_closed_form() {
        // X_ij = Q_ij / (1 − a_i a_j) for diagonal A (sum of the geometric series).
        let a = [0.9, -0.5, 0.1];
        let A = DMatrix::from_diagonal(&DVector::from_row_slice(&a));
        let Q = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.1, 0.5, 1.0, 0.3, 0.1, 0.3, 4.0]);
        let X = solve_stein(&A, &Q).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert_relative_eq!(
                    X[(i, j)],
                    Q[(i, j)] / (1.0 - a[i] * a[j]),
                    max_relative = 1e-13
                );
            }
        }
    }

    #[test]
    fn agrees_with_the_kronecker_linear_solve() {
        // Independent route: vec(X) = (I − A ⊗ A)⁻¹ vec(Q) (column-major vec),
        // solved by LU, for random stable non-normal A with n ≤ 5.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for n in 1..=5 {
            let mut A = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let rho = spectral_radius("A", &A).unwrap();
            A *= 0.95 / rho.max(1e-3);
            let G = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let Q = &G * G.transpose();
            let X = solve_stein(&A, &Q).unwrap();
            let K = DMatrix::identity(n * n, n * n) - A.kronecker(&A);
            let vecQ = DVector::from_column_slice(Q.as_slice());
            let vecX = K.lu().solve(&vecQ).unwrap();
            let X_ref = DMatrix::from_column_slice(n, n, vecX.as_slice());
            assert_relative_eq!(X, X_ref, epsilon = 1e-10 * X_ref.amax().max(1.0));
            assert!(stein_residual(&A, &Q, &X) < 1e-13);
        }
    }

    #[test]
    fn a_zero_right_hand_side_gives_zero() {
        // `Q = 0` has the solution `X = 0`; the relative change of a zero
        // iterate is taken as 0, not `0 / 0`.
        let A = DMatrix::from_row_slice(2, 2, &[0.5, 0.3, -0.2, 0.4]);
        let Z = DMatrix::zeros(2, 2);
        assert_eq!(smith_doubling(&A, &Z).unwrap(), Z);
        assert_eq!(solve_stein(&A, &Z).unwrap(), Z);
    }

    #[test]
    fn the_doubling_stops_independently_of_the_scale_of_q() {
        // The solution is linear in `Q`, so the doubling's stopping rule must
        // not depend on `Q`'s units: scaling `Q` by `1e-13` or `1e13` scales
        // the sum by the same factor, to rounding.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut A = DMatrix::from_fn(3, 3, |_, _| rng.random_range(-1.0..1.0));
        A *= 0.95 / spectral_radius("A", &A).unwrap();
        let G = DMatrix::from_fn(3, 3, |_, _| rng.random_range(-1.0..1.0));
        let Q = &G * G.transpose();
        let X = smith_doubling(&A, &Q).unwrap();
        for c in [1e-13, 1e13] {
            let Xc = smith_doubling(&A, &(&Q * c)).unwrap();
            assert_relative_eq!(Xc / c, X, max_relative = 1e-12);
        }
    }

    #[test]
    fn an_overflowing_sum_is_refused_not_truncated() {
        // Near the top of the `f64` range the answer is either refused or
        // right, never a partial sum: `x = 0.81 x + q` has `x = q / 0.19`. For
        // `q = 1e308` that is beyond the largest `f64` and must be refused; for
        // `q = 1e154` it is representable but the square in its Frobenius norm
        // is not, so the doubling cannot measure its change and refuses too.
        for q in [1e154, 1e308] {
            let (a, q_m) = (
                DMatrix::from_element(1, 1, 0.9),
                DMatrix::from_element(1, 1, q),
            );
            let exact = q / 0.19;
            let doubled = smith_doubling(&a, &q_m);
            let solved = solve_stein(&a, &q_m);
            for (route, result) in [("doubling", doubled), ("solve", solved)] {
                match result {
                    Ok(x) => {
                        assert!(exact.is_finite(), "{route}, q = {q}: returned {x}");
                        assert_relative_eq!(x[(0, 0)], exact, max_relative = 1e-13);
                    }
                    Err(SteinError::NotConverged { .. }) => {}
                    Err(e) => panic!("{route}, q = {q}: {e}"),
                }
            }
        }
    }

    #[test]
    fn unstable_a_is_rejected_with_its_radius() {
        let A = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.5, 0.2]));
        let err = solve_stein(&A, &DMatrix::identity(2, 2)).unwrap_err();
        assert!(matches!(err, SteinError::NotStable { .. }));
        assert!(
            err.to_string().starts_with("A has spectral radius 1.5"),
            "{err}"
        );
    }

    #[test]
    fn malformed_q_is_rejected() {
        let A = DMatrix::identity(2, 2) * 0.5;
        let err = solve_stein(&A, &DMatrix::identity(3, 3)).unwrap_err();
        assert_eq!(err.to_string(), "Q is 3×3, expected 2×2");
        let Q = DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.0, 1.0]);
        assert!(solve_stein(&A, &Q)
            .unwrap_err()
            .to_string()
            .starts_with("Q is not symmetric"));
    }
}
