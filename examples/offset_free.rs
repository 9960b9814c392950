//! The §4.4 gust under the disturbance policies (extension beyond the
//! paper, `ccmpc::ext_offset_free`): each agent's gust offset, the mean of
//! position − centre over a window of the gust, noise-free and seeded, and
//! the stationary offset of a gust held from 12 s to 60 s (mean over
//! 50–60 s), with the paper's input map and the exact tilt
//! (`ccmpc::ext_input_map`), for the §4.4 gust and stronger ones. Prints the
//! markdown tables of `docs/offset_free.md`.
//!
//! ```sh
//! cargo run --release --example offset_free
//! ```
use ccmpc::experiment::{run, RunResult, Scenario};
use ccmpc::ext_input_map::InputMap;
use ccmpc::ext_offset_free::DisturbancePolicy;

/// ‖mean(position − centre)‖ of each agent over `from ≤ t < to`.
fn offsets(r: &RunResult, from: f64, to: f64) -> Vec<f64> {
    (0..r.summary.agents)
        .map(|agent| {
            let sel: Vec<_> = r
                .rows
                .iter()
                .filter(|row| row.agent == agent && row.t >= from - 1e-9 && row.t < to - 1e-9)
                .collect();
            let n = sel.len() as f64;
            let dx = sel.iter().map(|r| r.state[0] - r.centre[0]).sum::<f64>() / n;
            let dy = sel.iter().map(|r| r.state[2] - r.centre[1]).sum::<f64>() / n;
            dx.hypot(dy)
        })
        .collect()
}

fn list(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One row of the gust table: `policy` under `map` with the §4.4 gust's
/// mean scaled by `scale`, noise-free or seeded.
fn gust_row(
    policy: DisturbancePolicy,
    map: InputMap,
    scale: f64,
    noise: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut s = Scenario::default();
    s.noise.enabled = noise;
    s.controller.disturbance = policy;
    s.controller.input_map = map;
    s.gust.mu_d = s.gust.mu_d.iter().map(|m| m * scale).collect();
    let r = run(&s)?;
    let from = match (policy, map) {
        (DisturbancePolicy::Estimated, InputMap::Linear) => 17.0,
        (DisturbancePolicy::Estimated, InputMap::ExactTilt) => 19.0,
        _ => 16.0,
    };
    let o = offsets(&r, from, 20.0);
    let max = o.iter().copied().fold(0.0, f64::max);
    s.timing.duration = 60.0;
    s.gust.end = 60.0;
    let long = run(&s)?;
    println!(
        "| {policy} | {map} | {scale} | {} | {from}–20 | {} | {max:.3} | {} | {:.2} | {} |",
        if noise { "seeded" } else { "off" },
        list(&o),
        r.summary.infeasible_steps,
        r.summary.alpha,
        list(&offsets(&long, 50.0, 60.0)),
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("| disturbance | input map | gust × | noise | window s | gust offset per agent m | max m | infeasible QPs | α | offset, gust held to 60 s (50–60 s) per agent m |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for policy in [
        DisturbancePolicy::Paper,
        DisturbancePolicy::Feedforward,
        DisturbancePolicy::Estimated,
    ] {
        for noise in [false, true] {
            gust_row(policy, InputMap::Linear, 1.0, noise)?;
        }
    }
    for (policy, map, scale, noise) in [
        (DisturbancePolicy::Feedforward, InputMap::Linear, 2.0, false),
        (
            DisturbancePolicy::Feedforward,
            InputMap::ExactTilt,
            1.0,
            false,
        ),
        (
            DisturbancePolicy::Feedforward,
            InputMap::ExactTilt,
            1.0,
            true,
        ),
        (
            DisturbancePolicy::Feedforward,
            InputMap::ExactTilt,
            2.0,
            false,
        ),
        (
            DisturbancePolicy::Feedforward,
            InputMap::ExactTilt,
            2.5,
            false,
        ),
        (
            DisturbancePolicy::Estimated,
            InputMap::ExactTilt,
            1.0,
            false,
        ),
        (DisturbancePolicy::Estimated, InputMap::ExactTilt, 1.0, true),
    ] {
        gust_row(policy, map, scale, noise)?;
    }
    println!();
    println!("| estimated: Q_d (0.2 s observer) | Σ_w (m/s²)²/s | Q_d (1 ms observer) | noise | gust offset 17–20 s, max m | infeasible QPs |");
    println!("|---|---|---|---|---|---|");
    for (q_pred, walk, q_fast) in [
        (0.01, 1e-6, 1e3),
        (10.0, 1e-6, 1e3),
        (0.01, 1e-4, 1e3),
        (10.0, 1e-2, 1e3),
        (0.01, 1e-6, 10.0),
    ] {
        for noise in [false, true] {
            let mut s = Scenario::default();
            s.noise.enabled = noise;
            s.controller.disturbance = DisturbancePolicy::Estimated;
            s.controller.prediction_disturbance_lqe_Q = vec![q_pred; 2];
            s.controller.disturbance_walk = vec![walk; 2];
            s.controller.fast_disturbance_lqe_Q = vec![q_fast; 2];
            let r = run(&s)?;
            let max = offsets(&r, 17.0, 20.0).into_iter().fold(0.0, f64::max);
            println!(
                "| {q_pred} | {walk:e} | {q_fast} | {} | {max:.3} | {} |",
                if noise { "seeded" } else { "off" },
                r.summary.infeasible_steps,
            );
        }
    }
    Ok(())
}
