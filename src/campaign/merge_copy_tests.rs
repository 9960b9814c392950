// Tests of the rows of shards in trial order (merge_copy.rs): which files
// stream, the shard's own sort, and the two copies against each other.

use super::merge_copy::{
    copy_indexed, copy_interleaved, holds_its_trials_in_order, put_in_trial_order, Found,
};
use super::ordered_tests::{records, write};
use super::rows::{for_each_row_at, Slots};
use super::tests::{scratch, tiny};
use super::*;
use std::path::PathBuf;

const N: usize = 3;

/// Shard `k`'s records of `all` (every slot of `tiny`), in trial order.
fn shard_records(all: &[TrialRecord], slots: &Slots, k: usize) -> Vec<TrialRecord> {
    all.iter()
        .filter(|r| slots.of(r).unwrap() % N == k)
        .cloned()
        .collect()
}

/// Every slot of `tiny`, a record each.
fn every_slot(campaign: &Campaign, fleets: usize) -> Vec<TrialRecord> {
    let slots = Slots::new(campaign, fleets, campaign.trials);
    let base = records(campaign, fleets)[0].clone();
    (0..slots.len())
        .map(|i| {
            let (f, c, k) = slots.key(i);
            TrialRecord {
                fleet: f,
                policy: slots.cells[c],
                trial: k,
                settled_distance: Some(i as f64),
                ..base.clone()
            }
        })
        .collect()
}

// A file streams only if it is its shard's trials, each once, in trial
// order: a swap, a missing trial, a trial twice, a trial of another shard
// or campaign, or a row that does not parse make it go to the index.
#[test]
fn only_a_shard_s_trials_in_order_stream() {
    let (campaign, fleets) = tiny();
    let slots = Slots::new(&campaign, fleets.len(), campaign.trials);
    let all = every_slot(&campaign, fleets.len());
    let (_guard, dir) = scratch("streams");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("trials.csv");
    let mine = shard_records(&all, &slots, 1);
    write(&path, &mine);
    assert!(holds_its_trials_in_order(&path, &slots, 1, N));
    assert!(!holds_its_trials_in_order(&path, &slots, 0, N));
    let mut swapped = mine.clone();
    swapped.swap(0, 1);
    let mut twice = mine.clone();
    twice.push(mine[3].clone());
    let mut other = mine.clone();
    other.insert(2, all[2].clone());
    let mut foreign = mine.clone();
    foreign.push(TrialRecord {
        fleet: 5,
        ..mine[0].clone()
    });
    let short = mine[..mine.len() - 1].to_vec();
    for (what, rows) in [
        ("swapped", swapped),
        ("twice", twice),
        ("another shard's", other),
        ("another campaign's", foreign),
        ("short", short),
    ] {
        write(&path, &rows);
        assert!(!holds_its_trials_in_order(&path, &slots, 1, N), "{what}");
    }
    write(&path, &mine);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace(",paper,", ",nonsense,")).unwrap();
    assert!(!holds_its_trials_in_order(&path, &slots, 1, N));
}

// A finished shard's file is rewritten in trial order, the same rows byte
// for byte; a file in order is left alone, and so is one with a row the
// merge must name (twice, or of another shard).
#[test]
fn a_finished_shard_is_put_in_trial_order() {
    let (campaign, fleets) = tiny();
    let slots = Slots::new(&campaign, fleets.len(), campaign.trials);
    let all = every_slot(&campaign, fleets.len());
    let (_guard, dir) = scratch("sort");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("trials.csv");
    let shard = |i: usize| i % N == 2;
    let mine = shard_records(&all, &slots, 2);
    write(&path, &mine);
    let sorted = std::fs::read(&path).unwrap();
    let mut reversed = mine.clone();
    reversed.reverse();
    write(&path, &reversed);
    put_in_trial_order(&path, &slots, shard).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), sorted);
    put_in_trial_order(&path, &slots, shard).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), sorted);
    let mut twice = reversed.clone();
    twice.push(reversed[0].clone());
    let mut other = reversed.clone();
    other.push(all[0].clone());
    for rows in [twice, other] {
        write(&path, &rows);
        let before = std::fs::read(&path).unwrap();
        put_in_trial_order(&path, &slots, shard).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), before);
    }
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "no staged file left"
    );
}

// The two copies of the merge write the same file, every trial's row in
// trial order; the interleaved one names a shard that ends early.
#[test]
fn the_interleaved_copy_is_the_indexed_one() {
    let (campaign, fleets) = tiny();
    let slots = Slots::new(&campaign, fleets.len(), campaign.trials);
    let all = every_slot(&campaign, fleets.len());
    let (_guard, dir) = scratch("copies");
    let shards: Vec<PathBuf> = (0..N)
        .map(|k| {
            let d = dir.join(format!("shard{k}"));
            std::fs::create_dir_all(&d).unwrap();
            let file = d.join("trials.csv");
            write(&file, &shard_records(&all, &slots, k));
            file
        })
        .collect();
    let mut found: Vec<Option<Found>> = vec![None; slots.len()];
    for file in &shards {
        for_each_row_at(file, |r, start, end, line| {
            found[slots.of(&r).unwrap()] = Some(Found {
                start,
                len: u32::try_from(end - start).unwrap(),
                line: u32::try_from(line).unwrap(),
            });
        })
        .unwrap();
    }
    let (a, b) = (dir.join("interleaved.csv"), dir.join("indexed.csv"));
    copy_interleaved(&shards, slots.len(), &a).unwrap();
    copy_indexed(&shards, &found, &b).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(read_trials(&a).unwrap(), all);
    write(&shards[1], &shard_records(&all, &slots, 1)[..2]);
    let e = copy_interleaved(&shards, slots.len(), &a).unwrap_err();
    assert!(
        e.to_string().contains("shard1") && e.to_string().contains("ended before trial 7"),
        "{e}"
    );
}
