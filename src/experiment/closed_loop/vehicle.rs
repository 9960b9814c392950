//! Extension beyond the paper: one vehicle of a scenario's closed loop on
//! its own ([`VehicleRun`]).

use nalgebra::DVector;

use super::build::{deployment_agent, noise, plants, vehicle, Plants};
use super::{
    controller_mu_d, fly, vehicle_step, ExperimentError, Laws, RunFailure, Setup, Vehicle,
};
use crate::deployment::{DeploymentAgent, FleetError, Member, Round};
use crate::eq06_voronoi_cell::TieGroup;
use crate::experiment::report::{FineSample, StepRow};
use crate::experiment::scenario::Scenario;
use crate::experiment::tally::AgentMetrics;
use crate::ext_safeguard::Safeguard;
use crate::geometry::ConvexPolygon;
use crate::linalg::Num;
use crate::qp::SelectedBackend;
use crate::sim::quadrotor::{X, Y};

/// What a vehicle's step of a round records ([`VehicleRun::control`]).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleStep {
    /// Its row of the run's record (`trajectory.csv`).
    pub row: StepRow,
    /// Whether its partition split a cell of coinciding generators (a tie,
    /// [`crate::eq06_voronoi_cell::voronoi_partition`]).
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
    /// What ended the inner steps early, if anything: the vehicle's failure
    /// (`agent` set) or the gust's law after the last of `path` (no agent).
    pub failure: Option<Box<RunFailure>>,
}

/// One vehicle of a scenario's closed loop (Fig. 1), run apart from the
/// fleet (extension beyond the paper: one process per vehicle, exchanging
/// estimates): quadrotor with inner loops and noise (its stream of the seed,
/// as in [`super::run`]), 1 ms observer and [`DeploymentAgent`].
///
/// [`VehicleRun::control`] takes its step in its cell of the partition of
/// `W` among itself and the neighbours given; [`VehicleRun::fly`] runs its
/// inner steps; a [`super::RunCollector`] turns what the vehicles return
/// into the output of [`super::run_with`]. With every neighbour's estimate
/// of the same step (lockstep), the run is the in-process run bit for bit
/// (the `vehicles` tests of `proofs_tests`); late or missing estimates are
/// the caller's choice.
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
    /// Builds vehicle `id` of `scenario`, at its start.
    ///
    /// # Errors
    /// As [`super::run`] before it simulates anything;
    /// [`ExperimentError::Vehicles`] for an `id` not among the agents.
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

    /// Its 1 ms estimate `x̂` (`[x̂; d̂]` under `estimated`), shared with
    /// its neighbours.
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

    /// What its inner steps and rounds measured so far.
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

    /// Takes its step of outer step `k` (`t = k T_out`):
    /// [`DeploymentAgent::control`] in its cell of the partition of `W`
    /// among itself and `neighbours` `(agent, x̂_j)` (estimates outside `W`
    /// clamped as in [`crate::Fleet::round`]); [`VehicleRun::fly`] holds the
    /// command.
    ///
    /// # Errors
    /// A [`RunFailure`] at `t`, nothing changed: [`ExperimentError::Vehicles`]
    /// for a neighbour that is itself, repeated or unknown;
    /// [`ExperimentError::Round`] (no agent named) for a malformed estimate,
    /// cells that cannot be computed or a step that cannot be posed.
    pub fn control(
        &mut self,
        k: usize,
        neighbours: &[(usize, &DVector<f64>)],
    ) -> Result<VehicleStep, Box<RunFailure>> {
        self.control_with_references(k, neighbours, &[])
    }

    /// Its reference for the next step, shared besides its estimate
    /// ([`DeploymentAgent::reference`]) (extension beyond the paper, `safeguard
    /// = "recursive"`, `docs/safety.md`).
    #[must_use]
    pub fn reference(&self) -> Vec<[f64; 2]> {
        self.agent
            .reference(&self.vehicle.x_hat)
            .unwrap_or_default()
    }

    /// [`VehicleRun::control`] with the neighbours' references `(agent, w_j)`
    /// ([`VehicleRun::reference`]) for `safeguard = "recursive"` (a missing
    /// one counts as the estimated position held; ignored without the
    /// safeguard). In lockstep the step is [`crate::Fleet::round`]'s bit for
    /// bit.
    ///
    /// # Errors
    /// As [`VehicleRun::control`]; [`ExperimentError::Vehicles`] for a
    /// reference of an agent not among `neighbours`.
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
                self.id,
                time = Num(time)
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
        let members: Vec<Member<'_>> = known.iter().map(|&(j, x)| (j, model, x)).collect();
        let mut partition =
            Round::partition(&self.setup.region, &members).map_err(|e| failed(round(e)))?;
        let own = known
            .iter()
            .position(|&(j, _)| j == self.id)
            .unwrap_or_default();
        if self.agent.controller().settings().safeguard == Safeguard::Recursive {
            let N_p = self.agent.controller().settings().N_p;
            for &(j, r) in references {
                if !known.iter().any(|&(i, _)| i == j) || j == self.id {
                    return Err(refuse(
                        j,
                        "a reference of an agent without an estimate given",
                    ));
                }
                if r.len() != N_p || r.iter().flatten().any(|v| !v.is_finite()) {
                    let why = format!(
                        "a reference of {} points, expected {N_p} finite ones (one per horizon step)",
                        r.len()
                    );
                    return Err(refuse(j, &why));
                }
            }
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
            let guarded: Vec<bool> = (0..known.len()).map(|i| i == own).collect();
            partition = partition.with_plans(&refs, N_p, &guarded);
        }
        let mu_d = controller_mu_d(&self.setup, time);
        let (step, pending) = partition
            .prepare(
                own,
                &mut self.agent,
                &self.vehicle.x_hat,
                &self.setup.region,
                &mu_d,
            )
            .map_err(|source| {
                let agent = self.id;
                failed(round(FleetError::Agent { agent, source }))
            })?;
        self.agent.commit(pending);
        let cell = &partition.cells[own];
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
            partition.outside[own],
            &ties,
        );
        let flown = step.safe_cell.as_ref().unwrap_or(&cell.polygon).clone();
        self.round = Some((time, flown, step.centre.centre));
        Ok(record)
    }

    /// Runs its inner steps after its last [`VehicleRun::control`], holding
    /// that step's command.
    ///
    /// # Errors
    /// [`ExperimentError::Vehicles`] (in a [`RunFailure`] of this agent) if
    /// no `control` came since the last `fly`. A failed inner step is not an
    /// error but [`VehicleFlight::failure`]; the flight keeps the steps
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
