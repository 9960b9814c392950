//! The fast routes of the performance work agree with the reference routes:
//! the block tightening with the dense formula (17), the controller's
//! in-place QP with the dense assembly of (10)–(12), the exact Chebyshev
//! route with the clarabel LP, and the parallel Voronoi cells with the
//! sequential ones.

use crate::common::geometry::instance;
use crate::common::section4::{objective, paper_controller, paper_setup, rectangle, step_input};
use ccmpc::controller::StepInput;
use ccmpc::eq01_continuous_model::StateLayout;
use ccmpc::eq06_voronoi_cell::{voronoi_cells, voronoi_cells_par};
use ccmpc::eq10_problem::assemble_qp;
use ccmpc::eq12_cell_constraint::{extend_cell, HorizonCell};
use ccmpc::eq15_disturbance_covariance::constant_mu_Delta;
use ccmpc::eq17_closed_form_bound::{block_bound, closed_form_bound, PositionRows};
use ccmpc::geometry::chebyshev::chebyshev_centre_fast;
use ccmpc::geometry::{chebyshev_centre, ConvexPolygon};
use ccmpc::prop1_error_covariance::ErrorMoments;
use ccmpc::qp::QpStatus;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rounding of the two routes of (17): both evaluate the same products
/// `h_jᵀ G_{pos,l} Σ_Ξ G_{pos,l}ᵀ h_j` in different orders, with `d ≤ 150`
/// terms, so they agree to a few hundred ulps of the scale
/// `√(α q) + |M_l μ|` of each entry; `1e-12` is the required bound and
/// about 5000 ulps.
const BLOCK_REL: f64 = 1e-12;

fn random_matrix(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// A random covariance `A Aᵀ + 0.1 I` (`d × d`, positive definite).
fn random_spd(rng: &mut ChaCha8Rng, d: usize) -> DMatrix<f64> {
    let A = random_matrix(rng, d, d);
    let S = &A * A.transpose() + DMatrix::identity(d, d) * 0.1;
    (&S + S.transpose()) * 0.5
}

/// A random bounded cell: `s` unit normals at sorted random angles (gaps
/// below π so that the polygon is bounded), offsets in [1, 5].
fn random_cell(rng: &mut ChaCha8Rng, s: usize) -> (DMatrix<f64>, DVector<f64>) {
    let tau = std::f64::consts::TAU;
    let start: f64 = rng.random_range(0.0..tau);
    let H = DMatrix::from_fn(s, 2, |j, c| {
        let a = start + tau * (j as f64 + 0.3 * rng.random_range(0.0..1.0)) / s as f64;
        if c == 0 {
            a.cos()
        } else {
            a.sin()
        }
    });
    let theta = DVector::from_fn(s, |_, _| rng.random_range(1.0..5.0));
    (H, theta)
}

/// The block route of (17) equals the dense formula on random data: random
/// layouts `(n₁, n₂)`, horizons, cells (rows not of unit norm), `G_ε`,
/// `G_γ`, `Σ_Ξ` and `μ_Ξ`. A swapped `x`/`y` row, a wrong horizon block or
/// a missing `G_γ` part changes the result at order one.
#[test]
fn block_tightening_equals_the_dense_formula_17() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for case in 0..40 {
        let layout = StateLayout::new(rng.random_range(0..3), rng.random_range(0..3));
        let n = layout.n();
        let p = rng.random_range(1..4);
        let N_p = rng.random_range(1..8);
        let s = rng.random_range(3..9);
        let G_eps = random_matrix(&mut rng, n * N_p, n * N_p);
        let G_gamma = random_matrix(&mut rng, n * N_p, p * N_p);
        let d = (n + p) * N_p;
        let Sigma_Xi = random_spd(&mut rng, d);
        let mu_Xi = DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0));
        let alpha = rng.random_range(1.0..100.0);
        let (H_W, theta) = random_cell(&mut rng, s);
        let H_W = H_W * rng.random_range(0.5..3.0);

        let cell = HorizonCell::new(extend_cell(&H_W, layout).unwrap(), theta, N_p).unwrap();
        let M = cell.disturbance_map(&G_eps, &G_gamma).unwrap();
        let dense = closed_form_bound(&M, &Sigma_Xi, &mu_Xi, alpha).unwrap();

        let rows = PositionRows::new(&G_eps, &G_gamma, layout).unwrap();
        let P = rows.covariances(&Sigma_Xi).unwrap();
        let means = rows.means(&mu_Xi).unwrap();
        let fast = block_bound(&H_W, &P, &means, alpha).unwrap();

        assert_eq!(fast.len(), dense.len());
        for r in 0..dense.len() {
            let Ml = M.row(r);
            let scale = (alpha * (Ml * &Sigma_Xi * Ml.transpose())[(0, 0)]).sqrt()
                + (Ml * &mu_Xi)[(0, 0)].abs();
            assert!(
                (fast[r] - dense[r]).abs() <= BLOCK_REL * scale,
                "case {case}, row {r}: blocks {} vs dense {} (scale {scale})",
                fast[r],
                dense[r]
            );
        }
    }
}

/// The controller's in-place QP equals the dense assembly of (10)–(12) with
/// the dense bound (17), from the controller's own `Σ_Ξ` and `μ_Ξ`, for
/// random `Σ_ε(k−1)`, `μ_ε(k−1)`, estimates and known perturbations, over
/// several steps (so that the QP buffer and the covariance cache are
/// reused, hit and missed, and the mean cache hit and missed by a new
/// `μ_ε(k−1)` alone and by a new `μ_d` alone), and for cells with different
/// numbers of facets.
#[test]
fn the_controller_qp_equals_the_dense_assembly() {
    let setup = paper_setup();
    let mut ctrl = paper_controller(&setup);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let layout = setup.plant.model().layout();
    let pentagon = {
        let p = ConvexPolygon::from_vertices(vec![
            [0.0, -10.0],
            [10.0, -10.0],
            [10.0, -2.0],
            [4.0, 0.0],
            [0.0, 0.0],
        ])
        .unwrap();
        p.halfplanes()
    };
    let mut Sigma_prev = setup.plant.Sigma_delta().clone();
    let mut mu_prev = DVector::zeros(4);
    let mut mu_d = DVector::zeros(4);
    for k in 0..8 {
        let (H_W, theta) = if k % 3 == 2 {
            pentagon.clone()
        } else {
            rectangle(0.0, 10.0, -10.0, 0.0)
        };
        // New Σ_ε(k−1), μ_ε(k−1) at even steps; a new μ_d at k ≡ 0, 1
        // (mod 4). The mean cache misses by μ_d alone at k = 1, 5, by μ_ε
        // alone at k = 2, 6, and hits at k = 3, 7.
        if k % 2 == 0 {
            let A = random_matrix(&mut rng, 4, 4) * 0.1;
            Sigma_prev = setup.plant.Sigma_delta() + &A * A.transpose();
            mu_prev = DVector::from_fn(4, |_, _| rng.random_range(-0.05..0.05));
        }
        if k % 4 < 2 {
            mu_d = DVector::from_vec(vec![0.0, rng.random_range(0.0..2.0), 0.0, 2.0]);
        }
        let moments = ErrorMoments::new(Sigma_prev.clone(), mu_prev.clone()).unwrap();
        let x_hat = DVector::from_fn(4, |i, _| {
            if i % 2 == 0 {
                rng.random_range(2.0..8.0) * if i == 0 { 1.0 } else { -1.0 }
            } else {
                rng.random_range(-0.5..0.5)
            }
        });
        let objective = objective(5.0, -5.0);
        let report = ctrl
            .step(&StepInput {
                mu_d: &mu_d,
                ..step_input(&x_hat, (&H_W, &theta), &objective, &moments)
            })
            .unwrap();

        // The dense reference: (15), (17) from M, (12), (11), (10).
        let dist = ctrl.disturbance();
        let pred = ctrl.prediction();
        let Sigma_Xi = dist.sigma_Xi(&Sigma_prev).unwrap();
        let mu_Delta = constant_mu_Delta(&ctrl.mu_delta(&mu_d).unwrap(), 10);
        let mu_Xi = dist.mu_Xi(moments.mu_eps(), &mu_Delta).unwrap();
        let cell = HorizonCell::new(extend_cell(&H_W, layout).unwrap(), theta.clone(), 10).unwrap();
        let M = cell.disturbance_map(&pred.G_eps, &pred.G_gamma).unwrap();
        let b = closed_form_bound(&M, &Sigma_Xi, &mu_Xi, ctrl.alpha()).unwrap();
        let (G_cell, h_cell) = cell.tightened_rows(&pred.G_u, &pred.F, &x_hat, &b).unwrap();
        let deviation = &pred.F * &x_hat + &pred.G_eps * mu_Xi.rows(0, 40) - objective.X0(10);
        let q = ctrl.cost().linear_term(&deviation, None).unwrap();
        let qp = assemble_qp(&ctrl.cost().P, &q, &G_cell, &h_cell, ctrl.input_set()).unwrap();

        let got = ctrl.last_qp();
        // Same products in a different order (the dense route multiplies
        // by the zero columns of H_i too): agreement to rounding of the
        // entries' scale (θ ≤ 10, b of order 10, G_u entries of order 1).
        let tol = 1e-12;
        assert_eq!(got.G.shape(), qp.G.shape(), "step {k}");
        assert!((&got.G - &qp.G).amax() <= tol, "step {k}: G differs");
        assert!((&got.h - &qp.h).amax() <= tol * 10.0, "step {k}: h differs");
        assert!(
            (&got.q - &qp.q).amax() <= tol * qp.q.amax().max(1.0),
            "step {k}: q differs"
        );
        assert!((&got.P - &qp.P).amax() <= 0.0, "step {k}: P differs");
        assert!(
            (&report.tightening - &b).amax() <= tol * 10.0,
            "step {k}: b differs"
        );
    }
}

/// The exact Chebyshev route equals the clarabel route on random Voronoi
/// cells and random convex polygons: the same optimal radius and the same
/// (unique, midpoint) centre, both to `1e-9 · scale`, well above the
/// `1e-12 · scale` to which each refined centre is exact
/// (`CHEBYSHEV_TOUCH_REL`'s reasoning) and far below any difference a
/// wrong optimum (a vertex that is not optimal, a non-midpoint) makes.
#[test]
fn exact_chebyshev_route_equals_the_clarabel_lp() {
    let mut checked = 0;
    for seed in 0..30u64 {
        let (w, agents) = instance(seed, 3 + (seed as usize % 6), 2 + (seed as usize % 9));
        let Ok(cells) = voronoi_cells(&w, &agents) else {
            continue;
        };
        for cell in cells {
            let slow = chebyshev_centre(&cell.H_W, &cell.theta).unwrap();
            let fast = chebyshev_centre_fast(&cell.H_W, &cell.theta).unwrap();
            assert_eq!(slow.status, QpStatus::Solved);
            assert_eq!(fast.status, QpStatus::Solved);
            let scale = cell.polygon.scale();
            let tol = 1e-9 * scale;
            assert!(
                (fast.radius - slow.radius).abs() <= tol,
                "seed {seed}: radius {} vs {}",
                fast.radius,
                slow.radius
            );
            for c in 0..2 {
                assert!(
                    (fast.centre[c] - slow.centre[c]).abs() <= tol,
                    "seed {seed}: centre {:?} vs {:?}",
                    fast.centre,
                    slow.centre
                );
            }
            // The enumeration's vertex is an optimum of the LP: its radius
            // is clarabel's to clarabel's tolerance.
            assert!((fast.lp_radius - slow.lp_radius).abs() <= 1e-6 * scale);
            assert_eq!(fast.touching, slow.touching, "seed {seed}");
            checked += 1;
        }
    }
    assert!(checked > 50, "only {checked} cells checked");
}

/// Segment-valued optimal sets and the cases the enumeration hands back to
/// clarabel: the rectangle's midpoint (by hand), the empty, the unbounded
/// LP and the unbounded optimal set give clarabel's outcome.
#[test]
fn exact_chebyshev_route_on_degenerate_cells() {
    // [0, 10] × [0, 2]: centres y = 1, 1 ≤ x ≤ 9, midpoint (5, 1), r = 1.
    let (H, t) = rectangle(0.0, 10.0, 0.0, 2.0);
    let c = chebyshev_centre_fast(&H, &t).unwrap();
    assert!((c.centre[0] - 5.0).abs() < 1e-9 && (c.centre[1] - 1.0).abs() < 1e-9);
    assert!((c.optimal_set[0][0] - 1.0).abs() < 1e-6 && (c.optimal_set[1][0] - 9.0).abs() < 1e-6);
    let (H, t) = rectangle(1.0, -1.0, 0.0, 1.0);
    assert!(chebyshev_centre_fast(&H, &t)
        .unwrap()
        .status
        .is_infeasible());
    let quadrant = DMatrix::from_row_slice(2, 2, &[1., 0., 0., 1.]);
    let q = chebyshev_centre_fast(&quadrant, &DVector::zeros(2)).unwrap();
    assert_eq!(q, chebyshev_centre(&quadrant, &DVector::zeros(2)).unwrap());
    let strip = DMatrix::from_row_slice(2, 2, &[0., 1., 0., -1.]);
    assert_eq!(
        chebyshev_centre_fast(&strip, &DVector::from_vec(vec![1., 1.])),
        chebyshev_centre(&strip, &DVector::from_vec(vec![1., 1.]))
    );
    let e = chebyshev_centre_fast(&DMatrix::zeros(3, 3), &DVector::zeros(3)).unwrap_err();
    assert_eq!(e.to_string(), "H_W is 3×3, expected 3×2");
}

/// The parallel Voronoi cells are the sequential ones, cell for cell.
#[test]
fn parallel_voronoi_cells_equal_the_sequential_ones() {
    for seed in 0..10u64 {
        let (w, agents) = instance(100 + seed, 5, 10 + 5 * seed as usize);
        assert_eq!(
            voronoi_cells_par(&w, &agents),
            voronoi_cells(&w, &agents),
            "seed {seed}"
        );
    }
    // Errors too: two coincident agents.
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let bad = [[1.0, 1.0], [1.0, 1.0], [-1.0, 2.0]];
    assert_eq!(voronoi_cells_par(&w, &bad), voronoi_cells(&w, &bad));
}
