//! §4 (Chevet et al., 2020, after Voos, 2009): the nonlinear quadrotor that
//! plays one agent, its inner loops and the 1 ms step of the closed loop.
//!
//! $$ m \dot v = R(\phi, \theta, \psi) (0, 0, F)^\top - m g e\_z, \qquad
//!    (\dot\phi, \dot\theta, \dot\psi)^\top = W(\phi, \theta) \omega, \qquad
//!    I \dot\omega = -\omega \times (I \omega) + \tau $$
//!
//! - [`quadrotor`]: the 12-state model ([`quadrotor::Quadrotor`]) and its RK4
//!   step;
//! - [`inner_loop`]: the §4.3 attitude and altitude controllers (feedback
//!   linearisation after Voos, 2009);
//! - [`rate_limiter`]: the ±100°/s rate limit and ±30° saturation of the angle
//!   references (§4.2);
//! - [`noise`]: process noise on the position subsystem and the noisy position
//!   measurement (§4.1);
//! - [`agent`]: one agent advanced by one inner step `T_s^in = 1 ms`.
//!
//! The observers, the discretisation (18) and the MPC live elsewhere; their
//! held angle command and noise covariances enter as parameters.

pub mod agent;
pub mod inner_loop;
pub mod noise;
pub mod quadrotor;
pub mod rate_limiter;

pub use agent::{Agent, AgentParams, StepRecord};
pub use inner_loop::{InnerLoop, InnerLoopParams};
pub use noise::{MeasurementNoise, ProcessNoise};
pub use quadrotor::{QuadState, Quadrotor, QuadrotorParams};
pub use rate_limiter::RateLimiter;

use crate::linalg::{InputError, Num};
use thiserror::Error;

/// What can go wrong when building or stepping the simulated quadrotor.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A malformed parameter, matrix or command.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The thrust law `F = m(g + K₃ v_z + K₄(z_ref − z)) / (cos φ cos θ)`
    /// is undefined: `cos φ cos θ` is below
    /// [`THRUST_TILT_COS_MIN`](crate::prec::THRUST_TILT_COS_MIN).
    #[error(
        "thrust law undefined: cos φ cos θ = {cos_product} (φ = {phi} rad, θ = {theta} rad) \
         is below the guard {guard}; the vehicle is tilted too far for the altitude loop",
        cos_product = Num(*cos_product),
        phi = Num(*phi),
        theta = Num(*theta),
        guard = Num(*guard)
    )]
    TiltGuard {
        /// Roll angle `φ` of the offending state, rad.
        phi: f64,
        /// Pitch angle `θ` of the offending state, rad.
        theta: f64,
        /// `cos φ cos θ`.
        cos_product: f64,
        /// The guard it had to exceed.
        guard: f64,
    },
    /// The integrated state has a non-finite entry (e.g. through the
    /// Euler-angle singularity `cos θ = 0`).
    #[error("state entry {index} = {value} is not finite after step {step}", value = Num(*value))]
    NonFiniteState {
        /// Index into the 12-state vector (see [`quadrotor`]).
        index: usize,
        /// The entry.
        value: f64,
        /// Number of the inner step that produced it (1-based).
        step: u64,
    },
}

pub(crate) use crate::linalg::check_positive;

/// Checks that a scalar parameter is finite.
pub(crate) fn check_finite_scalar(name: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(InputError::NonFinite {
            name: name.to_owned(),
            row: 0,
            col: 0,
            value,
        })
    }
}
