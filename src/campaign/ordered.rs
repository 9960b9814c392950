//! The summary of a `trials.csv` whose rows are in the campaign's trial
//! order (a merged campaign's, [`super::merge_shards`]), with memory that
//! does not depend on the number of trials.
//!
//! One pass checks the order and sums what [`CellSummary`] counts and
//! averages, in the order that [`CellAccumulator::new`] sums its means
//! (trial order): the same bits. The medians of the trials' solve times
//! are then found exactly by a radix selection: each further pass reads the
//! rows again and counts, per cell and median, the values whose key (the
//! order of [`f64::total_cmp`] as an integer) begins with the bits found so
//! far, [`DIGIT_BITS`] more bits each time; after `64 / DIGIT_BITS` passes
//! the key of the value at the median's rank is whole. The value is the
//! one [`super::trial::quantile`] picks from the sorted values.

use std::path::Path;

use super::rows::{for_each_row, Slots};
use super::stats::{median_values, CellAccumulator};
use super::trial::TrialOutcome;
use super::{CampaignError, CellSummary};

/// The bits of the key that one pass of the selection settles: its
/// histograms have `2^DIGIT_BITS` counts per cell and median.
pub(super) const DIGIT_BITS: u32 = 8;

/// `x`'s place in the order of [`f64::total_cmp`], as an unsigned integer.
pub(super) fn key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | 1 << 63
    }
}

/// The value of key `k` ([`key`]'s inverse).
pub(super) fn value(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
}

/// The 1-based rank of the median that [`super::trial::quantile`] takes
/// among `n > 0` sorted values (`⌈n / 2⌉`).
fn median_rank(n: usize) -> usize {
    n.div_ceil(2).max(1)
}

/// The search for one median: the value of 1-based rank `rank` among the
/// values whose key begins with `prefix`'s `bits` bits.
#[derive(Debug, Clone)]
pub(super) struct Select {
    prefix: u64,
    bits: u32,
    rank: usize,
    counts: Vec<usize>,
}

impl Select {
    /// The median of `n` values (none to find for `n = 0`).
    pub(super) fn new(n: usize) -> Option<Self> {
        (n > 0).then(|| Self {
            prefix: 0,
            bits: 0,
            rank: median_rank(n),
            counts: vec![0; 1 << DIGIT_BITS],
        })
    }

    /// Counts `x` if its key begins with the prefix found so far.
    pub(super) fn count(&mut self, x: f64) {
        let k = key(x);
        let known = self.bits;
        if known > 0 && k >> (64 - known) != self.prefix {
            return;
        }
        let digit = (k << known) >> (64 - DIGIT_BITS);
        self.counts[digit as usize] += 1;
    }

    /// The value found, once `64 / DIGIT_BITS` passes have settled
    /// the whole key.
    pub(super) fn found(&self) -> Option<f64> {
        (self.bits == 64).then(|| value(self.prefix))
    }

    /// Settles the next digit from this pass's counts: the one whose
    /// values hold the rank. `false` if the values counted do not reach
    /// the rank (the file changed since the first pass).
    pub(super) fn settle(&mut self) -> bool {
        let mut before = 0;
        for (d, &c) in self.counts.iter().enumerate() {
            if before + c >= self.rank {
                self.rank -= before;
                self.prefix = (self.prefix << DIGIT_BITS) | d as u64;
                self.bits += DIGIT_BITS;
                self.counts.fill(0);
                return true;
            }
            before += c;
        }
        false
    }
}

/// The summaries of `path`'s cells (order fleet, cell; cells without a row
/// left out) if every row is a trial of the campaign `slots` and the rows'
/// trials come in strictly increasing order (the campaign's trial order,
/// each trial once); `None` as soon as a row breaks the order (a file to
/// summarise with a summary that keeps each trial's values,
/// [`super::summarise_trials`]).
///
/// # Errors
/// As [`super::read_trials`]; [`CampaignError::Trials`] naming the file if
/// it changed between the passes.
pub(super) fn summarise_in_order(
    path: &Path,
    slots: &Slots,
    fleets: usize,
) -> Result<Option<Vec<CellSummary>>, CampaignError> {
    let per_fleet = slots.cells.len();
    let mut cells: Vec<Option<CellAccumulator>> = (0..fleets * per_fleet).map(|_| None).collect();
    let mut last: Option<usize> = None;
    let mut ordered = true;
    for_each_row(path, |r| {
        if !ordered {
            return;
        }
        match slots.of(&r) {
            Some(i) if last.is_none_or(|l| i > l) => {
                last = Some(i);
                let (f, c, k) = slots.key(i);
                cells[f * per_fleet + c]
                    .get_or_insert_with(|| CellAccumulator::in_order(f, slots.cells[c]))
                    .push(k, &r);
            }
            _ => ordered = false,
        }
    })?;
    if !ordered {
        return Ok(None);
    }
    let mut selects: Vec<[Option<Select>; 2]> = cells
        .iter()
        .map(|cell| {
            cell.as_ref()
                .and_then(CellAccumulator::median_counts)
                .map_or([None, None], |n| n.map(Select::new))
        })
        .collect();
    if selects.iter().flatten().any(Option::is_some) {
        for _ in 0..64 / DIGIT_BITS {
            for_each_row(path, |r| {
                if matches!(r.outcome, TrialOutcome::Failed(_)) {
                    return;
                }
                let Some(i) = slots.of(&r) else { return };
                let (f, c, _) = slots.key(i);
                for (select, x) in selects[f * per_fleet + c].iter_mut().zip(median_values(&r)) {
                    if let (Some(s), Some(x)) = (select.as_mut(), x) {
                        s.count(x);
                    }
                }
            })?;
            if !selects.iter_mut().flatten().flatten().all(Select::settle) {
                return Err(CampaignError::Trials {
                    path: path.to_owned(),
                    line: None,
                    message: "changed while its medians were read: summarise it again".to_owned(),
                });
            }
        }
    }
    Ok(Some(
        cells
            .into_iter()
            .zip(selects)
            .filter_map(|(cell, select)| {
                let medians = select.map(|s| s.and_then(|s| s.found()));
                cell.map(|c| c.finish_with(medians))
            })
            .collect(),
    ))
}
