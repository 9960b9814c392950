// Unit tests of eq. (6).

use super::*;

fn square() -> ConvexPolygon {
    ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap()
}

#[test]
fn one_agent_owns_the_whole_region() {
    let cell = voronoi_cell(&square(), &[[3.0, -2.0]], 0).unwrap();
    assert!((cell.area() - 400.0).abs() < 1e-12);
    let edges: Vec<_> = (0..4).map(|edge| FacetSource::Region { edge }).collect();
    assert_eq!(cell.sources, edges);
}

#[test]
fn errors_name_the_agents() {
    let w = square();
    let e = voronoi_cell(&w, &[[1.0, 1.0], [2.0, 2.0], [1.0, 1.0]], 2).unwrap_err();
    assert!(
        matches!(e, GeometryError::CoincidentAgents { i: 0, j: 2, .. }),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("agents 0 and 2 are at the same position"),
        "{e}"
    );
    let e = voronoi_cells(&w, &[[1.0, 1.0], [2.0, 2.0], [1.0, 1.0]]).unwrap_err();
    assert!(
        matches!(e, GeometryError::CoincidentAgents { i: 0, j: 2, .. }),
        "{e}"
    );
    let e = voronoi_cell(&w, &[[11.0, 0.0], [0.0, 0.0]], 0).unwrap_err();
    assert!(
        matches!(e, GeometryError::AgentOutsideRegion { agent: 0, .. }),
        "{e}"
    );
    // The tolerance is 1e-9 times the diagonal √800 of W's bounding box.
    assert_eq!(
        e.to_string(),
        "agent 0 at (11, 0) lies outside the region W: it violates a facet by 1 \
         (tolerance 2.82843e-8)"
    );
    // The other agent outside W does not stop agent 1's own cell …
    assert!(voronoi_cell(&w, &[[11.0, 0.0], [0.0, 0.0]], 1).is_ok());
    // … but all cells need all agents inside.
    let e = voronoi_cells(&w, &[[0.0, 0.0], [11.0, 0.0]]).unwrap_err();
    assert!(
        matches!(e, GeometryError::AgentOutsideRegion { agent: 1, .. }),
        "{e}"
    );
    assert_eq!(
        voronoi_cell(&w, &[], 0).unwrap_err(),
        GeometryError::NoAgents
    );
    let e = voronoi_cell(&w, &[[0.0, 0.0]], 1).unwrap_err();
    assert_eq!(e.to_string(), "agent index 1 is out of range for 1 agents");
    let e = voronoi_cell(&w, &[[0.0, f64::NAN]], 0).unwrap_err();
    assert_eq!(e.to_string(), "positions[0,1] = NaN is not finite");
}

#[test]
fn two_agents_split_along_their_bisector() {
    // Agents (−2, 0) and (4, 0): bisector x = 1 (by hand); agent 0 gets
    // [−10, 1] × [−10, 10], area 220, and the row (1, 0)·x ≤ 1.
    let cell = voronoi_cell(&square(), &[[-2.0, 0.0], [4.0, 0.0]], 0).unwrap();
    assert!((cell.area() - 220.0).abs() < 1e-10);
    let k = cell
        .sources
        .iter()
        .position(|s| *s == FacetSource::Neighbour { agent: 1 })
        .unwrap();
    assert!((cell.H_W[(k, 0)] - 1.0).abs() < 1e-15 && cell.H_W[(k, 1)].abs() < 1e-15);
    assert!((cell.theta[k] - 1.0).abs() < 1e-15);
    // The right edge of W (edge 1) is no longer a facet.
    assert!(!cell.sources.contains(&FacetSource::Region { edge: 1 }));
    assert_eq!(cell.sources.len(), 4);
}

#[test]
fn a_far_agent_contributes_no_row() {
    // Agent 2 at (−9, 0) is hidden behind agent 1 at (−5, 0) from agent
    // 0 at (5, 0): agent 0's cell is x ≥ 0 only.
    let cell = voronoi_cell(&square(), &[[5.0, 0.0], [-5.0, 0.0], [-9.0, 0.0]], 0).unwrap();
    assert_eq!(cell.neighbours().collect::<Vec<_>>(), vec![1]);
    assert!((cell.area() - 200.0).abs() < 1e-10);
}
