//! Monte Carlo campaigns (an extension beyond the paper): many seeded
//! trials of the closed loop over fleets and a grid of policies, with the
//! exit rates' exact confidence intervals.
//!
//! ```sh
//! cargo run --release --example campaign -- campaigns/paper_seeds.toml --out out/paper_seeds
//! cargo run --release --example campaign -- campaigns/random_fleets.toml --out out/random_fleets --trials 20
//! ```
//!
//! `--shard K/N` runs only shard `K` of `N` (the trials whose index in the
//! campaign's trial list is `K` modulo `N`) and writes `trials.csv` and
//! `shard.json` only; `campaign merge [--campaign FILE] --out DIR
//! SHARD_DIR...` checks the `N` shards' folders and writes the campaign's
//! `trials.csv`, in the trial order, and its summary and figure, as an
//! unsharded run does (`docs/campaigns.md#shards-a-campaign-on-many-machines`).
//!
//! `--trials N` overrides the campaign's trials per cell; `--resume` keeps
//! the rows of an existing `DIR/trials.csv` and runs only the trials it
//! lacks (without it an existing file is refused); `--quiet` hides the
//! progress bar, which is also hidden when stderr is not a terminal. The
//! trials run on all cores (`RAYON_NUM_THREADS` to choose); the results do
//! not depend on their number ([`ccmpc::campaign::trial_rng`]).
//!
//! Writes into `DIR`: `trials.csv` (one row per trial, appended and
//! flushed as each finishes, so an interrupted campaign keeps what it
//! did), `summary.json` and `summary.md` (one entry per cell: fleet ×
//! policy) and `frontier.svg` (per cell, the rate of inner steps with a
//! true position outside its cell, with its 95 % interval, against the
//! mean back-off of the tightened cell rows: the conservatism). Prints
//! `summary.md`. Exits
//! with code 1 and one line on stderr (`error: ` and the message of each
//! cause) if the campaign cannot be read or its files written; a trial
//! that fails is a row of `trials.csv` with its reason, not an error.

use std::error::Error;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ccmpc::campaign::{
    campaign_hash, check_shards, merge_shards, run_campaign, Campaign, FleetSource, RunOptions,
    Shard, ShardManifest, SHARD_MANIFEST,
};
use ccmpc::experiment::error_chain;

#[path = "common/cli.rs"]
mod cli;
// The summary and figure of a campaign's trials.csv, shared with the tests.
#[path = "common/campaign_report.rs"]
mod campaign_report;
use campaign_report::report;
use cli::EXIT_ERROR;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

fn main() -> ExitCode {
    match campaign() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&*e));
            ExitCode::from(EXIT_ERROR)
        }
    }
}

/// `CAMPAIGN.toml`, `--out DIR`, `--trials N`, `--resume`, `--shard K/N`,
/// `--quiet`.
struct Arguments {
    file: PathBuf,
    out: Option<PathBuf>,
    options: RunOptions,
    quiet: bool,
}

const USAGE: &str =
    "use CAMPAIGN.toml [--out DIR] [--trials N] [--resume] [--shard K/N] [--quiet], \
                     or merge [--campaign CAMPAIGN.toml] --out DIR SHARD_DIR...";

/// `merge [--campaign FILE] --out DIR SHARD_DIR...`.
struct MergeArguments {
    campaign: Option<PathBuf>,
    out: PathBuf,
    shards: Vec<PathBuf>,
}

fn merge_arguments(mut args: impl Iterator<Item = String>) -> Result<MergeArguments, String> {
    let (mut campaign, mut out, mut shards) = (None, None, Vec::new());
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = Some(PathBuf::from(args.next().ok_or("--out needs a directory")?)),
            "--campaign" => {
                campaign = Some(PathBuf::from(
                    args.next().ok_or("--campaign needs a campaign file")?,
                ));
            }
            other if other.starts_with("--") => {
                return Err(format!("unknown argument {other:?} ({USAGE})"))
            }
            other => shards.push(PathBuf::from(other)),
        }
    }
    if shards.is_empty() {
        return Err(format!("merge: no shard folder ({USAGE})"));
    }
    Ok(MergeArguments {
        campaign,
        out: out.ok_or_else(|| format!("merge: no --out DIR ({USAGE})"))?,
        shards,
    })
}

fn arguments(args: impl Iterator<Item = String>) -> Result<Arguments, String> {
    let mut file = None;
    let mut a = Arguments {
        file: PathBuf::new(),
        out: None,
        options: RunOptions::default(),
        quiet: false,
    };
    let mut args = args;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--shard" => {
                let k = args.next().ok_or("--shard needs K/N")?;
                a.options.shard = Some(Shard::parse(&k).map_err(|e| e.to_string())?);
            }
            "--out" => a.out = Some(args.next().ok_or("--out needs a directory")?.into()),
            "--trials" => {
                let n = args.next().ok_or("--trials needs a number")?;
                let n: usize =
                    n.parse().ok().filter(|&n| n > 0).ok_or_else(|| {
                        format!("--trials {n:?}: expected a number of trials ≥ 1")
                    })?;
                a.options.trials = Some(n);
            }
            "--resume" => a.options.resume = true,
            "--quiet" => a.quiet = true,
            other if other.starts_with("--") => {
                return Err(format!("unknown argument {other:?} ({USAGE})"))
            }
            other => {
                if file.replace(PathBuf::from(other)).is_some() {
                    return Err(format!("{other:?}: one campaign file only ({USAGE})"));
                }
            }
        }
    }
    a.file = file.ok_or_else(|| format!("no campaign file ({USAGE})"))?;
    Ok(a)
}

fn campaign() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1).peekable();
    if args.peek().map(String::as_str) == Some("merge") {
        args.next();
        return merge(merge_arguments(args)?);
    }
    let Arguments {
        file,
        out,
        options,
        quiet,
    } = arguments(args)?;
    let (bytes, campaign, fleets) = load(&file)?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&campaign.name));
    let trials = options.trials.unwrap_or(campaign.trials);
    if let Some(shard) = options.shard {
        ShardManifest::new(&campaign, &file, &bytes, shard, trials).prepare(&out)?;
    }

    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden())
    } else {
        ProgressBar::new(0).with_style(ProgressStyle::with_template(
            "{bar:40} {pos}/{len} trials  {per_sec}  elapsed {elapsed}  ETA {eta}",
        )?)
    };
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let run = run_campaign(&campaign, &fleets, &out, options, &progress)?;
    bar.finish_and_clear();

    if let Some(shard) = options.shard {
        // A shard's summary would be of part of every cell: the merge
        // writes the campaign's.
        println!(
            "shard {shard}: {} trials ({} run now, {} kept from trials.csv); trials.csv and {SHARD_MANIFEST} in {}; \
             merge the shards with `campaign merge --out DIR SHARD_DIR...`",
            run.total,
            run.ran,
            run.kept,
            out.display()
        );
        return Ok(());
    }
    let report = report(&campaign, &fleets, &out, trials)?;
    println!("{}", report.markdown());
    println!(
        "{} trials ({} run now, {} kept from trials.csv); trials.csv, summary.json, summary.md and frontier.svg in {}",
        run.total,
        run.ran,
        run.kept,
        out.display()
    );
    Ok(())
}

/// A campaign file's bytes, the campaign and its fleets.
type Loaded = (Vec<u8>, Campaign, Vec<FleetSource>);

/// The campaign file's bytes, the campaign and its fleets.
fn load(file: &Path) -> Result<Loaded, Box<dyn Error>> {
    let bytes =
        std::fs::read(file).map_err(|e| format!("{}: cannot be read: {e}", file.display()))?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|e| format!("{}: cannot be read: {e}", file.display()))?;
    let campaign = Campaign::from_toml(text)
        .map_err(|e| format!("{}: {}", file.display(), error_chain(&e)))?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let fleets = campaign
        .fleet_sources(dir)
        .map_err(|e| format!("{}: {}", file.display(), error_chain(&e)))?;
    Ok((bytes, campaign, fleets))
}

/// `campaign merge`: the shards checked and merged into `out/trials.csv`,
/// then the campaign's summary as a single run writes it.
fn merge(args: MergeArguments) -> Result<(), Box<dyn Error>> {
    let shards = check_shards(&args.shards)?;
    let manifest = &shards[0].1;
    let file = args
        .campaign
        .clone()
        .unwrap_or_else(|| manifest.campaign_file.clone());
    let (bytes, campaign, fleets) = load(&file).map_err(|e| {
        if args.campaign.is_none() {
            format!("{e} (the shards' campaign file; give it with --campaign FILE if it moved)")
        } else {
            e.to_string()
        }
    })?;
    let hash = campaign_hash(&bytes);
    if hash != manifest.campaign_sha256 {
        return Err(format!(
            "{}: sha256 {}, not the shards' {}: the campaign file changed since the shards ran",
            file.display(),
            &hash[..12],
            manifest
                .campaign_sha256
                .get(..12)
                .unwrap_or(&manifest.campaign_sha256)
        )
        .into());
    }
    let merged = merge_shards(&campaign, fleets.len(), &args.shards, &args.out)?;
    let report = report(&campaign, &fleets, &args.out, manifest.trials)?;
    println!("{}", report.markdown());
    println!(
        "{} trials from {} shards; trials.csv, summary.json, summary.md and frontier.svg in {}",
        merged.trials,
        merged.shards,
        args.out.display()
    );
    Ok(())
}
