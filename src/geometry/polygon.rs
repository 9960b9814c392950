//! Eq. (6) support: the bounded convex polygon `W` (and every Voronoi cell)
//! in both representations.
//!
//! $$ P = \operatorname{conv}\\{v\_0, \dots, v\_{s-1}\\}
//!      = \\{ x \in \mathbb{R}^2 \mid n\_k^\top x \le \theta\_k,\ k = 0, \dots, s-1 \\},
//!    \qquad \\|n\_k\\|\_2 = 1 $$
//!
//! Vertices are counter-clockwise; row `k` of the H-representation is the
//! outward unit normal `n_k` of edge `k` (vertex `k` to `k + 1`),
//! `θ_k = n_kᵀ v_k`; no row is redundant.

use nalgebra::{DMatrix, DVector};

use super::clip::{
    area_centroid, bbox_diagonal, cross, dot, halfplane_segments, norm, sub, HpOutcome,
};
use super::facet_map::FacetMap;
use super::GeometryError;
use crate::linalg::{check_finite, check_finite_vec, check_vec_len, InputError, Num};
use crate::prec::{GEOM_AREA_REL, GEOM_CONVEXITY_REL, GEOM_MAX_COORD, GEOM_MERGE_REL};

/// A validated bounded convex polygon with non-zero area.
///
/// Built by [`ConvexPolygon::from_vertices`], [`ConvexPolygon::from_halfplanes`]
/// or [`ConvexPolygon::rectangle`], which validate and never repair.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexPolygon {
    vertices: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
    offsets: Vec<f64>,
    area: f64,
    centroid: [f64; 2],
    scale: f64,
}

impl ConvexPolygon {
    /// Builds the polygon with the given vertices, in counter-clockwise order.
    ///
    /// Checks: at least three vertices, finite, of magnitude at most
    /// [`GEOM_MAX_COORD`] (where the Chebyshev routes agree), no two
    /// consecutive equal, counter-clockwise, non-zero area, strictly convex
    /// corners (more than [`GEOM_CONVEXITY_REL`] · diagonal outside their
    /// neighbours' line), winding once.
    ///
    /// # Errors
    /// [`GeometryError::TooFewVertices`], [`GeometryError::Input`] (a
    /// non-finite coordinate, named `vertices[k, c]`, or
    /// [`InputError::OutOfRange`]),
    /// [`GeometryError::RepeatedVertex`], [`GeometryError::Clockwise`],
    /// [`GeometryError::ZeroArea`], [`GeometryError::NotConvex`],
    /// [`GeometryError::CollinearVertex`], [`GeometryError::SelfIntersecting`].
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// let t = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]).unwrap();
    /// assert!((t.area() - 6.0).abs() < 1e-12);
    /// // Clockwise order is refused, not reversed.
    /// assert!(ConvexPolygon::from_vertices(vec![[0.0, 0.0], [0.0, 3.0], [4.0, 0.0]]).is_err());
    /// ```
    pub fn from_vertices(vertices: Vec<[f64; 2]>) -> Result<Self, GeometryError> {
        validate_vertices(&vertices)?;
        let m = vertices.len();
        let mut normals = Vec::with_capacity(m);
        let mut offsets = Vec::with_capacity(m);
        for k in 0..m {
            let e = sub(vertices[(k + 1) % m], vertices[k]);
            let len = norm(e);
            let n = [e[1] / len, -e[0] / len];
            normals.push(n);
            offsets.push(dot(n, vertices[k]));
        }
        Ok(Self::from_parts(vertices, normals, offsets))
    }

    /// Builds the polygon `{x : H x ≤ θ}` for `H ∈ ℝ^{s×2}`, `θ ∈ ℝ^s`.
    ///
    /// Rows are normalised (`θ` with them); rows supporting no edge of
    /// positive length are dropped, the rest ordered counter-clockwise: row
    /// `k` of [`ConvexPolygon::halfplanes`] is edge `k`, generally not input
    /// row `k` ([`ConvexPolygon::from_halfplanes_mapped`] maps them). The set
    /// is never changed beyond rounding: an unbounded, empty or zero-area
    /// intersection is an error.
    ///
    /// # Errors
    /// [`GeometryError::Input`] (wrong shape, non-finite entry),
    /// [`GeometryError::ZeroRow`], [`GeometryError::Unbounded`],
    /// [`GeometryError::Empty`], [`GeometryError::ZeroArea`], or any error of
    /// [`ConvexPolygon::from_vertices`] for the vertices found.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use ccmpc::geometry::ConvexPolygon;
    /// // |x| ≤ 10 element-wise (§4), plus a redundant row x + y ≤ 100.
    /// let H = DMatrix::from_row_slice(5, 2, &[1., 0., 0., 1., -1., 0., 0., -1., 1., 1.]);
    /// let theta = DVector::from_vec(vec![10., 10., 10., 10., 100.]);
    /// let w = ConvexPolygon::from_halfplanes(&H, &theta).unwrap();
    /// assert_eq!(w.vertices().len(), 4);
    /// assert!((w.area() - 400.0).abs() < 1e-9);
    /// ```
    pub fn from_halfplanes(H: &DMatrix<f64>, theta: &DVector<f64>) -> Result<Self, GeometryError> {
        Self::from_halfplanes_mapped(H, theta).map(|(p, _)| p)
    }

    /// Builds the polygon of [`ConvexPolygon::from_halfplanes`] (bit for
    /// bit), with what became of each row of `H`.
    ///
    /// Input row `j` supports facet `k` when `n_k = h_j / ‖h_j‖₂` and
    /// `θ_k = θ_j / ‖h_j‖₂` exactly. Of rows equal after normalisation
    /// (exactly), the lowest-index keeps the facet and the later are
    /// [`RowFate::Duplicate`](super::RowFate::Duplicate) (all
    /// [`RowFate::Redundant`](super::RowFate::Redundant) if it is). Of rows
    /// equal up to scale and rounding (normals parallel to
    /// [`GEOM_PARALLEL_SIN`](crate::prec::GEOM_PARALLEL_SIN), offsets within
    /// [`GEOM_REPEAT_REL`](crate::prec::GEOM_REPEAT_REL) · the tightest
    /// `|θ|`), the lowest-index keeps the facet (its line up to that
    /// tolerance outside the tightest) and the others are `Redundant`. Of
    /// same-facing parallel rows further apart, the tightest is kept.
    ///
    /// # Errors
    /// As [`ConvexPolygon::from_halfplanes`].
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use ccmpc::geometry::{ConvexPolygon, RowFate};
    /// // The square [0, 2]²: top, redundant x + y ≤ 9, left, right, top again, bottom.
    /// let H = DMatrix::from_row_slice(6, 2, &[0., 3., 1., 1., -2., 0., 5., 0., 0., 3., 0., -1.]);
    /// let theta = DVector::from_vec(vec![6., 9., 0., 10., 6., 0.]);
    /// let (w, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// // Edges counter-clockwise from the bottom: rows 5, 3, 0, 2.
    /// assert_eq!(map.facet_rows(), &[5, 3, 0, 2]);
    /// assert_eq!(map.facet_of_row(1), RowFate::Redundant);
    /// assert_eq!(map.facet_of_row(4), RowFate::Duplicate { of_row: 0, facet: 2 });
    /// assert_eq!(w.offsets()[2], 2.0); // 6 / ‖(0, 3)‖
    /// ```
    pub fn from_halfplanes_mapped(
        H: &DMatrix<f64>,
        theta: &DVector<f64>,
    ) -> Result<(Self, FacetMap), GeometryError> {
        if H.ncols() != 2 {
            return Err(InputError::Shape {
                name: "H".to_owned(),
                rows: H.nrows(),
                cols: H.ncols(),
                expected_rows: H.nrows(),
                expected_cols: 2,
            }
            .into());
        }
        check_vec_len("theta", theta, H.nrows())?;
        check_finite("H", H)?;
        check_finite_vec("theta", theta)?;
        let (all_normals, all_offsets) = unit_rows(H, theta)?;
        // One row per half-plane: later exact copies are left out here
        // (they would bound every other row exactly as their first copy
        // does, so nothing else changes) and become duplicates in the map.
        let first_copy = first_copies(&all_normals, &all_offsets);
        let distinct: Vec<usize> = (0..first_copy.len())
            .filter(|&j| first_copy[j] == j)
            .collect();
        let normals: Vec<[f64; 2]> = distinct.iter().map(|&j| all_normals[j]).collect();
        let offsets: Vec<f64> = distinct.iter().map(|&j| all_offsets[j]).collect();
        let mut segments = Vec::with_capacity(normals.len());
        if halfplane_segments(&normals, &offsets, 0.0, &mut segments) == HpOutcome::Unbounded {
            return Err(GeometryError::Unbounded);
        }
        if segments.is_empty() {
            return Err(GeometryError::Empty);
        }
        let ends: Vec<[f64; 2]> = segments.iter().flat_map(|s| [s.start, s.end]).collect();
        let scale = bbox_diagonal(&ends);
        segments.retain(|s| norm(sub(s.end, s.start)) > GEOM_MERGE_REL * scale);
        if segments.len() < 3 {
            return Err(GeometryError::ZeroArea {
                area: 0.0,
                tolerance: GEOM_AREA_REL * scale * scale,
            });
        }
        segments.sort_by(|a, b| {
            let na = normals[a.row];
            let nb = normals[b.row];
            na[1].atan2(na[0]).total_cmp(&nb[1].atan2(nb[0]))
        });
        let vertices: Vec<[f64; 2]> = segments.iter().map(|s| s.start).collect();
        validate_vertices(&vertices)?;
        let n: Vec<[f64; 2]> = segments.iter().map(|s| normals[s.row]).collect();
        let o: Vec<f64> = segments.iter().map(|s| offsets[s.row]).collect();
        let facet_rows = segments.iter().map(|s| distinct[s.row]).collect();
        let map = FacetMap::new(&first_copy, facet_rows);
        Ok((Self::from_parts(vertices, n, o), map))
    }

    /// The axis-aligned rectangle `[x_min, x_max] × [y_min, y_max]`.
    ///
    /// # Errors
    /// As [`ConvexPolygon::from_vertices`]: non-finite bounds, or
    /// `x_min ≥ x_max` / `y_min ≥ y_max` (a zero or negative width gives
    /// [`GeometryError::RepeatedVertex`] or [`GeometryError::Clockwise`]).
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    /// assert!((w.area() - 400.0).abs() < 1e-12);
    /// assert!(ConvexPolygon::rectangle(1.0, 1.0, 0.0, 1.0).is_err());
    /// ```
    pub fn rectangle(
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
    ) -> Result<Self, GeometryError> {
        Self::from_vertices(vec![
            [x_min, y_min],
            [x_max, y_min],
            [x_max, y_max],
            [x_min, y_max],
        ])
    }

    /// Assembles a polygon from consistent parts (vertices counter-clockwise,
    /// unit outward normals, one row per edge).
    pub(crate) fn from_parts(
        vertices: Vec<[f64; 2]>,
        normals: Vec<[f64; 2]>,
        offsets: Vec<f64>,
    ) -> Self {
        let (area, centroid) = area_centroid(&vertices);
        let scale = bbox_diagonal(&vertices);
        Self {
            vertices,
            normals,
            offsets,
            area,
            centroid,
            scale,
        }
    }

    /// The vertices, counter-clockwise.
    #[must_use]
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }

    /// Number of edges (= vertices = rows of the H-representation).
    #[must_use]
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// Always `false`: a valid polygon has at least three edges.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// The area `½ Σ_k v_k × v_{k+1}` (shoelace formula).
    #[must_use]
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The centroid (centre of mass of the uniform polygon).
    #[must_use]
    pub fn centroid(&self) -> [f64; 2] {
        self.centroid
    }

    /// The bounding-box diagonal, the scale of every geometric tolerance.
    #[must_use]
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Unit outward normals `n_k`, one per edge.
    #[must_use]
    pub fn normals(&self) -> &[[f64; 2]] {
        &self.normals
    }

    /// Offsets `θ_k = n_kᵀ v_k`, one per edge.
    #[must_use]
    pub fn offsets(&self) -> &[f64] {
        &self.offsets
    }

    /// The largest facet violation `max_k (n_kᵀ p − θ_k)`: negative inside
    /// (minus the distance to the boundary), zero on it, positive outside.
    ///
    /// NaN for a point with a non-finite coordinate, so
    /// [`ConvexPolygon::contains`] is `false` for it at every tolerance.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// let w = ConvexPolygon::rectangle(-1.0, 1.0, -1.0, 1.0).unwrap();
    /// assert_eq!(w.violation([3.0, 0.0]), 2.0);
    /// assert!(w.violation([f64::NAN, 0.0]).is_nan());
    /// assert!(!w.contains([f64::NAN, 0.0], f64::INFINITY));
    /// ```
    #[must_use]
    pub fn violation(&self, p: [f64; 2]) -> f64 {
        if !(p[0].is_finite() && p[1].is_finite()) {
            // A plain maximum would skip NaN rows and could call p inside.
            return f64::NAN;
        }
        self.normals
            .iter()
            .zip(&self.offsets)
            .map(|(n, t)| dot(*n, p) - t)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Whether `violation(p) ≤ tol` (`tol` absolute, in the polygon's length
    /// unit; `tol < 0` asks for a point at least `|tol|` inside): never for a
    /// non-finite `p` or a NaN `tol`.
    #[must_use]
    pub fn contains(&self, p: [f64; 2], tol: f64) -> bool {
        self.violation(p) <= tol
    }

    /// The point of the polygon nearest to `p` (`p` itself when inside).
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// let w = ConvexPolygon::rectangle(-1.0, 1.0, -1.0, 1.0).unwrap();
    /// assert_eq!(w.nearest_point([3.0, 0.5]), [1.0, 0.5]);
    /// assert_eq!(w.nearest_point([2.0, 2.0]), [1.0, 1.0]);
    /// assert_eq!(w.nearest_point([0.2, 0.3]), [0.2, 0.3]);
    /// ```
    #[must_use]
    pub fn nearest_point(&self, p: [f64; 2]) -> [f64; 2] {
        if self.violation(p) <= 0.0 {
            return p;
        }
        let v = &self.vertices;
        let mut best = (f64::INFINITY, p);
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1])
                / (ab[0] * ab[0] + ab[1] * ab[1]))
                .clamp(0.0, 1.0);
            // The end `b` itself: `a + 1 · (b − a)` need not be `b` in
            // floating point (`t = 0` gives `a` exactly). So a point in a
            // vertex's normal cone gets the vertex to the bit, from either
            // of the vertex's two edges, and which of two equally near
            // candidates is kept (the first) matters only where two
            // distinct points tie to the last bit of their distances.
            #[allow(clippy::float_cmp)]
            let q = if t == 1.0 {
                b
            } else {
                [a[0] + t * ab[0], a[1] + t * ab[1]]
            };
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < best.0 {
                best = (d, q);
            }
        }
        best.1
    }

    /// The H-representation `(H, θ)`: `H ∈ ℝ^{s×2}` with unit-norm rows,
    /// row `k` the outward normal of edge `k`.
    #[must_use]
    pub fn halfplanes(&self) -> (DMatrix<f64>, DVector<f64>) {
        let s = self.len();
        let H = DMatrix::from_fn(s, 2, |r, c| self.normals[r][c]);
        (H, DVector::from_column_slice(&self.offsets))
    }
}

/// Normalised rows of `(H, θ)`.
pub(crate) fn unit_rows(
    H: &DMatrix<f64>,
    theta: &DVector<f64>,
) -> Result<(Vec<[f64; 2]>, Vec<f64>), GeometryError> {
    let s = H.nrows();
    let mut normals = Vec::with_capacity(s);
    let mut offsets = Vec::with_capacity(s);
    for j in 0..s {
        let len = H[(j, 0)].hypot(H[(j, 1)]);
        if len <= 0.0 {
            return Err(GeometryError::ZeroRow { row: j });
        }
        normals.push([H[(j, 0)] / len, H[(j, 1)] / len]);
        offsets.push(theta[j] / len);
    }
    Ok((normals, offsets))
}

/// For each row, the lowest-index row exactly equal to it (itself if none).
// Exact equality is what makes two rows the same half-plane here; rows
// equal only to a tolerance are left to `halfplane_segments`, which keeps
// the lowest-index one too (see `from_halfplanes_mapped`).
#[allow(clippy::float_cmp)]
fn first_copies(normals: &[[f64; 2]], offsets: &[f64]) -> Vec<usize> {
    (0..normals.len())
        .map(|j| {
            (0..j)
                .find(|&i| normals[i] == normals[j] && offsets[i] == offsets[j])
                .unwrap_or(j)
        })
        .collect()
}

fn validate_vertices(v: &[[f64; 2]]) -> Result<(), GeometryError> {
    let m = v.len();
    if m < 3 {
        return Err(GeometryError::TooFewVertices { count: m });
    }
    for (k, p) in v.iter().enumerate() {
        for (c, x) in p.iter().enumerate() {
            if !x.is_finite() {
                return Err(InputError::NonFinite {
                    name: "vertices".to_owned(),
                    row: k,
                    col: c,
                    value: *x,
                }
                .into());
            }
            if x.abs() > GEOM_MAX_COORD {
                return Err(InputError::OutOfRange {
                    name: format!("vertices[{k},{c}]"),
                    value: *x,
                    expected: format!(
                        "[{}, {}] (prec::GEOM_MAX_COORD)",
                        Num(-GEOM_MAX_COORD),
                        Num(GEOM_MAX_COORD)
                    ),
                }
                .into());
            }
        }
    }
    let scale = bbox_diagonal(v);
    for k in 0..m {
        let j = (k + 1) % m;
        if norm(sub(v[j], v[k])) <= GEOM_MERGE_REL * scale {
            return Err(GeometryError::RepeatedVertex {
                i: k,
                j,
                x: v[k][0],
                y: v[k][1],
            });
        }
    }
    let (area, _) = area_centroid(v);
    let area_tol = GEOM_AREA_REL * scale * scale;
    if area < -area_tol {
        return Err(GeometryError::Clockwise { signed_area: area });
    }
    if area <= area_tol {
        return Err(GeometryError::ZeroArea {
            area,
            tolerance: area_tol,
        });
    }
    let tol = GEOM_CONVEXITY_REL * scale;
    let mut turning = 0.0;
    for k in 0..m {
        let a = v[(k + m - 1) % m];
        let b = v[(k + 1) % m];
        let ab = sub(b, a);
        // Signed distance of v_k from the chord a → b, positive on the
        // outer (right-hand) side, as a convex corner of a CCW polygon is.
        let distance = -cross(ab, sub(v[k], a)) / norm(ab);
        if distance < -tol {
            return Err(GeometryError::NotConvex {
                vertex: k,
                distance: -distance,
                tolerance: tol,
            });
        }
        if distance <= tol {
            return Err(GeometryError::CollinearVertex {
                vertex: k,
                distance,
                tolerance: tol,
            });
        }
        let e0 = sub(v[k], a);
        let e1 = sub(b, v[k]);
        turning += cross(e0, e1).atan2(dot(e0, e1));
    }
    let turns = turning / std::f64::consts::TAU;
    if (turns - 1.0).abs() > 0.5 {
        return Err(GeometryError::SelfIntersecting { turns });
    }
    Ok(())
}

#[cfg(test)]
#[path = "polygon_tests.rs"]
mod tests;
