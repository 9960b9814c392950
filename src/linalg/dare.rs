//! Discrete algebraic Riccati equation (filter form), solved by the
//! structured doubling algorithm.
//!
//! $$ P = A P A^\top - A P C^\top (C P C^\top + R)^{-1} C P A^\top + Q , $$
//!
//! whose stabilising solution gives the steady-state Kalman predictor gain
//! `L = A P Cᵀ (C P Cᵀ + R)⁻¹` of the observer (3) (see
//! [`crate::eq03_observer`]).

use nalgebra::DMatrix;
use thiserror::Error;

use crate::linalg::stein::smith_doubling;
use crate::linalg::{
    check_finite, check_shape, check_square, check_symmetric, cholesky_certificate,
    spectral_radius, symmetrize, InputError, Num,
};
use crate::prec::{
    DARE_RESIDUAL_REL, DOUBLING_MAX_ITER, DOUBLING_STEP_REL, PD_MARGIN_FACTOR, STABILITY_MARGIN,
};

/// Most Newton (Hewer) polishing steps after the doubling.
const MAX_NEWTON_STEPS: usize = 3;

/// The stabilising solution of the filter DARE and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct DareSolution {
    /// The stabilising solution `P = Pᵀ ⪰ 0`.
    pub P: DMatrix<f64>,
    /// `‖R(P)‖_F / max(1, ‖P‖_F)` with `R(P)` the DARE residual (see [`dare_residual`]).
    pub relative_residual: f64,
    /// Doubling steps taken.
    pub iterations: usize,
    /// Newton (Hewer) polishing steps accepted after the doubling.
    pub newton_steps: usize,
}

/// Why the filter DARE could not be solved.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum DareError {
    /// A matrix is malformed (shape, NaN, symmetry, `R` not `≻ 0`).
    #[error(transparent)]
    Input(#[from] InputError),
    /// `Q` has a negative eigenvalue beyond rounding.
    #[error(
        "Q is not positive semidefinite: smallest eigenvalue {min_eigenvalue}, \
         required ≥ −{tolerance}",
        min_eigenvalue = Num(*min_eigenvalue),
        tolerance = Num(*tolerance)
    )]
    QNotPositiveSemidefinite {
        /// Smallest eigenvalue of `Q`.
        min_eigenvalue: f64,
        /// The rounding allowance `c · n · ε · ‖Q‖₂`.
        tolerance: f64,
    },
    /// `I + G_k H_k` became singular or an iterate non-finite (no stabilising
    /// solution, or numerically too hard).
    #[error("structured doubling broke down at step {iteration}: {reason}")]
    Breakdown {
        /// The doubling step at which it happened.
        iteration: usize,
        /// What happened.
        reason: String,
    },
    /// The doubling did not settle within the iteration cap (typically
    /// `(A, C)` not detectable or `(A, Q^{1/2})` not stabilisable).
    #[error(
        "structured doubling did not converge in {iterations} steps \
         (last relative change {relative_change}); is (A, C) detectable and (A, Q^½) stabilisable?",
        relative_change = Num(*relative_change)
    )]
    NotConverged {
        /// Steps taken.
        iterations: usize,
        /// Last relative change of `H_k`.
        relative_change: f64,
    },
    /// The solution found does not stabilise `A − L C`.
    #[error(
        "the Riccati solution is not stabilising: A − L C has spectral radius {spectral_radius}, \
         expected < 1 − {gap}",
        spectral_radius = Num(*spectral_radius),
        gap = Num(1.0 - *margin)
    )]
    NotStabilising {
        /// `ρ(A − L C)`.
        spectral_radius: f64,
        /// [`STABILITY_MARGIN`].
        margin: f64,
    },
    /// The residual of the final iterate is too large.
    #[error(
        "DARE relative residual {relative_residual} exceeds {tolerance}",
        relative_residual = Num(*relative_residual),
        tolerance = Num(*tolerance)
    )]
    Residual {
        /// The relative residual reached.
        relative_residual: f64,
        /// [`DARE_RESIDUAL_REL`].
        tolerance: f64,
    },
}

/// `S⁻¹ C P Aᵀ` (`S = C P Cᵀ + R`), the predictor gain's transpose.
fn gain_transpose(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    R: &DMatrix<f64>,
    P: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let CP = C * P;
    let S = symmetrize(&(&CP * C.transpose() + R));
    let CPAt = &CP * A.transpose();
    let Z = S.cholesky()?.solve(&CPAt);
    Some((Z, CPAt))
}

/// Steady-state Kalman predictor gain `L = A P Cᵀ (C P Cᵀ + R)⁻¹` for a given `P`.
///
/// The innovation gain of the predictor form (3); MATLAB's `dlqe` returns the
/// filter gain `M = P Cᵀ (C P Cᵀ + R)⁻¹`, and `L = A M` (`docs/errata.md#c3`).
///
/// # Errors
/// [`DareError::Input`] for mismatched shapes or `C P Cᵀ + R` not `≻ 0`.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::linalg::dare::predictor_gain;
/// let one = DMatrix::from_element(1, 1, 1.0);
/// // a = 2, c = 1, r = 1, p = 3: L = 2 · 3 / (3 + 1) = 1.5.
/// let l = predictor_gain(&(&one * 2.0), &one, &one, &(&one * 3.0)).unwrap();
/// assert!((l[(0, 0)] - 1.5).abs() < 1e-15);
/// ```
pub fn predictor_gain(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    R: &DMatrix<f64>,
    P: &DMatrix<f64>,
) -> Result<DMatrix<f64>, DareError> {
    check_square("A", A)?;
    let n = A.nrows();
    check_shape("C", C, C.nrows(), n)?;
    let p = C.nrows();
    check_shape("R", R, p, p)?;
    check_shape("P", P, n, n)?;
    let not_pd = || {
        let S = symmetrize(&(C * P * C.transpose() + R));
        match cholesky_certificate("C P Cᵀ + R", &S) {
            Err(e) => DareError::Input(e),
            Ok(_) => DareError::Breakdown {
                iteration: 0,
                reason: "Cholesky factorisation of C P Cᵀ + R failed".to_owned(),
            },
        }
    };
    let (Z, _) = gain_transpose(A, C, R, P).ok_or_else(not_pd)?;
    Ok(Z.transpose())
}

/// Relative residual `‖A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q − P‖_F / max(1, ‖P‖_F)`.
///
/// `+∞` if `C P Cᵀ + R` has no Cholesky factor.
#[must_use]
pub fn dare_residual(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    Q: &DMatrix<f64>,
    R: &DMatrix<f64>,
    P: &DMatrix<f64>,
) -> f64 {
    match residual_matrix(A, C, Q, R, P) {
        Some(res) => res.norm() / P.norm().max(1.0),
        None => f64::INFINITY,
    }
}

/// The residual matrix `𝓡(P)` (under the norm in [`dare_residual`]); `None`
/// if `C P Cᵀ + R` has no Cholesky factor.
fn residual_matrix(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    Q: &DMatrix<f64>,
    R: &DMatrix<f64>,
    P: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let (Z, CPAt) = gain_transpose(A, C, R, P)?;
    let mut res = Q - P;
    res.quadform_tr(1.0, A, P, 1.0);
    res.gemm_tr(-1.0, &CPAt, &Z, 1.0);
    Some(symmetrize(&res))
}

/// Solves the filter DARE for its stabilising solution.
///
/// $$ P = A P A^\top - A P C^\top (C P C^\top + R)^{-1} C P A^\top + Q $$
///
/// by the structured doubling algorithm (SDA; Chu, Fan, Lin & Wang, 2004,
/// *Linear Algebra Appl.* 396) on the dual equation, polished by at most
/// three Newton (Hewer, 1971) steps, each kept unless it raises the
/// residual (the iteration: `docs/solvers.md#the-riccati-equation`). The
/// answer is accepted only if `ρ(A − L C) <` [`STABILITY_MARGIN`] and the
/// relative residual is at most [`DARE_RESIDUAL_REL`].
///
/// # Errors
/// [`DareError::Input`] (shapes, no state or output: [`InputError::Empty`],
/// non-finite entries, asymmetric `Q` or `R`, `R` not `≻ 0`);
/// [`DareError::QNotPositiveSemidefinite`]; [`DareError::Breakdown`],
/// [`DareError::NotConverged`], [`DareError::NotStabilising`],
/// [`DareError::Residual`].
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::linalg::dare::solve_filter_dare;
/// // Scalar a = 2, c = 1, q = 1, r = 1: p² − 4p − 1 = 0, p = 2 + √5.
/// let one = DMatrix::from_element(1, 1, 1.0);
/// let sol = solve_filter_dare(&(&one * 2.0), &one, &one, &one).unwrap();
/// assert!((sol.P[(0, 0)] - (2.0 + 5f64.sqrt())).abs() < 1e-13);
/// assert!(sol.relative_residual < 1e-14);
/// ```
pub fn solve_filter_dare(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    Q: &DMatrix<f64>,
    R: &DMatrix<f64>,
) -> Result<DareSolution, DareError> {
    check_square("A", A)?;
    let n = A.nrows();
    check_shape("C", C, C.nrows(), n)?;
    let p = C.nrows();
    check_shape("Q", Q, n, n)?;
    check_shape("R", R, p, p)?;
    // nalgebra's eigensolvers and `quadform_tr` panic on 0×0 matrices.
    for (name, rows, cols, expected) in [
        ("A", n, n, "at least one state"),
        ("C", p, n, "at least one output"),
    ] {
        if rows == 0 {
            return Err(InputError::Empty {
                name: name.to_owned(),
                rows,
                cols,
                expected: expected.to_owned(),
            }
            .into());
        }
    }
    check_finite("A", A)?;
    check_finite("C", C)?;
    check_finite("Q", Q)?;
    check_symmetric("Q", Q)?;
    let Q = symmetrize(Q);
    let R_cert = cholesky_certificate("R", R)?;
    let R = symmetrize(R);
    let eig = Q.clone().symmetric_eigenvalues();
    let min_eigenvalue = eig.min();
    let tolerance = PD_MARGIN_FACTOR * n as f64 * f64::EPSILON * eig.amax();
    if min_eigenvalue < -tolerance {
        return Err(DareError::QNotPositiveSemidefinite {
            min_eigenvalue,
            tolerance,
        });
    }

    // G₀ = Cᵀ R⁻¹ C = (L_R⁻¹ C)ᵀ (L_R⁻¹ C) with R = L_R L_Rᵀ.
    let W_R = R_cert
        .cholesky_factor
        .solve_lower_triangular(C)
        .ok_or_else(|| DareError::Breakdown {
            iteration: 0,
            reason: "triangular solve with the Cholesky factor of R failed".to_owned(),
        })?;
    let mut Ak = A.transpose();
    let mut G = W_R.tr_mul(&W_R);
    let mut H = Q.clone();
    let identity = DMatrix::<f64>::identity(n, n);
    let mut rhs = DMatrix::zeros(n, 2 * n);
    let mut iterations = 0;
    let mut relative_change = f64::INFINITY;
    let mut converged = false;
    while iterations < DOUBLING_MAX_ITER {
        iterations += 1;
        let W = &identity + &G * &H;
        rhs.view_mut((0, 0), (n, n)).copy_from(&Ak);
        rhs.view_mut((0, n), (n, n)).copy_from(&G);
        let Y = W.lu().solve(&rhs).ok_or_else(|| DareError::Breakdown {
            iteration: iterations,
            reason: "I + G_k H_k is singular".to_owned(),
        })?;
        let Y_A = Y.view((0, 0), (n, n));
        let Y_G = Y.view((0, n), (n, n));
        let G_next = symmetrize(&(&G + &Ak * Y_G * Ak.transpose()));
        let H_step = Ak.tr_mul(&H) * Y_A;
        let H_next = symmetrize(&(&H + &H_step));
        let A_next = &Ak * Y_A;
        let scale = H_next.norm();
        relative_change = if scale > 0.0 {
            (&H_next - &H).norm() / scale
        } else {
            0.0
        };
        if !(relative_change.is_finite() && G_next.iter().all(|v| v.is_finite())) {
            return Err(DareError::Breakdown {
                iteration: iterations,
                reason: "an iterate is not finite".to_owned(),
            });
        }
        Ak = A_next;
        G = G_next;
        H = H_next;
        if relative_change <= DOUBLING_STEP_REL {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(DareError::NotConverged {
            iterations,
            relative_change,
        });
    }

    let (P, relative_residual, newton_steps) = polish(A, C, &Q, &R, H);
    let L = predictor_gain(A, C, &R, &P)?;
    let A_L = A - &L * C;
    let rho = spectral_radius("A_L", &A_L)?;
    accept(rho, relative_residual)?;
    Ok(DareSolution {
        P,
        relative_residual,
        iterations,
        newton_steps,
    })
}

/// Runs the Newton polish of [`solve_filter_dare`] from `P`, returning the last
/// kept `P`, its relative residual and the steps kept.
fn polish(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    Q: &DMatrix<f64>,
    R: &DMatrix<f64>,
    mut P: DMatrix<f64>,
) -> (DMatrix<f64>, f64, usize) {
    // Stops at residual ≤ ε, or at the first step that fails or raises it.
    let mut relative_residual = dare_residual(A, C, Q, R, &P);
    let mut newton_steps = 0;
    for _ in 0..MAX_NEWTON_STEPS {
        if relative_residual <= f64::EPSILON {
            break;
        }
        let Some(candidate) = newton_step(A, C, Q, R, &P) else {
            break;
        };
        let candidate_residual = dare_residual(A, C, Q, R, &candidate);
        if candidate_residual <= relative_residual {
            P = candidate;
            relative_residual = candidate_residual;
            newton_steps += 1;
        } else {
            break;
        }
    }
    (P, relative_residual, newton_steps)
}

/// Applies [`solve_filter_dare`]'s acceptance test, stability first; a NaN
/// passes neither.
fn accept(rho: f64, relative_residual: f64) -> Result<(), DareError> {
    if rho.is_nan() || rho >= STABILITY_MARGIN {
        return Err(DareError::NotStabilising {
            spectral_radius: rho,
            margin: STABILITY_MARGIN,
        });
    }
    if relative_residual.is_nan() || relative_residual > DARE_RESIDUAL_REL {
        return Err(DareError::Residual {
            relative_residual,
            tolerance: DARE_RESIDUAL_REL,
        });
    }
    Ok(())
}

/// One Newton (Hewer) step in correction form: `P + E` with
/// `E = A_L E A_Lᵀ + 𝓡(P)`, `A_L = A − L C` for `P`'s gain (`𝓡`'s derivative at
/// `P` is `E ↦ A_L E A_Lᵀ − E`); `None` if `A_L` is not stable or the doubling
/// fails.
fn newton_step(
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
    Q: &DMatrix<f64>,
    R: &DMatrix<f64>,
    P: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let (Z, _) = gain_transpose(A, C, R, P)?;
    let A_L = A - Z.transpose() * C;
    let rho = spectral_radius("A_L", &A_L).ok()?;
    if rho.is_nan() || rho >= STABILITY_MARGIN {
        return None;
    }
    let res = residual_matrix(A, C, Q, R, P)?;
    // The small correction keeps `P`'s small eigenvalues accurate; its Stein
    // residual is not checked: the caller judges the DARE residual.
    let E = smith_doubling(&A_L, &res).ok()?;
    Some(symmetrize(&(P + E)))
}

#[cfg(test)]
#[path = "dare_tests.rs"]
mod tests;
