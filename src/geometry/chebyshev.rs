//! §2.2: the Chebyshev centre of a Voronoi cell, the target of each agent,
//! by linear programming, made unique.
//!
//! $$ (c^\star, r^\star) \in \arg\max\_{c \in \mathbb{R}^2,\ r \ge 0} \\; r
//!    \quad \text{s.t.} \quad h\_j^\top c + r \\|h\_j\\|\_2 \le \theta\_j,
//!    \quad j = 1, \dots, s $$
//!
//! The maximiser `c*` is not always unique (`docs/errata.md#e13`): in a
//! rectangle longer than it is wide, every point of a segment is the centre of a
//! largest disc, and an LP solver returns some point of it that depends on
//! the solver. [`chebyshev_centre`] therefore returns the **midpoint of the
//! optimal set**
//!
//! $$ C^\star = \\{ c \mid h\_j^\top c + r^\star \\|h\_j\\|\_2 \le \theta\_j \ \forall j \\}, $$
//!
//! which is a point or a segment (it has no interior, else `r*` could grow).

use nalgebra::{DMatrix, DVector};

use super::clip::{
    bbox, bbox_diagonal, dot, halfplane_segments, norm, sub, HpOutcome, LineSegment,
};
use super::polygon::unit_rows;
use super::GeometryError;
use crate::linalg::{check_finite, check_finite_vec, check_vec_len, InputError};
use crate::prec::{
    CHEBYSHEV_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL, CHEBYSHEV_TOUCH_REL,
    CHEBYSHEV_VERTEX_BRACKET_REL, GEOM_MAX_COORD, GEOM_OFFSET_REL, GEOM_ON_LINE_REL,
};
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpError, QpStatus};

/// The Chebyshev centre and radius of a polygon, with the LP's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ChebyshevCentre {
    /// The centre: the midpoint of the optimal set when `status` is
    /// [`QpStatus::Solved`], otherwise the LP's last iterate.
    pub centre: [f64; 2],
    /// The radius `min_j (θ_j − h_jᵀ c)/‖h_j‖` of the largest disc centred
    /// at `centre` (when solved, the optimum `r*` to about
    /// [`CHEBYSHEV_BRACKET_REL`] · scale), otherwise the LP's iterate.
    pub radius: f64,
    /// The LP's outcome, mapped from clarabel. Only
    /// [`QpStatus::Solved`] makes `centre` and `radius` the optimum.
    pub status: QpStatus,
    /// The endpoints of the optimal set `C*` (equal up to rounding when the
    /// centre is unique); `centre` is their midpoint. When not solved, both
    /// are the LP's iterate.
    pub optimal_set: [[f64; 2]; 2],
    /// The centre clarabel returned (some point of `C*`).
    pub lp_centre: [f64; 2],
    /// The radius clarabel returned.
    pub lp_radius: f64,
    /// Rows `j` whose facet touches the disc:
    /// `θ_j/‖h_j‖ − n_jᵀ c − r ≤` [`CHEBYSHEV_TOUCH_REL`] · scale. Empty
    /// when not solved.
    pub touching: Vec<usize>,
}

/// The Chebyshev centre of `{x : H_W x ≤ θ}`: the centre of the largest disc
/// inside the polygon, and its radius.
///
/// Implements the LP of §2.2 (`docs/errata.md#c8`):
/// `max r` s.t. `h_jᵀ c + r ‖h_j‖₂ ≤ θ_j` for every row `j`, `r ≥ 0`,
/// solved by clarabel through [`ClarabelBackend`] with `P = 0`, each row
/// and its `θ_j` scaled by an exact power of two to a norm within `√2` of
/// one (a no-op for unit rows, see the source of `equilibration`), and, for
/// a polygon farther than [`GEOM_OFFSET_REL`] diagonals from the origin,
/// posed about the centre of its bounding box; the status
/// is mapped to [`QpStatus`] and returned, never hidden.
///
/// **Which centre.** When the LP is solved, the returned centre is the
/// midpoint of the optimal set `C*`, computed without trusting the solver's
/// point: the radius is bracketed by bisection on the emptiness of the inner
/// parallel set `{c : n_jᵀ c ≤ θ_j/‖h_j‖ − r}` (each test an exact `O(s²)`
/// line-interval computation), starting from the LP radius ±
/// [`CHEBYSHEV_LP_BRACKET_REL`] · scale, down to a bracket of
/// [`CHEBYSHEV_BRACKET_REL`] · scale; the inner set at the lower end is a
/// sliver around `C*` and its two farthest vertices are the endpoints of
/// `C*`. So a segment of centres gives its midpoint, a unique centre gives
/// itself, and the answer does not depend on which optimal point the solver
/// found. `scale` is the bounding-box diagonal of the polygon.
///
/// If the LP is not [`QpStatus::Solved`] (an empty polygon gives
/// [`QpStatus::Infeasible`], a region holding arbitrarily large discs
/// (a half-plane) [`QpStatus::Unbounded`], a numerical failure its own status), the LP's
/// iterate is returned with that status and no refinement.
///
/// # Errors
/// [`GeometryError::Input`] for a wrong shape or a non-finite entry,
/// [`GeometryError::ZeroRow`] for a zero row of `H_W`,
/// [`InputError::OutOfRange`] for a row farther than [`GEOM_MAX_COORD`]
/// from the origin (where clarabel and [`chebyshev_centre_fast`] were
/// measured to disagree), [`GeometryError::Lp`]
/// if clarabel refuses the problem;
/// when solved, [`GeometryError::Unbounded`] if the optimal set is
/// unbounded (an infinite strip), [`GeometryError::ZeroArea`] if the
/// optimal radius is zero (a degenerate polygon), [`GeometryError::Empty`]
/// if the polygon is found empty in spite of the solver's claim.
///
/// # Example
/// ```
/// use ccmpc::geometry::{chebyshev_centre, ConvexPolygon};
/// use ccmpc::qp::QpStatus;
/// // A 10 × 2 rectangle has a segment of centres, y = 1, 1 ≤ x ≤ 9: the
/// // midpoint (5, 1) is returned, radius 1.
/// let (H, theta) = ConvexPolygon::rectangle(0.0, 10.0, 0.0, 2.0).unwrap().halfplanes();
/// let c = chebyshev_centre(&H, &theta).unwrap();
/// assert_eq!(c.status, QpStatus::Solved);
/// assert!((c.centre[0] - 5.0).abs() < 1e-9 && (c.centre[1] - 1.0).abs() < 1e-9);
/// assert!((c.radius - 1.0).abs() < 1e-9);
/// ```
pub fn chebyshev_centre(
    H_W: &DMatrix<f64>,
    theta: &DVector<f64>,
) -> Result<ChebyshevCentre, GeometryError> {
    if H_W.ncols() != 2 {
        return Err(InputError::Shape {
            name: "H_W".to_owned(),
            rows: H_W.nrows(),
            cols: H_W.ncols(),
            expected_rows: H_W.nrows(),
            expected_cols: 2,
        }
        .into());
    }
    check_vec_len("theta", theta, H_W.nrows())?;
    check_finite("H_W", H_W)?;
    check_finite_vec("theta", theta)?;
    let (normals, offsets) = unit_rows(H_W, theta)?;
    let frame = lp_frame(&normals, &offsets)?;
    let p0 = frame.unwrap_or([0.0, 0.0]);

    // The LP in the form min ½ xᵀPx + qᵀx s.t. Gx ≤ h, x = (c_x, c_y, r).
    let s = H_W.nrows();
    let mut G = DMatrix::zeros(s + 1, 3);
    let mut h = DVector::zeros(s + 1);
    for j in 0..s {
        let f = equilibration(H_W[(j, 0)].hypot(H_W[(j, 1)]));
        let (hx, hy) = (H_W[(j, 0)] * f.0 * f.1, H_W[(j, 1)] * f.0 * f.1);
        G[(j, 0)] = hx;
        G[(j, 1)] = hy;
        G[(j, 2)] = hx.hypot(hy);
        h[j] = match frame {
            None => theta[j] * f.0 * f.1,
            Some(p) => (theta[j] - H_W[(j, 0)] * p[0] - H_W[(j, 1)] * p[1]) * f.0 * f.1,
        };
    }
    G[(s, 2)] = -1.0; // −r ≤ 0
    let qp = DenseQp {
        P: DMatrix::zeros(3, 3),
        q: DVector::from_vec(vec![0.0, 0.0, -1.0]),
        G,
        h,
    };
    let sol = ClarabelBackend::default().solve(&qp).map_err(|e| match e {
        QpError::Input(i) => GeometryError::Input(i),
        other => GeometryError::Lp(other),
    })?;
    let lp_centre = [sol.x[0] + p0[0], sol.x[1] + p0[1]];
    let lp_radius = sol.x[2];
    let mut out = ChebyshevCentre {
        centre: lp_centre,
        radius: lp_radius,
        status: sol.status,
        optimal_set: [lp_centre, lp_centre],
        lp_centre,
        lp_radius,
        touching: Vec::new(),
    };
    if sol.status != QpStatus::Solved {
        return Ok(out);
    }
    refine(&normals, &offsets, &[CHEBYSHEV_LP_BRACKET_REL], &mut out)?;
    Ok(out)
}

/// The exact scale factor `2^{−e} = f.0 · f.1` of a row of norm `len > 0`
/// for the LP of [`chebyshev_centre`], `e = round(log₂ len)`, so that the
/// scaled row has a norm in `[2^{−1/2}, 2^{1/2}]`.
///
/// clarabel's tolerances are absolute, so rows of very different norms
/// (measured: norms spread over a factor 20 with coordinates near 10⁵)
/// made it stop short (almost solved, insufficient progress) where the
/// exact route of [`chebyshev_centre_fast`] solves. A power of two scales
/// without rounding, and `e = 0` for every row within a factor `√2` of
/// unit length: the rows of every [`super::ConvexPolygon`] (unit normals),
/// so the LP the crate poses for its polygons, the paper's run included,
/// is bit for bit the unscaled one. Two factors keep each power of two in
/// the range of `f64` for any positive finite `len`.
fn equilibration(len: f64) -> (f64, f64) {
    // |log₂ len| ≤ 1075 for positive finite len: the cast is exact.
    #[allow(clippy::cast_possible_truncation)]
    let e = len.log2().round() as i32;
    (2f64.powi(-(e / 2)), 2f64.powi(-(e - e / 2)))
}

/// Refuses a row at distance `|θ_j| / ‖h_j‖₂` from the origin beyond
/// [`GEOM_MAX_COORD`] (where the clarabel route was measured to stop short
/// of the exact one), and returns the frame the clarabel LP is posed in:
/// `None` (the data as given) for a polygon within [`GEOM_OFFSET_REL`]
/// times its bounding-box diagonal of the origin, every polygon of the
/// crate's own regions and cells in practice; otherwise the centre `p₀` of
/// its bounding box, the LP then being posed in `x − p₀`. An empty or
/// unbounded set has no size and is posed as given.
fn lp_frame(normals: &[[f64; 2]], offsets: &[f64]) -> Result<Option<[f64; 2]>, InputError> {
    let Some((j, far)) = offsets
        .iter()
        .map(|o| o.abs())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return Ok(None);
    };
    if far > GEOM_MAX_COORD {
        return Err(InputError::OutOfRange {
            name: format!("|theta[{j}]| / ‖H_W[{j}]‖₂"),
            value: far,
            expected: format!("[0, {GEOM_MAX_COORD:e}] (prec::GEOM_MAX_COORD)"),
        });
    }
    let mut seg: Vec<LineSegment> = Vec::with_capacity(normals.len());
    if halfplane_segments(normals, offsets, 0.0, &mut seg) == HpOutcome::Bounded {
        let ends: Vec<[f64; 2]> = seg.iter().flat_map(|s| [s.start, s.end]).collect();
        if let Some((lo, hi)) = bbox(&ends) {
            if far > GEOM_OFFSET_REL * (hi[0] - lo[0]).hypot(hi[1] - lo[1]) {
                return Ok(Some([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])]));
            }
        }
    }
    Ok(None)
}

/// Largest number of rows for which [`chebyshev_centre_fast`] enumerates
/// facet triples (`O(s⁴)`); above it the clarabel route is used.
pub const FAST_ROUTE_MAX_ROWS: usize = 24;

/// The Chebyshev centre of `{x : H_W x ≤ θ}` as [`chebyshev_centre`] defines
/// it (the midpoint of the optimal set), with the LP solved exactly by
/// enumerating facet triples instead of by clarabel.
///
/// The LP `max r` s.t. `n_jᵀ c + r ≤ o_j` (unit normals `n_j`, offsets
/// `o_j = θ_j/‖h_j‖`) over a bounded polygon of positive area is a bounded
/// three-variable LP whose optimum has `r* > 0`, so `r ≥ 0` is inactive there
/// and an optimal vertex is the solution of three active facet rows:
///
/// $$ r^\star = \max \\{\\, r : n_k^\top c + r = o_k \\ (k = a, b, c),
///    \\ n_j^\top c + r \le o_j \\ \forall j \\,\\} $$
///
/// over the triples `a < b < c` with an invertible system (`O(s⁴)` in all).
/// That radius replaces clarabel's in the same refinement, so the centre
/// is defined exactly as in [`chebyshev_centre`]; being exact to rounding,
/// it starts the bisection from a bracket of the final width
/// ([`CHEBYSHEV_VERTEX_BRACKET_REL`] on either side, widened to
/// [`CHEBYSHEV_LP_BRACKET_REL`], then to `[0, scale]`, where that does not
/// bracket), so that a centre costs 4 emptiness tests instead of about
/// 29. Whenever the enumeration
/// cannot decide (a polygon that is empty, unbounded, of zero area, with
/// more than [`FAST_ROUTE_MAX_ROWS`] rows, or no feasible triple), the
/// clarabel route is called instead, so the outcome and the statuses are
/// those of [`chebyshev_centre`]. `lp_centre`, `lp_radius` hold the optimal
/// vertex of the enumeration.
///
/// # Errors
/// As [`chebyshev_centre`].
///
/// # Example
/// ```
/// use ccmpc::geometry::chebyshev::chebyshev_centre_fast;
/// use ccmpc::geometry::ConvexPolygon;
/// use ccmpc::qp::QpStatus;
/// let (H, theta) = ConvexPolygon::rectangle(0.0, 10.0, 0.0, 2.0).unwrap().halfplanes();
/// let c = chebyshev_centre_fast(&H, &theta).unwrap();
/// assert_eq!(c.status, QpStatus::Solved);
/// assert!((c.centre[0] - 5.0).abs() < 1e-9 && (c.centre[1] - 1.0).abs() < 1e-9);
/// assert!((c.radius - 1.0).abs() < 1e-9);
/// ```
pub fn chebyshev_centre_fast(
    H_W: &DMatrix<f64>,
    theta: &DVector<f64>,
) -> Result<ChebyshevCentre, GeometryError> {
    if H_W.ncols() != 2 || theta.len() != H_W.nrows() || H_W.nrows() > FAST_ROUTE_MAX_ROWS {
        return chebyshev_centre(H_W, theta);
    }
    check_finite("H_W", H_W)?;
    check_finite_vec("theta", theta)?;
    let (normals, offsets) = unit_rows(H_W, theta)?;
    lp_frame(&normals, &offsets)?;
    // Bounded and non-empty, decided exactly by the polygon's edges.
    let mut seg: Vec<LineSegment> = Vec::with_capacity(normals.len());
    if matches!(
        halfplane_segments(&normals, &offsets, 0.0, &mut seg),
        HpOutcome::Unbounded
    ) || seg.is_empty()
    {
        return chebyshev_centre(H_W, theta);
    }
    let ends: Vec<[f64; 2]> = seg.iter().flat_map(|s| [s.start, s.end]).collect();
    let scale = bbox_diagonal(&ends);
    let Some((c, r)) = best_vertex(&normals, &offsets, scale) else {
        return chebyshev_centre(H_W, theta);
    };
    if r <= GEOM_ON_LINE_REL * scale {
        return chebyshev_centre(H_W, theta);
    }
    let mut out = ChebyshevCentre {
        centre: c,
        radius: r,
        status: QpStatus::Solved,
        optimal_set: [c, c],
        lp_centre: c,
        lp_radius: r,
        touching: Vec::new(),
    };
    // The vertex's radius is exact to a few `ε · scale`: a bracket of the
    // final width around it needs no bisection; clarabel's margin, then
    // `[0, scale]`, if it does not bracket.
    refine(
        &normals,
        &offsets,
        &[CHEBYSHEV_VERTEX_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL],
        &mut out,
    )?;
    Ok(out)
}

/// The vertex of largest radius of the LP of [`chebyshev_centre_fast`]:
/// every triple of rows with an invertible system, kept when feasible to
/// [`CHEBYSHEV_TOUCH_REL`] · `scale` (the refinement then brackets the
/// radius exactly).
fn best_vertex(normals: &[[f64; 2]], offsets: &[f64], scale: f64) -> Option<([f64; 2], f64)> {
    let s = normals.len();
    let tol = CHEBYSHEV_TOUCH_REL * scale;
    let mut best: Option<([f64; 2], f64)> = None;
    for a in 0..s {
        for b in a + 1..s {
            for c in b + 1..s {
                // Rows (n_k, 1) (x, y, r) = o_k; subtract row a to eliminate r.
                let (na, nb, nc) = (normals[a], normals[b], normals[c]);
                let m = [
                    [nb[0] - na[0], nb[1] - na[1]],
                    [nc[0] - na[0], nc[1] - na[1]],
                ];
                let rhs = [offsets[b] - offsets[a], offsets[c] - offsets[a]];
                let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
                if det.abs() <= crate::prec::GEOM_PARALLEL_SIN {
                    continue;
                }
                let x = (rhs[0] * m[1][1] - rhs[1] * m[0][1]) / det;
                let y = (m[0][0] * rhs[1] - m[1][0] * rhs[0]) / det;
                let r = offsets[a] - (na[0] * x + na[1] * y);
                if best.is_some_and(|(_, rb)| r <= rb) || r < 0.0 {
                    continue;
                }
                let feasible = (0..s).all(|k| dot(normals[k], [x, y]) + r <= offsets[k] + tol);
                if feasible {
                    best = Some(([x, y], r));
                }
            }
        }
    }
    best
}

/// The most halvings of [`refine`]'s bisection.
const BISECTION_CAP: usize = 200;

/// Midpoint of the optimal set, by bisection on the radius (see
/// [`chebyshev_centre`]), from a bracket around `out.lp_radius`: each end
/// is the first of `margins` (relative half-widths, narrowest first) at
/// which it brackets the optimum (the inner set non-empty at the lower
/// end, empty at the upper), else `0` or `scale`. Returns the number of
/// emptiness tests it made.
///
/// The bisection halves the bracket down to `CHEBYSHEV_BRACKET_REL ·
/// scale`, at most 44 halvings from a bracket of the size, and makes at
/// most [`BISECTION_CAP`] passes: for a cell smaller than about
/// `2.5e-311` the width underflows to 0 and the bracket stops shrinking
/// once it is one float wide (the midpoint rounds to an end), so only the
/// cap ends it.
fn refine(
    normals: &[[f64; 2]],
    offsets: &[f64],
    margins: &[f64],
    out: &mut ChebyshevCentre,
) -> Result<usize, GeometryError> {
    let mut seg: Vec<LineSegment> = Vec::with_capacity(normals.len());
    let tests = std::cell::Cell::new(0);
    let nonempty = |r: f64, seg: &mut Vec<LineSegment>| -> Result<bool, GeometryError> {
        tests.set(tests.get() + 1);
        match halfplane_segments(normals, offsets, r, seg) {
            HpOutcome::Unbounded => Err(GeometryError::Unbounded),
            HpOutcome::Bounded => Ok(!seg.is_empty()),
        }
    };
    if !nonempty(0.0, &mut seg)? {
        return Err(GeometryError::Empty);
    }
    let ends: Vec<[f64; 2]> = seg.iter().flat_map(|s| [s.start, s.end]).collect();
    let scale = bbox_diagonal(&ends);
    let mut lo = 0.0;
    for rel in margins {
        let guess = (out.lp_radius - rel * scale).max(0.0);
        if nonempty(guess, &mut seg)? {
            lo = guess;
            break;
        }
    }
    // The inradius is at most half the diameter, which is at most the
    // bounding-box diagonal.
    let mut hi = scale;
    for rel in margins {
        let guess = out.lp_radius.max(0.0) + rel * scale;
        if !nonempty(guess, &mut seg)? {
            hi = guess;
            break;
        }
    }
    let width = CHEBYSHEV_BRACKET_REL * scale;
    let mut steps = 0;
    while hi - lo > width && steps < BISECTION_CAP {
        let mid = 0.5 * (lo + hi);
        if nonempty(mid, &mut seg)? {
            lo = mid;
        } else {
            hi = mid;
        }
        steps += 1;
    }
    if lo <= GEOM_ON_LINE_REL * scale {
        return Err(GeometryError::ZeroArea {
            area: 0.0,
            tolerance: crate::prec::GEOM_AREA_REL * scale * scale,
        });
    }
    nonempty(lo, &mut seg)?;
    // The two farthest vertices of the sliver are the ends of C*.
    let mut best = (0.0, seg[0].start, seg[0].start);
    let pts: Vec<[f64; 2]> = seg.iter().flat_map(|s| [s.start, s.end]).collect();
    for (a, p) in pts.iter().enumerate() {
        for q in &pts[a + 1..] {
            let d = norm(sub(*p, *q));
            if d > best.0 {
                best = (d, *p, *q);
            }
        }
    }
    // Order the endpoints lexicographically so that the output does not
    // depend on the order of the rows.
    let (mut e0, mut e1) = (best.1, best.2);
    if (e1[0], e1[1]) < (e0[0], e0[1]) {
        std::mem::swap(&mut e0, &mut e1);
    }
    let c = [0.5 * (e0[0] + e1[0]), 0.5 * (e0[1] + e1[1])];
    let slack = |j: usize| offsets[j] - dot(normals[j], c);
    let radius = (0..normals.len()).map(slack).fold(f64::INFINITY, f64::min);
    let touch = CHEBYSHEV_TOUCH_REL * scale;
    out.touching = (0..normals.len())
        .filter(|&j| slack(j) - radius <= touch)
        .collect();
    out.centre = c;
    out.radius = radius;
    out.optimal_set = [e0, e1];
    Ok(tests.get())
}

#[cfg(test)]
#[path = "chebyshev_tests.rs"]
mod tests;
