//! A campaign trial, run into a `trials.csv` row.

use std::io;
use std::panic::{catch_unwind, AssertUnwindSafe};

use rand::RngCore;
use serde::{Deserialize, Serialize};

use super::{trial_rng, FleetSource, Policy};
use crate::experiment::{
    error_chain, run_with, ExperimentError, FineSample, RunSink, Scenario, StepRow, Summary,
};

/// How a trial ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialOutcome {
    /// The run finished.
    Complete,
    /// Stopped mid-way ([`ExperimentError::Stopped`]): the part run is
    /// measured.
    Stopped(String),
    /// Not run, or panicked: the reason; nothing measured.
    Failed(String),
}

/// A trial's measurements, over all agents: a `trials.csv` row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Fleet index.
    pub fleet: usize,
    /// Policy cell.
    pub policy: Policy,
    /// Index in the cell.
    pub trial: usize,
    /// Noise seed.
    pub seed: u64,
    /// Agent count.
    pub agents: usize,
    /// How it ended.
    pub outcome: TrialOutcome,
    /// Outer steps simulated.
    pub outer_steps: usize,
    /// Inner steps simulated.
    pub agent_inner_steps: u64,
    /// Of those, steps with a true position outside its cell.
    pub inner_steps_outside: u64,
    /// Outer steps applying the QP's optimum.
    pub optimal_steps: usize,
    /// Outer steps applying a softened infeasible QP.
    pub softened_steps: usize,
    /// Outer steps applying a fallback (shifted plan or clipped
    /// unconstrained optimum).
    pub fallback_steps: usize,
    /// Infeasible QPs not softened.
    pub infeasible_steps: usize,
    /// Mean true distance to the centres, m, every 10 ms over the second
    /// half of the pre-gust time (or run).
    pub settled_distance: Option<f64>,
    /// Mean [`crate::experiment::StepRow::mean_backoff`] over outer steps,
    /// m (conservatism).
    pub mean_backoff: Option<f64>,
    /// Mean [`crate::experiment::AgentSummary::gust_offset_norm`], m.
    pub gust_offset: Option<f64>,
    /// Median step controller time, µs (not reproducible).
    pub solve_us_p50: Option<f64>,
    /// Its 99th percentile, µs (not reproducible).
    pub solve_us_p99: Option<f64>,
    /// Outer steps relaxed below `P` ([`crate::StepOutcome::Relaxed`])
    /// (extension beyond the paper); 0 without the safeguard.
    pub relaxed_steps: usize,
    /// Smallest relaxed `P_k` (`None` if none).
    pub min_confidence: Option<f64>,
    /// Smallest true inter-agent distance, m (`None` for one).
    pub min_distance: Option<f64>,
    /// Outer steps with the estimate outside `W`.
    pub outer_steps_outside_region: usize,
    /// The distance to keep, `2 r`, if safeguarded with radius `r > 0`
    /// (extension beyond the paper).
    pub safety_distance: Option<f64>,
    /// Inner steps with a true position outside `W` (also in
    /// [`TrialRecord::inner_steps_outside`]).
    pub inner_steps_outside_region: u64,
}

impl TrialRecord {
    /// Whether a true position left its cell.
    #[must_use]
    pub fn any_exit(&self) -> bool {
        self.inner_steps_outside > 0
    }
}

/// The run's sink for the record.
struct Reducer {
    relaxed: usize,
    min_confidence: Option<f64>,
    from: f64,
    to: f64,
    distance_sum: f64,
    samples: u64,
    tightening_sum: f64,
    solve_us: Vec<f64>,
}

impl RunSink for Reducer {
    fn row(&mut self, row: StepRow) -> io::Result<()> {
        self.solve_us.push(row.solve_us);
        if row.applied == crate::deployment::AppliedInput::Relaxed {
            self.relaxed += 1;
        }
        if let Some(c) = row.confidence {
            self.min_confidence = Some(self.min_confidence.map_or(c, |m: f64| m.min(c)));
        }
        self.tightening_sum += row.mean_backoff;
        Ok(())
    }
    fn fine(&mut self, _agent: usize, s: FineSample) -> io::Result<()> {
        if s.t >= self.from && s.t < self.to {
            self.distance_sum += s.distance_to_centre;
            self.samples += 1;
        }
        Ok(())
    }
}

/// The nearest-rank `q`-quantile: the `⌈q n⌉`-th smallest of `v` (at least
/// the first); `None` if empty.
pub(super) fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// Runs trial `k` of `fleet` (index `fleet_index`) under `policy` in the
/// campaign seeded `seed`.
///
/// [`trial_rng`] draws the noise seed, then any random fleet; failures,
/// stops and panics are outcomes, never errors.
#[must_use]
pub fn run_trial(
    seed: u64,
    fleet_index: usize,
    fleet: &FleetSource,
    policy: Policy,
    k: usize,
) -> TrialRecord {
    let mut rng = trial_rng(seed, fleet_index, k);
    let noise_seed = rng.next_u64();
    let mut record = blank_record(fleet_index, policy, k, noise_seed);
    let scenario = match trial_scenario(fleet, policy, noise_seed, &mut rng) {
        Ok(s) => s,
        Err(reason) => {
            record.outcome = TrialOutcome::Failed(reason);
            return record;
        }
    };
    record.agents = scenario.agents.len();
    let c = &scenario.controller;
    record.safety_distance = (c.safeguard != crate::ext_safeguard::Safeguard::None
        && c.safety_radius > 0.0)
        .then_some(2.0 * c.safety_radius);
    match run_scenario(&scenario) {
        Ok((outcome, summary, reducer)) => {
            record.outcome = outcome;
            gather_row(&mut record, &summary, reducer);
        }
        Err(reason) => record.outcome = TrialOutcome::Failed(reason),
    }
    record
}

/// A complete record, nothing measured.
fn blank_record(fleet: usize, policy: Policy, trial: usize, seed: u64) -> TrialRecord {
    TrialRecord {
        fleet,
        policy,
        trial,
        seed,
        agents: 0,
        outcome: TrialOutcome::Complete,
        outer_steps: 0,
        agent_inner_steps: 0,
        inner_steps_outside: 0,
        optimal_steps: 0,
        softened_steps: 0,
        fallback_steps: 0,
        infeasible_steps: 0,
        settled_distance: None,
        mean_backoff: None,
        gust_offset: None,
        solve_us_p50: None,
        solve_us_p99: None,
        relaxed_steps: 0,
        min_confidence: None,
        min_distance: None,
        outer_steps_outside_region: 0,
        inner_steps_outside_region: 0,
        safety_distance: None,
    }
}

/// The scenario to run, or why none.
fn trial_scenario(
    fleet: &FleetSource,
    policy: Policy,
    noise_seed: u64,
    rng: &mut impl RngCore,
) -> Result<Scenario, String> {
    let scenario = match fleet {
        FleetSource::Scenario(s) => Ok((**s).clone()),
        FleetSource::Random { base, fleet } => fleet.scenario(base, rng),
    };
    let mut scenario = match scenario {
        Ok(s) => policy.apply(s),
        Err(e) => return Err(error_chain(&e)),
    };
    scenario.noise.seed = noise_seed;
    Ok(scenario)
}

/// Runs `scenario`, or says why it failed.
fn run_scenario(scenario: &Scenario) -> Result<(TrialOutcome, Summary, Reducer), String> {
    // The settled window: the second half of the time before the gust (of
    // the run, without one).
    let gust = &scenario.gust;
    let end = scenario.timing.duration;
    let to = if gust.start < end && gust.end > gust.start {
        gust.start
    } else {
        end
    };
    let mut reducer = Reducer {
        relaxed: 0,
        min_confidence: None,
        from: 0.5 * to,
        to,
        distance_sum: 0.0,
        samples: 0,
        tightening_sum: 0.0,
        solve_us: Vec::new(),
    };
    let run = catch_unwind(AssertUnwindSafe(|| run_with(scenario, &mut reducer)));
    let (outcome, summary) = match run {
        Ok(Ok(summary)) => (TrialOutcome::Complete, summary),
        Ok(Err(ExperimentError::Stopped { partial, cause, .. })) => {
            (TrialOutcome::Stopped(error_chain(&*cause)), partial.summary)
        }
        Ok(Err(e)) => return Err(error_chain(&e)),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_owned());
            return Err(format!("panic: {message}"));
        }
    };
    Ok((outcome, summary, reducer))
}

/// Fills `record` from the run.
fn gather_row(record: &mut TrialRecord, summary: &Summary, mut reducer: Reducer) {
    record.outer_steps = summary.outer_steps;
    record.agent_inner_steps = summary.inner_steps as u64 * record.agents as u64;
    record.inner_steps_outside = summary.inner_steps_outside_cell as u64;
    let total: usize = summary.status_counts.values().sum();
    for a in &summary.per_agent {
        record.softened_steps += a.softened_steps;
        record.fallback_steps += a.shifted_plan_steps + a.clipped_unconstrained_steps;
    }
    record.optimal_steps = total - record.softened_steps - record.fallback_steps;
    record.infeasible_steps = summary.infeasible_steps;
    record.relaxed_steps = reducer.relaxed;
    record.min_confidence = reducer.min_confidence;
    record.min_distance = (record.agents > 1 && summary.min_inter_agent_distance.is_finite())
        .then_some(summary.min_inter_agent_distance);
    record.outer_steps_outside_region = summary
        .per_agent
        .iter()
        .map(|a| a.outer_steps_estimate_outside_region)
        .sum();
    record.inner_steps_outside_region = summary.inner_steps_outside_region as u64;
    record.settled_distance =
        (reducer.samples > 0).then(|| reducer.distance_sum / reducer.samples as f64);
    record.mean_backoff = (!reducer.solve_us.is_empty())
        .then(|| reducer.tightening_sum / reducer.solve_us.len() as f64);
    let offsets: Vec<f64> = summary
        .per_agent
        .iter()
        .filter_map(|a| a.gust_offset_norm)
        .collect();
    record.gust_offset =
        (!offsets.is_empty()).then(|| offsets.iter().sum::<f64>() / offsets.len() as f64);
    record.solve_us_p50 = quantile(&mut reducer.solve_us, 0.5);
    record.solve_us_p99 = quantile(&mut reducer.solve_us, 0.99);
}
