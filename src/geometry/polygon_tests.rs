// Tests of [`ConvexPolygon`](super::ConvexPolygon): representations, named
// errors, non-finite points.

use nalgebra::{DMatrix, DVector};

use super::super::GeometryError;
use super::ConvexPolygon;

#[test]
fn square_halfplanes_are_the_outward_unit_normals() {
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let (H, theta) = w.halfplanes();
    // Edge 0 is the bottom (normal (0,−1)), then right, top, left.
    let expect = [[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]];
    for (k, n) in expect.iter().enumerate() {
        assert!((H[(k, 0)] - n[0]).abs() < 1e-15 && (H[(k, 1)] - n[1]).abs() < 1e-15);
        assert!((theta[k] - 10.0).abs() < 1e-14);
    }
    assert!(w.contains([10.0, -10.0], 0.0) && !w.contains([10.0 + 1e-9, 0.0], 0.0));
    assert!((w.violation([0.0, 3.0]) + 7.0).abs() < 1e-14);
}

#[test]
fn bad_vertex_lists_give_named_errors() {
    let e = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [1.0, 0.0]]).unwrap_err();
    assert_eq!(e.to_string(), "a polygon needs at least 3 vertices, got 2");
    let e =
        ConvexPolygon::from_vertices(vec![[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]]).unwrap_err();
    assert_eq!(e.to_string(), "vertices[1,0] = NaN is not finite");
    let e = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]).unwrap_err();
    assert!(matches!(e, GeometryError::Clockwise { .. }), "{e}");
    // An L-shaped hexagon: reflex corner at vertex 3 = (1, 1).
    let l = vec![
        [0.0, 0.0],
        [2.0, 0.0],
        [2.0, 1.0],
        [1.0, 1.0],
        [1.0, 2.0],
        [0.0, 2.0],
    ];
    // It lies 1/√2 inside the chord (2, 1) → (1, 2); the payload reports
    // that depth as a positive distance, against GEOM_CONVEXITY_REL times
    // the diagonal 2√2.
    let e = ConvexPolygon::from_vertices(l).unwrap_err();
    match e {
        GeometryError::NotConvex {
            vertex: 3,
            distance,
            tolerance,
        } => {
            assert!(
                (distance - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15,
                "{e}"
            );
            let diagonal = 2.0 * std::f64::consts::SQRT_2;
            assert!((tolerance / (crate::prec::GEOM_CONVEXITY_REL * diagonal) - 1.0).abs() < 1e-15);
        }
        _ => panic!("{e}"),
    }
    // A mid-edge vertex is refused, not silently dropped.
    let m = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
    let e = ConvexPolygon::from_vertices(m).unwrap_err();
    assert!(
        matches!(e, GeometryError::CollinearVertex { vertex: 1, .. }),
        "{e}"
    );
    let e = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]).unwrap_err();
    assert!(matches!(e, GeometryError::ZeroArea { .. }), "{e}");
    let r = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    let e = ConvexPolygon::from_vertices(r).unwrap_err();
    assert!(
        matches!(e, GeometryError::RepeatedVertex { i: 1, j: 2, .. }),
        "{e}"
    );
}

#[test]
fn a_pentagram_turns_twice_and_is_refused() {
    // Regular pentagon vertices visited with step 2: every corner turns
    // left, the boundary winds twice.
    let v: Vec<[f64; 2]> = (0..5)
        .map(|k| {
            let a = std::f64::consts::TAU * (2 * k) as f64 / 5.0;
            [a.cos(), a.sin()]
        })
        .collect();
    let e = ConvexPolygon::from_vertices(v).unwrap_err();
    assert!(matches!(e, GeometryError::SelfIntersecting { .. }), "{e}");
    assert_eq!(
        e.to_string(),
        "the boundary winds 2 times around its interior, expected once (a star polygon is not convex)"
    );
}

#[test]
fn halfplane_errors_unbounded_empty_zero_area_and_zero_row() {
    let h = DMatrix::from_row_slice(3, 2, &[1., 0., -1., 0., 0., 1.]);
    let t = DVector::from_vec(vec![1., 1., 1.]);
    assert_eq!(
        ConvexPolygon::from_halfplanes(&h, &t),
        Err(GeometryError::Unbounded)
    );
    let h = DMatrix::from_row_slice(4, 2, &[1., 0., -1., 0., 0., 1., 0., -1.]);
    let t = DVector::from_vec(vec![-1., -1., 1., 1.]); // x ≤ −1 and x ≥ 1
    assert_eq!(
        ConvexPolygon::from_halfplanes(&h, &t),
        Err(GeometryError::Empty)
    );
    // x = 0: a segment, whose facet ends (0, ±1) span a diagonal of 2, so
    // the area tolerance reported is GEOM_AREA_REL · 2².
    let t = DVector::from_vec(vec![0., 0., 1., 1.]);
    assert_eq!(
        ConvexPolygon::from_halfplanes(&h, &t),
        Err(GeometryError::ZeroArea {
            area: 0.0,
            tolerance: 4.0 * crate::prec::GEOM_AREA_REL
        })
    );
    let h0 = DMatrix::from_row_slice(4, 2, &[1., 0., -1., 0., 0., 0., 0., -1.]);
    let t = DVector::from_vec(vec![1., 1., 1., 1.]);
    assert_eq!(
        ConvexPolygon::from_halfplanes(&h0, &t),
        Err(GeometryError::ZeroRow { row: 2 })
    );
    let e = ConvexPolygon::from_halfplanes(&DMatrix::zeros(3, 3), &t).unwrap_err();
    assert_eq!(e.to_string(), "H is 3×3, expected 3×2");
}

#[test]
fn halfplanes_round_trip_and_unnormalised_rows() {
    // The triangle x ≥ 0, y ≥ 0, 3x + 4y ≤ 12 given with scaled rows:
    // vertices (0,0), (4,0), (0,3), area 6 (by hand).
    let h = DMatrix::from_row_slice(3, 2, &[-2., 0., 3., 4., 0., -5.]);
    let t = DVector::from_vec(vec![0., 12., 0.]);
    let p = ConvexPolygon::from_halfplanes(&h, &t).unwrap();
    assert!((p.area() - 6.0).abs() < 1e-12);
    let (H, theta) = p.halfplanes();
    for k in 0..3 {
        assert!((H.row(k).norm() - 1.0).abs() < 1e-15);
    }
    // The hypotenuse row is (3, 4)/5 with θ = 12/5.
    let k = (0..3).find(|&k| H[(k, 0)] > 0.5).unwrap();
    assert!((H[(k, 1)] - 0.8).abs() < 1e-15 && (theta[k] - 2.4).abs() < 1e-15);
    let c = p.centroid();
    assert!((c[0] - 4.0 / 3.0).abs() < 1e-12 && (c[1] - 1.0).abs() < 1e-12);
}

// `from_vertices`'s verdict as a short name, with the payload's tolerance.
fn verdict(v: Vec<[f64; 2]>) -> (&'static str, Option<usize>, f64) {
    match ConvexPolygon::from_vertices(v) {
        Ok(_) => ("ok", None, 0.0),
        Err(GeometryError::RepeatedVertex { i, .. }) => ("repeated", Some(i), 0.0),
        Err(GeometryError::Clockwise { .. }) => ("clockwise", None, 0.0),
        Err(GeometryError::ZeroArea { tolerance, .. }) => ("zero area", None, tolerance),
        Err(GeometryError::NotConvex {
            vertex, tolerance, ..
        }) => ("not convex", Some(vertex), tolerance),
        Err(GeometryError::CollinearVertex {
            vertex, tolerance, ..
        }) => ("collinear", Some(vertex), tolerance),
        Err(e) => panic!("unexpected {e}"),
    }
}

// Every check of `from_vertices` is relative to the diagonal `d`: at
// `s = 10⁻⁴, 1, 10⁴` the same verdicts on each side of the merge, convexity
// and area tolerances (a vertex added to the rectangle `3s × 4s`, a thin
// triangle).
#[test]
fn every_vertex_check_is_relative_to_the_diagonal() {
    use crate::prec::{GEOM_AREA_REL, GEOM_CONVEXITY_REL, GEOM_MERGE_REL};
    for s in [1e-4, 1.0, 1e4] {
        let d = 5.0 * s;
        let rect_with = |p: [f64; 2], after: usize| {
            let mut v = vec![
                [0.0, 0.0],
                [3.0 * s, 0.0],
                [3.0 * s, 4.0 * s],
                [0.0, 4.0 * s],
            ];
            v.insert(after + 1, p);
            v
        };
        let merge = GEOM_MERGE_REL * d;
        let convex = GEOM_CONVEXITY_REL * d;
        assert_eq!(
            verdict(rect_with([3.0 * s, 0.5 * merge], 1)),
            ("repeated", Some(1), 0.0),
            "s = {s}"
        );
        let (what, vertex, tol) = verdict(rect_with([3.0 * s, 2.0 * merge], 1));
        assert_eq!((what, vertex), ("collinear", Some(1)), "s = {s}");
        assert!((tol - convex).abs() <= 1e-12 * convex, "s = {s}: {tol}");
        for (eta, want) in [
            (-2.0 * convex, ("ok", None)),
            (2.0 * convex, ("not convex", Some(1))),
            (-0.5 * convex, ("collinear", Some(1))),
            (0.5 * convex, ("collinear", Some(1))),
        ] {
            let (what, vertex, _) = verdict(rect_with([1.5 * s, eta], 0));
            assert_eq!((what, vertex), want, "s = {s}, eta = {eta:e}");
        }
        let tri = |h: f64, ccw: bool| {
            let mut v = vec![[0.0, 0.0], [s, 0.0], [0.5 * s, h]];
            if !ccw {
                v.reverse();
            }
            v
        };
        let area_tol = GEOM_AREA_REL * s * s;
        for ccw in [true, false] {
            let (what, _, tol) = verdict(tri(GEOM_AREA_REL * s, ccw));
            assert_eq!(what, "zero area", "s = {s}, ccw = {ccw}");
            assert!((tol - area_tol).abs() <= 1e-9 * area_tol, "s = {s}: {tol}");
        }
        assert_eq!(
            verdict(tri(4.0 * GEOM_AREA_REL * s, true)).0,
            "collinear",
            "s = {s}"
        );
        assert_eq!(
            verdict(tri(4.0 * GEOM_AREA_REL * s, false)).0,
            "clockwise",
            "s = {s}"
        );
    }
}

// A gap of exactly the tolerance `GEOM_MERGE_REL · 5` (the `3 × 4`
// rectangle) is a repeated vertex (`≤`); one float more is distinct.
#[test]
fn a_gap_equal_to_the_merge_tolerance_is_a_repeated_vertex() {
    let gap = crate::prec::GEOM_MERGE_REL * 5.0;
    for (g, want) in [(gap, "repeated"), (gap.next_up(), "collinear")] {
        let v = vec![[0.0, 0.0], [3.0, 0.0], [3.0, g], [3.0, 4.0], [0.0, 4.0]];
        assert_eq!(verdict(v).0, want, "gap {g:e}");
    }
}

// The pentagram (2 turns) and the heptagram `{7/3}` (3) are refused with
// their turning number; regular 3- to 12-gons, turned and offset, are
// accepted with the closed-form area and centroid.
#[test]
fn star_polygons_are_refused_with_their_turning_number() {
    use std::f64::consts::TAU;
    let star = |n: usize, step: usize| -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let a = TAU * (step * k) as f64 / n as f64;
                [a.cos(), a.sin()]
            })
            .collect()
    };
    for (n, step, turns) in [(5, 2, 2.0), (7, 2, 2.0), (7, 3, 3.0)] {
        match ConvexPolygon::from_vertices(star(n, step)) {
            Err(GeometryError::SelfIntersecting { turns: t }) => {
                assert!((t - turns).abs() < 1e-12, "{n}/{step}: {t}");
            }
            other => panic!("{n}/{step}: {other:?}"),
        }
    }
    for n in 3..=12 {
        let (c, r, a0) = ([1e3 + 0.3, -2e3 + 0.7], 7.0, 0.4);
        let v: Vec<[f64; 2]> = (0..n)
            .map(|k| {
                let a = a0 + TAU * k as f64 / n as f64;
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            })
            .collect();
        let p = ConvexPolygon::from_vertices(v).unwrap();
        let area = 0.5 * n as f64 * r * r * (TAU / n as f64).sin();
        assert!((p.area() - area).abs() <= 1e-12 * area, "n = {n}");
        let g = p.centroid();
        assert!((g[0] - c[0]).abs() < 1e-10 && (g[1] - c[1]).abs() < 1e-10);
        assert_eq!(p.len(), n);
        assert!(!p.is_empty());
    }
}

// 3 to 8 random vertices, counter-clockwise, on the circle of `radius`
// about `centre` (callers skip what `from_vertices` refuses).
fn inscribed_polygon(
    rng: &mut rand_chacha::ChaCha8Rng,
    centre: [f64; 2],
    radius: f64,
) -> Vec<[f64; 2]> {
    use rand::Rng;
    let n = rng.random_range(3..9);
    let mut angles: Vec<f64> = (0..n)
        .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
        .collect();
    angles.sort_by(f64::total_cmp);
    angles
        .iter()
        .map(|a| [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()])
        .collect()
}

// `nearest_point` against 2 000 samples per edge on random polygons; inside,
// `−violation` is the distance to the boundary.
#[test]
#[allow(clippy::float_cmp)] // exact values are what the test is about
fn the_nearest_point_is_nearest_to_brute_force() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let mut checked = [0usize; 2];
    for _ in 0..200 {
        let Ok(p) = ConvexPolygon::from_vertices(inscribed_polygon(&mut rng, [3.0, -1.0], 2.0))
        else {
            continue;
        };
        let vs = p.vertices();
        for _ in 0..20 {
            let x = [rng.random_range(-1.0..7.0), rng.random_range(-5.0..3.0)];
            let got = p.nearest_point(x);
            let inside = p.violation(x) <= 0.0;
            checked[usize::from(inside)] += 1;
            let dist = |q: [f64; 2]| (x[0] - q[0]).hypot(x[1] - q[1]);
            let mut brute = f64::INFINITY;
            for k in 0..vs.len() {
                let (a, b) = (vs[k], vs[(k + 1) % vs.len()]);
                for i in 0..=2000 {
                    let t = f64::from(i) / 2000.0;
                    brute = brute.min(dist([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]));
                }
            }
            if inside {
                assert_eq!(got, x);
                let depth = -p.violation(x);
                assert!(
                    depth <= brute + 1e-12 && depth >= brute - 4e-3,
                    "{depth} vs {brute}"
                );
                continue;
            }
            assert!(p.violation(got) <= 1e-14, "{got:?}");
            assert!(dist(got) <= brute + 1e-12, "{} vs {brute}", dist(got));
            assert!(dist(got) >= brute - 4e-3, "{} vs {brute}", dist(got));
        }
    }
    assert!(checked[0] > 2000 && checked[1] > 200, "{checked:?}");
}

// A triangle of area `GEOM_AREA_REL · 3 · 3` to the bit is of zero area
// (`≤`) either way round; a little more is collinear, or clockwise.
#[test]
#[allow(clippy::float_cmp)] // exact values are what the test is about
fn an_area_equal_to_the_tolerance_is_zero_area_either_way_round() {
    use crate::prec::GEOM_AREA_REL;
    let b = 6e-12;
    let tol = GEOM_AREA_REL * 3.0 * 3.0;
    assert_eq!(0.5 * (3.0 * b), tol, "the fixture is at the boundary");
    let ccw = vec![[0.0, 0.0], [3.0, 0.0], [0.0, b]];
    let cw = vec![[0.0, b], [3.0, 0.0], [0.0, 0.0]];
    assert_eq!(verdict(ccw), ("zero area", None, tol));
    assert_eq!(verdict(cw), ("zero area", None, tol));
    let b = 1.01 * b;
    assert_eq!(
        verdict(vec![[0.0, 0.0], [3.0, 0.0], [0.0, b]]).0,
        "collinear"
    );
    assert_eq!(
        verdict(vec![[0.0, b], [3.0, 0.0], [0.0, 0.0]]).0,
        "clockwise"
    );
}

// A vertex at exactly the convexity tolerance from its chord
// (`GEOM_CONVEXITY_REL · 5` inwards; outwards the fixed point of
// `η = GEOM_CONVEXITY_REL · hypot(3, 4 + η)`) is collinear; one float beyond
// is reflex inwards, convex outwards.
#[test]
#[allow(clippy::float_cmp)] // exact values are what the test is about
fn a_distance_equal_to_the_convexity_tolerance_is_collinear_either_side() {
    use crate::prec::GEOM_CONVEXITY_REL;
    let rect_with = |y: f64| vec![[0.0, 0.0], [1.5, y], [3.0, 0.0], [3.0, 4.0], [0.0, 4.0]];
    let chord_distance = |eta: f64| (3.0 * eta) / 3.0;
    let inward = GEOM_CONVEXITY_REL * 5.0;
    assert_eq!(chord_distance(inward), inward);
    assert_eq!(verdict(rect_with(inward)), ("collinear", Some(1), inward));
    let (what, vertex, _) = verdict(rect_with(inward.next_up()));
    assert_eq!((what, vertex), ("not convex", Some(1)));

    let tol_out = |eta: f64| GEOM_CONVEXITY_REL * 3.0f64.hypot(4.0 + eta);
    let mut outward = inward;
    for _ in 0..5 {
        outward = tol_out(outward);
    }
    assert_eq!(tol_out(outward), outward, "a fixed point");
    assert_eq!(chord_distance(outward), outward);
    assert_eq!(
        verdict(rect_with(-outward)),
        ("collinear", Some(1), outward)
    );
    assert_eq!(verdict(rect_with(-(outward.next_up()))).0, "ok");
}

// A point in a vertex's normal cone has that vertex as its nearest point, to
// the bit (random polygons, every vertex, offsets across the cone).
#[test]
#[allow(clippy::float_cmp)] // exact values are what the test is about
fn a_point_in_a_vertex_cone_gets_the_vertex_exactly() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(32);
    let mut checked = 0;
    for _ in 0..200 {
        let Ok(p) = ConvexPolygon::from_vertices(inscribed_polygon(&mut rng, [-7.3, 2.9], 3.0))
        else {
            continue;
        };
        let (vs, ns) = (p.vertices(), p.normals());
        let m = vs.len();
        for j in 0..m {
            // Edge j − 1 ends at v_j, edge j starts there.
            let (n0, n1) = (ns[(j + m - 1) % m], ns[j]);
            for _ in 0..5 {
                let w = rng.random_range(0.05..0.95);
                let r = rng.random_range(0.01..4.0);
                let d = [(1.0 - w) * n0[0] + w * n1[0], (1.0 - w) * n0[1] + w * n1[1]];
                let x = [vs[j][0] + r * d[0], vs[j][1] + r * d[1]];
                assert_eq!(p.nearest_point(x), vs[j], "vertex {j} of {vs:?}, w = {w}");
                checked += 1;
            }
        }
    }
    assert!(checked > 3000, "{checked}");
}

// A facet of length exactly `GEOM_MERGE_REL` times the diagonal is dropped
// by [`ConvexPolygon::from_halfplanes`]; one float longer, it is kept, and
// the vertices are refused as collinear (a facet between the two tolerances
// can be neither: `docs/verification.md`).
#[test]
#[allow(clippy::float_cmp)] // the fixture is an exact tie
fn a_facet_exactly_at_the_merge_tolerance_is_dropped() {
    use super::super::clip::{bbox_diagonal, halfplane_segments, norm, sub};
    use crate::prec::GEOM_MERGE_REL;
    let rows = |c: f64| {
        let H = DMatrix::from_row_slice(5, 2, &[-1., 0., 0., -1., 1., 0., 0., 1., -1000., 1.]);
        let theta = DVector::from_vec(vec![0., 0., 4., 3., c]);
        (H, theta)
    };
    // (length of the left facet, tolerance), as `from_halfplanes_mapped`.
    let left_facet = |c: f64| {
        let (H, theta) = rows(c);
        let (normals, offsets) = super::unit_rows(&H, &theta).unwrap();
        let mut segments = Vec::new();
        halfplane_segments(&normals, &offsets, 0.0, &mut segments);
        let ends: Vec<[f64; 2]> = segments.iter().flat_map(|s| [s.start, s.end]).collect();
        let left = segments.iter().find(|s| s.row == 0).unwrap();
        (
            norm(sub(left.end, left.start)),
            GEOM_MERGE_REL * bbox_diagonal(&ends),
        )
    };
    let mut c = 5.0 * GEOM_MERGE_REL * (1.0 - 1e-13);
    let mut steps = 0;
    let (len, tol) = loop {
        let (len, tol) = left_facet(c);
        if len >= tol {
            break (len, tol);
        }
        c = c.next_up();
        steps += 1;
        assert!(steps < 100_000, "no float reaches the tolerance");
    };
    assert!(
        len == tol,
        "no float gives the tolerance exactly: {len:e} vs {tol:e}"
    );
    let (H, theta) = rows(c);
    assert_eq!(
        ConvexPolygon::from_halfplanes(&H, &theta)
            .unwrap()
            .vertices()
            .len(),
        4
    );
    let above = c.next_up();
    let (len, tol) = left_facet(above);
    assert!(len > tol);
    let (H, theta) = rows(above);
    match ConvexPolygon::from_halfplanes(&H, &theta) {
        Err(GeometryError::CollinearVertex { vertex: 0, .. }) => {}
        other => panic!("{other:?}"),
    }
}

// A point with a non-finite coordinate lies in no polygon: violation NaN,
// `contains` false at every tolerance.
#[test]
fn a_point_with_one_non_finite_coordinate_is_in_no_polygon() {
    let w = ConvexPolygon::rectangle(-1.0, 1.0, -2.0, 2.0).unwrap();
    for p in [
        [f64::NAN, 0.0],
        [0.0, f64::NAN],
        [f64::INFINITY, 0.0],
        [0.0, f64::NEG_INFINITY],
        [f64::NAN, f64::NAN],
    ] {
        assert!(w.violation(p).is_nan(), "{p:?}");
        assert!(!w.contains(p, f64::INFINITY), "{p:?}");
    }
    assert!((w.violation([0.5, 0.0]) + 0.5).abs() < 1e-15);
}

// Computed values read as a person writes them in the geometry messages:
// `0.1 + 0.05` is `0.15`, its square `0.0225`, `√2 · 10⁻⁹` is `1.41421e-9`.
#[test]
fn geometry_messages_write_computed_and_tiny_numbers_as_a_person_does() {
    let side = 0.1 + 0.05;
    let e = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [side, 0.0], [side, 0.0], [0.0, 1.0]])
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "vertices 1 and 2 coincide at (0.15, 0); give each corner once"
    );
    let clockwise = vec![[0.0, 0.0], [0.0, side], [side, side], [side, 0.0]];
    let e = ConvexPolygon::from_vertices(clockwise).unwrap_err();
    assert_eq!(
        e.to_string(),
        "the vertices are in clockwise order (signed area -0.0225); give them counter-clockwise"
    );
    let tiny = 2f64.sqrt() * 1e-9;
    let e = GeometryError::CoincidentAgents {
        i: 0,
        j: 2,
        distance: tiny,
        tolerance: 2e-8,
    };
    assert_eq!(
        e.to_string(),
        "agents 0 and 2 are at the same position (distance 1.41421e-9 ≤ 2e-8): \
         their bisector, and so the Voronoi cells, are undefined"
    );
}
