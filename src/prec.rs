//! Tolerances, in one place, each with the reason for its value.
//!
//! Every run-time numerical judgement uses one; test-only tolerances live
//! beside their tests.

/// Relative asymmetry `‖S − Sᵀ‖_max / max(1, ‖S‖_max)` accepted for a
/// matrix that must be symmetric (a covariance or a weight).
///
/// Products such as `A Σ Aᵀ` are symmetric to a few `ε`; typed matrices are
/// exact or far off.
pub const SYMMETRY_REL: f64 = 1e-10;

/// Relative residual `‖R(P)‖_F / max(1, ‖P‖_F)` up to which (inclusive) a
/// Riccati (DARE) solution is accepted.
///
/// Four orders above the `1e-14` doubling reaches on the paper's problems;
/// still rejects a non-converged iterate.
pub const DARE_RESIDUAL_REL: f64 = 1e-10;

/// Safety factor `c` in the positive-definiteness certificate
/// `λ_min(S) > c · dim · ε · ‖S‖₂`.
///
/// Cholesky and symmetric eigensolvers are exact for a matrix within
/// `p(dim) · ε · ‖S‖₂` of `S` (Higham, *Accuracy and Stability of Numerical
/// Algorithms*, 2nd ed., Thm. 10.3 and §10.1.1, `p` linear for the eigenvalue
/// bound); 16 covers the bounds' constants.
pub const PD_MARGIN_FACTOR: f64 = 16.0;

/// Relative tolerance for a rank decision (controllability, observability):
/// a singular value `σ_i ≤ RANK_REL · σ_max` counts as zero.
///
/// Far above rounding for `n ≤ 20`, far below a physical loss of rank.
pub const RANK_REL: f64 = 1e-10;

/// Largest spectral radius of `A_L = A − L C` accepted as stable.
///
/// Closer to one is numerically marginal: the error covariance diverges.
pub const STABILITY_MARGIN: f64 = 1.0 - 1e-9;

// ---------------------------------------------------------------------------
// Quadrotor simulation (src/sim)
// ---------------------------------------------------------------------------

/// Smallest `cos φ cos θ` for which the §4.3 thrust law
/// `F = m(g + K₃ v_z + K₄(z_ref − z)) / (cos φ cos θ)` is evaluated.
///
/// Below it (tilt beyond about 87°) the law asks for over twenty times hover
/// thrust, and at zero flips sign; §4's ±30° references give a product ≥ `0.75`.
pub const THRUST_TILT_COS_MIN: f64 = 0.05;

// ---------------------------------------------------------------------------
// Model, observer, Riccati and Stein equations (eq01–eq05, Proposition 1).
// ---------------------------------------------------------------------------

/// Relative residual `‖X − A X Aᵀ − Q‖_F / max(1, ‖X‖_F)` up to which
/// (inclusive) a solution of the Stein equation is accepted.
///
/// Converged doubling reaches about `1e-15`; this rejects a truncated series
/// (`ρ` near one) with margin.
pub const STEIN_RESIDUAL_REL: f64 = 1e-10;

/// Relative change `‖X_{k+1} − X_k‖_F / ‖X_{k+1}‖_F` at which the doubling
/// iterations (Riccati and Stein) stop.
///
/// About `4.5 ε`, rounding level; the answer is judged by its residual.
pub const DOUBLING_STEP_REL: f64 = 1e-15;

/// Maximum number of doubling steps (Riccati and Stein).
///
/// `2^64` terms of the series of ratio `ρ²` exhaust any `ρ ≤`
/// [`STABILITY_MARGIN`]: hitting the cap means no stabilising solution.
pub const DOUBLING_MAX_ITER: usize = 64;

// Geometry: polygons, Voronoi cells (eq. 6) and Chebyshev centres.
//
// Every geometric tolerance is relative to a length scale of the problem,
// the diagonal of the bounding box of the region `W` (or of the polygon at
// hand), so that the same decisions are taken in metres or in kilometres.
// ---------------------------------------------------------------------------

/// Smallest signed distance of a vertex from the line through its neighbours,
/// relative to the polygon's scale, for a strict (convex) corner.
///
/// Closer is collinear (two rows of `H x ≤ θ` per facet), beyond on the wrong
/// side reflex; six orders above the rounding of typed or `cos`/`sin` vertices.
pub const GEOM_CONVEXITY_REL: f64 = 1e-10;

/// Area, relative to `scale²`, below which a polygon or a Voronoi cell
/// counts as having zero area.
///
/// Four orders above the `ε · scale²` clipping leaves a degenerate cell.
pub const GEOM_AREA_REL: f64 = 1e-12;

/// Distance, relative to the scale, within which a vertex lies on a clipping
/// line (neither strictly inside nor cut off).
///
/// Intersections are exact to a few `ε · scale / sin φ`; this (about 4500 `ε`)
/// covers `φ` down to about a milliradian.
pub const GEOM_ON_LINE_REL: f64 = 1e-12;

/// Distance, relative to the scale, below which two consecutive vertices of
/// a clipped cell are merged into one.
///
/// As [`GEOM_ON_LINE_REL`]: a shorter edge is rounding (a redundant row).
pub const GEOM_MERGE_REL: f64 = 1e-12;

/// Distance between two agents, relative to the scale of `W`, below which
/// they count as coincident and their bisector as undefined.
///
/// The bisector normal's error `ε · scale / d` is `2e-7` here; on 20 m, `2e-8 m`
/// is the same place.
pub const GEOM_COINCIDENT_REL: f64 = 1e-9;

/// Largest magnitude (m in §4) of a polygon's coordinates and of a row's
/// distance `|θ_j| / ‖h_j‖₂` from the origin in the Chebyshev LP; larger is
/// refused with [`InputError::OutOfRange`](crate::linalg::InputError::OutOfRange)
/// by [`ConvexPolygon`](crate::geometry::ConvexPolygon)'s constructors and both
/// Chebyshev routes.
///
/// clarabel's absolute tolerances fail from size `10⁹` where
/// [`chebyshev_centre_fast`](crate::geometry::chebyshev::chebyshev_centre_fast)
/// solves; `10⁶` m is five orders beyond §4's 20 m region (test:
/// `library_inputs::the_two_chebyshev_routes_agree_within_the_admitted_range`).
pub const GEOM_MAX_COORD: f64 = 1e6;

/// Distance `|θ_j| / ‖h_j‖₂` of a row from the origin, relative to the
/// polygon's bounding-box diagonal, beyond which
/// [`chebyshev_centre`](crate::geometry::chebyshev_centre) poses its LP about
/// the bounding-box centre instead.
///
/// On 8000 seeded polygons clarabel failed only for diagonals below
/// `1.6 · 10⁻⁵` times the distance; this leaves two orders, moving no §4 polygon.
pub const GEOM_OFFSET_REL: f64 = 1e3;

/// Distance outside `W`, relative to its scale, within which an agent counts
/// as inside (the boundary is inside).
///
/// Accepts a computed boundary point's rounding; rejects any agent really
/// outside.
pub const GEOM_CONTAINS_REL: f64 = 1e-9;

/// `|sin φ|` below which two unit normals count as parallel when lines are
/// intersected in [`ConvexPolygon::from_halfplanes`](crate::geometry::polygon::ConvexPolygon::from_halfplanes)
/// and in the Chebyshev refinement.
///
/// The intersection's error `ε / |sin φ|` is then of order one.
pub const GEOM_PARALLEL_SIN: f64 = 1e-14;

/// Offset difference, relative to the tightest offset, within which parallel
/// (to [`GEOM_PARALLEL_SIN`]) same-facing unit rows are one half-plane (the
/// lowest-index row kept; otherwise the tighter) in
/// [`ConvexPolygon::from_halfplanes`](crate::geometry::polygon::ConvexPolygon::from_halfplanes)
/// and the Chebyshev refinement.
///
/// Three orders above a scaled copy's `1e-15`; the kept row's facet moves by
/// under [`GEOM_ON_LINE_REL`] for `|θ| ≲ scale`, under `4500 ε` times the
/// coordinates beyond.
pub const GEOM_REPEAT_REL: f64 = 1e-12;

/// Width of the final bracket on the Chebyshev radius, relative to the
/// scale, in the refinement that makes the centre unique (see
/// [`chebyshev_centre`](crate::geometry::chebyshev::chebyshev_centre)).
///
/// The emptiness test of `{c : h_jᵀ c ≤ θ_j − r}` resolves a few `ε · scale`;
/// about 25 bisections from `1e-6`.
pub const CHEBYSHEV_BRACKET_REL: f64 = 1e-13;

/// Half-width of the bracket around the LP radius, relative to the scale,
/// from which the refinement starts.
///
/// Two orders above clarabel's `1e-8`; failing that, `[0, scale]`.
pub const CHEBYSHEV_LP_BRACKET_REL: f64 = 1e-6;

/// Half-width of the starting bracket around the vertex-enumeration radius of
/// [`chebyshev_centre_fast`](crate::geometry::chebyshev::chebyshev_centre_fast),
/// relative to the scale: 0.4 of [`CHEBYSHEV_BRACKET_REL`], so the whole
/// bracket stays narrower than the final width after rounding.
///
/// Both are exact to a few `ε · scale`, so no bisection is needed; failing
/// that, [`CHEBYSHEV_LP_BRACKET_REL`], then `[0, scale]`.
pub const CHEBYSHEV_VERTEX_BRACKET_REL: f64 = 0.4 * CHEBYSHEV_BRACKET_REL;

/// Slack, relative to the scale, below which a facet counts as touching
/// the Chebyshev disc (reported in `ChebyshevCentre::touching`).
///
/// Well above the refined centre's `1e-12 · scale` error, below any real gap.
pub const CHEBYSHEV_TOUCH_REL: f64 = 1e-9;

// QP: the dual active-set back end (`crate::qp::active_set`).
// ---------------------------------------------------------------------------

/// Relative violation above which the active-set solver counts a
/// constraint `g_iᵀ x ≤ h_i` as violated: `g_iᵀ x − h_i > tol · s_i` with
/// the scale `s_i = 1 + |h_i| + ‖g_i‖₁ ‖x‖_∞`.
///
/// Two orders above the rounding `n · ε · s_i ≈ 7e-15 · s_i` (`n = 30`), three
/// below the `1e-9` KKT check.
pub const ACTIVE_SET_FEASIBILITY_REL: f64 = 1e-12;

/// Relative size `‖d₂‖ ≤ tol · ‖d‖` below which a constraint normal counts
/// as linearly dependent on the active normals in the Goldfarb–Idnani
/// method (`d = Jᵀ n⁺`, `d₂` its part outside the active span).
///
/// Above the `ε · κ(L) ≈ 1e-13` of exact dependence (condition `1e6`); rows
/// `1e-9` apart stay independent (an `R` of condition `1e9`).
pub const ACTIVE_SET_DEPENDENCE_REL: f64 = 1e-11;

/// The largest [`ACTIVE_SET_DEPENDENCE_REL`] a user may set
/// (`ActiveSetSettings::dependence_tol`).
///
/// An infeasibility verdict holds for `g_p` moved by `tol ‖g_p‖` in the metric
/// of `P`, and a dependent step ignores a primal part that size: a part in a
/// million here. At `0.5` a feasible QP read Infeasible, at `0.9` it cycled
/// (`a_dependence_tolerance_far_above_rounding_misreads_rows`).
pub const ACTIVE_SET_DEPENDENCE_MAX: f64 = 1e-6;

/// Relative stationarity residual `‖P x + q + Gᵀ z‖_∞ / (1 + ‖q‖_∞ +
/// ‖P x‖_∞ + ‖Gᵀ z‖_∞)` above which the active-set solver reports a numerical
/// error instead of solved.
///
/// Healthy solves end near `1e-15`; this flags loss below the `1e-9` KKT check.
pub const ACTIVE_SET_STATIONARITY_REL: f64 = 1e-10;

// ---------------------------------------------------------------------------
// Exact soft constraints (`crate::ext_soft_constraints`, beyond the paper).
// ---------------------------------------------------------------------------

/// Largest scaled KKT residual ([`crate::qp::kkt::KktReport::max`]) of a
/// hard QP's solution whose multipliers
/// [`crate::ext_soft_constraints::multiplier_norm`] accepts as `λ*`.
///
/// They only set the L1 weight `ρ`, with a margin (ten by default); both back
/// ends end well below.
pub const SOFT_MULTIPLIER_KKT_REL: f64 = 1e-6;

// ---------------------------------------------------------------------------
// Tightening policies (ext_tightening, an extension beyond the paper).
// ---------------------------------------------------------------------------

/// Slack `h_i − G_i U*` (row units: m for §4's cell rows) at or below which a
/// cell row is active at a QP solution, for the iterative risk allocation.
///
/// Two orders above clarabel's `1e-8`; a misclassified row only moves risk:
/// the budget `Σ δ ≤ 1 − P`, and the guarantee, do not depend on it.
pub const ACTIVE_ROW_SLACK: f64 = 1e-6;

// ---------------------------------------------------------------------------
// Scenarios (`crate::experiment`).
// ---------------------------------------------------------------------------

/// Relative distance `|r − round(r)| / r` below which a ratio of times `r`
/// (`duration / T_out`, `T_out / T_in`) counts as a whole number of steps.
///
/// Accepts binary rounding (`1.4 / 0.2` is `6.999999999999999`), refuses real
/// fractions, for runs under a million steps.
pub const WHOLE_STEPS_REL: f64 = 1e-9;
