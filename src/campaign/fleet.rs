//! Random fleets for campaigns: a random convex region and starts in it.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::CampaignError;
use crate::experiment::{AgentStart, Region, Scenario};
use crate::geometry::clip::bbox;
use crate::geometry::ConvexPolygon;
use crate::linalg::Num;

/// How the agents' starts are drawn inside the region.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Starts {
    /// Uniform in the region.
    #[default]
    Uniform,
    /// About a uniform point: per axis a normal deviate of standard
    /// deviation [`CLUSTER_SPREAD`] × diameter, redrawn until in the region.
    Clustered,
}

/// The spread of clustered starts, as a fraction of the diameter.
pub const CLUSTER_SPREAD: f64 = 0.05;

/// The draws a start may take before the fleet is refused
/// ([`CampaignError::Placement`]).
pub const PLACEMENT_ATTEMPTS: usize = 10_000;

/// The most sides of a random region. [`RandomFleet::region`] redraws `s`
/// sorted uniform angles until every gap is at least half the even
/// spacing, which a draw achieves with probability `2^-(s-1)` (the
/// smallest of `s` spacings of the circle): at 16 sides one draw in 32 768,
/// so about a quarter of the trials' regions come within
/// [`PLACEMENT_ATTEMPTS`]; beyond, nearly none would, and a typed exponent
/// would allocate its angles before failing.
pub const MAX_SIDES: usize = 16;

/// A random fleet's law: agents, region and starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFleet {
    /// The number of agents, `[min, max]`, drawn uniformly.
    pub agents: [usize; 2],
    /// The number of sides of the region (at least 3).
    pub sides: usize,
    /// The diameter of the circle the region is inscribed in, m.
    pub diameter: f64,
    /// How the starts are drawn.
    #[serde(default)]
    pub starts: Starts,
    /// The smallest distance between two starts, m.
    #[serde(default = "default_separation")]
    pub min_separation: f64,
}

fn default_separation() -> f64 {
    1.0
}

impl RandomFleet {
    /// Checks the fleet's parameters.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] naming the field: `agents` not `1 ≤ min ≤
    /// max ≤` [`crate::experiment::MAX_AGENTS`], `sides` outside
    /// `3..=`[`MAX_SIDES`], `diameter` or `min_separation` not positive and
    /// finite. (Starts that do not fit: [`CampaignError::Placement`] when
    /// drawn.)
    pub fn validate(&self, field: &str) -> Result<(), CampaignError> {
        let invalid = |name: &str, value: String, expected: &str| CampaignError::Invalid {
            field: format!("{field}.{name}"),
            value,
            expected: expected.to_owned(),
        };
        let [lo, hi] = self.agents;
        if lo == 0 || lo > hi || hi > crate::experiment::MAX_AGENTS {
            return Err(invalid(
                "agents",
                format!("[{lo}, {hi}]"),
                &format!(
                    "[min, max] with 1 ≤ min ≤ max ≤ {}",
                    crate::experiment::MAX_AGENTS
                ),
            ));
        }
        if !(3..=MAX_SIDES).contains(&self.sides) {
            return Err(invalid(
                "sides",
                self.sides.to_string(),
                &format!(
                    "at least 3 and at most {MAX_SIDES} (a draw of s angles keeps its gaps with \
                     probability 2^-(s-1))"
                ),
            ));
        }
        for (name, v) in [
            ("diameter", self.diameter),
            ("min_separation", self.min_separation),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    name,
                    Num(v).to_string(),
                    "a positive finite length in m",
                ));
            }
        }
        Ok(())
    }

    /// Draws a convex region, [`RandomFleet::sides`] vertices on the circle
    /// of diameter [`RandomFleet::diameter`] about the origin at sorted
    /// uniform angles, redrawn while two neighbours are closer than half the
    /// regular spacing `2π/s`.
    ///
    /// # Errors
    /// [`CampaignError::Placement`] if no such angles are drawn in
    /// [`PLACEMENT_ATTEMPTS`] tries.
    pub fn region<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<ConvexPolygon, CampaignError> {
        let tau = std::f64::consts::TAU;
        let gap = 0.5 * tau / self.sides as f64;
        let r = 0.5 * self.diameter;
        for _ in 0..PLACEMENT_ATTEMPTS {
            let mut angles: Vec<f64> = (0..self.sides)
                .map(|_| rng.random_range(0.0..tau))
                .collect();
            angles.sort_by(f64::total_cmp);
            let wrap = angles[0] + tau - angles[self.sides - 1];
            if wrap < gap || angles.windows(2).any(|w| w[1] - w[0] < gap) {
                continue;
            }
            let vertices = angles.iter().map(|a| [r * a.cos(), r * a.sin()]).collect();
            return ConvexPolygon::from_vertices(vertices)
                .map_err(|e| CampaignError::Placement(format!("the region: {e}")));
        }
        Err(CampaignError::Placement(format!(
            "no {} angles at least {} rad apart in {PLACEMENT_ATTEMPTS} draws",
            self.sides,
            Num(gap)
        )))
    }

    /// Draws a fleet into `base`: agents, region ([`RandomFleet::region`])
    /// and starts ([`Starts`]), each start at least
    /// [`RandomFleet::min_separation`] from the others and half of it from
    /// the edges, at `base`'s first agent's altitude and velocity.
    ///
    /// # Errors
    /// [`CampaignError::Placement`] when a start cannot be placed in
    /// [`PLACEMENT_ATTEMPTS`] draws.
    pub fn scenario<R: Rng + ?Sized>(
        &self,
        base: &Scenario,
        rng: &mut R,
    ) -> Result<Scenario, CampaignError> {
        let n = rng.random_range(self.agents[0]..=self.agents[1]);
        let region = self.region(rng)?;
        let (lo, hi) = bbox(region.vertices()).expect("a polygon has vertices");
        let uniform = |rng: &mut R| {
            [
                rng.random_range(lo[0]..hi[0]),
                rng.random_range(lo[1]..hi[1]),
            ]
        };
        let sigma = CLUSTER_SPREAD * self.diameter;
        let centre = loop {
            let p = uniform(rng);
            if region.contains(p, 0.0) {
                break p;
            }
        };
        let template = base.agents.first().copied().unwrap_or(AgentStart {
            position: [0.0; 2],
            velocity: [0.0; 2],
            altitude: crate::paper::ALTITUDE,
        });
        let edge = -0.5 * self.min_separation;
        let mut starts: Vec<[f64; 2]> = Vec::with_capacity(n);
        for k in 0..n {
            let placed = (0..PLACEMENT_ATTEMPTS).find_map(|_| {
                let p = match self.starts {
                    Starts::Uniform => uniform(rng),
                    Starts::Clustered => {
                        let z: [f64; 2] = [
                            rng.sample(rand_distr::StandardNormal),
                            rng.sample(rand_distr::StandardNormal),
                        ];
                        [centre[0] + sigma * z[0], centre[1] + sigma * z[1]]
                    }
                };
                let apart = starts
                    .iter()
                    .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= self.min_separation);
                (region.contains(p, edge) && apart).then_some(p)
            });
            match placed {
                Some(p) => starts.push(p),
                None => {
                    return Err(CampaignError::Placement(format!(
                        "start {k} of {n}: no point {} m from the others and inside the region in {PLACEMENT_ATTEMPTS} draws",
                        Num(self.min_separation)
                    )))
                }
            }
        }
        let mut s = base.clone();
        s.region = Region {
            vertices: region.vertices().to_vec(),
        };
        s.agents = starts
            .into_iter()
            .map(|position| AgentStart {
                position,
                ..template
            })
            .collect();
        Ok(s)
    }
}
