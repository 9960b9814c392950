//! One control round of a whole fleet: the Voronoi cells (6) of all agents
//! from their estimated positions, then every agent's
//! [`DeploymentAgent::control`], agents in parallel (rayon).

use nalgebra::DVector;
use rayon::prelude::*;
use thiserror::Error;

use super::agent::{AgentError, AgentStep, DeploymentAgent};
use crate::eq02_discretisation::DiscreteModel;
use crate::eq06_voronoi_cell::{voronoi_partition, TieGroup, VoronoiCell};
use crate::ext_safeguard::{plan_neighbours, PlanNeighbours, Safeguard};
use crate::geometry::{ConvexPolygon, GeometryError};
use crate::linalg::{check_finite_vec, check_vec_len, InputError};
use crate::qp::{ClarabelBackend, QpBackend};

/// A round that could not be completed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FleetError {
    /// A fleet needs at least one agent.
    #[error("a fleet needs at least one agent")]
    NoAgents,
    /// One estimate per agent is needed.
    #[error("{found} estimates for a fleet of {expected} agents")]
    EstimateCount {
        /// Agents in the fleet.
        expected: usize,
        /// Estimates given.
        found: usize,
    },
    /// An agent's estimate is malformed.
    #[error("agent {agent}: {source}")]
    Estimate {
        /// The agent.
        agent: usize,
        /// What is wrong with it.
        source: InputError,
    },
    /// The cells could not be computed (a cell numerically empty, or a
    /// coordinate the triangulation refuses).
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// Extension beyond the paper: the agents with `safeguard =
    /// "recursive"` exchange plans of one horizon, and this one's differs.
    #[error("agent {agent}: safeguard = \"recursive\" needs one horizon for the fleet: N_p = {found}, expected {expected} (the first safeguarded agent's)")]
    SafeguardHorizon {
        /// The agent.
        agent: usize,
        /// Its horizon.
        found: usize,
        /// The first safeguarded agent's.
        expected: usize,
    },
    /// An agent's control step could not be taken.
    #[error("agent {agent}: {source}")]
    Agent {
        /// The agent (its index in the fleet).
        agent: usize,
        /// What failed.
        source: AgentError,
    },
}

/// What one round computed.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetRound {
    /// The cells, agent by agent.
    pub cells: Vec<VoronoiCell>,
    /// The agents' steps, in the same order.
    pub steps: Vec<AgentStep>,
    /// Per agent: its estimated position lay outside `W`, so the nearest
    /// point of `W` stood in for it in the tessellation.
    pub estimate_outside_region: Vec<bool>,
    /// The groups of agents whose generators coincided (for example two
    /// estimates outside `W` with the same nearest point), whose common
    /// cell was split by the tie-break rule of [`voronoi_partition`]
    /// (beyond the paper); empty in an ordinary round.
    pub ties: Vec<TieGroup>,
}

/// A fleet deployed in the region `W`: one [`DeploymentAgent`] per vehicle.
#[derive(Debug, Clone)]
pub struct Fleet<B: QpBackend = ClarabelBackend> {
    region: ConvexPolygon,
    agents: Vec<DeploymentAgent<B>>,
}

impl<B: QpBackend + Send> Fleet<B> {
    /// The fleet of `agents` in `region`.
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

    /// One control round from the agents' estimates `x̂_i(k)` and the known
    /// perturbation mean `μ_d`.
    ///
    /// 1. Each agent's estimated position (the position coordinates of its
    ///    plant's state layout) is a generator of the tessellation;
    ///    an estimate outside `W` is replaced, for the tessellation only, by
    ///    its nearest point of `W`, and flagged
    ///    ([`FleetRound::estimate_outside_region`]).
    /// 2. The cells (6) by the Delaunay route, clipped in parallel
    ///    ([`voronoi_partition`]); generators that coincide (to
    ///    `GEOM_COINCIDENT_REL · scale(W)`) share their cell by its
    ///    documented tie-break rule, reported in [`FleetRound::ties`],
    ///    so that the cells always partition `W`.
    /// 3. Every agent's [`DeploymentAgent::control`] with its own estimate
    ///    and cell, agents in parallel. The agents are independent, so the
    ///    result does not depend on the number of threads.
    ///
    /// # Errors
    /// [`FleetError`]: a wrong number of estimates, a malformed estimate,
    /// cells that cannot be computed, or the first agent (by index) whose
    /// step failed. No agent's state changes unless the whole round
    /// succeeds.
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
        let mut estimate_outside_region = vec![false; n_agents];
        let mut positions = Vec::with_capacity(n_agents);
        for (i, (agent, x_hat)) in self.agents.iter().zip(estimates).enumerate() {
            let (p, outside) = generator(&self.region, agent.plant().model(), x_hat)
                .map_err(|source| FleetError::Estimate { agent: i, source })?;
            estimate_outside_region[i] = outside;
            positions.push(p);
        }
        let partition = voronoi_partition(&self.region, &positions)?;
        let cells = partition.cells;
        let neighbours = self.plan_neighbours(estimates)?;
        let region = &self.region;
        type Item<'a, B> = (
            (
                (&'a mut DeploymentAgent<B>, &'a VoronoiCell),
                &'a DVector<f64>,
            ),
            &'a Option<PlanNeighbours>,
        );
        let prepare = |(((agent, cell), x_hat), nb): Item<'_, B>| match nb {
            Some(nb) => {
                agent.prepare_with(x_hat, &cell.polygon, mu_d, Some((region, nb, n_agents)))
            }
            None => agent.prepare(x_hat, &cell.polygon, mu_d),
        };
        let prepared: Vec<Result<_, AgentError>> = if crate::parallel::on_caller() {
            self.agents
                .iter_mut()
                .zip(cells.iter())
                .zip(estimates.iter())
                .zip(neighbours.iter())
                .map(prepare)
                .collect()
        } else {
            self.agents
                .par_iter_mut()
                .zip(cells.par_iter())
                .zip(estimates.par_iter())
                .zip(neighbours.par_iter())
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
            cells,
            steps,
            estimate_outside_region,
            ties: partition.ties,
        })
    }
}

impl<B: QpBackend + Send> Fleet<B> {
    /// Extension beyond the paper (`safeguard = "recursive"`): per agent
    /// with the safeguard, per horizon step `l`, the references
    /// `w_j(k + l | k − 1)` of the agents whose bisector bounds its cell of
    /// the plans ([`crate::ext_safeguard::reference_neighbours`]); `None`
    /// for an agent without the safeguard. Every agent's reference is its
    /// [`DeploymentAgent::reference`] (an agent without the safeguard: its
    /// estimated position held).
    fn plan_neighbours(
        &self,
        estimates: &[DVector<f64>],
    ) -> Result<Vec<Option<PlanNeighbours>>, FleetError> {
        let guarded: Vec<bool> = self
            .agents
            .iter()
            .map(|a| a.controller().settings().safeguard == Safeguard::Recursive)
            .collect();
        let Some(first) = guarded.iter().position(|&g| g) else {
            return Ok(vec![None; self.agents.len()]);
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
        Ok(plan_neighbours(&refs, N_p)
            .into_iter()
            .zip(&guarded)
            .map(|(nb, &g)| g.then_some(nb))
            .collect())
    }
}

/// The generator of an agent's cell in a round: the position of its
/// estimate `x_hat` of `model`'s state, or, for a position outside
/// `region`, the nearest point of `region` (then `true`).
///
/// # Errors
/// [`InputError`] for an estimate of the wrong length or with a non-finite
/// entry.
pub(crate) fn generator(
    region: &ConvexPolygon,
    model: &DiscreteModel,
    x_hat: &DVector<f64>,
) -> Result<([f64; 2], bool), InputError> {
    check_vec_len("x_hat", x_hat, model.n())?;
    check_finite_vec("x_hat", x_hat)?;
    let layout = model.layout();
    let p = [x_hat[layout.x_index()], x_hat[layout.y_index()]];
    Ok(if region.violation(p) > 0.0 {
        (region.nearest_point(p), true)
    } else {
        (p, false)
    })
}
