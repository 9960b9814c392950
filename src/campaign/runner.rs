//! The trials of a campaign, run in parallel and appended to `trials.csv`.
//!
//! One row per trial ([`TRIALS_HEADER`]), flushed as it finishes: an
//! interrupted campaign keeps its finished trials, and a resumed one runs
//! only the rest. Rows are in finishing order; [`campaign_trials`] reads
//! them back in the thread-independent order `(fleet, cell, trial)` and
//! [`summarise_trials`] streams them. Memory: one byte per trial, five
//! numbers per trial when summarised.

use std::fs::OpenOptions;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::shard::Shard;
use super::stats::CellAccumulator;
use super::trial::{run_trial, TrialOutcome, TrialRecord};
use super::{Campaign, CampaignError, CellSummary, FleetSource, Policy};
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

type Row = TrialRow;

impl From<&TrialRecord> for TrialRow {
    fn from(r: &TrialRecord) -> Self {
        let (outcome, reason) = match &r.outcome {
            TrialOutcome::Complete => ("complete", String::new()),
            TrialOutcome::Stopped(why) => ("stopped", why.clone()),
            TrialOutcome::Failed(why) => ("failed", why.clone()),
        };
        Row {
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

/// How [`run_campaign`] runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// Trials per cell, in place of the campaign's.
    pub trials: Option<usize>,
    /// Keep an existing `trials.csv` and run only what it lacks (else an
    /// existing file is an error).
    pub resume: bool,
    /// Run only this shard's trials ([`Shard::holds`]); all of them
    /// without one.
    pub shard: Option<Shard>,
}

/// What [`run_campaign`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CampaignRun {
    /// The campaign's trials: fleets × cells × trials per cell (of a
    /// shard: those it holds).
    pub total: usize,
    /// Of those, the trials `trials.csv` already had.
    pub kept: usize,
    /// The trials run now (`total − kept`).
    pub ran: usize,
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

/// Calls `f(slot, record)` on the first row of each slot in `path`;
/// returns which slots had a row.
fn stream_slots(
    path: &Path,
    slots: &Slots,
    mut f: impl FnMut(usize, TrialRecord),
) -> Result<Vec<bool>, CampaignError> {
    let mut seen = vec![false; slots.len()];
    for_each_row(path, |r| {
        if let Some(i) = slots.of(&r) {
            if !std::mem::replace(&mut seen[i], true) {
                f(i, r);
            }
        }
    })?;
    Ok(seen)
}

/// Calls `f` with each record of a `trials.csv`, one row at a time.
fn for_each_row(path: &Path, mut f: impl FnMut(TrialRecord)) -> Result<(), CampaignError> {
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
        let row: Row = raw
            .deserialize(Some(&headers))
            .map_err(|e| fail(Some(line), e.to_string()))?;
        let record = row.record().map_err(|m| fail(Some(line), m))?;
        f(record, start, reader.position().byte(), line);
    }
}

/// Reads the campaign's records from `path` in the order fleet, cell
/// ([`super::PolicyGrid::cells`]), trial, the first row of each trial;
/// `trials` is the trials per cell; rows of other campaigns are left out.
///
/// # Errors
/// As [`read_trials`].
pub fn campaign_trials(
    path: &Path,
    campaign: &Campaign,
    fleets: usize,
    trials: usize,
) -> Result<Vec<TrialRecord>, CampaignError> {
    let slots = Slots::new(campaign, fleets, trials);
    let mut found: Vec<(usize, TrialRecord)> = Vec::new();
    stream_slots(path, &slots, |i, r| found.push((i, r)))?;
    found.sort_by_key(|(i, _)| *i);
    Ok(found.into_iter().map(|(_, r)| r).collect())
}

/// Summarises every cell of the campaign from `path` ([`super::summarise`],
/// order fleet, cell), streamed; cells without a row are left out.
///
/// # Errors
/// As [`read_trials`].
pub fn summarise_trials(
    path: &Path,
    campaign: &Campaign,
    fleets: usize,
    trials: usize,
) -> Result<Vec<CellSummary>, CampaignError> {
    let slots = Slots::new(campaign, fleets, trials);
    let mut cells = Cells::new(&slots, fleets, trials);
    stream_slots(path, &slots, |i, r| cells.push(&slots, i, &r))?;
    Ok(cells.finish())
}

/// Summarises the campaign from its records in any order, as
/// [`summarise_trials`] does from a file: the first record of each trial
/// counts and a repeat is left out (a trial run twice gives the same
/// record, timing aside).
///
/// # Errors
/// [`CampaignError::Invalid`] naming `records[i]` for the first record of
/// another campaign (a fleet, cell or trial it does not have), and for a
/// trial count beyond [`super::check_trial_count`]'s limits.
pub fn summarise_records(
    campaign: &Campaign,
    fleets: usize,
    trials: usize,
    records: impl IntoIterator<Item = TrialRecord>,
) -> Result<Vec<CellSummary>, CampaignError> {
    super::check_trial_count(trials, campaign.grid.cell_count(), fleets)?;
    let slots = Slots::new(campaign, fleets, trials);
    let mut cells = Cells::new(&slots, fleets, trials);
    let mut seen = vec![false; slots.len()];
    for (n, r) in records.into_iter().enumerate() {
        let Some(i) = slots.of(&r) else {
            return Err(CampaignError::Invalid {
                field: format!("records[{n}]"),
                value: format!(
                    "fleet {}, policy {}, trial {}",
                    r.fleet, r.policy, r.trial
                ),
                expected: format!(
                    "a trial of this campaign ({fleets} fleets, its {} cells, {trials} trials per cell)",
                    slots.cells.len()
                ),
            });
        };
        if !std::mem::replace(&mut seen[i], true) {
            cells.push(&slots, i, &r);
        }
    }
    Ok(cells.finish())
}

/// The cells' accumulators, made as their first record comes.
struct Cells {
    cells: Vec<Option<CellAccumulator>>,
    trials: usize,
}

impl Cells {
    fn new(slots: &Slots, fleets: usize, trials: usize) -> Self {
        Self {
            cells: (0..fleets * slots.cells.len()).map(|_| None).collect(),
            trials,
        }
    }

    /// The record `r` of slot `i`.
    fn push(&mut self, slots: &Slots, i: usize, r: &TrialRecord) {
        let (f, c, k) = slots.key(i);
        let trials = self.trials;
        self.cells[f * slots.cells.len() + c]
            .get_or_insert_with(|| CellAccumulator::new(f, slots.cells[c], trials))
            .push(k, r);
    }

    /// The summaries, order fleet, cell; cells without a record left out.
    fn finish(self) -> Vec<CellSummary> {
        self.cells
            .into_iter()
            .flatten()
            .map(CellAccumulator::finish)
            .collect()
    }
}

/// Runs, in parallel, the trials `out/trials.csv` lacks, appending each row
/// (read back with [`campaign_trials`], [`summarise_trials`]). `progress`
/// gets `(done, total)` before the first trial and after each. A failed
/// trial is a record ([`run_trial`]). An unfinished last row of a resumed
/// file is dropped and its trial run again.
///
/// # Errors
/// [`CampaignError::Trials`] if `out/trials.csv` exists without
/// `options.resume` or cannot be read or written; existing rows are kept.
/// [`CampaignError::Invalid`] for a trial count beyond the limits of
/// [`super::check_trial_count`].
pub fn run_campaign(
    campaign: &Campaign,
    fleets: &[FleetSource],
    out: &Path,
    options: RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CampaignRun, CampaignError> {
    let path = out.join("trials.csv");
    let io_fail = |e: io::Error| CampaignError::Trials {
        path: path.clone(),
        line: None,
        message: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(io_fail)?;
    let exists = path.exists();
    if exists && !options.resume {
        return Err(CampaignError::Trials {
            path: path.clone(),
            line: None,
            message: "already exists: resume it (--resume) or choose another folder".to_owned(),
        });
    }
    let trials = options.trials.unwrap_or(campaign.trials);
    super::check_trial_count(trials, campaign.grid.cell_count(), fleets.len())?;
    let slots = Slots::new(campaign, fleets.len(), trials);
    let done = if exists {
        drop_partial_row(&path).map_err(io_fail)?;
        stream_slots(&path, &slots, |_, _| {})?
    } else {
        vec![false; slots.len()]
    };
    let held = |i: usize| options.shard.is_none_or(|s| s.holds(i));
    let kept = (0..slots.len()).filter(|&i| done[i] && held(i)).count();
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(io_fail)?;
    let mut writer = BufWriter::new(file);
    if !exists {
        writeln!(writer, "{TRIALS_HEADER}").map_err(io_fail)?;
        writer.flush().map_err(io_fail)?;
    }
    let writer = Mutex::new(
        csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(writer),
    );
    let total = options.shard.map_or(slots.len(), |s| s.len_of(slots.len()));
    let finished = AtomicUsize::new(kept);
    progress(kept, total);
    (0..slots.len())
        .into_par_iter()
        .filter(|&i| held(i) && !done[i])
        .try_for_each(|i| {
            let (f, c, k) = slots.key(i);
            let record = run_trial(campaign.seed, f, &fleets[f], slots.cells[c], k);
            {
                let mut w = writer.lock().unwrap_or_else(|e| e.into_inner());
                w.serialize(Row::from(&record))
                    .and_then(|()| w.flush().map_err(csv::Error::from))
                    .map_err(|e| CampaignError::Trials {
                        path: path.clone(),
                        line: None,
                        message: e.to_string(),
                    })?;
            }
            progress(finished.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok(())
        })?;
    Ok(CampaignRun {
        total,
        kept,
        ran: total - kept,
    })
}

/// Cuts an unfinished last row (no final newline) so that the file parses.
fn drop_partial_row(path: &Path) -> io::Result<()> {
    let bytes = std::fs::read(path)?;
    if bytes.is_empty() || bytes.ends_with(b"\n") {
        return Ok(());
    }
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    OpenOptions::new()
        .write(true)
        .open(path)?
        .set_len(keep as u64)
}
