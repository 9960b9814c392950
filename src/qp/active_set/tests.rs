// Unit tests of the dual active-set back end.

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

// A tolerance outside its range (either end, NaN, negative) is refused by
// name; a value inside passes.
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

#[test]
fn the_primal_direction_is_j2_d2_and_zero_with_n_active() {
    // z = J_2 d_2 overwrites z; by hand, J = I on n = 2.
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

#[test]
fn a_warm_row_is_dropped_only_below_the_relative_multiplier_allowance() {
    // A multiplier at −tol (1 + ‖u‖_∞) is kept (clipped to zero), one below dropped.
    // By hand, P = I, G = I, h = 0: both rows tight give x = 0, u = −q. The
    // first solve leaves A = {0, 1}; the second has u = (−q₀, big), so the
    // allowance is tol (1 + big), exact in binary at tol = 2⁻²⁰. At
    // u₀ = −allowance the row is kept (x = 0); 2⁻³⁰ beyond, dropped (x₀ = −q₀).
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

#[test]
fn solutions_are_invariant_under_scaling_of_the_objective() {
    // (P, q) → (s P, s q) keeps the minimiser and the active set (the dependence
    // test ‖d₂‖ ≤ tol ‖d‖ is relative) and scales the multipliers by s.
    // By hand (KKT): the box |x_i| ≤ 1 and x₀ + x₁ ≤ 1.5 from x_u = (2, 2, −3)
    // give x = (0.75, 0.75, −1), with x₀ + x₁ ≤ 1.5 and x₂ ≥ −1 tight at
    // multipliers 1.25 and 2. At s = 10⁻¹², 10¹², ‖d‖ = ‖L⁻¹ g‖ is 10⁶, 10⁻⁶
    // times its value at s = 1.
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

#[test]
fn an_empty_remembered_active_set_is_a_cold_start() {
    // Start::Cold, as for a first solve and with warm starts off.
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

// `min ½‖x‖² − 3 x₀` s.t. `x₀ ≤ 2`, minimum `(2, 0)` on the row (by hand),
// and the start of a solve warm from that row.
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

#[test]
fn warm_starts_off_make_every_solve_cold() {
    // Even a same-size solve after one that left a row active; with warm
    // starts on, that solve is warm.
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

#[test]
fn a_cleared_warm_start_makes_the_next_solve_cold() {
    // The cleared solve matches a fresh back end's; the one after is warm.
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

#[test]
fn the_feasibility_allowance_is_relative_to_h_and_to_g_x() {
    // A row is violated only above tol (1 + |h_i| + ‖g_i‖₁ ‖x‖_∞), each term
    // counting.
    // By hand, P = 1, q = −a, one row g x ≤ h: x = a violates it by g a − h; at
    // 0.9 times the allowance the row is kept (x = a, z = 0), at 1.1 made tight
    // (x = h / g). The (g, h) pairs weigh the floor 1 (h = 0), |h| and
    // ‖g‖₁ ‖x‖_∞ differently.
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

#[test]
fn a_violation_equal_to_the_allowance_is_not_a_violation() {
    // `>`, not `≥`.
    // P = I, q = −(a, 3), row x₀ ≤ 0: ‖x‖_∞ = 3, so the allowance is
    // 2⁻²⁰ (1 + 0 + 1 · 3) = 2⁻¹⁸, exact in binary, as is the violation a.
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

#[test]
fn the_row_added_first_is_the_farthest_and_the_lowest_of_a_tie() {
    // Farthest: the largest violation over ‖g_i‖₂.
    // One iteration from x_u = (2, 2): 10 x₀ ≤ 10 (violation 10, distance 1)
    // loses to x₁ ≤ 0 (violation 2, distance 2), x = (2, 0); x₀ ≤ 1 and
    // 2 x₁ ≤ 2 tie at distance 1 and the first is taken, x = (1, 2) (by hand,
    // the projection of x_u on the row's line).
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

#[test]
fn a_tie_of_the_partial_and_the_full_step_takes_the_full_step() {
    // The blocking row stays with a zero multiplier: two iterations, not three.
    // By hand, P = diag(1, 4), x_u = (4, 1), rows x₀ ≤ 0, x₀ + x₁ ≤ 0. Row 0
    // (distance 4 > 5/√2) enters first: x = (0, 1), u₀ = 4. For row 1,
    // n⁺ = −(1, 1), r₀ = 1, z = P⁻¹ (0, −1) = (0, −¼): t₁ = u₀ / r₀ = 4 and
    // t₂ = (x₀ + x₁) / (zᵀ n⁺) = 4. Both give x = 0, z = (0, 4) (exact).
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

#[test]
fn every_dependence_tolerance_gives_the_hand_solution() {
    // Any tolerance in (0, 10⁻⁶] may change the path, never the answer.
    // min ½(x₁² + 16 x₂²) − x₁ + 6 x₂ s.t. x₁ ≤ 0, 3x₁ + 4x₂ ≤ −3, by hand
    // (row 2 active: x₁ − 1 + 3u = 0, 16x₂ + 6 + 4u = 0, 3x₁ + 4x₂ = −3):
    // u = (0, 0.45), x = (−0.35, −0.4875).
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

// Solves `first` and checks that it ends with the active set `active`, in
// that order.
fn solve_to_active_set(solver: &mut ActiveSetBackend, first: &DenseQp, active: &[usize]) {
    assert_eq!(solver.solve(first).unwrap().status, QpStatus::Solved);
    assert_eq!(solver.active_set(), active);
}

// Solves `second` and checks that it started warm from all `kept` rows.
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

#[test]
#[allow(clippy::float_cmp)] // the fixture is an exact tie
fn a_coefficient_at_the_dependence_tolerance_does_not_block() {
    // At r_j ‖g_{A_j}‖₂ = dependence_tol ‖g_p‖₂ the full step is taken.
    // By hand, P = I, rows x₀ ≤ 0, c x₀ + x₁ ≤ 0, c = 2⁻²¹. The first solve
    // (x_u = (1, −5)) leaves A = {0}; the second (x_u = (c, 2)) starts at
    // x = (0, 2), u₀ = c, and adds row 1 with r₀ = c: t₁ = 1, t₂ = 2. At the
    // tolerance c / ‖g₁‖ the full step is taken (one iteration; the final
    // check drops row 0); at half of it row 0 blocks (two). Either way the
    // minimiser is row 1 alone: z₁ = (c² + 2) / (1 + c²), x = x_u − z₁ g₁.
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

#[test]
fn of_two_rows_that_block_together_the_first_of_a_leaves() {
    // Rows blocking at the same step; the path after depends on which leaves.
    // By hand, P = I, rows x₀ ≤ 0, x₁ − x₀ ≤ 0, x₀ + x₁ + x₂ ≤ 0. The first
    // solve (x_u = (1, 1, −5)) leaves A = [0, 1]; the second (x_u = (1, 1, 3))
    // starts at x = (0, 0, 3), u = (2, 1) and adds row 2, normal
    // 2 g₀ + g₁ + (0, 0, 1): r = (2, 1), u₀/r₀ = u₁/r₁ = 1, t₂ = 3. Row 0
    // leaves at x = (0, 0, 2); row 1's coefficient is then 0, so the full step
    // t₂ = 2/3 ends at x = (−2/3, −2/3, 4/3), A = [1, 2], z = (0, 0, 5/3), the
    // KKT point. Had row 1 left first, row 0 would block at once: A = [2].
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

// Solves a first QP, then `(G, h)` from `x_u = u`, warm at `x = 0` with
// multipliers `u`, and returns the second solution.
fn warm_from_the_unit_rows(
    dependence_tol: f64,
    max_iterations: u32,
    G: &DMatrix<f64>,
    h: &[f64],
    u: &[f64],
) -> QpSolution {
    // n variables, m = n + 1 rows, P = I, G = I in the first n rows. The first
    // solve (h_n relaxed to 5, x_u all ones) leaves A = [0, …, n − 1]; the
    // second runs at most max_iterations.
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

#[test]
fn the_exact_rule_blocks_with_the_smallest_ratio() {
    // With p dependent on A and no coefficient above the dependence tolerance,
    // the exact rule blocks with min u_j / r_j over r_j > 0.
    // By hand, A = rows x_i ≤ 0 (i = 0, 1, 2) at x = 0 with multipliers u, and
    // −x₀ + 2ε x₁ + ε x₂ ≤ −1 (ε = 2⁻⁴⁰) violated by 1: r = (−1, 2ε, ε), neither
    // above 10⁻¹¹ ‖g₃‖. One iteration: x stays (no primal part), the blocking
    // row leaves with multiplier 0, the others change by −t r_j.
    // u = (1, 1, 1): ratios (2³⁹, 2⁴⁰), row 1 leaves, t = 2³⁹;
    // u = (1, 4, 1): ratios (2⁴¹, 2⁴⁰), row 2 (not the first) leaves, t = 2⁴⁰.
    // Exact in binary.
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

#[test]
fn a_zero_coefficient_does_not_block() {
    // r_j = 0 cannot block, so with every r_j ≤ 0 the rows A ∪ {p} are
    // infeasible at once.
    // By hand, A = rows x₀ ≤ 0, x₁ ≤ 0 at x = 0, u = (1, 1); −x₀ ≤ −1 has the
    // normal −g₀ + 0 g₁, r = (−1, 0): Infeasible at the first iteration.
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

#[test]
fn a_dependence_tolerance_far_above_rounding_misreads_rows() {
    // Such a tolerance treats rows at visible angles as parallel: why
    // dependence_tol is capped at ACTIVE_SET_DEPENDENCE_MAX.
    // Set past the check; each QP by hand:
    // - min ½‖x − (1, 0)‖² s.t. x₀ ≤ 0, −x₀ + 0.4 x₁ ≤ −5: both rows tight,
    //   x = (0, −12.5), z = (32.25, 31.25). At 0.5 the second normal,
    //   sin 21.8° = 0.37 from −g₀, counts as dependent with r₀ < 0: Infeasible.
    // - rows x₀ ≤ 0, x₁ ≤ 0, 2x₀ + x₁ ≤ −1 warm from x_u = (1, 1): x = (−½, 0),
    //   z = (0, ¼, ¾); at 0.9 (rows 63° apart dependent) it cycles.
    // At the cap both are solved.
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

#[test]
fn the_final_check_is_relative_to_every_term_of_its_scale() {
    // ‖P x + q + Gᵀ z‖_∞ ≤ tol s, s = 1 + ‖q‖_∞ + ‖P x‖_∞ + ‖Gᵀ z‖_∞.
    // Residual and scale recomputed in the check's order from x and z: tol just
    // above residual / scale is Solved, just below a numerical error. With
    // ‖q‖ = 0.4, ‖P x‖ ≈ 0.45, ‖Gᵀ z‖ ≈ 0.22 (z ≈ 0.215), dropping a term or
    // multiplying two shrinks the scale by more than a fifth.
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

#[test]
fn of_two_rows_that_tie_in_the_exact_rule_the_first_of_a_leaves() {
    // The path after depends on which leaves.
    // By hand, P = I, rows x₀ ≤ 0, x₁ ≤ 0, x₂ − x₁ ≤ 0, −x₀ + 2ε x₁ + ε x₂ ≤ −1
    // (ε = 2⁻⁴⁰), the last normal −g₀ + 3ε g₁ + ε g₂. The first solve (last row
    // relaxed) adds rows 0, 1, 2; the second (x_u = (1, 2, 1)) starts at x = 0,
    // u = (1, 3, 1): rows 1 and 2 tie at 1/ε. Row 1 leaves; against rows 0, 2
    // the coefficient on g₂ is −ε/2 < 0, so the second iteration reports
    // Infeasible (the normal is within 3ε of −g₀). Had row 2 left first, row 1
    // (2ε > 0) would block: a third iteration.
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
