//! Coincident generators (beyond the paper): `voronoi_partition`'s
//! tie-break rule still partitions `W`, on random regions with agents
//! repeated exactly, repeated to within the tolerance, and piled onto a
//! corner of `W` (the fleet's nearest-point replacement of estimates
//! outside `W`); without a tie it is eq. (6) bit for bit; and a fleet whose
//! estimates collapse onto one corner completes its round.
//!
//! $$ \mathbb{W} = \bigcup_i \mathbb{V}_i, \qquad
//!    \operatorname{area}(\mathbb{V}_i \cap \mathbb{V}_j) = 0 \ (i \ne j),
//!    \qquad \operatorname{area}(\mathbb{V}_i) > 0 $$

use crate::common::geometry::{instance, intersection_area, random_point};
use crate::common::proptest_config;
use ccmpc::eq06_voronoi_cell::{
    voronoi_cells, voronoi_cells_par, voronoi_partition, FacetSource, VoronoiCell,
};
use ccmpc::experiment::{run, Scenario};
use ccmpc::geometry::{ConvexPolygon, GeometryError};
use ccmpc::nalgebra::DVector;
use ccmpc::prec::GEOM_COINCIDENT_REL;
use ccmpc::{DeploymentAgent, Fleet};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random instance with ties forced in: agents copied exactly onto
/// earlier ones, moved to within `0.4 τ` of earlier ones, and copies of a
/// vertex of `W`.
fn tied_instance(seed: u64, m: usize, n: usize) -> (ConvexPolygon, Vec<[f64; 2]>) {
    let (w, mut agents) = instance(seed, m, n);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x71e5);
    let tau = GEOM_COINCIDENT_REL * w.scale();
    let corner = w.vertices()[rng.random_range(0..w.vertices().len())];
    for k in 1..n {
        match rng.random_range(0..4) {
            0 => {
                let j = rng.random_range(0..k);
                agents[k] = agents[j];
            }
            1 => {
                let j = rng.random_range(0..k);
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let p = [
                    agents[j][0] + 0.4 * tau * a.cos(),
                    agents[j][1] + 0.4 * tau * a.sin(),
                ];
                if w.contains(p, 0.0) {
                    agents[k] = p;
                }
            }
            2 => {
                agents[k] = corner;
            }
            _ => {}
        }
    }
    (w, agents)
}

fn check_tied_partition(seed: u64, m: usize, n: usize) -> Result<usize, TestCaseError> {
    let (w, agents) = tied_instance(seed, m, n);
    let p = voronoi_partition(&w, &agents).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(p.cells.len(), n);

    // 1. One cell per agent, of positive area; the areas add up to W's.
    let mut total = 0.0;
    for (i, c) in p.cells.iter().enumerate() {
        prop_assert_eq!(c.agent, i);
        prop_assert!(c.area() > 0.0, "cell {} is empty", i);
        total += c.area();
    }
    prop_assert!(
        (total - w.area()).abs() <= 1e-9 * w.area(),
        "areas add up to {total}, W has {}",
        w.area()
    );

    // 2. Pairwise overlaps of zero area.
    for i in 0..n {
        for j in i + 1..n {
            let a = intersection_area(p.cells[i].vertices(), p.cells[j].vertices());
            prop_assert!(a <= 1e-10 * w.area(), "cells {i} and {j} overlap by {a:e}");
        }
    }

    // 3. Every random point of W is in some cell, every cell is in W.
    let tol = 1e-9 * w.scale();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xc0de);
    for _ in 0..40 {
        let x = random_point(&mut rng, &w, 0.0);
        prop_assert!(p.cells.iter().any(|c| c.polygon.contains(x, tol)));
    }
    for c in &p.cells {
        prop_assert!(c.vertices().iter().all(|v| w.contains(*v, tol)));
    }

    // 4. The groups are exactly the classes of "within τ", closed under
    //    chains (checked against all pairs, not the Delaunay graph).
    let tau = GEOM_COINCIDENT_REL * w.scale();
    let mut group_of = vec![usize::MAX; n];
    for (g, t) in p.ties.iter().enumerate() {
        prop_assert!(t.agents.len() >= 2 && t.agents.windows(2).all(|a| a[0] < a[1]));
        for &a in &t.agents {
            prop_assert_eq!(group_of[a], usize::MAX, "agent {} in two groups", a);
            group_of[a] = g;
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            let d = (agents[i][0] - agents[j][0]).hypot(agents[i][1] - agents[j][1]);
            if d <= tau {
                prop_assert!(
                    group_of[i] != usize::MAX && group_of[i] == group_of[j],
                    "agents {i} and {j} are {d:e} apart but not grouped"
                );
            }
        }
    }

    // 5. Every facet's source is consistent: a tie cut only between two
    //    agents of one group, and its row an axis direction.
    for c in &p.cells {
        for (r, s) in c.sources.iter().enumerate() {
            if let FacetSource::Tie { agent } = *s {
                prop_assert!(group_of[c.agent] != usize::MAX);
                prop_assert_eq!(group_of[agent], group_of[c.agent]);
                let axis = p.ties[group_of[agent]].axis;
                prop_assert_eq!(c.H_W[(r, 1 - axis)], 0.0);
                prop_assert_eq!(c.H_W[(r, axis)].abs(), 1.0);
            }
        }
    }
    Ok(p.ties.len())
}

proptest! {
    #![proptest_config(proptest_config(64, 2024))]

    #[test]
    fn tied_generators_still_partition_w(seed in any::<u64>(), m in 3usize..10, n in 2usize..25) {
        check_tied_partition(seed, m, n)?;
    }

    #[test]
    fn without_ties_the_partition_is_eq6(seed in any::<u64>(), m in 3usize..10, n in 1usize..25) {
        let (w, agents) = instance(seed, m, n);
        let p = voronoi_partition(&w, &agents).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(p.ties.is_empty());
        prop_assert_eq!(p.cells, voronoi_cells_par(&w, &agents).unwrap());
    }
}

#[test]
fn the_property_test_meets_ties() {
    // The generator above really produces groups (else the property test
    // would check nothing about the rule).
    let groups: usize = (0..20)
        .map(|seed| check_tied_partition(seed, 5, 12).unwrap())
        .sum();
    assert!(groups >= 20, "{groups} groups in 20 instances");
}

#[test]
fn three_agents_at_one_point_get_three_equal_slabs() {
    // By hand: agents 0, 1, 2 at (2, 3) alone in W = [0, 6] × [0, 4]: the
    // common cell is W, wider in x, cut at x = 2 and x = 4 into three
    // 2 × 4 slabs, agent 0 left, agent 2 right.
    let w = ConvexPolygon::rectangle(0.0, 6.0, 0.0, 4.0).unwrap();
    let p = voronoi_partition(&w, &[[2.0, 3.0]; 3]).unwrap();
    assert_eq!(p.ties.len(), 1);
    assert_eq!(
        (p.ties[0].agents.clone(), p.ties[0].axis),
        (vec![0, 1, 2], 0)
    );
    for (i, c) in p.cells.iter().enumerate() {
        assert!((c.area() - 8.0).abs() < 1e-12, "agent {i}: {}", c.area());
        let mid = 1.0 + 2.0 * i as f64;
        assert!(c.polygon.contains([mid, 2.0], 0.0));
        assert!(!c.polygon.contains([mid + 1.5, 2.0], 0.0));
    }
    // The middle slab is bounded by both cuts, named after its neighbours.
    let nb: Vec<usize> = p.cells[1].neighbours().collect();
    assert_eq!(nb.len(), 2);
    assert!(nb.contains(&0) && nb.contains(&2));
    // Eq. (6) itself has no partition for these generators.
    assert!(matches!(
        voronoi_cells(&w, &[[2.0, 3.0]; 3]),
        Err(GeometryError::CoincidentAgents { i: 0, j: 1, .. })
    ));
}

#[test]
fn a_third_agent_sees_the_group_as_its_representative() {
    // Agents 1 and 2 at (5, 0), agent 0 at (−5, 0) in [−10, 10]²: agent 0's
    // cell is the half x ≤ 0 of eq. (6) with agent 1 alone (by hand), its
    // bisector row named after the representative, agent 1.
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let p = voronoi_partition(&w, &[[-5.0, 0.0], [5.0, 0.0], [5.0, 0.0]]).unwrap();
    let alone = voronoi_cells(&w, &[[-5.0, 0.0], [5.0, 0.0]]).unwrap();
    assert_eq!(p.cells[0], alone[0]);
    assert_eq!(p.cells[0].neighbours().collect::<Vec<_>>(), vec![1]);
    let area: f64 = p.cells.iter().map(VoronoiCell::area).sum();
    assert!((area - 400.0).abs() < 1e-9);
}

#[test]
fn estimates_blown_past_one_corner_do_not_stop_the_round() {
    // Two estimates beyond the corner (10, 10) of W both stand in at the
    // corner: before the tie-break rule the round failed with "agents 0
    // and 1 are at the same position".
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let agent = DeploymentAgent::paper().unwrap();
    let mut fleet = Fleet::new(w.clone(), vec![agent; 4]).unwrap();
    let estimates: Vec<DVector<f64>> = [[11.0, 12.0], [13.0, 10.5], [-5.0, 5.0], [-5.0, -5.0]]
        .iter()
        .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
        .collect();
    let round = fleet.round(&estimates, &DVector::zeros(4)).unwrap();
    assert_eq!(
        round.estimate_outside_region,
        vec![true, true, false, false]
    );
    assert_eq!(round.ties.len(), 1);
    assert_eq!(round.ties[0].agents, vec![0, 1]);
    let area: f64 = round.cells.iter().map(VoronoiCell::area).sum();
    assert!((area - w.area()).abs() < 1e-9 * w.area());
    // Each tied agent is driven to the centre of its own slab, so the two
    // targets differ and the agents separate.
    let (c0, c1) = (round.steps[0].centre.centre, round.steps[1].centre.centre);
    assert!((c0[0] - c1[0]).hypot(c0[1] - c1[1]) > 1.0, "{c0:?} {c1:?}");
}

#[test]
fn a_fleet_blown_out_of_w_keeps_flying_and_counts_its_ties() {
    // The case: a gust of 6 m/s², more than a 30° tilt holds
    // (g tan 30° = 5.66 m/s²), pushes the whole fleet past the corner
    // (10, 10); the estimates outside W all stand in at the corner. Before
    // the tie-break rule the run stopped there ("agents 0 and 1 are at the
    // same position") and kept nothing.
    let mut s = Scenario::default();
    s.noise.enabled = false;
    s.timing.duration = 16.0;
    s.gust.start = 0.0;
    s.gust.end = 16.0;
    s.gust.mu_d = vec![0.0, 6.0, 0.0, 6.0];
    let r = run(&s).unwrap();
    assert!(r.summary.stopped.is_none());
    assert_eq!(r.rows.len(), 80 * 4);
    assert!(
        r.summary.rounds_with_ties > 0,
        "{:?}",
        r.summary.rounds_with_ties
    );
    let tied: usize = r.summary.per_agent.iter().map(|a| a.outer_steps_tied).sum();
    // Each round with ties has at least two tied agents.
    assert!(tied >= 2 * r.summary.rounds_with_ties);
    // Every agent ends outside W: the ties were real, not a side effect.
    let w = ConvexPolygon::from_vertices(s.region.vertices.clone()).unwrap();
    for a in &r.summary.per_agent {
        assert!(a.outer_steps_estimate_outside_region > 0);
        assert!(!w.contains(a.final_position, 0.0), "{:?}", a.final_position);
    }
    // In every row the cells of one instant partition W.
    for k in 0..80 {
        let area: f64 = r.rows[4 * k..4 * k + 4]
            .iter()
            .map(|row| {
                ConvexPolygon::from_vertices(row.cell.clone())
                    .unwrap()
                    .area()
            })
            .sum();
        assert!(
            (area - w.area()).abs() < 1e-9 * w.area(),
            "step {k}: {area}"
        );
    }
}

/// The bounding box `(lo, hi)` of a cell's vertices.
fn bounds(c: &ccmpc::eq06_voronoi_cell::VoronoiCell) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for v in c.vertices() {
        for d in 0..2 {
            lo[d] = lo[d].min(v[d]);
            hi[d] = hi[d].max(v[d]);
        }
    }
    (lo, hi)
}

/// `k` agents at one point alone in the rectangle `[x0, x0 + wx] ×
/// [y0, y0 + wy]`: by the rule (by hand), the cut axis is `y` exactly when
/// `wy > wx`, and agent `m` gets the rectangle whose range along that axis
/// is `[a + m w, a + (m + 1) w]`, `w = (b − a)/k`, and whose other range
/// is the region's.
fn check_slabs(x0: f64, y0: f64, wx: f64, wy: f64, k: usize) -> Result<(), TestCaseError> {
    let w = ConvexPolygon::rectangle(x0, x0 + wx, y0, y0 + wy).unwrap();
    let point = [x0 + 0.3 * wx, y0 + 0.6 * wy];
    let p =
        voronoi_partition(&w, &vec![point; k]).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let axis = usize::from(wy > wx);
    prop_assert_eq!(p.ties.len(), 1);
    prop_assert_eq!(p.ties[0].axis, axis);
    let (lo, hi) = ([x0, y0], [x0 + wx, y0 + wy]);
    let step = (hi[axis] - lo[axis]) / k as f64;
    let tol = 1e-12 * w.scale();
    for (m, c) in p.cells.iter().enumerate() {
        let (clo, chi) = bounds(c);
        let (want_lo, want_hi) = (lo[axis] + m as f64 * step, lo[axis] + (m + 1) as f64 * step);
        prop_assert!(
            (clo[axis] - want_lo).abs() <= tol,
            "slab {m} starts at {}, not {want_lo}",
            clo[axis]
        );
        prop_assert!(
            (chi[axis] - want_hi).abs() <= tol,
            "slab {m} ends at {}, not {want_hi}",
            chi[axis]
        );
        let other = 1 - axis;
        prop_assert!(
            (clo[other] - lo[other]).abs() <= tol && (chi[other] - hi[other]).abs() <= tol
        );
        prop_assert!((c.area() - step * (hi[other] - lo[other])).abs() <= 1e-10 * w.area());
        prop_assert_eq!(c.vertices().len(), 4, "slab {} is not a rectangle", m);
    }
    Ok(())
}

proptest! {
    #![proptest_config(proptest_config(64, 2025))]

    #[test]
    fn slabs_are_cut_along_the_wider_axis_at_equal_widths(
        exp in -4i32..=4, ox in -1.0f64..1.0, oy in -1.0f64..1.0,
        wx in 0.1f64..10.0, wy in 0.1f64..10.0, k in 2usize..6,
    ) {
        // Scales 1e-4 … 1e4 and offsets up to 10 widths, so that the
        // tolerances' scaling with the region is exercised too.
        let s = 10f64.powi(exp);
        check_slabs(10.0 * s * ox, 10.0 * s * oy, s * wx, s * wy, k)?;
    }
}

#[test]
fn a_square_common_cell_is_cut_along_x() {
    // The rule's tie case, by hand: a square, anywhere, is cut along x.
    for (x0, y0, side) in [(0.0, 0.0, 4.0), (-7.0, 120.0, 0.5), (3e3, -2e3, 10.0)] {
        check_slabs(x0, y0, side, side, 3).unwrap();
    }
    // And a slightly taller one along y.
    check_slabs(5.0, 5.0, 2.0, 2.0 * (1.0 + 1e-9), 2).unwrap();
}

/// The slab cuts keep a vertex of the common cell that lies just off a
/// cut, at every scale: three agents at one point of the "house"
/// `(0, 0), (6, 0), (6, 4), (2 + δ, 6), (0, 4)` (times `s`), whose apex is
/// `δ = 6e-6` (relative) beside the first cut `x = 2` — far above the
/// on-line tolerance `GEOM_ON_LINE_REL · scale`, so the middle slab has
/// the apex as a vertex; at `s = 1e-4` the apex is `6e-10` from the cut,
/// within a tolerance that would not scale with the region. By hand (shoelace), with the roof `y_l(x) = 4 +
/// 2x/(2 + δ)` left of the apex and `y_r(x) = 6 − 2(x − 2 − δ)/(4 − δ)`
/// right of it, the slabs are `[0, 2]`, `[2, 4]`, `[4, 6]` under the roof.
#[test]
fn a_vertex_just_off_a_cut_is_kept_at_every_scale() {
    let d = 6e-6;
    let left = |x: f64| 4.0 + 2.0 * x / (2.0 + d);
    let right = |x: f64| 6.0 - 2.0 * (x - 2.0 - d) / (4.0 - d);
    let shoelace = |v: &[[f64; 2]]| {
        let n = v.len();
        0.5 * (0..n)
            .map(|i| v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1])
            .sum::<f64>()
    };
    let slabs: [Vec<[f64; 2]>; 3] = [
        vec![[0.0, 0.0], [2.0, 0.0], [2.0, left(2.0)], [0.0, 4.0]],
        vec![
            [2.0, 0.0],
            [4.0, 0.0],
            [4.0, right(4.0)],
            [2.0 + d, 6.0],
            [2.0, left(2.0)],
        ],
        vec![[4.0, 0.0], [6.0, 0.0], [6.0, 4.0], [4.0, right(4.0)]],
    ];
    for s in [1e-4, 1.0, 1e4] {
        let w = ConvexPolygon::from_vertices(
            [
                [0.0, 0.0],
                [6.0, 0.0],
                [6.0, 4.0],
                [2.0 + d, 6.0],
                [0.0, 4.0],
            ]
            .iter()
            .map(|v| [s * v[0], s * v[1]])
            .collect(),
        )
        .unwrap();
        let p = voronoi_partition(&w, &[[s, s]; 3]).unwrap();
        assert_eq!(p.ties[0].axis, 0, "scale {s}");
        for (m, want) in slabs.iter().enumerate() {
            let c = &p.cells[m];
            let area = s * s * shoelace(want);
            assert!(
                (c.area() - area).abs() <= 1e-12 * area,
                "scale {s}, slab {m}: area {} instead of {area}",
                c.area()
            );
            assert_eq!(c.vertices().len(), want.len(), "scale {s}, slab {m}");
        }
    }
}
