//! Eq. (6) machinery: clipping a convex polygon by a half-plane, and the
//! vertices of an intersection of half-planes.
//!
//! $$ P \cap \\{ x \mid n^\top x \le \theta \\}, \qquad
//!    \bigcap\_j \\{ x \mid n\_j^\top x \le \theta\_j - r \\} $$
//!
//! Internal; used by [`ConvexPolygon`](super::ConvexPolygon),
//! [`voronoi_cell`](crate::eq06_voronoi_cell::voronoi_cell) and
//! [`chebyshev_centre`](super::chebyshev_centre).

use crate::prec::{GEOM_PARALLEL_SIN, GEOM_REPEAT_REL};

#[inline]
pub(crate) fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

#[inline]
pub(crate) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
pub(crate) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline]
pub(crate) fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// The bounding box `(lo, hi)` of `pts`, or `None` for an empty slice.
pub(crate) fn bbox(pts: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
    if pts.is_empty() {
        return None;
    }
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in pts {
        for c in 0..2 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    Some((lo, hi))
}

/// Diagonal of the bounding box of `pts` (0 for an empty slice).
pub(crate) fn bbox_diagonal(pts: &[[f64; 2]]) -> f64 {
    bbox(pts).map_or(0.0, |(lo, hi)| (hi[0] - lo[0]).hypot(hi[1] - lo[1]))
}

/// Shoelace area and centroid of a counter-clockwise polygon (about the first
/// vertex, against cancellation). With no area the centroid is the first
/// vertex (`[0, 0]` for none), never `0/0`.
pub(crate) fn area_centroid(v: &[[f64; 2]]) -> (f64, [f64; 2]) {
    if v.len() < 3 {
        return (0.0, v.first().copied().unwrap_or([0.0, 0.0]));
    }
    let o = v[0];
    let (mut a2, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for k in 1..v.len() - 1 {
        let p = sub(v[k], o);
        let q = sub(v[k + 1], o);
        let c = cross(p, q);
        a2 += c;
        cx += c * (p[0] + q[0]);
        cy += c * (p[1] + q[1]);
    }
    let area = 0.5 * a2;
    if a2.abs() > 0.0 {
        (area, [o[0] + cx / (3.0 * a2), o[1] + cy / (3.0 * a2)])
    } else {
        (area, o)
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    In,
    On,
    Out,
}

#[inline]
fn side(f: f64, eps: f64) -> Side {
    if f < -eps {
        Side::In
    } else if f <= eps {
        Side::On
    } else {
        Side::Out
    }
}

/// Clips the counter-clockwise convex polygon `verts` (edge `k`, from vertex
/// `k` to `k + 1`, labelled `labels[k]`) by `nᵀx ≤ θ` into `out_v`/`out_l`;
/// the new edge gets `label`. A vertex within `eps` of the line is on it
/// (kept), and an edge on the line keeps its old label (the earlier facet
/// wins a tie). Returns `false`, outputs untouched, when no vertex is outside.
#[allow(clippy::too_many_arguments)]
pub(crate) fn clip_labelled<L: Copy>(
    verts: &[[f64; 2]],
    labels: &[L],
    n: [f64; 2],
    theta: f64,
    label: L,
    eps: f64,
    out_v: &mut Vec<[f64; 2]>,
    out_l: &mut Vec<L>,
) -> bool {
    let m = verts.len();
    if !verts.iter().any(|v| dot(n, *v) - theta > eps) {
        return false;
    }
    out_v.clear();
    out_l.clear();
    for k in 0..m {
        let a = verts[k];
        let b = verts[(k + 1) % m];
        let fa = dot(n, a) - theta;
        let fb = dot(n, b) - theta;
        let (sa, sb) = (side(fa, eps), side(fb, eps));
        let cut = |fa: f64, fb: f64| {
            let t = fa / (fa - fb);
            [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
        };
        match (sa, sb) {
            (Side::Out, Side::In) => {
                out_v.push(cut(fa, fb));
                out_l.push(labels[k]);
            }
            (Side::Out, _) => {}
            (Side::In, Side::Out) => {
                out_v.push(a);
                out_l.push(labels[k]);
                out_v.push(cut(fa, fb));
                out_l.push(label);
            }
            (Side::On, Side::Out) => {
                out_v.push(a);
                out_l.push(label);
            }
            _ => {
                out_v.push(a);
                out_l.push(labels[k]);
            }
        }
    }
    true
}

/// Removes, in place, vertices within `merge` of the next one and vertices
/// within `on_line` of the line through their neighbours; the surviving edge
/// keeps the earlier edge's label.
pub(crate) fn simplify<L: Copy>(v: &mut Vec<[f64; 2]>, l: &mut Vec<L>, merge: f64, on_line: f64) {
    let mut changed = true;
    while changed && v.len() >= 3 {
        changed = false;
        let m = v.len();
        for k in 0..m {
            let next = (k + 1) % m;
            if norm(sub(v[next], v[k])) <= merge {
                v.remove(k);
                l.remove(k);
                changed = true;
                break;
            }
        }
        if changed {
            continue;
        }
        let m = v.len();
        for k in 0..m {
            let a = v[(k + m - 1) % m];
            let b = v[(k + 1) % m];
            let ab = sub(b, a);
            // Coincident neighbours (len = 0) give a distance of NaN or
            // ∞, which is never within the finite `on_line`: v_k is kept.
            let len = norm(ab);
            if (cross(ab, sub(v[k], a)) / len).abs() <= on_line {
                // Edge k − 1 (a → v_k) and edge k (v_k → b) lie on one line:
                // drop v_k; a → b keeps the label of edge k − 1.
                v.remove(k);
                l.remove(k);
                changed = true;
                break;
            }
        }
    }
}

/// The segment row `j` contributes to `{x : n_jᵀx ≤ θ_j − shift}`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LineSegment {
    pub row: usize,
    pub start: [f64; 2],
    pub end: [f64; 2],
}

/// What [`halfplane_segments`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum HpOutcome {
    /// Every segment is bounded (none: the set is empty).
    Bounded,
    /// Some segment is unbounded.
    Unbounded,
}

/// For each unit row `n_j`, the part of the line `n_jᵀx = θ_j − shift` that
/// satisfies every other row (`O(s²)`), pushed to `out` when non-empty.
/// Normals within [`GEOM_PARALLEL_SIN`] of parallel count as parallel.
///
/// Of parallel rows facing the same way exactly one is kept, independent of
/// `shift`: of those with offset at most `θ_min + GEOM_REPEAT_REL · |θ_min|`,
/// `θ_min` the smallest, the lowest-index one.
pub(crate) fn halfplane_segments(
    normals: &[[f64; 2]],
    offsets: &[f64],
    shift: f64,
    out: &mut Vec<LineSegment>,
) -> HpOutcome {
    out.clear();
    let s = normals.len();
    let same_facing = |j: usize, k: usize| {
        let d = [-normals[j][1], normals[j][0]];
        dot(normals[k], d).abs() <= GEOM_PARALLEL_SIN && dot(normals[k], normals[j]) > 0.0
    };
    'rows: for j in 0..s {
        let n = normals[j];
        let th = offsets[j] - shift;
        let p = [th * n[0], th * n[1]];
        let d = [-n[1], n[0]];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        // The tightest offset of the rows parallel to row j and facing the
        // same way (row j included), if there is another such row.
        let mut tightest: Option<f64> = None;
        for k in 0..s {
            if k == j {
                continue;
            }
            let a = dot(normals[k], d);
            if a.abs() <= GEOM_PARALLEL_SIN {
                if dot(normals[k], n) > 0.0 {
                    tightest = Some(tightest.unwrap_or(offsets[j]).min(offsets[k]));
                } else if offsets[k] - shift - dot(normals[k], p) < 0.0 {
                    // Line j is outside row k (the strip between them is empty).
                    continue 'rows;
                }
            } else {
                let b = offsets[k] - shift - dot(normals[k], p);
                if a > 0.0 {
                    hi = hi.min(b / a);
                } else {
                    lo = lo.max(b / a);
                }
            }
        }
        if let Some(t) = tightest {
            // Offsets, not the sign of θ_k − n_kᵀ(θ_j n_j), which rounding
            // decides for near-equal rows (both copies kept, or both dropped).
            let limit = t + GEOM_REPEAT_REL * t.abs();
            if offsets[j] > limit || (0..j).any(|k| same_facing(j, k) && offsets[k] <= limit) {
                // Row j is looser than the tightest, or repeats an earlier row.
                continue 'rows;
            }
        }
        if lo <= hi {
            if !lo.is_finite() || !hi.is_finite() {
                return HpOutcome::Unbounded;
            }
            out.push(LineSegment {
                row: j,
                start: [p[0] + lo * d[0], p[1] + lo * d[1]],
                end: [p[0] + hi * d[0], p[1] + hi * d[1]],
            });
        }
    }
    HpOutcome::Bounded
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: [[f64; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];

    #[test]
    fn clipping_the_unit_square_by_a_diagonal_labels_the_new_edge() {
        // Cut x + y ≤ 1 (unit normal (1,1)/√2, θ = 1/√2): the triangle
        // (0,0), (1,0), (0,1); edge 0 (bottom) keeps label 0, the new edge
        // from (1,0) to (0,1) gets label 9, the left edge keeps label 3.
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let (mut v, mut l) = (Vec::new(), Vec::new());
        let cut = clip_labelled(&SQUARE, &[0, 1, 2, 3], [r, r], r, 9, 1e-12, &mut v, &mut l);
        assert!(cut);
        simplify(&mut v, &mut l, 1e-12, 1e-12);
        assert_eq!(l, vec![0, 9, 3]);
        let expect = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        for (p, q) in v.iter().zip(expect.iter()) {
            assert!(norm(sub(*p, *q)) < 1e-15, "{p:?} vs {q:?}");
        }
    }

    // A vertex within `eps` of the line, `±eps` included, is on it (by hand,
    // `x ≤ 1`, `eps = 2⁻¹⁰`).
    #[test]
    #[allow(clippy::float_cmp)] // exact values, by hand
    fn vertices_within_eps_of_the_line_are_on_it_up_to_eps_inclusive() {
        let eps = 2f64.powi(-10);
        let rect = |w: f64| [[0.0, 0.0], [w, 0.0], [w, 1.0], [0.0, 1.0]];
        let (mut v, mut l) = (vec![[7.0, 7.0]], vec![7]);
        // The cut `x ≤ 1`, new label 9, of a quadrilateral labelled 0 … 3.
        let cut = |verts: &[[f64; 2]], v: &mut Vec<[f64; 2]>, l: &mut Vec<usize>| {
            clip_labelled(verts, &[0, 1, 2, 3], [1.0, 0.0], 1.0, 9, eps, v, l)
        };
        assert!(!cut(&rect(1.0 + eps), &mut v, &mut l));
        assert_eq!((v.as_slice(), l.as_slice()), (&[[7.0, 7.0]][..], &[7][..]));
        assert!(cut(&rect(1.0 + 2.0 * eps), &mut v, &mut l));
        let quad = [[0.0, 0.0], [1.0 - eps, 0.0], [2.0, 1.0], [0.0, 1.0]];
        assert!(cut(&quad, &mut v, &mut l));
        assert_eq!(
            v,
            vec![[0.0, 0.0], [1.0 - eps, 0.0], [1.0, 1.0], [0.0, 1.0]]
        );
        assert_eq!(l, vec![0, 9, 2, 3]);
    }

    // A repeated and a mid-edge vertex go; the earlier labels stay.
    #[test]
    #[allow(clippy::float_cmp)] // exact values, by hand
    fn simplify_removes_repeated_and_collinear_vertices_keeping_the_earlier_label() {
        let mut v = vec![
            [0.0, 0.0],
            [0.5, 0.0],
            [1.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
        ];
        let mut l = vec![0, 1, 2, 3, 4, 5];
        simplify(&mut v, &mut l, 1e-12, 1e-12);
        assert_eq!(v, SQUARE.to_vec());
        assert_eq!(l, vec![0, 3, 4, 5]);
        // A spike to (2, 0) and back: the neighbours of (2, 0) and of the
        // second (0, 0) coincide, and nothing is on a line: all kept.
        let spike = vec![[0.0, 0.0], [2.0, 0.0], [0.0, 0.0], [0.0, 1.0]];
        let (mut v, mut l) = (spike.clone(), vec![0, 1, 2, 3]);
        simplify(&mut v, &mut l, 1e-12, 1e-12);
        assert_eq!((v, l), (spike, vec![0, 1, 2, 3]));
    }

    // Three collinear points: the centroid is the first vertex, not `0/0`.
    #[test]
    #[allow(clippy::float_cmp)] // exact values, by hand
    fn a_zero_area_polygon_has_its_first_vertex_as_centroid() {
        let (area, c) = area_centroid(&[[1.0, 2.0], [2.0, 3.0], [3.0, 4.0]]);
        assert_eq!((area, c), (0.0, [1.0, 2.0]));
    }

    #[test]
    fn a_line_along_an_edge_cuts_nothing_and_keeps_the_old_label() {
        let (mut v, mut l) = (Vec::new(), Vec::new());
        assert!(!clip_labelled(
            &SQUARE,
            &[0, 1, 2, 3],
            [1.0, 0.0],
            1.0,
            9,
            1e-12,
            &mut v,
            &mut l
        ));
        // Cutting at x ≤ 0.5 replaces the right edge (label 1) by label 9.
        assert!(clip_labelled(
            &SQUARE,
            &[0, 1, 2, 3],
            [1.0, 0.0],
            0.5,
            9,
            1e-12,
            &mut v,
            &mut l
        ));
        simplify(&mut v, &mut l, 1e-12, 1e-12);
        assert_eq!(l, vec![0, 9, 2, 3]);
        let (area, c) = area_centroid(&v);
        assert!((area - 0.5).abs() < 1e-15 && (c[0] - 0.25).abs() < 1e-15);
    }

    // The rows and segments of the bounded `{x : n_jᵀ x ≤ θ_j}`.
    fn bounded_segments(normals: &[[f64; 2]], offsets: &[f64]) -> (Vec<usize>, Vec<LineSegment>) {
        let mut out = Vec::new();
        assert_eq!(
            halfplane_segments(normals, offsets, 0.0, &mut out),
            HpOutcome::Bounded
        );
        (out.iter().map(|s| s.row).collect(), out)
    }

    #[test]
    fn a_parallel_row_exactly_at_the_repeat_limit_is_a_repeat_and_the_first_is_kept() {
        // x ≤ 1 + GEOM_REPEAT_REL (row 0) and x ≤ 1 (row 1, the tightest):
        // row 0's offset is the limit θ_min + GEOM_REPEAT_REL |θ_min|
        // itself, so both are candidates and the lower index, row 0, is
        // the one kept (the documented rule: "at most" the limit).
        let limit = 1.0 + GEOM_REPEAT_REL * 1.0;
        let normals = [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]];
        let offsets = [limit, 1.0, 1.0, 0.0, 0.0];
        let (rows, _) = bounded_segments(&normals, &offsets);
        assert_eq!(rows, vec![0, 2, 3, 4]);
    }

    #[test]
    fn a_strip_of_zero_width_keeps_both_of_its_lines() {
        // x ≤ 1 and x ≥ 1 (anti-parallel, gap exactly 0), 0 ≤ y ≤ 1: the
        // set is the segment x = 1, 0 ≤ y ≤ 1, on both x rows; a line is
        // outside an anti-parallel row only when the gap is negative.
        let normals = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]];
        let offsets = [1.0, -1.0, 1.0, 0.0];
        let (rows, mut out) = bounded_segments(&normals, &offsets);
        assert_eq!(rows, vec![0, 1, 2, 3]);
        assert_eq!((out[0].start, out[0].end), ([1.0, 0.0], [1.0, 1.0]));
        // Half a unit apart the other way, the set is empty: no segment.
        let offsets = [1.0, -1.5, 1.0, 0.0];
        halfplane_segments(&normals, &offsets, 0.0, &mut out);
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn segments_of_a_box_with_a_duplicate_and_a_redundant_row() {
        // Unit square plus a duplicate of row 0 (kept once) and x ≤ 5
        // (redundant, no segment).
        let normals = [
            [1.0, 0.0],
            [0.0, 1.0],
            [-1.0, 0.0],
            [0.0, -1.0],
            [1.0, 0.0],
            [1.0, 0.0],
        ];
        let offsets = [1.0, 1.0, 0.0, 0.0, 1.0, 5.0];
        let (rows, mut out) = bounded_segments(&normals, &offsets);
        assert_eq!(rows, vec![0, 1, 2, 3]);
        // Without the lower bound y ≥ 0 the strip is unbounded.
        assert_eq!(
            halfplane_segments(&normals[..3], &offsets[..3], 0.0, &mut out),
            HpOutcome::Unbounded
        );
    }

    // `halfplane_segments` without the offset rule for parallel same-facing
    // rows (drop row `j` when `b < 0`, or `b ≤ 0` for an earlier same-facing
    // `k`): the oracle that the rule changes nothing else.
    fn halfplane_segments_before(
        normals: &[[f64; 2]],
        offsets: &[f64],
        shift: f64,
        out: &mut Vec<LineSegment>,
    ) -> HpOutcome {
        out.clear();
        let s = normals.len();
        'rows: for j in 0..s {
            let n = normals[j];
            let th = offsets[j] - shift;
            let p = [th * n[0], th * n[1]];
            let d = [-n[1], n[0]];
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for k in 0..s {
                if k == j {
                    continue;
                }
                let a = dot(normals[k], d);
                let b = offsets[k] - shift - dot(normals[k], p);
                if a.abs() <= GEOM_PARALLEL_SIN {
                    let same_direction = dot(normals[k], n) > 0.0;
                    if b < 0.0 || (same_direction && b <= 0.0 && k < j) {
                        continue 'rows;
                    }
                } else if a > 0.0 {
                    hi = hi.min(b / a);
                } else {
                    lo = lo.max(b / a);
                }
            }
            if lo <= hi {
                if !lo.is_finite() || !hi.is_finite() {
                    return HpOutcome::Unbounded;
                }
                out.push(LineSegment {
                    row: j,
                    start: [p[0] + lo * d[0], p[1] + lo * d[1]],
                    end: [p[0] + hi * d[0], p[1] + hi * d[1]],
                });
            }
        }
        HpOutcome::Bounded
    }

    // Random rows, with parallel same-facing rows at least `1e-6` apart
    // (relative) and opposite ones, at random shifts: the output of
    // `halfplane_segments_before`, bit for bit.
    #[test]
    fn segments_are_unchanged_without_near_repeated_rows() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut new, mut old) = (Vec::new(), Vec::new());
        let mut kinds = [0usize; 2];
        for case in 0..2000 {
            let s = rng.random_range(1..12);
            let (mut normals, mut offsets) = (Vec::new(), Vec::new());
            let size = 10f64.powf(rng.random_range(-3.0..3.0));
            let a0: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            for r in 0..s {
                let i = rng.random_range(0..normals.len().max(1));
                let (n, o) = match (r < 3, rng.random_range(0..4)) {
                    // A triangle around the origin first, so that many
                    // sets are bounded and non-empty.
                    (true, _) => {
                        let a = a0 + std::f64::consts::TAU * r as f64 / 3.0;
                        ([a.cos(), a.sin()], rng.random_range(0.0..size))
                    }
                    (false, 0) => {
                        let apart = 10f64.powf(rng.random_range(-6.0..0.0));
                        let o: f64 = offsets[i];
                        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                        (normals[i], o + sign * apart * o.abs().max(size))
                    }
                    (false, 1) => {
                        let n: [f64; 2] = normals[i];
                        ([-n[0], -n[1]], rng.random_range(-size..size))
                    }
                    _ => {
                        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        ([a.cos(), a.sin()], rng.random_range(-size..size))
                    }
                };
                normals.push(n);
                offsets.push(o);
            }
            let shift = if rng.random_bool(0.5) {
                0.0
            } else {
                rng.random_range(0.0..size)
            };
            let got = halfplane_segments(&normals, &offsets, shift, &mut new);
            let want = halfplane_segments_before(&normals, &offsets, shift, &mut old);
            assert_eq!(got, want, "case {case}");
            kinds[usize::from(got == HpOutcome::Bounded && !new.is_empty())] += 1;
            let bits = |v: &[LineSegment]| -> Vec<(usize, [u64; 4])> {
                v.iter()
                    .map(|g| {
                        let [a, b] = g.start.map(f64::to_bits);
                        let [c, d] = g.end.map(f64::to_bits);
                        (g.row, [a, b, c, d])
                    })
                    .collect()
            };
            assert_eq!(bits(&new), bits(&old), "case {case}");
        }
        // Both kinds of outcome occur.
        assert!(kinds[0] > 300 && kinds[1] > 300, "{kinds:?}");
    }

    #[test]
    fn near_repeated_rows_keep_exactly_one_segment() {
        // The unit square with x ≤ 1 given three times, scaled by rounding
        // noise around 1 (the normals are (1, 0) exactly): whatever the
        // rounding, exactly one copy, the first, supports the right edge,
        // also at a shift (the Chebyshev refinement's inner parallel set).
        let normals = [
            [1.0, 0.0],
            [0.0, 1.0],
            [-1.0, 0.0],
            [0.0, -1.0],
            [1.0, 0.0],
            [1.0, 0.0],
        ];
        let mut out = Vec::new();
        for (x1, x4, x5) in [
            (1.0, 1.0 + 1e-15, 1.0 - 1e-15),
            (1.0 + 2e-16, 1.0, 1.0 - 2e-16),
        ] {
            let offsets = [x1, 1.0, 0.0, 0.0, x4, x5];
            for shift in [0.0, 0.25] {
                assert_eq!(
                    halfplane_segments(&normals, &offsets, shift, &mut out),
                    HpOutcome::Bounded
                );
                let rows: Vec<usize> = out.iter().map(|s| s.row).collect();
                assert_eq!(rows, vec![0, 1, 2, 3], "{offsets:?}, shift {shift}");
            }
        }
        // Offsets 1e-9 apart are distinct lines: the tighter (row 5) wins.
        let offsets = [1.0, 1.0, 0.0, 0.0, 1.0 + 1e-9, 1.0 - 1e-9];
        halfplane_segments(&normals, &offsets, 0.0, &mut out);
        let rows: Vec<usize> = out.iter().map(|s| s.row).collect();
        assert_eq!(rows, vec![1, 2, 3, 5]);
        // A square turned by `a` with row 0 given twice, exactly:
        // `halfplane_segments_before` saw `θ − n·(θ n) = θ (1 − n·n)` rounded
        // below zero (both copies dropped, an edge lost) or above (both kept,
        // two segments on one line).
        for (a, th, before) in [(0.004, 7.1, 3), (0.002, 3.0, 5)] {
            let rot = |t: f64| [t.cos(), t.sin()];
            let q = std::f64::consts::FRAC_PI_2;
            let normals = [
                rot(a),
                rot(a + q),
                rot(a + 2.0 * q),
                rot(a + 3.0 * q),
                rot(a),
            ];
            let offsets = [th; 5];
            halfplane_segments(&normals, &offsets, 0.0, &mut out);
            let rows: Vec<usize> = out.iter().map(|s| s.row).collect();
            assert_eq!(rows, vec![0, 1, 2, 3], "a = {a}");
            halfplane_segments_before(&normals, &offsets, 0.0, &mut out);
            assert_eq!(out.len(), before, "a = {a}");
        }
    }
}
