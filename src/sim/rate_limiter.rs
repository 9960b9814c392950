//! §4.2: the rate limit (±100°/s) and saturation (±30°) of the angle
//! references sent to the inner loop, as a discrete block stepping at
//! `T_s^in`.
//!
//! $$ r\_{k+1} = r\_k + \operatorname{clamp}\bigl(\operatorname{sat}\_{\bar u}(u\_k) - r\_k,
//!    \ {-\dot r\_{\max} T}, \ \dot r\_{\max} T\bigr),
//!    \qquad \operatorname{sat}\_{\bar u}(u) = \operatorname{clamp}(u, -\bar u, \bar u), $$
//!
//! element-wise, Simulink's discrete rate limiter. The output starts inside
//! `[−ū, ū]` and moves toward a point inside it, so saturating before or after
//! the rate limit gives the same output.

use nalgebra::Vector2;

use super::{check_positive, SimError};
use crate::linalg::{InputError, Num};

/// A two-channel (`[φ_ref, θ_ref]`) rate limiter with saturation.
///
/// # Example
/// ```
/// use ccmpc::sim::RateLimiter;
/// use nalgebra::Vector2;
/// let deg = std::f64::consts::PI / 180.0;
/// let mut r = RateLimiter::new(100.0 * deg, 30.0 * deg, 1e-3, Vector2::zeros()).unwrap();
/// let out = r.step(&Vector2::new(30.0 * deg, -90.0 * deg)).unwrap();
/// // one 1 ms sample moves each channel by at most 0.1°
/// assert!((out[0] - 0.1 * deg).abs() < 1e-15 && (out[1] + 0.1 * deg).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLimiter {
    rate: f64,
    limit: f64,
    dt: f64,
    output: Vector2<f64>,
}

impl RateLimiter {
    /// A rate limiter with slope bound `rate` (rad/s), saturation `limit`
    /// (rad), sample time `dt` (s) and initial output `initial`.
    ///
    /// # Errors
    /// [`SimError::Input`] with [`InputError::OutOfRange`] when `rate`, `limit`
    /// or `dt` is not finite and positive, or an entry of `initial` is not
    /// finite and within `[−limit, limit]`.
    pub fn new(rate: f64, limit: f64, dt: f64, initial: Vector2<f64>) -> Result<Self, SimError> {
        check_positive("rate_limit", rate)?;
        check_positive("angle_limit", limit)?;
        check_positive("T_s_in", dt)?;
        for (i, v) in initial.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= limit) {
                return Err(InputError::OutOfRange {
                    name: format!("initial reference[{i}]"),
                    value: *v,
                    expected: format!("[{}, {}] (the angle limit)", Num(-limit), Num(limit)),
                }
                .into());
            }
        }
        Ok(Self {
            rate,
            limit,
            dt,
            output: initial,
        })
    }

    /// Advances one sample toward `command` and returns the new output.
    ///
    /// # Errors
    /// [`SimError::Input`] with [`InputError::NonFinite`] for a non-finite
    /// command entry (the output is then unchanged).
    pub fn step(&mut self, command: &Vector2<f64>) -> Result<Vector2<f64>, SimError> {
        if let Some(i) = command.iter().position(|v| !v.is_finite()) {
            return Err(InputError::NonFinite {
                name: "angle command".to_owned(),
                row: i,
                col: 0,
                value: command[i],
            }
            .into());
        }
        let max_delta = self.rate * self.dt;
        for i in 0..2 {
            let target = command[i].clamp(-self.limit, self.limit);
            let delta = (target - self.output[i]).clamp(-max_delta, max_delta);
            self.output[i] += delta;
        }
        Ok(self.output)
    }

    /// The current output `r_k`.
    #[must_use]
    pub fn output(&self) -> Vector2<f64> {
        self.output
    }

    /// The slope bound `ṙ_max`, rad/s.
    #[must_use]
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The saturation `ū`, rad.
    #[must_use]
    pub fn limit(&self) -> f64 {
        self.limit
    }

    /// The sample time `T`, s.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    #[test]
    fn thirty_degree_step_takes_0_3_s_at_100_deg_per_s() {
        // 30° / (100°/s) = 0.3 s = 300 samples of 1 ms (§4.2 numbers).
        let mut r = RateLimiter::new(100.0 * DEG, 30.0 * DEG, 1e-3, Vector2::zeros()).unwrap();
        let cmd = Vector2::new(30.0 * DEG, -30.0 * DEG);
        let mut out = Vector2::zeros();
        for k in 1..=299 {
            out = r.step(&cmd).unwrap();
            // a ramp of 0.1° per sample; rounding accumulates at most k ulps
            assert_relative_eq!(out[0], 0.1 * DEG * k as f64, max_relative = 1e-12);
            assert_relative_eq!(out[1], -0.1 * DEG * k as f64, max_relative = 1e-12);
        }
        assert!(out[0] < 30.0 * DEG - 0.05 * DEG, "not there before 0.3 s");
        out = r.step(&cmd).unwrap();
        assert_relative_eq!(out[0], 30.0 * DEG, max_relative = 1e-12);
        assert_relative_eq!(out[1], -30.0 * DEG, max_relative = 1e-12);
        // and it stays there
        let again = r.step(&cmd).unwrap();
        assert_relative_eq!(again[0], 30.0 * DEG, max_relative = 1e-12);
    }

    #[test]
    fn saturates_at_the_angle_limit() {
        let mut r = RateLimiter::new(100.0 * DEG, 30.0 * DEG, 1e-3, Vector2::zeros()).unwrap();
        let cmd = Vector2::new(90.0 * DEG, -1e3);
        let mut max_abs = 0.0_f64;
        for _ in 0..2000 {
            let out = r.step(&cmd).unwrap();
            max_abs = max_abs.max(out.amax());
        }
        assert!(max_abs <= 30.0 * DEG * (1.0 + 1e-15), "max |r| = {max_abs}");
        assert_relative_eq!(r.output()[0], 30.0 * DEG, max_relative = 1e-12);
        assert_relative_eq!(r.output()[1], -30.0 * DEG, max_relative = 1e-12);
    }

    #[test]
    fn small_changes_pass_through_unchanged() {
        // A change below ṙ_max T = 0.1° in one sample is not limited.
        let mut r = RateLimiter::new(100.0 * DEG, 30.0 * DEG, 1e-3, Vector2::zeros()).unwrap();
        let out = r.step(&Vector2::new(0.05 * DEG, -0.02 * DEG)).unwrap();
        assert_relative_eq!(out[0], 0.05 * DEG, max_relative = 1e-15);
        assert_relative_eq!(out[1], -0.02 * DEG, max_relative = 1e-15);
    }

    #[test]
    fn rejects_bad_parameters_and_commands() {
        let e = RateLimiter::new(0.0, 1.0, 1e-3, Vector2::zeros()).unwrap_err();
        assert_eq!(e.to_string(), "rate_limit = 0 is outside (0, ∞)");
        let e = RateLimiter::new(1.0, 0.5, 1e-3, Vector2::new(0.0, 0.6)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "initial reference[1] = 0.6 is outside [-0.5, 0.5] (the angle limit)"
        );
        // The limit 30° in radians and a computed reference, to a few digits.
        let e = RateLimiter::new(1.0, 30.0 * DEG, 1e-3, Vector2::new(0.1 * 6.0, 0.0)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "initial reference[0] = 0.6 is outside [-0.523599, 0.523599] (the angle limit)"
        );
        let mut r = RateLimiter::new(1.0, 0.5, 1e-3, Vector2::zeros()).unwrap();
        let e = r.step(&Vector2::new(f64::NAN, 0.0)).unwrap_err();
        assert_eq!(e.to_string(), "angle command[0,0] = NaN is not finite");
        assert!(r.output().amax() < f64::MIN_POSITIVE);
    }
}
