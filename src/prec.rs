//! Tolerances, in one place, each with the reason for its value.
//!
//! Every numerical judgement the crate makes at run time (is this matrix
//! symmetric, is this Riccati solution converged, is this polygon convex)
//! uses a constant from this module, so that a reader can audit them
//! together. Test-only tolerances live beside the tests that use them and
//! say why there.

/// Relative asymmetry `‖S − Sᵀ‖_max / max(1, ‖S‖_max)` accepted for a
/// matrix that must be symmetric (a covariance or a weight).
///
/// Covariances assembled by products such as `A Σ Aᵀ` are symmetric only up
/// to rounding, a few units of `f64::EPSILON` times the entries' size; a
/// user's hand-written matrix is either exactly symmetric or wrong by far
/// more than this.
pub const SYMMETRY_REL: f64 = 1e-10;

/// Relative residual `‖R(P)‖_F / max(1, ‖P‖_F)` up to which (inclusive) a solution of a
/// discrete algebraic Riccati equation is accepted.
///
/// The doubling iteration converges quadratically and stops at rounding
/// level, about `1e-14` relative for the well-conditioned problems of the
/// paper; `1e-10` leaves four orders of margin for harder user data while
/// still rejecting a non-converged iterate.
pub const DARE_RESIDUAL_REL: f64 = 1e-10;

/// Safety factor `c` in the positive-definiteness certificate
/// `λ_min(S) > c · dim · ε · ‖S‖₂`.
///
/// A backward-stable Cholesky factorisation or symmetric eigensolver returns
/// the exact answer for a matrix within `p(dim) · ε · ‖S‖₂` of `S` (Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., Thm. 10.3 and
/// §10.1.1, with `p` linear for the eigenvalue bound); a smallest eigenvalue
/// above that perturbation radius therefore cannot be an artefact of
/// rounding. The factor 16 covers the constants in those bounds.
pub const PD_MARGIN_FACTOR: f64 = 16.0;

/// Relative tolerance for a rank decision (controllability, observability):
/// a singular value `σ_i ≤ RANK_REL · σ_max` counts as zero.
///
/// `1e-10` is far above rounding in the Krylov matrices of the small models
/// this crate targets (`n ≤ 20`) and far below any physically meaningful
/// loss of controllability.
pub const RANK_REL: f64 = 1e-10;

/// Largest spectral radius of `A_L = A − L C` accepted as stable.
///
/// A radius within `1e-9` of one is numerically indistinguishable from a
/// marginally stable observer, whose error covariance does not converge.
pub const STABILITY_MARGIN: f64 = 1.0 - 1e-9;

// ---------------------------------------------------------------------------
// Quadrotor simulation (src/sim)
// ---------------------------------------------------------------------------

/// Smallest `cos φ cos θ` for which the §4.3 thrust law
/// `F = m(g + K₃ v_z + K₄(z_ref − z)) / (cos φ cos θ)` is evaluated.
///
/// Below `0.05` (a tilt beyond about 87°) the law asks for more than twenty
/// times the hover thrust, which no quadrotor delivers, and the model is
/// close to the Euler-angle singularity `cos θ = 0`; at zero or below the
/// vehicle is on its side or inverted and the division flips the thrust's
/// sign. The §4 references are saturated at ±30°, where the product is at
/// least `cos² 30° = 0.75`, so the guard only trips for a user's wider limits
/// or a diverging simulation.
pub const THRUST_TILT_COS_MIN: f64 = 0.05;

// ---------------------------------------------------------------------------
// Model, observer, Riccati and Stein equations (eq01–eq05, Proposition 1).
// ---------------------------------------------------------------------------

/// Relative residual `‖X − A X Aᵀ − Q‖_F / max(1, ‖X‖_F)` below which a
/// solution of the Stein equation is accepted.
///
/// Smith's doubling sums `Σ_j A^j Q A^{jᵀ}` in `log₂` steps; each step is a
/// couple of products whose rounding is a few `ε ‖X‖`, so the residual of a
/// converged iterate is about `1e-15` relative. `1e-10` rejects a truncated
/// series (a spectral radius so close to one that the iteration cap is hit)
/// while leaving margin for ill-conditioned user data.
pub const STEIN_RESIDUAL_REL: f64 = 1e-10;

/// Relative change `‖X_{k+1} − X_k‖_F / ‖X_{k+1}‖_F` at which the doubling
/// iterations (Riccati and Stein) stop.
///
/// Both converge quadratically, so once the change is at rounding level
/// (a few `ε`) one more step adds nothing; `1e-15` is about `4.5 ε`. The
/// accepted answer is judged by its residual, not by this.
pub const DOUBLING_STEP_REL: f64 = 1e-15;

/// Maximum number of doubling steps (Riccati and Stein).
///
/// After `k` steps the doubling iterations have summed `2^k` terms of a series
/// whose ratio is `ρ²` (`ρ` the spectral radius of the closed loop); `2^64`
/// terms exhaust any `ρ ≤` [`STABILITY_MARGIN`], so hitting the cap means
/// the problem has no stabilising solution.
pub const DOUBLING_MAX_ITER: usize = 64;

// Geometry: polygons, Voronoi cells (eq. 6) and Chebyshev centres.
//
// Every geometric tolerance is relative to a length scale of the problem,
// the diagonal of the bounding box of the region `W` (or of the polygon at
// hand), so that the same decisions are taken in metres or in kilometres.
// ---------------------------------------------------------------------------

/// Smallest signed distance, relative to the polygon's scale, of a vertex
/// from the line through its two neighbours for the vertex to count as a
/// strict (convex) corner.
///
/// A vertex closer to that line than `1e-10 · scale` is rejected as
/// collinear (it would give two rows of `H x ≤ θ` for one facet), one on
/// the wrong side by more than that as reflex (the polygon is not convex).
/// Vertices typed by hand or computed with `cos`/`sin` are exact to a few
/// `1e-16 · scale`; `1e-10` leaves six orders of margin for rounding while
/// a genuine corner or dent of a deployment region is many orders larger.
pub const GEOM_CONVEXITY_REL: f64 = 1e-10;

/// Area, relative to `scale²`, below which a polygon or a Voronoi cell
/// counts as having zero area.
///
/// Clipping rounds vertices by a few `ε · scale`, so a degenerate cell comes
/// out with an area of the order of `ε · scale²` rather than zero; `1e-12`
/// is four orders above that and far below any cell an agent can occupy.
pub const GEOM_AREA_REL: f64 = 1e-12;

/// Distance, relative to the scale, within which a vertex counts as lying
/// on a clipping line (neither kept as strictly inside nor cut off).
///
/// A vertex computed as the intersection of two lines is exact to a few
/// `ε · scale / sin φ`, `φ` the angle between the lines; `1e-12 · scale`
/// (about 4500 `ε`) covers angles down to about a milliradian, and a piece
/// of cell thinner than this is below any physical meaning.
pub const GEOM_ON_LINE_REL: f64 = 1e-12;

/// Distance, relative to the scale, below which two consecutive vertices of
/// a clipped cell are merged into one (the edge between them has no
/// length).
///
/// Same reasoning as [`GEOM_ON_LINE_REL`]: a cell edge shorter than
/// `1e-12 · scale` is rounding, and keeping it would give a row of
/// `H x ≤ θ` whose facet has no length (a redundant row).
pub const GEOM_MERGE_REL: f64 = 1e-12;

/// Distance between two agents, relative to the scale of `W`, below which
/// they count as coincident and their bisector as undefined.
///
/// The unit normal of the bisector of agents `d` apart has a relative
/// rounding error of about `ε · scale / d`; at `d = 1e-9 · scale` that is
/// `2e-7`, the largest error worth calling a bisector. Physically two
/// agents `1e-9 · 20 m = 2e-8 m` apart are at the same place.
pub const GEOM_COINCIDENT_REL: f64 = 1e-9;

/// Largest magnitude of a polygon's coordinates, and of a row's distance
/// `|θ_j| / ‖h_j‖₂` from the origin in the Chebyshev LP, in the length unit
/// (m in §4): larger ones are refused with
/// [`InputError::OutOfRange`](crate::linalg::InputError::OutOfRange), by
/// [`ConvexPolygon`](crate::geometry::ConvexPolygon)'s constructors and by
/// both Chebyshev routes.
///
/// clarabel's tolerances are absolute, so its Chebyshev LP degrades with
/// the magnitude of the data while the exact route of
/// [`chebyshev_centre_fast`](crate::geometry::chebyshev::chebyshev_centre_fast)
/// does not: measured on a quadrilateral of size `k` at the origin, clarabel
/// stops short from `k = 10⁹` (insufficient progress) and calls the LP
/// unbounded from `k = 10¹³`, where the exact route solves. `10⁶` m is five
/// orders beyond the 20 m region of §4; the test
/// `library_inputs::the_two_chebyshev_routes_agree_within_the_admitted_range`
/// samples the admitted range.
pub const GEOM_MAX_COORD: f64 = 1e6;

/// Distance `|θ_j| / ‖h_j‖₂` of a row from the origin, relative to the
/// bounding-box diagonal of the polygon, beyond which the clarabel route of
/// [`chebyshev_centre`](crate::geometry::chebyshev_centre) poses its LP
/// about the centre of the polygon's bounding box instead of the origin.
///
/// Measured on 8000 seeded random polygons (diagonals `10⁻³ … 10⁹`,
/// translations `1 … 10⁶`): posed about the origin, clarabel gave almost
/// solved or insufficient progress, where the exact route solved, only for
/// polygons whose diagonal was below `1.6 · 10⁻⁵` times their distance from
/// the origin; `10³` leaves almost two orders of margin, and no polygon of
/// the §4 region (a diagonal of at least 3 cm) is moved, so the paper's LPs
/// are posed as before.
pub const GEOM_OFFSET_REL: f64 = 1e3;

/// Distance outside `W`, relative to its scale, that an agent may have and
/// still count as inside (an agent on the boundary is inside).
///
/// An agent placed on the boundary by computation (a projection, a
/// simulator clamp) is off it by rounding, a few `ε · scale`; `1e-9` accepts
/// that, and rejects any agent that is really outside.
pub const GEOM_CONTAINS_REL: f64 = 1e-9;

/// `|sin φ|` below which two unit normals count as parallel when lines are
/// intersected in [`ConvexPolygon::from_halfplanes`](crate::geometry::polygon::ConvexPolygon::from_halfplanes)
/// and in the Chebyshev refinement.
///
/// Two lines at an angle `φ` intersect at a point whose position has a
/// rounding error of about `ε / |sin φ|` relative; below `1e-14` that error
/// is of order one, so the intersection carries no information and the
/// lines are treated as parallel (which they are, to rounding).
pub const GEOM_PARALLEL_SIN: f64 = 1e-14;

/// Difference of offsets, relative to the tightest offset's magnitude,
/// within which unit rows that are parallel (to [`GEOM_PARALLEL_SIN`]) and
/// face the same way count as one half-plane given more than once, in
/// [`ConvexPolygon::from_halfplanes`](crate::geometry::polygon::ConvexPolygon::from_halfplanes)
/// and in the Chebyshev refinement; the lowest-index such row is kept.
///
/// A row `(h, θ)` and a scaled copy `(c h, c θ)` normalise to offsets
/// `θ / ‖h‖₂` that differ by the rounding of the product, the norm and the
/// quotient, a few `ε` relative to `|θ|` (about `1e-15`), whatever `c`;
/// `1e-12` leaves three orders for rows that went through a few more
/// operations. It is the relative size of [`GEOM_ON_LINE_REL`]: for a
/// polygon within a few scales of the origin (`|θ| ≲ scale`) keeping the
/// lowest-index row rather than the tightest moves the facet by less than
/// the clipping code's "on the line" distance; far from the origin it
/// moves it by less than `4500 ε` times the coordinates, the size of their
/// own rounding. Offsets further apart are distinct lines, and the tighter
/// row is kept.
pub const GEOM_REPEAT_REL: f64 = 1e-12;

/// Width of the final bracket on the Chebyshev radius, relative to the
/// scale, in the refinement that makes the centre unique (see
/// [`chebyshev_centre`](crate::geometry::chebyshev::chebyshev_centre)).
///
/// The radius is bracketed by testing whether the inner parallel set
/// `{c : h_jᵀ c ≤ θ_j − r}` is empty; that test is exact to a few
/// `ε · scale`, so a bracket of `1e-13 · scale` is as fine as the test can
/// resolve while the bisection stays at about 25 steps from the LP's
/// `1e-6` start.
pub const CHEBYSHEV_BRACKET_REL: f64 = 1e-13;

/// Half-width of the bracket around the LP radius, relative to the scale,
/// from which the refinement starts.
///
/// clarabel's default feasibility and gap tolerances are `1e-8`
/// (relative), so its radius is within a few `1e-8 · scale` of the optimum;
/// `1e-6` is two orders wider. If the bracket turns out not to bracket, the
/// refinement falls back to `[0, scale]`.
pub const CHEBYSHEV_LP_BRACKET_REL: f64 = 1e-6;

/// Half-width of the bracket around the radius of the vertex enumeration
/// ([`chebyshev_centre_fast`](crate::geometry::chebyshev::chebyshev_centre_fast)),
/// relative to the scale, from which its refinement starts: 0.4 of
/// [`CHEBYSHEV_BRACKET_REL`], so that the whole bracket is narrower than
/// the final width even after rounding.
///
/// The vertex's radius solves three facet equations, exact to a few
/// `ε · scale`, and the emptiness test is exact to a few `ε · scale` too,
/// so a bracket of `0.8 ·` the final width around it brackets the optimum
/// and needs no bisection. If it does not bracket, the refinement widens it
/// to [`CHEBYSHEV_LP_BRACKET_REL`], then to `[0, scale]`.
pub const CHEBYSHEV_VERTEX_BRACKET_REL: f64 = 0.4 * CHEBYSHEV_BRACKET_REL;

/// Slack, relative to the scale, below which a facet counts as touching
/// the Chebyshev disc (reported in `ChebyshevCentre::touching`).
///
/// The refined centre is exact to about `1e-12 · scale` (the bracket of
/// [`CHEBYSHEV_BRACKET_REL`] divided by the sine of the angles at the
/// optimum); `1e-9` is well above that and far below any gap between a
/// disc and a facet that is not touching it in a cell of meaningful shape.
pub const CHEBYSHEV_TOUCH_REL: f64 = 1e-9;

// QP: the dual active-set back end (`crate::qp::active_set`).
// ---------------------------------------------------------------------------

/// Relative violation above which the active-set solver counts a
/// constraint `g_iᵀ x ≤ h_i` as violated: `g_iᵀ x − h_i > tol · s_i` with
/// the scale `s_i = 1 + |h_i| + ‖g_i‖₁ ‖x‖_∞`.
///
/// `s_i` bounds the magnitudes summed in `g_iᵀ x − h_i`, whose rounding
/// error is at most about `n · ε · s_i ≈ 7e-15 · s_i` for `n = 30`; `1e-12`
/// is two orders above that, so rounding never makes a satisfied
/// constraint look violated, and three below the `1e-9` a KKT check of
/// the answer demands.
pub const ACTIVE_SET_FEASIBILITY_REL: f64 = 1e-12;

/// Relative size `‖d₂‖ ≤ tol · ‖d‖` below which a constraint normal counts
/// as linearly dependent on the active normals in the Goldfarb–Idnani
/// method (`d = Jᵀ n⁺`, `d₂` its part outside the active span).
///
/// For an exactly dependent normal (a duplicated row, a vertex with more
/// than `n` tight constraints) rounding leaves `‖d₂‖ / ‖d‖` at a few
/// `ε · κ(L)`, about `1e-13` for a Hessian of condition `1e6`. Rows that
/// differ by `1e-9` are independent and stay so (ratio about `1e-9`), at
/// the price of an `R` with condition about `1e9`.
pub const ACTIVE_SET_DEPENDENCE_REL: f64 = 1e-11;

/// The largest [`ACTIVE_SET_DEPENDENCE_REL`] a user may set
/// (`ActiveSetSettings::dependence_tol`). A normal within `tol` (relative)
/// of the active span is treated as in it, so a verdict of infeasibility
/// holds for the rows with `g_p` moved by up to `tol ‖g_p‖` in the metric
/// of `P`, and a step the method takes as dependent ignores a primal part
/// of up to that size. At `10⁻⁶` both are a part in a million; far above
/// it the method treats rows at visible angles as parallel: at `0.5` it
/// reported a feasible QP (rows 22° from opposite) Infeasible and at `0.9`
/// it cycled (`a_dependence_tolerance_far_above_rounding_misreads_rows`
/// in the back end's tests).
pub const ACTIVE_SET_DEPENDENCE_MAX: f64 = 1e-6;

/// Relative stationarity residual `‖P x + q + Gᵀ z‖_∞ / (1 + ‖q‖_∞ +
/// ‖P x‖_∞ + ‖Gᵀ z‖_∞)` above which the active-set solver refuses to call
/// its answer solved and reports a numerical error.
///
/// The factor updates are backward stable, so a healthy solve ends near
/// `1e-15`; `1e-10` flags a real loss of accuracy while staying below the
/// `1e-9` of the crate's KKT check.
pub const ACTIVE_SET_STATIONARITY_REL: f64 = 1e-10;

// ---------------------------------------------------------------------------
// Exact soft constraints (`crate::ext_soft_constraints`, beyond the paper).
// ---------------------------------------------------------------------------

/// Largest scaled KKT residual ([`crate::qp::kkt::KktReport::max`]) of a
/// hard QP's solution whose multipliers
/// [`crate::ext_soft_constraints::multiplier_norm`] accepts as `λ*`.
///
/// The multipliers only choose the L1 weight `ρ`, which is set above them
/// with a margin (a factor of ten for the default); multipliers right to
/// a part in a million are ample for that. clarabel at its default
/// tolerances (`1e-8`) ends well below it, the active-set back end near
/// `1e-15`; an answer above it is not an optimum whose multipliers mean
/// anything.
pub const SOFT_MULTIPLIER_KKT_REL: f64 = 1e-6;

// ---------------------------------------------------------------------------
// Tightening policies (ext_tightening, an extension beyond the paper).
// ---------------------------------------------------------------------------

/// Slack `h_i − G_i U*` (in the units of the row: metres for the cell rows
/// of §4) at or below which a cell row counts as active at a QP solution,
/// for the iterative risk allocation.
///
/// clarabel stops at a primal residual of about `1e-8` (its default
/// `eps_abs`), so an active row's slack at its solution is of that order; the
/// dual active set makes it exactly zero; `1e-6` m is two orders above that
/// and far below the metres of a cell. A row misclassified either way only
/// receives or gives up some risk: the budget `Σ δ ≤ 1 − P`, and with it
/// the guarantee, does not depend on this tolerance.
pub const ACTIVE_ROW_SLACK: f64 = 1e-6;

// ---------------------------------------------------------------------------
// Scenarios (`crate::experiment`).
// ---------------------------------------------------------------------------

/// Relative distance `|r − round(r)| / r` below which a ratio of times `r`
/// (`duration / T_out`, `T_out / T_in`) counts as a whole number of steps.
///
/// Times written in decimal are not exact in binary: `0.2 · 7` is
/// `1.4000000000000001` and `1.4 / 0.2` is `6.999999999999999`, off by a
/// few `ε · r`; `1e-9` accepts that, and refuses any time that is really
/// not a whole number of steps (`1.05 s` of `0.2 s` steps is off by `0.25`
/// steps), for any run shorter than a million steps.
pub const WHOLE_STEPS_REL: f64 = 1e-9;
