//! Tests of [`ConvexPolygon`](super::ConvexPolygon): both representations,
//! the named errors of its constructors, and points it cannot contain.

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
    let e = ConvexPolygon::from_vertices(l).unwrap_err();
    assert!(
        matches!(e, GeometryError::NotConvex { vertex: 3, .. }),
        "{e}"
    );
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
    assert!(e.to_string().contains("2.000 times"), "{e}");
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
    let t = DVector::from_vec(vec![0., 0., 1., 1.]); // x = 0: a segment
    let e = ConvexPolygon::from_halfplanes(&h, &t).unwrap_err();
    assert!(matches!(e, GeometryError::ZeroArea { .. }), "{e}");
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
