//! Extension beyond the paper: offset-free deployment under a constant
//! disturbance, with its mean known (`feedforward`) or estimated
//! (`estimated`).
//!
//! `docs/reproduction.md#why-the-offset-points-against-the-wind` shows why
//! the paper's formulation leaves a static offset under the §4.4 gust: a
//! known mean `μ_δ = Φ μ_d` can enter the prediction model (5) only through
//! `L C μ_E`, which cannot represent its effect. The policies here put it in
//! the prediction itself. Everything is opt-in
//! ([`DisturbancePolicy::Paper`] is the default and changes nothing).
//!
//! # `feedforward`: the mean is known
//!
//! Both observers add the mean to their prediction,
//!
//! $$ \hat x(k+1) = A \hat x(k) + B u(k) + \mu\_\delta + L\big(y(k) - C \hat x(k)\big), $$
//!
//! so that the error `ε = x − x̂` obeys
//! `ε(k+1) = A_L ε(k) + (δ(k) − μ_δ) − L γ(k)`: its disturbance has mean 0,
//! Proposition 1's mean recursion becomes `μ_ε(k) = A_L μ_ε(k−1)` (0 in
//! steady state) and its covariance recursion is unchanged. The estimate
//! dynamics gain the mean ([`crate::eq05_estimate_dynamics::estimate_step_feedforward`]),
//! the stacked prediction (7) gains `G_δ M_Δ` with `G_δ` the Toeplitz matrix
//! (9) of `(A, I_n)` and `M_Δ = 1_{N_p} ⊗ μ_δ`
//! ([`crate::eq07_prediction::feedforward_matrix`]), in the cost's linear
//! term and in the cell rows' right-hand side alike, and the objective
//! point is the steady state that holds the cell's centre against the
//! disturbance ([`TargetMap`], Maeder, Borrelli & Morari, *Automatica* 45,
//! 2009):
//!
//! $$ \begin{bmatrix} A - I & B \\\\ S & 0 \end{bmatrix}
//!    \begin{bmatrix} x\_s \\\\ u\_s \end{bmatrix} =
//!    \begin{bmatrix} -\mu\_\delta \\\\ c \end{bmatrix}, $$
//!
//! `S` the rows of the position coordinates, `c` the Chebyshev centre; the
//! cost (11) penalises `X − X_s` and `U − U_s`.
//!
//! # `estimated`: the mean is not known
//!
//! Both observers estimate a constant input disturbance `d` with the
//! standard augmented model ([`augmented_model`], Pannocchia & Rawlings,
//! *AIChE J.* 49, 2003), after checking its detectability
//! ([`check_detectable`]), and the controller is the paper's, (7)–(17),
//! on the augmented plant ([`augmented_setup`]): its free response
//! `F_a x̂_a` contains `Σ_j A^j B_d d̂`, the term `G_δ M_Δ` of `feedforward`
//! with `μ_δ = B_d d̂` (the estimated disturbance used as the known one),
//! and the objective point is `(x_s, d̂)` with `(x_s, u_s)` the steady state
//! of [`TargetMap`] for that mean (zero weight on `d̂`, which no input
//! moves). The chance constraint accounts for the disturbance estimate's
//! error because it is part of the augmented error `ε_a = [x − x̂; d − d̂]`
//! whose moments Proposition 1 propagates and (15)–(16) stack; Proposition
//! 2 holds for the augmented plant because its `Σ_δ` is positive definite
//! (the random walk `Σ_w ≻ 0` that the model allows `d`).

mod augmented;
mod target;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::linalg::InputError;
use crate::paper::SetupError;

pub use augmented::{
    augmented_model, augmented_settings, augmented_setup, check_detectable, planar_acceleration,
};
pub use target::{AugmentedMean, SteadyStateTarget, TargetMap};

/// The default per-axis `Q_d` of the augmented 0.2 s prediction observer of
/// `estimated` (`docs/offset_free.md#estimated-the-mean-is-not-known`
/// tabulates the choices: larger values make the tightened cell empty at
/// most steps).
pub const DEFAULT_PREDICTION_Q_D: f64 = 0.01;
/// The default per-axis `Q_d` of the augmented 1 ms observer of
/// `estimated`: the augmented observer's slowest mode has a time constant
/// of 0.44 s (1.15 s at `Q_d = 10`, with which the fleet drifts by metres
/// before the estimate catches the §4.4 gust).
pub const DEFAULT_FAST_Q_D: f64 = 1000.0;
/// The default per-axis intensity `Σ_w` of the random walk the augmented
/// model allows the disturbance, (m/s²)²/s; positive, as Proposition 2 on
/// the augmented plant needs.
pub const DEFAULT_DISTURBANCE_WALK: f64 = 1e-6;

/// Extension beyond the paper: how a constant disturbance's mean enters the
/// controller (module docs). `Paper` by default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbancePolicy {
    /// The paper: `μ_δ` enters only the error statistics (15) through
    /// `μ_Δ`; the observers ignore it and the objective point is the
    /// policy's [`crate::TargetPolicy`].
    #[default]
    Paper,
    /// The known mean `μ_d` enters both observers, the prediction (7) and
    /// the objective point (a steady-state target).
    Feedforward,
    /// As `Feedforward`, with the mean estimated by an augmented observer
    /// ([`augmented_setup`]) instead of known.
    Estimated,
}

impl DisturbancePolicy {
    /// Whether the mean enters the observers and the prediction (every
    /// policy but [`DisturbancePolicy::Paper`]).
    #[must_use]
    pub fn is_offset_free(self) -> bool {
        self != Self::Paper
    }
}

impl std::fmt::Display for DisturbancePolicy {
    /// The scenario file's spelling: `paper`, `feedforward`, `estimated`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Paper => "paper",
            Self::Feedforward => "feedforward",
            Self::Estimated => "estimated",
        })
    }
}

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
    /// has rank below `n + n_d`, so the disturbance cannot be told apart
    /// from the state.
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
