// Tests of a campaign's statistics and reports.

use super::tests::{scratch, tiny};
use super::*;

// Clopper–Pearson at 95 %: closed forms at `k = 0` (upper `1 − 0.025^{1/n}`)
// and `k = n` (lower `0.025^{1/n}`), symmetry `k ↔ n − k`, R's
// `binom.test(5, 10)$conf.int` = `[0.1870860, 0.8129140]`, and `3 / 1000`
// against mpmath at 40 digits: `[0.00061909993165, 0.00874202323848]`.
#[test]
fn rates_have_exact_intervals() {
    let r = Rate::new(0, 10).unwrap();
    assert_eq!((r.rate, r.lower), (0.0, 0.0));
    assert!((r.upper - (1.0 - 0.025f64.powf(0.1))).abs() < 1e-12);
    let r = Rate::new(10, 10).unwrap();
    assert!((r.lower - 0.025f64.powf(0.1)).abs() < 1e-12 && (r.upper - 1.0).abs() < 1e-15);
    let r = Rate::new(5, 10).unwrap();
    assert!((r.lower - 0.187_086_0).abs() < 1e-7 && (r.upper - 0.812_914_0).abs() < 1e-7);
    assert!((r.lower + r.upper - 1.0).abs() < 1e-12);
    let r = Rate::new(3, 1000).unwrap();
    assert!(
        (r.lower - 0.000_619_099_931_65).abs() < 1e-13
            && (r.upper - 0.008_742_023_238_48).abs() < 1e-13,
        "{r:?}"
    );
    assert!(Rate::new(0, 0).is_none() && Rate::new(3, 2).is_none());
}

// Exact coverage: for `p` on a grid, `n ∈ {1, 7, 30, 200}` and
// `k ~ Bin(n, p)`, `Σ_k C(n,k) p^k (1−p)^{n−k} 1[p ∈ CI(k)] ≥ 95 %`, each
// end missing with at most 2.5 %.
#[test]
fn the_intervals_cover_at_least_their_confidence() {
    for n in [1u64, 7, 30, 200] {
        let rates: Vec<Rate> = (0..=n).map(|k| Rate::new(k, n).unwrap()).collect();
        for i in 1..200 {
            let p = f64::from(i) / 200.0;
            let (mut below, mut above) = (0.0, 0.0);
            for (k, r) in rates.iter().enumerate() {
                let pk = statrs::distribution::Discrete::pmf(
                    &statrs::distribution::Binomial::new(p, n).unwrap(),
                    k as u64,
                );
                if p < r.lower {
                    below += pk;
                } else if p > r.upper {
                    above += pk;
                }
            }
            assert!(
                below <= 0.025 + 1e-12 && above <= 0.025 + 1e-12,
                "n {n}, p {p}: {below} {above}"
            );
        }
    }
}

// A record with round numbers, for the summaries by hand.
fn hand_record(policy: Policy) -> TrialRecord {
    TrialRecord {
        fleet: 0,
        policy,
        trial: 0,
        seed: 1,
        agents: 2,
        outcome: TrialOutcome::Complete,
        outer_steps: 5,
        agent_inner_steps: 1000,
        inner_steps_outside: 0,
        optimal_steps: 8,
        softened_steps: 0,
        fallback_steps: 2,
        infeasible_steps: 2,
        settled_distance: Some(0.1),
        mean_backoff: Some(0.5),
        gust_offset: None,
        solve_us_p50: Some(10.0),
        solve_us_p99: Some(30.0),
        relaxed_steps: 0,
        min_confidence: None,
        min_distance: Some(1.0),
        outer_steps_outside_region: 0,
        safety_distance: None,
        inner_steps_outside_region: 0,
    }
}

// A cell's summary by hand: failed trials count as trials, not in rates.
#[test]
fn a_cell_summary_adds_up_by_hand() {
    let base = hand_record(PolicyGrid::default().cells()[0]);
    let records = [
        base.clone(),
        TrialRecord {
            trial: 1,
            inner_steps_outside: 3,
            outer_steps_outside_region: 1,
            inner_steps_outside_region: 2,
            optimal_steps: 10,
            fallback_steps: 0,
            settled_distance: Some(0.3),
            mean_backoff: Some(0.7),
            gust_offset: Some(0.5),
            solve_us_p50: Some(20.0),
            solve_us_p99: Some(50.0),
            ..base.clone()
        },
        TrialRecord {
            trial: 2,
            outcome: TrialOutcome::Failed("no fleet".to_owned()),
            agent_inner_steps: 0,
            optimal_steps: 0,
            fallback_steps: 0,
            settled_distance: None,
            solve_us_p50: None,
            solve_us_p99: None,
            ..base.clone()
        },
    ];
    let s = &summarise(&records)[0];
    assert_eq!((s.trials, s.complete, s.stopped, s.failed), (3, 2, 0, 1));
    let step = s.step_exit_rate.unwrap();
    assert_eq!((step.k, step.n), (3, 2000));
    let trial = s.trial_exit_rate.unwrap();
    assert_eq!((trial.k, trial.n), (1, 2));
    assert_eq!(s.optimal_share, Some(18.0 / 20.0));
    assert_eq!(s.fallback_share, Some(2.0 / 20.0));
    assert_eq!(s.softened_share, Some(0.0));
    assert!((s.settled_distance.unwrap() - 0.2).abs() < 1e-15);
    assert!((s.mean_backoff.unwrap() - 0.6).abs() < 1e-15);
    assert_eq!(s.gust_offset, Some(0.5));
    assert_eq!(
        (s.steps_outside_region, s.inner_steps_outside_region),
        (1, 2)
    );
    // Nearest rank: the lower of the two middle values.
    assert_eq!((s.solve_us_p50, s.solve_us_p99), (Some(10.0), Some(30.0)));
}

// The nearest-rank quantile: the `⌈q n⌉`-th smallest value.
#[test]
fn quantiles_are_nearest_rank() {
    let mut v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
    assert_eq!(trial::quantile(&mut v, 0.5), Some(50.0));
    assert_eq!(trial::quantile(&mut v, 0.99), Some(99.0));
    assert_eq!(trial::quantile(&mut v, 0.0), Some(1.0));
    assert_eq!(trial::quantile(&mut v, 1.0), Some(100.0));
    assert_eq!(trial::quantile(&mut [7.0, 3.0, 5.0], 0.5), Some(5.0));
    assert_eq!(trial::quantile(&mut [], 0.5), None);
}

// `summary.json` names each cell's fleet; `summary.md` has a row per cell
// in its three tables, with counts, intervals and the safeguard's columns.
#[test]
fn the_reports_name_every_cell() {
    let (campaign, fleets) = tiny();
    let policy = campaign.grid.cells()[0];
    let record = TrialRecord {
        inner_steps_outside: 3,
        inner_steps_outside_region: 2,
        optimal_steps: 20,
        fallback_steps: 0,
        settled_distance: Some(0.25),
        ..hand_record(policy)
    };
    let report =
        CampaignReport::new(&campaign, &fleets, summarise(std::slice::from_ref(&record))).unwrap();
    let (_guard, out) = scratch("reports");
    report.write(&out).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let cell = &json["cells"][0];
    assert_eq!(cell["fleet_name"], fleets[0].name().as_str());
    assert_eq!(cell["step_exit_rate"]["k"], 3);
    assert_eq!(cell["step_exit_rate"]["n"], 1000);
    assert_eq!(json["confidence"], 0.95);
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with(&format!("| {} |", fleets[0].name())))
        .collect();
    assert_eq!(rows.len(), 3, "{md}");
    assert!(
        rows[0].contains(&format!(
            "| {policy} | 1 (1 / 0 / 0) | 3 / 1000 = 3.00e-3 ["
        )),
        "{md}"
    );
    assert!(
        rows[1].contains("| 100.00 % | 0.00 % | 0.00 % | 0.5000 | 0.2500 | – | 10.0 | 30.0 |"),
        "{md}"
    );
    // No relaxed step of 20, no confidence below P, the record's 1 m, no
    // estimate outside W, 2 inner steps with the true position outside W.
    assert!(
        rows[2].ends_with("| 0.00 % | – | 1.000 | – | 0 | 2 |"),
        "{md}"
    );
    assert_eq!(cell["min_distance"], 1.0);
    assert_eq!(policy.to_string(), "paper / shift_previous_plan / paper");
    let bad = summarise(&[TrialRecord { fleet: 9, ..record }]);
    assert!(CampaignReport::new(&campaign, &fleets, bad).is_err());
}

// Trials closer than `2 r` are counted over trials with a safety distance
// only (by hand: 1 of 2).
#[test]
fn trials_below_the_safety_distance_are_counted() {
    let (campaign, _) = tiny();
    let policy = campaign.grid.cells()[0];
    let at = |trial: usize, d: f64| TrialRecord {
        trial,
        safety_distance: Some(2.0),
        min_distance: Some(d),
        ..hand_record(policy)
    };
    let without = TrialRecord {
        trial: 4,
        ..hand_record(policy)
    };
    // Below 2 r: 1.5 and 1.9; at 2 r exactly and above: not.
    let (near, nearer, on, far) = (at(0, 1.9), at(1, 1.5), at(2, 2.0), at(3, 2.5));
    let s = summarise_cell(0, policy, &[&near, &nearer, &on, &far, &without]);
    let r = s.trials_below_safety_distance.unwrap();
    assert_eq!((r.k, r.n), (2, 4));
    assert_eq!(
        summarise_cell(0, policy, &[&without]).trials_below_safety_distance,
        None
    );
}

// Stopped trials and softened and relaxed steps by hand: a complete trial
// (8 optimal, 2 fallback), a stopped one (5 optimal, 3 softened, 2
// fallback; 4 relaxed) and a complete one (8, 1 softened, 2; 2 relaxed):
// 31 outer steps, of which 4 softened and 6 relaxed.
#[test]
fn stopped_trials_and_softened_and_relaxed_steps_count_by_hand() {
    let base = hand_record(PolicyGrid::default().cells()[0]);
    let records = [
        base.clone(),
        TrialRecord {
            trial: 1,
            outcome: TrialOutcome::Stopped("a failed solve".to_owned()),
            optimal_steps: 5,
            softened_steps: 3,
            relaxed_steps: 4,
            ..base.clone()
        },
        TrialRecord {
            trial: 2,
            softened_steps: 1,
            relaxed_steps: 2,
            ..base.clone()
        },
    ];
    let s = &summarise(&records)[0];
    assert_eq!((s.trials, s.complete, s.stopped, s.failed), (3, 2, 1, 0));
    assert_eq!(s.softened_share, Some(4.0 / 31.0));
    assert_eq!(s.relaxed_share, Some(6.0 / 31.0));
    assert_eq!(s.optimal_share, Some(21.0 / 31.0));
    assert_eq!(s.fallback_share, Some(6.0 / 31.0));
    assert_eq!(s.trial_exit_rate.map(|r| (r.k, r.n)), Some((0, 3)));
    // A cell whose trials all failed has no steps, so no shares.
    let failed = TrialRecord {
        outcome: TrialOutcome::Failed("no fleet".to_owned()),
        ..base
    };
    let s = &summarise(&[failed])[0];
    assert_eq!((s.trials, s.failed), (1, 1));
    assert_eq!(
        [
            s.optimal_share,
            s.softened_share,
            s.fallback_share,
            s.relaxed_share
        ],
        [None; 4]
    );
}
