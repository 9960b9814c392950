//! What the runner (`examples/four_uav.rs`) relies on, tested through the
//! library functions it calls: a run that must stop
//! keeps what it computed, the output folder is checked before the run and
//! written atomically, and errors read as one line for people.

use std::path::Path;

use ccmpc::experiment::{
    error_chain, load_scenario, run, ExperimentError, OutputDir, RunResult, Scenario,
};

/// A fresh, empty folder under the system's temporary directory for one
/// test, removed when the guard is dropped, also when the test panics.
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("ccmpc-runner-{name}-"))
        .tempdir()
        .unwrap()
}

fn stopped_run() -> (ExperimentError, RunResult) {
    match run(&crate::common::tilting()) {
        Err(e @ ExperimentError::Stopped { .. }) => {
            let ExperimentError::Stopped { partial, .. } = &e else {
                unreachable!()
            };
            let partial = (**partial).clone();
            (e, partial)
        }
        other => panic!("expected a stopped run, got {other:?}"),
    }
}

/// Item 2: the tilt guard stops the run; the rows, fine samples and a
/// summary up to then are kept, and the summary says why, when and which
/// agent.
#[test]
fn a_run_that_must_stop_keeps_what_it_computed() {
    let (err, partial) = stopped_run();
    let stop = partial
        .summary
        .stopped
        .clone()
        .expect("the summary says it stopped");
    assert!(stop.reason.contains("thrust law undefined"), "{stop:?}");
    assert!(stop.agent.is_some());
    assert!(stop.t > 0.0 && stop.t < 2.0, "{stop:?}");
    let n = partial.summary.agents;
    assert!(!partial.rows.is_empty());
    assert_eq!(partial.rows.len(), n * partial.summary.outer_steps);
    assert!(partial.rows.iter().all(|r| r.t <= stop.t));
    assert!(partial.fine.iter().all(|f| !f.is_empty()));
    let chain = error_chain(&err);
    assert!(chain.starts_with("the run stopped at t = "), "{chain}");
    assert!(chain.contains("thrust law undefined"), "{chain}");
    // summary.json carries it.
    let json: serde_json::Value = serde_json::to_value(&partial.summary).unwrap();
    assert_eq!(json["stopped"]["reason"], stop.reason.as_str());
}

/// A complete run says `"stopped": null`.
#[test]
fn a_complete_run_has_no_stop() {
    let mut s = Scenario::default();
    s.timing.duration = 0.4;
    let r = run(&s).unwrap();
    assert_eq!(r.summary.stopped, None);
    let json: serde_json::Value = serde_json::to_value(&r.summary).unwrap();
    assert!(json["stopped"].is_null());
    assert!(json.as_object().unwrap().contains_key("stopped"));
}

/// Item 2: a stopped run's outputs are written like a complete one's.
#[test]
fn a_stopped_run_writes_its_outputs() {
    let (_, partial) = stopped_run();
    let tmp = scratch("stopped");
    let dir = tmp.path();
    let out = dir.join("out");
    let staged = OutputDir::prepare(&out).unwrap();
    staged.write_run(&partial).unwrap();
    let written = staged.commit().unwrap();
    assert_eq!(written, out);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + partial.rows.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(json["stopped"]["t"].is_number());
}

/// Item 2: outputs are staged beside `--out` and appear together; a run
/// whose writing fails before the end leaves the old folder as it was and
/// no staging folder behind.
#[test]
fn outputs_replace_the_old_folder_at_once_or_not_at_all() {
    let tmp = scratch("atomic");
    let dir = tmp.path();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("fig2.svg"), "old").unwrap();
    std::fs::write(out.join("stale.txt"), "old").unwrap();
    {
        let staged = OutputDir::prepare(&out).unwrap();
        assert_ne!(staged.path(), out.as_path());
        assert_eq!(staged.path().parent(), Some(dir));
        std::fs::write(staged.file("trajectory.csv"), "new").unwrap();
        // Dropped without commit: a failure.
    }
    assert_eq!(
        std::fs::read_to_string(out.join("fig2.svg")).unwrap(),
        "old"
    );
    assert!(!out.join("trajectory.csv").exists());
    assert_eq!(entries(dir), vec!["out".to_owned()]);

    let staged = OutputDir::prepare(&out).unwrap();
    std::fs::write(staged.file("fig2.svg"), "new").unwrap();
    staged.commit().unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("fig2.svg")).unwrap(),
        "new"
    );
    assert!(
        !out.join("stale.txt").exists(),
        "the old folder is replaced"
    );
    assert_eq!(entries(dir), vec!["out".to_owned()]);
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

/// Item 3: an `--out` that cannot be created is refused before any
/// simulation, naming the path (it used to fail after the run with
/// `Os { code: 20, kind: NotADirectory }`).
#[test]
fn an_output_folder_that_cannot_be_created_is_refused_naming_it() {
    let tmp = scratch("refused");
    let dir = tmp.path();
    let file = dir.join("a_file");
    std::fs::write(&file, "x").unwrap();
    for out in [file.join("out"), file.clone()] {
        let err = OutputDir::prepare(&out).unwrap_err();
        let msg = error_chain(&err);
        assert!(msg.contains(&out.display().to_string()), "{msg}");
        assert!(
            msg.contains("is a file") || msg.contains("is not a folder"),
            "{msg}"
        );
    }
    assert_eq!(entries(dir), vec!["a_file".to_owned()]);
    let msg = error_chain(&OutputDir::prepare(&dir.join("..")).unwrap_err());
    assert!(msg.contains("names no folder"), "{msg}");
}

/// Item 4: a scenario error reads `FILE: field = value: expected …`; a TOML
/// syntax error keeps its line and column; a missing file names itself.
#[test]
fn scenario_errors_read_as_one_line_prefixed_with_the_file() {
    let tmp = scratch("load");
    let dir = tmp.path();
    let bad = dir.join("x.toml");
    std::fs::write(&bad, "[controller]\nP = 1.5\n").unwrap();
    let err = load_scenario(&bad).unwrap_err();
    assert_eq!(
        error_chain(&err),
        format!(
            "{}: controller.P = 1.5: expected a probability in (0, 1)",
            bad.display()
        )
    );
    std::fs::write(&bad, "[controller]\nP = = 1\n").unwrap();
    let msg = error_chain(&load_scenario(&bad).unwrap_err());
    assert!(msg.starts_with(&format!("{}: ", bad.display())), "{msg}");
    assert!(msg.contains("line 2, column 5: "), "{msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
    let missing = dir.join("missing.toml");
    let msg = error_chain(&load_scenario(&missing).unwrap_err());
    assert!(
        msg.starts_with(&format!("{}: ", missing.display())),
        "{msg}"
    );
    assert!(
        load_scenario(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml"))
            .is_ok_and(|s| s == Scenario::default())
    );
}

/// Item 4: a chain whose messages already contain their source's message
/// prints each once.
#[test]
fn the_error_chain_prints_each_message_once() {
    let (err, _) = stopped_run();
    let chain = error_chain(&err);
    assert_eq!(chain.matches("thrust law undefined").count(), 1, "{chain}");
}

/// The programs' shared command-line code (`examples/common/cli.rs`).
#[path = "../examples/common/cli.rs"]
mod cli;

/// A write to a closed pipe (`four_uav | head -1`) ends a program quietly;
/// every other write error stays an error, and the exit codes are the
/// documented ones (1: nothing written, 2: stopped with partial outputs).
#[test]
fn a_closed_pipe_ends_quietly_and_other_errors_stay() {
    use std::io::{Error, ErrorKind};
    assert!(cli::quiet_broken_pipe(Err(Error::from(ErrorKind::BrokenPipe))).is_ok());
    let other = cli::quiet_broken_pipe(Err(Error::from(ErrorKind::PermissionDenied)));
    assert_eq!(other.unwrap_err().kind(), ErrorKind::PermissionDenied);
    assert!(cli::quiet_broken_pipe(Ok(())).is_ok());
    assert_eq!((cli::EXIT_ERROR, cli::EXIT_STOPPED), (1, 2));
}
