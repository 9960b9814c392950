//! The trials of a campaign, run in parallel and appended to `trials.csv`.
//!
//! One row per trial ([`TRIALS_HEADER`]), flushed as it finishes: an
//! interrupted campaign keeps its finished trials, and a resumed one runs
//! only the rest. Rows are in finishing order (a finished shard's are put
//! in trial order); [`campaign_trials`] reads
//! them back in the thread-independent order `(fleet, cell, trial)` and
//! [`summarise_trials`] streams them. Memory: one byte per trial, five
//! numbers per trial when summarised (none per trial for a file in trial
//! order, a merged campaign's).

use std::fs::OpenOptions;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::merge_copy::put_in_trial_order;
use super::ordered::summarise_in_order;
use super::rows::{for_each_row, Slots, TrialRow, TRIALS_HEADER};
use super::shard::Shard;
use super::stats::CellAccumulator;
use super::trial::{run_trial, TrialRecord};
use super::{Campaign, CampaignError, CellSummary, FleetSource};
use rayon::prelude::*;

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

/// Reads the campaign's records from `path` in the order fleet, cell
/// ([`super::PolicyGrid::cells`]), trial, the first row of each trial;
/// `trials` is the trials per cell; rows of other campaigns are left out.
///
/// # Errors
/// As [`super::read_trials`].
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
/// order fleet, cell), streamed; cells without a row are left out; the
/// first row of a trial counts and rows of other campaigns are left out.
///
/// A file in the campaign's trial order, each trial once (a merged
/// campaign's, [`super::merge_shards`]), is summarised with memory that
/// does not depend on the number of trials, reading it `1 + 64 / 8`
/// times (its medians by a radix selection); any other file (a single
/// run's, in the order its trials finished) with five numbers kept per
/// trial, as [`summarise_records`] does. Both give the same summary to the
/// bit.
///
/// # Errors
/// As [`super::read_trials`].
pub fn summarise_trials(
    path: &Path,
    campaign: &Campaign,
    fleets: usize,
    trials: usize,
) -> Result<Vec<CellSummary>, CampaignError> {
    let slots = Slots::new(campaign, fleets, trials);
    if let Some(cells) = summarise_in_order(path, &slots, fleets)? {
        return Ok(cells);
    }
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
/// (read back with [`campaign_trials`], [`summarise_trials`]). A shard's
/// run ([`RunOptions::shard`]) that finishes then rewrites its file with
/// the same rows in trial order (unless a row is not one of the shard's
/// trials, or one is there twice: then as it is, for the merge to name),
/// so that [`super::merge_shards`] streams it. `progress`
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
                w.serialize(TrialRow::from(&record))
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
    drop(writer);
    if let Some(shard) = options.shard {
        put_in_trial_order(&path, &slots, |i| shard.holds(i))?;
    }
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
