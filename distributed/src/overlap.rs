//! The overlap of two cells, which tells whether the agents computed
//! their partitions from different estimates.

/// An overlap of two cells counts when its area exceeds this share of the
/// area of `W`: far above rounding (cells of one partition meet along an
/// edge), far below any area a vehicle occupies.
pub const OVERLAP_REL: f64 = 1e-9;

/// The area of the intersection of the convex polygons `a` and `b`
/// (vertices counter-clockwise, as the cells of
/// [`ccmpc::experiment::StepRow::cell`]), m²: `a` clipped by each edge of
/// `b` (Sutherland–Hodgman), then the shoelace formula. Two cells of one
/// partition meet along an edge, an intersection of zero area to rounding;
/// two cells computed from different estimates can overlap.
#[must_use]
pub fn overlap_area(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let mut clipped: Vec<[f64; 2]> = a.to_vec();
    for (i, &p) in b.iter().enumerate() {
        let q = b[(i + 1) % b.len()];
        // Inside: to the left of p → q.
        let side = |v: [f64; 2]| (q[0] - p[0]) * (v[1] - p[1]) - (q[1] - p[1]) * (v[0] - p[0]);
        let input = std::mem::take(&mut clipped);
        for (j, &u) in input.iter().enumerate() {
            let v = input[(j + 1) % input.len()];
            let (su, sv) = (side(u), side(v));
            if su >= 0.0 {
                clipped.push(u);
            }
            if (su >= 0.0) != (sv >= 0.0) {
                let t = su / (su - sv);
                clipped.push([u[0] + t * (v[0] - u[0]), u[1] + t * (v[1] - u[1])]);
            }
        }
        if clipped.is_empty() {
            return 0.0;
        }
    }
    let n = clipped.len();
    let twice: f64 = (0..n)
        .map(|i| {
            let (u, v) = (clipped[i], clipped[(i + 1) % n]);
            u[0] * v[1] - v[0] * u[1]
        })
        .sum();
    (0.5 * twice).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The intersection areas of hand-drawn squares and triangles.
    #[test]
    fn overlaps_are_the_areas_of_the_intersections() {
        let square = |x: f64, y: f64, side: f64| {
            vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]]
        };
        let unit = square(0.0, 0.0, 1.0);
        // Offset by half a side in x: half the area; in x and y: a quarter.
        assert_eq!(overlap_area(&unit, &square(0.5, 0.0, 1.0)), 0.5);
        assert_eq!(overlap_area(&unit, &square(0.5, 0.5, 1.0)), 0.25);
        // Inside, either way round; disjoint; meeting along an edge.
        assert_eq!(overlap_area(&unit, &square(0.25, 0.25, 0.5)), 0.25);
        assert_eq!(overlap_area(&square(0.25, 0.25, 0.5), &unit), 0.25);
        assert_eq!(overlap_area(&unit, &square(3.0, 0.0, 1.0)), 0.0);
        assert_eq!(overlap_area(&unit, &square(1.0, 0.0, 1.0)), 0.0);
        // The triangle under the diagonal y = x of the square [0, 2]²
        // clipped by the unit square: the unit square's lower triangle.
        let triangle = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]];
        assert_eq!(overlap_area(&unit, &triangle), 0.5);
        // Two cells of one partition of [0, 2]² by the line x = 0.8.
        let left = vec![[0.0, 0.0], [0.8, 0.0], [0.8, 2.0], [0.0, 2.0]];
        let right = vec![[0.8, 0.0], [2.0, 0.0], [2.0, 2.0], [0.8, 2.0]];
        assert!(overlap_area(&left, &right) < 1e-15);
    }
}
