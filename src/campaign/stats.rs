//! The statistics of a campaign, per cell (fleet × policy): rates with
//! exact Clopper–Pearson intervals, shares of the step outcomes, and the
//! means of the conservatism measures.

use serde::{Deserialize, Serialize};

use super::trial::{quantile, TrialOutcome, TrialRecord};
use super::Policy;
use crate::verification::BinomialCount;

/// The confidence of the intervals of [`CellSummary`].
pub const CONFIDENCE: f64 = 0.95;

/// A rate `k / n` with its two-sided exact (Clopper–Pearson) interval at
/// [`CONFIDENCE`]: `[B⁻¹(a/2; k, n − k + 1), B⁻¹(1 − a/2; k + 1, n − k)]`,
/// `a = 1 − CONFIDENCE` (Clopper and Pearson 1934), computed as the two
/// one-sided bounds at `1 − a/2`
/// ([`BinomialCount::clopper_pearson_lower`],
/// [`BinomialCount::clopper_pearson_upper`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Events.
    pub k: u64,
    /// Trials.
    pub n: u64,
    /// `k / n`.
    pub rate: f64,
    /// The interval's lower end.
    pub lower: f64,
    /// Its upper end.
    pub upper: f64,
}

impl Rate {
    /// The rate of `k` events in `n` trials, or none for `n = 0` (or
    /// `k > n`).
    #[must_use]
    pub fn new(k: u64, n: u64) -> Option<Self> {
        let count = BinomialCount::new(k, n).ok().filter(|_| n > 0)?;
        let level = 1.0 - 0.5 * (1.0 - CONFIDENCE);
        Some(Self {
            k,
            n,
            rate: k as f64 / n as f64,
            lower: count.clopper_pearson_lower(level).ok()?,
            upper: count.clopper_pearson_upper(level).ok()?,
        })
    }
}

/// What one cell of a campaign measured over its trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// The fleet's index.
    pub fleet: usize,
    /// The policy cell.
    pub policy: Policy,
    /// Trials recorded.
    pub trials: usize,
    /// Of those, complete runs.
    pub complete: usize,
    /// Runs that stopped mid-way (measured over the part simulated).
    pub stopped: usize,
    /// Trials that could not run (nothing measured).
    pub failed: usize,
    /// Inner steps (each agent's) with a true position outside its cell,
    /// over all inner steps of the trials that ran.
    pub step_exit_rate: Option<Rate>,
    /// Trials (that ran) with any such step.
    pub trial_exit_rate: Option<Rate>,
    /// The share of outer steps whose optimum was applied.
    pub optimal_share: Option<f64>,
    /// The share of outer steps whose softened plan was applied.
    pub softened_share: Option<f64>,
    /// The share of outer steps that applied a fallback.
    pub fallback_share: Option<f64>,
    /// The mean over trials of [`TrialRecord::settled_distance`], m.
    pub settled_distance: Option<f64>,
    /// The mean over trials of [`TrialRecord::mean_backoff`], m.
    pub mean_backoff: Option<f64>,
    /// The mean over trials of [`TrialRecord::gust_offset`], m.
    pub gust_offset: Option<f64>,
    /// The median over trials (nearest rank, the lower of the two middle
    /// values of an even count) of each trial's median controller time, µs.
    pub solve_us_p50: Option<f64>,
    /// The median over trials (nearest rank) of each trial's 99th
    /// percentile, µs.
    pub solve_us_p99: Option<f64>,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// The summary of one cell from its records (all of `fleet` and
/// `policy`).
#[must_use]
pub fn summarise_cell(fleet: usize, policy: Policy, records: &[&TrialRecord]) -> CellSummary {
    let ran: Vec<&&TrialRecord> = records
        .iter()
        .filter(|r| !matches!(r.outcome, TrialOutcome::Failed(_)))
        .collect();
    let count = |f: fn(&TrialOutcome) -> bool| records.iter().filter(|r| f(&r.outcome)).count();
    let steps: usize = ran
        .iter()
        .map(|r| r.optimal_steps + r.softened_steps + r.fallback_steps)
        .sum();
    let share = |f: fn(&TrialRecord) -> usize| {
        (steps > 0).then(|| ran.iter().map(|r| f(r)).sum::<usize>() as f64 / steps as f64)
    };
    CellSummary {
        fleet,
        policy,
        trials: records.len(),
        complete: count(|o| *o == TrialOutcome::Complete),
        stopped: count(|o| matches!(o, TrialOutcome::Stopped(_))),
        failed: count(|o| matches!(o, TrialOutcome::Failed(_))),
        step_exit_rate: Rate::new(
            ran.iter().map(|r| r.inner_steps_outside).sum(),
            ran.iter().map(|r| r.agent_inner_steps).sum(),
        ),
        trial_exit_rate: Rate::new(
            ran.iter().filter(|r| r.any_exit()).count() as u64,
            ran.len() as u64,
        ),
        optimal_share: share(|r| r.optimal_steps),
        softened_share: share(|r| r.softened_steps),
        fallback_share: share(|r| r.fallback_steps),
        settled_distance: mean(ran.iter().filter_map(|r| r.settled_distance)),
        mean_backoff: mean(ran.iter().filter_map(|r| r.mean_backoff)),
        gust_offset: mean(ran.iter().filter_map(|r| r.gust_offset)),
        solve_us_p50: quantile(
            &mut ran
                .iter()
                .filter_map(|r| r.solve_us_p50)
                .collect::<Vec<_>>(),
            0.5,
        ),
        solve_us_p99: quantile(
            &mut ran
                .iter()
                .filter_map(|r| r.solve_us_p99)
                .collect::<Vec<_>>(),
            0.5,
        ),
    }
}

/// The summaries of every cell present in `records`, in their order
/// (records sorted by fleet, cell, trial, as [`super::run_campaign`]
/// returns them).
#[must_use]
pub fn summarise(records: &[TrialRecord]) -> Vec<CellSummary> {
    let mut cells: Vec<(usize, Policy)> = Vec::new();
    for r in records {
        if !cells.contains(&(r.fleet, r.policy)) {
            cells.push((r.fleet, r.policy));
        }
    }
    cells
        .into_iter()
        .map(|(fleet, policy)| {
            let mine: Vec<&TrialRecord> = records
                .iter()
                .filter(|r| r.fleet == fleet && r.policy == policy)
                .collect();
            summarise_cell(fleet, policy, &mine)
        })
        .collect()
}
