//! Runs a scenario with both QP back ends and prints the largest
//! difference between their trajectories: the measurement behind the
//! precision of the golden snapshots (docs/reproduction.md).
//!
//! ```sh
//! cargo run --release --example compare_backends [-- scenarios/paper.toml]
//! ```
use ccmpc::experiment::{run, QpBackendChoice, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenarios/paper.toml".to_owned());
    let base = Scenario::from_toml(&std::fs::read_to_string(&path)?)?;
    for noise in [true, false] {
        let mut a = base.clone();
        a.noise.enabled = noise;
        let mut b = a.clone();
        b.controller.qp_backend = QpBackendChoice::ActiveSet;
        let (ra, rb) = (run(&a)?, run(&b)?);
        let mut max_pos = 0.0_f64;
        let mut status_diff = 0;
        for (x, y) in ra.rows.iter().zip(rb.rows.iter()) {
            max_pos = max_pos
                .max((x.state[0] - y.state[0]).abs())
                .max((x.state[2] - y.state[2]).abs());
            status_diff += usize::from(x.status != y.status);
        }
        println!(
            "noise {noise}: max |Δ position| = {max_pos:.3e} m over {} rows, status differs in {status_diff} rows; wall clarabel {:.3} s, active set {:.3} s",
            ra.rows.len(),
            ra.summary.wall_time_s,
            rb.summary.wall_time_s
        );
    }
    Ok(())
}
