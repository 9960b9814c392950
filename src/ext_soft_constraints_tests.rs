// Tests on problems solved by hand: the augmented data, exactness above
// the multiplier and not below, validation, refused multipliers, the
// layout of (10).

use super::*;
use crate::qp::active_set::ActiveSetBackend;
use crate::qp::ClarabelBackend;

// `min ½(x − c)²` s.t. `x ≤ b`, with `c > b`: `x* = b`, `λ* = c − b`
// (by hand).
fn one_row(c: f64, b: f64) -> DenseQp {
    DenseQp {
        P: DMatrix::identity(1, 1),
        q: DVector::from_vec(vec![-c]),
        G: DMatrix::identity(1, 1),
        h: DVector::from_vec(vec![b]),
    }
}

#[test]
fn augmented_data_are_the_block_formulas() {
    let hard = DenseQp {
        P: DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]),
        q: DVector::from_vec(vec![1.0, -1.0]),
        G: DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        h: DVector::from_vec(vec![7.0, 8.0, 9.0]),
    };
    let w = SoftWeights::default().with_rho(3.0).with_epsilon(0.25);
    let soft = SoftenedQp::new(&hard, 1..3, w).unwrap();
    let qp = soft.qp();
    #[rustfmt::skip]
    let P = DMatrix::from_row_slice(4, 4, &[
        2.0, 0.5, 0.0, 0.0,
        0.5, 1.0, 0.0, 0.0,
        0.0, 0.0, 0.25, 0.0,
        0.0, 0.0, 0.0, 0.25,
    ]);
    #[rustfmt::skip]
    let G = DMatrix::from_row_slice(5, 4, &[
        1.0, 2.0, 0.0, 0.0,
        3.0, 4.0, -1.0, 0.0,
        5.0, 6.0, 0.0, -1.0,
        0.0, 0.0, -1.0, 0.0,
        0.0, 0.0, 0.0, -1.0,
    ]);
    assert_eq!(qp.P, P);
    assert_eq!(qp.q.as_slice(), &[1.0, -1.0, 3.0, 3.0]);
    assert_eq!(qp.G, G);
    assert_eq!(qp.h.as_slice(), &[7.0, 8.0, 9.0, 0.0, 0.0]);
    assert_eq!(
        (soft.n_hard_vars(), soft.n_slacks(), soft.rows()),
        (2, 2, 1..3)
    );
    let (U, s) = soft
        .split(&DVector::from_vec(vec![1.0, 2.0, 3.0, 4.0]))
        .unwrap();
    assert_eq!(
        (U.as_slice(), s.as_slice()),
        (&[1.0, 2.0][..], &[3.0, 4.0][..])
    );
}

#[test]
fn exact_above_the_multiplier_and_not_below() {
    // λ* = 3 − 1 = 2. With ρ = 2.5 the slack stays 0 and x = 1; with
    // ρ = 1 (ε = 0.5) the softened problem is
    // min ½(x − 3)² + σ + ¼σ² s.t. x − σ ≤ 1: on the row x = 1 + σ,
    // d/dσ = (σ − 2) + 1 + σ/2 = 0 gives σ = 2/3 (by hand).
    let hard = one_row(3.0, 1.0);
    let base = ActiveSetBackend::default().solve(&hard).unwrap();
    assert!((multiplier_norm(&hard, &base, 0..1).unwrap() - 2.0).abs() < 1e-14);
    for backend in [true, false] {
        let solve = |w: SoftWeights| {
            let soft = SoftenedQp::new(&hard, 0..1, w).unwrap();
            if backend {
                soft.solve(&mut ActiveSetBackend::default()).unwrap()
            } else {
                soft.solve(&mut ClarabelBackend::default()).unwrap()
            }
        };
        let exact = solve(SoftWeights::default().with_rho(2.5).with_epsilon(0.5));
        assert_eq!(exact.status, QpStatus::Solved);
        assert!((exact.U[0] - 1.0).abs() < 1e-7 && exact.max_slack().abs() < 1e-7);
        let inexact = solve(SoftWeights::default().with_rho(1.0).with_epsilon(0.5));
        assert!(
            (inexact.sigma[0] - 2.0 / 3.0).abs() < 1e-7,
            "{}",
            inexact.sigma
        );
        assert!((inexact.U[0] - 5.0 / 3.0).abs() < 1e-7);
    }
}

#[test]
fn weights_and_ranges_are_validated_by_name() {
    let hard = one_row(3.0, 1.0);
    let cases = [
        (SoftWeights::default().with_rho(0.0), "invalid data: rho = 0 is outside (0, ∞): the L1 weight must be positive and finite"),
        (SoftWeights::default().with_rho(f64::INFINITY), "invalid data: rho = inf is outside (0, ∞): the L1 weight must be positive and finite"),
        (SoftWeights::default().with_epsilon(-1.0), "invalid data: epsilon = -1 is outside (0, ∞): the quadratic weight must be positive and finite"),
        (SoftWeights::default().with_epsilon(f64::NAN), "invalid data: epsilon = NaN is outside (0, ∞): the quadratic weight must be positive and finite"),
    ];
    for (w, msg) in cases {
        assert_eq!(
            SoftenedQp::new(&hard, 0..1, w).unwrap_err().to_string(),
            msg
        );
    }
    let w = SoftWeights::default();
    #[allow(clippy::reversed_empty_ranges)]
    let backwards = 1..0;
    assert_eq!(
        SoftenedQp::new(&hard, backwards, w).unwrap_err(),
        SoftError::EmptyRows { start: 1, end: 0 }
    );
    assert_eq!(
        SoftenedQp::new(&hard, 0..0, w).unwrap_err().to_string(),
        "the softened rows 0..0 are empty: soften at least one row"
    );
    assert_eq!(
        SoftenedQp::new(&hard, 0..2, w).unwrap_err().to_string(),
        "the softened rows 0..2 exceed the QP's 1 rows"
    );
    let mut bad = hard.clone();
    bad.h[0] = f64::NAN;
    assert_eq!(
        SoftenedQp::new(&bad, 0..1, w).unwrap_err().to_string(),
        "invalid data: h[0,0] = NaN is not finite"
    );
    let soft = SoftenedQp::new(&hard, 0..1, w).unwrap();
    assert_eq!(
        soft.split(&DVector::zeros(3)).unwrap_err().to_string(),
        "invalid data: x is 3×1, expected 2×1"
    );
}

#[test]
fn multipliers_of_an_unsolved_or_inaccurate_answer_are_refused() {
    let hard = one_row(3.0, 1.0);
    let mut sol = ActiveSetBackend::default().solve(&hard).unwrap();
    sol.z[0] = 1.0; // stationarity now fails by 1
    assert!(matches!(
        multiplier_norm(&hard, &sol, 0..1),
        Err(SoftError::Inaccurate { .. })
    ));
    sol.status = QpStatus::MaxIterations;
    assert_eq!(
        multiplier_norm(&hard, &sol, 0..1).unwrap_err().to_string(),
        "the hard QP is max_iterations, not solved: its multipliers are no optimum's"
    );
}

#[test]
fn the_cell_rows_of_problem_10_are_found_and_other_layouts_refused() {
    let set = crate::eq10_problem::InputSet::uniform(&DVector::from_vec(vec![0.5]), 2).unwrap();
    let mut qp =
        crate::eq10_problem::qp_with_input_rows(&DMatrix::identity(2, 2), &set, 4).unwrap();
    assert_eq!(problem_10_cell_rows(&qp).unwrap(), 0..4);
    assert_eq!(
        SoftenedQp::problem_10(&qp, SoftWeights::default())
            .unwrap()
            .n_slacks(),
        4
    );
    qp.G[(5, 0)] = 2.0;
    assert_eq!(
        problem_10_cell_rows(&qp).unwrap_err().to_string(),
        "the QP is not in the layout of (10): row 5 of G is not the input row e_1"
    );
    let no_cells =
        crate::eq10_problem::qp_with_input_rows(&DMatrix::identity(2, 2), &set, 0).unwrap();
    assert!(matches!(
        problem_10_cell_rows(&no_cells),
        Err(SoftError::EmptyRows { .. })
    ));
}

// The reported violation is the plan's own, `max(0, g_iᵀ U − h_i)`
// recomputed from `U`, on both back ends, at a weight ratio `ρ/ε = 10¹⁴`
// where the returned slacks carry cancellation: two soft rows `x ≤ −1`,
// `y ≤ −2` against the hard `x ≥ 1`, `y ≥ 1` (least violations 2 and 3,
// by hand), with a cost pulling towards `(3, −4)`.
#[test]
fn the_reported_violation_is_the_plans_own() {
    let hard = DenseQp {
        P: DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]),
        q: DVector::from_vec(vec![-6.0, 4.0]),
        G: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]),
        h: DVector::from_vec(vec![-1.0, -2.0, -1.0, -1.0]),
    };
    let weights = SoftWeights::default().with_rho(1e4).with_epsilon(1e-10);
    let soft = SoftenedQp::new(&hard, 0..2, weights).unwrap();
    let mut clarabel = ClarabelBackend::default();
    let mut active = ActiveSetBackend::default();
    for sol in [
        soft.solve(&mut clarabel).unwrap(),
        soft.solve(&mut active).unwrap(),
    ] {
        assert_eq!(sol.status, QpStatus::Solved);
        // Independently of the crate's code: the rows' residuals at U.
        let own: Vec<f64> = (0..2)
            .map(|i| (hard.G.row(i) * &sol.U)[0] - hard.h[i])
            .map(|v| v.max(0.0))
            .collect();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * b.abs().max(1.0);
        assert!(sol.violation.iter().zip(&own).all(|(&a, &b)| close(a, b)));
        assert!(close(sol.max_slack(), own[0].max(own[1])));
        assert!(close(sol.total_slack(), own[0] + own[1]));
        // The least violations, by hand: U = (1, 1), violations 2 and 3.
        assert!((sol.max_slack() - 3.0).abs() < 1e-6 && (sol.total_slack() - 5.0).abs() < 1e-6);
    }
}
