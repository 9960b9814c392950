// Tests of the filter DARE solver against closed forms and independent
// computations, under a change of units, and for the documented errors.

use super::*;
use approx::assert_relative_eq;
use nalgebra::DVector;

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

// Positive root of c² p² + (r − q c² − a² r) p − q r = 0 (the scalar DARE
// times c² p + r).
fn scalar_dare(a: f64, c: f64, q: f64, r: f64) -> f64 {
    let b = r - q * c * c - a * a * r;
    (-b + (b * b + 4.0 * c * c * q * r).sqrt()) / (2.0 * c * c)
}

// The scalar Riccati residual `r(p) = a² p − (a p c)² / (c² p + r) + q − p
// = a² r p / (c² p + r) + q − p`.
fn scalar_residual(a: f64, c: f64, q: f64, r: f64, p: f64) -> f64 {
    a * a * r * p / (c * c * p + r) + q - p
}

// A coupled problem: `A` (3×3) unstable, `Q`, `R` full.
fn coupled_problem() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let A = DMatrix::from_row_slice(3, 3, &[0.9, 0.5, 0.0, -0.2, 1.1, 0.3, 0.1, 0.0, 0.7]);
    let C = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.5, 0.0, 1.0, -0.3]);
    let Q = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.1, 0.5, 1.0, 0.2, 0.1, 0.2, 0.5]);
    let R = DMatrix::from_row_slice(2, 2, &[1.0, 0.3, 0.3, 2.0]);
    (A, C, Q, R)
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
fn a_zero_gives_p_equal_to_q_after_one_doubling_step() {
    // With `A = 0` the DARE reads `P = Q`: the first doubling step leaves
    // `H₁ = Q + 𝒜₀ᵀ Q (I + G₀ Q)⁻¹ 𝒜₀ = Q` exactly, so the change and the
    // residual are 0 after one step and no Newton step is tried.
    let Q = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
    let C = DMatrix::from_row_slice(1, 2, &[1.0, -0.3]);
    let sol = solve_filter_dare(&DMatrix::zeros(2, 2), &C, &Q, &scalar(0.7)).unwrap();
    let expected = DareSolution {
        P: Q,
        relative_residual: 0.0,
        iterations: 1,
        newton_steps: 0,
    };
    assert_eq!(sol, expected);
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
fn a_marginal_mode_no_output_sees_reaches_the_iteration_cap() {
    // `a = ±1`, `c = 0`, `q = 1`: a mode on the unit circle that no output
    // sees. By hand, `G₀ = 0` so `G_k = 0`, `𝒜_k = a^{2^k} = 1` and
    // `H_{k+1} = 2 H_k`: the relative change is exactly `1/2` at every step and
    // `H_64 = 2⁶⁴` is still finite, so the doubling stops at the cap and says so.
    for a in [1.0, -1.0] {
        let err =
            solve_filter_dare(&scalar(a), &scalar(0.0), &scalar(1.0), &scalar(1.0)).unwrap_err();
        let expected = DareError::NotConverged {
            iterations: DOUBLING_MAX_ITER,
            relative_change: 0.5,
        };
        assert_eq!(err, expected, "a = {a}");
    }
}

#[test]
fn a_solution_that_does_not_stabilise_is_refused() {
    // `a = 1.5`, `c = 0`, `q = 0`: `p = a² p` has the one solution `p = 0`
    // (hand derivation), reached exactly (the doubling changes nothing), but
    // its gain is `0` and `A − L C = 1.5` is unstable: refused with that radius.
    let err =
        solve_filter_dare(&scalar(1.5), &scalar(0.0), &scalar(0.0), &scalar(1.0)).unwrap_err();
    let expected = DareError::NotStabilising {
        spectral_radius: 1.5,
        margin: STABILITY_MARGIN,
    };
    assert_eq!(err, expected);
}

#[test]
fn acceptance_is_rho_below_the_margin_and_residual_at_most_the_tolerance() {
    // The documented acceptance rule at its boundaries: `ρ(A − L C)` strictly
    // below [`STABILITY_MARGIN`], the relative residual at most
    // [`DARE_RESIDUAL_REL`] (equal is accepted, one float above is not), a NaN
    // passing neither, and the stability test first.
    let residual_error = |relative_residual| DareError::Residual {
        relative_residual,
        tolerance: DARE_RESIDUAL_REL,
    };
    let stability_error = |spectral_radius| DareError::NotStabilising {
        spectral_radius,
        margin: STABILITY_MARGIN,
    };
    assert_eq!(accept(0.5, DARE_RESIDUAL_REL), Ok(()));
    assert_eq!(accept(STABILITY_MARGIN.next_down(), 0.0), Ok(()));
    let above = DARE_RESIDUAL_REL.next_up();
    assert_eq!(accept(0.5, above), Err(residual_error(above)));
    assert_eq!(
        accept(STABILITY_MARGIN, 0.0),
        Err(stability_error(STABILITY_MARGIN))
    );
    assert_eq!(accept(1.5, 1.0), Err(stability_error(1.5)));
    match accept(0.5, f64::NAN) {
        Err(DareError::Residual {
            relative_residual,
            tolerance,
        }) => assert!(
            relative_residual.is_nan() && tolerance.to_bits() == DARE_RESIDUAL_REL.to_bits()
        ),
        other => panic!("{other:?}"),
    }
    match accept(f64::NAN, 0.0) {
        Err(DareError::NotStabilising {
            spectral_radius, ..
        }) => {
            assert!(spectral_radius.is_nan());
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_weights_are_rejected_with_their_values() {
    let A = DMatrix::identity(2, 2);
    let C = DMatrix::identity(2, 2);
    let Q = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, -0.5]));
    let err = solve_filter_dare(&A, &C, &Q, &DMatrix::identity(2, 2)).unwrap_err();
    // The allowance `16 · 2 · ε · ‖Q‖₂` with `‖Q‖₂ = 1`.
    assert_eq!(
        err.to_string(),
        "Q is not positive semidefinite: smallest eigenvalue -0.5, required ≥ −7.10543e-15"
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

#[test]
fn empty_problems_are_refused() {
    // No state or no output is an error naming the matrix, not a panic of the
    // eigensolver.
    let z = DMatrix::<f64>::zeros(0, 0);
    let err = solve_filter_dare(&z, &z, &z, &z).unwrap_err();
    assert_eq!(err.to_string(), "A is 0×0: expected at least one state");
    let no_rows = DMatrix::<f64>::zeros(0, 1);
    let err = solve_filter_dare(&scalar(0.5), &no_rows, &scalar(1.0), &z).unwrap_err();
    assert_eq!(err.to_string(), "C is 0×1: expected at least one output");
}

#[test]
fn an_indefinite_q_reports_its_eigenvalue_and_the_allowance_at_every_scale() {
    // `Q = s · diag(1, 1, −1)`: smallest eigenvalue `−s`, and the documented
    // allowance `c · n · ε · ‖Q‖₂ = 16 · 3 · ε · s`. With `s` a power of two
    // both are exact, so they are compared exactly, at three scales (at `s = 1`
    // the allowance would not show whether it is multiplied or divided by
    // `‖Q‖₂`).
    let A = DMatrix::from_diagonal(&DVector::from_row_slice(&[0.5, 0.3, 0.2]));
    let C = DMatrix::identity(3, 3);
    for s in [2f64.powi(-20), 1.0, 2f64.powi(20)] {
        let Q = DMatrix::from_diagonal(&DVector::from_row_slice(&[s, s, -s]));
        let err = solve_filter_dare(&A, &C, &Q, &(DMatrix::identity(3, 3) * s)).unwrap_err();
        let expected = DareError::QNotPositiveSemidefinite {
            min_eigenvalue: -s,
            tolerance: PD_MARGIN_FACTOR * 3.0 * f64::EPSILON * s,
        };
        assert_eq!(err, expected, "s = {s:e}");
    }
}

#[test]
fn a_semidefinite_q_at_rounding_level_is_accepted_at_every_scale() {
    // `Q = s · diag(1, 0, −10 ε)`, `R = s I`, `A = diag(0.5, −0.8, 1.5)`,
    // `C = I`: a singular `Q` (as `Q = B Bᵀ` often is) with an eigenvalue
    // `−10 ε s` that rounding could produce, inside the allowance
    // `16 · 3 · ε · s` at every scale `s`. The problem decouples into three
    // scalar DAREs, so `P` is diagonal with the closed form of each mode
    // (`p = 0` for the stable mode without noise).
    let a = [0.5, -0.8, 1.5];
    let A = DMatrix::from_diagonal(&DVector::from_row_slice(&a));
    let C = DMatrix::identity(3, 3);
    for s in [2f64.powi(-20), 1.0, 2f64.powi(20)] {
        let q = [s, 0.0, -10.0 * f64::EPSILON * s];
        let Q = DMatrix::from_diagonal(&DVector::from_row_slice(&q));
        let sol = solve_filter_dare(&A, &C, &Q, &(DMatrix::identity(3, 3) * s)).unwrap();
        let expected = DMatrix::from_fn(3, 3, |i, j| {
            if i == j {
                scalar_dare(a[i], 1.0, q[i], s)
            } else {
                0.0
            }
        });
        assert_relative_eq!(sol.P, expected, epsilon = 1e-13 * expected.norm());
    }
}

#[test]
fn scaling_q_and_r_by_a_power_of_two_scales_p_and_keeps_the_step_count() {
    // A change of units: `Q → s Q`, `R → s R` gives `P → s P`. With `s` a
    // power of two every operation of the doubling is scaled exactly (`G_k`
    // by `1/s`, `H_k` by `s`, `𝒜_k` and `G_k H_k` unchanged, the Cholesky
    // factor of `R` by `√s`, norms by `s`), so the relative changes are the
    // same floats and the number of doubling steps is the same; the Newton
    // polish judges the residual relative to `max(1, ‖P‖)`, so `P` itself is
    // compared to rounding level only.
    let (A, C, Q, R) = coupled_problem();
    let base = solve_filter_dare(&A, &C, &Q, &R).unwrap();
    for s in [2f64.powi(-20), 2f64.powi(20), 2f64.powi(40)] {
        let sol = solve_filter_dare(&A, &C, &(&Q * s), &(&R * s)).unwrap();
        assert_eq!(sol.iterations, base.iterations, "s = {s:e}");
        assert_relative_eq!(sol.P / s, base.P, max_relative = 1e-14);
    }
}

#[test]
fn the_residual_matches_hand_values_and_the_definition() {
    // The relative residual at points where it is known by hand: `a = 2`,
    // `c = q = r = 1` gives `r(1) = 4 − 2 + 1 − 1 = 2` (normalised by
    // `max(1, 1)`), `r(3) = 12 − 9 + 1 − 3 = 1` (normalised by 3), zero to
    // rounding at the root `2 + √5` (a few `ε` times the terms `a² p ≈ 17`,
    // relative to `p ≈ 4.2`), and `+∞` where `c² p + r = −1` has no
    // Cholesky factor. A coupled problem is compared with the definition
    // evaluated through an explicit inverse of `C P Cᵀ + R`.
    let (a, c, q, r) = (scalar(2.0), scalar(1.0), scalar(1.0), scalar(1.0));
    assert_relative_eq!(
        dare_residual(&a, &c, &q, &r, &scalar(1.0)),
        2.0,
        max_relative = 1e-15
    );
    assert_relative_eq!(
        dare_residual(&a, &c, &q, &r, &scalar(3.0)),
        1.0 / 3.0,
        max_relative = 1e-15
    );
    assert!(dare_residual(&a, &c, &q, &r, &scalar(2.0 + 5f64.sqrt())) < 1e-14);
    let not_pd = dare_residual(&a, &c, &q, &r, &scalar(-2.0));
    assert!(not_pd.is_infinite() && not_pd > 0.0, "{not_pd}");

    let (A, C, Q, R) = coupled_problem();
    let P = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, -0.5, 1.0, 3.0, 0.2, -0.5, 0.2, 2.0]);
    let S_inv = (&C * &P * C.transpose() + &R).try_inverse().unwrap();
    let res = &A * &P * A.transpose() - &A * &P * C.transpose() * S_inv * &C * &P * A.transpose()
        + &Q
        - &P;
    let expected = res.norm() / P.norm();
    assert!(expected > 0.1, "P is not near the solution: {expected}");
    assert_relative_eq!(
        dare_residual(&A, &C, &Q, &R, &P),
        expected,
        max_relative = 1e-13
    );
}

#[test]
fn predictor_gain_reports_the_smallest_eigenvalue_of_c_p_ct_plus_r() {
    // `predictor_gain` refuses a `P` for which `C P Cᵀ + R` is not positive
    // definite and reports that matrix's smallest eigenvalue, by hand
    // `c² p + r = 4 · (−1) + 1 = −3` for the scalar case and
    // `[1 1] diag(−3, 1) [1 1]ᵀ + 1 = −1` for a two-state one.
    let cases = [
        (scalar(1.0), scalar(2.0), scalar(-1.0), -3.0),
        (
            DMatrix::identity(2, 2),
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            DMatrix::from_diagonal(&DVector::from_row_slice(&[-3.0, 1.0])),
            -1.0,
        ),
    ];
    for (A, C, P, expected) in cases {
        match predictor_gain(&A, &C, &scalar(1.0), &P) {
            Err(DareError::Input(InputError::NotPositiveDefinite {
                name,
                min_eigenvalue,
                ..
            })) => {
                assert_eq!(name, "C P Cᵀ + R");
                assert_relative_eq!(min_eigenvalue, expected, max_relative = 1e-15);
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn the_newton_step_is_scalar_newton_on_the_residual() {
    // In one dimension the correction-form Newton step is Newton's method on
    // the scalar residual: `E = a_L² E + r(p)` with `a_L = a − l c =
    // a r / (c² p + r)` gives `E = r(p) / (1 − a_L²) = −r(p) / r'(p)`, since
    // `r'(p) = a² r² / (c² p + r)² − 1` (hand derivation).
    for &(a, c, q, r) in &[
        (2.0, 1.0, 1.0, 1.0),
        (0.5, 2.0, 0.1, 3.0),
        (-1.3, 0.7, 5.0, 0.2),
    ] {
        let root = scalar_dare(a, c, q, r);
        for p in [0.5 * root, 0.9 * root, 1.2 * root, 3.0 * root] {
            let slope = a * a * r * r / (c * c * p + r).powi(2) - 1.0;
            let expected = p - scalar_residual(a, c, q, r, p) / slope;
            let step = newton_step(&scalar(a), &scalar(c), &scalar(q), &scalar(r), &scalar(p));
            assert_relative_eq!(step.unwrap()[(0, 0)], expected, max_relative = 1e-13);
        }
    }
}

#[test]
fn the_newton_step_solves_the_linearised_equation() {
    // The Newton step on a coupled problem against the definition solved
    // independently: `L = A P Cᵀ (C P Cᵀ + R)⁻¹` by an explicit inverse,
    // `A_L = A − L C`, the residual `𝓡(P)` written out, and
    // `(I − A_L ⊗ A_L) vec E = vec 𝓡(P)` by LU.
    let (A, C, Q, R) = coupled_problem();
    let P = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, -0.5, 1.0, 3.0, 0.2, -0.5, 0.2, 2.0]);
    let L = &A * &P * C.transpose() * (&C * &P * C.transpose() + &R).try_inverse().unwrap();
    let A_L = &A - &L * &C;
    let res = &A * &P * A.transpose() - &L * &C * &P * A.transpose() + &Q - &P;
    let K = DMatrix::identity(9, 9) - A_L.kronecker(&A_L);
    let vec_res = DVector::from_column_slice(res.as_slice());
    let vec_E = K.lu().solve(&vec_res).unwrap();
    let E = DMatrix::from_column_slice(3, 3, vec_E.as_slice());
    let expected = &P + &E;
    let step = newton_step(&A, &C, &Q, &R, &P).unwrap();
    assert_relative_eq!(step, expected, epsilon = 1e-12 * expected.norm());
}

#[test]
fn the_newton_step_refuses_an_unstable_closed_loop() {
    // `None` when `A − L C` is unstable, as documented, even where the Stein
    // solve alone would succeed: `A = diag(2, 0.5)`, `C = [0 1]`,
    // `Q = diag(0, 1)`, `P = diag(0, 1)` give `L = [0; 0.25]`,
    // `A_L = diag(2, 0.25)` and the residual `diag(0, 1/8)` (by hand), which
    // lives on the stable mode only.
    let A = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, 0.5]));
    let C = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let Q = DMatrix::from_diagonal(&DVector::from_row_slice(&[0.0, 1.0]));
    let P = Q.clone();
    let A_L = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, 0.25]));
    let res = DMatrix::from_diagonal(&DVector::from_row_slice(&[0.0, 0.125]));
    assert!(smith_doubling(&A_L, &res).is_ok());
    assert_eq!(newton_step(&A, &C, &Q, &scalar(1.0), &P), None);
}

#[test]
fn the_polish_converges_quadratically_from_a_one_percent_error() {
    // From a 1 % error the polish converges quadratically: for `a = 2`,
    // `c = q = r = 1` (root `p* = 2 + √5`) scalar Newton gives
    // `e_{k+1} ≈ p* |r''| / (2 |r'|) e_k² ≈ 0.138 e_k²` in relative terms
    // (`r' = −0.854`, `r'' = −0.0557` at `p*`, by hand), so the errors are
    // about `1.4e-5` and `2.6e-11` after one and two steps: each lowers the
    // residual, and the third is needed to reach rounding level. All three
    // steps are kept and the result is `p*` to a few units in the last place.
    let (a, c, q, r) = (scalar(2.0), scalar(1.0), scalar(1.0), scalar(1.0));
    let root = 2.0 + 5f64.sqrt();
    let (P, relative_residual, steps) = polish(&a, &c, &q, &r, scalar(1.01 * root));
    assert_eq!(steps, MAX_NEWTON_STEPS);
    assert_relative_eq!(P[(0, 0)], root, max_relative = 1e-15);
    assert!(relative_residual < 1e-15, "{relative_residual:e}");
    let recomputed = dare_residual(&a, &c, &q, &r, &P);
    assert_eq!(relative_residual.to_bits(), recomputed.to_bits());
}
