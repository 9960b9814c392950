//! The effect of the two choices the paper leaves open
//! (`docs/errata.md#e10`, `docs/errata.md#e14`) on the §4.4 run: how `μ_ε`
//! is obtained and which objective point is tracked; and, as extensions
//! beyond the paper, the offset-free disturbance policies
//! (`ccmpc::ext_offset_free`). Prints the markdown table of `docs/reproduction.md`.
//!
//! ```sh
//! cargo run --release --example policies
//! ```
use ccmpc::experiment::{run, MuEpsPolicy, Scenario, TargetPolicy};
use ccmpc::ext_offset_free::DisturbancePolicy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("| disturbance | μ_ε policy | target | noise | agent 2 gust offset (x, y) m | mean ‖offset‖ (4 agents) m | agent 2 recovered distance m | infeasible QPs | estimates outside W |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut cases = Vec::new();
    for mu in [
        MuEpsPolicy::Propagated,
        MuEpsPolicy::FastObserverSteadyState,
        MuEpsPolicy::Zero,
    ] {
        for target in [TargetPolicy::Paper, TargetPolicy::WindCompensated] {
            cases.push((DisturbancePolicy::Paper, mu, target));
        }
    }
    // The extensions compute their own target (a steady state).
    for d in [DisturbancePolicy::Feedforward, DisturbancePolicy::Estimated] {
        cases.push((d, MuEpsPolicy::Propagated, TargetPolicy::Paper));
    }
    for (disturbance, mu, target) in cases {
        let target_label = if disturbance.is_offset_free() {
            "steady state".to_owned()
        } else {
            format!("{target:?}")
        };
        {
            for noise in [false, true] {
                let mut s = Scenario::default();
                s.noise.enabled = noise;
                s.controller.mu_eps = mu;
                s.controller.target = target;
                s.controller.disturbance = disturbance;
                let r = run(&s)?;
                let a2 = &r.summary.per_agent[1];
                let off = a2.gust_offset.unwrap_or([f64::NAN; 2]);
                let mean: f64 = r
                    .summary
                    .per_agent
                    .iter()
                    .filter_map(|a| a.gust_offset_norm)
                    .sum::<f64>()
                    / r.summary.agents as f64;
                let outside: usize = r
                    .summary
                    .per_agent
                    .iter()
                    .map(|a| a.outer_steps_estimate_outside_region)
                    .sum();
                println!(
                    "| {disturbance} | {mu:?} | {target_label} | {} | ({:+.3}, {:+.3}) | {mean:.3} | {:.3} | {} | {outside} |",
                    if noise { "seeded" } else { "off" },
                    off[0],
                    off[1],
                    a2.recovered_distance.unwrap_or(f64::NAN),
                    r.summary.infeasible_steps,
                );
            }
        }
    }
    Ok(())
}
