//! Eq. (6) and §2.2/§4.4: Voronoi cells and Chebyshev centres on cases whose
//! values are derived by hand (each test says how).
//!
//! $$ \mathbb{V}_i = \{ x \in \mathbb{W} \mid H_{i,\mathbb{W}} x \le \theta_i \},
//!    \qquad c_i = \arg\max \{ r \mid B(c, r) \subset \mathbb{V}_i \} $$

use approx::assert_relative_eq;
use ccmpc::eq01_continuous_model::StateLayout;
use ccmpc::eq06_voronoi_cell::{voronoi_cell, voronoi_cells, FacetSource, VoronoiCell};
use ccmpc::geometry::{chebyshev_centre, ConvexPolygon, GeometryError};
use ccmpc::qp::QpStatus;

fn has_vertex(cell: &VoronoiCell, p: [f64; 2], tol: f64) -> bool {
    cell.vertices()
        .iter()
        .any(|v| (v[0] - p[0]).hypot(v[1] - p[1]) <= tol)
}

#[test]
fn section_4_start_gives_four_quadrants_centred_at_five() {
    // W = [−10, 10]², agents (1,1), (1,−1), (−1,1), (−1,−1) (§4.4). By
    // symmetry the bisectors are the axes: cell i is the quadrant of its
    // agent, a 10 × 10 square, whose incircle has centre (±5, ±5) and
    // radius 5, touching all four sides. The diagonal neighbour's bisector
    // (x + y = 0 for agents 1 and 4) meets the quadrant in one point only,
    // so it is no facet.
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let agents = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
    let cells = voronoi_cells(&w, &agents).unwrap();
    for (i, cell) in cells.iter().enumerate() {
        let (sx, sy) = (agents[i][0].signum(), agents[i][1].signum());
        assert_relative_eq!(cell.area(), 100.0, max_relative = 1e-12);
        for corner in [
            [0.0, 0.0],
            [10.0 * sx, 0.0],
            [10.0 * sx, 10.0 * sy],
            [0.0, 10.0 * sy],
        ] {
            assert!(
                has_vertex(cell, corner, 1e-12),
                "cell {i} lacks {corner:?}: {:?}",
                cell.vertices()
            );
        }
        assert_eq!(cell.sources.len(), 4);
        let diagonal = 3 - i; // (1,1)↔(−1,−1), (1,−1)↔(−1,1)
        assert!(!cell
            .sources
            .contains(&FacetSource::Neighbour { agent: diagonal }));
        assert_eq!(cell.neighbours().count(), 2);
        let c = cell.chebyshev().unwrap();
        assert_eq!(c.status, QpStatus::Solved);
        assert_relative_eq!(c.centre[0], 5.0 * sx, epsilon = 1e-10);
        assert_relative_eq!(c.centre[1], 5.0 * sy, epsilon = 1e-10);
        assert_relative_eq!(c.radius, 5.0, epsilon = 1e-10);
        assert_eq!(c.touching.len(), 4);
        // The extended cell for x = [x, v_x, y, v_y] (§4): columns 0 and 2
        // carry H_W, columns 1 and 3 are zero, and the centre's state
        // [c_x, 0, c_y, 0] satisfies H_i x ≤ θ_i with slack exactly r on
        // every row (all four touch).
        let H = cell.extended(StateLayout::new(1, 1)).unwrap();
        assert_eq!(H.shape(), (4, 4));
        assert_eq!(H.column(0), cell.H_W.column(0));
        assert_eq!(H.column(2), cell.H_W.column(1));
        assert!(H
            .column(1)
            .iter()
            .chain(H.column(3).iter())
            .all(|v| v.abs() == 0.0));
        let x0 = nalgebra::DVector::from_vec(vec![c.centre[0], 0.0, c.centre[1], 0.0]);
        let slack = &cell.theta - &H * x0;
        assert!(slack.iter().all(|s| (s - 5.0).abs() < 1e-9), "{slack}");
    }
}

#[test]
fn triangle_incentre_and_inradius_in_closed_form() {
    // Triangle A, B, C with opposite side lengths a, b, c: incentre
    // (a A + b B + c C)/(a + b + c), inradius 2·area/(a + b + c)
    // (any geometry text, e.g. Coxeter, Introduction to Geometry, §1.4).
    let (A, B, C) = ([0.0, 0.0], [7.0, 1.0], [2.0, 5.0]);
    let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let (a, b, c) = (d(B, C), d(C, A), d(A, B));
    let per = a + b + c;
    let area = 0.5 * ((B[0] - A[0]) * (C[1] - A[1]) - (B[1] - A[1]) * (C[0] - A[0]));
    let incentre = [
        (a * A[0] + b * B[0] + c * C[0]) / per,
        (a * A[1] + b * B[1] + c * C[1]) / per,
    ];
    let t = ConvexPolygon::from_vertices(vec![A, B, C]).unwrap();
    assert_relative_eq!(t.area(), area, max_relative = 1e-14);
    let (H, theta) = t.halfplanes();
    let cc = chebyshev_centre(&H, &theta).unwrap();
    assert_eq!(cc.status, QpStatus::Solved);
    assert_relative_eq!(cc.radius, 2.0 * area / per, epsilon = 1e-10);
    assert_relative_eq!(cc.centre[0], incentre[0], epsilon = 1e-10);
    assert_relative_eq!(cc.centre[1], incentre[1], epsilon = 1e-10);
    assert_eq!(cc.touching, vec![0, 1, 2]);
    // The 3-4-5 right triangle: r = (3 + 4 − 5)/2 = 1, incentre (1, 1).
    let t = ConvexPolygon::from_vertices(vec![[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]).unwrap();
    let (H, theta) = t.halfplanes();
    let cc = chebyshev_centre(&H, &theta).unwrap();
    assert_relative_eq!(cc.radius, 1.0, epsilon = 1e-10);
    assert_relative_eq!(cc.centre[0], 1.0, epsilon = 1e-10);
    assert_relative_eq!(cc.centre[1], 1.0, epsilon = 1e-10);
}

#[test]
fn one_agent_in_a_regular_hexagon() {
    // Regular hexagon of circumradius R = 3 centred at (2, −1): area
    // (3√3/2) R², inradius R cos(π/6) = R√3/2, centre the hexagon's centre;
    // the single agent's cell is the whole hexagon (no bisector), and the
    // incircle touches all six sides.
    let R = 3.0;
    let v: Vec<[f64; 2]> = (0..6)
        .map(|k| {
            let a = std::f64::consts::PI / 3.0 * k as f64;
            [2.0 + R * a.cos(), -1.0 + R * a.sin()]
        })
        .collect();
    let hex = ConvexPolygon::from_vertices(v).unwrap();
    let cell = voronoi_cell(&hex, &[[3.0, 0.5]], 0).unwrap();
    assert_relative_eq!(cell.area(), 1.5 * 3f64.sqrt() * R * R, max_relative = 1e-13);
    assert_eq!(
        cell.sources,
        (0..6)
            .map(|edge| FacetSource::Region { edge })
            .collect::<Vec<_>>()
    );
    let c = cell.chebyshev().unwrap();
    assert_relative_eq!(c.radius, R * 3f64.sqrt() / 2.0, epsilon = 1e-10);
    assert_relative_eq!(c.centre[0], 2.0, epsilon = 1e-10);
    assert_relative_eq!(c.centre[1], -1.0, epsilon = 1e-10);
    assert_eq!(c.touching.len(), 6);
    let g = cell.centroid();
    assert_relative_eq!(g[0], 2.0, epsilon = 1e-12);
    assert_relative_eq!(g[1], -1.0, epsilon = 1e-12);
}

#[test]
fn two_agents_one_bisector_and_rectangular_cells() {
    // Agents (−2, 0) and (4, 0) in [−10, 10]²: bisector x = 1. Cell 0 is
    // [−10, 1] × [−10, 10] (11 × 20): r = 5.5, centres x = −4.5,
    // y ∈ [−4.5, 4.5], midpoint (−4.5, 0). Cell 1 is [1, 10] × [−10, 10]
    // (9 × 20): r = 4.5, centres x = 5.5, y ∈ [−5.5, 5.5], midpoint (5.5, 0).
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let cells = voronoi_cells(&w, &[[-2.0, 0.0], [4.0, 0.0]]).unwrap();
    assert_relative_eq!(cells[0].area(), 220.0, max_relative = 1e-13);
    assert_relative_eq!(cells[1].area(), 180.0, max_relative = 1e-13);
    let expect = [(5.5, [-4.5, 0.0], 4.5), (4.5, [5.5, 0.0], 5.5)];
    for (cell, (r, centre, half)) in cells.iter().zip(expect) {
        let c = cell.chebyshev().unwrap();
        assert_relative_eq!(c.radius, r, epsilon = 1e-10);
        assert_relative_eq!(c.centre[0], centre[0], epsilon = 1e-10);
        assert_relative_eq!(c.centre[1], centre[1], epsilon = 1e-10);
        assert_relative_eq!(c.optimal_set[0][1], -half, epsilon = 1e-8);
        assert_relative_eq!(c.optimal_set[1][1], half, epsilon = 1e-8);
        assert_eq!(cell.neighbours().count(), 1);
    }
}

#[test]
fn nearly_collinear_agents_give_tilted_stripes() {
    // W = [−8, 8] × [−1, 1], agents (−6, δ), (−2, −δ), (2, δ), (6, −δ).
    // The bisector of (−6, δ) and (−2, −δ) is 4x − 2δy = −16, i.e.
    // x = −4 + (δ/2) y; of (−2, −δ) and (2, δ) it is x = −(δ/2) y; of (2, δ)
    // and (6, −δ), x = 4 + (δ/2) y (by hand). Each passes through a point
    // on y = 0 at the stripe boundary and is symmetric about it, so every
    // cell has area exactly 8 and agent 1's cell has the vertices
    // (−4 ∓ δ/2, ∓1) and (±δ/2, ∓1).
    for delta in [1e-3, 1e-6, 1e-9] {
        let w = ConvexPolygon::rectangle(-8.0, 8.0, -1.0, 1.0).unwrap();
        let agents = [[-6.0, delta], [-2.0, -delta], [2.0, delta], [6.0, -delta]];
        let cells = voronoi_cells(&w, &agents).unwrap();
        for (i, cell) in cells.iter().enumerate() {
            assert_relative_eq!(cell.area(), 8.0, max_relative = 1e-12);
            let nb: Vec<usize> = cell.neighbours().collect();
            assert_eq!(
                nb.len(),
                if i == 0 || i == 3 { 1 } else { 2 },
                "cell {i}: {nb:?}"
            );
        }
        let h = delta / 2.0;
        for p in [[-4.0 - h, -1.0], [h, -1.0], [-h, 1.0], [-4.0 + h, 1.0]] {
            assert!(
                has_vertex(&cells[1], p, 1e-12),
                "δ = {delta}: {p:?} not in {:?}",
                cells[1].vertices()
            );
        }
    }
}

#[test]
fn exactly_collinear_agents_and_the_delaunay_route() {
    // Collinear agents (spade's degenerate triangulation, a chain of edges):
    // W = [0, 12] × [−3, 3], agents at x = 1, 2, 6, 11 on y = 0: bisectors
    // at x = 1.5, 4, 8.5 (midpoints), cells [0,1.5], [1.5,4], [4,8.5],
    // [8.5,12] × [−3,3].
    let w = ConvexPolygon::rectangle(0.0, 12.0, -3.0, 3.0).unwrap();
    let agents = [[6.0, 0.0], [1.0, 0.0], [11.0, 0.0], [2.0, 0.0]];
    let cells = voronoi_cells(&w, &agents).unwrap();
    let widths = [4.5, 1.5, 3.5, 2.5];
    for (cell, wd) in cells.iter().zip(widths) {
        assert_relative_eq!(cell.area(), 6.0 * wd, max_relative = 1e-13);
    }
}

#[test]
fn agent_on_the_boundary_and_at_a_corner() {
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    // On the right edge: agents (10, 0) and (0, 0), bisector x = 5; cell 0
    // is [5, 10] × [−10, 10], area 100, and contains its agent.
    let cell = voronoi_cell(&w, &[[10.0, 0.0], [0.0, 0.0]], 0).unwrap();
    assert_relative_eq!(cell.area(), 100.0, max_relative = 1e-13);
    assert!(cell.polygon.contains([10.0, 0.0], 1e-12));
    // At the corner (10, 10) with (0, 0): bisector x + y = 10; the cell is
    // the right isosceles triangle (10,0), (10,10), (0,10) of legs 10, area
    // 50, inradius (10 + 10 − 10√2)/2 = 10 − 5√2, incentre (10 − r, 10 − r).
    let cell = voronoi_cell(&w, &[[10.0, 10.0], [0.0, 0.0]], 0).unwrap();
    assert_relative_eq!(cell.area(), 50.0, max_relative = 1e-13);
    let c = cell.chebyshev().unwrap();
    let r = 10.0 - 5.0 * 2f64.sqrt();
    assert_relative_eq!(c.radius, r, epsilon = 1e-10);
    assert_relative_eq!(c.centre[0], 10.0 - r, epsilon = 1e-10);
    assert_relative_eq!(c.centre[1], 10.0 - r, epsilon = 1e-10);
    // Off the boundary by rounding (1e-13 ≪ 1e-9 · scale) is inside; by 1e-3
    // it is reported.
    assert!(voronoi_cell(&w, &[[10.0 + 1e-13, 0.0], [0.0, 0.0]], 0).is_ok());
    let e = voronoi_cell(&w, &[[10.001, 0.0], [0.0, 0.0]], 0).unwrap_err();
    assert!(
        matches!(e, GeometryError::AgentOutsideRegion { agent: 0, .. }),
        "{e}"
    );
}

#[test]
fn coincident_agents_are_named_by_both_routes() {
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let agents = [[0.0, 0.0], [3.0, 3.0], [5.0, 5.0], [3.0, 3.0 + 1e-12]];
    for e in [
        voronoi_cell(&w, &agents, 1).unwrap_err(),
        voronoi_cells(&w, &agents).unwrap_err(),
    ] {
        match e {
            GeometryError::CoincidentAgents {
                i: 1,
                j: 3,
                distance,
                ..
            } => assert!(distance < 2e-12),
            other => panic!("expected agents 1 and 3, got {other}"),
        }
    }
}

/// With two coincident pairs, both all-cells routes name the one with the
/// lowest index: agents 0 and 4 rather than 1 and 3.
#[test]
fn of_two_coincident_pairs_the_lowest_is_named() {
    use ccmpc::eq06_voronoi_cell::voronoi_cells_par;
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let agents = [
        [0.0, 0.0],
        [3.0, 3.0],
        [5.0, 5.0],
        [3.0, 3.0 + 1e-12],
        [1e-12, 0.0],
    ];
    for e in [
        voronoi_cells(&w, &agents).unwrap_err(),
        voronoi_cells_par(&w, &agents).unwrap_err(),
    ] {
        assert!(
            matches!(e, GeometryError::CoincidentAgents { i: 0, j: 4, .. }),
            "{e}"
        );
    }
}
