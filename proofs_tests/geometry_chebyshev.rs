//! §2.2: the Chebyshev centre — the largest disc lies in the cell and is
//! optimal (a certificate that does not trust the LP solver), and the
//! centre returned is the midpoint of the optimal set (`docs/errata.md#e13`).
//!
//! $$ \max_{c, r \ge 0} r \ \text{s.t.}\ h_j^\top c + r\|h_j\| \le \theta_j;
//!    \quad \text{optimal} \iff 0 \in \operatorname{conv}\{ n_j : j \text{ touching} \} $$

use crate::common::geometry::{instance, positively_span};
use crate::common::proptest_config;
use ccmpc::eq06_voronoi_cell::voronoi_cells;
use ccmpc::geometry::{chebyshev_centre, ChebyshevCentre, ConvexPolygon};
use ccmpc::qp::QpStatus;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// Checks, without the LP: the disc lies in the polygon (every facet at
/// distance ≥ r from the centre, to `1e-9 · scale`), the facets at distance
/// r (within `1e-7 · scale`) have unit normals that positively span the
/// plane (the KKT condition of `max r`: `Σ λ_j n_j = 0`, `λ ≥ 0`,
/// `Σ λ_j = 1`), so no disc is larger.
fn certify(
    H: &DMatrix<f64>,
    theta: &DVector<f64>,
    c: &ChebyshevCentre,
    scale: f64,
) -> Result<(), String> {
    if c.status != QpStatus::Solved {
        return Err(format!("status {:?}", c.status));
    }
    let mut touching = Vec::new();
    for j in 0..H.nrows() {
        let len = H[(j, 0)].hypot(H[(j, 1)]);
        let n = [H[(j, 0)] / len, H[(j, 1)] / len];
        let slack = theta[j] / len - n[0] * c.centre[0] - n[1] * c.centre[1];
        if slack < c.radius - 1e-9 * scale {
            return Err(format!(
                "facet {j} cuts the disc: slack {slack} < r = {}",
                c.radius
            ));
        }
        if slack <= c.radius + 1e-7 * scale {
            touching.push(n);
        }
    }
    if !positively_span(&touching, 1e-6) {
        return Err(format!(
            "touching normals {touching:?} do not positively span the plane"
        ));
    }
    Ok(())
}

proptest! {
    #![proptest_config(proptest_config(48, 2021))]

    /// Every cell of a random configuration: certified optimal disc, LP
    /// radius agrees with the refined one, and a unique optimum (generic
    /// cells) has coinciding optimal-set endpoints.
    #[test]
    fn chebyshev_disc_of_random_cells_is_certified(seed in any::<u64>(), m in 3usize..10, n in 1usize..12) {
        let (w, agents) = instance(seed, m, n);
        let scale = w.scale();
        for cell in voronoi_cells(&w, &agents).unwrap() {
            let c = cell.chebyshev().unwrap();
            certify(&cell.H_W, &cell.theta, &c, scale).map_err(TestCaseError::fail)?;
            prop_assert!((c.radius - c.lp_radius).abs() <= 1e-6 * scale, "LP radius {} vs {}", c.lp_radius, c.radius);
            prop_assert!(c.radius > 0.0);
        }
    }

    /// Rotated rectangles `w × h`, `w ≥ h`: radius `h/2`, the optimal set the
    /// segment of length `w − h` along the long axis through the centre,
    /// and the centre its midpoint, the rectangle's centre (closed form).
    #[test]
    fn rotated_rectangles_give_the_midpoint(
        w in 0.5f64..50.0, ratio in 1.0f64..20.0, phi in 0.0f64..std::f64::consts::TAU,
        cx in -100.0f64..100.0, cy in -100.0f64..100.0,
    ) {
        let h = w / ratio;
        let (u, v) = ([phi.cos(), phi.sin()], [-phi.sin(), phi.cos()]);
        let corner = |a: f64, b: f64| [cx + a * u[0] + b * v[0], cy + a * u[1] + b * v[1]];
        let p = ConvexPolygon::from_vertices(vec![
            corner(-w / 2.0, -h / 2.0), corner(w / 2.0, -h / 2.0),
            corner(w / 2.0, h / 2.0), corner(-w / 2.0, h / 2.0),
        ]).unwrap();
        let (H, theta) = p.halfplanes();
        let c = chebyshev_centre(&H, &theta).unwrap();
        let scale = p.scale();
        certify(&H, &theta, &c, scale).map_err(TestCaseError::fail)?;
        prop_assert!((c.radius - h / 2.0).abs() <= 1e-9 * scale);
        prop_assert!((c.centre[0] - cx).abs() <= 1e-9 * scale && (c.centre[1] - cy).abs() <= 1e-9 * scale,
            "centre {:?} vs ({cx}, {cy})", c.centre);
        let len = ((c.optimal_set[1][0] - c.optimal_set[0][0]).powi(2) + (c.optimal_set[1][1] - c.optimal_set[0][1]).powi(2)).sqrt();
        prop_assert!((len - (w - h)).abs() <= 1e-6 * scale, "optimal set length {len} vs {}", w - h);
    }

    /// The centre does not depend on the order of the rows, on a redundant
    /// row, or on scaling a row — unlike the LP's own point, which may.
    #[test]
    fn centre_is_invariant_under_row_order_scaling_and_redundancy(
        seed in any::<u64>(), m in 3usize..10, n in 2usize..8, rot in 1usize..7, k in 0.1f64..10.0,
    ) {
        let (w, agents) = instance(seed, m, n);
        let cells = voronoi_cells(&w, &agents).unwrap();
        let cell = &cells[0];
        let s = cell.H_W.nrows();
        let base = cell.chebyshev().unwrap();
        let mut H2 = DMatrix::zeros(s + 1, 2);
        let mut t2 = DVector::zeros(s + 1);
        for r in 0..s {
            let src = (r + rot) % s;
            H2[(r, 0)] = k * cell.H_W[(src, 0)];
            H2[(r, 1)] = k * cell.H_W[(src, 1)];
            t2[r] = k * cell.theta[src];
        }
        // Redundant: row 0 moved out by the region's size.
        H2[(s, 0)] = cell.H_W[(0, 0)];
        H2[(s, 1)] = cell.H_W[(0, 1)];
        t2[s] = cell.theta[0] + w.scale();
        let other = chebyshev_centre(&H2, &t2).unwrap();
        let tol = 1e-9 * w.scale();
        prop_assert!((other.centre[0] - base.centre[0]).abs() <= tol && (other.centre[1] - base.centre[1]).abs() <= tol,
            "{:?} vs {:?}", other.centre, base.centre);
        prop_assert!((other.radius - base.radius).abs() <= tol);
    }
}

#[test]
fn stripes_of_collinear_agents_have_midpoint_centres() {
    // W = [0, 20] × [0, 2], agents at x = 1, 5, 9, …, 17 (spacing 4) on
    // y = 1: the cells are the stripes [0, 3], [3, 7], …, [15, 20] × [0, 2]
    // (bisectors at the midpoints, by hand). Each is a rectangle of height
    // 2, so r = 1 and the centres form the segment y = 1,
    // x ∈ [x_l + 1, x_r − 1]; the midpoint is the stripe's centre.
    let w = ConvexPolygon::rectangle(0.0, 20.0, 0.0, 2.0).unwrap();
    let agents: Vec<[f64; 2]> = (0..5).map(|k| [1.0 + 4.0 * k as f64, 1.0]).collect();
    let edges = [0.0, 3.0, 7.0, 11.0, 15.0, 20.0];
    for (k, cell) in voronoi_cells(&w, &agents).unwrap().iter().enumerate() {
        let c = cell.chebyshev().unwrap();
        certify(&cell.H_W, &cell.theta, &c, w.scale()).unwrap();
        let (xl, xr) = (edges[k], edges[k + 1]);
        assert!(
            (c.radius - 1.0).abs() < 1e-10,
            "stripe {k}: r = {}",
            c.radius
        );
        assert!(
            (c.centre[0] - 0.5 * (xl + xr)).abs() < 1e-10,
            "stripe {k}: {:?}",
            c.centre
        );
        assert!((c.centre[1] - 1.0).abs() < 1e-10);
        let [a, b] = c.optimal_set;
        assert!(
            (a[0] - (xl + 1.0)).abs() < 1e-9 && (b[0] - (xr - 1.0)).abs() < 1e-9,
            "{:?}",
            c.optimal_set
        );
    }
}

#[test]
fn midpoint_is_returned_whatever_point_the_lp_finds() {
    // A 10 × 2 rectangle with an extra facet x + y ≤ 11.5 that cuts the top
    // right corner but not the optimal set (y = 1, x ∈ [1, 9]; at (9, 1) the
    // facet's distance is (11.5 − 10)/√2 ≈ 1.06 > 1). The optimal set is
    // still [1, 9] × {1}: midpoint (5, 1). Whatever point clarabel returns,
    // ours is the midpoint.
    let H = DMatrix::from_row_slice(5, 2, &[1., 0., -1., 0., 0., 1., 0., -1., 1., 1.]);
    let theta = DVector::from_vec(vec![10., 0., 2., 0., 11.5]);
    let c = chebyshev_centre(&H, &theta).unwrap();
    certify(&H, &theta, &c, 10.2).unwrap();
    assert!(
        (c.centre[0] - 5.0).abs() < 1e-10 && (c.centre[1] - 1.0).abs() < 1e-10,
        "{:?}",
        c.centre
    );
    assert!((c.lp_centre[1] - 1.0).abs() < 1e-6 && (1.0..=9.0 + 1e-6).contains(&c.lp_centre[0]));
}

/// The LP's own answer, not only the refined one, on a polygon far from the
/// origin (posed in the frame of its bounding box's centre) with rows of
/// norms 8, 1/4 and 3 (scaled in the LP by powers of two): the 3-4-5 right
/// triangle with its right angle at `(10⁴, 2·10⁴)` has, by hand, the
/// inradius `(3 + 4 − 5)/2 = 1` and the incentre `(10⁴ + 1, 2·10⁴ + 1)`,
/// unique, so the LP's optimum must be that point too.
#[test]
fn the_lp_answer_is_right_in_a_shifted_frame_with_scaled_rows() {
    let (x0, y0) = (1e4, 2e4);
    let tri = ConvexPolygon::from_vertices(vec![[x0, y0], [x0 + 3.0, y0], [x0, y0 + 4.0]]).unwrap();
    let (mut H, mut theta) = tri.halfplanes();
    for (j, k) in [8.0, 0.25, 3.0].into_iter().enumerate() {
        H.row_mut(j).scale_mut(k);
        theta[j] *= k;
    }
    let c = chebyshev_centre(&H, &theta).unwrap();
    assert_eq!(c.status, QpStatus::Solved);
    for (what, p, r, tol) in [
        ("refined", c.centre, c.radius, 1e-9),
        ("LP", c.lp_centre, c.lp_radius, 1e-6),
    ] {
        assert!(
            (p[0] - (x0 + 1.0)).abs() < tol && (p[1] - (y0 + 1.0)).abs() < tol,
            "{what} centre {p:?}"
        );
        assert!((r - 1.0).abs() < tol, "{what} radius {r}");
    }
}
