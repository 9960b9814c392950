//! Eq. (6): the Voronoi cell of an agent as a polytope `H x ≤ θ`.
//!
//! $$ \mathbb{V}\_i = \\{ x \in \mathbb{W} \mid \\|x\_i^r - x\\|\_2 \le \\|x\_j^r - x\\|\_2
//!    \ \forall j \ne i \\}
//!    = \\{ x \in \mathbb{R}^2 \mid H\_{i,\mathbb{W}}\\, x \le \theta\_i \\} \qquad (6) $$
//!
//! Each bisector condition is the half-plane
//!
//! $$ n\_{ij}^\top x \le n\_{ij}^\top \tfrac{x\_i^r + x\_j^r}{2}, \qquad
//!    n\_{ij} = \frac{x\_j^r - x\_i^r}{\\|x\_j^r - x\_i^r\\|\_2}, $$
//!
//! so `V_i` is `W` clipped by agent `i`'s `N − 1` bisectors
//! ([`voronoi_cell`]); [`voronoi_cells`] clips by the Delaunay (= Voronoi)
//! neighbours only, with the same cells. Rows of `H_{i,W}` have unit norm,
//! one per edge, counter-clockwise, none redundant; of coinciding lines the
//! first to clip keeps the facet (facets of `W`, then neighbours by index).

use nalgebra::{DMatrix, DVector};
use spade::{DelaunayTriangulation, Point2, Triangulation};

use crate::eq01_continuous_model::StateLayout;
use crate::eq12_cell_constraint::extend_cell;
use crate::geometry::clip::{clip_labelled, dot, norm, simplify, sub};
use crate::geometry::{chebyshev_centre, ChebyshevCentre, ConvexPolygon, GeometryError};
use crate::linalg::InputError;
use crate::prec::{
    GEOM_AREA_REL, GEOM_COINCIDENT_REL, GEOM_CONTAINS_REL, GEOM_MERGE_REL, GEOM_ON_LINE_REL,
};

mod ties;
pub use ties::{voronoi_partition, Partition, TieGroup};

/// Where a facet (a row of `H_{i,W}`) of a Voronoi cell comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum FacetSource {
    /// Edge `edge` of the region `W`.
    Region {
        /// The edge of `W`.
        edge: usize,
    },
    /// The bisector between the cell's agent and agent `agent`.
    Neighbour {
        /// The neighbouring agent.
        agent: usize,
    },
    /// A tie-break cut of [`voronoi_partition`] between agents whose
    /// generators coincide (beyond the paper;
    /// `docs/robustness.md#coincident-generators`).
    Tie {
        /// The agent on the other side of the cut.
        agent: usize,
    },
}

/// The Voronoi cell `V_i` of eq. (6), in both representations.
///
/// Row `k` of `H_W`/`theta`, `sources[k]` and edge `k` of `polygon` are one
/// facet.
#[derive(Debug, Clone, PartialEq)]
pub struct VoronoiCell {
    /// The agent `i` whose cell this is.
    pub agent: usize,
    /// `H_{i,W} ∈ ℝ^{s×2}`, unit-norm rows, one per edge.
    pub H_W: DMatrix<f64>,
    /// `θ_i ∈ ℝ^s`.
    pub theta: DVector<f64>,
    /// The origin of each row.
    pub sources: Vec<FacetSource>,
    /// The cell as a polygon.
    pub polygon: ConvexPolygon,
}

impl VoronoiCell {
    /// Builds the extended cell `H_i ∈ ℝ^{s×n}` of §2.2 for the state layout
    /// `(n₁, n₂)`: `H_{i,W}` with `n₁` zero columns after its first column
    /// and `n₂` after its second, so that `H_i x ≤ θ_i` is the cell
    /// constraint on the state ([`extend_cell`], shared with (12)).
    ///
    /// # Errors
    /// None in practice ([`GeometryError::Input`] if `H_W` were not `s × 2`).
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq01_continuous_model::StateLayout;
    /// use ccmpc::eq06_voronoi_cell::voronoi_cell;
    /// use ccmpc::geometry::ConvexPolygon;
    /// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    /// let cell = voronoi_cell(&w, &[[1.0, 1.0], [-1.0, 1.0]], 0).unwrap();
    /// let H = cell.extended(StateLayout::new(1, 1)).unwrap();
    /// assert_eq!(H.shape(), (cell.H_W.nrows(), 4));
    /// assert_eq!(H.column(2), cell.H_W.column(1));
    /// ```
    pub fn extended(&self, layout: StateLayout) -> Result<DMatrix<f64>, GeometryError> {
        Ok(extend_cell(&self.H_W, layout)?)
    }

    /// The cell's area.
    #[must_use]
    pub fn area(&self) -> f64 {
        self.polygon.area()
    }

    /// The cell's centroid.
    #[must_use]
    pub fn centroid(&self) -> [f64; 2] {
        self.polygon.centroid()
    }

    /// The cell's vertices, counter-clockwise.
    #[must_use]
    pub fn vertices(&self) -> &[[f64; 2]] {
        self.polygon.vertices()
    }

    /// The agents whose bisector or tie-break cut ([`FacetSource::Tie`]) is a
    /// facet of the cell, in facet order.
    pub fn neighbours(&self) -> impl Iterator<Item = usize> + '_ {
        self.sources.iter().filter_map(|s| match s {
            FacetSource::Neighbour { agent } | FacetSource::Tie { agent } => Some(*agent),
            FacetSource::Region { .. } => None,
        })
    }

    /// Computes the cell's Chebyshev centre, the target of §2.2
    /// ([`chebyshev_centre`]).
    ///
    /// # Errors
    /// As [`chebyshev_centre`].
    pub fn chebyshev(&self) -> Result<ChebyshevCentre, GeometryError> {
        chebyshev_centre(&self.H_W, &self.theta)
    }
}

/// An edge's label through clipping: its source and row.
#[derive(Clone, Copy)]
struct Facet {
    source: FacetSource,
    n: [f64; 2],
    theta: f64,
}

/// Reusable clipping buffers.
struct Workspace {
    v: Vec<[f64; 2]>,
    l: Vec<Facet>,
    v2: Vec<[f64; 2]>,
    l2: Vec<Facet>,
}

impl Workspace {
    fn new() -> Self {
        Self {
            v: Vec::with_capacity(16),
            l: Vec::with_capacity(16),
            v2: Vec::with_capacity(16),
            l2: Vec::with_capacity(16),
        }
    }
}

fn check_positions(positions: &[[f64; 2]]) -> Result<(), GeometryError> {
    if positions.is_empty() {
        return Err(GeometryError::NoAgents);
    }
    for (k, p) in positions.iter().enumerate() {
        for (c, x) in p.iter().enumerate() {
            if !x.is_finite() {
                return Err(InputError::NonFinite {
                    name: "positions".to_owned(),
                    row: k,
                    col: c,
                    value: *x,
                }
                .into());
            }
        }
    }
    Ok(())
}

fn check_inside(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    k: usize,
) -> Result<(), GeometryError> {
    let p = positions[k];
    let violation = region.violation(p);
    let tolerance = GEOM_CONTAINS_REL * region.scale();
    if violation > tolerance {
        return Err(GeometryError::AgentOutsideRegion {
            agent: k,
            x: p[0],
            y: p[1],
            violation,
            tolerance,
        });
    }
    Ok(())
}

/// Every position finite and inside `W`.
fn check_all_inside(region: &ConvexPolygon, positions: &[[f64; 2]]) -> Result<(), GeometryError> {
    check_positions(positions)?;
    (0..positions.len()).try_for_each(|k| check_inside(region, positions, k))
}

fn coincident(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    i: usize,
    j: usize,
) -> Option<GeometryError> {
    let distance = norm(sub(positions[j], positions[i]));
    let tolerance = GEOM_COINCIDENT_REL * region.scale();
    (distance <= tolerance).then(|| GeometryError::CoincidentAgents {
        i: i.min(j),
        j: i.max(j),
        distance,
        tolerance,
    })
}

/// Clips `W` by agent `i`'s bisectors with `others` (validated), in order.
fn clip_cell(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    i: usize,
    others: impl Iterator<Item = usize>,
    ws: &mut Workspace,
) -> Result<VoronoiCell, GeometryError> {
    let scale = region.scale();
    let eps = GEOM_ON_LINE_REL * scale;
    ws.v.clear();
    ws.l.clear();
    ws.v.extend_from_slice(region.vertices());
    for (edge, (n, t)) in region.normals().iter().zip(region.offsets()).enumerate() {
        ws.l.push(Facet {
            source: FacetSource::Region { edge },
            n: *n,
            theta: *t,
        });
    }
    let pi = positions[i];
    for j in others {
        let pj = positions[j];
        let d = sub(pj, pi);
        let len = norm(d);
        let n = [d[0] / len, d[1] / len];
        let theta = dot(n, [0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1])]);
        let label = Facet {
            source: FacetSource::Neighbour { agent: j },
            n,
            theta,
        };
        if clip_labelled(&ws.v, &ws.l, n, theta, label, eps, &mut ws.v2, &mut ws.l2) {
            std::mem::swap(&mut ws.v, &mut ws.v2);
            std::mem::swap(&mut ws.l, &mut ws.l2);
            simplify(&mut ws.v, &mut ws.l, GEOM_MERGE_REL * scale, eps);
            if ws.v.len() < 3 {
                break;
            }
        }
    }
    finish_cell(i, &ws.v, &ws.l, scale)
}

/// Agent `i`'s cell from its clipped vertices and labels, or
/// [`GeometryError::ZeroAreaCell`].
fn finish_cell(
    i: usize,
    v: &[[f64; 2]],
    l: &[Facet],
    scale: f64,
) -> Result<VoronoiCell, GeometryError> {
    let area_tol = GEOM_AREA_REL * scale * scale;
    let area = if v.len() < 3 {
        0.0
    } else {
        crate::geometry::clip::area_centroid(v).0
    };
    if area <= area_tol {
        return Err(GeometryError::ZeroAreaCell {
            agent: i,
            area,
            tolerance: area_tol,
        });
    }
    let s = v.len();
    let H_W = DMatrix::from_fn(s, 2, |r, c| l[r].n[c]);
    let theta = DVector::from_iterator(s, l.iter().map(|f| f.theta));
    let sources = l.iter().map(|f| f.source).collect();
    let polygon = ConvexPolygon::from_parts(
        v.to_vec(),
        l.iter().map(|f| f.n).collect(),
        l.iter().map(|f| f.theta).collect(),
    );
    Ok(VoronoiCell {
        agent: i,
        H_W,
        theta,
        sources,
        polygon,
    })
}

/// Computes the Voronoi cell of agent `i` by clipping `W` with the `N − 1`
/// bisectors, in `O(N · s)`.
///
/// Implements eq. (6): `V_i = W ∩ ⋂_{j≠i} {x : n_ijᵀ x ≤ n_ijᵀ (x_i + x_j)/2}`.
/// Only agent `i` must lie in `W` (within [`GEOM_CONTAINS_REL`] · scale of
/// `W`; the boundary is inside); the others may be anywhere.
///
/// # Errors
/// [`GeometryError::NoAgents`], [`GeometryError::AgentIndex`],
/// [`GeometryError::Input`] (a non-finite `positions[k, c]`),
/// [`GeometryError::AgentOutsideRegion`] (agent `i`),
/// [`GeometryError::CoincidentAgents`] (`i` and the first agent within
/// [`GEOM_COINCIDENT_REL`] · scale), [`GeometryError::ZeroAreaCell`].
///
/// # Example
/// ```
/// use ccmpc::eq06_voronoi_cell::{voronoi_cell, FacetSource};
/// use ccmpc::geometry::ConvexPolygon;
/// // §4 start: agent 0 at (1, 1) gets the quadrant [0, 10]², area 100.
/// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
/// let agents = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
/// let cell = voronoi_cell(&w, &agents, 0).unwrap();
/// assert!((cell.area() - 100.0).abs() < 1e-9);
/// assert!(cell.sources.contains(&FacetSource::Neighbour { agent: 1 }));
/// assert!(!cell.sources.contains(&FacetSource::Neighbour { agent: 3 }));
/// ```
pub fn voronoi_cell(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    i: usize,
) -> Result<VoronoiCell, GeometryError> {
    check_positions(positions)?;
    if i >= positions.len() {
        return Err(GeometryError::AgentIndex {
            i,
            count: positions.len(),
        });
    }
    check_inside(region, positions, i)?;
    if let Some(e) = (0..positions.len())
        .filter(|&j| j != i)
        .find_map(|j| coincident(region, positions, i, j))
    {
        return Err(e);
    }
    let mut ws = Workspace::new();
    clip_cell(
        region,
        positions,
        i,
        (0..positions.len()).filter(|&j| j != i),
        &mut ws,
    )
}

/// Computes the Delaunay neighbours of every agent (sorted, no repeats) by
/// spade: for collinear agents, the adjacent ones; for one agent, none.
///
/// # Errors
/// [`GeometryError::NoAgents`], [`GeometryError::Input`] (a non-finite
/// position), [`GeometryError::CoincidentAgents`] (exactly equal positions),
/// [`GeometryError::Delaunay`] (a coordinate beyond about `3e60`).
///
/// # Example
/// ```
/// use ccmpc::eq06_voronoi_cell::delaunay_neighbours;
/// let nb = delaunay_neighbours(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]).unwrap();
/// assert_eq!(nb, vec![vec![1], vec![0, 2], vec![1]]);
/// ```
pub fn delaunay_neighbours(positions: &[[f64; 2]]) -> Result<Vec<Vec<usize>>, GeometryError> {
    check_positions(positions)?;
    let (nb, duplicates) = triangulate(positions)?;
    if let Some(&(first, k)) = duplicates.first() {
        return Err(GeometryError::CoincidentAgents {
            i: first,
            j: k,
            distance: norm(sub(positions[first], positions[k])),
            tolerance: 0.0,
        });
    }
    Ok(nb)
}

/// The Delaunay neighbour lists and the exact repeats `(first, k)`.
type Triangulated = (Vec<Vec<usize>>, Vec<(usize, usize)>);

/// Spade's triangulation: the neighbour lists, and the pairs `(first, k)` of
/// an agent `k` exactly at an earlier `first` (`k` gets no neighbours).
fn triangulate(positions: &[[f64; 2]]) -> Result<Triangulated, GeometryError> {
    let mut dt: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    let mut owner = Vec::with_capacity(positions.len());
    let mut duplicates = Vec::new();
    for (k, p) in positions.iter().enumerate() {
        let before = dt.num_vertices();
        let h = dt
            .insert(spade::mitigate_underflow(Point2::new(p[0], p[1])))
            .map_err(|e| GeometryError::Delaunay {
                agent: k,
                message: e.to_string(),
            })?;
        if dt.num_vertices() == before {
            duplicates.push((owner[h.index()], k));
        } else {
            owner.push(k);
        }
    }
    let mut nb = vec![Vec::new(); positions.len()];
    for e in dt.undirected_edges() {
        let [a, b] = e.vertices();
        let (a, b) = (owner[a.fix().index()], owner[b.fix().index()]);
        nb[a].push(b);
        nb[b].push(a);
    }
    for list in &mut nb {
        list.sort_unstable();
        list.dedup();
    }
    Ok((nb, duplicates))
}

/// The checks of [`voronoi_cells`], then the neighbour lists.
fn checked_neighbours(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
) -> Result<Vec<Vec<usize>>, GeometryError> {
    check_all_inside(region, positions)?;
    let nb = delaunay_neighbours(positions)?;
    // Each pair is met from both ends; the first found is the one with the
    // lowest index (the agents are scanned in order and none below it is
    // coincident with anything), as a scan of `j > i` only would find it.
    for (i, list) in nb.iter().enumerate() {
        if let Some(e) = list
            .iter()
            .find_map(|&j| coincident(region, positions, i, j))
        {
            return Err(e);
        }
    }
    Ok(nb)
}

/// Computes all Voronoi cells, each clipped by its Delaunay neighbours only
/// (`O(N log N)`, then `O(s²)` per cell).
///
/// The cells of [`voronoi_cell`] (same rows and sources, vertices to
/// rounding). Every agent must lie in `W`.
///
/// # Errors
/// As [`voronoi_cell`] for every agent, and [`delaunay_neighbours`]; the
/// coincident pair reported may differ from the direct route's.
///
/// # Example
/// ```
/// use ccmpc::eq06_voronoi_cell::voronoi_cells;
/// use ccmpc::geometry::ConvexPolygon;
/// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
/// let cells = voronoi_cells(&w, &[[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]).unwrap();
/// let total: f64 = cells.iter().map(|c| c.area()).sum();
/// assert!((total - 400.0).abs() < 1e-9);
/// ```
pub fn voronoi_cells(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
) -> Result<Vec<VoronoiCell>, GeometryError> {
    let nb = checked_neighbours(region, positions)?;
    let mut ws = Workspace::new();
    nb.iter()
        .enumerate()
        .map(|(i, list)| clip_cell(region, positions, i, list.iter().copied(), &mut ws))
        .collect()
}

/// Computes the cells of [`voronoi_cells`], clipped in parallel (rayon).
///
/// The result, its order and the error (the first failing agent in index
/// order) are those of [`voronoi_cells`].
///
/// # Errors
/// As [`voronoi_cells`].
///
/// # Example
/// ```
/// use ccmpc::eq06_voronoi_cell::{voronoi_cells, voronoi_cells_par};
/// use ccmpc::geometry::ConvexPolygon;
/// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
/// let agents = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
/// assert_eq!(voronoi_cells_par(&w, &agents).unwrap(), voronoi_cells(&w, &agents).unwrap());
/// ```
pub fn voronoi_cells_par(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
) -> Result<Vec<VoronoiCell>, GeometryError> {
    let nb = checked_neighbours(region, positions)?;
    clip_all_par(region, positions, &nb)
}

/// Every agent's cell clipped by `nb[i]`, in parallel.
fn clip_all_par(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
    nb: &[Vec<usize>],
) -> Result<Vec<VoronoiCell>, GeometryError> {
    use rayon::prelude::*;
    let clip = |ws: &mut Workspace, (i, list): (usize, &Vec<usize>)| {
        clip_cell(region, positions, i, list.iter().copied(), ws)
    };
    if crate::parallel::on_caller() {
        let mut ws = Workspace::new();
        return nb
            .iter()
            .enumerate()
            .map(|item| clip(&mut ws, item))
            .collect();
    }
    let cells: Vec<Result<VoronoiCell, GeometryError>> = nb
        .par_iter()
        .enumerate()
        .map_init(Workspace::new, clip)
        .collect();
    cells.into_iter().collect()
}

/// Computes all Voronoi cells by [`voronoi_cell`] (`O(N²)`): the reference
/// [`voronoi_cells`] is tested against.
///
/// # Errors
/// As [`voronoi_cell`], for the first agent that fails.
pub fn voronoi_cells_direct(
    region: &ConvexPolygon,
    positions: &[[f64; 2]],
) -> Result<Vec<VoronoiCell>, GeometryError> {
    (0..positions.len().max(1))
        .map(|i| voronoi_cell(region, positions, i))
        .collect()
}

#[cfg(test)]
mod tests;
