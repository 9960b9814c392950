//! Coincident generators: a partition of `W` when eq. (6) has none
//! (beyond the paper).
//!
//! Eq. (6) has no bisector for two agents at one point, and
//! [`voronoi_cells`] refuses them ([`GeometryError::CoincidentAgents`]).
//! [`voronoi_partition`] applies a deterministic tie-break rule that still
//! partitions `W` (`docs/robustness.md#coincident-generators` proves it):
//!
//! 1. **Groups**: the components of the graph joining agents at most
//!    `τ = GEOM_COINCIDENT_REL · scale(W)` apart.
//! 2. **One generator per group**: its lowest-index agent, at its position.
//! 3. **Slabs**: the cell `V_G` of a group `g_0 < … < g_{k−1}` is cut along
//!    its wider axis `e` (`x` on a tie): with `[a, b]` the range of `eᵀx`
//!    over `V_G` and `w = (b − a)/k`, agent `g_m` gets
//!    `V_G ∩ {a + m w ≤ eᵀx ≤ a + (m + 1) w}`, the cuts
//!    `± eᵀx ≤ ±(a + (m + 1) w)` of source [`FacetSource::Tie`].
//!
//! Without a tie, the cells are those of [`voronoi_cells_par`], bit for
//! bit. A tied agent need not lie in its slab; other cells' facets against a
//! group name its representative.

use super::{
    check_all_inside, clip_all_par, finish_cell, triangulate, voronoi_cells_par, Facet,
    FacetSource, VoronoiCell,
};
use crate::geometry::clip::{bbox, clip_labelled, norm, simplify, sub};
use crate::geometry::{ConvexPolygon, GeometryError};
use crate::prec::{GEOM_COINCIDENT_REL, GEOM_MERGE_REL, GEOM_ON_LINE_REL};

/// Agents whose generators coincide (to `GEOM_COINCIDENT_REL · scale(W)`),
/// and how [`voronoi_partition`] split their common cell.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TieGroup {
    /// The agents, increasing (at least two); the first is the
    /// representative, and the slabs follow this order along
    /// [`TieGroup::axis`].
    pub agents: Vec<usize>,
    /// The axis the common cell was cut along: 0 for `x`, 1 for `y`.
    pub axis: usize,
}

/// A partition of `W` into one convex cell per agent, from
/// [`voronoi_partition`].
#[derive(Debug, Clone, PartialEq)]
pub struct Partition {
    /// The cells, agent by agent (`cells[i].agent == i`).
    pub cells: Vec<VoronoiCell>,
    /// The tie groups, in order of their first agent; empty when every
    /// generator is distinct (the cells then those of eq. (6) exactly).
    pub ties: Vec<TieGroup>,
}

/// Computes the Voronoi partition (6) of `W`, with the module's tie-break
/// rule for (nearly) coincident generators (an extension beyond the paper).
///
/// # Errors
/// [`GeometryError::NoAgents`], [`GeometryError::Input`] for a non-finite
/// position, [`GeometryError::AgentOutsideRegion`],
/// [`GeometryError::Delaunay`] as [`voronoi_cells_par`], and
/// [`GeometryError::ZeroAreaCell`] if a cell or a slab is numerically
/// empty. Never [`GeometryError::CoincidentAgents`].
///
/// # Example
/// ```
/// use ccmpc::eq06_voronoi_cell::{voronoi_partition, FacetSource};
/// use ccmpc::geometry::ConvexPolygon;
/// // Agents 1 and 2 both at (5, 0) share the half x ≥ 0 that agent 0 at
/// // (−5, 0) leaves them; it is taller than wide, so it is cut at y = 0
/// // (by hand): agent 1 below, agent 2 above, 100 m² each.
/// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
/// let p = voronoi_partition(&w, &[[-5.0, 0.0], [5.0, 0.0], [5.0, 0.0]]).unwrap();
/// assert_eq!((p.ties[0].agents.clone(), p.ties[0].axis), (vec![1, 2], 1));
/// assert!((p.cells[1].area() - 100.0).abs() < 1e-9);
/// assert!(p.cells[1].polygon.contains([5.0, -5.0], 0.0));
/// assert!(p.cells[2].polygon.contains([5.0, 5.0], 0.0));
/// assert!(p.cells[1].sources.contains(&FacetSource::Tie { agent: 2 }));
/// ```
pub fn voronoi_partition(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
) -> Result<Partition, GeometryError> {
    check_all_inside(region, positions)?;
    let (nb, duplicates) = triangulate(positions)?;
    let groups = tie_groups(region, positions, &nb, &duplicates);
    if groups.is_empty() {
        return Ok(Partition {
            cells: clip_all_par(region, positions, &nb)?,
            ties: Vec::new(),
        });
    }
    // One generator per group (its first agent), the others alone.
    let mut tied = vec![false; positions.len()];
    for g in &groups {
        for &a in &g[1..] {
            tied[a] = true;
        }
    }
    let reps: Vec<usize> = (0..positions.len()).filter(|&k| !tied[k]).collect();
    let rep_positions: Vec<[f64; 2]> = reps.iter().map(|&k| positions[k]).collect();
    let mut cells: Vec<Option<VoronoiCell>> = vec![None; positions.len()];
    for mut cell in voronoi_cells_par(region, &rep_positions)? {
        cell.agent = reps[cell.agent];
        for s in &mut cell.sources {
            if let FacetSource::Neighbour { agent } = s {
                *agent = reps[*agent];
            }
        }
        let i = cell.agent;
        cells[i] = Some(cell);
    }
    let mut ties = Vec::with_capacity(groups.len());
    for agents in groups {
        let common = cells[agents[0]]
            .take()
            .expect("a representative has a cell");
        let (axis, slabs) = split(&common, &agents, region.scale())?;
        for (&a, slab) in agents.iter().zip(slabs) {
            cells[a] = Some(slab);
        }
        ties.push(TieGroup { agents, axis });
    }
    Ok(Partition {
        cells: cells
            .into_iter()
            .map(|c| c.expect("every agent has a cell"))
            .collect(),
        ties,
    })
}

/// The tie groups (sorted, in order of their first agent): exact repeats and
/// Delaunay edges of length at most `τ`, joined by union–find.
fn tie_groups(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    nb: &[Vec<usize>],
    duplicates: &[(usize, usize)],
) -> Vec<Vec<usize>> {
    let tol = GEOM_COINCIDENT_REL * region.scale();
    let mut parent: Vec<usize> = (0..positions.len()).collect();
    fn root(parent: &mut [usize], mut k: usize) -> usize {
        while parent[k] != k {
            parent[k] = parent[parent[k]];
            k = parent[k];
        }
        k
    }
    let mut join = |a: usize, b: usize| {
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        // The lower index is the root, so each root is its group's first agent.
        parent[ra.max(rb)] = ra.min(rb);
    };
    for &(a, b) in duplicates {
        join(a, b);
    }
    // Each Delaunay edge is met from both ends; joining it twice is
    // harmless, and cheaper than a test that no result depends on.
    for (i, list) in nb.iter().enumerate() {
        for &j in list {
            if norm(sub(positions[j], positions[i])) <= tol {
                join(i, j);
            }
        }
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); positions.len()];
    for k in 0..positions.len() {
        let r = root(&mut parent, k);
        members[r].push(k);
    }
    members.into_iter().filter(|g| g.len() >= 2).collect()
}

/// Cuts `common` into equal slabs along its wider axis, the `m`-th for
/// `agents[m]`.
fn split(
    common: &VoronoiCell,
    agents: &[usize],
    scale: f64,
) -> Result<(usize, Vec<VoronoiCell>), GeometryError> {
    let v = common.vertices();
    let (lo, hi) = bbox(v).expect("a cell has vertices");
    let axis = usize::from(hi[1] - lo[1] > hi[0] - lo[0]);
    let (a, b) = (lo[axis], hi[axis]);
    let k = agents.len();
    let w = (b - a) / k as f64;
    let mut e = [0.0; 2];
    e[axis] = 1.0;
    let facets: Vec<Facet> = (0..v.len())
        .map(|r| Facet {
            source: common.sources[r],
            n: [common.H_W[(r, 0)], common.H_W[(r, 1)]],
            theta: common.theta[r],
        })
        .collect();
    let eps = GEOM_ON_LINE_REL * scale;
    let mut slabs = Vec::with_capacity(k);
    for (m, &agent) in agents.iter().enumerate() {
        let (mut sv, mut sl) = (v.to_vec(), facets.clone());
        let mut cuts = Vec::with_capacity(2);
        if m > 0 {
            let cut = a + m as f64 * w;
            cuts.push(([-e[0], -e[1]], -cut, agents[m - 1]));
        }
        if m + 1 < k {
            let cut = a + (m + 1) as f64 * w;
            cuts.push((e, cut, agents[m + 1]));
        }
        for (n, theta, other) in cuts {
            let label = Facet {
                source: FacetSource::Tie { agent: other },
                n,
                theta,
            };
            let (mut ov, mut ol) = (Vec::new(), Vec::new());
            if clip_labelled(&sv, &sl, n, theta, label, eps, &mut ov, &mut ol) {
                sv = ov;
                sl = ol;
                simplify(&mut sv, &mut sl, GEOM_MERGE_REL * scale, eps);
            }
        }
        slabs.push(finish_cell(agent, &sv, &sl, scale)?);
    }
    Ok((axis, slabs))
}
