//! The rows of `trials.csv` ([`TrialRow`], [`TRIALS_HEADER`]) and the
//! campaign's trial list ([`Slots`]): what the runner writes, the merge of
//! shards reads and the Python bindings hand out.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::trial::{TrialOutcome, TrialRecord};
use super::{Campaign, CampaignError, Policy};
use crate::experiment::InfeasiblePolicy;
use crate::ext_input_map::InputMap;
use crate::ext_offset_free::DisturbancePolicy;
use crate::ext_safeguard::Safeguard;
use crate::ext_tightening::Tightening;

/// The header of `trials.csv`.
pub const TRIALS_HEADER: &str = "fleet,tightening,infeasible,disturbance,safeguard,input_map,trial,seed,agents,outcome,reason,outer_steps,agent_inner_steps,inner_steps_outside,optimal_steps,softened_steps,fallback_steps,infeasible_steps,settled_distance,mean_backoff,gust_offset,solve_us_p50,solve_us_p99,relaxed_steps,min_confidence,min_distance,outer_steps_outside_region,safety_distance,inner_steps_outside_region";

/// One row of `trials.csv`: a [`TrialRecord`] flattened, its fields the
/// columns of [`TRIALS_HEADER`] in order (each a field of
/// [`TrialRecord`] or of its [`Policy`]; `outcome` is `complete`,
/// `stopped` or `failed`, and `reason` the stop's or failure's words).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct TrialRow {
    pub fleet: usize,
    pub tightening: Tightening,
    pub infeasible: InfeasiblePolicy,
    pub disturbance: DisturbancePolicy,
    pub safeguard: Safeguard,
    pub input_map: InputMap,
    pub trial: usize,
    pub seed: u64,
    pub agents: usize,
    pub outcome: String,
    pub reason: String,
    pub outer_steps: usize,
    pub agent_inner_steps: u64,
    pub inner_steps_outside: u64,
    pub optimal_steps: usize,
    pub softened_steps: usize,
    pub fallback_steps: usize,
    pub infeasible_steps: usize,
    pub settled_distance: Option<f64>,
    pub mean_backoff: Option<f64>,
    pub gust_offset: Option<f64>,
    pub solve_us_p50: Option<f64>,
    pub solve_us_p99: Option<f64>,
    pub relaxed_steps: usize,
    pub min_confidence: Option<f64>,
    pub min_distance: Option<f64>,
    pub outer_steps_outside_region: usize,
    pub safety_distance: Option<f64>,
    pub inner_steps_outside_region: u64,
}

impl From<&TrialRecord> for TrialRow {
    fn from(r: &TrialRecord) -> Self {
        let (outcome, reason) = match &r.outcome {
            TrialOutcome::Complete => ("complete", String::new()),
            TrialOutcome::Stopped(why) => ("stopped", why.clone()),
            TrialOutcome::Failed(why) => ("failed", why.clone()),
        };
        TrialRow {
            fleet: r.fleet,
            tightening: r.policy.tightening,
            infeasible: r.policy.infeasible,
            disturbance: r.policy.disturbance,
            safeguard: r.policy.safeguard,
            input_map: r.policy.input_map,
            trial: r.trial,
            seed: r.seed,
            agents: r.agents,
            outcome: outcome.to_owned(),
            reason,
            outer_steps: r.outer_steps,
            agent_inner_steps: r.agent_inner_steps,
            inner_steps_outside: r.inner_steps_outside,
            optimal_steps: r.optimal_steps,
            softened_steps: r.softened_steps,
            fallback_steps: r.fallback_steps,
            infeasible_steps: r.infeasible_steps,
            settled_distance: r.settled_distance,
            mean_backoff: r.mean_backoff,
            gust_offset: r.gust_offset,
            solve_us_p50: r.solve_us_p50,
            solve_us_p99: r.solve_us_p99,
            relaxed_steps: r.relaxed_steps,
            min_confidence: r.min_confidence,
            min_distance: r.min_distance,
            outer_steps_outside_region: r.outer_steps_outside_region,
            safety_distance: r.safety_distance,
            inner_steps_outside_region: r.inner_steps_outside_region,
        }
    }
}

impl TrialRow {
    /// The record of this row.
    ///
    /// # Errors
    /// The words of an `outcome` other than `complete`, `stopped` or
    /// `failed`.
    pub fn record(self) -> Result<TrialRecord, String> {
        let outcome = match self.outcome.as_str() {
            "complete" => TrialOutcome::Complete,
            "stopped" => TrialOutcome::Stopped(self.reason),
            "failed" => TrialOutcome::Failed(self.reason),
            other => {
                return Err(format!(
                    "outcome {other:?}: expected complete, stopped or failed"
                ))
            }
        };
        Ok(TrialRecord {
            fleet: self.fleet,
            policy: Policy {
                tightening: self.tightening,
                infeasible: self.infeasible,
                disturbance: self.disturbance,
                safeguard: self.safeguard,
                input_map: self.input_map,
            },
            trial: self.trial,
            seed: self.seed,
            agents: self.agents,
            outcome,
            outer_steps: self.outer_steps,
            agent_inner_steps: self.agent_inner_steps,
            inner_steps_outside: self.inner_steps_outside,
            optimal_steps: self.optimal_steps,
            softened_steps: self.softened_steps,
            fallback_steps: self.fallback_steps,
            infeasible_steps: self.infeasible_steps,
            settled_distance: self.settled_distance,
            mean_backoff: self.mean_backoff,
            gust_offset: self.gust_offset,
            solve_us_p50: self.solve_us_p50,
            solve_us_p99: self.solve_us_p99,
            relaxed_steps: self.relaxed_steps,
            min_confidence: self.min_confidence,
            min_distance: self.min_distance,
            outer_steps_outside_region: self.outer_steps_outside_region,
            safety_distance: self.safety_distance,
            inner_steps_outside_region: self.inner_steps_outside_region,
        })
    }
}

/// Reads the records of a `trials.csv`, in file order.
///
/// # Errors
/// [`CampaignError::Trials`] naming file and line: unreadable, a header
/// other than [`TRIALS_HEADER`], or a row that does not parse.
pub fn read_trials(path: &Path) -> Result<Vec<TrialRecord>, CampaignError> {
    let mut out = Vec::new();
    for_each_row(path, |r| out.push(r))?;
    Ok(out)
}

/// A campaign's trials as slots `(fleet, cell, trial)`, trial fastest:
/// the campaign's trial list.
pub(super) struct Slots {
    pub(super) cells: Vec<Policy>,
    fleets: usize,
    trials: usize,
}

impl Slots {
    pub(super) fn new(campaign: &Campaign, fleets: usize, trials: usize) -> Self {
        Self {
            cells: campaign.grid.cells(),
            fleets,
            trials,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.fleets * self.cells.len() * self.trials
    }

    /// The slot of a record, or none for a record of another campaign.
    pub(super) fn of(&self, r: &TrialRecord) -> Option<usize> {
        let c = self.cells.iter().position(|&p| p == r.policy)?;
        (r.fleet < self.fleets && r.trial < self.trials)
            .then(|| (r.fleet * self.cells.len() + c) * self.trials + r.trial)
    }

    /// `(fleet, cell, trial)` of slot `i`.
    pub(super) fn key(&self, i: usize) -> (usize, usize, usize) {
        let k = i % self.trials;
        let c = (i / self.trials) % self.cells.len();
        (i / (self.trials * self.cells.len()), c, k)
    }
}

/// Calls `f` with each record of a `trials.csv`, one row at a time.
pub(super) fn for_each_row(
    path: &Path,
    mut f: impl FnMut(TrialRecord),
) -> Result<(), CampaignError> {
    for_each_row_at(path, |r, _, _, _| f(r))
}

/// Calls `f(record, start, end, line)` with each record of a `trials.csv`,
/// one row at a time: the row's bytes are `start..end` of the file (its
/// line end included) and it begins on line `line`.
pub(super) fn for_each_row_at(
    path: &Path,
    mut f: impl FnMut(TrialRecord, u64, u64, u64),
) -> Result<(), CampaignError> {
    let fail = |line: Option<u64>, message: String| CampaignError::Trials {
        path: path.to_owned(),
        line,
        message,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| fail(None, e.to_string()))?;
    let header = reader
        .headers()
        .map_err(|e| fail(Some(1), e.to_string()))?
        .iter()
        .collect::<Vec<_>>()
        .join(",");
    if header != TRIALS_HEADER {
        return Err(fail(
            Some(1),
            format!("the header is not that of trials.csv: {header}"),
        ));
    }
    let headers = reader
        .byte_headers()
        .map_err(|e| fail(Some(1), e.to_string()))?
        .clone();
    let mut raw = csv::ByteRecord::new();
    loop {
        let more = reader
            .read_byte_record(&mut raw)
            .map_err(|e| fail(e.position().map(csv::Position::line), e.to_string()))?;
        if !more {
            return Ok(());
        }
        let (start, line) = raw.position().map_or((0, 0), |p| (p.byte(), p.line()));
        let row: TrialRow = raw
            .deserialize(Some(&headers))
            .map_err(|e| fail(Some(line), e.to_string()))?;
        let record = row.record().map_err(|m| fail(Some(line), m))?;
        f(record, start, reader.position().byte(), line);
    }
}
