//! The smallest distance between two agents over every inner step, exact,
//! in linear time per step.
//!
//! The summary reports `min over inner steps t, over pairs i < j of
//! ‖p_i(t) − p_j(t)‖`. [`Proximity`] keeps a Verlet list (Verlet 1967): at
//! a rebuild, with every agent at its anchor `a_i`, the pairs with
//! `‖a_i − a_j‖ ≤ r`, `r = d* + 2m`, `d*` the smallest distance so far and
//! `m > 0` a margin. With `D` the largest displacement from the anchors, a
//! pair outside the list is at least `r − 2D` apart, so while `r − 2D ≥ d*`
//! the candidates alone give the exact minimum; otherwise the list is
//! rebuilt. A step costs `O(N)` plus the candidates, a rebuild
//! `O(N + pairs)`. The minimum and its time are bit-identical to the
//! all-pairs scan of `distance` (`proximity::tests`).

use std::collections::HashMap;

/// The running minimum distance between agents (module docs).
#[derive(Debug, Clone)]
pub(crate) struct Proximity {
    /// Positions at the last rebuild.
    anchor: Vec<[f64; 2]>,
    /// The candidate pairs `(i, j)`, `i < j`.
    pairs: Vec<(usize, usize)>,
    /// The radius `r` of the last rebuild.
    radius: f64,
    /// The smallest distance so far and when it was reached.
    best: (f64, f64),
    /// Rebuilds done (for the tests).
    rebuilds: usize,
}

/// The distance the summary reports for agents `i < j`.
fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// `‖a − b‖²`, a filter before [`distance`].
fn squared(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// The grid cell of `p` for cell size `s`.
fn cell(p: [f64; 2], s: f64) -> (i64, i64) {
    ((p[0] / s).floor() as i64, (p[1] / s).floor() as i64)
}

/// Every pair `i < j` in the same or adjacent cells of a grid of cell size
/// `s` (a superset of the pairs within `s`), with its distance.
fn near_pairs(points: &[[f64; 2]], s: f64) -> Vec<(usize, usize, f64)> {
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, &p) in points.iter().enumerate() {
        grid.entry(cell(p, s)).or_default().push(i);
    }
    let mut out = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        let (cx, cy) = cell(p, s);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(members) = grid.get(&(cx + dx, cy + dy)) {
                    for &j in members.iter().filter(|&&j| j > i) {
                        out.push((i, j, distance(p, points[j])));
                    }
                }
            }
        }
    }
    out
}

/// The exact closest-pair distance of `points` (at least two, all
/// finite), on a grid whose cell size `s` doubles until a pair lies within
/// `s`.
fn closest_pair(points: &[[f64; 2]]) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    // About one point per cell if they were spread evenly.
    let mut s = (extent / (points.len() as f64).sqrt()).max(f64::MIN_POSITIVE);
    loop {
        let best = near_pairs(points, s)
            .into_iter()
            .map(|(_, _, d)| d)
            .fold(f64::INFINITY, f64::min);
        // Every pair closer than s was seen; the extent bounds them all.
        if best <= s || s > 2.0 * extent {
            return best;
        }
        s *= 2.0;
    }
}

impl Proximity {
    /// A tracker that has seen nothing (minimum `(∞, 0)`, as for one agent).
    pub(crate) fn new() -> Self {
        Self {
            anchor: Vec::new(),
            pairs: Vec::new(),
            radius: f64::INFINITY,
            best: (f64::INFINITY, 0.0),
            rebuilds: 0,
        }
    }

    /// The smallest distance so far and the time it was first reached.
    pub(crate) fn best(&self) -> (f64, f64) {
        self.best
    }

    /// Rebuilds of the candidate list so far.
    #[cfg(test)]
    pub(crate) fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// Forgets the anchors, keeping the minimum, so that the next
    /// [`Proximity::observe`] may be of other agents (one lost or back).
    pub(crate) fn forget(&mut self) {
        self.anchor.clear();
    }

    /// Observes the positions at time `t` (the same agents, in the same
    /// order, since the first call or the last [`Proximity::forget`]).
    pub(crate) fn observe(&mut self, positions: &[[f64; 2]], t: f64) {
        if positions.len() < 2 {
            return;
        }
        if self.anchor.is_empty() {
            let d = closest_pair(positions);
            self.rebuild(positions, d);
        } else {
            // best is finite here: the first call found the closest pair
            // among its candidates.
            // D from the largest squared displacement, one square root,
            // rounded up by a few ulps so that it is never below the exact
            // displacement (the bound needs only D ≥ the true one).
            let moved_sq = positions
                .iter()
                .zip(&self.anchor)
                .map(|(&p, &a)| squared(p, a))
                .fold(0.0, f64::max);
            let moved = moved_sq.sqrt() * (1.0 + 8.0 * f64::EPSILON);
            if self.radius - 2.0 * moved < self.best.0 {
                let d = self.best.0;
                self.rebuild(positions, d);
            }
        }
        // Only a pair that can beat the best so far needs its distance: its
        // squared distance is at most best² to rounding (a relative 1e-9
        // covers the few ulps between the two computations).
        let cutoff = self.best.0 * self.best.0 * (1.0 + 1e-9);
        let step_min = self
            .pairs
            .iter()
            .filter(|&&(i, j)| squared(positions[i], positions[j]) <= cutoff)
            .map(|&(i, j)| distance(positions[i], positions[j]))
            .fold(f64::INFINITY, f64::min);
        if step_min < self.best.0 {
            self.best = (step_min, t);
        }
    }

    /// New anchors at `positions` and the pairs within `r = d + 2m`,
    /// `m = max(d, 1e-6)` (`d` finite: the smallest distance so far, or the
    /// closest pair's before the first step).
    fn rebuild(&mut self, positions: &[[f64; 2]], d: f64) {
        let margin = d.max(1e-6);
        let r = d + 2.0 * margin;
        self.pairs = near_pairs(positions, r)
            .into_iter()
            .filter(|&(_, _, dist)| dist <= r)
            .map(|(i, j, _)| (i, j))
            .collect();
        self.anchor = positions.to_vec();
        self.radius = r;
        self.rebuilds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    // The all-pairs scan the tracker replaces.
    fn brute(steps: &[Vec<[f64; 2]>]) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        for (k, p) in steps.iter().enumerate() {
            for i in 0..p.len() {
                for j in i + 1..p.len() {
                    let d = distance(p[i], p[j]);
                    if d < best.0 {
                        best = (d, k as f64);
                    }
                }
            }
        }
        best
    }

    // Random walks of `n` agents over `k` steps with step length `v`.
    fn walks(seed: u64, n: usize, k: usize, v: f64) -> Vec<Vec<[f64; 2]>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut p: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random::<f64>() * 100.0, rng.random::<f64>() * 100.0])
            .collect();
        let mut out = Vec::with_capacity(k);
        for _ in 0..k {
            for q in &mut p {
                q[0] += v * (rng.random::<f64>() - 0.5);
                q[1] += v * (rng.random::<f64>() - 0.5);
            }
            out.push(p.clone());
        }
        out
    }

    #[test]
    fn the_tracker_equals_the_all_pairs_scan_bit_for_bit() {
        for (seed, n, v) in [
            (1, 2, 0.5),
            (2, 30, 0.1),
            (3, 200, 2.0),
            (4, 60, 20.0),
            (5, 9, 0.0),
        ] {
            let steps = walks(seed, n, 80, v);
            let mut t = Proximity::new();
            for (k, p) in steps.iter().enumerate() {
                t.observe(p, k as f64);
            }
            let (d, at) = brute(&steps);
            assert_eq!(t.best().0.to_bits(), d.to_bits(), "seed {seed}");
            assert_eq!(t.best().1.to_bits(), at.to_bits(), "seed {seed}");
        }
    }

    #[test]
    fn slow_agents_are_rarely_rebuilt_and_fast_ones_are_still_exact() {
        let steps = walks(7, 300, 200, 0.01);
        let mut t = Proximity::new();
        for (k, p) in steps.iter().enumerate() {
            t.observe(p, k as f64);
        }
        assert!(t.rebuilds() < 20, "{} rebuilds", t.rebuilds());
        assert_eq!(t.best().0.to_bits(), brute(&steps).0.to_bits());
    }

    #[test]
    fn coincident_and_single_agents() {
        let mut t = Proximity::new();
        t.observe(&[[1.0, 1.0]], 0.0);
        assert_eq!(t.best(), (f64::INFINITY, 0.0));
        let mut t = Proximity::new();
        t.observe(&[[1.0, 1.0], [1.0, 1.0], [5.0, 5.0]], 0.5);
        assert_eq!(t.best(), (0.0, 0.5));
        t.observe(&[[1.0, 1.0], [2.0, 1.0], [5.0, 5.0]], 1.0);
        assert_eq!(t.best(), (0.0, 0.5));
    }
}
