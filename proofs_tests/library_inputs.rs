//! Inputs a fuzzing user tried on the library: each
//! gives a typed error or a consistent outcome, never a silent `Optimal`,
//! a NaN message or a verdict that contradicts another route. One test per
//! input; each failed before its fix.

use ccmpc::controller::ControllerError;
use ccmpc::eq02_discretisation::DiscreteModel;
use ccmpc::eq03_observer::{LqeWeights, Observer};
use ccmpc::eq17_closed_form_bound::block_bound;
use ccmpc::geometry::chebyshev::{chebyshev_centre, chebyshev_centre_fast};
use ccmpc::geometry::{ConvexPolygon, GeometryError};
use ccmpc::linalg::InputError;
use ccmpc::prec::GEOM_MAX_COORD;
use ccmpc::prop1_error_covariance::{ErrorMoments, Prop1Error};
use ccmpc::qp::{ClarabelBackend, DenseQp, QpBackend, QpStatus};
use ccmpc::setup::{PositionSetup, SetupError};
use ccmpc::{Plant, PlantError, StepOutcome};
use nalgebra::{DMatrix, DVector};
use rand::Rng;

use crate::common::geometry::random_region;
use crate::common::rng;
use crate::common::section4::{
    default_moments, objective, paper_controller, paper_setup, rectangle, step_input,
};

/// Item 1: a point with a NaN or infinite coordinate lies in no polygon,
/// whatever the tolerance, and `violation` (NaN there) agrees with
/// `contains`. Before: `f64::max` skipped the NaN rows, so `[NaN, 0]` was
/// inside with violation −∞.
#[test]
fn a_non_finite_point_is_in_no_polygon() {
    let w = ConvexPolygon::rectangle(-1.0, 1.0, -1.0, 1.0).unwrap();
    let bad = [
        [f64::NAN, 0.0],
        [0.0, f64::NAN],
        [f64::INFINITY, 0.0],
        [f64::NEG_INFINITY, f64::INFINITY],
    ];
    for p in bad {
        for tol in [0.0, 1.0, 1e300, f64::INFINITY] {
            assert!(!w.contains(p, tol), "{p:?} contained at tol {tol}");
            assert_eq!(w.contains(p, tol), w.violation(p) <= tol, "{p:?}");
        }
        assert!(w.violation(p).is_nan(), "{p:?}: {}", w.violation(p));
    }
    // Finite points keep their signed distance: −1 at the centre, +1 one
    // unit outside an edge.
    assert!((w.violation([0.0, 0.0]) + 1.0).abs() < 1e-15);
    assert!((w.violation([2.0, 0.0]) - 1.0).abs() < 1e-15);
}

/// Item 2: a cell that is not a bounded polygon (no rows, one half-plane,
/// a strip, a wedge, three rows in one half-plane) is refused by the step
/// with [`ControllerError::UnboundedCell`], whose direction `d ≠ 0` has
/// `H_W d ≤ 0`. Before: an `Optimal` plan with no cell constraint.
#[test]
fn a_cell_that_is_not_bounded_is_refused_by_the_step() {
    let setup = paper_setup();
    let mut ctl = paper_controller(&setup);
    let m = default_moments(&setup);
    let x = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
    let o = objective(1.0, -1.0);
    let cells: [(usize, Vec<f64>); 5] = [
        (0, vec![]),
        (1, vec![1.0, 0.0]),
        (2, vec![0.0, 1.0, 0.0, -1.0]),
        (2, vec![1.0, 0.0, 0.0, 1.0]),
        (3, vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0]),
    ];
    for (s, rows) in cells {
        let H = DMatrix::from_row_slice(s, 2, &rows);
        let theta = DVector::from_element(s, 5.0);
        let err = ctl
            .step(&step_input(&x, (&H, &theta), &o, &m))
            .map(|r| r.outcome.label())
            .unwrap_err();
        let msg = err.to_string();
        let ControllerError::UnboundedCell { rows, direction } = err else {
            panic!("{s} rows: {err:?}");
        };
        assert_eq!(rows, s);
        assert!(direction != [0.0, 0.0]);
        for j in 0..s {
            assert!(H[(j, 0)] * direction[0] + H[(j, 1)] * direction[1] <= 0.0);
        }
        assert!(
            msg.contains("H_W has") && msg.contains("expected a bounded cell"),
            "{msg}"
        );
    }
    // A triangle bounds the cell: the step runs.
    let H = DMatrix::from_row_slice(3, 2, &[-1.0, 0.0, 0.0, -1.0, 1.0, 1.0]);
    let theta = DVector::from_vec(vec![5.0, 5.0, 5.0]);
    let r = ctl.step(&step_input(&x, (&H, &theta), &o, &m)).unwrap();
    assert!(
        matches!(r.outcome, StepOutcome::Optimal(_)),
        "{}",
        r.outcome.label()
    );
}

/// Item 3: cell rows so large that `h_jᵀ P_l h_j` overflows give
/// [`InputError::Overflow`] naming the row, not "smallest eigenvalue NaN".
#[test]
fn rows_whose_quadratic_form_overflows_are_named() {
    let setup = paper_setup();
    let mut ctl = paper_controller(&setup);
    let m = default_moments(&setup);
    let x = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
    let o = objective(5.0, -5.0);
    let (H, t) = rectangle(0.0, 10.0, -10.0, 0.0);
    let (H, t) = (H * 1e200, t * 1e200);
    let err = ctl
        .step(&step_input(&x, (&H, &t), &o, &m))
        .map(|r| r.outcome.label())
        .unwrap_err();
    let msg = err.to_string();
    assert!(!msg.contains("NaN"), "{msg}");
    assert!(
        matches!(&err, ControllerError::Input(InputError::Overflow { name, row: 0, .. }) if name == "H_W"),
        "{err:?}"
    );
    // The block route itself names the first row that overflows (row 2).
    let h = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 1e200, 0.0]);
    let err = block_bound(&h, &[[[1.0, 0.0], [0.0, 1.0]]], &[[0.0, 0.0]], 9.0).unwrap_err();
    assert!(
        matches!(err, InputError::Overflow { row: 2, .. }),
        "{err:?}"
    );
    assert!(err.to_string().starts_with("H_W row 2: "), "{err}");
}

/// Item 4: Proposition 1's recursion on finite but huge moments overflows;
/// the result is refused by name instead of carrying inf or NaN entries
/// (which the next step would turn into NaN everywhere), and a NaN `μ_δ`
/// is refused.
#[test]
fn moments_that_overflow_are_refused_not_returned() {
    let setup = paper_setup();
    let m = default_moments(&setup);
    for sign in [1.0, -1.0] {
        let prev = ErrorMoments::new(
            m.Sigma_eps().clone(),
            DVector::from_vec(vec![f64::MAX, -sign * f64::MAX, sign * f64::MAX, f64::MAX]),
        )
        .unwrap();
        let r = setup
            .plant
            .advance_moments(&prev, &DVector::from_element(4, sign * f64::MAX));
        match r {
            Ok(next) => panic!("returned {:?}", next.mu_eps().as_slice()),
            Err(Prop1Error::Input(InputError::NonFinite { name, .. })) => {
                assert_eq!(name, "mu_eps(k)");
            }
            Err(e) => panic!("{e:?}"),
        }
    }
    let err = setup
        .plant
        .advance_moments(&m, &DVector::from_element(4, f64::NAN))
        .unwrap_err();
    assert!(err.to_string().starts_with("mu_delta[0,0] = NaN"), "{err}");
}

/// Item 5: `PositionSetup::new` refuses negative (or zero) variances in
/// `Σ_γ` and `Σ_d` with the crate's positive-definiteness validation,
/// naming the matrix. (This held already on this branch: the constructor
/// builds its `Plant` with `Plant::new`, and `Σ_δ` from a certified `Σ_d`.)
#[test]
fn negative_noise_variances_are_refused_by_name() {
    let w = LqeWeights::paper_prediction();
    let sd = DVector::from_vec(vec![0.001, 0.025, 0.001, 0.025]);
    let sg = DVector::from_vec(vec![0.0011, 0.0011]);
    for g in [[-0.0011, 0.0011], [0.0011, -1e-30], [-0.0, 0.0011]] {
        let err = PositionSetup::new(0.2, 9.81, &w, &sd, &DVector::from_row_slice(&g)).unwrap_err();
        assert!(
            matches!(&err, SetupError::Plant(PlantError::Input(InputError::NotPositiveDefinite { name, .. })) if name == "Sigma_gamma"),
            "{err:?}"
        );
    }
    for d in [[-0.001, 0.025, 0.001, 0.025], [0.001, 0.025, 0.001, -1e-30]] {
        let err = PositionSetup::new(0.2, 9.81, &w, &DVector::from_row_slice(&d), &sg).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("the model: Sigma_d is not positive definite"),
            "{err}"
        );
    }
}

/// Item 6: an observer designed at 1 ms is refused for a model sampled at
/// 0.2 s, by `Plant::new`, with both times named. Before: accepted, and
/// `Ccmpc::new` built a controller on the wrong `A_L`.
#[test]
fn an_observer_for_another_sampling_time_is_refused() {
    let setup = paper_setup();
    let model = DiscreteModel::paper_model_18(0.2).unwrap();
    let fast = DiscreteModel::paper_model_18(1e-3).unwrap();
    let obs = Observer::steady_state_lqe(&fast, &LqeWeights::paper_fast_observer()).unwrap();
    let err = Plant::new(
        model,
        obs,
        setup.plant.Sigma_delta().clone(),
        setup.plant.Sigma_gamma().clone(),
    )
    .unwrap_err();
    assert_eq!(
        err,
        PlantError::SamplingTimeMismatch {
            model: 0.2,
            observer: 1e-3
        }
    );
    let msg = err.to_string();
    assert!(
        msg.contains("T_s = 0.001 s") && msg.contains("T_s = 0.2 s"),
        "{msg}"
    );
    // The observer of the model's own period is accepted.
    assert_eq!(setup.plant.observer().T_s(), setup.plant.model().T_s());
}

/// A quadrilateral of size `k` translated by `t` along `(1, 1)`, as raw
/// unit rows and offsets.
fn quad(k: f64, t: f64) -> (DMatrix<f64>, DVector<f64>) {
    let v = vec![[0.0, 0.0], [3.0, 0.2], [1.0, 2.5], [-0.7, 1.1]];
    let (H, theta) = ConvexPolygon::from_vertices(v).unwrap().halfplanes();
    let theta = DVector::from_fn(theta.len(), |j, _| {
        theta[j] * k + t * (H[(j, 0)] + H[(j, 1)])
    });
    (H, theta)
}

/// Item 7: beyond the admitted range (a row farther than
/// [`GEOM_MAX_COORD`] from the origin) both Chebyshev routes refuse the
/// data with the same error; a polygon farther than `prec::GEOM_OFFSET_REL`
/// times its diagonal is solved by both; a polygon beyond the range is
/// refused at construction; rows of any norm are equilibrated, so both
/// routes solve them alike. Before:
/// clarabel said unbounded (size 10¹³ and up, rows scaled by 10²⁰) or
/// almost solved (rows scaled by 10⁻¹⁰) where the exact route solved.
#[test]
fn the_chebyshev_routes_refuse_alike_beyond_the_admitted_range() {
    for (H, t) in [quad(1e13, 0.0), quad(1e300, 0.0), quad(1.0, 1e12)] {
        let lp = chebyshev_centre(&H, &t).map(|c| c.status);
        let fast = chebyshev_centre_fast(&H, &t).map(|c| c.status);
        assert_eq!(lp, fast);
        assert!(
            matches!(lp, Err(GeometryError::Input(InputError::OutOfRange { .. }))),
            "{lp:?}"
        );
    }
    // A small polygon far from the origin: the clarabel route poses its LP
    // about the polygon (before, it stopped short where the exact route
    // solved); both routes solve, at the same centre.
    let (H, t) = quad(1e-3, 1e5);
    let (lp, fast) = (
        chebyshev_centre(&H, &t).unwrap(),
        chebyshev_centre_fast(&H, &t).unwrap(),
    );
    assert_eq!(
        (lp.status, fast.status),
        (QpStatus::Solved, QpStatus::Solved)
    );
    let d = (lp.centre[0] - fast.centre[0]).hypot(lp.centre[1] - fast.centre[1]);
    assert!(d < 1e-9, "{:?} vs {:?}", lp.centre, fast.centre);
    let (H, t) = quad(1.0, 0.0);
    let unit = chebyshev_centre(&H, &t).unwrap();
    for f in [1e20, 1e-10, 1e-300] {
        let (H, t) = (&H * f, &t * f);
        for c in [
            chebyshev_centre(&H, &t).unwrap(),
            chebyshev_centre_fast(&H, &t).unwrap(),
        ] {
            assert_eq!(c.status, QpStatus::Solved, "rows scaled by {f:e}");
            let d = (c.centre[0] - unit.centre[0]).hypot(c.centre[1] - unit.centre[1]);
            assert!(d < 1e-9, "rows scaled by {f:e}: centre {d:e} away");
        }
    }
    let err = ConvexPolygon::rectangle(-1e300, 1e300, -1.0, 1.0).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with("vertices[0,0] = -1") && msg.contains("is outside [-1e6, 1e6]"),
        "{msg}"
    );
    assert!(ConvexPolygon::rectangle(-GEOM_MAX_COORD, GEOM_MAX_COORD, -1.0, 1.0).is_ok());
}

/// Item 7, the other half: within the admitted range the two routes agree
/// (both solved, the same centre to `10⁻⁶` diagonals) on seeded random
/// polygons of diagonals `10⁻³ … 10⁶`, translated as far as the range
/// allows, with rows scaled by `10⁻⁶ … 10⁶`.
#[test]
fn the_two_chebyshev_routes_agree_within_the_admitted_range() {
    let mut r = rng(0x11_06_07);
    for case in 0..400 {
        let m = r.random_range(3..9);
        let p = random_region(&mut r, m);
        // Centred on its centroid, scaled to diagonal `target`, shifted.
        let target = 10f64.powf(r.random_range(-3.0..6.0));
        let size = target / p.scale();
        // Every row within GEOM_MAX_COORD of the origin (the triangle
        // inequality: distance ≤ |shift| + target), however small the
        // polygon is beside its distance (GEOM_OFFSET_REL).
        let reach = GEOM_MAX_COORD - target;
        let room = 0.999 * reach / std::f64::consts::SQRT_2;
        let shift = [r.random_range(-room..room), r.random_range(-room..room)];
        let c = p.centroid();
        let (H, t) = p.halfplanes();
        let theta = DVector::from_fn(t.len(), |j, _| {
            let (hx, hy) = (H[(j, 0)], H[(j, 1)]);
            (t[j] - hx * c[0] - hy * c[1]) * size + hx * shift[0] + hy * shift[1]
        });
        let scales = DVector::from_fn(t.len(), |_, _| {
            10f64.powf(r.random_range(-6.0..6.0_f64.next_down()))
        });
        let H = DMatrix::from_fn(H.nrows(), 2, |j, c| H[(j, c)] * scales[j]);
        let theta = theta.component_mul(&scales);
        let lp = chebyshev_centre(&H, &theta)
            .unwrap_or_else(|e| panic!("case {case} {target:e} {shift:?}: {e}"));
        let fast = chebyshev_centre_fast(&H, &theta).unwrap();
        assert_eq!(
            (lp.status, fast.status),
            (QpStatus::Solved, QpStatus::Solved),
            "case {case}"
        );
        let d = (lp.centre[0] - fast.centre[0]).hypot(lp.centre[1] - fast.centre[1]);
        assert!(d <= 1e-6 * target, "case {case}: centres {d:e} apart");
    }
}

/// Item 8: clarabel's dual-infeasibility verdict on a QP with `P ≻ 0` (here
/// `P = 10⁻⁸ I`, `q = −10⁸ 1`, `x ≥ 0`, whose minimiser `10¹⁶ 1` exists)
/// is a numerical failure: such a QP cannot be unbounded. An LP's verdict
/// stands (a quadrant holds discs of any radius).
#[test]
fn clarabel_unbounded_on_a_pd_qp_is_a_numerical_error() {
    for (eps, q) in [(1e-8, 1e8), (1e-12, 1e12)] {
        let qp = DenseQp {
            P: DMatrix::identity(2, 2) * eps,
            q: DVector::from_vec(vec![-q, -q]),
            G: DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -1.0]),
            h: DVector::zeros(2),
        };
        let sol = ClarabelBackend::default().solve(&qp).unwrap();
        assert_eq!(sol.status, QpStatus::NumericalError, "eps {eps:e}");
    }
    let H = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
    let c = chebyshev_centre(&H, &DVector::zeros(2)).unwrap();
    assert!(
        matches!(c.status, QpStatus::Unbounded | QpStatus::AlmostUnbounded),
        "{:?}",
        c.status
    );
}

/// "Inside `W`" is to `GEOM_CONTAINS_REL · scale(W)` at every scale: an
/// agent half that distance beyond the edge of the square `[0, s]²` is
/// accepted by every route of eq. (6), one twice that distance beyond is
/// refused, with the tolerance reported (by hand: `scale = s√2`).
#[test]
fn the_inside_tolerance_scales_with_the_region() {
    use ccmpc::eq06_voronoi_cell::{voronoi_cells, voronoi_cells_par, voronoi_partition};
    use ccmpc::prec::GEOM_CONTAINS_REL;
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::rectangle(0.0, s, 0.0, s).unwrap();
        let tol = GEOM_CONTAINS_REL * s * std::f64::consts::SQRT_2;
        let at = |out: f64| vec![[0.25 * s, 0.5 * s], [s + out, 0.5 * s]];
        assert!(voronoi_cells(&w, &at(0.5 * tol)).is_ok(), "scale {s}");
        assert!(voronoi_cells_par(&w, &at(0.5 * tol)).is_ok(), "scale {s}");
        assert!(voronoi_partition(&w, &at(0.5 * tol)).is_ok(), "scale {s}");
        for result in [
            voronoi_cells(&w, &at(2.0 * tol)).map(drop),
            voronoi_cells_par(&w, &at(2.0 * tol)).map(drop),
            voronoi_partition(&w, &at(2.0 * tol)).map(drop),
        ] {
            match result {
                Err(GeometryError::AgentOutsideRegion {
                    agent: 1,
                    tolerance,
                    ..
                }) => assert!((tolerance - tol).abs() <= 1e-12 * tol, "scale {s}"),
                other => panic!("scale {s}: {other:?}"),
            }
        }
    }
}

/// The edge of "inside" is itself inside: an agent exactly
/// `GEOM_CONTAINS_REL · scale(W)` beyond the edge `x = 0` of `[0, s]²`
/// (a violation computed exactly: the edge's row is `−x ≤ 0`) is accepted,
/// the next float beyond refused.
#[test]
fn an_agent_exactly_at_the_inside_tolerance_is_inside() {
    use ccmpc::eq06_voronoi_cell::voronoi_cells;
    use ccmpc::prec::GEOM_CONTAINS_REL;
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::rectangle(0.0, s, 0.0, s).unwrap();
        let tol = GEOM_CONTAINS_REL * w.scale();
        assert_eq!(w.violation([-tol, 0.5 * s]), tol, "the row is exact");
        assert!(voronoi_cells(&w, &[[-tol, 0.5 * s], [0.5 * s, 0.5 * s]]).is_ok());
        let beyond = -tol.next_up();
        assert!(matches!(
            voronoi_cells(&w, &[[beyond, 0.5 * s], [0.5 * s, 0.5 * s]]),
            Err(GeometryError::AgentOutsideRegion { agent: 0, .. })
        ));
    }
}

/// "At one point" is to `GEOM_COINCIDENT_REL · scale(W)` at every scale:
/// two agents half that distance apart are refused by eq. (6)
/// (`CoincidentAgents`, the tolerance reported, by hand `τ = 1e-9 · s√2`),
/// twice that distance apart they have their two cells.
#[test]
fn the_coincidence_tolerance_scales_with_the_region() {
    use ccmpc::eq06_voronoi_cell::voronoi_cells;
    use ccmpc::prec::GEOM_COINCIDENT_REL;
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::rectangle(0.0, s, 0.0, s).unwrap();
        let tau = GEOM_COINCIDENT_REL * s * std::f64::consts::SQRT_2;
        let pair = |d: f64| vec![[0.5 * s, 0.5 * s], [0.5 * s + d, 0.5 * s]];
        match voronoi_cells(&w, &pair(0.5 * tau)) {
            Err(GeometryError::CoincidentAgents {
                i: 0,
                j: 1,
                tolerance,
                ..
            }) => {
                assert!((tolerance - tau).abs() <= 1e-12 * tau, "scale {s}");
            }
            other => panic!("scale {s}: {other:?}"),
        }
        assert_eq!(
            voronoi_cells(&w, &pair(2.0 * tau)).unwrap().len(),
            2,
            "scale {s}"
        );
    }
}

/// The bisector clips keep a vertex of `W` that lies just off a bisector,
/// at every scale (the on-line and merge tolerances are relative to
/// `scale(W)`): two agents at `(1, 2)` and `(3, 2)` (times `s`) in the
/// "house" `(0, 0), (6, 0), (6, 4), (2 + δ, 6), (0, 4)`, `δ = 6e-6`, whose
/// apex is `δ s` beyond their bisector `x = 2` — `6e-10` at `s = 1e-4`. By
/// hand (shoelace, roof `y_l(x) = 4 + 2x/(2 + δ)`): agent 0's cell is the
/// house left of `x = 2`, agent 1's the rest, apex included.
#[test]
fn a_region_vertex_just_off_a_bisector_is_kept_at_every_scale() {
    use ccmpc::eq06_voronoi_cell::{voronoi_cells, voronoi_cells_par};
    let d = 6e-6;
    let left = |x: f64| 4.0 + 2.0 * x / (2.0 + d);
    let shoelace = |v: &[[f64; 2]]| {
        let n = v.len();
        0.5 * (0..n)
            .map(|i| v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1])
            .sum::<f64>()
    };
    let house = [
        [0.0, 0.0],
        [6.0, 0.0],
        [6.0, 4.0],
        [2.0 + d, 6.0],
        [0.0, 4.0],
    ];
    let cells = [
        vec![[0.0, 0.0], [2.0, 0.0], [2.0, left(2.0)], [0.0, 4.0]],
        vec![
            [2.0, 0.0],
            [6.0, 0.0],
            [6.0, 4.0],
            [2.0 + d, 6.0],
            [2.0, left(2.0)],
        ],
    ];
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::from_vertices(house.iter().map(|v| [s * v[0], s * v[1]]).collect())
            .unwrap();
        let agents = [[s, 2.0 * s], [3.0 * s, 2.0 * s]];
        for (route, got) in [
            ("eq. (6)", voronoi_cells(&w, &agents).unwrap()),
            ("Delaunay", voronoi_cells_par(&w, &agents).unwrap()),
        ] {
            for (c, want) in got.iter().zip(&cells) {
                let area = s * s * shoelace(want);
                assert!(
                    (c.area() - area).abs() <= 1e-12 * area,
                    "{route}, scale {s}, agent {}: area {} instead of {area}",
                    c.agent,
                    c.area()
                );
                assert_eq!(c.vertices().len(), want.len(), "{route}, scale {s}");
            }
        }
    }
}

/// "Numerically empty" is an area of at most `GEOM_AREA_REL · scale(W)²`
/// at every scale: with agent 0 at the corner `(0, 0)` of `[0, s]²` and
/// agent 1 at `(a, a)`, agent 0's cell is the triangle `x + y ≤ a` of area
/// `a²/2` (by hand). At `a²/2 = 100 · GEOM_AREA_REL · scale²` it is a cell;
/// at `0.01 · GEOM_AREA_REL · scale²` it is `ZeroAreaCell`, reporting that
/// tolerance.
#[test]
fn the_empty_cell_tolerance_scales_with_the_area() {
    use ccmpc::eq06_voronoi_cell::voronoi_cells;
    use ccmpc::prec::GEOM_AREA_REL;
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::rectangle(0.0, s, 0.0, s).unwrap();
        let area_tol = GEOM_AREA_REL * w.scale() * w.scale();
        let side = |area: f64| (2.0 * area).sqrt();
        let a = side(100.0 * area_tol);
        let cells = voronoi_cells(&w, &[[0.0, 0.0], [a, a]]).unwrap();
        assert!(
            (cells[0].area() - 0.5 * a * a).abs() <= 1e-6 * a * a,
            "scale {s}"
        );
        let a = side(0.01 * area_tol);
        match voronoi_cells(&w, &[[0.0, 0.0], [a, a]]) {
            Err(GeometryError::ZeroAreaCell {
                agent: 0,
                tolerance,
                ..
            }) => {
                assert!(
                    (tolerance - 2e-12 * s * s).abs() <= 1e-12 * tolerance,
                    "scale {s}"
                );
            }
            other => panic!("scale {s}: {other:?}"),
        }
    }
}
