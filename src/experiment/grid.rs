//! A fleet of any size for the large-fleet measurements (an extension
//! beyond the paper): agents on a jittered square grid.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenario::{AgentStart, Region, Scenario, ScenarioError};

/// The grid spacing of [`Scenario::with_grid`], m.
pub const GRID_SPACING: f64 = 10.0;

/// The largest jitter of [`Scenario::with_grid`] along each axis, m.
pub const GRID_JITTER: f64 = 2.0;

impl Scenario {
    /// Returns this scenario with `k × k` agents on a grid: the region
    /// becomes `[0, 10 k]²` and agent `a = k i + j` starts at
    /// `(5 + 10 i, 5 + 10 j)` moved by up to 2 m along each axis (uniform,
    /// `x` then `y`, seeded with `seed`), with the first agent's altitude
    /// and velocity; other fields are kept. The fleet of
    /// `benches/whole_run.rs` and `docs/performance.md#large-fleets`
    /// (`four_uav --grid K`).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] (`grid`) for `k = 0` or a side beyond
    /// [`crate::prec::GEOM_MAX_COORD`]; as [`Scenario::validate`] for the
    /// result.
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::Scenario;
    /// let s = Scenario::default().with_grid(3, 17).unwrap();
    /// assert_eq!(s.agents.len(), 9);
    /// assert_eq!(s.region.vertices[2], [30.0, 30.0]);
    /// let p = s.agents[5].position; // i = 1, j = 2: cell centre (15, 25)
    /// assert!((p[0] - 15.0).abs() <= 2.0 && (p[1] - 25.0).abs() <= 2.0);
    /// assert!(Scenario::default().with_grid(0, 17).is_err());
    /// ```
    pub fn with_grid(mut self, k: usize, seed: u64) -> Result<Self, ScenarioError> {
        let side = GRID_SPACING * k as f64;
        let agents = k.saturating_mul(k);
        if k == 0 || side > crate::prec::GEOM_MAX_COORD || agents > super::MAX_AGENTS {
            return Err(ScenarioError::Invalid {
                field: "grid".to_owned(),
                value: k.to_string(),
                expected: format!(
                    "at least 1 agent per side, a side of at most {} m and at most {} agents in all ({} per side)",
                    crate::linalg::Num(crate::prec::GEOM_MAX_COORD),
                    super::MAX_AGENTS,
                    super::MAX_AGENTS.isqrt()
                ),
            });
        }
        let template = self.agents.first().copied().unwrap_or(AgentStart {
            position: [0.0; 2],
            velocity: [0.0; 2],
            altitude: crate::paper::ALTITUDE,
        });
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let half = 0.5 * GRID_SPACING;
        self.region = Region {
            vertices: vec![[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]],
        };
        self.agents = (0..k * k)
            .map(|a| {
                let (i, j) = ((a / k) as f64, (a % k) as f64);
                let mut jitter = || 2.0 * GRID_JITTER * (rng.random::<f64>() - 0.5);
                AgentStart {
                    position: [
                        half + GRID_SPACING * i + jitter(),
                        half + GRID_SPACING * j + jitter(),
                    ],
                    ..template
                }
            })
            .collect();
        self.validate()?;
        Ok(self)
    }
}
