//! The two QP back ends agree: the dual active-set solver
//! (`ccmpc::qp::active_set`) and clarabel's interior-point method reach the
//! same optimum and the same infeasibility verdict, and every answer the
//! active-set solver calls solved passes the independent KKT check of
//! `ccmpc::qp::kkt`.
//!
//! References used here, each independent of the active-set code:
//! clarabel (a different algorithm), closed forms (box projections, 1-D
//! problems, an equality-constrained minimum-norm point), and QPs built from
//! their KKT conditions (a chosen `x*`, active rows and `z* ≥ 0` fix `q` and
//! `h`, so `x*` is the unique optimum because `P ≻ 0`).
//!
//! Tolerances: `1e-7 · max(1, ‖x‖)` between back ends (clarabel is run
//! with its stopping tolerances at `1e-11`, see [`clarabel`]; the
//! moderately conditioned `P` drawn here keeps `x` within a small multiple
//! of that);
//! `1e-9` on the KKT residuals (the crate-wide acceptance level).

use crate::common::qp::*;
use crate::common::{gaussian_matrix, gaussian_vector, proptest_config};
use approx::assert_relative_eq;
use ccmpc::linalg::InputError;
use ccmpc::qp::active_set::{ActiveSetBackend, ActiveSetSettings, Start};
use ccmpc::qp::kkt::kkt_residuals;
use ccmpc::qp::{DenseQp, QpBackend, QpError, QpStatus};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn dims() -> impl Strategy<Value = (usize, usize, u64)> {
    (1usize..=30).prop_flat_map(|n| (Just(n), 0usize..=3 * n, any::<u64>()))
}

/// `(n, m, k, seed)` with `k ≤ min(n, m)` rows active.
fn constructed_dims() -> impl Strategy<Value = (usize, usize, usize, u64)> {
    (1usize..=30)
        .prop_flat_map(|n| (Just(n), 0usize..=3 * n))
        .prop_flat_map(|(n, m)| (Just(n), Just(m), 0..=n.min(m), any::<u64>()))
}

proptest! {
    #![proptest_config(proptest_config(48, 2021))]

    #[test]
    fn random_feasible_qps_agree_with_clarabel((n, m, seed) in dims()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let qp = random_feasible(&mut rng, n, m);
        check_against_clarabel(&qp);
    }

    #[test]
    fn constructed_qps_reach_their_optimum_in_both_back_ends(
        (n, m, k, seed) in constructed_dims()
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (qp, x_star) = constructed(&mut rng, n, m, k);
        let sol = check_against_constructed(&qp, &x_star);
        // The active set is the constructed one (strict complementarity).
        prop_assert_eq!(sol.z.iter().filter(|&&z| z > 0.0).count(), k);
    }

    #[test]
    fn contradictory_rows_are_infeasible_for_both((n, m, seed) in dims(), three in any::<bool>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut qp = random_feasible(&mut rng, n, m);
        // A pair g ≤ a, −g ≤ b with a + b < 0; or, with `three`, rows
        // g₁ ≤ a, g₂ ≤ b, −(α g₁ + β g₂) ≤ c with α a + β b + c < 0
        // (Farkas: the combination α·row₁ + β·row₂ + row₃ reads 0 ≤ < 0).
        let g1 = gaussian_vector(&mut rng, n);
        let a = normal(&mut rng);
        let gap = 0.01 + rng.random::<f64>();
        let (rows, rhs) = if three {
            let g2 = gaussian_vector(&mut rng, n);
            let b = normal(&mut rng);
            let (alpha, beta) = (0.1 + rng.random::<f64>(), 0.1 + rng.random::<f64>());
            let g3 = -(&g1 * alpha + &g2 * beta);
            (vec![g1, g2, g3], vec![a, b, -(alpha * a + beta * b) - gap])
        } else {
            (vec![g1.clone(), -g1], vec![a, -a - gap])
        };
        for (g, h) in rows.iter().zip(rhs) {
            insert_row(&mut rng, &mut qp, g, h);
        }
        let ours = cold(&qp);
        prop_assert_eq!(ours.status, QpStatus::Infeasible);
        let reference = clarabel(&qp);
        prop_assert!(reference.status.is_infeasible(), "clarabel: {}", reference.status);
    }

    #[test]
    fn duplicated_and_redundant_rows_change_nothing((n, m, k, seed) in constructed_dims()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut qp, x_star) = constructed(&mut rng, n, m, k);
        // Duplicates (exact and scaled by 2) of every tight row, and a
        // positive combination of the tight rows with its combined bound:
        // implied by the rows it combines and tight at x*, so x* stays the
        // optimum (same z*, zero on the new rows).
        let tight: Vec<usize> = (0..m)
            .filter(|&i| (qp.h[i] - qp.G.row(i).transpose().dot(&x_star)).abs() < 1e-12 * (1.0 + qp.h[i].abs()))
            .collect();
        let base = qp.clone();
        let mut combo = DVector::zeros(n);
        let mut combo_h = 0.0;
        for &i in &tight {
            let g = base.G.row(i).transpose();
            insert_row(&mut rng, &mut qp, &g, base.h[i]);
            insert_row(&mut rng, &mut qp, &(&g * 2.0), 2.0 * base.h[i]);
            let w = rng.random::<f64>();
            combo += &g * w;
            combo_h += w * base.h[i];
        }
        if !tight.is_empty() {
            insert_row(&mut rng, &mut qp, &combo, combo_h);
        }
        check_against_constructed(&qp, &x_star);
    }

    #[test]
    fn nearly_parallel_rows_agree_with_clarabel((n, m, k, seed) in constructed_dims()) {
        // Every tight row gets a twin whose normal and bound differ by
        // 1e-9 (entries of size 1). The twins move the optimum by an amount
        // that depends on the conditioning of the rows (1e-7 was seen for
        // n = 2), so x* of the unperturbed QP is no reference here: the
        // references are clarabel and the KKT check.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut qp, x_star) = constructed(&mut rng, n, m, k);
        let base = qp.clone();
        for i in 0..m {
            if base.h[i] - base.G.row(i).transpose().dot(&x_star) < 1e-12 * (1.0 + base.h[i].abs()) {
                let g = base.G.row(i).transpose() + gaussian_vector(&mut rng, n) * 1e-9;
                let h = base.h[i] + 1e-9 * normal(&mut rng);
                insert_row(&mut rng, &mut qp, &g, h);
            }
        }
        let ours = cold(&qp);
        assert_kkt(&qp, &ours);
        // clarabel at gap 1e-11 sometimes stops at AlmostSolved on these
        // pairs (its KKT system is as ill-conditioned as the pair); it is
        // compared where it claims Solved, and must never conclude more.
        let reference = clarabel(&qp);
        prop_assert!(
            matches!(reference.status, QpStatus::Solved | QpStatus::AlmostSolved),
            "clarabel: {}", reference.status
        );
        if reference.status == QpStatus::Solved {
            assert_same_objective(&ours, &reference);
            if resolved(&qp, &reference) {
                assert_same_x(&ours.x, &reference.x, "active set vs clarabel");
            }
        }
    }

    #[test]
    fn the_path_is_invariant_under_positive_row_scaling(
        (n, m, k, seed) in constructed_dims()
    ) {
        // Row i times s_i > 0 (s_i = 10^u, u uniform in [−9, 9]) is the
        // same constraint; every test of the iteration is invariant under
        // it (the violation over ‖g_i‖₂ that picks the row, the dependence
        // tests ‖d₂‖ ≤ tol ‖d‖ and r_j ‖g_j‖₂ > tol ‖g_p‖₂, the step ratios
        // u_j / r_j, since u_j and r_j both scale by 1 / s_j). So the solve
        // takes the same adds and drops in the same order: the same
        // iterations and active set, the same x, and z_i / s_i.
        // Constructed QPs (k rows tight at x*) and random feasible ones (more
        // rows tight, more drops on the way).
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let qp = if k % 2 == 0 {
            constructed(&mut rng, n, m, k).0
        } else {
            random_feasible(&mut rng, n, m)
        };
        let s = DVector::from_fn(m, |_, _| 10f64.powf(18.0 * rng.random::<f64>() - 9.0));
        let mut scaled = qp.clone();
        for i in 0..m {
            scaled.G.row_mut(i).scale_mut(s[i]);
            scaled.h[i] *= s[i];
        }
        let (mut a, mut b) = (cold_backend(), cold_backend());
        let (sa, sb) = (a.solve(&qp).unwrap(), b.solve(&scaled).unwrap());
        prop_assert_eq!(sa.status, QpStatus::Solved);
        prop_assert_eq!(sb.status, QpStatus::Solved);
        prop_assert_eq!(sa.iterations, sb.iterations);
        prop_assert_eq!(a.active_set(), b.active_set());
        assert_kkt(&qp, &sa);
        assert_same_x(&sb.x, &sa.x, "scaled vs unscaled");
        for i in 0..m {
            let z = sb.z[i] * s[i];
            prop_assert!((z - sa.z[i]).abs() <= 1e-9 * (1.0 + sa.z[i].abs()), "z_{}: {:e} vs {:e}", i, z, sa.z[i]);
        }
    }

    #[test]
    fn a_degenerate_optimum_far_from_the_origin_is_found(
        n in 2usize..=8, extra in 0usize..=4, log_c in 4i32..=9, seed in any::<u64>()
    ) {
        // The optimum x* = v lies at |v| ≈ 10^log_c, on n − 1 + extra rows
        // whose normals are orthogonal to v, so h = G v is zero up to
        // rounding while each product g_ic x_c is of size |g| |v|: a row
        // tight at x* reads as violated by about ε |g|₁ |x|_∞ unless the
        // feasibility test scales with that (the row norms times |x|_∞,
        // not only |h|). With more tight rows than the n − 1 independent
        // normals orthogonal to v, and some multipliers zero, the vertex is
        // degenerate; a test that cannot tell rounding from violation cycles
        // between equivalent active sets until the iteration cap. KKT
        // construction as in the test below.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let P = random_pd(&mut rng, n);
        let v = gaussian_vector(&mut rng, n) * 10f64.powi(log_c);
        let axis = v.normalize();
        let k = n - 1 + extra;
        let mut G = gaussian_matrix(&mut rng, k, n);
        for i in 0..k {
            let g = G.row(i).transpose();
            let g = &g - &axis * axis.dot(&g);
            G.set_row(i, &g.transpose());
        }
        let h = &G * &v;
        let z = DVector::from_fn(k, |_, _| {
            if rng.random::<f64>() < 0.4 { 0.0 } else { 0.1 + rng.random::<f64>() }
        });
        let q = -(&P * &v) - G.transpose() * &z;
        let qp = DenseQp { P, q, G, h };
        let ours = cold(&qp);
        prop_assert_eq!(ours.status, QpStatus::Solved, "{} iterations", ours.iterations);
        let gap = (&ours.x - &v).amax();
        prop_assert!(gap <= 1e-9 * v.norm(), "active set vs vertex: {:e}", gap);
        // Not `assert_kkt`: `kkt_residuals` scales the primal infeasibility
        // by 1 + |h|_∞ alone, and h ≈ 0 here while the rounding of G x is
        // about ε |G| |x|.
        let kkt = kkt_residuals(&qp, &ours.x, &ours.z);
        prop_assert!(kkt.stationarity < KKT && kkt.complementarity < KKT, "{:?}", kkt);
    }

    #[test]
    fn vertex_with_more_tight_rows_than_variables_is_found(
        n in 1usize..=20, extra in 1usize..=20, inactive in 0usize..=20,
        weak in any::<bool>(), seed in any::<u64>()
    ) {
        // KKT construction: x* = v, the first n + extra rows tight at v
        // (their normals necessarily dependent) with multipliers z* > 0, or
        // with `weak` some of them zero; the rest slack. Then
        // q = −P v − Gᵀ z*, and v is the unique optimum (P ≻ 0).
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let P = random_pd(&mut rng, n);
        let v = gaussian_vector(&mut rng, n);
        let k = n + extra;
        let m = k + inactive;
        let G = gaussian_matrix(&mut rng, m, n);
        let mut h = &G * &v;
        for i in k..m {
            h[i] += 0.1 + rng.random::<f64>();
        }
        let z = DVector::from_fn(m, |i, _| {
            if i >= k || (weak && rng.random::<f64>() < 0.3) { 0.0 } else { 0.1 + rng.random::<f64>() }
        });
        let q = -(&P * &v) - G.transpose() * &z;
        let qp = DenseQp { P, q, G, h };
        let ours = cold(&qp);
        assert_kkt(&qp, &ours);
        let gap = (&ours.x - &v).amax();
        prop_assert!(gap <= 1e-9 * v.norm().max(1.0), "active set vs vertex: {:e}", gap);
        let reference = clarabel(&qp);
        prop_assert_eq!(reference.status, QpStatus::Solved);
        assert_same_objective(&ours, &reference);
        if !weak {
            // Strictly complementary: clarabel's x is accurate (see `resolved`).
            assert_same_x(&reference.x, &v, "clarabel vs vertex");
        }
    }

    #[test]
    fn warm_started_sequences_match_cold_starts_and_clarabel(
        n in 3usize..=20, seed in any::<u64>()
    ) {
        // A sequence of related QPs: fixed P, G, h; q turns on a circle, so
        // the optimum slides along the boundary and the active set changes.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let base = random_feasible(&mut rng, n, 4 * n);
        let (a, b) = (gaussian_vector(&mut rng, n) * 20.0, gaussian_vector(&mut rng, n) * 20.0);
        let mut warm = ActiveSetBackend::default();
        let mut previous: Option<Vec<usize>> = None;
        let mut changes = 0;
        let steps = 24;
        for k in 0..steps {
            let theta = std::f64::consts::TAU * k as f64 / steps as f64;
            let qp = DenseQp { q: &a * theta.cos() + &b * theta.sin(), ..base.clone() };
            let w = warm.solve(&qp).expect("valid QP");
            assert_kkt(&qp, &w);
            if k > 0 {
                assert!(matches!(warm.last_start(), Start::Warm { .. }));
            }
            // Warm and cold starts end on the same face: x agrees to
            // rounding (1e-9 leaves room for the condition of the rows).
            let c = cold(&qp);
            let gap = (&w.x - &c.x).amax();
            prop_assert!(gap <= 1e-9 * w.x.norm().max(1.0), "warm vs cold: {:e}", gap);
            let reference = clarabel(&qp);
            assert_same_objective(&w, &reference);
            if resolved(&qp, &reference) {
                assert_same_x(&w.x, &reference.x, "warm vs clarabel");
            }
            let mut set = warm.active_set().to_vec();
            set.sort_unstable();
            if previous.as_ref().is_some_and(|p| *p != set) {
                changes += 1;
            }
            previous = Some(set);
        }
        // A precondition of the test, not a property of the solver: a case
        // counts only if the sequence moved the active set (the few that
        // do not, mostly n = 3, are drawn again). The box test below moves
        // it at every step by construction.
        prop_assume!(changes >= 4, "only {} active-set changes", changes);
    }
}

#[test]
fn warm_start_tracks_a_box_projection_whose_active_set_changes_every_step() {
    // min ½ Σ d_i (x_i − c_i)² s.t. |x_i| ≤ 1 is separable: x_i =
    // clip(c_i, −1, 1), with multiplier d_i (|c_i| − 1) on the active bound
    // (derived by hand). c_i = 2 sin(θ_k + φ_i) with the phases spread so
    // that some coordinate crosses ±1 between any two steps.
    let n = 20;
    let d = DVector::from_fn(n, |i, _| 1.0 + 0.1 * i as f64);
    let mut G = DMatrix::zeros(2 * n, n);
    for i in 0..n {
        G[(i, i)] = 1.0;
        G[(n + i, i)] = -1.0;
    }
    let base = DenseQp {
        P: DMatrix::from_diagonal(&d),
        q: DVector::zeros(n),
        G,
        h: DVector::from_element(2 * n, 1.0),
    };
    let mut solver = ActiveSetBackend::default();
    let steps = 60;
    let mut previous: Option<Vec<usize>> = None;
    for k in 0..steps {
        let theta = 0.37 * k as f64;
        let c = DVector::from_fn(n, |i, _| {
            2.0 * (theta + std::f64::consts::TAU * i as f64 / n as f64).sin()
        });
        let qp = DenseQp {
            q: -c.component_mul(&d),
            ..base.clone()
        };
        let mut expected_set: Vec<usize> = (0..n)
            .filter_map(|i| {
                if c[i] > 1.0 {
                    Some(i)
                } else if c[i] < -1.0 {
                    Some(n + i)
                } else {
                    None
                }
            })
            .collect();
        expected_set.sort_unstable();
        if let Some(p) = &previous {
            assert_ne!(
                *p, expected_set,
                "test precondition: step {k} keeps the set"
            );
        }
        let sol = solver.solve(&qp).expect("valid QP");
        assert_kkt(&qp, &sol);
        for i in 0..n {
            assert_relative_eq!(sol.x[i], c[i].clamp(-1.0, 1.0), epsilon = 1e-12);
            let (z_up, z_lo) = (sol.z[i], sol.z[n + i]);
            let z_hand = d[i] * (c[i].abs() - 1.0).max(0.0);
            let z_got = if c[i] > 0.0 { z_up } else { z_lo };
            assert_relative_eq!(z_got, z_hand, epsilon = 1e-12);
        }
        let mut set = solver.active_set().to_vec();
        set.sort_unstable();
        assert_eq!(set, expected_set, "step {k}");
        if k > 0 {
            assert!(matches!(solver.last_start(), Start::Warm { .. }));
        }
        previous = Some(expected_set);
    }
}

#[test]
fn warm_set_that_is_not_dual_feasible_is_pruned() {
    // min ½‖x − c‖² s.t. x ≤ 1 (each coordinate): with c = (3, 3) both
    // bounds are active; with c = (−3, 3) the first bound's multiplier on
    // the old set is c₁ − 1 = −4 < 0, so the warm start must drop it.
    let base = DenseQp {
        P: DMatrix::identity(2, 2),
        q: DVector::from_vec(vec![-3.0, -3.0]),
        G: DMatrix::identity(2, 2),
        h: DVector::from_element(2, 1.0),
    };
    let mut solver = ActiveSetBackend::default();
    let first = solver.solve(&base).expect("valid QP");
    assert_eq!(first.status, QpStatus::Solved);
    assert_eq!(solver.active_set().len(), 2);
    let next = DenseQp {
        q: DVector::from_vec(vec![3.0, -3.0]),
        ..base
    };
    let sol = solver.solve(&next).expect("valid QP");
    assert_kkt(&next, &sol);
    assert_eq!(
        solver.last_start(),
        Start::Warm {
            kept: 1,
            offered: 2
        }
    );
    assert_relative_eq!(sol.x, DVector::from_vec(vec![-3.0, 1.0]), epsilon = 1e-14);
    assert_relative_eq!(sol.z, DVector::from_vec(vec![0.0, 2.0]), epsilon = 1e-14);
}

#[test]
fn warm_set_that_became_dependent_is_thinned() {
    // After a solve with two independent active rows, G changes (same
    // dimensions) so that the second row is a multiple of the first: the
    // warm start keeps one of them. Reference: clarabel and the closed
    // form x = (1, 1)·(b / 2) of min ½‖x‖² s.t. x₁ + x₂ ≥ b, b = 2.
    let first = DenseQp {
        P: DMatrix::identity(2, 2),
        q: DVector::from_vec(vec![3.0, 3.0]),
        G: DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -1.0]),
        h: DVector::from_element(2, -1.0),
    };
    let mut solver = ActiveSetBackend::default();
    assert_kkt(&first, &solver.solve(&first).expect("valid QP"));
    assert_eq!(solver.active_set().len(), 2);
    let next = DenseQp {
        P: DMatrix::identity(2, 2),
        q: DVector::zeros(2),
        G: DMatrix::from_row_slice(2, 2, &[-1.0, -1.0, -2.0, -2.0]),
        h: DVector::from_vec(vec![-2.0, -4.0]),
    };
    let sol = solver.solve(&next).expect("valid QP");
    assert_kkt(&next, &sol);
    assert_eq!(
        solver.last_start(),
        Start::Warm {
            kept: 1,
            offered: 2
        }
    );
    assert_relative_eq!(sol.x, DVector::from_vec(vec![1.0, 1.0]), epsilon = 1e-14);
    assert_same_x(&sol.x, &clarabel(&next).x, "active set vs clarabel");
}

#[test]
fn box_qp_has_its_projection_solution() {
    // min ½ (x − c)ᵀ D (x − c) s.t. −1 ≤ x ≤ 1 with D diagonal: x =
    // clip(c), multipliers d_i (|c_i| − 1)⁺ on the active side (by hand).
    let d = [2.0, 0.5, 1.0];
    let c = [3.0, -1.5, 0.25];
    let mut G = DMatrix::zeros(6, 3);
    for i in 0..3 {
        G[(i, i)] = 1.0;
        G[(3 + i, i)] = -1.0;
    }
    let qp = DenseQp {
        P: DMatrix::from_diagonal(&DVector::from_row_slice(&d)),
        q: DVector::from_fn(3, |i, _| -d[i] * c[i]),
        G,
        h: DVector::from_element(6, 1.0),
    };
    let sol = cold(&qp);
    assert_kkt(&qp, &sol);
    assert_relative_eq!(
        sol.x,
        DVector::from_vec(vec![1.0, -1.0, 0.25]),
        epsilon = 1e-14
    );
    let z = DVector::from_vec(vec![4.0, 0.0, 0.0, 0.0, 0.25, 0.0]);
    assert_relative_eq!(sol.z, z, epsilon = 1e-14);
}

#[test]
fn one_dimensional_qp_with_both_bounds() {
    // min 2x² + 3x (P = 4, q = 3) on [0.5, 2]: unconstrained −0.75 lies
    // left of the interval, so x = 0.5 with multiplier on −x ≤ −0.5 of
    // P x + q = 5 (by hand). The upper bound is slack.
    let qp = DenseQp {
        P: DMatrix::from_element(1, 1, 4.0),
        q: DVector::from_element(1, 3.0),
        G: DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
        h: DVector::from_vec(vec![2.0, -0.5]),
    };
    let sol = cold(&qp);
    assert_kkt(&qp, &sol);
    assert_relative_eq!(sol.x[0], 0.5, epsilon = 1e-15);
    assert_relative_eq!(sol.z[1], 5.0, epsilon = 1e-14);
    assert_relative_eq!(sol.z[0], 0.0, epsilon = 1e-15);
    assert_relative_eq!(sol.objective, 2.0, epsilon = 1e-14);
}

#[test]
fn opposite_rows_act_as_an_equality() {
    // aᵀx ≤ b and −aᵀx ≤ −b force aᵀx = b; min ½‖x‖² then gives the
    // minimum-norm point x = a b / ‖a‖² (closed form), and stationarity
    // x + a (z₁ − z₂) = 0 fixes z₁ − z₂ = −b / ‖a‖².
    let a = [1.0, -2.0, 2.0];
    let b = 3.0;
    let qp = DenseQp {
        P: DMatrix::identity(3, 3),
        q: DVector::zeros(3),
        G: DMatrix::from_row_slice(2, 3, &[a[0], a[1], a[2], -a[0], -a[1], -a[2]]),
        h: DVector::from_vec(vec![b, -b]),
    };
    let sol = cold(&qp);
    assert_kkt(&qp, &sol);
    let x = DVector::from_row_slice(&a) * (b / 9.0);
    assert_relative_eq!(sol.x, x, epsilon = 1e-14);
    assert_relative_eq!(sol.z[0] - sol.z[1], -b / 9.0, epsilon = 1e-14);
    assert_same_x(&sol.x, &clarabel(&qp).x, "active set vs clarabel");
}

#[test]
fn unconstrained_and_inactive_cases_return_the_newton_point() {
    // m = 0 and a slack row: x = −P⁻¹ q = (1, −1) for P = diag(2, 4),
    // q = (−2, 4) (by hand), no multiplier.
    let P = DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 4.0]));
    let q = DVector::from_vec(vec![-2.0, 4.0]);
    for (G, h) in [
        (DMatrix::zeros(0, 2), DVector::zeros(0)),
        (
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            DVector::from_element(1, 5.0),
        ),
    ] {
        let qp = DenseQp {
            P: P.clone(),
            q: q.clone(),
            G,
            h,
        };
        let sol = cold(&qp);
        assert_kkt(&qp, &sol);
        assert_relative_eq!(sol.x, DVector::from_vec(vec![1.0, -1.0]), epsilon = 1e-15);
        assert_eq!(sol.iterations, 0);
    }
}

#[test]
fn a_changed_hessian_is_refactored_and_a_stored_one_reused() {
    // The cache must not serve a stale factor: the same backend solves two
    // QPs that differ only in P, and both answers must match clarabel.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let first = random_feasible(&mut rng, 10, 30);
    let second = DenseQp {
        P: random_pd(&mut rng, 10),
        ..first.clone()
    };
    let mut solver = ActiveSetBackend::default();
    for qp in [&first, &second, &first] {
        let sol = solver.solve(qp).expect("valid QP");
        assert_kkt(qp, &sol);
        assert_same_x(&sol.x, &clarabel(qp).x, "active set vs clarabel");
    }
    // set_hessian + solve_with gives the answer of solve.
    solver
        .set_hessian(&second.P)
        .expect("P is positive definite");
    let with = solver
        .solve_with(&second.q, &second.G, &second.h)
        .expect("valid data");
    assert_kkt(&second, &with);
    assert_same_x(&with.x, &cold(&second).x, "solve_with vs solve");
}

#[test]
fn hessian_that_is_not_positive_definite_is_an_error() {
    let G = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    for P in [
        DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]), // eigenvalues 3, −1
        DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]), // eigenvalues 2, 0
    ] {
        let qp = DenseQp {
            P,
            q: DVector::zeros(2),
            G: G.clone(),
            h: DVector::zeros(1),
        };
        let err = ActiveSetBackend::default().solve(&qp).unwrap_err();
        assert!(
            matches!(err, QpError::Input(InputError::NotPositiveDefinite { .. })),
            "{err}"
        );
        assert!(
            err.to_string()
                .starts_with("invalid QP data: P is not positive definite"),
            "{err}"
        );
    }
}

#[test]
fn malformed_data_are_errors_naming_the_value() {
    let good = DenseQp {
        P: DMatrix::identity(2, 2),
        q: DVector::zeros(2),
        G: DMatrix::zeros(1, 2),
        h: DVector::zeros(1),
    };
    let wrong_g = DenseQp {
        G: DMatrix::zeros(1, 3),
        ..good.clone()
    };
    let err = ActiveSetBackend::default().solve(&wrong_g).unwrap_err();
    assert_eq!(err.to_string(), "invalid QP data: G is 1×3, expected 1×2");
    let mut nan_h = good.clone();
    nan_h.h[0] = f64::NAN;
    let err = ActiveSetBackend::default().solve(&nan_h).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: h[0,0] = NaN is not finite"
    );
    let mut nan_p = good.clone();
    nan_p.P[(1, 0)] = f64::NAN;
    let err = ActiveSetBackend::default().solve(&nan_p).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: P[1,0] = NaN is not finite"
    );
    // The same checks guard solve_with.
    let mut solver = ActiveSetBackend::default();
    solver
        .set_hessian(&good.P)
        .expect("identity is positive definite");
    let err = solver
        .solve_with(&DVector::zeros(3), &good.G, &good.h)
        .unwrap_err();
    assert_eq!(err.to_string(), "invalid QP data: q is 3×1, expected 2×1");
    let err = solver.solve_with(&good.q, &good.G, &nan_h.h).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: h[0,0] = NaN is not finite"
    );
    let err = solver.set_hessian(&DMatrix::zeros(2, 3)).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: P is 2×3, expected a square matrix"
    );
}

#[test]
fn iteration_cap_is_reported_not_solved() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qp = random_feasible(&mut rng, 20, 60);
    let full = cold(&qp);
    assert!(
        full.iterations > 2,
        "test precondition: more than two steps"
    );
    let settings = ActiveSetSettings::default()
        .with_max_iterations(2)
        .with_warm_start(false);
    let capped = ActiveSetBackend::new(settings)
        .expect("valid settings")
        .solve(&qp)
        .expect("valid QP");
    assert_eq!(capped.status, QpStatus::MaxIterations);
    assert_eq!(capped.iterations, 2);
}
