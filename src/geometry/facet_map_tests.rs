// Tests of [`FacetMap`](super::FacetMap) and of the rows
// [`ConvexPolygon::from_halfplanes_mapped`](super::super::ConvexPolygon::from_halfplanes_mapped)
// keeps.

use nalgebra::{DMatrix, DVector};

use super::super::clip::{dot, norm, sub};
use super::super::ConvexPolygon;
use super::RowFate;

// The square `[0, 2]²` as seven rows, shuffled and scaled, mapped by hand
// (facets counter-clockwise from the bottom edge).
#[test]
fn mapped_square_with_shuffled_scaled_redundant_and_repeated_rows() {
    #[rustfmt::skip]
    let h = DMatrix::from_row_slice(7, 2, &[
        0., 4.,   // 0: y ≤ 2, top
        3., 0.,   // 1: x ≤ 2, right
        1., 1.,   // 2: x + y ≤ 10, misses the square
        0., -0.5, // 3: y ≥ 0, bottom
        3., 0.,   // 4: row 1 again
        -7., 0.,  // 5: x ≥ 0, left
        1., 1.,   // 6: x + y ≤ 4, touches the corner (2, 2) only
    ]);
    let t = DVector::from_vec(vec![8., 6., 10., 0., 6., 0., 4.]);
    let (w, map) = ConvexPolygon::from_halfplanes_mapped(&h, &t).unwrap();
    let fates = [
        RowFate::Facet(2),
        RowFate::Facet(1),
        RowFate::Redundant,
        RowFate::Facet(0),
        RowFate::Duplicate {
            of_row: 1,
            facet: 1,
        },
        RowFate::Facet(3),
        RowFate::Redundant,
    ];
    assert_eq!(map.fates(), &fates);
    assert_eq!(map.facet_rows(), &[3, 1, 0, 5]);
    assert_eq!((map.n_rows(), map.n_facets()), (7, 4));
    for (j, f) in fates.iter().enumerate() {
        assert_eq!(map.facet_of_row(j), *f);
    }
    // The facet each row describes: its own, its original's, none.
    let facets: Vec<Option<usize>> = fates.iter().map(|f| f.facet()).collect();
    assert_eq!(
        facets,
        [Some(2), Some(1), None, Some(0), Some(1), Some(3), None]
    );
    // Each kept row, divided by its norm (4, 3, 0.5, 7: exact), is its facet.
    let (H, theta) = w.halfplanes();
    let rows = [
        ([0., -1.], 0.),
        ([1., 0.], 2.),
        ([0., 1.], 2.),
        ([-1., 0.], 0.),
    ];
    for (k, (n, o)) in rows.iter().enumerate() {
        assert_eq!(([H[(k, 0)], H[(k, 1)]], theta[k]), (*n, *o), "facet {k}");
        assert_eq!(map.row_of_facet(k), [3, 1, 0, 5][k]);
    }
    let corners = [[0., 0.], [2., 0.], [2., 2.], [0., 2.]];
    for (v, c) in w.vertices().iter().zip(&corners) {
        assert!(norm(sub(*v, *c)) < 1e-14, "{v:?} vs {c:?}");
    }
    assert_eq!(ConvexPolygon::from_halfplanes(&h, &t).unwrap(), w);
}

// Exact repeats of the rows of rotated regular polygons, and of a
// redundant row: the first copy keeps the facet, the polygon is the one
// without the repeats (bit for bit), of area `m t² tan(π/m)` (inradius `t`).
#[test]
fn exact_repeats_keep_the_first_row_and_the_same_polygon() {
    for i in 0..200 {
        let m = 3 + i % 6;
        let t = 1.0 + 0.1 * (i % 7) as f64;
        let a0 = i as f64 * 0.7312;
        let mut rows: Vec<[f64; 3]> = (0..m)
            .map(|k| {
                let a = a0 + std::f64::consts::TAU * k as f64 / m as f64;
                [a.cos(), a.sin(), t]
            })
            .collect();
        rows.push([a0.sin(), -a0.cos(), 10.0 * t]); // redundant
        let build = |r: &[[f64; 3]]| {
            let h = DMatrix::from_fn(r.len(), 2, |j, c| r[j][c]);
            let th = DVector::from_fn(r.len(), |j, _| r[j][2]);
            ConvexPolygon::from_halfplanes_mapped(&h, &th).unwrap()
        };
        let (once, once_map) = build(&rows);
        let twice: Vec<[f64; 3]> = rows.iter().chain(&rows).copied().collect();
        let (w, map) = build(&twice);
        assert_eq!(w, once, "case {i}");
        assert_eq!(w.len(), m, "case {i}");
        let area = m as f64 * t * t * (std::f64::consts::PI / m as f64).tan();
        assert!((w.area() - area).abs() < 1e-12 * area, "case {i}");
        assert_eq!(&map.fates()[..=m], once_map.fates(), "case {i}");
        assert_eq!(map.facet_of_row(m), RowFate::Redundant);
        assert_eq!(map.facet_of_row(2 * m + 1), RowFate::Redundant);
        for j in 0..m {
            let RowFate::Facet(facet) = map.facet_of_row(j) else {
                panic!("case {i}: row {j} is {:?}", map.facet_of_row(j));
            };
            let of_row = j;
            assert_eq!(
                map.facet_of_row(m + 1 + j),
                RowFate::Duplicate { of_row, facet }
            );
        }
    }
}

// Tolerance of the proptest below on a facet's normal (`h / sqrt(h₀² + h₁²)`
// against `h / hypot(h₀, h₁)`: a few `ε`, within
// [`GEOM_PARALLEL_SIN`](crate::prec::GEOM_PARALLEL_SIN), about 45 `ε`);
// offsets and vertices are compared to
// [`GEOM_ON_LINE_REL`](crate::prec::GEOM_ON_LINE_REL) · scale.
const NORMAL_TOL: f64 = crate::prec::GEOM_PARALLEL_SIN;

// Rows `(h, θ, what)` of a random polygon, as [`random_rows`] makes them.
type Rows = Vec<([f64; 2], f64, Made)>;

// A generated row: edge `e` of the reference polygon, or redundant.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Made {
    Edge(usize),
    Redundant,
}

// A random convex polygon (gaps at least 2π/21) as scaled edge rows, plus
// `extra` redundant rows and `repeats` exact copies, shuffled; returns the
// vertices and the rows.
fn random_rows(seed: u64, m: usize, extra: usize, repeats: usize) -> (Vec<[f64; 2]>, Rows) {
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let r = 10f64.powf(rng.random_range(-2.0..2.0));
    let c = [rng.random_range(-r..r), rng.random_range(-r..r)];
    let gaps: Vec<f64> = (0..m).map(|_| rng.random_range(1.0..2.0)).collect();
    let total: f64 = gaps.iter().sum();
    let mut a = rng.random_range(0.0..std::f64::consts::TAU);
    let mut v = Vec::with_capacity(m);
    for g in &gaps {
        v.push([c[0] + r * a.cos(), c[1] + r * a.sin()]);
        a += std::f64::consts::TAU * g / total;
    }
    let scale = |rng: &mut rand_chacha::ChaCha8Rng| 10f64.powf(rng.random_range(-3.0..3.0));
    let mut rows = Vec::new();
    for e in 0..m {
        let d = sub(v[(e + 1) % m], v[e]);
        let s = scale(&mut rng) / norm(d);
        let h = [s * d[1], -s * d[0]];
        rows.push((h, dot(h, v[e]), Made::Edge(e)));
    }
    for _ in 0..extra {
        let s = scale(&mut rng);
        if rng.random_bool(0.5) {
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let h = [s * phi.cos(), s * phi.sin()];
            let support = v
                .iter()
                .map(|p| dot(h, *p))
                .fold(f64::NEG_INFINITY, f64::max);
            rows.push((
                h,
                support + s * r * rng.random_range(0.05..1.0),
                Made::Redundant,
            ));
        } else {
            let p = v[rng.random_range(0..m)];
            let h = [s * (p[0] - c[0]), s * (p[1] - c[1])];
            rows.push((h, dot(h, p), Made::Redundant));
        }
    }
    for _ in 0..repeats {
        let copy = rows[rng.random_range(0..rows.len())];
        rows.push(copy);
    }
    rows.shuffle(&mut rng);
    (v, rows)
}

// 256 cases from a fixed seed.
fn config(seed: u64) -> proptest::test_runner::Config {
    proptest::test_runner::Config {
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        cases: 256,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(
                "proptest-regressions/geometry_facet_map.txt",
            ),
        )),
        ..proptest::test_runner::Config::default()
    }
}

proptest::proptest! {
    #![proptest_config(config(2021))]

    // Facet `k` is the normalised input row `row_of_facet(k)` and that
    // edge of the reference polygon; every row is kept, a duplicate of its
    // first copy, or redundant as made; the maps are inverse.
    #[test]
    fn facet_map_matches_the_input_rows_of_random_polygons(
        seed in proptest::prelude::any::<u64>(),
        m in 3usize..12,
        extra in 0usize..6,
        repeats in 0usize..4,
    ) {
        use proptest::prop_assert;
        use proptest::test_runner::TestCaseError;
        let (v, rows) = random_rows(seed, m, extra, repeats);
        let s = rows.len();
        let h = DMatrix::from_fn(s, 2, |j, c| rows[j].0[c]);
        let th = DVector::from_fn(s, |j, _| rows[j].1);
        let (w, map) = ConvexPolygon::from_halfplanes_mapped(&h, &th)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(ConvexPolygon::from_halfplanes(&h, &th) == Ok(w.clone()));
        let tol = crate::prec::GEOM_ON_LINE_REL * w.scale();
        prop_assert!(map.n_rows() == s && map.n_facets() == m && w.len() == m);
        for k in 0..m {
            let j = map.row_of_facet(k);
            prop_assert!(map.facet_of_row(j) == RowFate::Facet(k), "facet {k}, row {j}");
            let (hj, tj, made) = rows[j];
            let len = (hj[0] * hj[0] + hj[1] * hj[1]).sqrt();
            let n = w.normals()[k];
            prop_assert!(
                (n[0] - hj[0] / len).abs() <= NORMAL_TOL
                    && (n[1] - hj[1] / len).abs() <= NORMAL_TOL,
                "facet {k}: normal {n:?}, row {j} {hj:?}"
            );
            prop_assert!((w.offsets()[k] - tj / len).abs() <= tol, "facet {k} offset");
            let Made::Edge(e) = made else {
                return Err(TestCaseError::fail(
                    format!("facet {k} came from the redundant row {j}"),
                ));
            };
            let ends = [(w.vertices()[k], v[e]), (w.vertices()[(k + 1) % m], v[(e + 1) % m])];
            for (p, q) in ends {
                prop_assert!(norm(sub(p, q)) <= tol, "facet {k}: {p:?} vs {q:?}");
            }
        }
        for (j, &(hj, tj, made)) in rows.iter().enumerate() {
            // The first exact copy of the input row (copies are made exact).
            let same = |i: usize| rows[i].0.map(f64::to_bits) == hj.map(f64::to_bits)
                && rows[i].1.to_bits() == tj.to_bits();
            let first = (0..j).find(|&i| same(i));
            let fate = map.facet_of_row(j);
            match (made, first, fate) {
                (Made::Redundant, _, RowFate::Redundant) => {}
                (Made::Edge(_), None, RowFate::Facet(k)) => {
                    prop_assert!(map.row_of_facet(k) == j);
                }
                (Made::Edge(_), Some(i), RowFate::Duplicate { of_row, facet }) => {
                    prop_assert!(of_row == i && map.facet_of_row(i) == RowFate::Facet(facet));
                }
                _ => prop_assert!(false, "row {j} ({made:?}, first copy {first:?}) is {fate:?}"),
            }
        }
    }
}

// Largest relative change of a near copy's offset: a quarter of
// [`GEOM_REPEAT_REL`](crate::prec::GEOM_REPEAT_REL), so copies count as
// repeats.
const NEAR_SHIFT: f64 = 0.25 * crate::prec::GEOM_REPEAT_REL;

// Shoelace area, independent of the crate's.
fn shoelace(v: &[[f64; 2]]) -> f64 {
    let m = v.len();
    0.5 * (0..m)
        .map(|k| {
            let (p, q) = (v[k], v[(k + 1) % m]);
            p[0] * q[1] - p[1] * q[0]
        })
        .sum::<f64>()
}

// `rows` plus `near` copies `(c h, c θ)`, `c ∈ [1e-3, 1e3]`, an edge row's
// offset also times `1 + δ`, `|δ| ≤` [`NEAR_SHIFT`]; shuffled.
fn with_near_copies(seed: u64, mut rows: Rows, near: usize) -> Rows {
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    for _ in 0..near {
        let (h, t, made) = rows[rng.random_range(0..rows.len())];
        let c = 10f64.powf(rng.random_range(-3.0..3.0));
        let moved = match made {
            Made::Edge(_) => 1.0 + rng.random_range(-NEAR_SHIFT..=NEAR_SHIFT),
            Made::Redundant => 1.0,
        };
        rows.push(([c * h[0], c * h[1]], c * t * moved, made));
    }
    rows.shuffle(&mut rng);
    rows
}

proptest::proptest! {
    #![proptest_config(config(2022))]

    // Rows repeated up to a scale factor and rounding (and an offset change
    // below the repeat tolerance) are one half-plane: the polygon is the
    // generated one and the one built without the copies; each facet's row
    // is the lowest-index copy of its edge, every other copy redundant or a
    // duplicate of it.
    #[test]
    fn near_repeats_keep_the_lowest_index_row_and_the_same_polygon(
        seed in proptest::prelude::any::<u64>(),
        m in 3usize..12,
        extra in 0usize..4,
        repeats in 0usize..3,
        near in 1usize..8,
    ) {
        use proptest::prop_assert;
        use proptest::test_runner::TestCaseError;
        use crate::prec::GEOM_REPEAT_REL;
        let build = |rows: &Rows| {
            let h = DMatrix::from_fn(rows.len(), 2, |j, c| rows[j].0[c]);
            let th = DVector::from_fn(rows.len(), |j, _| rows[j].1);
            ConvexPolygon::from_halfplanes_mapped(&h, &th)
                .map_err(|e| TestCaseError::fail(e.to_string()))
        };
        let (v, base) = random_rows(seed, m, extra, repeats);
        let (once, once_map) = build(&base)?;
        let rows = with_near_copies(seed, base.clone(), near);
        let (w, map) = build(&rows)?;
        prop_assert!(map.n_rows() == rows.len() && map.n_facets() == m && w.len() == m);
        // A facet moves by at most NEAR_SHIFT · |θ|, |θ| ≤ |c| + r ≤ 2.42 r
        // ≤ 1.71 · scale (centre c in [−r, r]², vertex diameter ≥ √2 r): by
        // 0.43 GEOM_REPEAT_REL · scale; a vertex of normals φ ≥ 2π/21 apart by
        // 1 / sin(φ/2) ≤ 6.7 times that, plus rounding GEOM_ON_LINE_REL · scale.
        let tol = 4.0 * GEOM_REPEAT_REL * w.scale();
        let edge = |rows: &Rows, j: usize| match rows[j].2 {
            Made::Edge(e) => Ok(e),
            Made::Redundant => Err(TestCaseError::fail(format!("row {j} is redundant"))),
        };
        // Where edge e starts in the polygon built without the copies.
        let mut start_once = vec![[f64::NAN; 2]; m];
        for k in 0..m {
            start_once[edge(&base, once_map.row_of_facet(k))?] = once.vertices()[k];
        }
        for k in 0..m {
            let j = map.row_of_facet(k);
            let e = edge(&rows, j)?;
            let lowest = (0..rows.len()).find(|&i| rows[i].2 == Made::Edge(e));
            prop_assert!(lowest == Some(j), "facet {k}: row {j}, lowest copy {lowest:?}");
            prop_assert!(map.facet_of_row(j) == RowFate::Facet(k));
            let p = w.vertices()[k];
            prop_assert!(norm(sub(p, v[e])) <= tol, "vertex {k}: {p:?} vs {:?}", v[e]);
            prop_assert!(norm(sub(p, start_once[e])) <= tol, "vertex {k}: {p:?}");
        }
        for (j, &(_, _, made)) in rows.iter().enumerate() {
            let fate = map.facet_of_row(j);
            let ok = match (made, fate) {
                (Made::Redundant, RowFate::Redundant) => true,
                (Made::Edge(_), RowFate::Facet(k)) => map.row_of_facet(k) == j,
                (Made::Edge(e), RowFate::Redundant) => {
                    (0..m).any(|k| rows[map.row_of_facet(k)].2 == Made::Edge(e))
                }
                (Made::Edge(_), RowFate::Duplicate { of_row, facet }) => {
                    map.row_of_facet(facet) == of_row
                }
                _ => false,
            };
            prop_assert!(ok, "row {j} ({made:?}) is {fate:?}");
        }
        let area = shoelace(&v);
        // The perimeter (≤ 2π r ≤ 4.5 · scale) times the facets' move:
        // 2 · GEOM_REPEAT_REL · scale², allowed 4× that.
        let area_tol = 8.0 * GEOM_REPEAT_REL * w.scale() * w.scale();
        prop_assert!((shoelace(w.vertices()) - area).abs() <= area_tol, "area vs {area}");
        prop_assert!((shoelace(once.vertices()) - area).abs() <= area_tol);
        prop_assert!((w.area() - shoelace(w.vertices())).abs() <= area_tol);
    }
}
