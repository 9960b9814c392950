//! A trial as a value (extension beyond the paper): everything a worker
//! needs to run one trial of a campaign, on any machine, without the
//! campaign file or its scenario files ([`TrialSpec`]); the Python
//! bindings hand these to a cluster.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::rows::Slots;
use super::{run_trial, Campaign, CampaignError, FleetSource, Policy, TrialRecord};

/// One trial of a campaign: the campaign seed, the fleet (its index and
/// its source, scenario included), the policy cell and the trial's index
/// in the cell. [`TrialSpec::run`] is [`run_trial`] on these, so a spec
/// run anywhere gives the record the campaign runner gives that trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSpec {
    /// The campaign seed ([`Campaign::seed`]).
    pub campaign_seed: u64,
    /// The fleet's index in the campaign.
    pub fleet: usize,
    /// The fleet itself, shared by the specs of one fleet.
    pub source: Arc<FleetSource>,
    /// The policy cell.
    pub policy: Policy,
    /// The trial's index in its cell.
    pub trial: usize,
}

impl TrialSpec {
    /// Runs the trial ([`run_trial`]): a failure is the record's.
    #[must_use]
    pub fn run(&self) -> TrialRecord {
        run_trial(
            self.campaign_seed,
            self.fleet,
            &self.source,
            self.policy,
            self.trial,
        )
    }

    /// The spec as JSON text (to pickle it, or to send it anywhere).
    ///
    /// # Panics
    /// Never: every spec has a JSON form (its numbers are finite, as the
    /// campaign's validation and the scenario's require).
    #[must_use]
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a trial spec has a JSON form")
    }

    /// The spec of [`TrialSpec::to_json`]'s text.
    ///
    /// # Errors
    /// [`CampaignError::Parse`] for text that is not a spec's JSON, and the
    /// scenario's refusal for a scenario in it that does not validate.
    pub fn from_json(text: &str) -> Result<Self, CampaignError> {
        let spec: Self = serde_json::from_str(text)
            .map_err(|e| CampaignError::Parse(format!("a trial spec: {e}")))?;
        let scenario = match spec.source.as_ref() {
            FleetSource::Scenario(s) => s,
            FleetSource::Random { base, .. } => base,
        };
        scenario
            .validate()
            .map_err(|e| CampaignError::Parse(format!("a trial spec's scenario: {e}")))?;
        Ok(spec)
    }
}

impl Campaign {
    /// Every trial of the campaign on `fleets` (its
    /// [`Campaign::fleet_sources`]) at `trials` per cell, in the campaign's
    /// trial order: fleet, cell ([`super::PolicyGrid::cells`]), trial.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] for a trial count beyond
    /// [`super::check_trial_count`]'s limits.
    pub fn trial_specs(
        &self,
        fleets: &[FleetSource],
        trials: usize,
    ) -> Result<Vec<TrialSpec>, CampaignError> {
        super::check_trial_count(trials, self.grid.cell_count(), fleets.len())?;
        let slots = Slots::new(self, fleets.len(), trials);
        let shared: Vec<Arc<FleetSource>> = fleets.iter().cloned().map(Arc::new).collect();
        Ok((0..slots.len())
            .map(|i| {
                let (f, c, k) = slots.key(i);
                TrialSpec {
                    campaign_seed: self.seed,
                    fleet: f,
                    source: shared[f].clone(),
                    policy: slots.cells[c],
                    trial: k,
                }
            })
            .collect())
    }
}
