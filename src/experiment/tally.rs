//! The summary of a run, built as the run goes: per agent, counters and
//! the few samples its windows still need, never its rows.
//!
//! Every field of [`Summary`] covers the part of the run simulated, which
//! ends at `end` (the scenario's duration, or the time of the failure that
//! stopped the run). Three fields look at windows that depend on `end`:
//!
//! - the band times ([`AgentSummary::first_within_0_1`] and the others)
//!   look at the 10 ms samples with `t < until`, `until` the gust's start,
//!   or `end` without a gust;
//! - the gust offset averages the rows with `from ≤ t < to`, `to =
//!   min(gust end, end)`, `from = (gust start + to) / 2`;
//! - the recovered distance averages the samples with `t ≥ end − (end −
//!   gust end) / 4`.
//!
//! Each window's start only moves forward as `end` grows, so each round
//! settles or drops what falls behind it: memory is bounded by the
//! windows, not the rows. The results equal the definitions over all rows
//! and samples, bit for bit (`tally_tests.rs`).

use std::collections::{BTreeMap, VecDeque};

use super::report::{AgentSummary, FineSample, RunStop, StepRow, Summary};
use super::scenario::Scenario;
use crate::deployment::AppliedInput;

/// What the inner steps and rounds measure of one agent, accumulated as
/// the run goes (opaque; reported in [`super::AgentSummary`]), handed over
/// at the end by a vehicle run on its own ([`super::VehicleRun::end`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentMetrics {
    /// Largest estimation error, m.
    pub(crate) err_max: f64,
    /// Sum of squared estimation errors, m².
    pub(crate) err_sq: f64,
    /// Inner steps with the true position outside the current cell.
    pub(crate) outside: usize,
    /// Largest distance outside the cell, m.
    pub(crate) violation: f64,
    /// Outer steps with the estimate outside `W`.
    pub(crate) estimate_outside: usize,
    /// Inner steps with the true position outside `W`.
    #[serde(default)]
    pub(crate) outside_region: usize,
    /// Outer steps in a tie group.
    pub(crate) tied: usize,
    /// Outer steps with a saturated steady-state target.
    pub(crate) target_saturated: usize,
}

impl AgentMetrics {
    /// One inner step: estimation error `e`, violations of the cell `v`
    /// and of `W` `w` by the true position (positive outside).
    pub(crate) fn record(&mut self, e: f64, v: f64, w: f64) {
        self.err_max = self.err_max.max(e);
        self.err_sq += e * e;
        if v > 0.0 {
            self.outside += 1;
            self.violation = self.violation.max(v);
        }
        self.outside_region += usize::from(w > 0.0);
    }
}

/// How far a run went (`end` is `duration` for a complete run).
pub(crate) struct Extent {
    pub(crate) inner_steps: usize,
    pub(crate) end: f64,
    pub(crate) stopped: Option<RunStop>,
    pub(crate) rounds_with_ties: usize,
}

/// What the summary needs besides the rows and samples.
pub(crate) struct Totals {
    pub(crate) final_positions: Vec<[f64; 2]>,
    pub(crate) alpha: f64,
    /// The smallest distance between agents and its time.
    pub(crate) min_dist: (f64, f64),
    pub(crate) fast_observer_rms: f64,
    pub(crate) extent: Extent,
    pub(crate) wall_time_s: f64,
}

/// The gust's window, from the scenario.
#[derive(Debug, Clone, Copy)]
struct Gust {
    start: f64,
    end: f64,
}

impl Gust {
    /// Whether a run that ended at `end` had a gust.
    fn within(self, end: f64) -> bool {
        self.start < end && self.end > self.start
    }
    /// The end of the band times' window.
    fn until(self, end: f64) -> f64 {
        if self.within(end) {
            self.start
        } else {
            end
        }
    }
    /// The start of the gust offset's window.
    fn offset_from(self, end: f64) -> f64 {
        0.5 * (self.start + self.end.min(end))
    }
    /// The start of the recovered distance's window.
    fn recovery_from(self, end: f64) -> f64 {
        end - 0.25 * (end - self.end)
    }
}

/// `(first, settled)` of one distance band over a prefix of the samples:
/// the first time within it, and the start of the last stretch within it.
#[derive(Debug, Clone, Copy)]
struct Band {
    limit: f64,
    first: Option<f64>,
    settled: Option<f64>,
}

impl Band {
    fn new(limit: f64) -> Self {
        Self {
            limit,
            first: None,
            settled: None,
        }
    }
    fn push(&mut self, s: &FineSample) {
        if s.distance_to_centre < self.limit {
            self.first.get_or_insert(s.t);
            self.settled.get_or_insert(s.t);
        } else {
            self.settled = None;
        }
    }
}

/// One agent's summary so far.
#[derive(Debug, Clone)]
struct AgentTally {
    last_centre: [f64; 2],
    status_counts: BTreeMap<String, usize>,
    softened: usize,
    shifted: usize,
    clipped: usize,
    /// The bands at 0.1 m and 0.01 m over the settled samples.
    bands: [Band; 2],
    /// Samples not yet settled into `bands`.
    pending: VecDeque<FineSample>,
    /// `(t, Δx, Δy)` of the rows that may still fall in the gust offset's
    /// window.
    gust_rows: VecDeque<(f64, f64, f64)>,
    /// `(t, distance)` of the samples that may still fall in the recovered
    /// distance's window.
    recovery: VecDeque<(f64, f64)>,
}

impl AgentTally {
    fn new() -> Self {
        Self {
            last_centre: [f64::NAN; 2],
            status_counts: BTreeMap::new(),
            softened: 0,
            shifted: 0,
            clipped: 0,
            bands: [Band::new(0.1), Band::new(0.01)],
            pending: VecDeque::new(),
            gust_rows: VecDeque::new(),
            recovery: VecDeque::new(),
        }
    }
}

/// The summary of a run so far: per round [`Tally::round`], the rows
/// ([`Tally::row`]), then the samples ([`Tally::fine`]); end with
/// [`Tally::finish`].
pub(crate) struct Tally {
    gust: Gust,
    t_out: f64,
    agents: Vec<AgentTally>,
    /// Per agent, what the inner steps measured (filled by the loop).
    pub(crate) metrics: Vec<AgentMetrics>,
    status_counts: BTreeMap<String, usize>,
    infeasible: usize,
    /// Rounds begun ([`Tally::round`]).
    rounds: usize,
}

impl Tally {
    pub(crate) fn new(scenario: &Scenario, n_agents: usize) -> Self {
        Self {
            gust: Gust {
                start: scenario.gust.start,
                end: scenario.gust.end,
            },
            t_out: scenario.timing.T_out,
            agents: vec![AgentTally::new(); n_agents],
            metrics: vec![AgentMetrics::default(); n_agents],
            status_counts: BTreeMap::new(),
            infeasible: 0,
            rounds: 0,
        }
    }

    /// Starts the round at `time`, settling or dropping what lies behind
    /// every window's start (the run's end is at least `time`).
    pub(crate) fn round(&mut self, time: f64) {
        self.rounds += 1;
        let gust = self.gust;
        // A sample at least half a period before `time` is before any end
        // the run can still have (the last samples of a round fall at its
        // end, to rounding).
        let settle_before = time - 0.5 * self.t_out;
        let valid = gust.end > gust.start;
        let offset_from = gust.offset_from(time);
        // The recovered distance's start moves by 3/4 of the end's; a
        // period of margin covers rounding.
        let recovery_from = gust.recovery_from(time) - self.t_out;
        for a in &mut self.agents {
            while a.pending.front().is_some_and(|s| s.t < settle_before) {
                let s = a.pending.pop_front().expect("a front sample");
                if !valid || s.t < gust.start {
                    a.bands.iter_mut().for_each(|b| b.push(&s));
                }
            }
            while a.gust_rows.front().is_some_and(|r| r.0 < offset_from) {
                a.gust_rows.pop_front();
            }
            while a.recovery.front().is_some_and(|s| s.0 < recovery_from) {
                a.recovery.pop_front();
            }
        }
    }

    /// One row.
    pub(crate) fn row(&mut self, r: &StepRow) {
        let a = &mut self.agents[r.agent];
        a.last_centre = r.centre;
        *a.status_counts.entry(r.label.clone()).or_insert(0) += 1;
        *self.status_counts.entry(r.label.clone()).or_insert(0) += 1;
        self.infeasible += usize::from(r.status.is_infeasible());
        match r.applied {
            AppliedInput::Softened => a.softened += 1,
            AppliedInput::ShiftedPlan(_) => a.shifted += 1,
            AppliedInput::ClippedUnconstrained => a.clipped += 1,
            _ => {}
        }
        if r.t >= self.gust.start && r.t < self.gust.end {
            a.gust_rows
                .push_back((r.t, r.state[0] - r.centre[0], r.state[2] - r.centre[1]));
        }
    }

    /// One 10 ms sample of `agent`.
    pub(crate) fn fine(&mut self, agent: usize, s: FineSample) {
        let a = &mut self.agents[agent];
        if s.t >= self.gust.end {
            a.recovery.push_back((s.t, s.distance_to_centre));
        }
        a.pending.push_back(s);
    }

    /// The summary of a run that ended at `totals.extent.end`.
    pub(crate) fn finish(self, scenario: &Scenario, totals: Totals) -> Summary {
        let Totals {
            final_positions,
            alpha,
            min_dist,
            fast_observer_rms,
            extent,
            wall_time_s,
        } = totals;
        let (gust, end) = (self.gust, extent.end);
        let inner_steps = extent.inner_steps.max(1) as f64;
        // The rounds (every agent's rows, but those of an agent lost for
        // some).
        let outer_steps = self.rounds;
        let per_agent = self
            .agents
            .into_iter()
            .zip(&self.metrics)
            .zip(final_positions)
            .enumerate()
            .map(|(agent, ((a, m), final_position))| {
                let mut bands = a.bands;
                let until = gust.until(end);
                for s in a.pending.iter().filter(|s| s.t < until) {
                    bands.iter_mut().for_each(|b| b.push(s));
                }
                let gust_offset = gust.within(end).then(|| {
                    let (from, to) = (gust.offset_from(end), gust.end.min(end));
                    let sel: Vec<_> = a
                        .gust_rows
                        .iter()
                        .filter(|r| r.0 >= from && r.0 < to)
                        .collect();
                    let n = sel.len() as f64;
                    let dx = sel.iter().map(|r| r.1).sum::<f64>() / n;
                    let dy = sel.iter().map(|r| r.2).sum::<f64>() / n;
                    (!sel.is_empty()).then_some([dx, dy])
                });
                let gust_offset = gust_offset.flatten();
                let recovered_distance = (gust.within(end) && gust.end < end)
                    .then(|| {
                        let from = gust.recovery_from(end);
                        let sel: Vec<f64> = a
                            .recovery
                            .iter()
                            .filter(|s| s.0 >= from)
                            .map(|s| s.1)
                            .collect();
                        (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
                    })
                    .flatten();
                let final_centre = a.last_centre;
                AgentSummary {
                    agent,
                    final_position,
                    final_centre,
                    final_distance: (final_position[0] - final_centre[0])
                        .hypot(final_position[1] - final_centre[1]),
                    max_estimation_error: m.err_max,
                    rms_estimation_error: (m.err_sq / inner_steps).sqrt(),
                    first_within_0_1: bands[0].first,
                    settled_within_0_1: bands[0].settled,
                    first_within_0_01: bands[1].first,
                    settled_within_0_01: bands[1].settled,
                    gust_offset_norm: gust_offset.map(|o| o[0].hypot(o[1])),
                    gust_offset,
                    recovered_distance,
                    status_counts: a.status_counts,
                    softened_steps: a.softened,
                    shifted_plan_steps: a.shifted,
                    clipped_unconstrained_steps: a.clipped,
                    inner_steps_outside_cell: m.outside,
                    max_cell_violation: m.violation,
                    outer_steps_estimate_outside_region: m.estimate_outside,
                    inner_steps_outside_region: m.outside_region,
                    outer_steps_tied: m.tied,
                    outer_steps_target_saturated: m.target_saturated,
                }
            })
            .collect::<Vec<_>>();
        let c = &scenario.controller;
        Summary {
            scenario: scenario.name.clone(),
            agents: per_agent.len(),
            outer_steps,
            inner_steps: extent.inner_steps,
            seed: scenario.noise.seed,
            noise_enabled: scenario.noise.enabled,
            mu_eps_policy: c.mu_eps,
            target_policy: c.target,
            qp_backend: c.qp_backend,
            centre_lp: c.centre_lp,
            tightening: c.tightening,
            disturbance: c.disturbance,
            input_map: c.input_map,
            alpha,
            status_counts: self.status_counts,
            infeasible_steps: self.infeasible,
            min_inter_agent_distance: min_dist.0,
            min_inter_agent_distance_t: min_dist.1,
            inner_steps_outside_cell: self.metrics.iter().map(|m| m.outside).sum(),
            inner_steps_outside_region: self.metrics.iter().map(|m| m.outside_region).sum(),
            rounds_with_ties: extent.rounds_with_ties,
            fast_observer_theoretical_rms_error: fast_observer_rms,
            per_agent,
            wall_time_s,
            stopped: extent.stopped,
            lost: Vec::new(),
        }
    }
}

#[cfg(test)]
#[path = "tally_tests.rs"]
mod tests;
