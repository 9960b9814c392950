//! [`Scenario::validate`]: each refusal names the field's TOML path, the
//! value and what was expected (`controller.P = 1.5: expected a probability
//! in (0, 1)`).

use super::scenario::{Scenario, ScenarioError};
use crate::geometry::ConvexPolygon;
use crate::linalg::Num;
use crate::prec::{GEOM_CONTAINS_REL, WHOLE_STEPS_REL};
use crate::sim::SimError;

/// The longest run a scenario may ask for, s of simulated time (a day).
///
/// It protects against a typed exponent (`duration = 1e300`) running without
/// end and filling the disk: a day is 86.4 million inner steps per agent,
/// hours of computing, and `trajectory.csv` gains some 190 KB per second of
/// computing for the four agents of §4.
pub const MAX_DURATION: f64 = 86_400.0;

/// The most agents a scenario may hold (a `--grid 316` fleet).
///
/// It protects the memory: every agent owns a controller, its estimate, a
/// vehicle and a row per outer step in the streamed outputs; the crate's
/// largest measured fleet is 10 000 agents (`docs/performance.md#large-fleets`).
pub const MAX_AGENTS: usize = 100_000;

fn invalid(field: &str, value: impl std::fmt::Display, expected: &str) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.to_owned(),
        value: value.to_string(),
        expected: expected.to_owned(),
    }
}

/// `[x, y]` as `Display` prints the numbers (`[12, 0]`).
fn pair(p: [f64; 2]) -> String {
    format!("[{}, {}]", Num(p[0]), Num(p[1]))
}

/// `[a, b, …]`, likewise.
fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| Num(x).to_string()).collect();
    format!("[{}]", items.join(", "))
}

/// Whether `num / den` is a whole number of at least one, to
/// [`WHOLE_STEPS_REL`].
fn whole_steps(num: f64, den: f64) -> bool {
    let r = num / den;
    r.round() >= 1.0 && (r - r.round()).abs() <= WHOLE_STEPS_REL * r
}

impl Scenario {
    /// Checks what the types cannot: positive times, `duration` a whole
    /// number (at least one) of `T_out` and `T_out` of `T_in`, at least one
    /// agent, every agent finite, above the ground and inside `W` (a convex
    /// polygon, counter-clockwise), vector lengths, positive variances and
    /// weights (`Q_step` not all zero), `P ∈ (0, 1)`, `N_p ≥ 1`, the angle
    /// bound `u_max_deg` within the quadrotor's own `angle_limit`, and the
    /// quadrotor's parameters ([`crate::sim::AgentParams::validate`]).
    /// Agents starting at one point are left to the run.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the first offending field.
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::Scenario;
    /// let mut s = Scenario::default();
    /// s.agents[0].position = [12.0, 0.0]; // outside the 20 m square
    /// assert_eq!(
    ///     s.validate().unwrap_err().to_string(),
    ///     "agents[0].position = [12, 0]: expected a point of the region W (region.vertices)"
    /// );
    /// ```
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_timing()?;
        self.validate_agents()?;
        self.validate_vectors()?;
        self.validate_controller()?;
        if self.gust.start.is_nan() || self.gust.end.is_nan() || self.gust.start > self.gust.end {
            return Err(invalid(
                "gust.end",
                Num(self.gust.end),
                "a time not before gust.start",
            ));
        }
        self.validate_quadrotor()
    }

    fn validate_timing(&self) -> Result<(), ScenarioError> {
        let t = &self.timing;
        for (f, v) in [
            ("timing.duration", t.duration),
            ("timing.T_out", t.T_out),
            ("timing.T_in", t.T_in),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(f, Num(v), "a positive finite time in seconds"));
            }
        }
        if t.duration > MAX_DURATION {
            return Err(invalid(
                "timing.duration",
                Num(t.duration),
                &format!(
                    "at most {} s (a day of simulated flight)",
                    Num(MAX_DURATION)
                ),
            ));
        }
        if !whole_steps(t.T_out, t.T_in) {
            return Err(invalid(
                "timing.T_out",
                Num(t.T_out),
                &format!("a whole number of timing.T_in = {} s", Num(t.T_in)),
            ));
        }
        if !whole_steps(t.duration, t.T_out) {
            return Err(invalid(
                "timing.duration",
                Num(t.duration),
                &format!(
                    "a whole number (at least 1) of timing.T_out = {} s",
                    Num(t.T_out)
                ),
            ));
        }
        Ok(())
    }

    fn validate_agents(&self) -> Result<(), ScenarioError> {
        let region = ConvexPolygon::from_vertices(self.region.vertices.clone()).map_err(|e| {
            let shown: Vec<String> = self.region.vertices.iter().map(|&v| pair(v)).collect();
            invalid(
                "region.vertices",
                format!("[{}]", shown.join(", ")),
                &format!("a convex polygon, counter-clockwise ({e})"),
            )
        })?;
        if self.agents.is_empty() {
            return Err(invalid("agents", "[]", "at least one agent"));
        }
        if self.agents.len() > MAX_AGENTS {
            return Err(invalid(
                "agents",
                format!("{} agents", self.agents.len()),
                &format!("at most {MAX_AGENTS} agents"),
            ));
        }
        let tolerance = GEOM_CONTAINS_REL * region.scale();
        for (i, a) in self.agents.iter().enumerate() {
            for (name, v) in [("position", a.position), ("velocity", a.velocity)] {
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(invalid(
                        &format!("agents[{i}].{name}"),
                        pair(v),
                        "finite numbers",
                    ));
                }
            }
            if !(a.altitude.is_finite() && a.altitude > 0.0) {
                return Err(invalid(
                    &format!("agents[{i}].altitude"),
                    Num(a.altitude),
                    "a positive altitude in m",
                ));
            }
            if !region.contains(a.position, tolerance) {
                return Err(invalid(
                    &format!("agents[{i}].position"),
                    pair(a.position),
                    "a point of the region W (region.vertices)",
                ));
            }
        }
        Ok(())
    }

    fn validate_vectors(&self) -> Result<(), ScenarioError> {
        let c = &self.controller;
        let lengths: [(&str, &[f64], usize); 9] = [
            ("noise.Sigma_d", &self.noise.Sigma_d, 4),
            ("noise.Sigma_gamma", &self.noise.Sigma_gamma, 2),
            ("gust.mu_d", &self.gust.mu_d, 4),
            ("controller.Q_step", &c.Q_step, 4),
            ("controller.R_step", &c.R_step, 2),
            ("controller.prediction_lqe_Q", &c.prediction_lqe_Q, 4),
            ("controller.prediction_lqe_R", &c.prediction_lqe_R, 2),
            ("controller.fast_lqe_Q", &c.fast_lqe_Q, 4),
            ("controller.fast_lqe_R", &c.fast_lqe_R, 2),
        ];
        for (f, v, len) in lengths {
            if v.len() != len {
                return Err(invalid(
                    f,
                    format!("{} entries", v.len()),
                    &format!("{len} entries"),
                ));
            }
            if f == "gust.mu_d" {
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    return Err(invalid(f, Num(*x), "finite numbers"));
                }
            } else if f == "controller.Q_step" {
                if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                    return Err(invalid(f, Num(*x), "non-negative finite weights"));
                }
                if v.iter().all(|x| *x == 0.0) {
                    return Err(invalid(f, list(v), "at least one positive weight"));
                }
            } else if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return Err(invalid(f, Num(*x), "positive finite numbers"));
            }
        }
        Ok(())
    }

    fn validate_controller(&self) -> Result<(), ScenarioError> {
        let c = &self.controller;
        if c.N_p == 0 || c.N_p > crate::eq09_block_toeplitz::MAX_HORIZON {
            return Err(invalid(
                "controller.N_p",
                c.N_p,
                &format!(
                    "a horizon of at least 1 and at most {} steps",
                    crate::eq09_block_toeplitz::MAX_HORIZON
                ),
            ));
        }
        if !(c.P > 0.0 && c.P < 1.0) {
            return Err(invalid("controller.P", Num(c.P), "a probability in (0, 1)"));
        }
        if !(c.u_max_deg > 0.0 && c.u_max_deg < 90.0) {
            return Err(invalid(
                "controller.u_max_deg",
                Num(c.u_max_deg),
                "an angle in (0, 90) degrees",
            ));
        }
        // π/6 and 30° in radians differ by one unit in the last place.
        let limit = self.quadrotor.angle_limit;
        if c.u_max_deg.to_radians() > limit * (1.0 + WHOLE_STEPS_REL) {
            return Err(invalid(
                "controller.u_max_deg",
                Num(c.u_max_deg),
                &format!(
                    "at most the quadrotor's own limit quadrotor.angle_limit = {} rad ({}°)",
                    Num(limit),
                    Num(limit.to_degrees())
                ),
            ));
        }
        if !(c.soften_weight.is_finite() && c.soften_weight > 0.0) {
            return Err(invalid(
                "controller.soften_weight",
                Num(c.soften_weight),
                "a positive finite L1 weight",
            ));
        }
        if !(c.safety_radius.is_finite() && c.safety_radius >= 0.0) {
            return Err(invalid(
                "controller.safety_radius",
                Num(c.safety_radius),
                "a finite length >= 0 (m)",
            ));
        }
        if let Err(e) = c.risk_allocation.validate() {
            let value = match &e {
                crate::linalg::InputError::OutOfRange { value, .. } => value.to_string(),
                other => other.to_string(),
            };
            return Err(invalid(
                "controller.risk_allocation",
                value,
                &format!("valid settings ({e})"),
            ));
        }
        Ok(())
    }

    /// The quadrotor's parameters (`T_s_in` is `timing.T_in`), named under
    /// `quadrotor`.
    fn validate_quadrotor(&self) -> Result<(), ScenarioError> {
        let mut params = self.quadrotor;
        params.T_s_in = self.timing.T_in;
        use crate::linalg::InputError;
        let (name, value, expected) = match params.validate() {
            Ok(()) => return Ok(()),
            // The inner loops at the scenario's own step.
            Err(SimError::Input(InputError::OutOfRange {
                name,
                value,
                expected,
            })) if name == "T_s_in" => {
                return Err(invalid("timing.T_in", Num(value), &expected));
            }
            Err(SimError::Input(InputError::OutOfRange {
                name,
                value,
                expected,
            })) => (
                name,
                Num(value).to_string(),
                format!("a value in {expected}"),
            ),
            Err(SimError::Input(InputError::NonFinite { name, value, .. })) => {
                (name, Num(value).to_string(), "a finite number".to_owned())
            }
            Err(e) => ("".to_owned(), "its parameters".to_owned(), e.to_string()),
        };
        let table = match name.as_str() {
            "m" | "I_x" | "I_y" | "I_z" | "g" => "quadrotor.quadrotor.",
            "K_1" | "K_2" | "K_3" | "K_4" | "z_ref" | "psi_ref" => "quadrotor.inner_loop.",
            "" => "quadrotor",
            _ => "quadrotor.",
        };
        Err(invalid(&format!("{table}{name}"), value, &expected))
    }
}
