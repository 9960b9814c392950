// Tests of the summary of a file in trial order (ordered.rs): its keys,
// its radix selection against a sort, and its summaries against the
// per-trial summary of the same records.

use super::ordered::{key, summarise_in_order, value, Select, DIGIT_BITS};
use super::rows::Slots;
use super::tests::{scratch, tiny};
use super::*;
use proptest::prelude::*;

// The key orders as `f64::total_cmp` (the order `quantile` sorts by), and
// `value` undoes it to the bit, across the signs, zeros, subnormals and
// infinities.
#[test]
fn keys_order_as_total_cmp_and_come_back_to_the_bit() {
    let xs = [
        f64::NEG_INFINITY,
        -1e300,
        -2.5,
        -f64::MIN_POSITIVE,
        -5e-324,
        -0.0,
        0.0,
        5e-324,
        f64::MIN_POSITIVE,
        1.0,
        1.0 + f64::EPSILON,
        1e300,
        f64::INFINITY,
    ];
    for (i, &a) in xs.iter().enumerate() {
        assert_eq!(value(key(a)).to_bits(), a.to_bits(), "{a}");
        for &b in &xs[i + 1..] {
            assert!(key(a) < key(b), "{a} {b}");
        }
    }
}

// The selection's passes, over values held in memory.
fn select_median(xs: &[f64]) -> Option<f64> {
    let mut s = Select::new(xs.len())?;
    for _ in 0..64 / DIGIT_BITS {
        for &x in xs {
            s.count(x);
        }
        assert!(s.settle());
    }
    s.found()
}

// Values that do not reach the rank (a file that lost rows between the
// passes) settle no digit, and the key is not whole before its last pass.
#[test]
fn a_selection_short_of_its_rank_settles_nothing() {
    let mut s = Select::new(5).unwrap();
    for x in [1.0, 2.0] {
        s.count(x);
    }
    assert!(!s.settle());
    let mut s = Select::new(1).unwrap();
    for _ in 1..64 / DIGIT_BITS {
        s.count(3.0);
        assert!(s.settle());
        assert_eq!(s.found(), None);
    }
    s.count(3.0);
    assert!(s.settle());
    assert_eq!(s.found(), Some(3.0));
}

proptest! {
    // The radix selection finds the value that sorting finds (nearest rank,
    // the lower middle), with ties, both signs and values that share their
    // leading bytes.
    #[test]
    fn the_selection_finds_the_sorted_median(
        xs in prop::collection::vec(
            prop_oneof![
                -1e6f64..1e6,
                (0u32..4).prop_map(f64::from),
                (0u64..1 << 12).prop_map(|m| f64::from_bits(0x4059_0000_0000_0000 | m)),
            ],
            1..120,
        )
    ) {
        let mut sorted = xs.clone();
        let want = trial::quantile(&mut sorted, 0.5).unwrap();
        prop_assert_eq!(select_median(&xs).map(f64::to_bits), Some(want.to_bits()));
    }
}

// Medians by hand: of 1, 2, 3, 4 the 2nd (⌈4/2⌉); of 5, 1, 3 the 2nd
// smallest, 3; of one value, that value; of none, none.
#[test]
fn the_selection_takes_the_nearest_rank_by_hand() {
    assert_eq!(select_median(&[4.0, 1.0, 3.0, 2.0]), Some(2.0));
    assert_eq!(select_median(&[5.0, 1.0, 3.0]), Some(3.0));
    assert_eq!(select_median(&[-7.5]), Some(-7.5));
    assert_eq!(select_median(&[]), None);
}

// Records for every slot of `tiny` but a few, with values that make the
// order of the means' sums matter (1e16 − 1e16 + 1 is 1 in trial order,
// 1 − 1e16 + 1e16 is 0 in the reverse one), medians with ties, a failed trial and missing values.
pub(super) fn records(campaign: &Campaign, fleets: usize) -> Vec<TrialRecord> {
    let slots = Slots::new(campaign, fleets, campaign.trials);
    let (_, fleet_list) = tiny();
    let base = run_trial(campaign.seed, 0, &fleet_list[0], slots.cells[0], 0);
    let big = [1e16, -1e16, 1.0];
    (0..slots.len())
        .filter(|i| i % 7 != 5)
        .map(|i| {
            let (f, c, k) = slots.key(i);
            let mut r = TrialRecord {
                fleet: f,
                policy: slots.cells[c],
                trial: k,
                settled_distance: Some(big[k % 3]),
                mean_backoff: (i % 4 != 1).then_some(0.1 * i as f64),
                gust_offset: Some(-big[(k + 1) % 3]),
                solve_us_p50: Some(f64::from(u32::try_from(i % 3).unwrap())),
                solve_us_p99: (i % 5 != 2).then_some(100.0 - i as f64),
                ..base.clone()
            };
            if i == 3 {
                r.outcome = TrialOutcome::Failed("by hand".to_owned());
            }
            r
        })
        .collect()
}

pub(super) fn write(path: &std::path::Path, records: &[TrialRecord]) {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for r in records {
        w.serialize(TrialRow::from(r)).unwrap();
    }
    let rows = String::from_utf8(w.into_inner().unwrap()).unwrap();
    std::fs::write(path, format!("{TRIALS_HEADER}\n{rows}")).unwrap();
}

fn json(cells: &[CellSummary]) -> String {
    serde_json::to_string(cells).unwrap()
}

// A file in trial order is summarised without per-trial values, and its
// summary is, to the bit, the one that keeps them (summarise_records, from
// the same records in another order).
#[test]
fn a_file_in_trial_order_is_summarised_as_with_every_trial_kept() {
    // Two fleets and three cells: six cells, more than 2 + 3.
    let (mut campaign, fleets) = tiny();
    campaign.grid.tightening.push(Tightening::Individual);
    let all = records(&campaign, fleets.len());
    let (_guard, dir) = scratch("ordered");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("trials.csv");
    write(&path, &all);
    let slots = Slots::new(&campaign, fleets.len(), campaign.trials);
    let ordered = summarise_in_order(&path, &slots, fleets.len())
        .unwrap()
        .expect("the file is in trial order");
    let mut shuffled = all.clone();
    shuffled.reverse();
    let kept = summarise_records(&campaign, fleets.len(), campaign.trials, shuffled).unwrap();
    assert_eq!(json(&ordered), json(&kept));
    assert_eq!(ordered.len(), 6);
    // The order of the sums shows: fleet 0, cell 0's settled distances are
    // 1e16, −1e16, 1 in trial order (summed backwards, the mean would be 0).
    assert_eq!(ordered[0].settled_distance, Some(1.0 / 3.0));
    let via_file = summarise_trials(&path, &campaign, fleets.len(), campaign.trials).unwrap();
    assert_eq!(json(&via_file), json(&kept));
}

// Any break of the order (two rows swapped, a trial twice, a row of another
// campaign) leaves the file to the per-trial summary, which then counts
// the first row of each trial of the campaign.
#[test]
fn a_file_out_of_trial_order_is_left_to_the_per_trial_summary() {
    let (campaign, fleets) = tiny();
    let all = records(&campaign, fleets.len());
    let slots = Slots::new(&campaign, fleets.len(), campaign.trials);
    let (_guard, dir) = scratch("unordered");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("trials.csv");
    let want =
        json(&summarise_records(&campaign, fleets.len(), campaign.trials, all.clone()).unwrap());
    let mut swapped = all.clone();
    swapped.swap(4, 5);
    let mut twice = all.clone();
    twice.insert(2, all[2].clone());
    let mut foreign = all.clone();
    foreign.insert(
        6,
        TrialRecord {
            fleet: 7,
            ..all[6].clone()
        },
    );
    for (what, rows) in [("swapped", swapped), ("twice", twice), ("foreign", foreign)] {
        write(&path, &rows);
        assert!(
            summarise_in_order(&path, &slots, fleets.len())
                .unwrap()
                .is_none(),
            "{what}"
        );
        let got = summarise_trials(&path, &campaign, fleets.len(), campaign.trials).unwrap();
        assert_eq!(json(&got), want, "{what}");
    }
}
