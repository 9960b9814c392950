//! Monte Carlo campaigns (extension beyond the paper): seeded runs of the
//! closed loop over fleets and a grid of policies (`docs/campaigns.md`).
//!
//! - the campaign file: [`Campaign`] (TOML), [`RandomFleet`];
//! - [`trial_rng`]: each trial's generator from `(campaign seed, fleet,
//!   trial index)` alone (not the thread count, not the other trials);
//! - [`run_trial`], [`TrialRecord`]: a failed or panicked trial is a record
//!   with its reason;
//! - [`run_campaign`]: trials in parallel, appended to `trials.csv`; a
//!   resumed campaign runs only what the file lacks; [`campaign_trials`],
//!   [`summarise_trials`] read it back;
//! - [`Shard`], [`merge_shards`]: a campaign run in shards on many
//!   machines and merged into the single run's `trials.csv`;
//! - [`summarise`], [`Rate`]: exit rates with exact Clopper–Pearson
//!   intervals; [`CampaignReport`]: `summary.json`, `summary.md`.
//!
//! Trial `k` of every policy cell of a fleet draws the same fleet and noise
//! (common random numbers). The command line: `examples/campaign.rs`.

mod fleet;
mod merge_copy;
mod ordered;
mod report;
mod rows;
mod runner;
mod shard;
mod spec;
mod stats;
mod trial;

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use fleet::{RandomFleet, Starts, CLUSTER_SPREAD, MAX_SIDES, PLACEMENT_ATTEMPTS};
pub use report::{CampaignReport, CellReport};
pub use rows::{read_trials, TrialRow, TRIALS_HEADER};
pub use runner::{
    campaign_trials, run_campaign, summarise_records, summarise_trials, CampaignRun, RunOptions,
};
pub use shard::{
    campaign_hash, check_shards, merge_shards, MergeRun, Shard, ShardManifest, SHARD_MANIFEST,
};
pub use spec::TrialSpec;
pub use stats::{summarise, summarise_cell, CellSummary, Rate, CONFIDENCE};
pub use trial::{run_trial, TrialOutcome, TrialRecord};

use crate::experiment::{load_scenario, InfeasiblePolicy, QpBackendChoice, Scenario};
use crate::ext_input_map::InputMap;
use crate::ext_offset_free::DisturbancePolicy;
use crate::ext_safeguard::Safeguard;
use crate::ext_tightening::Tightening;
use crate::linalg::Num;
use crate::CentreRoute;

/// A campaign that cannot be read or run.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CampaignError {
    /// The TOML text does not parse into a campaign.
    #[error("cannot read the campaign: {0}")]
    Parse(String),
    /// A field has a value the campaign cannot use.
    #[error("{field} = {value}: expected {expected}")]
    Invalid {
        /// The field, as a TOML path.
        field: String,
        /// The value found.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A random fleet could not be drawn (recorded as the trial's failure).
    #[error("cannot place the random fleet: {0}")]
    Placement(String),
    /// `trials.csv` cannot be read, written or resumed.
    #[error("{}{}: {message}", path.display(), line.map_or(String::new(), |l| format!(", line {l}")))]
    Trials {
        /// The file.
        path: PathBuf,
        /// The line, where one is at fault.
        line: Option<u64>,
        /// What is wrong.
        message: String,
    },
}

/// One fleet of a campaign file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum FleetSpec {
    /// A scenario file, relative to the campaign file, run with the trial's
    /// noise seed.
    Scenario(PathBuf),
    /// A random fleet drawn per trial, with the §4.4 settings otherwise.
    Random(RandomFleet),
}

/// A fleet ready to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FleetSource {
    /// A scenario, its noise seed replaced per trial.
    Scenario(Box<Scenario>),
    /// A random fleet on `base`'s settings.
    Random {
        /// The settings (§4.4's).
        base: Box<Scenario>,
        /// The fleet's law.
        fleet: RandomFleet,
    },
}

impl FleetSource {
    /// A short name for reports: the scenario's name, or
    /// `random-<sides>gon-<min>-<max>-<starts>`.
    #[must_use]
    pub fn name(&self) -> String {
        match self {
            FleetSource::Scenario(s) => s.name.clone(),
            FleetSource::Random { fleet, .. } => format!(
                "random-{}gon-{}-{}-{}",
                fleet.sides,
                fleet.agents[0],
                fleet.agents[1],
                match fleet.starts {
                    Starts::Uniform => "uniform",
                    Starts::Clustered => "clustered",
                }
            ),
        }
    }
}

/// The most trials per cell of a campaign file (`trials`).
///
/// It protects the memory and the calendar: the runner lists every trial
/// before it starts, and 10⁶ trials per cell already bound a rate below
/// `4 · 10⁻⁶` (Clopper–Pearson, none seen) in about a day per cell on two
/// cores; a sharded run goes beyond.
pub const MAX_TRIALS: usize = 1_000_000;

/// The most trials of a whole campaign (cells × fleets × `trials`); the
/// runner keeps a byte per trial, so this bounds that list at 100 MB.
pub const MAX_CAMPAIGN_TRIALS: usize = 100_000_000;

/// Refuses `trials` per cell beyond [`MAX_TRIALS`], or a campaign of `cells`
/// cells and `fleets` fleets beyond [`MAX_CAMPAIGN_TRIALS`], before anything
/// is allocated for them.
///
/// # Errors
/// [`CampaignError::Invalid`] naming `trials`.
pub fn check_trial_count(trials: usize, cells: usize, fleets: usize) -> Result<(), CampaignError> {
    let invalid = |expected: String| CampaignError::Invalid {
        field: "trials".to_owned(),
        value: trials.to_string(),
        expected,
    };
    if trials == 0 || trials > MAX_TRIALS {
        return Err(invalid(format!(
            "at least 1 and at most {MAX_TRIALS} trials per cell"
        )));
    }
    let total = trials.saturating_mul(cells).saturating_mul(fleets);
    if total > MAX_CAMPAIGN_TRIALS {
        return Err(invalid(format!(
            "at most {MAX_CAMPAIGN_TRIALS} trials in all ({cells} cells × {fleets} fleets × trials)"
        )));
    }
    Ok(())
}

/// The grid of policies: every combination is a cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyGrid {
    /// The tightenings ([`Tightening`]).
    pub tightening: Vec<Tightening>,
    /// The infeasibility policies ([`InfeasiblePolicy`]).
    pub infeasible: Vec<InfeasiblePolicy>,
    /// The disturbance policies ([`DisturbancePolicy`]).
    pub disturbance: Vec<DisturbancePolicy>,
    /// The safeguards ([`Safeguard`]; `["none"]` when absent) (extension beyond
    /// the paper).
    pub safeguard: Vec<Safeguard>,
    /// The input maps ([`InputMap`]; `["linear"]` when absent) (extension
    /// beyond the paper).
    pub input_map: Vec<InputMap>,
}

impl Default for PolicyGrid {
    /// The paper's policies only: one cell.
    fn default() -> Self {
        Self {
            tightening: vec![Tightening::Paper],
            infeasible: vec![InfeasiblePolicy::ShiftPreviousPlan],
            disturbance: vec![DisturbancePolicy::default()],
            safeguard: vec![Safeguard::None],
            input_map: vec![InputMap::Linear],
        }
    }
}

/// One cell of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Policy {
    /// The tightening.
    pub tightening: Tightening,
    /// The infeasibility policy.
    pub infeasible: InfeasiblePolicy,
    /// The disturbance policy.
    pub disturbance: DisturbancePolicy,
    /// The safeguard (`none` in records written without one).
    #[serde(default)]
    pub safeguard: Safeguard,
    /// The input map (`linear` in records written without one).
    #[serde(default)]
    pub input_map: InputMap,
}

impl PolicyGrid {
    /// The number of cells, the product of the axes' lengths (saturating),
    /// without listing them.
    #[must_use]
    pub fn cell_count(&self) -> usize {
        [
            self.tightening.len(),
            self.infeasible.len(),
            self.disturbance.len(),
            self.safeguard.len(),
            self.input_map.len(),
        ]
        .into_iter()
        .fold(1, usize::saturating_mul)
    }

    /// The cells, tightening slowest, input map fastest.
    #[must_use]
    pub fn cells(&self) -> Vec<Policy> {
        let mut out = Vec::new();
        for &tightening in &self.tightening {
            for &infeasible in &self.infeasible {
                for &disturbance in &self.disturbance {
                    for &safeguard in &self.safeguard {
                        for &input_map in &self.input_map {
                            out.push(Policy {
                                tightening,
                                infeasible,
                                disturbance,
                                safeguard,
                                input_map,
                            });
                        }
                    }
                }
            }
        }
        out
    }
}

impl Policy {
    /// `scenario` with this cell's policies.
    #[must_use]
    pub fn apply(&self, mut scenario: Scenario) -> Scenario {
        scenario.controller.tightening = self.tightening;
        scenario.controller.infeasible = self.infeasible;
        scenario.controller.disturbance = self.disturbance;
        scenario.controller.safeguard = self.safeguard;
        scenario.controller.input_map = self.input_map;
        scenario
    }
}

/// A campaign: fleets × a grid of policies × seeded trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Campaign {
    /// A name for reports.
    pub name: String,
    /// The campaign seed: every trial's generator derives from it
    /// ([`trial_rng`]).
    pub seed: u64,
    /// Trials per cell (fleet × policy).
    pub trials: usize,
    /// Overrides every fleet's `timing.duration`, s.
    #[serde(default)]
    pub duration: Option<f64>,
    /// Overrides every fleet's `controller.qp_backend` (both give the same
    /// trajectories to `1e-6` m; `"active_set"` is faster).
    #[serde(default)]
    pub qp_backend: Option<QpBackendChoice>,
    /// Overrides every fleet's `controller.centre_lp`
    /// ([`crate::CentreRoute`]).
    #[serde(default)]
    pub centre_lp: Option<CentreRoute>,
    /// The fleets.
    pub fleets: Vec<FleetSpec>,
    /// The grid of policies.
    #[serde(default)]
    pub grid: PolicyGrid,
}

impl Campaign {
    /// Reads and checks a campaign from TOML text.
    ///
    /// # Errors
    /// [`CampaignError::Parse`] (with line and column),
    /// [`CampaignError::Invalid`] for values [`Campaign::validate`] refuses.
    pub fn from_toml(text: &str) -> Result<Self, CampaignError> {
        let c: Campaign = toml::from_str(text)
            .map_err(|e| CampaignError::Parse(e.to_string().trim().to_owned()))?;
        c.validate()?;
        Ok(c)
    }

    /// Checks the campaign.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] naming the field: no trials, no fleets, an
    /// empty grid axis, a random fleet's parameters
    /// ([`RandomFleet::validate`]), a non-positive duration (scenario files
    /// are checked by [`Campaign::fleet_sources`]).
    pub fn validate(&self) -> Result<(), CampaignError> {
        let invalid = |field: &str, value: String, expected: &str| CampaignError::Invalid {
            field: field.to_owned(),
            value,
            expected: expected.to_owned(),
        };
        if self.fleets.is_empty() {
            return Err(invalid("fleets", "[]".to_owned(), "at least one fleet"));
        }
        let g = &self.grid;
        for (name, len) in [
            ("grid.tightening", g.tightening.len()),
            ("grid.infeasible", g.infeasible.len()),
            ("grid.safeguard", g.safeguard.len()),
            ("grid.input_map", g.input_map.len()),
            ("grid.disturbance", g.disturbance.len()),
        ] {
            if len == 0 {
                return Err(invalid(name, "[]".to_owned(), "at least one policy"));
            }
        }
        check_trial_count(self.trials, g.cell_count(), self.fleets.len())?;
        for (i, f) in self.fleets.iter().enumerate() {
            if let FleetSpec::Random(r) = f {
                r.validate(&format!("fleets[{i}].random"))?;
            }
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(
                    "duration",
                    Num(d).to_string(),
                    "a positive finite time in s",
                ));
            }
        }
        Ok(())
    }

    /// Returns the fleets ready to run: scenario files read relative to
    /// `dir`, the overrides applied, each validated.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] naming the fleet: a scenario file
    /// unreadable or invalid, or a duration it refuses.
    pub fn fleet_sources(&self, dir: &Path) -> Result<Vec<FleetSource>, CampaignError> {
        self.fleets
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let fail =
                    |value: String, e: &(dyn std::error::Error + 'static)| CampaignError::Invalid {
                        field: format!("fleets[{i}]"),
                        value,
                        expected: format!(
                            "a scenario that can be run ({})",
                            crate::experiment::error_chain(e)
                        ),
                    };
                let (mut base, fleet) = match f {
                    FleetSpec::Scenario(path) => {
                        let full = dir.join(path);
                        let s = load_scenario(&full)
                            .map_err(|e| fail(path.display().to_string(), &e))?;
                        (s, None)
                    }
                    FleetSpec::Random(r) => (Scenario::default(), Some(r.clone())),
                };
                if let Some(d) = self.duration {
                    base.timing.duration = d;
                }
                if let Some(b) = self.qp_backend {
                    base.controller.qp_backend = b;
                }
                if let Some(c) = self.centre_lp {
                    base.controller.centre_lp = c;
                }
                base.validate().map_err(|e| fail(base.name.clone(), &e))?;
                Ok(match fleet {
                    None => FleetSource::Scenario(Box::new(base)),
                    Some(fleet) => FleetSource::Random {
                        base: Box::new(base),
                        fleet,
                    },
                })
            })
            .collect()
    }
}

/// Returns the generator of trial `k` of `fleet` under `seed`: ChaCha8
/// keyed by `seed`, `fleet`, `k` (little-endian, then zeros), independent
/// of order and thread.
///
/// # Example
/// ```
/// use ccmpc::campaign::trial_rng;
/// use rand::RngCore;
/// let a = trial_rng(7, 0, 3).next_u64();
/// assert_eq!(a, trial_rng(7, 0, 3).next_u64());
/// assert_ne!(a, trial_rng(7, 0, 4).next_u64());
/// assert_ne!(a, trial_rng(7, 1, 3).next_u64());
/// assert_ne!(a, trial_rng(8, 0, 3).next_u64());
/// ```
#[must_use]
pub fn trial_rng(seed: u64, fleet: usize, k: usize) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(fleet as u64).to_le_bytes());
    key[16..24].copy_from_slice(&(k as u64).to_le_bytes());
    ChaCha8Rng::from_seed(key)
}

#[cfg(test)]
mod merge_copy_tests;
#[cfg(test)]
mod ordered_tests;
#[cfg(test)]
mod stats_tests;
#[cfg(test)]
mod tests;
