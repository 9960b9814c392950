//! What a run records from its vehicles, round by round ([`RunCollector`]),
//! in one process ([`super::run`]) or run on their own
//! ([`super::VehicleRun`]).

use std::time::Instant;

use super::{ExperimentError, RunFailure, VehicleFlight, VehicleStep};
use crate::experiment::proximity::Proximity;
use crate::experiment::report::{LostAgent, RunResult, RunSink, RunStop};
use crate::experiment::runner::error_chain;
use crate::experiment::scenario::Scenario;
use crate::experiment::tally::{AgentMetrics, Extent, Tally, Totals};
use crate::experiment::Summary;
use crate::linalg::Num;
use crate::setup::PositionSetup;

/// What a vehicle hands over at the end of a run.
#[derive(Debug, Clone)]
pub struct VehicleEnd {
    /// The true position `(x, y)` at the end, m.
    pub position: [f64; 2],
    /// What its inner steps and rounds measured ([`super::VehicleRun::metrics`]).
    pub metrics: AgentMetrics,
}

/// The recorder of one run (extension beyond the paper, for vehicles run
/// on their own: [`super::VehicleRun`]). Fed per outer step the vehicles'
/// [`VehicleStep`]s ([`RunCollector::round`]), then their
/// [`VehicleFlight`]s ([`RunCollector::flights`]), it hands rows and
/// samples to its sink as [`super::run_with`] does and ends with the same
/// [`Summary`] ([`RunCollector::finish`]).
///
/// # Example
/// Two outer steps of §4.4, the four vehicles in lockstep, give the
/// in-process run's summary:
/// ```
/// use ccmpc::experiment::{run, CsvSink, RunCollector, Scenario, VehicleRun};
/// let mut s = Scenario::default();
/// s.timing.duration = 0.4;
/// let mut vehicles: Vec<_> = (0..4).map(|i| VehicleRun::new(&s, i).unwrap()).collect();
/// let mut csv = CsvSink::new(std::io::sink()).unwrap();
/// let mut collector = RunCollector::new(&s, &mut csv).unwrap();
/// for k in 0..2 {
///     let time = k as f64 * s.timing.T_out;
///     let x: Vec<_> = vehicles.iter().map(|v| v.estimate().clone()).collect();
///     let steps = vehicles
///         .iter_mut()
///         .map(|v| {
///             let others: Vec<_> = x.iter().enumerate().filter(|(j, _)| *j != v.id()).collect();
///             v.control(k, &others).unwrap()
///         })
///         .collect();
///     collector.round(time, steps).unwrap();
///     let flights = vehicles.iter_mut().map(|v| v.fly().unwrap()).collect();
///     collector.flights(time, flights).unwrap();
/// }
/// let ends = vehicles.iter().map(VehicleRun::end).collect();
/// let mut summary = collector.finish(vehicles[0].alpha(), ends, None).unwrap();
/// let mut reference = run(&s).unwrap().summary;
/// (summary.wall_time_s, reference.wall_time_s) = (0.0, 0.0);
/// assert_eq!(summary, reference);
/// ```
pub struct RunCollector<'s> {
    scenario: &'s Scenario,
    sink: &'s mut dyn RunSink,
    tally: Tally,
    proximity: Proximity,
    /// The true positions of one inner step (a buffer).
    positions: Vec<[f64; 2]>,
    inner_steps: usize,
    rounds_with_ties: usize,
    fast_observer_rms: f64,
    /// Per agent, whether it is in the run ([`RunCollector::lose`]).
    present: Vec<bool>,
    lost: Vec<LostAgent>,
    pub(super) wall: Instant,
}

impl<'s> RunCollector<'s> {
    /// Creates a collector of `scenario`'s run, feeding `sink`.
    ///
    /// # Errors
    /// [`ExperimentError::Scenario`] if [`Scenario::validate`] fails;
    /// [`ExperimentError::Setup`] or [`ExperimentError::Prop1`] if the 1 ms
    /// observer cannot be built.
    pub fn new(scenario: &'s Scenario, sink: &'s mut dyn RunSink) -> Result<Self, ExperimentError> {
        scenario.validate()?;
        let (c, t) = (&scenario.controller, &scenario.timing);
        let fast = scenario.position_setup(t.T_in, &c.fast_weights())?;
        Self::with_fast(scenario, sink, &fast)
    }

    /// [`RunCollector::new`] for a validated `scenario`, its 1 ms position
    /// setup `fast` built already.
    pub(super) fn with_fast(
        scenario: &'s Scenario,
        sink: &'s mut dyn RunSink,
        fast: &PositionSetup,
    ) -> Result<Self, ExperimentError> {
        let ss = fast.plant.steady_state_error_covariance()?;
        Ok(Self {
            scenario,
            sink,
            tally: Tally::new(scenario, scenario.agents.len()),
            proximity: Proximity::new(),
            positions: Vec::with_capacity(scenario.agents.len()),
            inner_steps: 0,
            rounds_with_ties: 0,
            fast_observer_rms: (ss[(0, 0)] + ss[(2, 2)]).sqrt(),
            present: vec![true; scenario.agents.len()],
            lost: Vec::new(),
            wall: Instant::now(),
        })
    }

    /// Removes `agent` from the run from the outer step at `time` on
    /// (extension beyond the paper: a vehicle that stopped answering).
    /// Later rounds and flights are of the agents present; [`Summary::lost`]
    /// names it, with the metrics and position of its [`VehicleEnd`] at
    /// [`RunCollector::finish`].
    ///
    /// # Errors
    /// [`ExperimentError::Vehicles`] for an unknown or lost agent, or the
    /// last one present.
    pub fn lose(&mut self, agent: usize, time: f64) -> Result<(), ExperimentError> {
        let n = self.present.len();
        if agent >= n {
            return Err(ExperimentError::Vehicles(format!(
                "agent {agent} lost at t = {time} s: the scenario has {n} agents, 0 to {}",
                n - 1,
                time = Num(time)
            )));
        }
        if !self.present[agent] {
            return Err(ExperimentError::Vehicles(format!(
                "agent {agent} lost at t = {time} s: it was lost already",
                time = Num(time)
            )));
        }
        if self.present.iter().filter(|&&p| p).count() == 1 {
            return Err(ExperimentError::Vehicles(format!(
                "agent {agent} lost at t = {time} s: it is the last agent of the run",
                time = Num(time)
            )));
        }
        self.present[agent] = false;
        self.proximity.forget();
        self.lost.push(LostAgent {
            agent,
            t: time,
            rejoined: None,
        });
        Ok(())
    }

    /// Returns a lost `agent` to the run from the outer step at `time` on;
    /// [`Summary::lost`] keeps when it left and came back.
    ///
    /// # Errors
    /// [`ExperimentError::Vehicles`] for an agent that is not lost.
    pub fn rejoin(&mut self, agent: usize, time: f64) -> Result<(), ExperimentError> {
        let lost = self
            .lost
            .iter_mut()
            .rev()
            .find(|l| l.agent == agent && l.rejoined.is_none())
            .filter(|_| !self.present[agent]);
        let Some(lost) = lost else {
            return Err(ExperimentError::Vehicles(format!(
                "agent {agent} back at t = {time} s: it is not a lost agent of the run",
                time = Num(time)
            )));
        };
        lost.rejoined = Some(time);
        self.present[agent] = true;
        self.proximity.forget();
        Ok(())
    }

    /// Checks that `got` are the agents present, in order; else says what
    /// `what` needs.
    fn check_agents(&self, got: &[usize], what: &str) -> Result<(), String> {
        let present: Vec<usize> = (0..self.present.len())
            .filter(|&i| self.present[i])
            .collect();
        if got == present {
            return Ok(());
        }
        let n = self.present.len();
        let needs = if present.len() == n {
            format!("their {n} {what}s in agent order")
        } else {
            format!("the {what}s of the agents present, {present:?}, in order")
        };
        Err(format!("{needs}; got the {what}s of the agents {got:?}"))
    }

    /// Records the round at `time`: the steps of the agents present, in
    /// agent order.
    ///
    /// # Errors
    /// [`ExperimentError::Output`] (in a [`RunFailure`] of no agent) if
    /// the sink refuses a row; [`ExperimentError::Vehicles`], recording
    /// nothing, unless `steps` holds one step per agent present, in order.
    pub fn round(&mut self, time: f64, steps: Vec<VehicleStep>) -> Result<(), Box<RunFailure>> {
        let n = self.scenario.agents.len();
        let got: Vec<usize> = steps.iter().map(|s| s.row.agent).collect();
        if let Err(needs) = self.check_agents(&got, "step") {
            let error = ExperimentError::Vehicles(format!(
                "the round at t = {time} s of {n} agents needs {needs}",
                time = Num(time)
            ));
            return Err(RunFailure::at(time, None)(error));
        }
        self.tally.round(time);
        self.rounds_with_ties += usize::from(steps.iter().any(|s| s.partition_has_ties));
        for step in steps {
            self.tally.row(&step.row);
            self.sink
                .row(step.row)
                .map_err(|e| output_failure(time, &e))?;
        }
        Ok(())
    }

    /// Records the inner steps of the outer step at `time`: the flights of
    /// the agents present, in agent order.
    ///
    /// # Errors
    /// The failure that ended the flights early, if one did: the first in
    /// (time, agent) order, a vehicle's before the gust law's (the samples
    /// before it are recorded); [`ExperimentError::Output`] if the sink
    /// refuses a sample; [`ExperimentError::Vehicles`], recording nothing,
    /// unless `flights` holds one flight per agent present, in order.
    pub fn flights(
        &mut self,
        time: f64,
        flights: Vec<VehicleFlight>,
    ) -> Result<(), Box<RunFailure>> {
        let n = self.scenario.agents.len();
        let got: Vec<usize> = flights.iter().map(|f| f.agent).collect();
        if let Err(needs) = self.check_agents(&got, "flight") {
            let error = ExperimentError::Vehicles(format!(
                "the inner steps after t = {time} s of {n} agents need {needs}",
                time = Num(time)
            ));
            return Err(RunFailure::at(time, None)(error));
        }
        let t_in = self.scenario.timing.T_in;
        // The inner steps every vehicle completed, in time order: the
        // smallest distance between agents, exact, in O(N) per step (a
        // Verlet list: experiment::proximity).
        let done = flights.iter().map(|f| f.path.len()).min().unwrap_or(0);
        for j in 0..done {
            self.positions.clear();
            self.positions.extend(flights.iter().map(|f| f.path[j]));
            // The time of inner step j's end, as the flights' laws have it.
            let t_j = time + j as f64 * t_in;
            self.proximity.observe(&self.positions, t_j + t_in);
        }
        self.inner_steps += done;
        let mut fine: Vec<_> = Vec::with_capacity(flights.len());
        let mut vehicle_failure: Option<(usize, usize, Box<RunFailure>)> = None;
        let mut law_failure = None;
        for f in flights {
            match f.failure {
                Some(failure) if failure.agent.is_some() => {
                    let key = (f.path.len(), f.agent);
                    if vehicle_failure
                        .as_ref()
                        .is_none_or(|(j, k, _)| key < (*j, *k))
                    {
                        vehicle_failure = Some((key.0, key.1, failure));
                    }
                }
                Some(failure) => law_failure = law_failure.or(Some(failure)),
                None => {}
            }
            fine.push((f.agent, f.fine));
        }
        let failure = vehicle_failure.map(|(_, _, f)| f).or(law_failure);
        if let Some(f) = &failure {
            // The other vehicles ran on to the end of the outer step: their
            // 10 ms samples after the failure are dropped, so the record
            // ends where the run stopped (their metrics keep those steps).
            for (_, samples) in &mut fine {
                samples.retain(|sample| sample.t <= f.t + t_in);
            }
        }
        for (i, samples) in fine {
            for sample in samples {
                self.tally.fine(i, sample);
                if let Err(e) = self.sink.fine(i, sample) {
                    // The failure that stopped the inner steps comes first.
                    return Err(failure.unwrap_or_else(|| output_failure(time, &e)));
                }
            }
        }
        failure.map_or(Ok(()), Err)
    }

    /// Returns the run's summary from the vehicles' ends (in agent order),
    /// `α` of (13) and the failure that stopped the run, if any.
    ///
    /// # Errors
    /// [`ExperimentError::Stopped`] if `failure` stopped the run, with the
    /// summary of the part simulated; [`ExperimentError::Vehicles`] unless
    /// `ends` holds one end per agent.
    pub fn finish(
        mut self,
        alpha: f64,
        ends: Vec<VehicleEnd>,
        failure: Option<Box<RunFailure>>,
    ) -> Result<Summary, ExperimentError> {
        let n = self.scenario.agents.len();
        if ends.len() != n {
            return Err(ExperimentError::Vehicles(format!(
                "the end of a run of {n} agents needs the ends of its {n} vehicles; got {}",
                ends.len()
            )));
        }
        let t = &self.scenario.timing;
        let (final_positions, metrics): (Vec<_>, Vec<_>) =
            ends.into_iter().map(|e| (e.position, e.metrics)).unzip();
        self.tally.metrics = metrics;
        let stopped = failure.as_ref().map(|f| RunStop {
            reason: f.error.to_string(),
            t: f.t,
            agent: f.agent,
        });
        let totals = Totals {
            final_positions,
            alpha,
            min_dist: self.proximity.best(),
            fast_observer_rms: self.fast_observer_rms,
            extent: Extent {
                inner_steps: self.inner_steps,
                end: failure.as_ref().map_or(t.duration, |f| f.t),
                stopped,
                rounds_with_ties: self.rounds_with_ties,
            },
            wall_time_s: self.wall.elapsed().as_secs_f64(),
        };
        let mut summary = self.tally.finish(self.scenario, totals);
        summary.lost = self.lost;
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
}

/// The sink refused a row or sample of the outer step at `time`.
fn output_failure(time: f64, e: &std::io::Error) -> Box<RunFailure> {
    let message = error_chain(e);
    RunFailure::at(time, None)(ExperimentError::Output { t: time, message })
}
