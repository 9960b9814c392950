//! The closed loop of Fig. 1 for a whole fleet.
//!
//! Per outer step `k` (every `T_s^out`), one [`Fleet::round`]: the cells (6)
//! of the **estimated** positions (Assumption 2: each agent knows the
//! others' positions), then every agent's [`crate::DeploymentAgent::control`]
//! with `x̂(k)` from its 1 ms observer and the known `μ_d(t)`; a step without
//! an optimum is counted and handled by the scenario's
//! [`crate::InfeasiblePolicy`]. Per inner step (every `T_s^in`), each vehicle
//! advances ([`crate::sim::Agent`]) and its fast observer (3) reads the
//! rate-limited references and the measurement.

mod build;
mod collector;
mod vehicle;

use std::time::Instant;

use nalgebra::{DVector, Vector2, Vector4};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use thiserror::Error;

use build::{fleet, noise, plants, vehicle, Plants};
pub use collector::{RunCollector, VehicleEnd};
pub use vehicle::{VehicleFlight, VehicleRun, VehicleStep};

use super::report::{Collected, FineSample, RunResult, RunSink, StepRow};
use super::scenario::{Scenario, ScenarioError};
use super::tally::AgentMetrics;
use crate::deployment::{AgentError, AgentStep, Fleet, FleetError};
use crate::eq03_observer::ObserverError;
use crate::eq06_voronoi_cell::{TieGroup, VoronoiCell};
use crate::ext_input_map::InputMap;
use crate::ext_offset_free::OffsetFreeError;
use crate::ext_safeguard::SafeguardCase;
use crate::geometry::{ConvexPolygon, GeometryError};
use crate::linalg::Num;
use crate::prop1_error_covariance::Prop1Error;
use crate::qp::SelectedBackend;
use crate::setup::{PositionSetup, SetupError};
use crate::sim::quadrotor::{X, Y, Z};
use crate::sim::{Agent, MeasurementNoise, ProcessNoise, SimError};

/// A run that could not be completed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The model, an observer or the controller could not be built.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The agents could not be built from the scenario's policies.
    #[error("the agents: {0}")]
    Agent(AgentError),
    /// The region `W` is not a valid polygon.
    #[error("the region: {0}")]
    Region(GeometryError),
    /// The augmented plants of `disturbance = "estimated"` could not be built
    /// (extension beyond the paper).
    #[error("disturbance = \"estimated\": {0}")]
    OffsetFree(#[from] OffsetFreeError),
    /// The fast observer could not be stepped.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// The fast observer's steady-state error covariance (Proposition 1).
    #[error(transparent)]
    Prop1(#[from] Prop1Error),
    /// A control round failed (coincident estimates, a cell without a
    /// Chebyshev centre, a step that cannot be posed).
    #[error("at t = {t} s: {source}", t = Num(*t))]
    Round {
        /// The time.
        t: f64,
        /// What failed.
        source: FleetError,
    },
    /// The nonlinear simulation failed.
    #[error("agent {agent} at t = {t} s: {source}", t = Num(*t))]
    Simulation {
        /// The agent.
        agent: usize,
        /// The time.
        t: f64,
        /// What failed.
        source: SimError,
    },
    /// The run started but could not go on; `partial` keeps the rows,
    /// samples and summary simulated
    /// ([`Summary::stopped`](super::Summary::stopped): why, when, which agent).
    #[error("the run stopped at t = {t} s, after {outer_steps} outer steps", t = Num(*t))]
    Stopped {
        /// The simulated time of the failure, s.
        t: f64,
        /// The outer steps recorded before it.
        outer_steps: usize,
        /// What failed: [`ExperimentError::Round`],
        /// [`ExperimentError::Simulation`], [`ExperimentError::Observer`]
        /// or [`ExperimentError::Setup`] (of the disturbance's mean).
        #[source]
        cause: Box<ExperimentError>,
        /// What was computed up to then.
        partial: Box<RunResult>,
    },
    /// A [`super::RunSink`] could not take a row or sample
    /// ([`super::run_with`]).
    #[error("writing the run's output at t = {t} s: {message}", t = Num(*t))]
    Output {
        /// The simulated time of the outer step, s.
        t: f64,
        /// Why (the I/O error's message).
        message: String,
    },
    /// What was handed over does not match the fleet (an unknown neighbour,
    /// steps or flights not one per agent in order, a flight before its round's
    /// step) (extension beyond the paper, [`VehicleRun`], [`RunCollector`]).
    #[error("{0}")]
    Vehicles(String),
    /// A failure reported by a vehicle run in another process (its `Display`
    /// chain) (extension beyond the paper).
    #[error("{0}")]
    Reported(String),
}

/// One simulated vehicle: quadrotor, 1 ms estimate, last measurement, held
/// command, own noise stream.
struct Vehicle {
    plant: Agent,
    /// `x̂` (`[x̂; d̂]` under `disturbance = "estimated"`).
    x_hat: DVector<f64>,
    y_prev: Vector2<f64>,
    /// The angle references `[φ_ref, θ_ref]` held until the next round.
    command: Vector2<f64>,
    /// How the controller's input becomes `command` (and the observer reads
    /// the references back).
    input_map: InputMap,
    rng: ChaCha8Rng,
    /// Buffers: the observer's `r`, `y` and next estimate.
    r: DVector<f64>,
    y: DVector<f64>,
    next: DVector<f64>,
    /// What its inner steps and rounds measured.
    metrics: AgentMetrics,
}

/// The mean of `v`'s entries, 0 for none.
fn mean_or_zero(v: &DVector<f64>) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.mean()
    }
}

fn sim_error(agent: usize, t: f64) -> impl Fn(SimError) -> ExperimentError {
    move |source| ExperimentError::Simulation { agent, t, source }
}

/// What stopped a run: what, when, and which agent's (none for a round, a
/// gust law or the output).
#[derive(Debug, Clone, PartialEq)]
pub struct RunFailure {
    /// What failed.
    pub error: ExperimentError,
    /// The simulated time of the failure, s.
    pub t: f64,
    /// The agent whose step failed, if one did.
    pub agent: Option<usize>,
}

impl RunFailure {
    fn at(t: f64, agent: Option<usize>) -> impl Fn(ExperimentError) -> Box<RunFailure> {
        move |error| Box::new(RunFailure { error, t, agent })
    }
}

/// What the loop runs on, built once.
struct Setup {
    scenario: Scenario,
    fast: PositionSetup,
    process_base: ProcessNoise,
    measurement: MeasurementNoise,
    /// The 1 ms augmented plant of `estimated` (estimates `[x̂; d̂]`).
    estimator: Option<PositionSetup>,
    /// `W`, checked against the true positions every inner step.
    region: ConvexPolygon,
}

/// Simulates `scenario` and returns every row and sample with the summary.
///
/// # Errors
/// [`ExperimentError`] for an invalid scenario or a model, observer,
/// controller or fleet that cannot be built (nothing simulated);
/// [`ExperimentError::Stopped`], keeping everything computed
/// ([`super::Summary::stopped`]), for a run that cannot go on (a round
/// that cannot be completed; a failed nonlinear or observer step, such as
/// the tilt guard). An infeasible QP is not an error (counted, handled by
/// the scenario's policy), nor an estimate outside `W` (counted:
/// [`super::AgentSummary::outer_steps_estimate_outside_region`]).
///
/// # Example
/// ```
/// use ccmpc::experiment::{run, Scenario};
/// let mut s = Scenario::default();
/// s.timing.duration = 0.4;
/// let r = run(&s).unwrap();
/// assert_eq!(r.rows.len(), 2 * 4);
/// assert_eq!(r.summary.infeasible_steps, 0);
/// assert_eq!(r.summary.stopped, None);
/// ```
pub fn run(scenario: &Scenario) -> Result<RunResult, ExperimentError> {
    let mut kept = Collected {
        rows: Vec::new(),
        fine: vec![Vec::new(); scenario.agents.len()],
    };
    let result = run_with(scenario, &mut kept);
    let whole = |summary| RunResult {
        rows: kept.rows,
        fine: kept.fine,
        summary,
    };
    match result {
        Ok(summary) => Ok(whole(summary)),
        Err(ExperimentError::Stopped {
            t,
            outer_steps,
            cause,
            partial,
        }) => Err(ExperimentError::Stopped {
            t,
            outer_steps,
            cause,
            partial: Box::new(whole(partial.summary)),
        }),
        Err(e) => Err(e),
    }
}

/// Simulates `scenario` as [`run`] does, handing each row and 10 ms sample
/// to `sink`, and returns the same summary in memory that does not grow
/// with the rows (extension beyond the paper, for long runs).
///
/// # Errors
/// As [`run`]; a failing sink stops the run ([`ExperimentError::Stopped`],
/// cause [`ExperimentError::Output`]); a stop's partial result holds only
/// the summary.
///
/// # Example
/// ```
/// use ccmpc::experiment::{run, run_with, CsvSink, Scenario};
/// let mut s = Scenario::default();
/// s.timing.duration = 0.4;
/// let mut csv = CsvSink::new(std::io::sink()).unwrap();
/// let mut streamed = run_with(&s, &mut csv).unwrap();
/// let mut kept = run(&s).unwrap().summary;
/// (streamed.wall_time_s, kept.wall_time_s) = (0.0, 0.0);
/// assert_eq!(streamed, kept);
/// ```
pub fn run_with(
    scenario: &Scenario,
    sink: &mut dyn RunSink,
) -> Result<super::Summary, ExperimentError> {
    let wall = Instant::now();
    let Plants {
        region,
        pred,
        fast,
        estimator,
        n_d,
    } = plants(scenario)?;
    let estimating = estimator.as_ref().unwrap_or(&fast);
    let mut fleet = fleet(scenario, region.clone(), (&pred, estimating), n_d)?;
    let (process_base, measurement) = noise(scenario, &fast)?;
    let mut vehicles = (0..scenario.agents.len())
        .map(|i| vehicle(scenario, &measurement, n_d, i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut collector = RunCollector::with_fast(scenario, sink, &fast)?;
    collector.wall = wall;

    let outer_steps = (scenario.timing.duration / scenario.timing.T_out).round() as usize;
    let setup = Setup {
        scenario: scenario.clone(),
        fast,
        process_base,
        measurement,
        estimator,
        region,
    };
    let failure = (0..outer_steps)
        .try_for_each(|k| outer_step(&setup, k, &mut fleet, &mut vehicles, &mut collector))
        .err();
    let ends = vehicles
        .into_iter()
        .map(|v| VehicleEnd {
            position: [v.plant.state()[X], v.plant.state()[Y]],
            metrics: v.metrics,
        })
        .collect();
    collector.finish(fleet.agents()[0].controller().alpha(), ends, failure)
}

/// The controllers' `μ_d` at `time`: the gust's, or zero under `estimated`
/// (a plant state there).
fn controller_mu_d(setup: &Setup, time: f64) -> DVector<f64> {
    match &setup.estimator {
        None => DVector::from_vec(setup.scenario.gust.mu_d(time)),
        Some(e) => DVector::zeros(e.plant.model().n()),
    }
}

/// Records vehicle `i`'s step of the round at `time`: its row and counters;
/// sets the command it holds.
fn vehicle_step(
    (time, i): (f64, usize),
    v: &mut Vehicle,
    step: &AgentStep,
    cell: &VoronoiCell,
    estimate_outside_region: bool,
    ties: &[TieGroup],
) -> VehicleStep {
    v.command = Vector2::from(v.input_map.references([step.u[0], step.u[1]]));
    let metrics = &mut v.metrics;
    metrics.tied += ties.iter().filter(|t| t.agents.contains(&i)).count();
    metrics.estimate_outside += usize::from(estimate_outside_region);
    metrics.target_saturated +=
        usize::from(step.steady_state.as_ref().is_some_and(|t| t.saturated));
    let p = v.plant.position_state();
    let row = StepRow {
        t: time,
        agent: i,
        state: p.into(),
        z: v.plant.state()[Z],
        x_hat: Vector4::from_column_slice(&v.x_hat.as_slice()[..4]).into(),
        centre: step.centre.centre,
        radius: step.centre.radius,
        status: step.report.outcome.status(),
        label: step.report.outcome.label().to_owned(),
        applied: step.applied,
        command: [v.command[0], v.command[1]],
        plan: step.plan().map(|p| p.U.as_slice().to_vec()),
        solve_us: step.solve_time.as_secs_f64() * 1e6,
        mean_backoff: -mean_or_zero(&step.report.tightening),
        confidence: step
            .report
            .safeguard
            .as_ref()
            .filter(|s| s.case != SafeguardCase::Full)
            .map(|s| s.confidence),
        cell: step
            .safe_cell
            .as_ref()
            .map_or_else(|| cell.vertices().to_vec(), |c| c.vertices().to_vec()),
    };
    VehicleStep {
        row,
        partition_has_ties: !ties.is_empty(),
    }
}

/// Runs outer step `k`: one round, its rows, then `T_out / T_in` inner
/// steps of every vehicle.
fn outer_step(
    setup: &Setup,
    k: usize,
    fleet: &mut Fleet<SelectedBackend>,
    vehicles: &mut [Vehicle],
    collector: &mut RunCollector<'_>,
) -> Result<(), Box<RunFailure>> {
    let time = k as f64 * setup.scenario.timing.T_out;
    let estimates: Vec<DVector<f64>> = vehicles.iter().map(|v| v.x_hat.clone()).collect();
    let round = fleet
        .round(&estimates, &controller_mu_d(setup, time))
        .map_err(|source| ExperimentError::Round { t: time, source })
        .map_err(RunFailure::at(time, None))?;
    let steps = vehicles
        .iter_mut()
        .enumerate()
        .map(|(i, v)| {
            let outside = round.estimate_outside_region[i];
            vehicle_step(
                (time, i),
                v,
                &round.steps[i],
                &round.cells[i],
                outside,
                &round.ties,
            )
        })
        .collect();
    collector.round(time, steps)?;

    // Inner loop: T_out / T_in steps of every vehicle. Between two rounds
    // the vehicles are independent (each draws from its own stream of the
    // seeded generator), so they run in parallel and the result does not
    // depend on the number of threads.
    let laws = Laws::of(setup, time);
    let (cells, steps) = (&round.cells, &round.steps);
    let inner_steps = |(i, v): (usize, &mut Vehicle)| {
        fly(
            setup,
            i,
            v,
            &laws,
            (
                steps[i].safe_cell.as_ref().unwrap_or(&cells[i].polygon),
                steps[i].centre.centre,
            ),
        )
    };
    let flights: Vec<VehicleFlight> = if crate::parallel::on_caller() {
        vehicles.iter_mut().enumerate().map(inner_steps).collect()
    } else {
        vehicles
            .par_iter_mut()
            .enumerate()
            .map(inner_steps)
            .collect()
    };
    collector.flights(time, flights)
}

/// The disturbance laws of the inner steps of one outer step.
struct Laws {
    /// Per inner step, its time and an index into `distinct`.
    steps: Vec<(f64, usize)>,
    /// The distinct `(μ_d, μ_δ^in, process noise)` of the outer step.
    distinct: Vec<(Vec<f64>, DVector<f64>, ProcessNoise)>,
    /// The law that could not be built (at the step after `steps`).
    failure: Option<Box<RunFailure>>,
}

impl Laws {
    /// The laws of the outer step at `time`, each distinct `μ_d` discretised
    /// once.
    fn of(setup: &Setup, time: f64) -> Self {
        let t = &setup.scenario.timing;
        let ratio = (t.T_out / t.T_in).round() as usize;
        let mut laws = Laws {
            steps: Vec::with_capacity(ratio),
            distinct: Vec::new(),
            failure: None,
        };
        for j in 0..ratio {
            let t_in = time + j as f64 * t.T_in;
            let mu_d = setup.scenario.gust.mu_d(t_in);
            if let Some(k) = laws.distinct.iter().position(|(m, _, _)| *m == mu_d) {
                laws.steps.push((t_in, k));
                continue;
            }
            let law = setup
                .fast
                .plant
                .model()
                .mu_delta(&DVector::from_column_slice(&mu_d))
                .map_err(|e| ExperimentError::Setup(e.into()))
                .and_then(|mu_in| {
                    let process = setup
                        .process_base
                        .with_mean(&mu_in)
                        .map_err(sim_error(0, t_in))?;
                    Ok((mu_in, process))
                });
            match law {
                Ok((mu_in, process)) => {
                    laws.distinct.push((mu_d, mu_in, process));
                    laws.steps.push((t_in, laws.distinct.len() - 1));
                }
                Err(e) => {
                    laws.failure = Some(RunFailure::at(t_in, None)(e));
                    break;
                }
            }
        }
        laws
    }
}

/// Runs vehicle `i`'s inner steps of one outer step (plant, then 1 ms
/// observer): its positions, 10 ms samples and the failure that ended them
/// early, if any.
fn fly(
    setup: &Setup,
    i: usize,
    v: &mut Vehicle,
    laws: &Laws,
    (cell, centre): (&ConvexPolygon, [f64; 2]),
) -> VehicleFlight {
    let t = &setup.scenario.timing;
    let layout = setup.fast.plant.model().layout();
    let (ix, iy) = (layout.x_index(), layout.y_index());
    let fine_every = ((0.01 / t.T_in).round() as usize).max(1);
    let measurement = &setup.measurement;
    let mut flight = VehicleFlight {
        agent: i,
        path: Vec::with_capacity(laws.steps.len()),
        fine: Vec::new(),
        failure: None,
    };
    for (j, &(t_in, law)) in laws.steps.iter().enumerate() {
        let (_, mu_in, process) = &laws.distinct[law];
        let step = v
            .plant
            .step(&v.command, process, measurement, &mut v.rng)
            .map_err(sim_error(i, t_in))
            .and_then(|rec| {
                let u = v
                    .input_map
                    .model_input([rec.reference[0], rec.reference[1]]);
                v.r.copy_from_slice(&u);
                v.y.copy_from_slice(v.y_prev.as_slice());
                observe(setup, v, mu_in)?;
                Ok(rec)
            });
        let rec = match step {
            Ok(rec) => rec,
            Err(e) => {
                flight.failure = Some(RunFailure::at(t_in, Some(i))(e));
                return flight;
            }
        };
        v.y_prev = rec.measurement;
        let pos = [rec.state[X], rec.state[Y]];
        // The square root of the sum of squares rather than `hypot`,
        // whose guard against overflow (errors beyond 1e154 m) cost
        // a twentieth of the run.
        let (ex, ey) = (pos[0] - v.x_hat[ix], pos[1] - v.x_hat[iy]);
        let e = (ex * ex + ey * ey).sqrt();
        v.metrics
            .record(e, cell.violation(pos), setup.region.violation(pos));
        if (j + 1) % fine_every == 0 {
            flight.fine.push(FineSample {
                t: t_in + t.T_in,
                distance_to_centre: (pos[0] - centre[0]).hypot(pos[1] - centre[1]),
                estimation_error: e,
            });
        }
        flight.path.push([v.plant.state()[X], v.plant.state()[Y]]);
    }
    flight.failure.clone_from(&laws.failure);
    flight
}

/// Steps a vehicle's 1 ms observer (3) on `v.r`, `v.y`: plus `μ_δ^in` under
/// `feedforward`, augmented under `estimated` ([`crate::ext_offset_free`]).
fn observe(setup: &Setup, v: &mut Vehicle, mu_in: &DVector<f64>) -> Result<(), ExperimentError> {
    let (model, observer) = match &setup.estimator {
        Some(e) => (e.plant.model(), e.plant.observer()),
        None => (setup.fast.plant.model(), setup.fast.plant.observer()),
    };
    let added = setup.scenario.controller.disturbance.observer_input(mu_in);
    observer.predict_into(model, &v.x_hat, &v.r, &v.y, added, &mut v.next)?;
    std::mem::swap(&mut v.x_hat, &mut v.next);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    // The times and values of a run's messages read as a person writes
    // them: `3 · 0.2` is `0.6` (not `0.6000000000000001`), `0.1 + 0.05` is
    // `0.15`, a cosine of `√2 · 10⁻⁹` is `1.41421e-9`.
    #[test]
    fn run_messages_write_computed_times_and_tiny_numbers_as_a_person_does() {
        let output = ExperimentError::Output {
            t: 3.0 * 0.2,
            message: "the disk is full".to_owned(),
        };
        assert_eq!(
            output.to_string(),
            "writing the run's output at t = 0.6 s: the disk is full"
        );
        let simulation = ExperimentError::Simulation {
            agent: 2,
            t: 0.1 + 0.05,
            source: SimError::TiltGuard {
                phi: 0.1 + 0.05,
                theta: -std::f64::consts::FRAC_PI_2,
                cos_product: 2f64.sqrt() * 1e-9,
                guard: crate::prec::THRUST_TILT_COS_MIN,
            },
        };
        assert_eq!(
            simulation.to_string(),
            "agent 2 at t = 0.15 s: thrust law undefined: cos φ cos θ = 1.41421e-9 \
             (φ = 0.15 rad, θ = -1.5708 rad) is below the guard 0.05; the vehicle is \
             tilted too far for the altitude loop"
        );
    }
}
