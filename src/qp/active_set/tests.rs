//! Unit tests of the dual active-set back end.

use super::*;
use approx::assert_relative_eq;

fn qp(P: DMatrix<f64>, q: &[f64], G: DMatrix<f64>, h: &[f64]) -> DenseQp {
    DenseQp {
        P,
        q: DVector::from_row_slice(q),
        G,
        h: DVector::from_row_slice(h),
    }
}

#[test]
fn one_dimensional_bound_is_hit_with_the_hand_multiplier() {
    // min x² − 6x (P = 2, q = −6) s.t. x ≤ 1: x = 1, z = −(P x + q) = 4.
    let p = qp(
        DMatrix::from_element(1, 1, 2.0),
        &[-6.0],
        DMatrix::from_element(1, 1, 1.0),
        &[1.0],
    );
    let sol = ActiveSetBackend::default().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    assert_relative_eq!(sol.x[0], 1.0, epsilon = 1e-14);
    assert_relative_eq!(sol.z[0], 4.0, epsilon = 1e-14);
    assert_relative_eq!(sol.objective, -5.0, epsilon = 1e-14);
}

#[test]
fn opposite_rows_with_negative_sum_are_infeasible() {
    // x ≤ −1 and −x ≤ −1: the second normal is −1 times the first.
    let p = qp(
        DMatrix::identity(1, 1),
        &[0.0],
        DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
        &[-1.0, -1.0],
    );
    let sol = ActiveSetBackend::default().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Infeasible);
}

#[test]
fn zero_rows_are_ignored_or_infeasible_by_the_sign_of_h() {
    let G = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 0.0]);
    let ok = qp(
        DMatrix::identity(2, 2),
        &[-3.0, 0.0],
        G.clone(),
        &[0.0, 1.0],
    );
    let sol = ActiveSetBackend::default().solve(&ok).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    assert_relative_eq!(sol.x[0], 1.0, epsilon = 1e-14);
    let bad = qp(DMatrix::identity(2, 2), &[-3.0, 0.0], G, &[-1e-3, 1.0]);
    let sol = ActiveSetBackend::default().solve(&bad).unwrap();
    assert_eq!(sol.status, QpStatus::Infeasible);
}

#[test]
fn iteration_cap_is_a_status() {
    let p = qp(
        DMatrix::identity(2, 2),
        &[-2.0, 3.0],
        DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]),
        &[1.0; 4],
    );
    let settings = ActiveSetSettings::default().with_max_iterations(1);
    let sol = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::MaxIterations);
    assert_eq!(sol.iterations, 1);
}

#[test]
fn failed_final_check_is_a_numerical_error_not_solved() {
    // A stationarity tolerance below rounding (1e-300) cannot be met:
    // the answer must be reported as a numerical error.
    let p = qp(
        DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]),
        &[-2.0, 3.0],
        DMatrix::from_row_slice(2, 2, &[1.0, 0.7, -0.2, -1.0]),
        &[0.5, 0.3],
    );
    let settings = ActiveSetSettings::default().with_stationarity_tol(1e-300);
    let sol = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::NumericalError);
}

#[test]
fn settings_out_of_range_are_rejected_by_name() {
    let err =
        ActiveSetBackend::new(ActiveSetSettings::default().with_dependence_tol(0.0)).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: dependence_tol = 0 is outside (0, 1e-6], a rounding allowance"
    );
}

/// Every tolerance must lie in the open interval `(0, 1)`: both ends,
/// NaN and a negative value are refused by name; a value inside passes.
#[test]
fn every_tolerance_is_checked_against_the_open_unit_interval() {
    type Set = fn(ActiveSetSettings, f64) -> ActiveSetSettings;
    let setters: [(&str, Set); 3] = [
        ("feasibility_tol", ActiveSetSettings::with_feasibility_tol),
        ("dependence_tol", ActiveSetSettings::with_dependence_tol),
        ("stationarity_tol", ActiveSetSettings::with_stationarity_tol),
    ];
    for (name, set) in setters {
        // The dependence tolerance is capped at `ACTIVE_SET_DEPENDENCE_MAX`
        // (a rounding allowance, `crate::prec`), the others at 1 (open).
        let (largest, beyond) = if name == "dependence_tol" {
            (
                ACTIVE_SET_DEPENDENCE_MAX,
                vec![2.0 * ACTIVE_SET_DEPENDENCE_MAX, 0.5],
            )
        } else {
            (0.5, vec![])
        };
        for bad in [0.0, 1.0, -0.5, f64::NAN].into_iter().chain(beyond) {
            match set(ActiveSetSettings::default(), bad).validate() {
                Err(InputError::OutOfRange { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{name} = {bad}: {other:?}"),
            }
        }
        assert!(set(ActiveSetSettings::default(), largest)
            .validate()
            .is_ok());
    }
    let err = ActiveSetSettings::default()
        .with_max_iterations(0)
        .validate();
    assert!(matches!(err, Err(InputError::OutOfRange { name, .. }) if name == "max_iterations"));
}

/// Each builder sets its own field and no other, and the back end
/// reports the settings it was made with.
#[test]
fn builders_set_their_field_and_the_back_end_keeps_them() {
    let d = ActiveSetSettings::default();
    let s = d
        .clone()
        .with_feasibility_tol(1e-7)
        .with_dependence_tol(1e-11)
        .with_stationarity_tol(1e-5)
        .with_max_iterations(17)
        .with_warm_start(false);
    assert_ne!(
        (d.feasibility_tol, d.dependence_tol, d.stationarity_tol),
        (1e-7, 1e-11, 1e-5)
    );
    assert_eq!(
        (s.feasibility_tol, s.dependence_tol, s.stationarity_tol),
        (1e-7, 1e-11, 1e-5)
    );
    assert_eq!((s.max_iterations, s.warm_start), (17, false));
    assert_eq!(ActiveSetBackend::new(s.clone()).unwrap().settings(), &s);
}

#[test]
fn solve_with_needs_a_hessian() {
    let err = ActiveSetBackend::default()
        .solve_with(
            &DVector::zeros(1),
            &DMatrix::zeros(0, 1),
            &DVector::zeros(0),
        )
        .unwrap_err();
    assert!(matches!(err, QpError::Setup { .. }), "{err}");
}

/// `z = J_2 d_2`, the last `n − q` columns of `J` against the last `n − q`
/// entries of `d`, overwriting whatever `z` held; zero at `q = n`, where no
/// direction is left (by hand, `J = I`, after two `add`s on `n = 2`).
#[test]
fn the_primal_direction_is_j2_d2_and_zero_with_n_active() {
    let mut f = Factor::new(2);
    f.reset(&DMatrix::identity(2, 2));
    let d = DVector::from_vec(vec![3.0, -4.0]);
    let mut z = DVector::from_element(2, f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[3.0, -4.0]); // q = 0: J d
    f.add(&mut DVector::from_vec(vec![1.0, 0.0]));
    z.fill(f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[0.0, -4.0]); // q = 1: the second column only
    f.add(&mut DVector::from_vec(vec![0.0, 1.0]));
    assert_eq!(f.q, 2);
    z.fill(f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[0.0, 0.0]);
}

/// The warm start keeps an offered row whose multiplier is down to
/// `−tol (1 + ‖u‖_∞)` (clipped to zero) and drops one below it (module
/// docs). By hand, `P = I`, `G = I`, `h = 0`: with both rows tight `x = 0`
/// and `u = −q`; the first solve (`q = (−1, −3)`) leaves the active set
/// `{0, 1}`, the second has `u = (−q₀, 3)`, so the allowance is
/// `tol (1 + 3) = 2⁻¹⁸` at `tol = 2⁻²⁰` (every number here is exact in
/// binary). At `u₀ = −2⁻¹⁸` the row is kept, `x = 0`; one step of `2⁻³⁰`
/// beyond it the row is dropped and `x₀ = −q₀`. A second pair at
/// `‖u‖_∞ = 2¹⁰ − 1` shows the allowance growing with the multipliers.
#[test]
fn a_warm_row_is_dropped_only_below_the_relative_multiplier_allowance() {
    let tol = 2f64.powi(-20);
    for big in [3.0, 1023.0] {
        let allowance = tol * (1.0 + big);
        for (u0, kept) in [(-allowance, 2), (-allowance - 2f64.powi(-30), 1)] {
            // A clipped multiplier leaves a stationarity residual of up to
            // the allowance: the final check is loosened to accept it.
            let settings = ActiveSetSettings::default()
                .with_feasibility_tol(tol)
                .with_stationarity_tol(2f64.powi(-10));
            let mut solver = ActiveSetBackend::new(settings).unwrap();
            let first = qp(
                DMatrix::identity(2, 2),
                &[-1.0, -big],
                DMatrix::identity(2, 2),
                &[0.0; 2],
            );
            assert_eq!(solver.solve(&first).unwrap().status, QpStatus::Solved);
            let mut offered = solver.active_set().to_vec();
            offered.sort_unstable();
            assert_eq!(offered, [0, 1]);
            let second = qp(
                DMatrix::identity(2, 2),
                &[-u0, -big],
                DMatrix::identity(2, 2),
                &[0.0; 2],
            );
            let sol = solver.solve(&second).unwrap();
            assert_eq!(sol.status, QpStatus::Solved, "u0 = {u0:e}");
            assert_eq!(
                solver.last_start(),
                Start::Warm { kept, offered: 2 },
                "u0 = {u0:e}"
            );
            let x0 = if kept == 2 { 0.0 } else { u0 };
            assert_eq!(sol.x.as_slice(), &[x0, 0.0], "u0 = {u0:e}");
            assert_relative_eq!(sol.z[1], big, max_relative = 1e-15);
        }
    }
}

/// Scaling the objective, `(P, q) → (s P, s q)`, leaves the minimiser
/// unchanged and scales the multipliers by `s`; the dependence test
/// `‖d₂‖ ≤ tol ‖d‖` is relative, so it gives the same active set at
/// `s = 10⁻¹², 1, 10¹²` (where `‖d‖ = ‖L⁻¹ g‖` is `10⁶`, `1`, `10⁻⁶` times
/// its value at `s = 1`). Reference: the solve at `s = 1`, itself checked
/// against the KKT conditions by hand: the box `|x_i| ≤ 1` and the row
/// `x₀ + x₁ ≤ 1.5`, with the unconstrained minimum at `(2, 2, −3)`, have
/// the minimiser `(0.75, 0.75, −1)` (rows `x₀ + x₁ ≤ 1.5` and `x₂ ≥ −1`
/// tight, multipliers `1.25` and `2`).
#[test]
fn solutions_are_invariant_under_scaling_of_the_objective() {
    let G = DMatrix::from_row_slice(
        7,
        3,
        &[
            1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0,
            -1.0, 1.0, 1.0, 0.0,
        ],
    );
    let h = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.5];
    for s in [1e-12, 1.0, 1e12] {
        let p = qp(
            DMatrix::identity(3, 3) * s,
            &[-2.0 * s, -2.0 * s, 3.0 * s],
            G.clone(),
            &h,
        );
        let sol = ActiveSetBackend::default().solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Solved, "s = {s:e}");
        assert_relative_eq!(
            sol.x,
            DVector::from_vec(vec![0.75, 0.75, -1.0]),
            epsilon = 1e-12
        );
        let z_hand = [0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 1.25];
        for (i, z) in z_hand.iter().enumerate() {
            assert_relative_eq!(sol.z[i] / s, *z, epsilon = 1e-12);
        }
    }
}

/// A remembered active set that is empty (the last solve's minimum was
/// unconstrained) is no warm start: the next solve reports
/// [`Start::Cold`] ("no usable previous active set"), as does the first
/// solve and every solve with warm starts off.
#[test]
fn an_empty_remembered_active_set_is_a_cold_start() {
    // min ½‖x‖² − x₀ s.t. x₀ ≤ 2: the minimum (1, 0) is inside.
    let inside = qp(
        DMatrix::identity(2, 2),
        &[-1.0, 0.0],
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        &[2.0],
    );
    for warm_start in [true, false] {
        let settings = ActiveSetSettings::default().with_warm_start(warm_start);
        let mut solver = ActiveSetBackend::new(settings).unwrap();
        for _ in 0..2 {
            let sol = solver.solve(&inside).unwrap();
            assert_eq!(
                (sol.status, sol.x.as_slice()),
                (QpStatus::Solved, &[1.0, 0.0][..])
            );
            assert!(solver.active_set().is_empty());
            assert_eq!(
                solver.last_start(),
                Start::Cold,
                "warm_start = {warm_start}"
            );
        }
    }
}

/// `min ½‖x‖² − 3 x₀` s.t. `x₀ ≤ 2`, whose minimum `(2, 0)` is on the row
/// (by hand), and the start of a solve warm from that one row.
fn on_the_row() -> (DenseQp, Start) {
    let qp = qp(
        DMatrix::identity(2, 2),
        &[-3.0, 0.0],
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        &[2.0],
    );
    (
        qp,
        Start::Warm {
            kept: 1,
            offered: 1,
        },
    )
}

/// With warm starts off every solve is cold, even one of a QP of the same
/// dimensions after a solve that ended with a row active; with them on,
/// that second solve starts from the remembered active set
/// ([`on_the_row`]).
#[test]
fn warm_starts_off_make_every_solve_cold() {
    let (on_the_row, warm) = on_the_row();
    for (warm_start, second) in [(true, warm), (false, Start::Cold)] {
        let settings = ActiveSetSettings::default().with_warm_start(warm_start);
        let mut solver = ActiveSetBackend::new(settings).unwrap();
        for start in [Start::Cold, second] {
            let sol = solver.solve(&on_the_row).unwrap();
            assert_eq!(
                (sol.status, sol.x.as_slice()),
                (QpStatus::Solved, &[2.0, 0.0][..])
            );
            assert_eq!(solver.active_set(), &[0]);
            assert_eq!(solver.last_start(), start, "warm_start = {warm_start}");
        }
    }
}

/// `clear_warm_start` forgets the active set: the solve after it starts
/// cold, as a fresh back end's first does, and gives the same solution;
/// the one after that is warm again.
#[test]
fn a_cleared_warm_start_makes_the_next_solve_cold() {
    let (on_the_row, warm) = on_the_row();
    let mut solver = ActiveSetBackend::new(ActiveSetSettings::default()).unwrap();
    let first = solver.solve(&on_the_row).unwrap();
    assert_eq!(solver.last_start(), Start::Cold);
    solver.solve(&on_the_row).unwrap();
    assert_eq!(solver.last_start(), warm);
    solver.clear_warm_start();
    let cleared = solver.solve(&on_the_row).unwrap();
    assert_eq!(solver.last_start(), Start::Cold);
    assert_eq!(
        (cleared.status, &cleared.x, &cleared.z, cleared.iterations),
        (first.status, &first.x, &first.z, first.iterations)
    );
    assert_eq!(solver.active_set(), &[0]);
    solver.solve(&on_the_row).unwrap();
    assert_eq!(solver.last_start(), warm);
}

/// A row counts as violated only when `g_iᵀ x − h_i` exceeds the allowance
/// `tol (1 + |h_i| + ‖g_i‖₁ ‖x‖_∞)` (`tol` =
/// [`ActiveSetSettings::feasibility_tol`]). By hand, one variable,
/// `P = 1`, `q = −a`, one row `g x ≤ h`: the unconstrained minimum `x = a`
/// violates the row by `v = g a − h`; at `v = 0.9` times the allowance
/// it is kept (`x = a`, `z = 0`), at `1.1` times the row is made tight
/// (`x = h / g`). Each `(g, h)` weighs the three terms differently: the
/// floor `1` alone (`h = 0`, `x ≈ 0`), `|h|` against `‖g‖₁ ‖x‖_∞`.
#[test]
fn the_feasibility_allowance_is_relative_to_h_and_to_g_x() {
    let tol = ActiveSetSettings::default().feasibility_tol;
    for (g, h) in [(1.0, 0.0), (1.0, 1.0), (4.0, 8.0), (0.5, -3.0), (1e3, 2e-3)] {
        let x_tight: f64 = h / g;
        let allowance = tol * (1.0 + h.abs() + g * x_tight.abs());
        for (factor, kept) in [(0.9, true), (1.1, false)] {
            let a = (h + factor * allowance) / g;
            let p = qp(
                DMatrix::identity(1, 1),
                &[-a],
                DMatrix::from_element(1, 1, g),
                &[h],
            );
            let sol = ActiveSetBackend::default().solve(&p).unwrap();
            assert_eq!(sol.status, QpStatus::Solved);
            let (x, z) = if kept {
                (a, 0.0)
            } else {
                (x_tight, (a - x_tight) / g)
            };
            assert_relative_eq!(sol.x[0], x, max_relative = 1e-15);
            assert_relative_eq!(sol.z[0], z, epsilon = 1e-3 * allowance, max_relative = 1e-3);
        }
    }
}

/// At the allowance exactly a row is not violated (`>`, not `≥`). By hand,
/// `P = I`, `q = −(a, 3)`, the row `x₀ ≤ 0`: `‖x‖_∞ = 3`, so at
/// `tol = 2⁻²⁰` the allowance is `2⁻²⁰ (1 + 0 + 1 · 3) = 2⁻¹⁸`, exact in
/// binary, as is the violation `a`.
#[test]
fn a_violation_equal_to_the_allowance_is_not_a_violation() {
    let tol = 2f64.powi(-20);
    let settings = ActiveSetSettings::default().with_feasibility_tol(tol);
    for (a, x0) in [(4.0 * tol, 4.0 * tol), (4.0 * tol + 2f64.powi(-40), 0.0)] {
        let p = qp(
            DMatrix::identity(2, 2),
            &[-a, -3.0],
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            &[0.0],
        );
        let sol = ActiveSetBackend::new(settings.clone())
            .unwrap()
            .solve(&p)
            .unwrap();
        assert_eq!(
            (sol.status, sol.x.as_slice()),
            (QpStatus::Solved, &[x0, 3.0][..]),
            "a = {a:e}"
        );
    }
}

/// Each outer step adds the row of largest violation over `‖g_i‖₂` (the
/// distance of `x` from the row's line), the lowest index of a tie (module
/// docs). Seen after one iteration (`max_iterations = 1`, the solution
/// holds the last iterate): from `x_u = (2, 2)` (`P = I`, `q = −(2, 2)`),
/// the rows `10 x₀ ≤ 10` (violation 10, distance 1) and `x₁ ≤ 0`
/// (violation 2, distance 2) give `x = (2, 0)`, the second row; the rows
/// `x₀ ≤ 1` and `2 x₁ ≤ 2` (both at distance 1) give `x = (1, 2)`, the
/// first. By hand: the projection of `x_u` on the line of the row taken.
#[test]
fn the_row_added_first_is_the_farthest_and_the_lowest_of_a_tie() {
    let settings = ActiveSetSettings::default().with_max_iterations(1);
    for (rows, h, x) in [
        ([10.0, 0.0, 0.0, 1.0], [10.0, 0.0], [2.0, 0.0]),
        ([1.0, 0.0, 0.0, 2.0], [1.0, 2.0], [1.0, 2.0]),
    ] {
        let p = qp(
            DMatrix::identity(2, 2),
            &[-2.0, -2.0],
            DMatrix::from_row_slice(2, 2, &rows),
            &h,
        );
        let sol = ActiveSetBackend::new(settings.clone())
            .unwrap()
            .solve(&p)
            .unwrap();
        assert_eq!((sol.status, sol.iterations), (QpStatus::MaxIterations, 1));
        assert_eq!(sol.x.as_slice(), &x);
    }
}

/// On a tie of the partial and the full step, `t₁ = t₂`, the full step is
/// taken (module docs): row `p` joins and the blocking row stays, with a
/// zero multiplier, in two iterations instead of three. By hand,
/// `P = diag(1, 4)`, `x_u = (4, 1)`, rows `x₀ ≤ 0` and `x₀ + x₁ ≤ 0`: the
/// first row is the farther (distance 4 against `5/√2`) and is added
/// first, `x = (0, 1)`, `u₀ = 4`; for the second, `n⁺ = −(1, 1)` has
/// `r₀ = 1` and `z = P⁻¹ (0, −1) = (0, −¼)`, so `t₁ = u₀ / r₀ = 4` and
/// `t₂ = (x₀ + x₁) / (zᵀ n⁺) = 1 / ¼ = 4`. Both give `x = 0`,
/// `z = (0, 4)` (every number exact in binary).
#[test]
fn a_tie_of_the_partial_and_the_full_step_takes_the_full_step() {
    let P = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 4.0]));
    let q = -(&P * DVector::from_vec(vec![4.0, 1.0]));
    let p = DenseQp {
        P,
        q,
        G: DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 1.0, 1.0]),
        h: DVector::zeros(2),
    };
    let mut solver = ActiveSetBackend::default();
    let sol = solver.solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    assert_eq!(
        (sol.x.as_slice(), sol.z.as_slice()),
        (&[0.0, 0.0][..], &[0.0, 4.0][..])
    );
    assert_eq!((sol.iterations, solver.active_set()), (2, &[0, 1][..]));
}

/// A dependence tolerance anywhere in its range `(0, 10⁻⁶]` may change the
/// path, never the answer. The QP `min ½(x₁² + 16 x₂²) − x₁ + 6 x₂` s.t.
/// `x₁ ≤ 0`, `3x₁ + 4x₂ ≤ −3` has, by hand (row 2 active, `x₁ − 1 + 3u = 0`,
/// `16x₂ + 6 + 4u = 0`, `3x₁ + 4x₂ = −3`), the solution `u = (0, 0.45)`,
/// `x = (−0.35, −0.4875)`. (At `dependence_tol = 0.6`, outside the range
/// now, the partial-step rule `r₁‖g₁‖ > 0.6‖g₂‖` (`3 > 3`) ignored the row
/// that must leave, and the exact rule `r_j > 0` after it is what found
/// the answer.)
#[test]
fn every_dependence_tolerance_gives_the_hand_solution() {
    let p = qp(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 16.0]),
        &[-1.0, 6.0],
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 3.0, 4.0]),
        &[0.0, -3.0],
    );
    for tol in [1e-12, 1e-9, ACTIVE_SET_DEPENDENCE_MAX] {
        let settings = ActiveSetSettings::default().with_dependence_tol(tol);
        let sol = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Solved, "dependence_tol = {tol}");
        assert_relative_eq!(sol.x[0], -0.35, epsilon = 1e-12);
        assert_relative_eq!(sol.x[1], -0.4875, epsilon = 1e-12);
        assert_relative_eq!(sol.z[0], 0.0, epsilon = 1e-12);
        assert_relative_eq!(sol.z[1], 0.45, epsilon = 1e-12);
    }
}

/// Solves `first` with `solver` and checks that it ends with the active
/// set `active` (in that order), the warm start of the next solve.
fn solve_to_active_set(solver: &mut ActiveSetBackend, first: &DenseQp, active: &[usize]) {
    assert_eq!(solver.solve(first).unwrap().status, QpStatus::Solved);
    assert_eq!(solver.active_set(), active);
}

/// Solves `second` with `solver` and checks that it started warm from all
/// `kept` rows of the last active set.
fn solve_warm(solver: &mut ActiveSetBackend, second: &DenseQp, kept: usize) -> QpSolution {
    let sol = solver.solve(second).unwrap();
    assert_eq!(
        solver.last_start(),
        Start::Warm {
            kept,
            offered: kept
        }
    );
    sol
}

/// A row of `A` whose coefficient is exactly at the dependence tolerance,
/// `r_j ‖g_{A_j}‖₂ = dependence_tol ‖g_p‖₂`, does not block (module docs:
/// the test is strict): the full step is taken and the row stays in `A`
/// with its multiplier clipped to zero. By hand, `P = I`, rows `x₀ ≤ 0`
/// and `c x₀ + x₁ ≤ 0` with `c = 2⁻²¹`. A first solve from `x_u = (1, −5)`
/// leaves `A = {0}`; the second, from `x_u = (c, 2)`, starts warm at
/// `x = (0, 2)`, `u₀ = c`, and adds row 1 with `r₀ = c`. The partial step
/// would be `t₁ = u₀ / r₀ = 1`, the full step is `t₂ = 2`. At the
/// tolerance `c / ‖g₁‖` (rounded; the fixture checks that its product with
/// `‖g₁‖` is `c` again) the full step is taken (one iteration, and the final
/// check drops row 0); at half of it row 0 blocks and leaves first (two
/// iterations). Either way the minimiser is, by hand, row 1 alone:
/// `z₁ = (c² + 2) / (1 + c²)`, `x = x_u − z₁ g₁`.
#[test]
#[allow(clippy::float_cmp)] // the fixture is an exact tie
fn a_coefficient_at_the_dependence_tolerance_does_not_block() {
    let c = 2f64.powi(-21);
    let G = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, c, 1.0]);
    let norm = (c * c + 1.0).sqrt();
    let at = c / norm;
    assert_eq!(at * norm, c, "the fixture is at the tie");
    let z1 = (c * c + 2.0) / (1.0 + c * c);
    for (tol, iterations) in [(at, 1), (at / 2.0, 2)] {
        let settings = ActiveSetSettings::default().with_dependence_tol(tol);
        let mut solver = ActiveSetBackend::new(settings).unwrap();
        let first = qp(DMatrix::identity(2, 2), &[-1.0, 5.0], G.clone(), &[0.0; 2]);
        solve_to_active_set(&mut solver, &first, &[0]);
        let second = qp(DMatrix::identity(2, 2), &[-c, -2.0], G.clone(), &[0.0; 2]);
        let sol = solve_warm(&mut solver, &second, 1);
        assert_eq!(sol.status, QpStatus::Solved);
        assert_eq!(sol.iterations, iterations, "dependence_tol = {tol}");
        assert_relative_eq!(sol.x[0], c - z1 * c, max_relative = 1e-15);
        assert_relative_eq!(sol.x[1], 2.0 - z1, max_relative = 1e-15);
        assert_relative_eq!(sol.z[0], 0.0, epsilon = 1e-15);
        assert_relative_eq!(sol.z[1], z1, max_relative = 1e-15);
    }
}

/// Of two rows of `A` that block at the same step, `u_j / r_j` equal, the
/// first of `A` leaves (module docs), and the path after depends on which.
/// By hand, `P = I`, rows `x₀ ≤ 0`, `x₁ − x₀ ≤ 0`, `x₀ + x₁ + x₂ ≤ 0`. A
/// first solve from `x_u = (1, 1, −5)` leaves `A = [0, 1]` (row 0 added
/// first, the only one violated at `x_u`); the second, from `x_u = (1, 1,
/// 3)`, starts warm at `x = (0, 0, 3)`, `u = (2, 1)`, and adds row 2, whose
/// normal is `2 g₀ + g₁ + (0, 0, 1)`: `r = (2, 1)`, so `u₀/r₀ = u₁/r₁ = 1`
/// and `t₂ = 3`. Row 0 leaves at `x = (0, 0, 2)`, `u = 0`; then row 1's
/// coefficient is `g₁ · g₂ / ‖g₁‖² = 0`, so it does not block and the full
/// step `t₂ = 2/3` ends at `x = (−2/3, −2/3, 4/3)` with `A = [1, 2]` and
/// `z = (0, 0, 5/3)` (the KKT point: `x = x_u − (5/3) g₂`, row 0 slack,
/// row 1 tight with a zero multiplier). Had row 1 left first, row 0's
/// coefficient `g₀ · g₂ = 1` would block at once and `A = [2]`.
#[test]
fn of_two_rows_that_block_together_the_first_of_a_leaves() {
    let G = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, -1.0, 1.0, 0.0, 1.0, 1.0, 1.0]);
    let mut solver = ActiveSetBackend::default();
    let first = qp(
        DMatrix::identity(3, 3),
        &[-1.0, -1.0, 5.0],
        G.clone(),
        &[0.0; 3],
    );
    solve_to_active_set(&mut solver, &first, &[0, 1]);
    let second = qp(DMatrix::identity(3, 3), &[-1.0, -1.0, -3.0], G, &[0.0; 3]);
    let sol = solve_warm(&mut solver, &second, 2);
    assert_eq!(sol.status, QpStatus::Solved);
    assert_eq!((sol.iterations, solver.active_set()), (2, &[1, 2][..]));
    for (got, want) in sol.x.iter().zip([-2.0 / 3.0, -2.0 / 3.0, 4.0 / 3.0]) {
        assert_relative_eq!(*got, want, epsilon = 1e-15);
    }
    for (got, want) in sol.z.iter().zip([0.0, 0.0, 5.0 / 3.0]) {
        assert_relative_eq!(*got, want, epsilon = 1e-15);
    }
}

/// Solves a first QP and then `(G, h)` from `x_u = u` (`n` variables,
/// `m = n + 1` rows, `P = I`, `G = I` in the first `n` rows) with one
/// solver at `dependence_tol`, the second with at most `max_iterations`,
/// and returns the second solution. The first (`h_n` relaxed to 5, `x_u`
/// all ones) leaves `A = [0, …, n − 1]` (every row violated, orthogonal),
/// so the second starts warm at `x = 0` with the multipliers `u = x_u`.
fn warm_from_the_unit_rows(
    dependence_tol: f64,
    max_iterations: u32,
    G: &DMatrix<f64>,
    h: &[f64],
    u: &[f64],
) -> QpSolution {
    let n = u.len();
    let mut solver = ActiveSetBackend::default();
    // Set past the check, for `a_dependence_tolerance_far_above_rounding_misreads_rows`.
    solver.settings.dependence_tol = dependence_tol;
    let mut relaxed = h.to_vec();
    relaxed[n] = 5.0;
    let first = qp(DMatrix::identity(n, n), &vec![-1.0; n], G.clone(), &relaxed);
    solve_to_active_set(&mut solver, &first, &(0..n).collect::<Vec<_>>());
    solver.settings.max_iterations = max_iterations;
    let minus_u: Vec<f64> = u.iter().map(|v| -v).collect();
    solve_warm(
        &mut solver,
        &qp(DMatrix::identity(n, n), &minus_u, G.clone(), h),
        n,
    )
}

/// When row `p` depends on `A` and no coefficient passes the dependence
/// tolerance, the exact rule blocks with `min u_j / r_j` over `r_j > 0`
/// (module docs). By hand, rows `x_i ≤ 0` (`i = 0, 1, 2`) in `A` with
/// `x = 0`, `u` as given, and `−x₀ + 2ε x₁ + ε x₂ ≤ −1` (`ε = 2⁻⁴⁰`),
/// violated by 1: `r = (−1, 2ε, ε)`, and neither `2ε` nor `ε` exceeds the
/// default tolerance `10⁻¹¹ ‖g₃‖`. One iteration (`max_iterations = 1`)
/// shows the step: `x` does not move (a dependent step has no primal
/// part), the blocking row leaves with a zero multiplier and the others
/// change by `−t r_j`. At `u = (1, 1, 1)` the ratios are `(2³⁹, 2⁴⁰)`: row
/// 1 leaves, `t = 2³⁹`, `u = (1 + 2³⁹, ·, ½)`; at `u = (1, 4, 1)` they
/// are `(2⁴¹, 2⁴⁰)`: row 2 leaves, `t = 2⁴⁰`, `u = (1 + 2⁴⁰, 2, ·)` (the
/// smaller ratio is not the first). Every number is exact in binary.
#[test]
fn the_exact_rule_blocks_with_the_smallest_ratio() {
    let e = 2f64.powi(-40);
    let mut G = DMatrix::identity(4, 3);
    G.set_row(3, &nalgebra::RowVector3::new(-1.0, 2.0 * e, e));
    let h = [0.0, 0.0, 0.0, -1.0];
    let cases = [
        ([1.0, 1.0, 1.0], [1.0 + 2f64.powi(39), 0.0, 0.5, 0.0]),
        ([1.0, 4.0, 1.0], [1.0 + 2f64.powi(40), 2.0, 0.0, 0.0]),
    ];
    for (u, z) in cases {
        let sol = warm_from_the_unit_rows(ACTIVE_SET_DEPENDENCE_REL, 1, &G, &h, &u);
        assert_eq!((sol.status, sol.iterations), (QpStatus::MaxIterations, 1));
        assert_eq!(sol.x.as_slice(), &[0.0; 3], "u = {u:?}");
        assert_eq!(sol.z.as_slice(), &z, "u = {u:?}");
    }
}

/// The exact rule needs `r_j > 0`: a row with `r_j = 0` cannot block (its
/// multiplier does not change along the step), so when every `r_j ≤ 0`
/// the rows `A ∪ {p}` are infeasible at once. By hand, rows `x₀ ≤ 0`,
/// `x₁ ≤ 0` in `A` with `x = 0`, `u = (1, 1)`, and `−x₀ ≤ −1`: its
/// normal is `−g₀ + 0 g₁`, `r = (−1, 0)`, so the first iteration reports
/// Infeasible with `A` and `u` unchanged.
#[test]
fn a_zero_coefficient_does_not_block() {
    let G = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0]);
    let sol = warm_from_the_unit_rows(
        ACTIVE_SET_DEPENDENCE_REL,
        1000,
        &G,
        &[0.0, 0.0, -1.0],
        &[1.0, 1.0],
    );
    assert_eq!((sol.status, sol.iterations), (QpStatus::Infeasible, 1));
    assert_eq!(sol.z.as_slice(), &[1.0, 1.0, 0.0]);
}

/// Why `dependence_tol` is capped at `ACTIVE_SET_DEPENDENCE_MAX`
/// (`crate::prec`): a tolerance far above rounding treats rows at visible
/// angles as parallel. Set past the check (the field is private to the
/// back end), two QPs, each solved by hand:
/// - `min ½‖x − (1, 0)‖²` s.t. `x₀ ≤ 0`, `−x₀ + 0.4 x₁ ≤ −5` is feasible:
///   both rows tight, `x = (0, −12.5)`, `z = (32.25, 31.25)` (stationarity
///   `x − x_u + z₀ g₀ + z₁ g₁ = 0`, both multipliers positive). At
///   `dependence_tol = 0.5` the second normal, `sin 21.8° = 0.37` from the
///   opposite of the first, counts as dependent on it with `r₀ < 0`, and
///   the QP is reported Infeasible;
/// - rows `x₀ ≤ 0`, `x₁ ≤ 0`, `2x₀ + x₁ ≤ −1`, warm from `x_u = (1, 1)`
///   (rows 1 and 2 tight: `x = (−½, 0)`, `z = (0, ¼, ¾)`), cycles at `0.9`
///   (rows 63° apart count as dependent): `MaxIterations`.
///
/// At the cap both are solved.
#[test]
fn a_dependence_tolerance_far_above_rounding_misreads_rows() {
    let feasible = qp(
        DMatrix::identity(2, 2),
        &[-1.0, 0.0],
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 0.4]),
        &[0.0, -5.0],
    );
    let G = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 2.0, 1.0]);
    let h = [0.0, 0.0, -1.0];
    for (tol, first, second) in [
        (0.5, QpStatus::Infeasible, QpStatus::Solved),
        (0.9, QpStatus::Infeasible, QpStatus::MaxIterations),
        (
            ACTIVE_SET_DEPENDENCE_MAX,
            QpStatus::Solved,
            QpStatus::Solved,
        ),
    ] {
        let mut solver = ActiveSetBackend::default();
        solver.settings.dependence_tol = tol;
        let sol = solver.solve(&feasible).unwrap();
        assert_eq!(sol.status, first, "dependence_tol = {tol}");
        if sol.status == QpStatus::Solved {
            assert_relative_eq!(sol.x[0], 0.0, epsilon = 1e-12);
            assert_relative_eq!(sol.x[1], -12.5, epsilon = 1e-12);
            assert_relative_eq!(sol.z[0], 32.25, epsilon = 1e-12);
            assert_relative_eq!(sol.z[1], 31.25, epsilon = 1e-12);
        }
        let sol = warm_from_the_unit_rows(tol, 1000, &G, &h, &[1.0, 1.0]);
        assert_eq!(sol.status, second, "dependence_tol = {tol}");
        if sol.status == QpStatus::Solved {
            assert_relative_eq!(sol.x[0], -0.5, epsilon = 1e-12);
            assert_relative_eq!(sol.x[1], 0.0, epsilon = 1e-12);
            assert_relative_eq!(sol.z[1], 0.25, epsilon = 1e-12);
            assert_relative_eq!(sol.z[2], 0.75, epsilon = 1e-12);
        }
    }
}

/// The final check accepts `‖P x + q + Gᵀ z‖_∞ ≤ tol · s` with the scale
/// `s = 1 + ‖q‖_∞ + ‖P x‖_∞ + ‖Gᵀ z‖_∞` (module docs), every term. One active
/// row, so the test recomputes the residual and the scale in the check's
/// own order from the returned `x` and `z`; at `stationarity_tol` just
/// above `residual / scale` the answer is Solved, just below it a
/// numerical error. With `‖q‖ = 0.4`, `‖P x‖ ≈ 0.45`, `‖Gᵀ z‖ ≈ 0.22`
/// (the row is active, `z ≈ 0.215`), dropping any term of the scale, or
/// multiplying two of them, shrinks it by more than a fifth.
#[test]
fn the_final_check_is_relative_to_every_term_of_its_scale() {
    let p = qp(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.3, 0.3, 0.8]),
        &[-0.4, 0.3],
        DMatrix::from_row_slice(1, 2, &[1.0, 0.7]),
        &[-0.1],
    );
    let sol = ActiveSetBackend::default().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    let px = &p.P * &sol.x;
    let gtz = DVector::from_fn(2, |c, _| 0.0 + sol.z[0] * p.G[(0, c)]);
    let residual = (0..2).fold(0.0_f64, |r, c| r.max((px[c] + p.q[c] + gtz[c]).abs()));
    let scale = 1.0 + p.q.amax() + px.amax() + gtz.amax();
    assert!(residual > 0.0, "the fixture needs a rounding residual");
    assert!(gtz.amax() > 0.2 && px.amax() > 0.4 && scale < 2.1);
    let at = residual / scale;
    for (tol, status) in [
        (at * (1.0 + 1e-9), QpStatus::Solved),
        (at * (1.0 - 1e-9), QpStatus::NumericalError),
    ] {
        let settings = ActiveSetSettings::default().with_stationarity_tol(tol);
        let got = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
        assert_eq!(got.status, status, "stationarity_tol = {tol:e}");
        assert_eq!(got.x, sol.x, "the check does not move the answer");
    }
}

/// Of two rows that tie in the exact rule, the first of `A` leaves, and the
/// path after depends on which (module docs). By hand, `P = I`, rows
/// `x₀ ≤ 0`, `x₁ ≤ 0`, `x₂ − x₁ ≤ 0` and `−x₀ + 2ε x₁ + ε x₂ ≤ −1`
/// (`ε = 2⁻⁴⁰`): the last normal is `−g₀ + 3ε g₁ + ε g₂`. A first solve
/// from `x_u = (1, 1, 1)` (the last row relaxed) adds rows 0, 1, 2 in that
/// order; the second, from `x_u = (1, 2, 1)`, starts warm at `x = 0` with
/// `u = (1, 3, 1)`, so rows 1 and 2 tie at `u_j / r_j = 1/ε`. Row 1 leaves
/// (`u₂` drops to 0); against rows 0 and 2 the last normal's coefficient
/// on `g₂` is `(g₂ · (0, 2ε, ε)) / ‖g₂‖² = −ε/2 < 0`, so nothing can block
/// and the second iteration reports Infeasible (to the dependence
/// tolerance: the normal is within `3ε` of `−g₀`). Had row 2 left first,
/// row 1's coefficient `2ε > 0` would block, a third iteration.
#[test]
fn of_two_rows_that_tie_in_the_exact_rule_the_first_of_a_leaves() {
    let e = 2f64.powi(-40);
    let G = DMatrix::from_row_slice(
        4,
        3,
        &[
            1.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            -1.0,
            1.0,
            -1.0,
            2.0 * e,
            e,
        ],
    );
    let mut solver = ActiveSetBackend::default();
    let first = qp(
        DMatrix::identity(3, 3),
        &[-1.0; 3],
        G.clone(),
        &[0.0, 0.0, 0.0, 5.0],
    );
    solve_to_active_set(&mut solver, &first, &[0, 1, 2]);
    let second = qp(
        DMatrix::identity(3, 3),
        &[-1.0, -2.0, -1.0],
        G,
        &[0.0, 0.0, 0.0, -1.0],
    );
    let sol = solve_warm(&mut solver, &second, 3);
    assert_eq!((sol.status, sol.iterations), (QpStatus::Infeasible, 2));
    assert_eq!(sol.z.as_slice(), &[1.0 + 2f64.powi(40), 0.0, 0.0, 0.0]);
}
