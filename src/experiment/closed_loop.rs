//! The closed loop of Fig. 1 for a whole fleet.
//!
//! Per outer step `k` (every `T_s^out`), one [`Fleet::round`]: every
//! agent's Voronoi cell (6) from the fleet's **estimated** positions
//! (Assumption 2: each agent knows the others' positions; the estimates are
//! what a fleet would share), and every agent's
//! [`crate::DeploymentAgent::control`] with `x̂(k)` from its 1 ms observer
//! and the known `μ_d(t)`; a step without an optimum is handled by the
//! scenario's [`crate::InfeasiblePolicy`], and counted.
//!
//! Per inner step (every `T_s^in`), each vehicle's rate limiter, inner
//! loops, RK4 step, process noise and measurement advance
//! ([`crate::sim::Agent`]), and its fast observer (3) at `T_s^in` is driven
//! by the rate-limited references and the measurement (Fig. 1).

mod build;

use std::time::Instant;

use nalgebra::{DVector, Vector2, Vector4};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use thiserror::Error;

use build::{augmented, fleet, noise, vehicles};

use super::proximity::Proximity;
use super::report::{Collected, FineSample, RunResult, RunSink, RunStop, StepRow};
use super::runner::error_chain;
use super::scenario::{Scenario, ScenarioError};
use super::tally::{AgentMetrics, Extent, Tally, Totals};
use crate::deployment::{AgentError, Fleet, FleetError};
use crate::eq03_observer::ObserverError;
use crate::ext_offset_free::{DisturbancePolicy, OffsetFreeError};
use crate::geometry::{ConvexPolygon, GeometryError};
use crate::paper::{PositionSetup, SetupError};
use crate::prop1_error_covariance::Prop1Error;
use crate::qp::SelectedBackend;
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
    /// Extension beyond the paper: the augmented plants of
    /// `disturbance = "estimated"` could not be built.
    #[error("disturbance = \"estimated\": {0}")]
    OffsetFree(#[from] OffsetFreeError),
    /// The fast observer could not be stepped.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// The fast observer's steady-state error covariance (Proposition 1).
    #[error(transparent)]
    Prop1(#[from] Prop1Error),
    /// A control round failed: cells that cannot be computed (two
    /// estimates at one point), a cell without a Chebyshev centre, or a
    /// controller step that cannot be posed.
    #[error("at t = {t} s: {source}")]
    Round {
        /// The time.
        t: f64,
        /// What failed.
        source: FleetError,
    },
    /// The nonlinear simulation failed.
    #[error("agent {agent} at t = {t} s: {source}")]
    Simulation {
        /// The agent.
        agent: usize,
        /// The time.
        t: f64,
        /// What failed.
        source: SimError,
    },
    /// The run started but could not go on: `cause` says why, and
    /// `partial` keeps every row, 10 ms sample and a summary of the part
    /// simulated (its [`Summary::stopped`](super::Summary::stopped) says
    /// why, when and which agent).
    #[error("the run stopped at t = {t} s, after {outer_steps} outer steps")]
    Stopped {
        /// The simulated time of the failure, s.
        t: f64,
        /// The outer steps recorded before it.
        outer_steps: usize,
        /// What failed: a [`ExperimentError::Round`],
        /// [`ExperimentError::Simulation`], [`ExperimentError::Observer`]
        /// or [`ExperimentError::Setup`] of the disturbance's mean.
        #[source]
        cause: Box<ExperimentError>,
        /// What was computed up to then.
        partial: Box<RunResult>,
    },
    /// A [`super::RunSink`] could not take a row or sample
    /// ([`super::run_with`]).
    #[error("writing the run's output at t = {t} s: {message}")]
    Output {
        /// The simulated time of the outer step, s.
        t: f64,
        /// Why (the I/O error's message).
        message: String,
    },
}

/// One simulated vehicle: the nonlinear quadrotor with its inner loops, its
/// 1 ms observer's estimate, the last measurement, the command it holds and
/// its own stream of the seeded noise generator.
struct Vehicle {
    plant: Agent,
    /// `x̂` (`[x̂; d̂]` under `disturbance = "estimated"`).
    x_hat: DVector<f64>,
    y_prev: Vector2<f64>,
    command: Vector2<f64>,
    rng: ChaCha8Rng,
    /// The observer's inputs `r`, `y` and its next estimate (buffers, so
    /// that an inner step allocates nothing).
    r: DVector<f64>,
    y: DVector<f64>,
    next: DVector<f64>,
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

/// A failure of the loop: what failed, when, and which agent's.
struct Failure {
    error: ExperimentError,
    t: f64,
    agent: Option<usize>,
}

impl Failure {
    fn at(t: f64, agent: Option<usize>) -> impl Fn(ExperimentError) -> Box<Failure> {
        move |error| Box::new(Failure { error, t, agent })
    }
}

/// One vehicle's inner steps of an outer step: its positions after each,
/// and the failure that ended them early, if one did.
struct VehiclePath {
    path: Vec<[f64; 2]>,
    failure: Option<Box<Failure>>,
}

/// What the loop has recorded so far: kept when it stops.
struct Record<'s> {
    /// Where the rows and samples go.
    sink: &'s mut dyn RunSink,
    /// The summary so far.
    tally: Tally,
    /// Per agent, the 10 ms samples of the current outer step (a buffer).
    fine: Vec<Vec<FineSample>>,
    /// The running minimum distance between agents.
    proximity: Proximity,
    /// The true positions of the last inner step (a buffer).
    positions: Vec<[f64; 2]>,
    inner_steps: usize,
    rounds_with_ties: usize,
}

/// What the loop runs on, built once before the first step.
struct Setup<'a> {
    scenario: &'a Scenario,
    fast: PositionSetup,
    process_base: ProcessNoise,
    measurement: MeasurementNoise,
    /// The 1 ms augmented plant of `disturbance = "estimated"`, whose
    /// observer produces `[x̂; d̂]`.
    estimator: Option<PositionSetup>,
}

/// Simulates `scenario`, and returns every row and sample with the
/// summary.
///
/// # Errors
/// [`ExperimentError`] for an invalid scenario or a model, observer,
/// controller or fleet that cannot be built: nothing was simulated. A run
/// that cannot go on after it started (a round that cannot be completed:
/// two estimates at one point, a controller step that cannot be posed; a
/// failed nonlinear or observer step, such as the quadrotor's tilt guard)
/// is [`ExperimentError::Stopped`], which keeps everything computed up to
/// then, its summary saying why ([`super::Summary::stopped`]). An
/// infeasible QP is not an error: it is counted and handled by the
/// scenario's policy; an estimate outside `W` is counted
/// ([`super::AgentSummary::outer_steps_estimate_outside_region`]).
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

/// Simulates `scenario`, handing each row and 10 ms sample to `sink` as it
/// is computed, and returns the summary: the same run and the same summary
/// as [`run`], in memory that does not grow with the rows (an extension
/// beyond the paper, for long runs and large fleets; the summary keeps
/// per agent only what its windows still need).
///
/// # Errors
/// As [`run`]; a sink that fails stops the run
/// ([`ExperimentError::Stopped`] with [`ExperimentError::Output`] as its
/// cause), and the partial result of a stop has the summary only (its rows
/// and samples went to the sink).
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
    scenario.validate()?;
    let wall = Instant::now();
    let (c, t) = (&scenario.controller, &scenario.timing);
    let region = ConvexPolygon::from_vertices(scenario.region.vertices.clone())
        .map_err(ExperimentError::Region)?;
    let pred = scenario.position_setup(t.T_out, &c.prediction_weights())?;
    let fast = scenario.position_setup(t.T_in, &c.fast_weights())?;
    // Under `estimated` the controller and the 1 ms observer run on the
    // augmented plants; the simulation's noise stays that of `fast`.
    let (pred, estimator) = match c.disturbance {
        DisturbancePolicy::Estimated => {
            let (pred_a, fast_a) = augmented(scenario, &pred, &fast)?;
            (pred_a, Some(fast_a))
        }
        _ => (pred, None),
    };
    let estimating = estimator.as_ref().unwrap_or(&fast);
    // The disturbance states of `estimated` (0 otherwise), after the 4 of
    // (18).
    let n_d = estimating.plant.model().n() - fast.plant.model().n();
    let mut fleet = fleet(scenario, region, (&pred, estimating), n_d)?;
    let (process_base, measurement) = noise(scenario, &fast)?;
    let mut vehicles = vehicles(scenario, &measurement, n_d)?;
    let ss = fast.plant.steady_state_error_covariance()?;

    let n_agents = vehicles.len();
    let outer_steps = (t.duration / t.T_out).round() as usize;
    let mut record = Record {
        sink,
        tally: Tally::new(scenario, n_agents),
        fine: vec![Vec::new(); n_agents],
        proximity: Proximity::new(),
        positions: Vec::with_capacity(n_agents),
        inner_steps: 0,
        rounds_with_ties: 0,
    };
    let setup = Setup {
        scenario,
        fast,
        process_base,
        measurement,
        estimator,
    };
    let failure = (0..outer_steps)
        .try_for_each(|k| outer_step(&setup, k, &mut fleet, &mut vehicles, &mut record))
        .err();

    let final_positions: Vec<[f64; 2]> = vehicles
        .iter()
        .map(|v| [v.plant.state()[X], v.plant.state()[Y]])
        .collect();
    let stopped = failure.as_ref().map(|f| RunStop {
        reason: f.error.to_string(),
        t: f.t,
        agent: f.agent,
    });
    let totals = Totals {
        final_positions,
        alpha: fleet.agents()[0].controller().alpha(),
        min_dist: record.proximity.best(),
        fast_observer_rms: (ss[(0, 0)] + ss[(2, 2)]).sqrt(),
        extent: Extent {
            inner_steps: record.inner_steps,
            end: failure.as_ref().map_or(t.duration, |f| f.t),
            stopped,
            rounds_with_ties: record.rounds_with_ties,
        },
        wall_time_s: wall.elapsed().as_secs_f64(),
    };
    let summary = record.tally.finish(scenario, totals);
    match failure {
        None => Ok(summary),
        Some(f) => Err(ExperimentError::Stopped {
            t: f.t,
            outer_steps: summary.outer_steps,
            cause: Box::new(f.error),
            partial: Box::new(RunResult {
                rows: Vec::new(),
                fine: Vec::new(),
                summary,
            }),
        }),
    }
}

/// Outer step `k`: one round of the fleet, its rows, then `T_out / T_in`
/// inner steps of every vehicle.
fn outer_step(
    setup: &Setup<'_>,
    k: usize,
    fleet: &mut Fleet<SelectedBackend>,
    vehicles: &mut [Vehicle],
    record: &mut Record<'_>,
) -> Result<(), Box<Failure>> {
    let Setup {
        scenario,
        fast,
        process_base,
        estimator,
        ..
    } = setup;
    let t = &scenario.timing;
    let ratio = (t.T_out / t.T_in).round() as usize;

    let time = k as f64 * t.T_out;
    let mu_d = DVector::from_vec(scenario.gust.mu_d(time));
    let estimates: Vec<DVector<f64>> = vehicles.iter().map(|v| v.x_hat.clone()).collect();
    // Under `estimated` the gust is not known: the controller's plant has
    // the disturbance as a state and no known mean.
    let mu_d = match estimator {
        None => mu_d,
        Some(e) => DVector::zeros(e.plant.model().n()),
    };
    let round = fleet
        .round(&estimates, &mu_d)
        .map_err(|source| ExperimentError::Round { t: time, source })
        .map_err(Failure::at(time, None))?;
    record.tally.round(time);
    record.rounds_with_ties += usize::from(!round.ties.is_empty());
    let metrics = &mut record.tally.metrics;
    for tie in &round.ties {
        for &i in &tie.agents {
            metrics[i].tied += 1;
        }
    }
    let output = |e: std::io::Error| {
        let message = error_chain(&e);
        Failure::at(time, None)(ExperimentError::Output { t: time, message })
    };
    for (i, v) in vehicles.iter_mut().enumerate() {
        let step = &round.steps[i];
        v.command = Vector2::from_column_slice(step.u.as_slice());
        let metrics = &mut record.tally.metrics;
        metrics[i].estimate_outside += usize::from(round.estimate_outside_region[i]);
        metrics[i].target_saturated +=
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
            cell: round.cells[i].vertices().to_vec(),
        };
        record.tally.row(&row);
        record.sink.row(row).map_err(output)?;
    }

    // Inner loop: T_out / T_in steps of every vehicle. Between two rounds
    // the vehicles are independent (each draws from its own stream of the
    // seeded generator), so they run in parallel and the result does not
    // depend on the number of threads.
    // The disturbance law of each inner step: `(t_in, index into
    // distinct)`. The gust's mean is piecewise constant, so each distinct
    // `μ_d` is discretised once per outer step (the same values as at every
    // step; an error is met at the first step with its `μ_d`).
    let mut laws: Vec<(f64, usize)> = Vec::with_capacity(ratio);
    let mut distinct: Vec<(Vec<f64>, DVector<f64>, ProcessNoise)> = Vec::new();
    let mut law_failure = None;
    for j in 0..ratio {
        let t_in = time + j as f64 * t.T_in;
        let mu_d = scenario.gust.mu_d(t_in);
        if let Some(k) = distinct.iter().position(|(m, _, _)| *m == mu_d) {
            laws.push((t_in, k));
            continue;
        }
        let law = fast
            .plant
            .model()
            .mu_delta(&DVector::from_column_slice(&mu_d))
            .map_err(|e| ExperimentError::Setup(e.into()))
            .and_then(|mu_in| {
                let process = process_base.with_mean(&mu_in).map_err(sim_error(0, t_in))?;
                Ok((mu_in, process))
            });
        match law {
            Ok((mu_in, process)) => {
                distinct.push((mu_d, mu_in, process));
                laws.push((t_in, distinct.len() - 1));
            }
            Err(e) => {
                law_failure = Some(Failure::at(t_in, None)(e));
                break;
            }
        }
    }
    let (cells, steps) = (&round.cells, &round.steps);
    let laws = Laws {
        steps: &laws,
        distinct: &distinct,
    };
    let inner_steps = |(i, ((v, metrics), fine)): (
        usize,
        ((&mut Vehicle, &mut AgentMetrics), &mut Vec<FineSample>),
    )| {
        let flight = Flight {
            cell: &cells[i].polygon,
            centre: steps[i].centre.centre,
            metrics,
            fine,
        };
        fly(setup, i, v, &laws, flight)
    };
    let paths: Vec<VehiclePath> = if crate::parallel::on_caller() {
        vehicles
            .iter_mut()
            .zip(record.tally.metrics.iter_mut())
            .zip(record.fine.iter_mut())
            .enumerate()
            .map(inner_steps)
            .collect()
    } else {
        vehicles
            .par_iter_mut()
            .zip(record.tally.metrics.par_iter_mut())
            .zip(record.fine.par_iter_mut())
            .enumerate()
            .map(inner_steps)
            .collect()
    };
    // The inner steps every vehicle completed, in time order: the smallest
    // distance between agents, exact, in O(N) per step (a Verlet list:
    // experiment::proximity).
    let done = paths.iter().map(|p| p.path.len()).min().unwrap_or(0);
    for (j, (t_in, _)) in laws.steps.iter().enumerate().take(done) {
        record.positions.clear();
        record.positions.extend(paths.iter().map(|p| p.path[j]));
        record.proximity.observe(&record.positions, t_in + t.T_in);
    }
    record.inner_steps += done;
    // The first failure in (time, agent) order, as a sequential loop would
    // meet it.
    let failure = paths
        .into_iter()
        .enumerate()
        .filter_map(|(i, p)| p.failure.map(|f| (p.path.len(), i, f)))
        .min_by_key(|&(j, i, _)| (j, i))
        .map(|(_, _, f)| f)
        .or(law_failure);
    if let Some(f) = &failure {
        // The other vehicles ran on to the end of the outer step: their
        // 10 ms samples after the failure are dropped, so the record ends
        // where the run stopped (their metrics keep those steps).
        for fine in &mut record.fine {
            fine.retain(|sample| sample.t <= f.t + t.T_in);
        }
    }
    for (i, fine) in record.fine.iter_mut().enumerate() {
        for sample in fine.drain(..) {
            record.tally.fine(i, sample);
            if let Err(e) = record.sink.fine(i, sample) {
                // The failure that stopped the inner steps comes first.
                return Err(failure.unwrap_or_else(|| output(e)));
            }
        }
    }
    failure.map_or(Ok(()), Err)
}

/// The disturbance laws of the inner steps of one outer step: per step,
/// its time and an index into `distinct`, the distinct `(μ_d, μ_δ^in,
/// process noise)` of the outer step.
struct Laws<'a> {
    steps: &'a [(f64, usize)],
    distinct: &'a [(Vec<f64>, DVector<f64>, ProcessNoise)],
}

/// What one vehicle's inner steps read and record: its cell and centre of
/// the round, its metrics and its 10 ms samples.
struct Flight<'a> {
    cell: &'a ConvexPolygon,
    centre: [f64; 2],
    metrics: &'a mut AgentMetrics,
    fine: &'a mut Vec<FineSample>,
}

/// Vehicle `i`'s inner steps of one outer step under `laws`: the plant with
/// its inner loops and noise, then the 1 ms observer; its positions after
/// each step, and the failure that ended them early, if one did.
fn fly(
    setup: &Setup<'_>,
    i: usize,
    v: &mut Vehicle,
    laws: &Laws<'_>,
    flight: Flight<'_>,
) -> VehiclePath {
    let Flight {
        cell,
        centre,
        metrics,
        fine,
    } = flight;
    let t = &setup.scenario.timing;
    let layout = setup.fast.plant.model().layout();
    let (ix, iy) = (layout.x_index(), layout.y_index());
    let fine_every = ((0.01 / t.T_in).round() as usize).max(1);
    let measurement = &setup.measurement;
    let mut path = Vec::with_capacity(laws.steps.len());
    for (j, &(t_in, law)) in laws.steps.iter().enumerate() {
        let (_, mu_in, process) = &laws.distinct[law];
        let step = v
            .plant
            .step(&v.command, process, measurement, &mut v.rng)
            .map_err(sim_error(i, t_in))
            .and_then(|rec| {
                v.r.copy_from_slice(rec.reference.as_slice());
                v.y.copy_from_slice(v.y_prev.as_slice());
                observe(setup, v, mu_in)?;
                Ok(rec)
            });
        let rec = match step {
            Ok(rec) => rec,
            Err(e) => {
                let failure = Some(Failure::at(t_in, Some(i))(e));
                return VehiclePath { path, failure };
            }
        };
        v.y_prev = rec.measurement;
        let pos = [rec.state[X], rec.state[Y]];
        // The square root of the sum of squares rather than `hypot`,
        // whose guard against overflow (errors beyond 1e154 m) cost
        // a twentieth of the run.
        let (ex, ey) = (pos[0] - v.x_hat[ix], pos[1] - v.x_hat[iy]);
        let e = (ex * ex + ey * ey).sqrt();
        metrics.record(e, cell.violation(pos));
        if (j + 1) % fine_every == 0 {
            fine.push(FineSample {
                t: t_in + t.T_in,
                distance_to_centre: (pos[0] - centre[0]).hypot(pos[1] - centre[1]),
                estimation_error: e,
            });
        }
        path.push([v.plant.state()[X], v.plant.state()[Y]]);
    }
    VehiclePath {
        path,
        failure: None,
    }
}

/// One step of a vehicle's 1 ms observer with its reference `v.r` and
/// measurement `v.y`: (3) under the paper's policy, with the gust's mean
/// `μ_δ^in` added under `feedforward`, the augmented predictor under
/// `estimated` ([`crate::ext_offset_free`]).
fn observe(
    setup: &Setup<'_>,
    v: &mut Vehicle,
    mu_in: &DVector<f64>,
) -> Result<(), ExperimentError> {
    let (model, observer) = match &setup.estimator {
        Some(e) => (e.plant.model(), e.plant.observer()),
        None => (setup.fast.plant.model(), setup.fast.plant.observer()),
    };
    let feedforward = setup.estimator.is_none()
        && setup.scenario.controller.disturbance == DisturbancePolicy::Feedforward;
    observer.predict_into(
        model,
        &v.x_hat,
        &v.r,
        &v.y,
        feedforward.then_some(mu_in),
        &mut v.next,
    )?;
    std::mem::swap(&mut v.x_hat, &mut v.next);
    Ok(())
}
