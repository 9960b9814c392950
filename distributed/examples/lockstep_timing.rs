//! The wall time of a scenario's run over processes in `lockstep` against
//! the same run in one process (issue target: at most twice the in-process
//! time plus 1 s of start-up).
//!
//! ```sh
//! cargo build --release --manifest-path distributed/Cargo.toml --bins --examples
//! cargo run --release --manifest-path distributed/Cargo.toml --example lockstep_timing -- \
//!     [--scenario scenarios/paper.toml] [--repeat 3] [--out out/lockstep-timing]
//! ```
//!
//! Each repetition runs `ccmpc::experiment::run_with` in this process
//! (writing `trajectory.csv` through a `CsvSink`), then the `fleet` binary
//! (one process per agent; it also draws the figures), and prints both wall
//! times; then the smallest of each and their ratio.

use std::path::PathBuf;
use std::process::{Command, ExitCode};
use std::time::Instant;

use ccmpc::experiment::{load_scenario, run_with, CsvSink};
use ccmpc_distributed::binary_beside_exe;

fn main() -> ExitCode {
    match timing() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn timing() -> Result<(), String> {
    let mut scenario = PathBuf::from("scenarios/paper.toml");
    let mut out = PathBuf::from("out/lockstep-timing");
    let mut repeat = 3usize;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--scenario" => scenario = PathBuf::from(value()?),
            "--out" => out = PathBuf::from(value()?),
            "--repeat" => {
                let v = value()?;
                repeat = v
                    .parse()
                    .ok()
                    .filter(|&r| r > 0)
                    .ok_or_else(|| format!("--repeat {v}: expected a count > 0"))?;
            }
            other => {
                return Err(format!(
                    "unknown argument {other:?} (use --scenario FILE, --repeat N, --out DIR)"
                ))
            }
        }
    }
    let fleet = binary_beside_exe("fleet").map_err(|e| e.to_string())?;
    let s = load_scenario(&scenario).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (mut one, mut many) = (f64::INFINITY, f64::INFINITY);
    for r in 0..repeat {
        let path = out.join("in-process.csv");
        let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let started = Instant::now();
        let mut csv = CsvSink::new(std::io::BufWriter::new(file)).map_err(|e| e.to_string())?;
        run_with(&s, &mut csv).map_err(|e| e.to_string())?;
        csv.finish().map_err(|e| e.to_string())?;
        let t_one = started.elapsed().as_secs_f64();
        let started = Instant::now();
        let status = Command::new(&fleet)
            .arg("--scenario")
            .arg(&scenario)
            .arg("--out")
            .arg(out.join("fleet"))
            .stdout(std::process::Stdio::null())
            .status()
            .map_err(|e| format!("{}: {e}", fleet.display()))?;
        let t_many = started.elapsed().as_secs_f64();
        if !status.success() {
            return Err(format!("fleet ended with {status}"));
        }
        println!("run {r}: in one process {t_one:.3} s, over processes {t_many:.3} s");
        (one, many) = (one.min(t_one), many.min(t_many));
    }
    println!(
        "smallest: in one process {one:.3} s, over processes {many:.3} s; target 2 × {one:.3} + 1 = {:.3} s: {}",
        2.0 * one + 1.0,
        if many <= 2.0 * one + 1.0 { "met" } else { "not met" }
    );
    Ok(())
}
