//! The rows of shards, put in the campaign's trial order: a finished
//! shard's own `trials.csv` ([`put_in_trial_order`]), and the merged file
//! made from the shards' ([`super::merge_shards`]).
//!
//! A finished shard's rows are in trial order, so the merge checks each
//! shard's file against the trials it must hold, in order
//! ([`holds_its_trials_in_order`]), and then interleaves the files a row
//! at a time ([`copy_interleaved`]): its memory is per shard, not per
//! trial. Shards whose rows are in another order (a shard's file joined by
//! hand, or cut short and not resumed) are merged from an index of where
//! each trial's row is, 16 bytes per trial ([`copy_indexed`]).

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::rows::{for_each_row_at, Slots};
use super::{CampaignError, TRIALS_HEADER};

/// Where a trial's row is: its bytes in its shard's `trials.csv`, and its
/// line there (for messages).
#[derive(Debug, Clone, Copy)]
pub(super) struct Found {
    pub(super) start: u64,
    pub(super) len: u32,
    pub(super) line: u32,
}

fn fail(path: &Path, message: impl ToString) -> CampaignError {
    CampaignError::Trials {
        path: path.to_owned(),
        line: None,
        message: message.to_string(),
    }
}

/// Rewrites the `trials.csv` at `path` of a finished shard with its rows
/// in the campaign's trial order (the same rows, byte for byte), if every
/// row parses and is a trial of the campaign `slots` that the shard
/// `holds` (by index in the trial list), once; a file with a row that is
/// not is left as it is, for [`super::merge_shards`] to name.
/// The file is written beside its place and renamed onto it.
///
/// # Errors
/// [`CampaignError::Trials`] naming the file, if it cannot be read or the
/// new one written.
pub(super) fn put_in_trial_order(
    path: &Path,
    slots: &Slots,
    holds: impl Fn(usize) -> bool,
) -> Result<(), CampaignError> {
    let mut rows: Vec<(usize, Option<Found>)> = Vec::new();
    let mut seen = vec![false; slots.len()];
    let mut whole = true;
    let read = for_each_row_at(path, |record, start, end, line| match slots.of(&record) {
        Some(i) if holds(i) && !std::mem::replace(&mut seen[i], true) => {
            rows.push((
                i,
                Some(Found {
                    start,
                    len: u32::try_from(end - start).unwrap_or(u32::MAX),
                    line: u32::try_from(line).unwrap_or(u32::MAX),
                }),
            ));
        }
        _ => whole = false,
    });
    if read.is_err() || !whole || rows.windows(2).all(|w| w[0].0 < w[1].0) {
        return Ok(());
    }
    rows.sort_unstable_by_key(|&(i, _)| i);
    let found: Vec<Option<Found>> = rows.into_iter().map(|(_, at)| at).collect();
    let staged = path.with_extension(format!("csv.tmp-{}", std::process::id()));
    let written = copy_indexed(&[path.to_owned()], &found, &staged).and_then(|()| {
        File::open(&staged)
            .and_then(|f| f.sync_all())
            .map_err(|e| fail(&staged, e))
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&staged);
        return Err(e);
    }
    std::fs::rename(&staged, path).map_err(|e| fail(path, e))
}

/// Whether the `trials.csv` at `path` holds exactly the trials of shard
/// `K = index` of `N = count` of the campaign `slots`, in trial order: its
/// rows parse and are the trials `K, K + N, K + 2N, …` below
/// `slots.len()`, each once, in that order. A file that cannot be read is
/// not (the indexed merge names why).
pub(super) fn holds_its_trials_in_order(
    path: &Path,
    slots: &Slots,
    index: usize,
    count: usize,
) -> bool {
    let mut next = index;
    let mut ordered = true;
    let read = for_each_row_at(path, |record, _, _, _| {
        if ordered && slots.of(&record) == Some(next) {
            next += count;
        } else {
            ordered = false;
        }
    });
    read.is_ok() && ordered && next >= slots.len()
}

/// A `trials.csv` read a row at a time, as the bytes it holds.
struct RawRows {
    path: PathBuf,
    rows: csv::Reader<File>,
    bytes: BufReader<File>,
    /// The bytes of `bytes` read so far.
    at: u64,
    record: csv::ByteRecord,
}

impl RawRows {
    fn open(path: &Path) -> Result<Self, CampaignError> {
        let mut rows = csv::Reader::from_path(path).map_err(|e| fail(path, e))?;
        rows.byte_headers().map_err(|e| fail(path, e))?;
        let bytes = BufReader::new(File::open(path).map_err(|e| fail(path, e))?);
        Ok(Self {
            path: path.to_owned(),
            rows,
            bytes,
            at: 0,
            record: csv::ByteRecord::new(),
        })
    }

    /// The next row's bytes, its line end included, in `out`; `false` at
    /// the file's end.
    fn next_into(&mut self, out: &mut Vec<u8>) -> Result<bool, CampaignError> {
        let more = self
            .rows
            .read_byte_record(&mut self.record)
            .map_err(|e| fail(&self.path, e))?;
        if !more {
            return Ok(false);
        }
        let start = self.record.position().map_or(self.at, csv::Position::byte);
        let end = self.rows.position().byte();
        let io = |e: io::Error| fail(&self.path, e);
        io::copy(
            &mut (&mut self.bytes).take(start.saturating_sub(self.at)),
            &mut io::sink(),
        )
        .map_err(io)?;
        out.clear();
        (&mut self.bytes)
            .take(end - start)
            .read_to_end(out)
            .map_err(io)?;
        self.at = end;
        Ok(true)
    }
}

/// Writes the header and the `total` trials' rows into `path`, trial `i`'s
/// the next row of `files[i mod N]`, the `N` shards' `trials.csv` (each
/// [`holds_its_trials_in_order`]).
pub(super) fn copy_interleaved(
    files: &[PathBuf],
    total: usize,
    path: &Path,
) -> Result<(), CampaignError> {
    let mut files = files
        .iter()
        .map(|p| RawRows::open(p))
        .collect::<Result<Vec<_>, _>>()?;
    let mut w = BufWriter::new(File::create(path).map_err(|e| fail(path, e))?);
    let put = |w: &mut BufWriter<File>, bytes: &[u8]| w.write_all(bytes).map_err(|e| fail(path, e));
    put(&mut w, format!("{TRIALS_HEADER}\n").as_bytes())?;
    let count = files.len();
    let mut row = Vec::new();
    for i in 0..total {
        let file = &mut files[i % count];
        if !file.next_into(&mut row)? {
            return Err(fail(
                &file.path,
                format!(
                    "ended before trial {i} of the campaign's list: it changed during the merge"
                ),
            ));
        }
        put(&mut w, &row)?;
        if !row.ends_with(b"\n") {
            put(&mut w, b"\n")?;
        }
    }
    w.flush().map_err(|e| fail(path, e))
}

/// Writes the header and every trial's row, in order, from its shard's
/// file into `path`, where `found` says it is (trial `i` in
/// `shard_files[i mod N]`).
pub(super) fn copy_indexed(
    shard_files: &[PathBuf],
    found: &[Option<Found>],
    path: &Path,
) -> Result<(), CampaignError> {
    let mut files: Vec<(PathBuf, File)> = Vec::with_capacity(shard_files.len());
    for p in shard_files {
        let f = File::open(p).map_err(|e| fail(p, e))?;
        files.push((p.clone(), f));
    }
    let mut w = BufWriter::new(File::create(path).map_err(|e| fail(path, e))?);
    writeln!(w, "{TRIALS_HEADER}").map_err(|e| fail(path, e))?;
    let count = files.len();
    let mut row = Vec::new();
    for (i, at) in found.iter().enumerate() {
        let at = at.expect("every trial was found before the copy");
        let (p, f) = &mut files[i % count];
        row.resize(at.len as usize, 0);
        f.seek(SeekFrom::Start(at.start))
            .and_then(|_| f.read_exact(&mut row))
            .map_err(|e| fail(p, e))?;
        w.write_all(&row).map_err(|e| fail(path, e))?;
        if !row.ends_with(b"\n") {
            w.write_all(b"\n").map_err(|e| fail(path, e))?;
        }
    }
    w.flush().map_err(|e| fail(path, e))
}
