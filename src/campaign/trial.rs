//! One trial of a campaign: its scenario drawn from its generator, run,
//! and reduced to one record (one row of `trials.csv`).

use std::io;
use std::panic::{catch_unwind, AssertUnwindSafe};

use rand::RngCore;
use serde::{Deserialize, Serialize};

use super::{trial_rng, FleetSource, Policy};
use crate::experiment::{error_chain, run_with, ExperimentError, FineSample, RunSink, StepRow};

/// How a trial ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialOutcome {
    /// The run went to its end.
    Complete,
    /// The run stopped mid-way ([`ExperimentError::Stopped`]); the record
    /// describes the part simulated.
    Stopped(String),
    /// The trial could not run (its fleet could not be drawn, its scenario
    /// could not be built) or panicked: the reason, and nothing measured.
    Failed(String),
}

/// What one trial measured: one row of `trials.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// The fleet's index in the campaign.
    pub fleet: usize,
    /// The policy cell.
    pub policy: Policy,
    /// The trial's index within its cell.
    pub trial: usize,
    /// The noise seed the trial's scenario ran with.
    pub seed: u64,
    /// The number of agents.
    pub agents: usize,
    /// How it ended.
    pub outcome: TrialOutcome,
    /// Outer steps simulated.
    pub outer_steps: usize,
    /// Inner steps simulated, summed over the agents.
    pub agent_inner_steps: u64,
    /// Of those, the steps with a true position outside its cell.
    pub inner_steps_outside: u64,
    /// Outer steps, all agents, whose QP had an optimum that was applied.
    pub optimal_steps: usize,
    /// Outer steps whose infeasible QP was softened and applied.
    pub softened_steps: usize,
    /// Outer steps that applied a fallback (the shifted plan or the
    /// clipped unconstrained optimum).
    pub fallback_steps: usize,
    /// Infeasible QPs that were not softened.
    pub infeasible_steps: usize,
    /// The mean distance from the true positions to their centres over
    /// the second half of the time before the gust (of the run, without
    /// one), every 10 ms, all agents: the deployment once settled, m.
    pub settled_distance: Option<f64>,
    /// The mean over every agent's outer steps of the step's mean back-off
    /// ([`crate::experiment::StepRow::mean_backoff`]), m: the policy's
    /// conservatism.
    pub mean_backoff: Option<f64>,
    /// The mean over agents of the gust offset
    /// ([`crate::experiment::AgentSummary::gust_offset_norm`]), m.
    pub gust_offset: Option<f64>,
    /// The median of the per-step controller times, µs (not
    /// reproducible).
    pub solve_us_p50: Option<f64>,
    /// Their 99th percentile, µs (not reproducible).
    pub solve_us_p99: Option<f64>,
    /// Extension beyond the paper: outer steps, all agents, whose
    /// safeguarded problem was relaxed to a confidence below `P`
    /// ([`crate::StepOutcome::Relaxed`]); 0 without the safeguard.
    pub relaxed_steps: usize,
    /// The smallest confidence `P_k` of a relaxed step (`None` if none).
    pub min_confidence: Option<f64>,
    /// The smallest distance between the true positions of two agents, m
    /// (`None` for one agent).
    pub min_distance: Option<f64>,
    /// Outer steps, all agents, with the estimated position outside `W`.
    pub outer_steps_outside_region: usize,
    /// Extension beyond the paper: `2 r` for a safeguarded trial with the
    /// safety radius `r > 0` (`None` otherwise), the distance its agents
    /// must keep.
    pub safety_distance: Option<f64>,
    /// Inner steps, all agents, with a true position outside `W` (each
    /// also counted in [`TrialRecord::inner_steps_outside`]).
    pub inner_steps_outside_region: u64,
}

impl TrialRecord {
    /// Whether a true position left its cell at some inner step.
    #[must_use]
    pub fn any_exit(&self) -> bool {
        self.inner_steps_outside > 0
    }
}

/// What the trial keeps of its run: the solve times and the settled
/// distances.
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

/// The `q`-quantile of `v` (nearest rank on the sorted values: the
/// `⌈q n⌉`-th smallest, at least the first), or none for no values.
pub(super) fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// Runs trial `k` of `fleet` (index `fleet_index`) under `policy` in the
/// campaign seeded `seed`: the trial's generator ([`trial_rng`]) draws the
/// noise seed, then the random fleet if there is one; the scenario runs
/// with `policy` applied; a run that fails to start, stops or panics is a
/// record that says so, never an error of the campaign.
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
    let mut record = TrialRecord {
        fleet: fleet_index,
        policy,
        trial: k,
        seed: noise_seed,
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
    };
    let scenario = match fleet {
        FleetSource::Scenario(s) => Ok((**s).clone()),
        FleetSource::Random { base, fleet } => fleet.scenario(base, &mut rng),
    };
    let mut scenario = match scenario {
        Ok(s) => policy.apply(s),
        Err(e) => {
            record.outcome = TrialOutcome::Failed(error_chain(&e));
            return record;
        }
    };
    scenario.noise.seed = noise_seed;
    record.agents = scenario.agents.len();
    let c = &scenario.controller;
    record.safety_distance = (c.safeguard != crate::ext_safeguard::Safeguard::None
        && c.safety_radius > 0.0)
        .then_some(2.0 * c.safety_radius);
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
    let run = catch_unwind(AssertUnwindSafe(|| run_with(&scenario, &mut reducer)));
    let summary = match run {
        Ok(Ok(summary)) => summary,
        Ok(Err(ExperimentError::Stopped { partial, cause, .. })) => {
            record.outcome = TrialOutcome::Stopped(error_chain(&*cause));
            partial.summary
        }
        Ok(Err(e)) => {
            record.outcome = TrialOutcome::Failed(error_chain(&e));
            return record;
        }
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_owned());
            record.outcome = TrialOutcome::Failed(format!("panic: {message}"));
            return record;
        }
    };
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
    record
}
