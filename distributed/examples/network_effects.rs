//! What the network does to the method: the §4.4 scenario and the
//! twelve-agent fleet (`scenarios/square12.toml`) run by `fleet` in
//! `deadline` mode under injected latency 0 / 20 / 100 ms (jitter half the
//! latency) and loss 0 / 10 / 30 %, with a deadline of 50 ms; per run, the
//! share of rounds whose cells overlap, the smallest distance between
//! agents, the inner steps with a true position outside its own cell, the
//! QP outcomes and the ages of the estimates used.
//!
//! ```sh
//! cargo build --release --manifest-path distributed/Cargo.toml --bins --examples
//! cargo run --release --manifest-path distributed/Cargo.toml --example network_effects -- \
//!     --out out/network-effects [--duration S] [--time-scale X]
//! ```
//!
//! Writes each run's output under `DIR/<scenario>-l<ms>-p<percent>/` and the
//! table to `DIR/table.md` (and stdout). The `fleet` binary must be built
//! beside the example (the first command).

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use ccmpc::experiment::Summary;
use ccmpc_distributed::{binary_beside_exe, NetworkReport};

struct Arguments {
    out: PathBuf,
    duration: f64,
    time_scale: f64,
}

fn arguments() -> Result<Arguments, String> {
    let mut a = Arguments {
        out: PathBuf::from("out/network-effects"),
        duration: 30.0,
        time_scale: 1.0,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{flag} needs a value"));
        let number = |v: String| {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{flag} {v}: expected a number > 0"))
        };
        match flag.as_str() {
            "--out" => a.out = PathBuf::from(value()?),
            "--duration" => a.duration = number(value()?)?,
            "--time-scale" => a.time_scale = number(value()?)?,
            other => {
                return Err(format!(
                    "unknown argument {other:?} (use --out DIR, --duration S, --time-scale X)"
                ))
            }
        }
    }
    Ok(a)
}

fn read<T: for<'de> serde::Deserialize<'de>>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn main() -> ExitCode {
    match effects() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn effects() -> Result<(), String> {
    let args = arguments()?;
    let fleet = binary_beside_exe("fleet").map_err(|e| e.to_string())?;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let mut table = String::from(
        "| scenario | latency ms | loss % | rounds with overlapping cells | largest overlap m² \
         | min distance m | inner steps outside own cell | QP outcomes | mean age (steps) \
         | current share | max lag s |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for name in ["paper", "square12"] {
        let text = std::fs::read_to_string(repo.join(format!("scenarios/{name}.toml")))
            .map_err(|e| format!("scenarios/{name}.toml: {e}"))?;
        for latency_ms in [0u32, 20, 100] {
            for loss_percent in [0u32, 10, 30] {
                let latency = f64::from(latency_ms) / 1000.0;
                let run = format!("{name}-l{latency_ms}-p{loss_percent}");
                let file = args.out.join(format!("{run}.toml"));
                let section = format!(
                    "\n[network]\nmode = \"deadline\"\ndeadline = 0.05\nlatency = {latency}\n\
                     jitter = {}\nloss = {}\nseed = 1\ntime_scale = {}\n",
                    latency / 2.0,
                    f64::from(loss_percent) / 100.0,
                    args.time_scale
                );
                std::fs::write(&file, format!("{text}{section}"))
                    .map_err(|e| format!("{}: {e}", file.display()))?;
                let out = args.out.join(&run);
                eprintln!("{run} …");
                let status = Command::new(&fleet)
                    .arg("--scenario")
                    .arg(&file)
                    .arg("--out")
                    .arg(&out)
                    .args(["--duration", &args.duration.to_string()])
                    .status()
                    .map_err(|e| format!("{}: {e}", fleet.display()))?;
                let summary: Summary = read(&out.join("summary.json"))?;
                let report: NetworkReport = read(&out.join("network.json"))?;
                let outcomes: Vec<String> = summary
                    .status_counts
                    .iter()
                    .map(|(label, count)| format!("{label} {count}"))
                    .collect();
                let stopped = if status.success() {
                    String::new()
                } else {
                    format!(" (stopped: {status})")
                };
                table += &format!(
                    "| {name}{stopped} | {latency_ms} | {loss_percent} | {} of {} | {:.3} | {:.3} \
                     | {} | {} | {:.2} | {:.2} | {:.3} |\n",
                    report.rounds_with_overlap,
                    report.rounds,
                    report.largest_overlap_m2,
                    summary.min_inter_agent_distance,
                    summary.inner_steps_outside_cell,
                    outcomes.join(", "),
                    report.mean_age_steps,
                    report.current_share,
                    report.max_lag_s,
                );
            }
        }
    }
    let path = args.out.join("table.md");
    std::fs::write(&path, &table).map_err(|e| format!("{}: {e}", path.display()))?;
    print!("{table}");
    Ok(())
}
