//! A fleet's control round: the cells (6) of the estimated positions, then
//! every agent's [`DeploymentAgent::control`] in parallel.

use nalgebra::DVector;
use rayon::prelude::*;

use super::agent::{AgentError, AgentStep, DeploymentAgent};
use super::fleet_error::FleetError;
use super::round::{Member, Round};
use crate::eq06_voronoi_cell::{TieGroup, VoronoiCell};
use crate::ext_safeguard::Safeguard;
use crate::geometry::ConvexPolygon;
use crate::qp::{ClarabelBackend, QpBackend};

/// What one round computed.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetRound {
    /// The cells, agent by agent.
    pub cells: Vec<VoronoiCell>,
    /// The agents' steps, in the same order.
    pub steps: Vec<AgentStep>,
    /// Per agent: its estimate lay outside `W` and the nearest point of `W`
    /// stood in for it.
    pub estimate_outside_region: Vec<bool>,
    /// The groups of agents whose generators coincided, their common cell
    /// split by the tie-break of
    /// [`voronoi_partition`](crate::eq06_voronoi_cell::voronoi_partition)
    /// (beyond the paper); usually empty.
    pub ties: Vec<TieGroup>,
}

/// A fleet deployed in the region `W`: one [`DeploymentAgent`] per vehicle.
#[derive(Debug, Clone)]
pub struct Fleet<B: QpBackend = ClarabelBackend> {
    region: ConvexPolygon,
    agents: Vec<DeploymentAgent<B>>,
}

impl<B: QpBackend + Send> Fleet<B> {
    /// Builds the fleet of `agents` in `region`.
    ///
    /// # Errors
    /// [`FleetError::NoAgents`] for an empty fleet.
    ///
    /// # Example
    /// ```
    /// use ccmpc::{nalgebra::DVector, ConvexPolygon, DeploymentAgent, Fleet};
    /// let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    /// let agent = DeploymentAgent::paper().unwrap();
    /// let mut fleet = Fleet::new(w, vec![agent; 4]).unwrap();
    /// let estimates: Vec<DVector<f64>> = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]
    ///     .iter()
    ///     .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
    ///     .collect();
    /// let round = fleet.round(&estimates, &DVector::zeros(4)).unwrap();
    /// // §4.4: each agent's cell is its quadrant, of centre (±5, ±5).
    /// assert_eq!(round.steps[1].centre.centre, [5.0, -5.0]);
    /// assert!(round.steps.iter().all(|s| s.plan().is_some()));
    /// ```
    pub fn new(region: ConvexPolygon, agents: Vec<DeploymentAgent<B>>) -> Result<Self, FleetError> {
        if agents.is_empty() {
            return Err(FleetError::NoAgents);
        }
        Ok(Self { region, agents })
    }

    /// The region `W`.
    #[must_use]
    pub fn region(&self) -> &ConvexPolygon {
        &self.region
    }

    /// The agents.
    #[must_use]
    pub fn agents(&self) -> &[DeploymentAgent<B>] {
        &self.agents
    }

    /// Runs one control round from the estimates `x̂_i(k)` and the known
    /// mean `μ_d`.
    ///
    /// 1. Each estimated position is a generator; one outside `W` is
    ///    replaced by its nearest point of `W` for the tessellation only,
    ///    and flagged ([`FleetRound::estimate_outside_region`]).
    /// 2. The cells (6)
    ///    ([`voronoi_partition`](crate::eq06_voronoi_cell::voronoi_partition))
    ///    always partition `W`: generators coinciding to
    ///    `GEOM_COINCIDENT_REL · scale(W)` split their cell by its tie-break
    ///    ([`FleetRound::ties`]).
    /// 3. Every agent's [`DeploymentAgent::control`] in its cell, in
    ///    parallel; the result does not depend on the number of threads.
    ///
    /// # Errors
    /// [`FleetError`]: a wrong number of estimates, a malformed estimate,
    /// cells that cannot be computed, or the first agent (by index) whose
    /// step failed. No agent changes unless the whole round succeeds.
    pub fn round(
        &mut self,
        estimates: &[DVector<f64>],
        mu_d: &DVector<f64>,
    ) -> Result<FleetRound, FleetError> {
        let n_agents = self.agents.len();
        if estimates.len() != n_agents {
            return Err(FleetError::EstimateCount {
                expected: n_agents,
                found: estimates.len(),
            });
        }
        let members: Vec<Member<'_>> = self
            .agents
            .iter()
            .zip(estimates)
            .enumerate()
            .map(|(i, (agent, x_hat))| (i, agent.plant().model(), x_hat))
            .collect();
        let mut partitioned = Round::partition(&self.region, &members)?;
        if let Some((references, N_p, guarded)) = self.references(estimates)? {
            partitioned = partitioned.with_plans(&references, N_p, &guarded);
        }
        let (round, region) = (&partitioned, &self.region);
        let prepare = |(index, (agent, x_hat)): (usize, (&mut DeploymentAgent<B>, _))| {
            round.prepare(index, agent, x_hat, region, mu_d)
        };
        let prepared: Vec<Result<_, AgentError>> = if crate::parallel::on_caller() {
            self.agents
                .iter_mut()
                .zip(estimates.iter())
                .enumerate()
                .map(prepare)
                .collect()
        } else {
            self.agents
                .par_iter_mut()
                .zip(estimates.par_iter())
                .enumerate()
                .map(prepare)
                .collect()
        };
        let prepared = prepared
            .into_iter()
            .enumerate()
            .map(|(agent, r)| r.map_err(|source| FleetError::Agent { agent, source }))
            .collect::<Result<Vec<_>, _>>()?;
        let mut steps = Vec::with_capacity(n_agents);
        for (agent, (step, pending)) in self.agents.iter_mut().zip(prepared) {
            agent.commit(pending);
            steps.push(step);
        }
        Ok(FleetRound {
            cells: partitioned.cells,
            steps,
            estimate_outside_region: partitioned.outside,
            ties: partitioned.ties,
        })
    }
}

impl<B: QpBackend + Send> Fleet<B> {
    /// Every agent's reference ([`DeploymentAgent::reference`]; unsafeguarded:
    /// its estimated position held), the horizon `N_p` and which agents are
    /// safeguarded (extension beyond the paper, `safeguard = "recursive"`);
    /// `None` when none is.
    fn references(&self, estimates: &[DVector<f64>]) -> Result<Option<References>, FleetError> {
        let guarded: Vec<bool> = self
            .agents
            .iter()
            .map(|a| a.controller().settings().safeguard == Safeguard::Recursive)
            .collect();
        let Some(first) = guarded.iter().position(|&g| g) else {
            return Ok(None);
        };
        let N_p = self.agents[first].controller().settings().N_p;
        let mut refs = Vec::with_capacity(self.agents.len());
        for (i, (agent, x_hat)) in self.agents.iter().zip(estimates).enumerate() {
            let found = agent.controller().settings().N_p;
            if guarded[i] && found != N_p {
                return Err(FleetError::SafeguardHorizon {
                    agent: i,
                    found,
                    expected: N_p,
                });
            }
            refs.push(
                agent
                    .reference(x_hat)
                    .map_err(|source| FleetError::Agent { agent: i, source })?,
            );
        }
        Ok(Some((refs, N_p, guarded)))
    }
}

/// Every agent's reference, the horizon `N_p`, the safeguarded agents.
type References = (Vec<Vec<[f64; 2]>>, usize, Vec<bool>);
