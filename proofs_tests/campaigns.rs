//! The shipped campaigns (`campaigns/`): they read, resolve against their
//! scenario files, and a short version of each runs to reports whose counts
//! add up (extension beyond the paper; `docs/campaigns.md`).

use std::path::Path;

use ccmpc::campaign::{
    campaign_trials, run_campaign, summarise, summarise_trials, Campaign, CampaignReport,
    RunOptions, TrialOutcome,
};

fn shipped(name: &str) -> (Campaign, Vec<ccmpc::campaign::FleetSource>) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns");
    let text = std::fs::read_to_string(dir.join(name)).unwrap();
    let mut c = Campaign::from_toml(&text).unwrap();
    // One second of each trial, as a smoke test of the file.
    c.duration = Some(1.0);
    let fleets = c.fleet_sources(&dir).unwrap();
    (c, fleets)
}

/// `paper_seeds.toml` is the §4.4 scenario under every tightening of
/// `ext_tightening`, 1000 trials each; `random_fleets.toml` draws 5 to 20
/// agents; `crowded_fleets.toml` clusters them, with and without the
/// safeguard; `safeguard_seeds.toml` and `safeguard_fleets.toml` are the
/// first two with and without it, `safeguard_disturbance.toml` §4.4 under
/// the offset-free policies with and without it, `exact_tilt.toml` the
/// offset-free policies under both input maps. Two trials per cell run;
/// every trial completes, and the reports
/// have one entry per cell with the trials counted.
#[test]
fn the_shipped_campaigns_read_and_run() {
    for (name, cells, fleets_n) in [
        ("paper_seeds.toml", 5, 1),
        ("random_fleets.toml", 6, 2),
        ("crowded_fleets.toml", 4, 1),
        ("safeguard_seeds.toml", 4, 1),
        ("safeguard_fleets.toml", 4, 2),
        ("safeguard_disturbance.toml", 4, 1),
        ("exact_tilt.toml", 4, 1),
    ] {
        let (c, fleets) = shipped(name);
        assert_eq!(c.grid.cells().len(), cells, "{name}");
        assert_eq!(fleets.len(), fleets_n, "{name}");
        if name == "paper_seeds.toml" {
            assert_eq!(c.trials, 1000);
        }
        // A folder that does not exist yet, inside one that is removed
        // when the guard is dropped, also when the test panics.
        let tmp = tempfile::Builder::new()
            .prefix(&format!("ccmpc-shipped-{name}-"))
            .tempdir()
            .unwrap();
        let out = tmp.path().join("out");
        let options = RunOptions {
            trials: Some(2),
            resume: false,
            ..RunOptions::default()
        };
        let run = run_campaign(&c, &fleets, &out, options, &|_, _| {}).unwrap();
        assert_eq!(
            (run.total, run.kept, run.ran),
            (cells * fleets_n * 2, 0, cells * fleets_n * 2)
        );
        let path = out.join("trials.csv");
        let records = campaign_trials(&path, &c, fleets.len(), 2).unwrap();
        assert_eq!(records.len(), cells * fleets_n * 2, "{name}");
        // The streamed summaries are those of the records in memory.
        assert_eq!(
            summarise_trials(&path, &c, fleets.len(), 2).unwrap(),
            summarise(&records)
        );
        assert!(
            records.iter().all(|r| r.outcome == TrialOutcome::Complete),
            "{name}"
        );
        let report = CampaignReport::new(&c, &fleets, summarise(&records)).unwrap();
        assert_eq!(report.cells.len(), cells * fleets_n);
        assert!(report.cells.iter().all(|cell| cell.summary.trials == 2));
        report.write(&out).unwrap();
        assert!(out.join("summary.md").exists() && out.join("trials.csv").exists());
    }
}
