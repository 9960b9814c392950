//! Eq. (6): the Voronoi cells partition `W`. Property tests on random
//! convex regions and random agents inside them.
//!
//! $$ \mathbb{W} = \bigcup_i \mathbb{V}_i, \qquad
//!    \operatorname{area}(\mathbb{V}_i \cap \mathbb{V}_j) = 0 \ (i \ne j), \qquad
//!    x \in \mathbb{V}_{\arg\min_j \|x - x_j\|} $$

use crate::common::geometry::{instance, intersection_area, random_point};
use crate::common::proptest_config;
use ccmpc::eq06_voronoi_cell::{
    voronoi_cell, voronoi_cells, voronoi_cells_direct, FacetSource, VoronoiCell,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Relative tolerance of the area identity: the
/// areas are sums of O(N) shoelace terms each exact to a few ε · scale².
const AREA_REL: f64 = 1e-9;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The two cells have the same facets (as a cyclic sequence, up to where
/// the vertex list starts) and the same vertices to `tol`.
fn same_cell(a: &VoronoiCell, b: &VoronoiCell, tol: f64) -> Result<(), String> {
    let s = a.sources.len();
    if b.sources.len() != s {
        return Err(format!("{:?} vs {:?}", a.sources, b.sources));
    }
    let shift = (0..s)
        .find(|&k| (0..s).all(|r| a.sources[r] == b.sources[(r + k) % s]))
        .ok_or_else(|| format!("{:?} vs {:?}", a.sources, b.sources))?;
    for r in 0..s {
        let rb = (r + shift) % s;
        let dv = dist(a.vertices()[r], b.vertices()[rb]);
        let dh = (a.H_W[(r, 0)] - b.H_W[(rb, 0)]).abs() + (a.H_W[(r, 1)] - b.H_W[(rb, 1)]).abs();
        let dt = (a.theta[r] - b.theta[rb]).abs();
        if dv > tol || dh > 1e-15 || dt > tol {
            return Err(format!(
                "row {r}: vertex off by {dv:e}, normal {dh:e}, theta {dt:e}"
            ));
        }
    }
    Ok(())
}

fn check_partition(seed: u64, m: usize, n: usize) -> Result<(), TestCaseError> {
    let (w, agents) = instance(seed, m, n);
    let scale = w.scale();
    let cells =
        voronoi_cells_direct(&w, &agents).map_err(|e| TestCaseError::fail(e.to_string()))?;

    // 1. Areas add up to area(W).
    let total: f64 = cells.iter().map(VoronoiCell::area).sum();
    prop_assert!(
        (total - w.area()).abs() <= AREA_REL * w.area(),
        "sum of areas {total} vs area(W) {}",
        w.area()
    );

    // 2. Every agent lies in its own cell; every row is unit, every vertex
    //    satisfies every row, every row is tight at both ends of its edge.
    let tol = 1e-9 * scale;
    for (i, c) in cells.iter().enumerate() {
        prop_assert!(
            c.polygon.contains(agents[i], tol),
            "agent {i} outside its cell"
        );
        let s = c.H_W.nrows();
        prop_assert_eq!(c.vertices().len(), s);
        for r in 0..s {
            let nr = [c.H_W[(r, 0)], c.H_W[(r, 1)]];
            prop_assert!((nr[0].hypot(nr[1]) - 1.0).abs() < 1e-14);
            for v in c.vertices() {
                prop_assert!(nr[0] * v[0] + nr[1] * v[1] - c.theta[r] <= tol);
            }
            for v in [c.vertices()[r], c.vertices()[(r + 1) % s]] {
                prop_assert!(
                    (nr[0] * v[0] + nr[1] * v[1] - c.theta[r]).abs() <= tol,
                    "row {r} not tight"
                );
            }
            // Non-redundant: the edge of row r has positive length.
            prop_assert!(dist(c.vertices()[r], c.vertices()[(r + 1) % s]) > 1e-12 * scale);
            // The source is right: a region row is that edge of W, a
            // neighbour row is the bisector.
            match c.sources[r] {
                FacetSource::Region { edge } => {
                    let nw = w.normals()[edge];
                    prop_assert!((nw[0] - nr[0]).abs() + (nw[1] - nr[1]).abs() < 1e-15);
                }
                FacetSource::Neighbour { agent: j } => {
                    let mid = [
                        0.5 * (agents[i][0] + agents[j][0]),
                        0.5 * (agents[i][1] + agents[j][1]),
                    ];
                    prop_assert!((nr[0] * mid[0] + nr[1] * mid[1] - c.theta[r]).abs() <= tol);
                    let d = [agents[j][0] - agents[i][0], agents[j][1] - agents[i][1]];
                    prop_assert!(
                        nr[0] * d[0] + nr[1] * d[1] > 0.0,
                        "bisector normal points the wrong way"
                    );
                }
                other => prop_assert!(false, "{other:?} in a cell of distinct agents"),
            }
        }
    }

    // 3. Two cells overlap in a zero-area set only.
    for i in 0..n {
        for j in i + 1..n {
            let a = intersection_area(cells[i].vertices(), cells[j].vertices());
            prop_assert!(a <= 1e-10 * w.area(), "cells {i} and {j} overlap by {a:e}");
        }
    }

    // 4. A random point of W lies in the cell of its nearest agent and in
    //    no other (points within 1e-7 · scale of a tie are skipped).
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    for _ in 0..40 {
        let x = random_point(&mut rng, &w, 0.0);
        let mut d: Vec<(f64, usize)> = agents
            .iter()
            .enumerate()
            .map(|(k, p)| (dist(*p, x), k))
            .collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        let best = d[0].1;
        prop_assert!(
            cells[best].polygon.contains(x, tol),
            "point in W not in its nearest agent's cell"
        );
        for &(dk, k) in &d[1..] {
            // Distance of x beyond the bisector of best and k.
            let gap = (dk * dk - d[0].0 * d[0].0) / (2.0 * dist(agents[best], agents[k]));
            if gap > 1e-7 * scale {
                prop_assert!(
                    !cells[k].polygon.contains(x, 0.0),
                    "point also in the cell of agent {k}"
                );
            }
        }
    }

    // 5. The Delaunay route gives the same cells.
    let fast = voronoi_cells(&w, &agents).map_err(|e| TestCaseError::fail(e.to_string()))?;
    for i in 0..n {
        same_cell(&cells[i], &fast[i], 1e-10 * scale).map_err(TestCaseError::fail)?;
        // And the single-cell entry point is the direct route.
        let one = voronoi_cell(&w, &agents, i).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(&one, &cells[i]);
    }
    Ok(())
}

proptest! {
    #![proptest_config(proptest_config(96, 2021))]

    #[test]
    fn cells_partition_random_convex_regions(seed in any::<u64>(), m in 3usize..12, n in 1usize..30) {
        check_partition(seed, m, n)?;
    }
}

#[test]
fn partition_of_a_thousand_agents() {
    // One large fleet, always on: the Delaunay route at N = 1000.
    let (w, agents) = instance(7, 9, 1000);
    let cells = voronoi_cells(&w, &agents).unwrap();
    let total: f64 = cells.iter().map(VoronoiCell::area).sum();
    assert!(
        (total - w.area()).abs() <= AREA_REL * w.area(),
        "{total} vs {}",
        w.area()
    );
    for (i, c) in cells.iter().enumerate() {
        assert!(c.polygon.contains(agents[i], 1e-9 * w.scale()));
    }
    // Spot-check the Delaunay route against the direct one.
    for i in (0..1000).step_by(97) {
        let direct = voronoi_cell(&w, &agents, i).unwrap();
        same_cell(&direct, &cells[i], 1e-10 * w.scale()).unwrap();
    }
}

#[test]
#[ignore = "long: 2000 random instances with up to 200 agents"]
fn cells_partition_many_instances() {
    for seed in 0..2000u64 {
        let m = 3 + (seed % 9) as usize;
        let n = 1 + (seed.wrapping_mul(2_654_435_761) % 200) as usize;
        check_partition(seed, m, n).unwrap();
    }
}
