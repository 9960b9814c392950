//! The trials of a campaign, run in parallel and appended to
//! `trials.csv` as they finish.
//!
//! `trials.csv` has one row per trial ([`TRIALS_HEADER`]), written and
//! flushed as each trial finishes, so that an interrupted campaign keeps
//! every trial it finished; a resumed campaign reads the rows there and
//! runs only the trials that have none. The rows come in the order the
//! trials finished; [`run_campaign`] returns the records in the order
//! `(fleet, cell, trial)`, which does not depend on the thread count
//! (each trial's result depends only on its own generator:
//! [`super::trial_rng`]).

use std::collections::BTreeSet;
use std::fs::OpenOptions;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::trial::{run_trial, TrialOutcome, TrialRecord};
use super::{Campaign, CampaignError, FleetSource, Policy};
use crate::experiment::InfeasiblePolicy;
use crate::ext_offset_free::DisturbancePolicy;
use crate::ext_tightening::Tightening;

/// The header of `trials.csv`.
pub const TRIALS_HEADER: &str = "fleet,tightening,infeasible,disturbance,trial,seed,agents,outcome,reason,outer_steps,agent_inner_steps,inner_steps_outside,optimal_steps,softened_steps,fallback_steps,infeasible_steps,settled_distance,mean_backoff,gust_offset,solve_us_p50,solve_us_p99";

/// One row of `trials.csv`: a [`TrialRecord`] flattened.
#[derive(Debug, Serialize, Deserialize)]
struct Row {
    fleet: usize,
    tightening: Tightening,
    infeasible: InfeasiblePolicy,
    disturbance: DisturbancePolicy,
    trial: usize,
    seed: u64,
    agents: usize,
    outcome: String,
    reason: String,
    outer_steps: usize,
    agent_inner_steps: u64,
    inner_steps_outside: u64,
    optimal_steps: usize,
    softened_steps: usize,
    fallback_steps: usize,
    infeasible_steps: usize,
    settled_distance: Option<f64>,
    mean_backoff: Option<f64>,
    gust_offset: Option<f64>,
    solve_us_p50: Option<f64>,
    solve_us_p99: Option<f64>,
}

impl From<&TrialRecord> for Row {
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
        }
    }
}

impl Row {
    fn record(self) -> Result<TrialRecord, String> {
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
        })
    }
}

/// Reads the records of a `trials.csv`.
///
/// # Errors
/// [`CampaignError::Trials`] naming the file and the line: it cannot be
/// read, its header is not [`TRIALS_HEADER`], or a row does not parse.
pub fn read_trials(path: &Path) -> Result<Vec<TrialRecord>, CampaignError> {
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
    reader
        .deserialize::<Row>()
        .map(|row| {
            let row = row.map_err(|e| fail(e.position().map(|p| p.line()), e.to_string()))?;
            row.record().map_err(|m| fail(None, m))
        })
        .collect()
}

/// How [`run_campaign`] runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// Trials per cell, in place of the campaign's.
    pub trials: Option<usize>,
    /// Keep the rows of an existing `trials.csv` and run only the trials it
    /// lacks (else an existing file is an error).
    pub resume: bool,
}

/// Runs the campaign's trials that `out/trials.csv` does not have yet, in
/// parallel (rayon's pool), appending each finished trial's row to it, and
/// returns every record of the campaign's trials (those read and those
/// run), in the order fleet, cell ([`super::PolicyGrid::cells`]), trial.
/// `progress` is called once before the first trial and after each trial
/// with the number done (those read included) and the total. A trial that fails is a record saying so ([`run_trial`]).
///
/// A resumed file whose last row is unfinished (the campaign was killed
/// while writing it) loses that row, and its trial is run again.
///
/// # Errors
/// [`CampaignError::Trials`] if `out/trials.csv` exists without
/// `options.resume`, cannot be read or written; records already there
/// are kept.
pub fn run_campaign(
    campaign: &Campaign,
    fleets: &[FleetSource],
    out: &Path,
    options: RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<TrialRecord>, CampaignError> {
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
    if exists {
        drop_partial_row(&path).map_err(io_fail)?;
    }
    let earlier = if exists {
        read_trials(&path)?
    } else {
        Vec::new()
    };
    let cells = campaign.grid.cells();
    // A trial's key: (fleet, cell, trial); a row of a cell no longer in the
    // grid stays in the file and is not returned.
    let key = |r: &TrialRecord| {
        cells
            .iter()
            .position(|&p| p == r.policy)
            .map(|c| (r.fleet, c, r.trial))
    };
    let done: BTreeSet<(usize, usize, usize)> = earlier.iter().filter_map(key).collect();
    let trials = options.trials.unwrap_or(campaign.trials);
    let all: Vec<(usize, usize, usize)> = (0..fleets.len())
        .flat_map(|f| (0..cells.len()).flat_map(move |c| (0..trials).map(move |k| (f, c, k))))
        .collect();
    let wanted: BTreeSet<(usize, usize, usize)> = all.iter().copied().collect();
    let pending: Vec<(usize, usize, usize)> =
        all.iter().copied().filter(|k| !done.contains(k)).collect();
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
    let finished = AtomicUsize::new(all.len() - pending.len());
    let total = all.len();
    progress(all.len() - pending.len(), total);
    let new: Vec<Result<TrialRecord, CampaignError>> = pending
        .par_iter()
        .map(|&(f, c, k)| {
            let record = run_trial(campaign.seed, f, &fleets[f], cells[c], k);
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
            Ok(record)
        })
        .collect();
    let mut records = earlier;
    for r in new {
        records.push(r?);
    }
    records.retain(|r| key(r).is_some_and(|k| wanted.contains(&k)));
    records.sort_by_key(|r| key(r));
    records.dedup_by_key(|r| key(r));
    Ok(records)
}

/// Cuts a last row that was not finished (no newline at the end: the
/// campaign was killed while writing it), so that the file parses; that
/// trial is run again.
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
