//! Extension beyond the paper: offset-free deployment under a constant
//! disturbance, its mean known (`feedforward`) or estimated (`estimated`);
//! opt-in ([`DisturbancePolicy::Paper`], the default, changes nothing).
//! Details and measurements: `docs/offset_free.md`. The paper's formulation
//! leaves an offset under the §4.4 gust because a known mean `μ_δ = Φ μ_d`
//! enters (5) only through `L C μ_E`
//! (`docs/reproduction.md#why-the-offset-points-against-the-wind`).
//!
//! # `feedforward`: the mean is known
//!
//! Both observers add the mean to their prediction,
//!
//! $$ \hat x(k+1) = A \hat x(k) + B u(k) + \mu\_\delta + L\big(y(k) - C \hat x(k)\big), $$
//!
//! so `ε = x − x̂` obeys `ε(k+1) = A_L ε(k) + (δ(k) − μ_δ) − L γ(k)`:
//! Proposition 1's mean recursion becomes `μ_ε(k) = A_L μ_ε(k−1)`, its
//! covariance recursion is unchanged
//! ([`crate::eq05_estimate_dynamics::estimate_step_feedforward`]).
//! The prediction (7) gains `G_δ M_Δ`, `G_δ` the Toeplitz matrix (9) of
//! `(A, I_n)`, `M_Δ = 1_{N_p} ⊗ μ_δ`
//! ([`crate::eq07_prediction::feedforward_matrix`]), and the objective point
//! is the steady state holding the centre against the disturbance
//! ([`TargetMap`]; Maeder, Borrelli & Morari, *Automatica* 45, 2009):
//!
//! $$ \begin{bmatrix} A - I & B \\\\ S & 0 \end{bmatrix}
//!    \begin{bmatrix} x\_s \\\\ u\_s \end{bmatrix} =
//!    \begin{bmatrix} -\mu\_\delta \\\\ c \end{bmatrix}, $$
//!
//! `S` the position rows, `c` the Chebyshev centre; the cost (11) penalises
//! `X − X_s` and `U − U_s`.
//!
//! # `estimated`: the mean is not known
//!
//! Both observers estimate a constant input disturbance `d` with the
//! standard augmented model ([`augmented_model`], [`check_detectable`];
//! Pannocchia & Rawlings, *AIChE J.* 49, 2003), and the controller is the
//! paper's, (7)–(17), on the augmented plant ([`augmented_setup`]): its
//! free response `F_a x̂_a` holds `Σ_j A^j B_d d̂`, i.e. `G_δ M_Δ` with
//! `μ_δ = B_d d̂`, and the objective point is `(x_s, d̂)`, `(x_s, u_s)`
//! from [`TargetMap`]. The chance constraint covers the estimate's error,
//! part of `ε_a = [x − x̂; d − d̂]` (Proposition 1, (15)–(16));
//! Proposition 2 holds because the augmented `Σ_δ ≻ 0` (the random walk
//! `Σ_w ≻ 0` of `d`).

mod augmented;
pub(crate) mod policy;
mod target;

use thiserror::Error;

use crate::linalg::InputError;
use crate::setup::SetupError;

pub use augmented::{
    augmented_model, augmented_settings, augmented_setup, check_detectable, planar_acceleration,
};
pub use policy::DisturbancePolicy;
pub use target::{AugmentedMean, SteadyStateTarget, TargetMap};

/// The default per-axis `Q_d` of the augmented 0.2 s prediction observer
/// (larger values empty the tightened cell at most steps:
/// `docs/offset_free.md#estimated-the-mean-is-not-known`).
pub const DEFAULT_PREDICTION_Q_D: f64 = 0.01;
/// The default per-axis `Q_d` of the augmented 1 ms observer: slowest time
/// constant 0.44 s (1.15 s at `Q_d = 10`, too slow for the §4.4 gust).
pub const DEFAULT_FAST_Q_D: f64 = 1000.0;
/// The default per-axis intensity `Σ_w` of the disturbance's random walk,
/// (m/s²)²/s; positive, as Proposition 2 on the augmented plant needs.
pub const DEFAULT_DISTURBANCE_WALK: f64 = 1e-6;

/// Why an offset-free design cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum OffsetFreeError {
    /// Malformed data.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The target equations `[A − I, B; S, 0]` do not have full row rank
    /// `n + 2`: some centres or disturbance means have no steady state.
    #[error("the steady-state target [A - I, B; S, 0] has rank {rank}, expected n + 2 = {expected} (full row rank): some centres cannot be held at rest")]
    TargetRank {
        /// Its numerical rank.
        rank: usize,
        /// `n + 2`.
        expected: usize,
    },
    /// The augmented model is not detectable: `[[I − A, −B_d], [C, C_d]]`
    /// has rank below `n + n_d`.
    #[error("the disturbance model is not detectable: rank [[I - A, -B_d], [C, C_d]] = {rank}, expected n + n_d = {expected} (it needs n_d <= p = {p})")]
    NotDetectable {
        /// The rank found.
        rank: usize,
        /// `n + n_d`.
        expected: usize,
        /// The number of outputs `p`.
        p: usize,
    },
    /// The augmented model, its observer or its plant could not be built.
    #[error("the augmented model: {0}")]
    Setup(#[from] SetupError),
}
