// Unit tests of the Chebyshev centre routes.

use super::*;

fn rect(x0: f64, x1: f64, y0: f64, y1: f64) -> (DMatrix<f64>, DVector<f64>) {
    let H = DMatrix::from_row_slice(4, 2, &[1., 0., -1., 0., 0., 1., 0., -1.]);
    (H, DVector::from_vec(vec![x1, -x0, y1, -y0]))
}

// The rectangle `2a × 2b` about `(cx, cy)`, its long axis turned by 0.7 rad.
fn turned_rectangle((cx, cy): (f64, f64), a: f64, b: f64) -> (DMatrix<f64>, DVector<f64>) {
    let (s, c) = 0.7_f64.sin_cos();
    let H = DMatrix::from_row_slice(4, 2, &[c, s, -c, -s, -s, c, s, -c]);
    let t = DVector::from_vec(vec![
        c * cx + s * cy + a,
        -(c * cx + s * cy) + a,
        -s * cx + c * cy + b,
        s * cx - c * cy + b,
    ]);
    (H, t)
}

fn frame_of(H: &DMatrix<f64>, t: &DVector<f64>) -> Result<Option<[f64; 2]>, InputError> {
    let (normals, offsets) = unit_rows(H, t).unwrap();
    lp_frame(&normals, &offsets)
}

// A polygon moves only beyond `GEOM_OFFSET_REL` (10³) diagonals:
// `[4997, 5000] × [0, 4]` stays, half a metre further it moves to its box's
// centre; a row at exactly `GEOM_MAX_COORD` is admitted, one beyond refused.
#[test]
fn the_lp_frame_moves_only_polygons_beyond_the_documented_offset() {
    let far = 5.0 * GEOM_OFFSET_REL; // 5000, exact
    let (H, t) = rect(far - 3.0, far, 0.0, 4.0);
    assert_eq!(frame_of(&H, &t).unwrap(), None);
    let (H, t) = rect(far - 2.5, far + 0.5, 0.0, 4.0);
    assert_eq!(frame_of(&H, &t).unwrap(), Some([far - 1.0, 2.0]));
    let (H, t) = rect(0.4 * far - 3.0, 0.4 * far, 0.0, 4.0);
    assert_eq!(frame_of(&H, &t).unwrap(), None);
    let (H, t) = rect(GEOM_MAX_COORD - 3.0, GEOM_MAX_COORD, 0.0, 4.0);
    assert_eq!(frame_of(&H, &t).unwrap(), Some([GEOM_MAX_COORD - 1.5, 2.0]));
    let (H, t) = rect(
        GEOM_MAX_COORD - 3.0,
        GEOM_MAX_COORD * (1.0 + f64::EPSILON),
        0.0,
        4.0,
    );
    assert!(matches!(
        frame_of(&H, &t),
        Err(InputError::OutOfRange { .. })
    ));
}

// Up to `FAST_ROUTE_MAX_ROWS` rows the fast route enumerates (exact to
// rounding); above, it returns `chebyshev_centre`'s answer.
#[test]
fn the_fast_route_enumerates_up_to_its_row_limit_and_delegates_above() {
    let tri =
        crate::geometry::ConvexPolygon::from_vertices(vec![[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])
            .unwrap();
    let (H, t) = tri.halfplanes();
    let fast = chebyshev_centre_fast(&H, &t).unwrap();
    for v in [fast.lp_centre[0], fast.lp_centre[1], fast.lp_radius] {
        assert!((v - 1.0).abs() < 1e-14, "{:?}", fast.lp_centre);
    }
    let n = FAST_ROUTE_MAX_ROWS + 6;
    let gon: Vec<[f64; 2]> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            [3.0 + a.cos(), -2.0 + a.sin()]
        })
        .collect();
    let (H, t) = crate::geometry::ConvexPolygon::from_vertices(gon)
        .unwrap()
        .halfplanes();
    assert_eq!(H.nrows(), n);
    assert_eq!(
        chebyshev_centre_fast(&H, &t).unwrap(),
        chebyshev_centre(&H, &t).unwrap()
    );
    // Exactly at the limit it still enumerates: the regular 24-gon about
    // c with circumradius R has its centre at c and the radius
    // R cos(π/24), by symmetry; at R = 10⁵ the rows' rounding exceeds
    // the feasibility allowance unless that scales with the polygon.
    let n = FAST_ROUTE_MAX_ROWS;
    for (scale, c) in [(1.0, [3.0, -2.0]), (1e5, [3e5, -2e5])] {
        let gon: Vec<[f64; 2]> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                [c[0] + scale * a.cos(), c[1] + scale * a.sin()]
            })
            .collect();
        let (H, t) = crate::geometry::ConvexPolygon::from_vertices(gon)
            .unwrap()
            .halfplanes();
        let fast = chebyshev_centre_fast(&H, &t).unwrap();
        let r = scale * (std::f64::consts::PI / n as f64).cos();
        let tol = 1e-12 * scale;
        assert!(
            (fast.lp_centre[0] - c[0]).abs() < tol
                && (fast.lp_centre[1] - c[1]).abs() < tol
                && (fast.lp_radius - r).abs() < tol,
            "{fast:?}"
        );
    }
}

// Where the enumeration cannot decide, the fast route returns exactly
// `chebyshev_centre`'s answer: a strip, a wedge, and a 1000 m × 1.5·10⁻⁹ m
// rectangle (inradius below `GEOM_ON_LINE_REL` · diagonal, area above
// `10⁻¹² · diagonal²`).
#[test]
fn the_fast_route_delegates_what_it_cannot_decide() {
    let H = DMatrix::from_row_slice(3, 2, &[-1., 0., 1., 0., 0., -1.]);
    let t = DVector::from_vec(vec![0.0, 2.0, 0.0]);
    let slow = chebyshev_centre(&H, &t);
    assert!(matches!(slow, Err(GeometryError::Unbounded)), "{slow:?}");
    assert_eq!(chebyshev_centre_fast(&H, &t), slow);
    // The wedge y ≥ |x|, y ≥ 1 has no largest disc: the LP is unbounded,
    // though its three rows have a vertex the enumeration would take.
    let H = DMatrix::from_row_slice(3, 2, &[1., -1., -1., -1., 0., -1.]);
    let t = DVector::from_vec(vec![0.0, 0.0, -1.0]);
    let slow = chebyshev_centre(&H, &t);
    assert!(
        slow.as_ref().is_ok_and(|c| c.status == QpStatus::Unbounded),
        "{slow:?}"
    );
    assert_eq!(chebyshev_centre_fast(&H, &t), slow);
    // The same wedge with y ≥ 1 first: its facet y = 1, −1 ≤ x ≤ 1, is a
    // finite segment found before the unbounded ray of y = x, and the three
    // rows' vertex (0, 2 + √2) of radius 1 + √2 is feasible, so the fast
    // route must stop at the ray, not take that vertex.
    let H = DMatrix::from_row_slice(3, 2, &[0., -1., 1., -1., -1., -1.]);
    let t = DVector::from_vec(vec![-1.0, 0.0, 0.0]);
    let slow = chebyshev_centre(&H, &t);
    assert!(
        slow.as_ref().is_ok_and(|c| c.status == QpStatus::Unbounded),
        "{slow:?}"
    );
    assert_eq!(chebyshev_centre_fast(&H, &t), slow);
    let (H, t) = rect(0.0, 1000.0, 0.0, 1.5e-9);
    assert_eq!(chebyshev_centre_fast(&H, &t), chebyshev_centre(&H, &t));
}

#[test]
fn square_centre_radius_and_four_touching_facets() {
    // [0, 1]²: centre (½, ½), radius ½, all four sides touch (by hand).
    let (H, t) = rect(0.0, 1.0, 0.0, 1.0);
    let c = chebyshev_centre(&H, &t).unwrap();
    assert_eq!(c.status, QpStatus::Solved);
    assert!((c.centre[0] - 0.5).abs() < 1e-12 && (c.centre[1] - 0.5).abs() < 1e-12);
    assert!((c.radius - 0.5).abs() < 1e-12);
    assert_eq!(c.touching, vec![0, 1, 2, 3]);
}

#[test]
fn a_row_touches_within_the_touch_tolerance_relative_to_the_size() {
    // [0, 4] × [0, 2]: centre (2, 1), radius 1, touched by its two long
    // sides (rows 2, 3) and not by the short ones (slack 2); a redundant
    // row y ≤ 2 + ε touches when ε is within CHEBYSHEV_TOUCH_REL times
    // the size (the bounding-box diagonal √20, by hand) and not beyond.
    let touch = CHEBYSHEV_TOUCH_REL * 20f64.sqrt();
    for (eps, touching) in [
        (None, vec![2, 3]),
        (Some(0.5 * touch), vec![2, 3, 4]),
        (Some(2.0 * touch), vec![2, 3]),
    ] {
        let (mut H, mut t) = rect(0.0, 4.0, 0.0, 2.0);
        if let Some(eps) = eps {
            H = H.insert_row(4, 0.0);
            H[(4, 1)] = 1.0;
            t = t.insert_row(4, 2.0 + eps);
        }
        for c in [chebyshev_centre(&H, &t), chebyshev_centre_fast(&H, &t)] {
            let c = c.unwrap();
            assert_eq!(c.touching, touching, "ε = {eps:?}");
            assert!((c.centre[0] - 2.0).abs() < 1e-12 && (c.centre[1] - 1.0).abs() < 1e-12);
            assert!((c.radius - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn empty_polygon_is_an_infeasible_status_not_an_error() {
    let (H, t) = rect(1.0, -1.0, 0.0, 1.0); // x ≤ −1 and x ≥ 1
    let c = chebyshev_centre(&H, &t).unwrap();
    assert!(c.status.is_infeasible(), "{:?}", c.status);
    assert!(c.touching.is_empty());
}

#[test]
fn infinite_strip_has_an_unbounded_optimal_set() {
    // |y| ≤ 1 alone: r* = 1 but every (x, 0) is a centre.
    let H = DMatrix::from_row_slice(2, 2, &[0., 1., 0., -1.]);
    let t = DVector::from_vec(vec![1., 1.]);
    // clarabel solves the LP (r* = 1 is finite); the refinement then
    // finds the optimal set unbounded and says so.
    assert_eq!(chebyshev_centre(&H, &t), Err(GeometryError::Unbounded));
    // A quadrant holds discs of any radius: the LP itself is unbounded,
    // reported as a status.
    let H = DMatrix::from_row_slice(2, 2, &[1., 0., 0., 1.]);
    let c = chebyshev_centre(&H, &DVector::zeros(2)).unwrap();
    assert!(
        matches!(c.status, QpStatus::Unbounded | QpStatus::AlmostUnbounded),
        "{:?}",
        c.status
    );
}

#[test]
fn malformed_input_is_named() {
    let e = chebyshev_centre(&DMatrix::zeros(3, 3), &DVector::zeros(3)).unwrap_err();
    assert_eq!(e.to_string(), "H_W is 3×3, expected 3×2");
    let (H, mut t) = rect(0.0, 1.0, 0.0, 1.0);
    t[2] = f64::INFINITY;
    let e = chebyshev_centre(&H, &t).unwrap_err();
    assert_eq!(e.to_string(), "theta[2,0] = inf is not finite");
}

// The fast route far from the origin (residuals within
// `CHEBYSHEV_TOUCH_REL` · scale): the 3-4-5 triangle scaled by 200 at
// `(x₀, y₀)`, by hand incentre `(x₀ + 200, y₀ + 200)`, inradius 200.
#[test]
fn the_fast_route_solves_a_triangle_far_from_the_origin() {
    let H = DMatrix::from_row_slice(3, 2, &[-1., 0., 0., -1., 0.8, 0.6]);
    let (x0, y0) = (100_000.3, 200_000.7);
    let t = DVector::from_vec(vec![-x0, -y0, 480.0 + 0.8 * x0 + 0.6 * y0]);
    let c = chebyshev_centre_fast(&H, &t).unwrap();
    assert_eq!(c.status, QpStatus::Solved);
    for (got, want) in [
        (c.lp_centre[0], x0 + 200.0),
        (c.lp_centre[1], y0 + 200.0),
        (c.lp_radius, 200.0),
        (c.radius, 200.0),
    ] {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}

// On a rectangle the fast route's `lp_centre`, an LP vertex, is an end of
// the segment `C*`, clarabel's lies inside it: `10⁻³ × 10⁻¹⁰` at the origin,
// and two turned rectangles far from it.
#[test]
fn the_fast_routes_lp_point_is_an_end_of_the_optimal_set() {
    let turned = |centre: (f64, f64), a: f64, b: f64| {
        let (H, t) = turned_rectangle(centre, a, b);
        (H, t, b, 2.0 * (a - b))
    };
    let small = rect(0.0, 1e-3, 0.0, 1e-10);
    for (H, t, r, length) in [
        (small.0, small.1, 5e-11, 1e-3 - 1e-10),
        turned((100_000.3, 200_000.7), 200.0, 100.0),
        turned((400_000.3, 500_000.7), 20.0, 10.0),
    ] {
        let fast = chebyshev_centre_fast(&H, &t).unwrap();
        let lp = chebyshev_centre(&H, &t).unwrap();
        assert_eq!(
            (fast.status, lp.status),
            (QpStatus::Solved, QpStatus::Solved)
        );
        let [e0, e1] = fast.optimal_set;
        assert!(
            (norm(sub(e0, e1)) - length).abs() <= 1e-9 * length,
            "{:?}",
            fast.optimal_set
        );
        let to_end = |p: [f64; 2]| norm(sub(p, e0)).min(norm(sub(p, e1)));
        assert!(
            to_end(fast.lp_centre) <= 1e-9 * length,
            "fast: {:?}",
            fast.lp_centre
        );
        assert!(
            to_end(lp.lp_centre) >= 0.1 * length,
            "clarabel: {:?}",
            lp.lp_centre
        );
        assert!(
            (fast.lp_radius - r).abs() <= 1e-9 * r,
            "{} vs {r}",
            fast.lp_radius
        );
    }
}

// Distance from `p` to the segment `[a, b]`.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = sub(b, a);
    let t = (dot(sub(p, a), d) / dot(d, d)).clamp(0.0, 1.0);
    norm(sub(p, [a[0] + t * d[0], a[1] + t * d[1]]))
}

// The clarabel route, posed in the frame `p₀`, reports its optimum in the
// caller's frame: on turned rectangles `2a × 2b` far from the origin,
// `lp_radius` is `b` and `lp_centre` on the segment of centres, to `10⁻⁶` of
// the size (clarabel's 10⁻⁸ relative, with two orders to spare).
#[test]
fn the_clarabel_route_reports_its_lp_optimum_in_the_callers_frame() {
    let (s, c) = 0.7_f64.sin_cos();
    for ((cx, cy), a, b) in [
        ((100_000.3, 200_000.7), 20.0, 10.0),
        ((400_000.3, 500_000.7), 20.0, 10.0),
    ] {
        let (H, t) = turned_rectangle((cx, cy), a, b);
        let (normals, offsets) = unit_rows(&H, &t).unwrap();
        assert!(lp_frame(&normals, &offsets).unwrap().is_some());
        let lp = chebyshev_centre(&H, &t).unwrap();
        assert_eq!(lp.status, QpStatus::Solved);
        // The segment of centres: (cx, cy) ± (a − b) along (c, s).
        let half = [(a - b) * c, (a - b) * s];
        let (e0, e1) = ([cx - half[0], cy - half[1]], [cx + half[0], cy + half[1]]);
        let size = 2.0 * a;
        assert!(
            (lp.lp_radius - b).abs() <= 1e-6 * size,
            "{} vs {b}",
            lp.lp_radius
        );
        assert!(
            to_segment(lp.lp_centre, e0, e1) <= 1e-6 * size,
            "{:?} off [{e0:?}, {e1:?}]",
            lp.lp_centre
        );
    }
}

// A later feasible vertex of smaller radius does not replace the largest:
// in the trapezoid `0 ≤ x ≤ 10`, `0 ≤ y ≤ 2 + x/10`, by hand
// `r = 3 / (1.1 + √1.01)` at `(10 − r, r)`, not `r = 2 / (0.9 + √1.01)` at
// `(r, r)`, in both row orders.
#[test]
fn the_enumeration_keeps_its_largest_vertex_in_any_row_order() {
    let r = 3.0 / (1.1 + 1.01_f64.sqrt());
    // Rows: bottom −y ≤ 0, top −x/10 + y ≤ 2, then the sides.
    let (left, right) = ([-1.0, 0.0, 0.0], [1.0, 0.0, 10.0]);
    for sides in [[left, right], [right, left]] {
        let rows = [[0.0, -1.0, 0.0], [-0.1, 1.0, 2.0], sides[0], sides[1]];
        let H = DMatrix::from_fn(4, 2, |i, j| rows[i][j]);
        let t = DVector::from_fn(4, |i, _| rows[i][2]);
        let fast = chebyshev_centre_fast(&H, &t).unwrap();
        assert_eq!(fast.status, QpStatus::Solved);
        for (got, want) in [
            (fast.lp_radius, r),
            (fast.lp_centre[0], 10.0 - r),
            (fast.lp_centre[1], r),
            (fast.radius, r),
            (fast.centre[0], 10.0 - r),
            (fast.centre[1], r),
        ] {
            assert!((got - want).abs() <= 1e-10, "{got} vs {want}");
        }
    }
}

// The strip `1 ≤ x ≤ 1`, `0 ≤ y ≤ 2` (a segment): both routes refuse it as
// of zero area, tolerance `GEOM_AREA_REL · scale²` with `scale` = 2.
#[test]
fn a_polygon_of_zero_width_is_refused_with_the_area_tolerance() {
    let (H, t) = rect(1.0, 1.0, 0.0, 2.0);
    for route in [chebyshev_centre, chebyshev_centre_fast] {
        match route(&H, &t) {
            Err(GeometryError::ZeroArea { area, tolerance }) => {
                assert_eq!(area.to_bits(), 0.0_f64.to_bits());
                assert!(
                    (tolerance - crate::prec::GEOM_AREA_REL * 4.0).abs() <= 1e-28,
                    "{tolerance:e}"
                );
            }
            other => panic!("{other:?}"),
        }
    }
}

// On random polygons the bracket `CHEBYSHEV_VERTEX_BRACKET_REL` holds at
// once (4 emptiness tests), with the centre of the wider bracket to
// `1e-9 · size`; a guess off by `10⁻⁸ · scale` falls back to the wider one.
#[test]
fn the_vertex_bracket_needs_no_bisection_and_keeps_the_centre() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut cases = 0;
    while cases < 500 {
        let sides = rng.random_range(3..=10);
        let mut angles: Vec<f64> = (0..sides)
            .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
            .collect();
        angles.sort_by(f64::total_cmp);
        let gap = angles
            .windows(2)
            .map(|w| w[1] - w[0])
            .chain([angles[0] + std::f64::consts::TAU - angles[sides - 1]])
            .fold(0.0, f64::max);
        if gap > std::f64::consts::PI - 0.1 {
            continue; // unbounded or nearly so
        }
        cases += 1;
        let size = 10f64.powf(rng.random_range(-3.0..3.0));
        let c = [
            rng.random_range(-10.0..10.0) * size,
            rng.random_range(-10.0..10.0) * size,
        ];
        let mut H = DMatrix::zeros(sides, 2);
        let mut t = DVector::zeros(sides);
        for (j, a) in angles.iter().enumerate() {
            let n = [a.cos(), a.sin()];
            H[(j, 0)] = n[0];
            H[(j, 1)] = n[1];
            t[j] = dot(n, c) + rng.random_range(0.5..1.5) * size;
        }
        let fast = chebyshev_centre_fast(&H, &t).unwrap();
        assert_eq!(fast.status, QpStatus::Solved);
        let (normals, offsets) = unit_rows(&H, &t).unwrap();
        let from = |lp_radius: f64| ChebyshevCentre {
            lp_radius,
            ..fast.clone()
        };
        let mut narrow = from(fast.lp_radius);
        let narrow_tests = refine(
            &normals,
            &offsets,
            &[CHEBYSHEV_VERTEX_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL],
            &mut narrow,
        )
        .unwrap();
        assert_eq!(narrow_tests, 4, "{H} {t}");
        assert_eq!(narrow, fast);
        let mut wide = from(fast.lp_radius);
        let wide_tests =
            refine(&normals, &offsets, &[CHEBYSHEV_LP_BRACKET_REL], &mut wide).unwrap();
        assert!(wide_tests > 20, "{wide_tests}");
        let tol = 1e-9 * size;
        let near = |a: &ChebyshevCentre| {
            norm(sub(a.centre, wide.centre)) <= tol && (a.radius - wide.radius).abs() <= tol
        };
        assert!(near(&narrow), "{:?} vs {:?}", narrow.centre, wide.centre);
        let mut off = from(fast.lp_radius + 1e-8 * size);
        let off_tests = refine(
            &normals,
            &offsets,
            &[CHEBYSHEV_VERTEX_BRACKET_REL, CHEBYSHEV_LP_BRACKET_REL],
            &mut off,
        )
        .unwrap();
        assert!(off_tests > 5, "{off_tests}");
        assert!(near(&off), "{:?} vs {:?}", off.centre, wide.centre);
    }
}

// A cell below about `2.5e-311` (`CHEBYSHEV_BRACKET_REL · scale`
// underflows) ends by `refine`'s cap: the square of side `1e-320` has, by
// hand, centre and radius half the side, after 1 + 1 + 1 + 200 + 1 tests.
#[test]
#[allow(clippy::float_cmp)] // exact values, by hand
fn a_cell_of_subnormal_size_ends_by_the_bisection_cap() {
    let side = 1e-320;
    let H = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
    let t = DVector::from_vec(vec![side, 0.0, side, 0.0]);
    let clarabel = chebyshev_centre(&H, &t).unwrap();
    for c in [&clarabel, &chebyshev_centre_fast(&H, &t).unwrap()] {
        assert_eq!(c.status, QpStatus::Solved);
        assert_eq!(c.centre, [0.5 * side, 0.5 * side]);
        assert_eq!(c.radius, 0.5 * side);
        assert_eq!(c.optimal_set, [[0.5 * side; 2]; 2]);
    }
    let (normals, offsets) = unit_rows(&H, &t).unwrap();
    let mut out = clarabel.clone();
    let tests = refine(&normals, &offsets, &[CHEBYSHEV_LP_BRACKET_REL], &mut out).unwrap();
    assert_eq!(tests, 1 + 1 + 1 + BISECTION_CAP + 1);
    assert_eq!(out, clarabel);
}
