//! §4.2–§4.3 (Fig. 1): one agent advanced by one inner step `T_s^in`: rate
//! limiter, inner loops, RK4 step of the nonlinear quadrotor, process noise,
//! measurement.
//!
//! $$ r\_k = \mathrm{RL}(u\_{\mathrm{cmd}}), \quad
//!    (F\_k, \tau\_k) = \kappa(s\_k, r\_k), \quad
//!    s\_{k+1} = \mathrm{RK4}\_{T\_s^{\mathrm{in}}}(s\_k; F\_k, \tau\_k)
//!      + P^\top \delta\_k, \quad
//!    y\_{k+1} = [x, y]\_{k+1}^\top + \gamma\_{k+1} $$
//!
//! with `P` the selection of `[x, v_x, y, v_y]` ([`POSITION_SUBSYSTEM`]).
//! Thrust and torques are computed at the step's start and held over it (a
//! zero-order hold). Each step returns the references `r_k`, which drive the
//! fast observer of Fig. 1.

use nalgebra::{Vector2, Vector4};
use rand::Rng;

use super::inner_loop::{InnerLoop, InnerLoopParams};
use super::noise::{MeasurementNoise, ProcessNoise};
use super::quadrotor::{
    check_state_finite, Actuation, Attitude, QuadState, Quadrotor, QuadrotorParams,
    POSITION_SUBSYSTEM, VX, VY, X, Y, Z,
};
use super::rate_limiter::RateLimiter;
use super::{check_positive, SimError};
use crate::linalg::{InputError, Num};

/// Everything that defines one simulated agent; `Default` is §4.2–§4.3 (the
/// constants of [`crate::paper`]).
///
/// Read with serde (a scenario's `[quadrotor]` tables), an absent field takes
/// its default and an unknown field is refused.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentParams {
    /// Physical parameters.
    pub quadrotor: QuadrotorParams,
    /// Inner-loop gains and references.
    pub inner_loop: InnerLoopParams,
    /// Rate limit of the angle references, rad/s.
    pub rate_limit: f64,
    /// Saturation of the angle references, rad, in `(0, π/2)`.
    pub angle_limit: f64,
    /// Inner step `T_s^in`, s (RK4 step and rate-limiter sample time).
    pub T_s_in: f64,
}

impl Default for AgentParams {
    fn default() -> Self {
        Self {
            quadrotor: QuadrotorParams::default(),
            inner_loop: InnerLoopParams::default(),
            rate_limit: crate::paper::RATE_LIMIT_DEG_S.to_radians(),
            angle_limit: crate::paper::U_MAX_RAD,
            T_s_in: crate::paper::T_IN,
        }
    }
}

impl AgentParams {
    /// Checks every field.
    ///
    /// `angle_limit` must lie in `(0, π/2)`; one with `cos² (angle_limit) <`
    /// [`THRUST_TILT_COS_MIN`](crate::prec::THRUST_TILT_COS_MIN) (about 77°) is
    /// accepted, but the references can then trip [`SimError::TiltGuard`].
    ///
    /// # Errors
    /// [`SimError::Input`] naming the first offending value.
    ///
    /// # Example
    /// ```
    /// use ccmpc::sim::AgentParams;
    /// assert!(AgentParams::default().validate().is_ok());
    /// let bad = AgentParams { angle_limit: 2.0, ..Default::default() };
    /// assert!(bad.validate().unwrap_err().to_string().starts_with("angle_limit = 2 is outside"));
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        self.quadrotor.validate()?;
        self.inner_loop.validate()?;
        check_positive("rate_limit", self.rate_limit)?;
        check_positive("T_s_in", self.T_s_in)?;
        let a = self.angle_limit;
        if !(a.is_finite() && a > 0.0 && a < std::f64::consts::FRAC_PI_2) {
            return Err(InputError::OutOfRange {
                name: "angle_limit".to_owned(),
                value: a,
                expected: "(0, π/2) rad".to_owned(),
            }
            .into());
        }
        self.check_inner_loops_at_step()
    }

    /// Refuses a step `T_s_in` at which an inner loop, its thrust or torque
    /// held over the step (as [`Agent::step`] holds it), is unstable.
    ///
    /// Each loop is linearised at hover (`φ̇ ≈ ω_x`, exact at `θ = 0`):
    /// `ẍ = c ẋ + k (r − x)` with `(c, k) = (K₁, K₂/I)` for roll, pitch and
    /// yaw and `(K₃, K₄)` for the altitude; with the acceleration held, one
    /// step is `x⁺ = x + T ẋ + ½ T² a`, `ẋ⁺ = ẋ + T a` (what RK4 gives for a
    /// held input), whose poles must lie inside the unit circle.
    fn check_inner_loops_at_step(&self) -> Result<(), SimError> {
        let (q, l, T) = (&self.quadrotor, &self.inner_loop, self.T_s_in);
        for (name, c, k) in [
            ("roll", l.K_1, l.K_2 / q.I_x),
            ("pitch", l.K_1, l.K_2 / q.I_y),
            ("yaw", l.K_1, l.K_2 / q.I_z),
            ("altitude", l.K_3, l.K_4),
        ] {
            let rho = held_loop_radius(c, k, T);
            // NaN (a non-finite gain) fails too.
            if rho.is_nan() || rho >= 1.0 {
                return Err(InputError::OutOfRange {
                    name: "T_s_in".to_owned(),
                    value: T,
                    expected: format!(
                        "a step at which the {name} loop is stable: at {} s its discrete poles have modulus {}, at least 1",
                        Num(T),
                        Num(rho)
                    ),
                }
                .into());
            }
        }
        Ok(())
    }
}

/// The spectral radius of one step of `ẍ = c ẋ − k x` with the acceleration
/// held over the step `T`: `[[1 − k T²/2, T + c T²/2], [−k T, 1 + c T]]`.
fn held_loop_radius(c: f64, k: f64, T: f64) -> f64 {
    let (a, b) = (1.0 - 0.5 * k * T * T, T + 0.5 * c * T * T);
    let (cc, d) = (-k * T, 1.0 + c * T);
    let (tr, det) = (a + d, a * d - b * cc);
    let disc = 0.25 * tr * tr - det;
    if disc >= 0.0 {
        let r = disc.sqrt();
        (0.5 * tr + r).abs().max((0.5 * tr - r).abs())
    } else {
        // Complex pair: |λ|² = det.
        det.sqrt()
    }
}

/// What one inner step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// The references `r_k = [φ_ref, θ_ref]` applied over `[t_k, t_{k+1})`
    /// (the fast observer's input at `k`).
    pub reference: Vector2<f64>,
    /// Thrust and torques held over the step.
    pub actuation: Actuation,
    /// The process-noise sample `δ_k` added to `[x, v_x, y, v_y]`.
    pub delta: Vector4<f64>,
    /// The true state `s_{k+1}` at the end of the step.
    pub state: QuadState,
    /// The measurement `y_{k+1} = [x, y]_{k+1} + γ_{k+1}` of that state.
    pub measurement: Vector2<f64>,
}

/// One simulated agent: the quadrotor, its inner loops and its rate limiter.
///
/// # Example
/// ```
/// use ccmpc::sim::{Agent, AgentParams, MeasurementNoise, ProcessNoise};
/// use nalgebra::Vector2;
/// use rand::SeedableRng;
/// let mut agent = Agent::hovering(AgentParams::default(), 1.0, -1.0).unwrap();
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
/// let (w, v) = (ProcessNoise::none(), MeasurementNoise::none());
/// // command a pitch of 1°: after 0.5 s the agent moves toward +x
/// for _ in 0..500 {
///     agent.step(&Vector2::new(0.0, 1f64.to_radians()), &w, &v, &mut rng).unwrap();
/// }
/// assert!(agent.position_state()[0] > 1.01 && agent.position_state()[1] > 0.05);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    params: AgentParams,
    quad: Quadrotor,
    control: InnerLoop,
    limiter: RateLimiter,
    state: QuadState,
    steps: u64,
}

impl Agent {
    /// An agent starting from `state` with the rate limiter's output at
    /// `reference`.
    ///
    /// # Errors
    /// Those of [`AgentParams::validate`]; [`SimError::NonFiniteState`]
    /// (step 0) for a non-finite initial state; [`SimError::Input`] when
    /// `reference` lies outside `±angle_limit`.
    pub fn new(
        params: AgentParams,
        state: QuadState,
        reference: Vector2<f64>,
    ) -> Result<Self, SimError> {
        params.validate()?;
        check_state_finite(&state, 0)?;
        Ok(Self {
            params,
            quad: Quadrotor::new(params.quadrotor)?,
            control: InnerLoop::new(params.inner_loop, params.quadrotor)?,
            limiter: RateLimiter::new(
                params.rate_limit,
                params.angle_limit,
                params.T_s_in,
                reference,
            )?,
            state,
            steps: 0,
        })
    }

    /// An agent hovering at `(x, y, z_ref)`: level, at rest, references zero
    /// (the §4.4 start).
    ///
    /// # Errors
    /// As [`Agent::new`].
    pub fn hovering(params: AgentParams, x: f64, y: f64) -> Result<Self, SimError> {
        let mut s = QuadState::zeros();
        s[X] = x;
        s[Y] = y;
        s[Z] = params.inner_loop.z_ref;
        Self::new(params, s, Vector2::zeros())
    }

    /// Advances one inner step `T_s^in` under the held command `[φ_cmd, θ_cmd]`
    /// (order: module docs), drawing 4 standard normals for `δ_k`, then 2 for
    /// `γ_{k+1}`, from `rng`. On error the agent is unchanged.
    ///
    /// # Errors
    /// [`SimError::Input`] for a non-finite command; [`SimError::TiltGuard`];
    /// [`SimError::NonFiniteState`] when the step produced one.
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        command: &Vector2<f64>,
        process: &ProcessNoise,
        measurement: &MeasurementNoise,
        rng: &mut R,
    ) -> Result<StepRecord, SimError> {
        let mut limiter = self.limiter;
        let reference = limiter.step(command)?;
        // the angles' sines and cosines, for the thrust law and the first
        // RK4 stage
        let attitude = Attitude::of(&self.state);
        let actuation = self
            .control
            .actuation_at(&self.state, &attitude, &reference)?;
        let mut next =
            self.quad
                .rk4_step_at(&self.state, &attitude, &actuation, self.params.T_s_in);
        let delta = process.sample(rng);
        for (d, &i) in delta.iter().zip(POSITION_SUBSYSTEM.iter()) {
            next[i] += d;
        }
        check_state_finite(&next, self.steps + 1)?;
        self.limiter = limiter;
        self.state = next;
        self.steps += 1;
        Ok(StepRecord {
            reference,
            actuation,
            delta,
            state: next,
            measurement: self.measure(measurement, rng),
        })
    }

    /// A measurement `y = [x, y] + γ` of the current state (2 standard
    /// normals from `rng`).
    pub fn measure<R: Rng + ?Sized>(&self, noise: &MeasurementNoise, rng: &mut R) -> Vector2<f64> {
        Vector2::new(self.state[X], self.state[Y]) + noise.sample(rng)
    }

    /// The true state `s_k`.
    #[must_use]
    pub fn state(&self) -> &QuadState {
        &self.state
    }

    /// The paper's position subsystem `[x, v_x, y, v_y]` of the true state.
    #[must_use]
    pub fn position_state(&self) -> Vector4<f64> {
        Vector4::new(self.state[X], self.state[VX], self.state[Y], self.state[VY])
    }

    /// The rate limiter's current output (the references of the last step).
    #[must_use]
    pub fn reference(&self) -> Vector2<f64> {
        self.limiter.output()
    }

    /// Number of inner steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated time `steps · T_s^in`, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.params.T_s_in
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &AgentParams {
        &self.params
    }

    /// The model used for integration.
    #[must_use]
    pub fn quadrotor(&self) -> &Quadrotor {
        &self.quad
    }

    /// The inner-loop controllers.
    #[must_use]
    pub fn inner_loop(&self) -> &InnerLoop {
        &self.control
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::quadrotor::PHI;

    // The roll loop's last stable step, by hand: with the torque held, one
    // step of `φ̈ = K₁ φ̇ + (K₂/I_x)(r − φ)` has the pole `1 + K₁ T` on the
    // rate, which reaches −1 at `T = 2/|K₁| = 10 ms` for §4.3's `K₁ = −200`;
    // the refusal and the simulated loop agree on either side of it.
    #[test]
    fn a_step_at_which_the_inner_loops_diverge_is_refused() {
        let mut p = AgentParams::default();
        assert!(p.validate().is_ok());
        let roll = |T: f64| {
            // The simulated loop, by hand: inner loop at each step, its
            // actuation held over an RK4 step, from rest to φ_ref = 0.1.
            let quad = Quadrotor::new(p.quadrotor).unwrap();
            let inner = InnerLoop::new(p.inner_loop, p.quadrotor).unwrap();
            let mut s = QuadState::zeros();
            s[Z] = p.inner_loop.z_ref;
            for _ in 0..((1.0 / T) as usize) {
                // A diverging loop trips the tilt guard: not converged.
                let Ok(u) = inner.actuation(&s, &Vector2::new(0.1, 0.0)) else {
                    return f64::INFINITY;
                };
                s = quad.rk4_step(&s, &u, T);
            }
            s[PHI]
        };
        for (T, stable) in [(0.009, true), (0.011, false), (0.05, false)] {
            p.T_s_in = T;
            let verdict = p.validate();
            assert_eq!(verdict.is_ok(), stable, "T = {T}: {verdict:?}");
            let phi = roll(T);
            assert_eq!((phi - 0.1).abs() < 1e-3, stable, "T = {T}: φ = {phi}");
            if let Err(e) = verdict {
                assert!(e.to_string().contains("the roll loop is stable"), "{e}");
            }
        }
    }
}
