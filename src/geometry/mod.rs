//! Eq. (6) support: planar geometry for the deployment region and the
//! Voronoi cells — convex polygons, half-plane clipping and Chebyshev
//! centres (§2.2).
//!
//! $$ \mathbb{W} = \\{ x \in \mathbb{R}^2 \mid H x \le \theta \\}, \qquad
//!    \max\_{c,\\, r \ge 0} \\; r \quad \text{s.t.} \quad
//!    h\_j^\top c + r \\|h\_j\\|\_2 \le \theta\_j \\;\\; \forall j $$
//!
//! - [`polygon::ConvexPolygon`]: a validated bounded convex polygon, from
//!   vertices or half-planes.
//! - [`facet_map::FacetMap`]: which input row became which facet
//!   ([`ConvexPolygon::from_halfplanes_mapped`]).
//! - [`chebyshev::chebyshev_centre`]: the centre of the largest disc in a
//!   polygon, by LP, made unique (`docs/errata.md#e13`).
//! - The Voronoi cells: [`crate::eq06_voronoi_cell`].
//!
//! Tolerances are the `GEOM_*` and `CHEBYSHEV_*` constants of
//! [`crate::prec`], relative to the polygon's bounding-box diagonal.

pub mod chebyshev;
pub(crate) mod clip;
pub mod facet_map;
pub mod polygon;

pub use chebyshev::{chebyshev_centre, ChebyshevCentre};
pub use facet_map::{FacetMap, RowFate};
pub use polygon::ConvexPolygon;

use thiserror::Error;

use crate::linalg::{InputError, Num};

/// Why a polygon, a Voronoi cell or a Chebyshev centre could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// Malformed numerical input (a non-finite value, a wrong shape).
    #[error(transparent)]
    Input(#[from] InputError),
    /// Fewer than three vertices were given.
    #[error("a polygon needs at least 3 vertices, got {count}")]
    TooFewVertices {
        /// Vertices given.
        count: usize,
    },
    /// Two consecutive vertices coincide.
    #[error(
        "vertices {i} and {j} coincide at ({x}, {y}); give each corner once",
        x = Num(*x),
        y = Num(*y)
    )]
    RepeatedVertex {
        /// First vertex.
        i: usize,
        /// Next vertex.
        j: usize,
        /// Its abscissa.
        x: f64,
        /// Its ordinate.
        y: f64,
    },
    /// The vertices are in clockwise order.
    #[error(
        "the vertices are in clockwise order (signed area {signed_area}); give them counter-clockwise",
        signed_area = Num(*signed_area)
    )]
    Clockwise {
        /// Signed (shoelace) area, negative.
        signed_area: f64,
    },
    /// A vertex is a reflex corner.
    #[error(
        "the polygon is not convex at vertex {vertex}: it lies {distance} on the reflex side \
         of the line through its neighbours (tolerance {tolerance})",
        distance = Num(*distance),
        tolerance = Num(*tolerance)
    )]
    NotConvex {
        /// The reflex vertex.
        vertex: usize,
        /// Its distance from its neighbours' line.
        distance: f64,
        /// The tolerance, [`GEOM_CONVEXITY_REL`](crate::prec::GEOM_CONVEXITY_REL) · scale.
        tolerance: f64,
    },
    /// A vertex lies on the segment between its neighbours.
    #[error(
        "vertex {vertex} is collinear with its neighbours (distance {distance} from the line \
         through them, tolerance {tolerance}); remove it",
        distance = Num(*distance),
        tolerance = Num(*tolerance)
    )]
    CollinearVertex {
        /// The collinear vertex.
        vertex: usize,
        /// Its distance from its neighbours' line.
        distance: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// Every corner turns left but the boundary winds around more than once.
    #[error(
        "the boundary winds {turns} times around its interior, expected once (a star polygon is not convex)",
        turns = Num(*turns)
    )]
    SelfIntersecting {
        /// Total turning divided by 2π.
        turns: f64,
    },
    /// The polygon has (numerically) zero area.
    #[error(
        "the polygon has zero area: {area} ≤ {tolerance}",
        area = Num(*area),
        tolerance = Num(*tolerance)
    )]
    ZeroArea {
        /// Its area.
        area: f64,
        /// The tolerance, [`GEOM_AREA_REL`](crate::prec::GEOM_AREA_REL) · scale².
        tolerance: f64,
    },
    /// A row of `H` is zero.
    #[error("row {row} of H is zero: 0ᵀx ≤ θ is no half-plane")]
    ZeroRow {
        /// The zero row.
        row: usize,
    },
    /// The half-planes do not bound a region.
    #[error("the half-planes H x ≤ θ do not bound a region (the intersection is unbounded)")]
    Unbounded,
    /// The half-planes have an empty intersection.
    #[error("the half-planes H x ≤ θ have an empty intersection")]
    Empty,
    /// No agent positions were given.
    #[error("no agent positions were given")]
    NoAgents,
    /// The agent index is out of range.
    #[error("agent index {i} is out of range for {count} agents")]
    AgentIndex {
        /// The index asked for.
        i: usize,
        /// Number of agents.
        count: usize,
    },
    /// Two agents are at the same position: no bisector.
    #[error(
        "agents {i} and {j} are at the same position (distance {distance} ≤ {tolerance}): \
         their bisector, and so the Voronoi cells, are undefined",
        distance = Num(*distance),
        tolerance = Num(*tolerance)
    )]
    CoincidentAgents {
        /// The lower index.
        i: usize,
        /// The higher index.
        j: usize,
        /// Their distance.
        distance: f64,
        /// The tolerance, [`GEOM_COINCIDENT_REL`](crate::prec::GEOM_COINCIDENT_REL) · scale of W.
        tolerance: f64,
    },
    /// An agent lies outside the region `W`.
    #[error(
        "agent {agent} at ({x}, {y}) lies outside the region W: it violates a facet by \
         {violation} (tolerance {tolerance})",
        x = Num(*x),
        y = Num(*y),
        violation = Num(*violation),
        tolerance = Num(*tolerance)
    )]
    AgentOutsideRegion {
        /// The agent.
        agent: usize,
        /// Its abscissa.
        x: f64,
        /// Its ordinate.
        y: f64,
        /// `max_k (n_kᵀ p − θ_k)` over the facets of `W`.
        violation: f64,
        /// The tolerance, [`GEOM_CONTAINS_REL`](crate::prec::GEOM_CONTAINS_REL) · scale of W.
        tolerance: f64,
    },
    /// The Voronoi cell of an agent has (numerically) zero area.
    #[error(
        "the Voronoi cell of agent {agent} has zero area ({area} ≤ {tolerance})",
        area = Num(*area),
        tolerance = Num(*tolerance)
    )]
    ZeroAreaCell {
        /// The agent.
        agent: usize,
        /// The cell's area.
        area: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// clarabel refused the Chebyshev LP.
    #[error("the Chebyshev LP could not be solved: {0}")]
    Lp(crate::qp::QpError),
    /// The Delaunay triangulation (spade) refused a position.
    #[error("the Delaunay triangulation refused agent {agent}: {message}")]
    Delaunay {
        /// The agent refused.
        agent: usize,
        /// spade's message.
        message: String,
    },
}
