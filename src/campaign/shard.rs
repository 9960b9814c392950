//! A campaign run in shards (extension beyond the paper): shard `K` of `N`
//! runs the trials whose index in the campaign's trial list is `K` modulo
//! `N`, in its own folder with a [`ShardManifest`]; [`merge_shards`]
//! checks that the folders are the `N` shards of one campaign and writes
//! their rows into one `trials.csv` in the campaign's trial order
//! (`docs/campaigns.md#shards-a-campaign-on-many-machines`).
//!
//! The trial list is the runner's: fleet, then cell
//! ([`super::PolicyGrid::cells`]), then trial, trial fastest. Interleaving
//! by index gives every shard every cell once a cell has at least `N`
//! trials. A trial's row does not depend on the shard that runs it
//! ([`super::trial_rng`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::merge_copy::{copy_indexed, copy_interleaved, holds_its_trials_in_order, Found};
use super::rows::{for_each_row_at, Slots};
use super::{Campaign, CampaignError};

/// The name of a shard's manifest in its folder.
pub const SHARD_MANIFEST: &str = "shard.json";

/// Shard `index` of `count`: the trials whose index in the campaign's
/// trial list is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `K`, in `0..count`.
    pub index: usize,
    /// `N`, at least 1.
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] naming `--shard` unless
    /// `0 ≤ index < count`.
    pub fn new(index: usize, count: usize) -> Result<Self, CampaignError> {
        if index >= count {
            return Err(CampaignError::Invalid {
                field: "--shard".to_owned(),
                value: format!("{index}/{count}"),
                expected: "K/N with 0 ≤ K < N (shard K of N, counted from 0)".to_owned(),
            });
        }
        Ok(Self { index, count })
    }

    /// The shard written `K/N`.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] naming `--shard` for text that is not
    /// two whole numbers `K/N` with `0 ≤ K < N`.
    pub fn parse(text: &str) -> Result<Self, CampaignError> {
        let parsed = text
            .split_once('/')
            .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((k, n)) => Self::new(k, n),
            None => Err(CampaignError::Invalid {
                field: "--shard".to_owned(),
                value: text.to_owned(),
                expected: "K/N with 0 ≤ K < N (shard K of N, counted from 0)".to_owned(),
            }),
        }
    }

    /// Whether the trial at `index` of the campaign's trial list is this
    /// shard's.
    #[must_use]
    pub fn holds(&self, index: usize) -> bool {
        index % self.count == self.index
    }

    /// How many of `total` trials are this shard's.
    #[must_use]
    pub fn len_of(&self, total: usize) -> usize {
        total / self.count + usize::from(total % self.count > self.index)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a shard's folder records of its run (`shard.json`): which
/// campaign, which shard, how many trials per cell, which crate. Equal in
/// every shard of a campaign but for `shard.index`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardManifest {
    /// The campaign's name.
    pub campaign: String,
    /// The campaign file: its path as given to the shard's run, made
    /// absolute.
    pub campaign_file: PathBuf,
    /// The SHA-256 of the campaign file's bytes, in hexadecimal
    /// ([`campaign_hash`]).
    pub campaign_sha256: String,
    /// The shard.
    pub shard: Shard,
    /// Trials per cell (the campaign's, or `--trials`).
    pub trials: usize,
    /// The version of this crate that ran it.
    pub crate_version: String,
}

/// The SHA-256 of `bytes` (a campaign file), in lower-case hexadecimal.
#[must_use]
pub fn campaign_hash(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl ShardManifest {
    /// The manifest of shard `shard` of `campaign`, read from the file
    /// `file` whose bytes are `bytes`, at `trials` per cell, by this crate.
    #[must_use]
    pub fn new(
        campaign: &Campaign,
        file: &Path,
        bytes: &[u8],
        shard: Shard,
        trials: usize,
    ) -> Self {
        Self {
            campaign: campaign.name.clone(),
            campaign_file: std::path::absolute(file).unwrap_or_else(|_| file.to_owned()),
            campaign_sha256: campaign_hash(bytes),
            shard,
            trials,
            crate_version: env!("CARGO_PKG_VERSION").to_owned(),
        }
    }

    /// The manifest in the folder `dir`.
    ///
    /// # Errors
    /// [`CampaignError::Trials`] naming the file: absent (not a shard's
    /// folder), unreadable or not a manifest.
    pub fn read(dir: &Path) -> Result<Self, CampaignError> {
        let path = dir.join(SHARD_MANIFEST);
        let fail = |message: String| CampaignError::Trials {
            path: path.clone(),
            line: None,
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| {
            fail(if e.kind() == std::io::ErrorKind::NotFound {
                "not there: the folder is not that of a `--shard` run".to_owned()
            } else {
                e.to_string()
            })
        })?;
        serde_json::from_str(&text).map_err(|e| fail(format!("not a shard's manifest: {e}")))
    }

    /// Writes this manifest into `dir` before a shard runs there; a folder
    /// that has one already must have this one (a resumed shard), and a
    /// folder with a `trials.csv` but no manifest (an unsharded run) is
    /// refused.
    ///
    /// # Errors
    /// [`CampaignError::Trials`] naming the manifest or `trials.csv` and
    /// what differs, or a file that cannot be written.
    pub fn prepare(&self, dir: &Path) -> Result<(), CampaignError> {
        let path = dir.join(SHARD_MANIFEST);
        let fail = |path: PathBuf, message: String| CampaignError::Trials {
            path,
            line: None,
            message,
        };
        if path.exists() {
            let found = Self::read(dir)?;
            let differs = [
                (
                    found.campaign_sha256 != self.campaign_sha256,
                    "the campaign file's hash",
                ),
                (found.shard != self.shard, "the shard"),
                (found.trials != self.trials, "the trials per cell"),
                (
                    found.crate_version != self.crate_version,
                    "the crate version",
                ),
            ];
            if let Some((_, what)) = differs.iter().find(|(d, _)| *d) {
                return Err(fail(
                    path,
                    format!(
                        "of shard {} of campaign {:?} (sha256 {}, {} trials per cell, ccmpc {}); \
                         this run differs in {what}: choose another folder",
                        found.shard,
                        found.campaign,
                        short(&found.campaign_sha256),
                        found.trials,
                        found.crate_version
                    ),
                ));
            }
            return Ok(());
        }
        let trials = dir.join("trials.csv");
        if trials.exists() {
            return Err(fail(
                trials,
                "belongs to a run without --shard: choose another folder".to_owned(),
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| fail(dir.to_owned(), e.to_string()))?;
        let text =
            serde_json::to_string_pretty(self).map_err(|e| fail(path.clone(), e.to_string()))?;
        std::fs::write(&path, text + "\n").map_err(|e| fail(path.clone(), e.to_string()))
    }
}

/// The first twelve digits of a hash, for messages.
fn short(hash: &str) -> &str {
    hash.get(..12).unwrap_or(hash)
}

/// The shards to merge, checked: one manifest per folder, the same
/// campaign, shard count, trials per cell and crate version in each, and
/// every shard `0..N` exactly once. In shard order.
///
/// # Errors
/// [`CampaignError::Trials`] naming the folder and the reason: no
/// manifest, another campaign (hash), another shard count, trials per
/// cell or crate version than the first folder's, a shard given twice,
/// a shard missing, or no folder.
pub fn check_shards(dirs: &[PathBuf]) -> Result<Vec<(PathBuf, ShardManifest)>, CampaignError> {
    let Some(first) = dirs.first() else {
        return Err(CampaignError::Trials {
            path: PathBuf::from("."),
            line: None,
            message: "no shard folder to merge".to_owned(),
        });
    };
    let reference = ShardManifest::read(first)?;
    let count = reference.shard.count;
    let mut by_index: Vec<Option<(PathBuf, ShardManifest)>> = vec![None; count];
    for dir in dirs {
        let m = ShardManifest::read(dir)?;
        let fail = |message: String| CampaignError::Trials {
            path: dir.clone(),
            line: None,
            message,
        };
        let compare = [
            (
                m.campaign_sha256 != reference.campaign_sha256,
                format!(
                    "of another campaign ({:?}, sha256 {}) than {} ({:?}, sha256 {})",
                    m.campaign,
                    short(&m.campaign_sha256),
                    first.display(),
                    reference.campaign,
                    short(&reference.campaign_sha256)
                ),
            ),
            (
                m.shard.count != count,
                format!(
                    "shard {} of a run in {} shards, not {count} as {}",
                    m.shard,
                    m.shard.count,
                    first.display()
                ),
            ),
            (
                m.trials != reference.trials,
                format!(
                    "{} trials per cell, not {} as {}",
                    m.trials,
                    reference.trials,
                    first.display()
                ),
            ),
            (
                m.crate_version != reference.crate_version,
                format!(
                    "run by ccmpc {}, not {} as {}",
                    m.crate_version,
                    reference.crate_version,
                    first.display()
                ),
            ),
        ];
        if let Some((_, message)) = compare.into_iter().find(|(d, _)| *d) {
            return Err(fail(message));
        }
        let slot = &mut by_index[m.shard.index];
        if let Some((earlier, _)) = slot {
            return Err(fail(format!(
                "shard {} given twice: also {}",
                m.shard,
                earlier.display()
            )));
        }
        *slot = Some((dir.clone(), m));
    }
    let missing: Vec<String> = (0..count)
        .filter(|&k| by_index[k].is_none())
        .map(|k| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(CampaignError::Trials {
            path: first.clone(),
            line: None,
            message: format!(
                "the shards of this campaign are {count}; missing: {}",
                missing.join(", ")
            ),
        });
    }
    Ok(by_index.into_iter().flatten().collect())
}

/// What [`merge_shards`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MergeRun {
    /// The rows of the merged `trials.csv`: every trial of the campaign.
    pub trials: usize,
    /// The shards merged.
    pub shards: usize,
}

/// Merges the shards `dirs` of `campaign` (`fleets` fleets) into
/// `out/trials.csv`, every trial's row as its shard wrote it, in the
/// campaign's trial order ([`check_shards`] first). Streaming: if every
/// shard's file holds its trials in trial order (as a finished shard's
/// does, [`super::run_campaign`]), one pass checks each and a second
/// interleaves them a row at a time, with memory per shard, not per trial;
/// else one pass reads and checks every row and keeps where it is (16
/// bytes per trial) and a second copies the rows in order. The file is
/// written beside its place and renamed onto it at the end.
///
/// # Errors
/// [`check_shards`]'s, and [`CampaignError::Trials`] naming the file and
/// line: a row that does not parse, a trial of another campaign, a trial
/// of another shard, a trial twice; naming the shard's folder, a shard
/// that lacks trials (with the first it lacks); naming `out/trials.csv`
/// if it exists (a shard's folder among them).
pub fn merge_shards(
    campaign: &Campaign,
    fleets: usize,
    dirs: &[PathBuf],
    out: &Path,
) -> Result<MergeRun, CampaignError> {
    let shards = check_shards(dirs)?;
    let trials = shards[0].1.trials;
    super::check_trial_count(trials, campaign.grid.cell_count(), fleets)?;
    let slots = Slots::new(campaign, fleets, trials);
    let target = out.join("trials.csv");
    let out_fail = |path: &Path, message: String| CampaignError::Trials {
        path: path.to_owned(),
        line: None,
        message,
    };
    if target.exists() {
        return Err(out_fail(
            &target,
            "already exists: merge into a new folder".to_owned(),
        ));
    }
    let staged = out.join(format!("trials.csv.tmp-{}", std::process::id()));
    let files: Vec<PathBuf> = shards.iter().map(|(d, _)| d.join("trials.csv")).collect();
    let in_order = shards
        .iter()
        .zip(&files)
        .all(|((_, m), f)| holds_its_trials_in_order(f, &slots, m.shard.index, m.shard.count));
    let found = if in_order {
        None
    } else {
        Some(index_rows(&shards, &slots)?)
    };
    std::fs::create_dir_all(out).map_err(|e| out_fail(out, e.to_string()))?;
    let written = match &found {
        None => copy_interleaved(&files, slots.len(), &staged),
        Some(found) => copy_indexed(&files, found, &staged),
    };
    if let Err(e) = written {
        let _ = std::fs::remove_file(&staged);
        return Err(e);
    }
    std::fs::rename(&staged, &target).map_err(|e| out_fail(&target, e.to_string()))?;
    Ok(MergeRun {
        trials: slots.len(),
        shards: shards.len(),
    })
}

/// Where each trial's row is, from one pass over every shard's file that
/// checks its rows ([`merge_shards`]'s refusals).
fn index_rows(
    shards: &[(PathBuf, ShardManifest)],
    slots: &Slots,
) -> Result<Vec<Option<Found>>, CampaignError> {
    let out_fail = |path: &Path, message: String| CampaignError::Trials {
        path: path.to_owned(),
        line: None,
        message,
    };
    let mut found: Vec<Option<Found>> = vec![None; slots.len()];
    for (dir, m) in shards {
        let path = dir.join("trials.csv");
        let mut err: Option<CampaignError> = None;
        for_each_row_at(&path, |record, start, end, line| {
            if err.is_some() {
                return;
            }
            let fail = |message: String| {
                Some(CampaignError::Trials {
                    path: path.clone(),
                    line: Some(line),
                    message,
                })
            };
            let Some(i) = slots.of(&record) else {
                err = fail(format!(
                    "a trial of another campaign: fleet {}, policy {}, trial {}",
                    record.fleet, record.policy, record.trial
                ));
                return;
            };
            let what = format!(
                "fleet {}, policy {}, trial {}",
                record.fleet, record.policy, record.trial
            );
            if !m.shard.holds(i) {
                err = fail(format!(
                    "the trial ({what}) is of shard {}/{}, not of this folder's shard {}",
                    i % m.shard.count,
                    m.shard.count,
                    m.shard
                ));
                return;
            }
            if let Some(earlier) = found[i] {
                err = fail(format!(
                    "the trial ({what}) a second time: also line {}",
                    earlier.line
                ));
                return;
            }
            found[i] = Some(Found {
                start,
                len: u32::try_from(end - start).unwrap_or(u32::MAX),
                line: u32::try_from(line).unwrap_or(u32::MAX),
            });
        })?;
        if let Some(e) = err {
            return Err(e);
        }
        let lacking: Vec<usize> = (0..slots.len())
            .filter(|&i| m.shard.holds(i) && found[i].is_none())
            .collect();
        if let Some(&i) = lacking.first() {
            let (f, c, k) = slots.key(i);
            return Err(out_fail(
                dir,
                format!(
                    "shard {} lacks {} of its {} trials (the first: fleet {f}, policy {}, \
                     trial {k}): run it again with --resume",
                    m.shard,
                    lacking.len(),
                    m.shard.len_of(slots.len()),
                    slots.cells[c]
                ),
            ));
        }
    }
    Ok(found)
}
