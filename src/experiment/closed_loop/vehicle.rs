//! Extension beyond the paper: one vehicle of a scenario's closed loop on
//! its own ([`VehicleRun`]).

use nalgebra::DVector;

use super::build::{deployment_agent, noise, plants, vehicle, Plants};
use super::{
    controller_mu_d, fly, vehicle_step, ExperimentError, Laws, RunFailure, Setup, Vehicle,
};
use crate::deployment::{generator, DeploymentAgent, FleetError};
use crate::eq06_voronoi_cell::{voronoi_partition, TieGroup};
use crate::experiment::report::{FineSample, StepRow};
use crate::experiment::scenario::Scenario;
use crate::experiment::tally::AgentMetrics;
use crate::ext_safeguard::{plan_neighbours, Safeguard};
use crate::geometry::ConvexPolygon;
use crate::qp::SelectedBackend;
use crate::sim::quadrotor::{X, Y};

/// What a vehicle's step of a round records ([`VehicleRun::control`]).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleStep {
    /// Its row of the run's record (`trajectory.csv`).
    pub row: StepRow,
    /// Whether the partition it computed split a common cell of coinciding
    /// generators (a tie, [`crate::eq06_voronoi_cell::voronoi_partition`]).
    pub partition_has_ties: bool,
}

/// A vehicle's inner steps of one outer step ([`VehicleRun::fly`]).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleFlight {
    /// The agent.
    pub agent: usize,
    /// Its true position `(x, y)` after each inner step, m.
    pub path: Vec<[f64; 2]>,
    /// Its 10 ms samples.
    pub fine: Vec<FineSample>,
    /// What ended the inner steps before the end of the outer step, if
    /// something did: the vehicle's own failure (its `agent` set), or the
    /// gust's law at the step after the last of `path` (no agent).
    pub failure: Option<Box<RunFailure>>,
}

/// One vehicle of a scenario's closed loop on its own (an extension beyond
/// the paper, for a fleet whose vehicles run apart, one process each, and
/// exchange their estimates): its nonlinear quadrotor with inner loops and
/// noise (its own stream of the scenario's seed, as in [`super::run`]), its
/// 1 ms observer, and its [`DeploymentAgent`].
///
/// The paper's loop (Fig. 1, [`super::run`]) is a fleet in one process:
/// per outer step, one round of every agent from every estimate, then the
/// inner steps of every vehicle. A `VehicleRun` is the part of one
/// vehicle: [`VehicleRun::control`] computes the partition of `W` from its
/// own estimate and its neighbours' (the whole partition, as
/// [`crate::Fleet::round`] does, so that its cell is the in-process run's
/// to the bit when it has the same estimates) and takes its step in its
/// cell; [`VehicleRun::fly`] runs its inner steps. A
/// [`super::RunCollector`] turns what the vehicles return into the rows,
/// samples and summary of [`super::run_with`]: with every neighbour's
/// estimate of the same step (lockstep), the run is the in-process run,
/// bit for bit (the `vehicles` tests of `proofs_tests`). What a vehicle
/// does with an estimate that is late or missing is the caller's choice:
/// `control` partitions `W` among the agents it is given.
pub struct VehicleRun {
    id: usize,
    n_agents: usize,
    setup: Setup,
    agent: DeploymentAgent<SelectedBackend>,
    vehicle: Vehicle,
    /// The last round's time, cell and centre, until it is flown.
    round: Option<(f64, ConvexPolygon, [f64; 2])>,
}

impl std::fmt::Debug for VehicleRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleRun")
            .field("id", &self.id)
            .field("position", &self.position())
            .field("estimate", &self.vehicle.x_hat.as_slice())
            .field("round", &self.round.as_ref().map(|r| r.0))
            .finish_non_exhaustive()
    }
}

impl VehicleRun {
    /// Vehicle `id` of `scenario`, at its start.
    ///
    /// # Errors
    /// As [`super::run`] before it simulates anything (an invalid scenario,
    /// a model, observer or controller that cannot be built), and
    /// [`ExperimentError::Vehicles`] for an `id` that is not one of the
    /// scenario's agents.
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::{Scenario, VehicleRun};
    /// let s = Scenario::default();
    /// let v = VehicleRun::new(&s, 2).unwrap();
    /// assert_eq!(v.position(), s.agents[2].position);
    /// assert!(VehicleRun::new(&s, 4).is_err());
    /// ```
    pub fn new(scenario: &Scenario, id: usize) -> Result<Self, ExperimentError> {
        let p: Plants = plants(scenario)?;
        let (fast, n_d) = (p.fast, p.n_d);
        let n_agents = scenario.agents.len();
        if id >= n_agents {
            return Err(ExperimentError::Vehicles(format!(
                "agent {id}: the scenario has {n_agents} agents, 0 to {}",
                n_agents - 1
            )));
        }
        let agent = deployment_agent(
            scenario,
            (&p.pred, p.estimator.as_ref().unwrap_or(&fast)),
            n_d,
        )?;
        let (process_base, measurement) = noise(scenario, &fast)?;
        let vehicle = vehicle(scenario, &measurement, n_d, id)?;
        Ok(Self {
            id,
            n_agents,
            setup: Setup {
                scenario: scenario.clone(),
                fast,
                process_base,
                measurement,
                estimator: p.estimator,
                region: p.region,
            },
            agent,
            vehicle,
            round: None,
        })
    }

    /// The agent's index in the scenario.
    #[must_use]
    pub fn id(&self) -> usize {
        self.id
    }

    /// Its 1 ms observer's estimate `x̂` (`[x̂; d̂]` under `disturbance =
    /// "estimated"`): what it shares with its neighbours.
    #[must_use]
    pub fn estimate(&self) -> &DVector<f64> {
        &self.vehicle.x_hat
    }

    /// Its true position `(x, y)`, m.
    #[must_use]
    pub fn position(&self) -> [f64; 2] {
        let s = self.vehicle.plant.state();
        [s[X], s[Y]]
    }

    /// `α` of (13) of its controller.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.agent.controller().alpha()
    }

    /// Its [`DeploymentAgent`] (controller, moments, last plan, policies).
    #[must_use]
    pub fn agent(&self) -> &DeploymentAgent<SelectedBackend> {
        &self.agent
    }

    /// What its inner steps and rounds have measured so far.
    #[must_use]
    pub fn metrics(&self) -> &AgentMetrics {
        &self.vehicle.metrics
    }

    /// What it hands over at the end of a run.
    #[must_use]
    pub fn end(&self) -> super::VehicleEnd {
        super::VehicleEnd {
            position: self.position(),
            metrics: self.vehicle.metrics.clone(),
        }
    }

    /// Its step of the round of outer step `k` (at `t = k T_out`), from its
    /// own estimate and `neighbours`, the estimates `(agent, x̂_j)` of the
    /// other agents it knows of: the partition of `W` among it and them
    /// (each estimate outside `W` replaced by its nearest point of `W`, as
    /// in [`crate::Fleet::round`]), its cell, its
    /// [`DeploymentAgent::control`] in that cell with the scenario's `μ_d`.
    /// Its command is then held by [`VehicleRun::fly`].
    ///
    /// # Errors
    /// A [`RunFailure`] at `t`: [`ExperimentError::Vehicles`] for a
    /// neighbour that is this vehicle, is named twice or is not an agent of
    /// the scenario; [`ExperimentError::Round`] for a neighbour's estimate
    /// that is malformed, cells that cannot be computed or a step that
    /// cannot be posed (no agent named, as a failed round of
    /// [`super::run`]). Nothing is changed then.
    pub fn control(
        &mut self,
        k: usize,
        neighbours: &[(usize, &DVector<f64>)],
    ) -> Result<VehicleStep, Box<RunFailure>> {
        self.control_with_references(k, neighbours, &[])
    }

    /// Extension beyond the paper (`safeguard = "recursive"`,
    /// `docs/safety.md`): what the vehicle shares besides its estimate, its
    /// reference for its next step ([`DeploymentAgent::reference`]).
    #[must_use]
    pub fn reference(&self) -> Vec<[f64; 2]> {
        self.agent
            .reference(&self.vehicle.x_hat)
            .unwrap_or_default()
    }

    /// [`VehicleRun::control`] with the neighbours' references
    /// `(agent, w_j)` ([`VehicleRun::reference`]), which a vehicle with
    /// `safeguard = "recursive"` builds its cells of the plans from (a
    /// neighbour without one counts as its estimated position held; a
    /// vehicle without the safeguard ignores them). With every neighbour's
    /// estimate and reference of the same step (lockstep), the step is the
    /// in-process run's ([`crate::Fleet::round`]) bit for bit.
    ///
    /// # Errors
    /// As [`VehicleRun::control`], and [`ExperimentError::Vehicles`] for a
    /// reference of an agent that is not a neighbour given.
    pub fn control_with_references(
        &mut self,
        k: usize,
        neighbours: &[(usize, &DVector<f64>)],
        references: &[(usize, &[[f64; 2]])],
    ) -> Result<VehicleStep, Box<RunFailure>> {
        let time = k as f64 * self.setup.scenario.timing.T_out;
        let failed = RunFailure::at(time, None);
        let refuse = |j: usize, why: &str| {
            failed(ExperimentError::Vehicles(format!(
                "agent {} at t = {time} s: a neighbour's estimate of agent {j}, {why}",
                self.id
            )))
        };
        for &(j, _) in neighbours {
            if j == self.id {
                return Err(refuse(j, "which is this vehicle"));
            } else if j >= self.n_agents {
                let why = format!("not an agent of the fleet of {}", self.n_agents);
                return Err(refuse(j, &why));
            }
        }
        let mut known: Vec<(usize, &DVector<f64>)> = neighbours.to_vec();
        known.push((self.id, &self.vehicle.x_hat));
        known.sort_by_key(|&(j, _)| j);
        if let Some(w) = known.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(refuse(w[0].0, "twice"));
        }
        let round = |source| ExperimentError::Round { t: time, source };
        let model = self.agent.plant().model();
        let mut positions = Vec::with_capacity(known.len());
        let mut own = (0, false);
        for (index, &(j, x_hat)) in known.iter().enumerate() {
            let (p, outside) = generator(&self.setup.region, model, x_hat)
                .map_err(|source| failed(round(FleetError::Estimate { agent: j, source })))?;
            if j == self.id {
                own = (index, outside);
            }
            positions.push(p);
        }
        let partition = voronoi_partition(&self.setup.region, &positions)
            .map_err(|e| failed(round(FleetError::Geometry(e))))?;
        let cell = &partition.cells[own.0];
        let mu_d = controller_mu_d(&self.setup, time);
        let step = if self.agent.controller().settings().safeguard == Safeguard::Recursive {
            for &(j, _) in references {
                if !known.iter().any(|&(i, _)| i == j) || j == self.id {
                    return Err(refuse(
                        j,
                        "a reference of an agent without an estimate given",
                    ));
                }
            }
            let N_p = self.agent.controller().settings().N_p;
            let layout = model.layout();
            let refs: Vec<Vec<[f64; 2]>> = known
                .iter()
                .map(|&(j, x_hat)| {
                    if j == self.id {
                        return self.reference();
                    }
                    references.iter().find(|(i, _)| *i == j).map_or_else(
                        || vec![[x_hat[layout.x_index()], x_hat[layout.y_index()]]; N_p],
                        |(_, r)| r.to_vec(),
                    )
                })
                .collect();
            let nb = plan_neighbours(&refs, N_p).swap_remove(own.0);
            let n_agents = known.len();
            self.agent.control_recursive(
                &self.vehicle.x_hat,
                &cell.polygon,
                &self.setup.region,
                &nb,
                n_agents,
                &mu_d,
            )
        } else {
            self.agent
                .control(&self.vehicle.x_hat, &cell.polygon, &mu_d)
        }
        .map_err(|source| {
            let agent = self.id;
            failed(round(FleetError::Agent { agent, source }))
        })?;
        // The tie groups in the agents' indices.
        let ties: Vec<TieGroup> = partition
            .ties
            .iter()
            .map(|t| TieGroup {
                agents: t.agents.iter().map(|&a| known[a].0).collect(),
                axis: t.axis,
            })
            .collect();
        let record = vehicle_step(
            (time, self.id),
            &mut self.vehicle,
            &step,
            cell,
            own.1,
            &ties,
        );
        let flown = step.safe_cell.as_ref().unwrap_or(&cell.polygon).clone();
        self.round = Some((time, flown, step.centre.centre));
        Ok(record)
    }

    /// Its inner steps of the outer step of its last
    /// [`VehicleRun::control`], holding that step's command.
    ///
    /// # Errors
    /// [`ExperimentError::Vehicles`] (in a [`RunFailure`] of this agent) if
    /// there is no round to fly: no `control` since the last `fly`. A
    /// failure of the inner steps themselves is not an error: it is the
    /// flight's [`VehicleFlight::failure`], and the flight keeps the steps
    /// before it.
    pub fn fly(&mut self) -> Result<VehicleFlight, Box<RunFailure>> {
        let Some((time, cell, centre)) = self.round.take() else {
            return Err(Box::new(RunFailure {
                error: ExperimentError::Vehicles(format!(
                    "agent {}: no round to fly (a flight follows one control step)",
                    self.id
                )),
                t: 0.0,
                agent: Some(self.id),
            }));
        };
        let laws = Laws::of(&self.setup, time);
        Ok(fly(
            &self.setup,
            self.id,
            &mut self.vehicle,
            &laws,
            (&cell, centre),
        ))
    }
}
