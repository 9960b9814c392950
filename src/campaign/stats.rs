//! A campaign's statistics per cell: rates with exact Clopper–Pearson
//! intervals, step-outcome shares, conservatism means.

use serde::{Deserialize, Serialize};

use super::trial::{quantile, TrialOutcome, TrialRecord};
use super::Policy;
use crate::verification::BinomialCount;

/// The confidence of the intervals of [`CellSummary`].
pub const CONFIDENCE: f64 = 0.95;

/// A rate `k / n` with its two-sided exact interval at [`CONFIDENCE`]:
/// `[B⁻¹(a/2; k, n − k + 1), B⁻¹(1 − a/2; k + 1, n − k)]`,
/// `a = 1 − CONFIDENCE` (Clopper and Pearson 1934;
/// [`BinomialCount::clopper_pearson_lower`],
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
    /// The rate of `k` events in `n` trials; none for `n = 0` or `k > n`.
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
    /// Agent inner steps with a true position outside its cell (trials that
    /// ran).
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
    /// The median over trials (nearest rank, lower middle) of each trial's
    /// median controller time, µs.
    pub solve_us_p50: Option<f64>,
    /// The median over trials (nearest rank) of each trial's 99th
    /// percentile, µs.
    pub solve_us_p99: Option<f64>,
    /// The share of steps the safeguard relaxed below confidence `P` (extension
    /// beyond the paper).
    #[serde(default)]
    pub relaxed_share: Option<f64>,
    /// The smallest confidence `P_k` of a relaxed or softened step
    /// (`None` if the cell has none).
    #[serde(default)]
    pub min_confidence: Option<f64>,
    /// The smallest distance between two agents in any trial, m.
    #[serde(default)]
    pub min_distance: Option<f64>,
    /// Outer steps, all agents and trials, with an estimate outside `W`.
    #[serde(default)]
    pub steps_outside_region: usize,
    /// Inner steps, all agents and trials, with a true position outside `W`
    /// (a subset of those outside the cell).
    #[serde(default)]
    pub inner_steps_outside_region: u64,
    /// Of the safeguarded trials with radius `r > 0`, those whose agents came
    /// closer than `2 r` (`None` if none) (extension beyond the paper).
    #[serde(default)]
    pub trials_below_safety_distance: Option<Rate>,
}

/// A cell's summary built a record at a time ([`summarise_cell`],
/// [`super::summarise_trials`]), independent of the records' order.
pub(super) struct CellAccumulator {
    fleet: usize,
    policy: Policy,
    trials: usize,
    complete: usize,
    stopped: usize,
    failed: usize,
    outside: u64,
    inner: u64,
    exit_trials: u64,
    ran: u64,
    optimal: usize,
    softened: usize,
    fallback: usize,
    relaxed: usize,
    min_confidence: Option<f64>,
    min_distance: Option<f64>,
    outside_region: usize,
    true_outside_region: u64,
    /// Trials with a safety distance, and those that came below it.
    safety: (u64, u64),
    /// What the means and medians are made from.
    values: Values,
}

/// The values of a cell's means (settled distance, back-off, gust offset)
/// and medians (the trials' p50 and p99 solve times).
enum Values {
    /// Per trial, all five (NaN for none), indexed by trial so that the
    /// means sum in trial order whatever the records' order.
    PerTrial(Vec<[f64; 5]>),
    /// Records that come in trial order: each mean's running sum and count
    /// (the same sums, in the same order, as [`Values::PerTrial`]'s), and
    /// each median's count of values; the medians themselves are found by
    /// later passes over the records ([`super::ordered`]).
    InOrder {
        sums: [(f64, usize); 3],
        counts: [usize; 2],
    },
}

impl CellAccumulator {
    /// An empty cell sized for `trials` (more grow it).
    pub(super) fn new(fleet: usize, policy: Policy, trials: usize) -> Self {
        Self::with(fleet, policy, Values::PerTrial(vec![[f64::NAN; 5]; trials]))
    }

    /// An empty cell whose records will come in trial order, each trial at
    /// most once: its memory does not depend on the number of trials, and
    /// its medians are given to [`CellAccumulator::finish_with`].
    pub(super) fn in_order(fleet: usize, policy: Policy) -> Self {
        Self::with(
            fleet,
            policy,
            Values::InOrder {
                sums: [(0.0, 0); 3],
                counts: [0; 2],
            },
        )
    }

    fn with(fleet: usize, policy: Policy, values: Values) -> Self {
        Self {
            fleet,
            policy,
            trials: 0,
            complete: 0,
            stopped: 0,
            failed: 0,
            outside: 0,
            inner: 0,
            exit_trials: 0,
            ran: 0,
            optimal: 0,
            softened: 0,
            fallback: 0,
            relaxed: 0,
            min_confidence: None,
            min_distance: None,
            outside_region: 0,
            true_outside_region: 0,
            safety: (0, 0),
            values,
        }
    }

    /// Adds the record of the cell's trial at index `k` (for a cell made
    /// [`CellAccumulator::in_order`], after those of the trials before it).
    pub(super) fn push(&mut self, k: usize, r: &TrialRecord) {
        self.trials += 1;
        match r.outcome {
            TrialOutcome::Complete => self.complete += 1,
            TrialOutcome::Stopped(_) => self.stopped += 1,
            TrialOutcome::Failed(_) => {
                self.failed += 1;
                return;
            }
        }
        self.ran += 1;
        self.outside += r.inner_steps_outside;
        self.inner += r.agent_inner_steps;
        self.exit_trials += u64::from(r.any_exit());
        self.optimal += r.optimal_steps;
        self.softened += r.softened_steps;
        self.fallback += r.fallback_steps;
        self.relaxed += r.relaxed_steps;
        self.outside_region += r.outer_steps_outside_region;
        self.true_outside_region += r.inner_steps_outside_region;
        let low = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self.min_confidence = low(self.min_confidence, r.min_confidence);
        self.min_distance = low(self.min_distance, r.min_distance);
        if let Some(two_r) = r.safety_distance {
            self.safety.0 += 1;
            self.safety.1 += u64::from(r.min_distance.is_some_and(|d| d < two_r));
        }
        let means = [r.settled_distance, r.mean_backoff, r.gust_offset];
        let medians = median_values(r);
        match &mut self.values {
            Values::PerTrial(values) => {
                if k >= values.len() {
                    values.resize(k + 1, [f64::NAN; 5]);
                }
                let v = |x: Option<f64>| x.unwrap_or(f64::NAN);
                values[k] = [
                    v(means[0]),
                    v(means[1]),
                    v(means[2]),
                    v(medians[0]),
                    v(medians[1]),
                ];
            }
            Values::InOrder { sums, counts } => {
                for (sum, x) in sums.iter_mut().zip(means) {
                    if let Some(x) = x.filter(|x| !x.is_nan()) {
                        *sum = (sum.0 + x, sum.1 + 1);
                    }
                }
                for (count, x) in counts.iter_mut().zip(medians) {
                    *count += usize::from(x.is_some());
                }
            }
        }
    }

    /// How many values each median is taken over (those
    /// [`median_values`] gives for the cell's records that ran), for a cell
    /// made [`CellAccumulator::in_order`]; none for one made
    /// [`CellAccumulator::new`], which keeps the values themselves.
    pub(super) fn median_counts(&self) -> Option<[usize; 2]> {
        match &self.values {
            Values::PerTrial(_) => None,
            Values::InOrder { counts, .. } => Some(*counts),
        }
    }

    /// The summary of a cell made [`CellAccumulator::new`].
    ///
    /// # Panics
    /// For a cell made [`CellAccumulator::in_order`], whose medians are
    /// not kept: [`CellAccumulator::finish_with`].
    pub(super) fn finish(self) -> CellSummary {
        let Values::PerTrial(values) = &self.values else {
            panic!("a cell summarised in order needs its medians (finish_with)");
        };
        let column = |j: usize| -> Vec<f64> {
            values
                .iter()
                .map(|v| v[j])
                .filter(|x| !x.is_nan())
                .collect()
        };
        let medians = [quantile(&mut column(3), 0.5), quantile(&mut column(4), 0.5)];
        self.finish_with(medians)
    }

    /// The summary, with the medians of the trials' p50 and p99 solve times
    /// (for a cell made [`CellAccumulator::in_order`]; a cell made
    /// [`CellAccumulator::new`] computes its own, [`CellAccumulator::finish`]).
    pub(super) fn finish_with(self, medians: [Option<f64>; 2]) -> CellSummary {
        let steps = self.optimal + self.softened + self.fallback;
        let share = |n: usize| (steps > 0).then(|| n as f64 / steps as f64);
        let sums: [(f64, usize); 3] = match &self.values {
            Values::PerTrial(values) => [0, 1, 2].map(|j| {
                values
                    .iter()
                    .map(|v| v[j])
                    .filter(|x| !x.is_nan())
                    .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1))
            }),
            Values::InOrder { sums, .. } => *sums,
        };
        let mean = |j: usize| {
            let (s, n) = sums[j];
            (n > 0).then(|| s / n as f64)
        };
        CellSummary {
            fleet: self.fleet,
            policy: self.policy,
            trials: self.trials,
            complete: self.complete,
            stopped: self.stopped,
            failed: self.failed,
            step_exit_rate: Rate::new(self.outside, self.inner),
            trial_exit_rate: Rate::new(self.exit_trials, self.ran),
            optimal_share: share(self.optimal),
            softened_share: share(self.softened),
            fallback_share: share(self.fallback),
            settled_distance: mean(0),
            mean_backoff: mean(1),
            gust_offset: mean(2),
            solve_us_p50: medians[0],
            solve_us_p99: medians[1],
            relaxed_share: share(self.relaxed),
            min_confidence: self.min_confidence,
            min_distance: self.min_distance,
            steps_outside_region: self.outside_region,
            inner_steps_outside_region: self.true_outside_region,
            trials_below_safety_distance: Rate::new(self.safety.1, self.safety.0),
        }
    }
}

/// The values of a record that a cell's two medians are taken over: its
/// p50 and p99 solve times (none for NaN). The record of a trial that
/// could not run adds none ([`CellAccumulator::push`]).
pub(super) fn median_values(r: &TrialRecord) -> [Option<f64>; 2] {
    [r.solve_us_p50, r.solve_us_p99].map(|x| x.filter(|x| !x.is_nan()))
}

/// Summarises one cell from its records (at most one per trial index).
#[must_use]
pub fn summarise_cell(fleet: usize, policy: Policy, records: &[&TrialRecord]) -> CellSummary {
    let mut cell = CellAccumulator::new(fleet, policy, records.len());
    for r in records {
        cell.push(r.trial, r);
    }
    cell.finish()
}

/// Summarises every cell in `records`, sorted by fleet, cell, trial as
/// [`super::campaign_trials`] returns them.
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
