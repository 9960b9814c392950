//! A campaign run in shards, each in a process of its own, and merged
//! (extension beyond the paper; `docs/campaigns.md#shards`): the merge is
//! the single run, and every way a set of folders can fail to be the
//! shards of one campaign is refused by name.

use std::path::{Path, PathBuf};
use std::process::Command;

use ccmpc::campaign::{
    merge_shards, run_campaign, Campaign, CampaignError, FleetSource, RunOptions, Shard,
    ShardManifest,
};

// The summary and figure the `campaign` example writes after a run or a
// merge.
#[allow(dead_code)]
#[path = "../examples/common/campaign_report.rs"]
mod campaign_report;

/// Two fleets, two cells, three trials per cell of 0.6 s: 12 trials; in
/// three shards, each holds one trial of every cell.
const CAMPAIGN: &str = r#"
name = "sharded"
seed = 5
trials = 3
duration = 0.6

[[fleets]]
scenario = "SCENARIO"

[[fleets]]
random = { agents = [4, 5], sides = 5, diameter = 40.0, starts = "clustered" }

[grid]
tightening = ["paper", "bonferroni"]
"#;

const SHARDS: usize = 3;

/// The environment of a worker process: the campaign file, its output
/// folder and its shard.
const WORKER_ENV: [&str; 3] = [
    "CCMPC_TEST_SHARD_FILE",
    "CCMPC_TEST_SHARD_OUT",
    "CCMPC_TEST_SHARD",
];

/// The campaign file in `dir`, its fleet the repository's §4.4 scenario.
fn campaign_file(dir: &Path) -> PathBuf {
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml");
    let file = dir.join("campaign.toml");
    let text = CAMPAIGN.replace("SCENARIO", &scenario.display().to_string());
    std::fs::write(&file, text).unwrap();
    file
}

fn load(file: &Path) -> (Vec<u8>, Campaign, Vec<FleetSource>) {
    let bytes = std::fs::read(file).unwrap();
    let campaign = Campaign::from_toml(std::str::from_utf8(&bytes).unwrap()).unwrap();
    let fleets = campaign.fleet_sources(file.parent().unwrap()).unwrap();
    (bytes, campaign, fleets)
}

/// What `campaign FILE --out OUT --shard K/N [--resume]` does: the
/// manifest, then the shard's trials.
fn run_shard(file: &Path, out: &Path, shard: Shard, resume: bool) -> Result<(), CampaignError> {
    let (bytes, campaign, fleets) = load(file);
    ShardManifest::new(&campaign, file, &bytes, shard, campaign.trials).prepare(out)?;
    let options = RunOptions {
        shard: Some(shard),
        resume,
        ..RunOptions::default()
    };
    run_campaign(&campaign, &fleets, out, options, &|_, _| {})?;
    Ok(())
}

/// Not a test of its own: the body of the shard processes that
/// `shards_run_as_processes_and_merged_are_the_single_run` starts (this
/// test binary again, on this test alone, with [`WORKER_ENV`] set). Run
/// without that environment, it does nothing.
#[test]
#[ignore = "a worker process of shards_run_as_processes_and_merged_are_the_single_run"]
fn shard_worker() {
    let [Ok(file), Ok(out), Ok(shard)] = WORKER_ENV.map(std::env::var) else {
        return;
    };
    run_shard(
        Path::new(&file),
        Path::new(&out),
        Shard::parse(&shard).unwrap(),
        false,
    )
    .unwrap();
}

/// `trials.csv`'s lines with the timing columns (`solve_us_p50`,
/// `solve_us_p99`) emptied.
fn without_timing(csv: &str) -> Vec<String> {
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let timing: Vec<usize> = ["solve_us_p50", "solve_us_p99"]
        .map(|c| header.iter().position(|h| *h == c).unwrap())
        .into();
    csv.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            for &c in &timing {
                f[c] = "";
            }
            f.join(",")
        })
        .collect()
}

/// `summary.json` with the timing fields removed from every cell.
fn summary_without_timing(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let mut removed = 0;
    for cell in v["cells"].as_array_mut().unwrap() {
        let cell = cell.as_object_mut().unwrap();
        for field in ["solve_us_p50", "solve_us_p99"] {
            removed += usize::from(cell.remove(field).is_some());
        }
    }
    assert_eq!(
        removed,
        2 * 4,
        "the timing fields are where this test expects them"
    );
    v
}

/// `summary.md` with the solve times (the last two columns of the table
/// whose header names them) emptied.
fn markdown_without_timing(dir: &Path) -> Vec<String> {
    let mut timing_table = false;
    let mut emptied = 0;
    let lines = std::fs::read_to_string(dir.join("summary.md"))
        .unwrap()
        .lines()
        .map(|l| {
            if !l.starts_with('|') {
                timing_table = false;
                return l.to_owned();
            }
            if l.contains("solve p50") {
                timing_table = true;
                return l.to_owned();
            }
            if !timing_table || l.starts_with("|---") {
                return l.to_owned();
            }
            let cols: Vec<&str> = l.split('|').collect();
            emptied += 1;
            cols[..cols.len() - 3].join("|")
        })
        .collect();
    assert_eq!(
        emptied, 4,
        "the solve times are where this test expects them"
    );
    lines
}

/// The three shards of a campaign run as three processes, then merged:
/// the merged `trials.csv` holds the single run's rows (timing columns
/// aside) in the campaign's trial order, and `summary.json`,
/// `summary.md` (timing aside) and `frontier.svg` are the single run's
/// byte for byte. A shard resumed after losing a row runs that trial
/// alone again.
#[test]
fn shards_run_as_processes_and_merged_are_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let file = campaign_file(dir.path());
    let (_, campaign, fleets) = load(&file);
    let single = dir.path().join("single");
    run_campaign(
        &campaign,
        &fleets,
        &single,
        RunOptions::default(),
        &|_, _| {},
    )
    .unwrap();
    campaign_report::report(&campaign, &fleets, &single, campaign.trials).unwrap();

    let shard_dirs: Vec<PathBuf> = (0..SHARDS)
        .map(|k| dir.path().join(format!("shard{k}")))
        .collect();
    let workers: Vec<_> = shard_dirs
        .iter()
        .enumerate()
        .map(|(k, out)| {
            Command::new(std::env::current_exe().unwrap())
                .args(["--exact", "shards::shard_worker", "--ignored", "--quiet"])
                .env(WORKER_ENV[0], &file)
                .env(WORKER_ENV[1], out)
                .env(WORKER_ENV[2], format!("{k}/{SHARDS}"))
                .spawn()
                .unwrap()
        })
        .collect();
    for mut w in workers {
        assert!(w.wait().unwrap().success());
    }
    // The campaign's trial list: fleet, cell, trial.
    let expected: Vec<String> = (0..2)
        .flat_map(|f| {
            ["paper", "bonferroni"]
                .into_iter()
                .flat_map(move |t| (0..3).map(move |k| format!("{f} {t} {k}")))
        })
        .collect();
    // A finished shard's rows are its trials in the list's order.
    let shard_order =
        |k: usize| -> Vec<String> { expected.iter().skip(k).step_by(SHARDS).cloned().collect() };
    for (k, d) in shard_dirs.iter().enumerate() {
        let rows = std::fs::read_to_string(d.join("trials.csv")).unwrap();
        assert_eq!(trial_keys(&rows), shard_order(k), "shard {k}");
        let m = ShardManifest::read(d).unwrap();
        assert_eq!(m.shard, Shard::new(k, SHARDS).unwrap());
    }

    // Shard 1 loses its first row and is resumed: the trial is run again,
    // appended, and the finished shard's rows put back in trial order.
    let path = shard_dirs[1].join("trials.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut kept: Vec<&str> = text.lines().collect();
    kept.remove(1);
    std::fs::write(&path, kept.join("\n") + "\n").unwrap();
    run_shard(&file, &shard_dirs[1], Shard::new(1, SHARDS).unwrap(), true).unwrap();
    let resumed = std::fs::read_to_string(&path).unwrap();
    assert_eq!(trial_keys(&resumed), shard_order(1));
    assert_eq!(without_timing(&resumed), without_timing(&text));

    let merged = dir.path().join("merged");
    let run = merge_shards(&campaign, fleets.len(), &shard_dirs, &merged).unwrap();
    assert_eq!((run.trials, run.shards), (12, SHARDS));
    campaign_report::report(&campaign, &fleets, &merged, campaign.trials).unwrap();

    // Shards whose rows are in another order (shard 2's reversed) merge,
    // from an index of the rows, into the same file to the byte.
    let reordered: Vec<PathBuf> = shard_dirs
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let to = dir.path().join(format!("reordered{k}"));
            copy_dir(d, &to);
            to
        })
        .collect();
    edit_rows(&reordered[2], |lines| lines[1..].reverse());
    let indexed = dir.path().join("indexed");
    merge_shards(&campaign, fleets.len(), &reordered, &indexed).unwrap();
    assert_eq!(
        std::fs::read(indexed.join("trials.csv")).unwrap(),
        std::fs::read(merged.join("trials.csv")).unwrap()
    );

    let single_rows = without_timing(&std::fs::read_to_string(single.join("trials.csv")).unwrap());
    let merged_rows = without_timing(&std::fs::read_to_string(merged.join("trials.csv")).unwrap());
    let mut sorted = single_rows.clone();
    sorted[1..].sort();
    let mut merged_sorted = merged_rows.clone();
    merged_sorted[1..].sort();
    assert_eq!(merged_sorted, sorted, "the same rows");
    // In the trial order.
    assert_eq!(
        trial_keys(&std::fs::read_to_string(merged.join("trials.csv")).unwrap()),
        expected
    );
    assert_eq!(
        summary_without_timing(&merged),
        summary_without_timing(&single)
    );
    assert_eq!(
        markdown_without_timing(&merged),
        markdown_without_timing(&single)
    );
    assert_eq!(
        std::fs::read(merged.join("frontier.svg")).unwrap(),
        std::fs::read(single.join("frontier.svg")).unwrap()
    );
}

/// The trials of a `trials.csv`'s rows, in file order, as `fleet
/// tightening trial`.
fn trial_keys(csv: &str) -> Vec<String> {
    csv.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!("{} {} {}", f[0], f[1], f[6])
        })
        .collect()
}

/// A copy of the folder `from` as `to`.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// `dir/shard.json` with `edit` applied.
fn edit_manifest(dir: &Path, edit: impl FnOnce(&mut ShardManifest)) {
    let mut m = ShardManifest::read(dir).unwrap();
    edit(&mut m);
    std::fs::write(
        dir.join("shard.json"),
        serde_json::to_string_pretty(&m).unwrap(),
    )
    .unwrap();
}

/// `dir/trials.csv` with `edit` applied to its lines.
fn edit_rows(dir: &Path, edit: impl FnOnce(&mut Vec<String>)) {
    let path = dir.join("trials.csv");
    let mut lines: Vec<String> = std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    edit(&mut lines);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
}

/// Every set of folders that is not the shards of one campaign, and every
/// shard file that is not its shard's trials, is refused, naming the
/// folder or file (and line) and the reason; and a shard's folder refuses
/// another run.
#[test]
fn every_merge_that_is_not_of_one_campaign_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = campaign_file(dir.path());
    let (_, campaign, fleets) = load(&file);
    let good: Vec<PathBuf> = (0..SHARDS)
        .map(|k| {
            let d = dir.path().join(format!("good{k}"));
            run_shard(&file, &d, Shard::new(k, SHARDS).unwrap(), false).unwrap();
            d
        })
        .collect();
    let shown = |p: &Path| p.display().to_string();
    let merge = |dirs: &[PathBuf], out: &str| {
        merge_shards(&campaign, fleets.len(), dirs, &dir.path().join(out))
            .unwrap_err()
            .to_string()
    };
    // A broken copy of shard `k`.
    let broken = |name: &str, k: usize| -> (Vec<PathBuf>, PathBuf) {
        let d = dir.path().join(name);
        copy_dir(&good[k], &d);
        let mut dirs = good.clone();
        dirs[k] = d.clone();
        (dirs, d)
    };

    assert_eq!(
        merge(&good[..2], "o1"),
        format!(
            "{}: the shards of this campaign are 3; missing: 2/3",
            shown(&good[0])
        )
    );
    assert_eq!(
        merge(
            &[
                good[0].clone(),
                good[1].clone(),
                good[1].clone(),
                good[2].clone()
            ],
            "o2"
        ),
        format!(
            "{}: shard 1/3 given twice: also {}",
            shown(&good[1]),
            shown(&good[1])
        )
    );
    let plain = dir.path().join("plain");
    std::fs::create_dir_all(&plain).unwrap();
    assert_eq!(
        merge(&[good[0].clone(), plain.clone()], "o3"),
        format!(
            "{}: not there: the folder is not that of a `--shard` run",
            shown(&plain.join("shard.json"))
        )
    );
    let (dirs, d) = broken("other_campaign", 2);
    edit_manifest(&d, |m| {
        m.campaign_sha256 = "ab".repeat(32);
        m.campaign = "another".to_owned();
    });
    let hash = ShardManifest::read(&good[0]).unwrap().campaign_sha256;
    assert_eq!(
        merge(&dirs, "o4"),
        format!(
            "{}: of another campaign (\"another\", sha256 abababababab) than {} (\"sharded\", sha256 {})",
            shown(&d),
            shown(&good[0]),
            &hash[..12]
        )
    );
    let (dirs, d) = broken("other_count", 2);
    edit_manifest(&d, |m| m.shard = Shard::new(2, 4).unwrap());
    assert_eq!(
        merge(&dirs, "o5"),
        format!(
            "{}: shard 2/4 of a run in 4 shards, not 3 as {}",
            shown(&d),
            shown(&good[0])
        )
    );
    let (dirs, d) = broken("other_trials", 1);
    edit_manifest(&d, |m| m.trials = 4);
    assert_eq!(
        merge(&dirs, "o6"),
        format!(
            "{}: 4 trials per cell, not 3 as {}",
            shown(&d),
            shown(&good[0])
        )
    );
    let (dirs, d) = broken("other_version", 1);
    edit_manifest(&d, |m| m.crate_version = "0.0.9".to_owned());
    assert_eq!(
        merge(&dirs, "o7"),
        format!(
            "{}: run by ccmpc 0.0.9, not 0.1.0 as {}",
            shown(&d),
            shown(&good[0])
        )
    );

    let first_row = |k: usize| -> String {
        std::fs::read_to_string(good[k].join("trials.csv"))
            .unwrap()
            .lines()
            .nth(1)
            .unwrap()
            .to_owned()
    };
    // A row's trial as the messages name it (rows are in the order the
    // trials finished).
    let what = |row: &str| {
        let f: Vec<&str> = row.split(',').collect();
        format!(
            "fleet {}, policy {} / shift_previous_plan / paper, trial {}",
            f[0], f[1], f[6]
        )
    };
    let (dirs, d) = broken("twice", 0);
    edit_rows(&d, |l| l.push(l[1].clone()));
    assert_eq!(
        merge(&dirs, "o8"),
        format!(
            "{}, line 6: the trial ({}) a second time: also line 2",
            shown(&d.join("trials.csv")),
            what(&first_row(0))
        )
    );
    let (dirs, d) = broken("foreign", 0);
    edit_rows(&d, |l| l.push(first_row(1)));
    assert_eq!(
        merge(&dirs, "o9"),
        format!(
            "{}, line 6: the trial ({}) is of shard 1/3, not of this folder's shard 0/3",
            shown(&d.join("trials.csv")),
            what(&first_row(1))
        )
    );
    let (dirs, d) = broken("not_this_campaign", 0);
    let mut f: Vec<String> = first_row(0).split(',').map(str::to_owned).collect();
    f[6] = "99".to_owned();
    let foreign = f.join(",");
    edit_rows(&d, |l| l.push(foreign.clone()));
    assert_eq!(
        merge(&dirs, "o10"),
        format!(
            "{}, line 6: a trial of another campaign: {}",
            shown(&d.join("trials.csv")),
            what(&foreign)
        )
    );
    let (dirs, d) = broken("lacking", 0);
    edit_rows(&d, |l| {
        l.remove(1);
    });
    let lost = first_row(0);
    let lost: Vec<&str> = lost.split(',').collect();
    assert_eq!(
        merge(&dirs, "o11"),
        format!(
            "{}: shard 0/3 lacks 1 of its 4 trials (the first: fleet {}, policy {} / shift_previous_plan / paper, trial {}): run it again with --resume",
            shown(&d),
            lost[0],
            lost[1],
            lost[6]
        )
    );
    let out = dir.path().join("taken");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("trials.csv"), "").unwrap();
    assert_eq!(
        merge(&good, "taken"),
        format!(
            "{}: already exists: merge into a new folder",
            shown(&out.join("trials.csv"))
        )
    );
    assert_eq!(
        merge(&good, good[0].file_name().unwrap().to_str().unwrap()),
        format!(
            "{}: already exists: merge into a new folder",
            shown(&good[0].join("trials.csv"))
        )
    );
    // Nothing was left in the refused outputs.
    for k in 1..=11 {
        assert!(!dir.path().join(format!("o{k}")).join("trials.csv").exists());
    }

    // A shard's folder refuses another shard, and an unsharded run's
    // folder refuses a shard.
    let e = run_shard(&file, &good[1], Shard::new(0, SHARDS).unwrap(), true)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "{}: of shard 1/3 of campaign \"sharded\" (sha256 {}, 3 trials per cell, ccmpc 0.1.0); this run differs in the shard: choose another folder",
            shown(&good[1].join("shard.json")),
            &hash[..12]
        )
    );
    let single = dir.path().join("single");
    run_campaign(
        &campaign,
        &fleets,
        &single,
        RunOptions::default(),
        &|_, _| {},
    )
    .unwrap();
    let e = run_shard(&file, &single, Shard::new(0, SHARDS).unwrap(), true)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "{}: belongs to a run without --shard: choose another folder",
            shown(&single.join("trials.csv"))
        )
    );
}

/// `K/N` read and checked; the assignment by index modulo `N`, and each
/// shard's share of a list, by hand.
#[test]
fn shards_are_read_and_assign_every_index_once() {
    assert_eq!(Shard::parse("2/5").unwrap(), Shard::new(2, 5).unwrap());
    assert_eq!(Shard::parse("2/5").unwrap().to_string(), "2/5");
    for bad in ["5/5", "0/0", "1", "a/3", "-1/3", "1/3/4", ""] {
        assert_eq!(
            Shard::parse(bad).unwrap_err().to_string(),
            format!(
                "--shard = {}: expected K/N with 0 ≤ K < N (shard K of N, counted from 0)",
                bad
            ),
            "{bad:?}"
        );
    }
    let shards: Vec<Shard> = (0..4).map(|k| Shard::new(k, 4).unwrap()).collect();
    for i in 0..23 {
        let holders: Vec<usize> = (0..4).filter(|&k| shards[k].holds(i)).collect();
        assert_eq!(holders, [i % 4]);
    }
    // 23 = 4 · 5 + 3: shards 0 to 2 hold 6, shard 3 holds 5.
    let lens: Vec<usize> = shards.iter().map(|s| s.len_of(23)).collect();
    assert_eq!(lens, [6, 6, 6, 5]);
    assert_eq!(Shard::new(0, 1).unwrap().len_of(23), 23);
}

/// `campaigns/slurm.sh` under a stand-in for Slurm (an `sbatch` that
/// records what it is given, the environment of an array task) and a
/// stand-in for the campaign binary (which records its arguments): task K
/// of 3 runs shard K/3 into `OUT/shard-K`, resumable, on the task's cores;
/// task 0 alone submits the merge of the three shards, after every task of
/// the array; an array not numbered from 0 is refused.
#[test]
fn the_slurm_recipe_runs_each_shard_and_submits_the_merge() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let recorder = |name: &str, log: &str| {
        let path = bin.join(name);
        std::fs::write(
            &path,
            format!(
                "#!/bin/sh\nprintf '%s\\n' \"RAYON_NUM_THREADS=$RAYON_NUM_THREADS\" \"$@\" >> '{}'\n",
                dir.path().join(log).display()
            ),
        )
        .unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        path
    };
    recorder("sbatch", "sbatch.log");
    let campaign_bin = recorder("campaign", "campaign.log");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/slurm.sh");
    let task = |k: usize, min: usize| {
        Command::new("sh")
            .arg(&script)
            .args(["c.toml", "out/c"])
            .current_dir(dir.path())
            .env(
                "PATH",
                format!("{}:{}", bin.display(), std::env::var("PATH").unwrap()),
            )
            .env("CCMPC_CAMPAIGN", &campaign_bin)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .env("SLURM_ARRAY_TASK_MIN", min.to_string())
            .env("SLURM_ARRAY_TASK_MAX", (min + 2).to_string())
            .env("SLURM_ARRAY_JOB_ID", "77")
            .env("SLURM_CPUS_PER_TASK", "2")
            .output()
            .unwrap()
    };
    let log = |name: &str| {
        let text = std::fs::read_to_string(dir.path().join(name)).unwrap_or_default();
        std::fs::remove_file(dir.path().join(name)).ok();
        text.lines().map(str::to_owned).collect::<Vec<_>>()
    };
    for k in 0..3 {
        let out = task(k, 0);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(
            log("campaign.log"),
            [
                "RAYON_NUM_THREADS=2".to_owned(),
                "c.toml".to_owned(),
                "--out".to_owned(),
                format!("out/c/shard-{k}"),
                "--shard".to_owned(),
                format!("{k}/3"),
                "--resume".to_owned(),
                "--quiet".to_owned(),
            ]
        );
        let sbatch = log("sbatch.log");
        if k > 0 {
            assert!(sbatch.is_empty(), "task {k}: {sbatch:?}");
            continue;
        }
        let wrap = format!(
            "--wrap='{b}' merge --out 'out/c/merged' 'out/c/shard-0' 'out/c/shard-1' 'out/c/shard-2'",
            b = campaign_bin.display()
        );
        assert_eq!(
            sbatch,
            [
                "RAYON_NUM_THREADS=2",
                "--job-name=ccmpc-merge",
                "--dependency=afterok:77",
                "--output=ccmpc-%j-merge.out",
                &wrap
            ]
        );
        // What the merge job runs.
        let ran = Command::new("sh")
            .args(["-c", wrap.strip_prefix("--wrap=").unwrap()])
            .env("RAYON_NUM_THREADS", "1")
            .status()
            .unwrap();
        assert!(ran.success());
        assert_eq!(
            log("campaign.log")[1..],
            [
                "merge",
                "--out",
                "out/c/merged",
                "out/c/shard-0",
                "out/c/shard-1",
                "out/c/shard-2"
            ]
        );
    }
    let out = task(1, 1);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&out.stderr),
        "error: the array's indices must be 0 to N - 1 (--array=0-2)\n"
    );
    assert!(log("campaign.log").is_empty());
}
