//! A campaign's reports, `summary.json` and `summary.md`: one entry per cell.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::ext_input_map::InputMap;
use crate::ext_safeguard::Safeguard;

use super::{Campaign, CampaignError, CellSummary, FleetSource, Policy, Rate, CONFIDENCE};

/// One cell of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellReport {
    /// The fleet's name ([`FleetSource::name`]).
    pub fleet_name: String,
    /// What the cell measured.
    #[serde(flatten)]
    pub summary: CellSummary,
}

/// The contents of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignReport {
    /// The campaign's name.
    pub campaign: String,
    /// The campaign seed.
    pub seed: u64,
    /// The confidence of every interval ([`CONFIDENCE`]).
    pub confidence: f64,
    /// The cells, in the order fleet, cell ([`super::PolicyGrid::cells`]).
    pub cells: Vec<CellReport>,
}

impl CampaignReport {
    /// Builds the report of `summaries` ([`super::summarise`]) for `fleets`.
    ///
    /// # Errors
    /// [`CampaignError::Invalid`] if a summary names a fleet not in `fleets`.
    pub fn new(
        campaign: &Campaign,
        fleets: &[FleetSource],
        summaries: Vec<CellSummary>,
    ) -> Result<Self, CampaignError> {
        let cells = summaries
            .into_iter()
            .map(|summary| {
                let fleet_name = fleets
                    .get(summary.fleet)
                    .ok_or_else(|| CampaignError::Invalid {
                        field: "fleet".to_owned(),
                        value: summary.fleet.to_string(),
                        expected: format!("a fleet index below {}", fleets.len()),
                    })?
                    .name();
                Ok(CellReport {
                    fleet_name,
                    summary,
                })
            })
            .collect::<Result<_, CampaignError>>()?;
        Ok(Self {
            campaign: campaign.name.clone(),
            seed: campaign.seed,
            confidence: CONFIDENCE,
            cells,
        })
    }

    /// Renders `summary.md`: a table of rates and one of step outcomes and
    /// conservatism, a row per cell.
    #[must_use]
    pub fn markdown(&self) -> String {
        let pct = |x: Option<f64>| x.map_or("–".to_owned(), |x| format!("{:.2} %", 100.0 * x));
        let num =
            |x: Option<f64>, digits: usize| x.map_or("–".to_owned(), |x| format!("{x:.digits$}"));
        let mut s = String::new();
        let _ = writeln!(
            s,
            "# Campaign `{}` (seed {})\n\nRates with their exact two-sided Clopper–Pearson {:.0} % intervals.\n",
            self.campaign,
            self.seed,
            100.0 * self.confidence
        );
        let _ = writeln!(
            s,
            "| fleet | policy | trials (complete / stopped / failed) | steps outside the cell | trials with an exit |\n|---|---|---|---|---|"
        );
        for c in &self.cells {
            let m = &c.summary;
            let _ = writeln!(
                s,
                "| {} | {} | {} ({} / {} / {}) | {} | {} |",
                c.fleet_name,
                m.policy,
                m.trials,
                m.complete,
                m.stopped,
                m.failed,
                rate_cell(m.step_exit_rate.as_ref()),
                rate_cell(m.trial_exit_rate.as_ref()),
            );
        }
        let _ = writeln!(
            s,
            "\n| fleet | policy | optimal | softened | fallback | mean back-off, m | settled distance to the centre, m | gust offset, m | solve p50, µs | solve p99, µs |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for c in &self.cells {
            let m = &c.summary;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                c.fleet_name,
                m.policy,
                pct(m.optimal_share),
                pct(m.softened_share),
                pct(m.fallback_share),
                num(m.mean_backoff, 4),
                num(m.settled_distance, 4),
                num(m.gust_offset, 4),
                num(m.solve_us_p50, 1),
                num(m.solve_us_p99, 1),
            );
        }
        let _ = writeln!(
            s,
            "\n| fleet | policy | relaxed (safeguard) | smallest P_k | smallest distance between agents, m | trials closer than 2 r | steps with an estimate outside W | 1 ms steps with a true position outside W |\n|---|---|---|---|---|---|---|---|"
        );
        for c in &self.cells {
            let m = &c.summary;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                c.fleet_name,
                m.policy,
                pct(m.relaxed_share),
                num(m.min_confidence, 4),
                num(m.min_distance, 3),
                rate_cell(m.trials_below_safety_distance.as_ref()),
                m.steps_outside_region,
                m.inner_steps_outside_region,
            );
        }
        s
    }

    /// Writes `summary.json` and `summary.md` into `out` (made if missing).
    ///
    /// # Errors
    /// [`CampaignError::Trials`] naming the file that cannot be written.
    pub fn write(&self, out: &Path) -> Result<(), CampaignError> {
        std::fs::create_dir_all(out).map_err(|e| CampaignError::Trials {
            path: out.to_owned(),
            line: None,
            message: e.to_string(),
        })?;
        let json = serde_json::to_string_pretty(self).map_err(|e| CampaignError::Trials {
            path: out.join("summary.json"),
            line: None,
            message: e.to_string(),
        })?;
        for (name, text) in [
            ("summary.json", json + "\n"),
            ("summary.md", self.markdown()),
        ] {
            let path = out.join(name);
            std::fs::write(&path, text).map_err(|e| CampaignError::Trials {
                path,
                line: None,
                message: e.to_string(),
            })?;
        }
        Ok(())
    }
}

/// Formats `k / n = rate [lower, upper]`.
fn rate_cell(r: Option<&Rate>) -> String {
    let Some(r) = r else {
        return "–".to_owned();
    };
    format!(
        "{} / {} = {} [{}, {}]",
        r.k,
        r.n,
        sci(r.rate),
        sci(r.lower),
        sci(r.upper)
    )
}

/// Formats a rate to three significant digits: `0`, `0.123`, `1.23e-5`.
fn sci(x: f64) -> String {
    if x == 0.0 {
        "0".to_owned()
    } else if x >= 0.1 {
        format!("{x:.3}")
    } else {
        format!("{x:.2e}")
    }
}

impl Policy {
    /// The names of the tightening, infeasibility and disturbance policies,
    /// as files spell them.
    #[must_use]
    pub fn names(&self) -> [String; 3] {
        fn name<T: Serialize>(value: &T) -> String {
            serde_json::to_value(value)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        }
        [
            self.tightening.name().to_owned(),
            name(&self.infeasible),
            name(&self.disturbance),
        ]
    }
}

impl std::fmt::Display for Policy {
    /// `tightening / infeasibility / disturbance` ([`Policy::names`]), plus
    /// `/ safeguard recursive` for a safeguarded cell and `/ input
    /// exact_tilt` for the exact tilt.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.names().join(" / "))?;
        // The defaults (the paper's loop) are not named.
        if self.safeguard != Safeguard::None {
            write!(f, " / safeguard {}", self.safeguard)?;
        }
        match self.input_map {
            InputMap::Linear => Ok(()),
            m => write!(f, " / input {m}"),
        }
    }
}
