//! Scenario files that used to be accepted and then run something other
//! than what they say: each is refused by
//! `Scenario::from_toml` with a message that names the field, the value
//! found and what was expected. The table of inputs tried is in
//! `docs/reproduction.md`.

use ccmpc::experiment::{Scenario, ScenarioError};

/// The error message of `text`, which must be refused.
fn refusal(text: &str) -> String {
    match Scenario::from_toml(text) {
        Ok(s) => panic!("accepted: {text:?} as {s:?}"),
        Err(e) => e.to_string(),
    }
}

/// The messages read `field = value: expected …`, as the runner prints
/// them after the file's name.
#[test]
fn messages_name_field_value_and_expectation() {
    assert_eq!(
        refusal("[controller]\nP = 1.5\n"),
        "controller.P = 1.5: expected a probability in (0, 1)"
    );
    assert_eq!(
        refusal("[timing]\nT_in = 0.003\n"),
        "timing.T_out = 0.2: expected a whole number of timing.T_in = 0.003 s"
    );
}

/// The docs of `Scenario::validate` promise that the agents start inside
/// `W`; an agent at (12, 0) in the 20 m square was simulated.
#[test]
fn an_agent_outside_the_region_is_refused() {
    assert_eq!(
        refusal("[[agents]]\nposition = [12.0, 0.0]\n[[agents]]\nposition = [1.0, 1.0]\n"),
        "agents[0].position = [12, 0]: expected a point of the region W (region.vertices)"
    );
    // On the boundary is inside.
    assert!(Scenario::from_toml("[[agents]]\nposition = [10.0, 0.0]\n").is_ok());
}

/// `position = [1, 2, 3]` ran with the third value dropped; `[1]` was a
/// parse error without saying what was expected.
#[test]
fn positions_have_exactly_two_values() {
    for bad in ["[1.0, 2.0, 3.0]", "[1.0]"] {
        let msg = refusal(&format!("[[agents]]\nposition = {bad}\n"));
        assert!(msg.contains("line 2"), "{msg}");
        assert!(msg.contains("expected 2 values [x, y]"), "{msg}");
    }
    let msg = refusal("[[agents]]\nposition = [1.0, 2.0]\nvelocity = [0.0, 0.0, 1.0]\n");
    assert!(msg.contains("expected 2 values [x, y]"), "{msg}");
    let msg = refusal("[region]\nvertices = [[0.0, 0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]\n");
    assert!(msg.contains("expected 2 values [x, y]"), "{msg}");
}

#[test]
fn an_altitude_at_or_below_the_ground_is_refused() {
    for (alt, shown) in [("0.0", "0"), ("-5.0", "-5")] {
        assert_eq!(
            refusal(&format!(
                "[[agents]]\nposition = [1.0, 1.0]\naltitude = {alt}\n"
            )),
            format!("agents[0].altitude = {shown}: expected a positive altitude in m")
        );
    }
}

/// 1.05 s ran 1.0 s, 1.1 s ran 1.2 s, 0.05 s ran no step at all (NaN
/// centres, exit 0). A whole number of `T_out` in floating point (0.2·k,
/// 30.0, 0.6) is accepted.
#[test]
fn a_duration_must_be_a_whole_number_of_control_steps() {
    for (d, shown) in [("1.05", "1.05"), ("1.1", "1.1"), ("0.05", "0.05")] {
        assert_eq!(
            refusal(&format!("[timing]\nduration = {d}\n")),
            format!("timing.duration = {shown}: expected a whole number (at least 1) of timing.T_out = 0.2 s")
        );
    }
    for k in 1..200 {
        let d = 0.2 * k as f64;
        assert!(
            Scenario::from_toml(&format!("[timing]\nduration = {d:?}\n")).is_ok(),
            "{d}"
        );
    }
    assert!(Scenario::from_toml("[timing]\nduration = 0.6\n").is_ok());
    // T_out that is not a whole number of T_in.
    let msg = refusal("[timing]\nT_out = 0.2005\nduration = 0.2005\n");
    assert!(
        msg.starts_with("timing.T_out = 0.2005: expected a whole number of timing.T_in"),
        "{msg}"
    );
}

/// An empty or comment-only file silently ran §4.4.
#[test]
fn an_empty_file_is_refused() {
    for text in ["", "\n\n", "# only a comment\n  # and another\n"] {
        let err = Scenario::from_toml(text).unwrap_err();
        assert_eq!(err, ScenarioError::Empty, "{text:?}");
        assert!(err.to_string().contains("scenarios/paper.toml"), "{err}");
    }
}

/// `[quadrotor]` tables follow the rule of every other table: unknown keys
/// are refused, absent keys take the paper's values.
#[test]
fn quadrotor_tables_refuse_unknown_keys_and_default_absent_ones() {
    for text in [
        "[quadrotor]\nmass = 2.0\n",
        "[quadrotor.quadrotor]\nmass = 2.0\n",
        "[quadrotor.inner_loop]\nK1 = -100.0\n",
    ] {
        let msg = refusal(text);
        assert!(msg.contains("unknown field"), "{text}: {msg}");
    }
    let s = Scenario::from_toml("[quadrotor.quadrotor]\nm = 2.0\n").unwrap();
    let d = Scenario::default();
    assert_eq!(s.quadrotor.quadrotor.m, 2.0);
    assert_eq!(s.quadrotor.quadrotor.I_x, d.quadrotor.quadrotor.I_x);
    assert_eq!(s.quadrotor.inner_loop, d.quadrotor.inner_loop);
    let s = Scenario::from_toml("[quadrotor.inner_loop]\nz_ref = 4.0\n").unwrap();
    assert_eq!(s.quadrotor.inner_loop.K_1, d.quadrotor.inner_loop.K_1);
    let s = Scenario::from_toml("[quadrotor]\nrate_limit = 1.0\n").unwrap();
    assert_eq!(s.quadrotor.angle_limit, d.quadrotor.angle_limit);
}

/// The quadrotor's parameters are checked with the scenario and named by
/// their path (they used to be accepted, and the run then failed with
/// `agent 0 at t = 0 s: m = -1 is outside (0, ∞)`).
#[test]
fn quadrotor_parameters_are_named_by_their_path() {
    assert_eq!(
        refusal("[quadrotor.quadrotor]\nm = -1.0\n"),
        "quadrotor.quadrotor.m = -1: expected a value in (0, ∞)"
    );
    assert!(refusal("[quadrotor.inner_loop]\nK_1 = 1.0\n")
        .starts_with("quadrotor.inner_loop.K_1 = 1: expected a value in (-∞, 0)"));
    assert!(refusal("[quadrotor]\nangle_limit = 2.0\n")
        .starts_with("quadrotor.angle_limit = 2: expected a value in (0, π/2)"));
}

/// The controller's bound cannot exceed what the vehicle's own reference
/// saturation lets through.
#[test]
fn an_angle_bound_above_the_quadrotor_limit_is_refused() {
    assert_eq!(
        refusal("[controller]\nu_max_deg = 40.0\n"),
        "controller.u_max_deg = 40: expected at most the quadrotor's own limit \
         quadrotor.angle_limit = 0.523599 rad (30°)"
    );
    // Equal (30° against π/6, one unit in the last place apart) is fine.
    assert!(Scenario::from_toml("[controller]\nu_max_deg = 30.0\n").is_ok());
    assert!(Scenario::from_toml("[controller]\nu_max_deg = 20.0\n").is_ok());
}

/// An all-zero `Q_step` gives the agents no objective: they never move.
#[test]
fn an_all_zero_state_weight_is_refused() {
    assert_eq!(
        refusal("[controller]\nQ_step = [0.0, 0.0, 0.0, 0.0]\n"),
        "controller.Q_step = [0, 0, 0, 0]: expected at least one positive weight"
    );
    assert!(Scenario::from_toml("[controller]\nQ_step = [10.0, 0.0, 10.0, 0.0]\n").is_ok());
}

/// Every shipped scenario still loads.
#[test]
fn the_shipped_scenarios_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 4);
}

/// A step at which the inner loops diverge (`T_in = 0.05`: the roll loop's
/// held-torque pole is `1 + K₁ T = −9`) ran and stopped at 0.15 s with
/// `φ = −1264 rad`; it is refused, the field and the loop named.
#[test]
fn an_inner_step_at_which_the_loops_diverge_is_refused() {
    let err = refusal("[timing]\nT_in = 0.05\n");
    assert!(
        err.starts_with("timing.T_in = 0.05: expected a step at which the roll loop is stable"),
        "{err}"
    );
    assert!(Scenario::from_toml("[timing]\nT_in = 0.005\n").is_ok());
}

/// Sizes beyond the documented limits are refused before anything is built
/// or allocated: a day of flight (`MAX_DURATION`), `MAX_AGENTS` agents,
/// a grid of more than `MAX_AGENTS` agents.
#[test]
fn sizes_beyond_the_limits_are_refused() {
    use ccmpc::experiment::{MAX_AGENTS, MAX_DURATION};
    assert_eq!(
        refusal("[timing]\nduration = 1e300\n"),
        format!(
            "timing.duration = 1e300: expected at most {MAX_DURATION} s (a day of simulated flight)"
        )
    );
    let mut s = Scenario::default();
    s.timing.duration = MAX_DURATION;
    assert!(s.validate().is_ok());
    let mut many = Scenario::default();
    many.agents = vec![many.agents[0]; MAX_AGENTS + 1];
    assert_eq!(
        many.validate().unwrap_err().to_string(),
        format!(
            "agents = {} agents: expected at most {MAX_AGENTS} agents",
            MAX_AGENTS + 1
        )
    );
    let err = Scenario::default().with_grid(317, 1).unwrap_err();
    assert!(
        err.to_string()
            .contains("at most 100000 agents in all (316 per side)"),
        "{err}"
    );
    assert_eq!(
        Scenario::default().with_grid(316, 1).unwrap().agents.len(),
        316 * 316
    );
    // A horizon beyond MAX_HORIZON, refused before any matrix is sized by
    // it (it aborted in the allocator), in a scenario and in the
    // controller's own settings; MAX_HORIZON itself is taken.
    use ccmpc::eq09_block_toeplitz::MAX_HORIZON;
    assert_eq!(
        refusal("[controller]\nN_p = 1000000000000\n"),
        "controller.N_p = 1000000000000: expected a horizon of at least 1 and at most 1000 steps"
    );
    let mut long = Scenario::default();
    long.controller.N_p = MAX_HORIZON;
    assert!(long.validate().is_ok());
    let settings = ccmpc::CcmpcSettings::default().with_horizon(MAX_HORIZON + 1);
    assert_eq!(
        settings.validate(4, 2).unwrap_err().to_string(),
        "N_p = 1001 is outside a prediction horizon of at least 1 and at most 1000 steps"
    );
}
