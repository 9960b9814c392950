//! §2.2: the Chebyshev centre of a Voronoi cell (each agent's target), by
//! LP, made unique.
//!
//! $$ (c^\star, r^\star) \in \arg\max\_{c \in \mathbb{R}^2,\ r \ge 0} \\; r
//!    \quad \text{s.t.} \quad h\_j^\top c + r \\|h\_j\\|\_2 \le \theta\_j,
//!    \quad j = 1, \dots, s $$
//!
//! The maximiser `c*` need not be unique (`docs/errata.md#e13`), so
//! [`chebyshev_centre`] returns the **midpoint of the optimal set**
//!
//! $$ C^\star = \\{ c \mid h\_j^\top c + r^\star \\|h\_j\\|\_2 \le \theta\_j \ \forall j \\}, $$
//!
//! a point or a segment.

use nalgebra::{DMatrix, DVector};

use super::clip::{
    bbox, bbox_diagonal, dot, halfplane_segments, norm, sub, HpOutcome, LineSegment,
};
use super::polygon::unit_rows;
use super::GeometryError;
use crate::linalg::{check_finite, check_finite_vec, check_vec_len, InputError, Num};
use crate::prec::{
    CHEBYSHEV_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL, CHEBYSHEV_TOUCH_REL,
    CHEBYSHEV_VERTEX_BRACKET_REL, GEOM_MAX_COORD, GEOM_OFFSET_REL, GEOM_ON_LINE_REL,
};
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpError, QpStatus};

/// The Chebyshev centre and radius of a polygon, with the LP's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ChebyshevCentre {
    /// The midpoint of `C*` when solved, otherwise the LP's iterate.
    pub centre: [f64; 2],
    /// The radius `min_j (θ_j − h_jᵀ c)/‖h_j‖` of the largest disc about
    /// `centre` (`r*` to about [`CHEBYSHEV_BRACKET_REL`] · scale), or the
    /// LP's iterate when not solved.
    pub radius: f64,
    /// The LP's outcome; only [`QpStatus::Solved`] makes `centre` and
    /// `radius` the optimum.
    pub status: QpStatus,
    /// The endpoints of `C*` (equal up to rounding when the centre is
    /// unique); both the LP's iterate when not solved.
    pub optimal_set: [[f64; 2]; 2],
    /// The LP's own centre, some point of `C*` (clarabel's, or the
    /// enumeration's vertex for [`chebyshev_centre_fast`]).
    pub lp_centre: [f64; 2],
    /// The LP's own radius.
    pub lp_radius: f64,
    /// Rows `j` whose facet touches the disc:
    /// `θ_j/‖h_j‖ − n_jᵀ c − r ≤` [`CHEBYSHEV_TOUCH_REL`] · scale. Empty
    /// when not solved.
    pub touching: Vec<usize>,
}

/// Computes the Chebyshev centre of `{x : H_W x ≤ θ}`: the centre of the
/// largest disc inside the polygon, and its radius.
///
/// Solves the LP of §2.2 (`docs/errata.md#c8`), `max r` s.t.
/// `h_jᵀ c + r ‖h_j‖₂ ≤ θ_j` for every row `j`, `r ≥ 0`, by clarabel
/// ([`ClarabelBackend`]). When [`QpStatus::Solved`], the centre is the
/// midpoint of the optimal set `C*` whichever point clarabel found, the radius
/// bracketed to [`CHEBYSHEV_BRACKET_REL`] · scale (the bounding-box
/// diagonal). Otherwise the LP's iterate is returned with its status, never
/// hidden (an empty polygon gives [`QpStatus::Infeasible`], a half-plane
/// [`QpStatus::Unbounded`]).
///
/// # Errors
/// [`GeometryError::Input`]: a wrong shape, a non-finite entry, or
/// ([`InputError::OutOfRange`]) a row beyond [`GEOM_MAX_COORD`] from the
/// origin (where the two routes were measured to disagree);
/// [`GeometryError::ZeroRow`]; [`GeometryError::Lp`] if clarabel refuses the
/// problem; when solved, [`GeometryError::Unbounded`] (an infinite strip),
/// [`GeometryError::ZeroArea`] (zero optimal radius),
/// [`GeometryError::Empty`] (found empty despite the solver).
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
    // A polygon farther than GEOM_OFFSET_REL diagonals from the origin is
    // posed about the centre of its bounding box.
    let frame = lp_frame(&normals, &offsets)?;
    let p0 = frame.unwrap_or([0.0, 0.0]);

    // The LP in the form min ½ xᵀPx + qᵀx s.t. Gx ≤ h, x = (c_x, c_y, r).
    let s = H_W.nrows();
    let mut G = DMatrix::zeros(s + 1, 3);
    let mut h = DVector::zeros(s + 1);
    for j in 0..s {
        // Row and θ_j scaled by an exact power of two (a no-op for unit rows).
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
    // C*'s midpoint by bisection from lp_radius ± CHEBYSHEV_LP_BRACKET_REL · scale.
    refine(&normals, &offsets, &[CHEBYSHEV_LP_BRACKET_REL], &mut out)?;
    Ok(out)
}

/// The exact factor `2^{−e} = f.0 · f.1`, `e = round(log₂ len)`, bringing a
/// norm `len > 0` into `[2^{−1/2}, 2^{1/2}]`.
fn equilibration(len: f64) -> (f64, f64) {
    // clarabel's tolerances are absolute: rows of very different norms made
    // it stop short (docs/robustness.md#library-calls). A power of two
    // scales without rounding, and e = 0 for unit rows, so the LP of every
    // ConvexPolygon is bit for bit the unscaled one. Two factors keep each
    // power of two in f64's range.
    // |log₂ len| ≤ 1075 for positive finite len: the cast is exact.
    #[allow(clippy::cast_possible_truncation)]
    let e = len.log2().round() as i32;
    (2f64.powi(-(e / 2)), 2f64.powi(-(e - e / 2)))
}

/// Refuses a row beyond [`GEOM_MAX_COORD`]; returns the LP's frame: the
/// bounding-box centre `p₀` for a bounded polygon farther than
/// [`GEOM_OFFSET_REL`] diagonals from the origin, else `None`.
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
            expected: format!("[0, {}] (prec::GEOM_MAX_COORD)", Num(GEOM_MAX_COORD)),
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

/// The largest row count for which [`chebyshev_centre_fast`] enumerates
/// (`O(s⁴)`); above, it uses clarabel.
pub const FAST_ROUTE_MAX_ROWS: usize = 24;

/// Computes the same Chebyshev centre as [`chebyshev_centre`] (the midpoint
/// of `C*`), the LP solved exactly by enumerating facet triples.
///
/// Over a bounded polygon of positive area `r* > 0`, so an optimal vertex
/// solves three active rows (unit normals `n_j`, `o_j = θ_j/‖h_j‖`):
///
/// $$ r^\star = \max \\{\\, r : n_k^\top c + r = o_k \\ (k = a, b, c),
///    \\ n_j^\top c + r \le o_j \\ \forall j \\,\\} $$
///
/// over the triples `a < b < c` with an invertible system (`O(s⁴)`), then
/// refined as clarabel's (`docs/performance.md#centre-route`). Where it
/// cannot decide (an empty, unbounded or zero-area polygon, over
/// [`FAST_ROUTE_MAX_ROWS`] rows, no feasible triple) it calls
/// [`chebyshev_centre`]. `lp_centre`, `lp_radius` are the vertex.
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
    // final width (CHEBYSHEV_VERTEX_BRACKET_REL) around it needs no
    // bisection (4 emptiness tests, not about 29); clarabel's margin, then
    // `[0, scale]`, if it does not bracket.
    refine(
        &normals,
        &offsets,
        &[CHEBYSHEV_VERTEX_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL],
        &mut out,
    )?;
    Ok(out)
}

/// The first vertex of largest radius over the invertible row triples
/// feasible to [`CHEBYSHEV_TOUCH_REL`] · `scale`.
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

/// Sets `out` to the midpoint of `C*` by bisection on the radius; returns
/// the number of emptiness tests.
///
/// Each bracket end is the first of `margins` (relative half-widths about
/// `out.lp_radius`, narrowest first) that brackets, else `0` or `scale`; the
/// bisection stops at `CHEBYSHEV_BRACKET_REL · scale` or after
/// [`BISECTION_CAP`] passes (the only stop below about `2.5e-311`).
fn refine(
    normals: &[[f64; 2]],
    offsets: &[f64],
    margins: &[f64],
    out: &mut ChebyshevCentre,
) -> Result<usize, GeometryError> {
    // Test: is the inner parallel set {c : n_jᵀ c ≤ o_j − r} non-empty (an
    // exact O(s²) line-interval computation)? At the bracket's lower end it
    // is a sliver around C*.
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
