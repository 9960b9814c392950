//! The choices the paper leaves open in the deployment loop: `μ_ε(k−1)`,
//! the objective point, and the input when (10) has no optimum
//! (`docs/errata.md#e9`, `#e10`, `#e14`). Defaults are the crate's reading
//! of the paper; alternatives are compared in `examples/policies.rs` and
//! `docs/reproduction.md`.

use serde::{Deserialize, Serialize};

/// How the controller's mean estimation error `μ_ε(k−1)` is obtained
/// (`docs/errata.md#e14`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuEpsPolicy {
    /// Proposition 1's `μ_ε(k) = A_L μ_ε(k−1) + μ_δ` at `T_s^out` (the
    /// literal reading of §3).
    #[default]
    Propagated,
    /// The steady-state bias `(I − A_L^in)⁻¹ μ_δ^in` of the estimating 1 ms
    /// observer (Fig. 1, §4) for the current `μ_d`
    /// ([`crate::Plant::steady_state_bias_map`]).
    FastObserverSteadyState,
    /// `μ_ε = 0`.
    Zero,
}

/// The objective point `(x⁰, u⁰)` of each agent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetPolicy {
    /// §4.2: `x⁰` the Chebyshev centre at rest (other coordinates 0),
    /// `u⁰ = 0`.
    #[default]
    Paper,
    /// `u⁰` solves `x⁰ = A x⁰ + B u⁰ + μ_δ` in least squares for the known
    /// `μ_d`, clipped to the input bound (`docs/errata.md#e10`).
    WindCompensated,
}

/// What the agent applies when its QP has no optimum.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InfeasiblePolicy {
    /// The previous optimal plan shifted while it lasts, else the
    /// unconstrained optimum of (11) clipped to (10c).
    #[default]
    ShiftPreviousPlan,
    /// The softened plan of an infeasible QP ([`crate::CcmpcSettings::soften`],
    /// [`crate::ext_soft_constraints`]; [`AppliedInput::Softened`]), kept as
    /// the last plan (extension beyond the paper); a failed softened solve
    /// ([`crate::StepOutcome::SolverFailed`]) falls back as
    /// [`InfeasiblePolicy::ShiftPreviousPlan`]. Needs a controller with
    /// softening ([`crate::AgentError::SofteningDisabled`]).
    Soften,
}

/// How an agent computes its cell's Chebyshev centre (§2.2).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CentreRoute {
    /// clarabel's LP ([`crate::geometry::chebyshev_centre`]), the reference.
    #[default]
    Clarabel,
    /// Vertex enumeration
    /// ([`crate::geometry::chebyshev::chebyshev_centre_fast`]), clarabel where
    /// it cannot decide (extension beyond the paper, for speed). Agrees to
    /// `1e-9 · scale` on random cells (`proofs_tests/fast_routes.rs`); on
    /// nearly rectangular cells the centre is ill-conditioned, and the
    /// noise-free §4.4 loops part by up to `1.3e-4` m after the gust
    /// (`docs/performance.md#centre-route`).
    Enumeration,
}

/// The policies of one agent; `Default` is the crate's reading of the paper.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgentPolicies {
    /// How `μ_ε(k−1)` is obtained.
    pub mu_eps: MuEpsPolicy,
    /// The objective point.
    pub target: TargetPolicy,
    /// What to apply when a QP has no optimum.
    pub infeasible: InfeasiblePolicy,
    /// How the Chebyshev centre is computed.
    #[serde(default)]
    pub centre: CentreRoute,
}

/// What an agent applied over a control step, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AppliedInput {
    /// The step's optimal `u*(k)`.
    Optimal,
    /// The last optimal plan, shifted by this many steps
    /// ([`InfeasiblePolicy::ShiftPreviousPlan`]).
    ShiftedPlan(usize),
    /// The unconstrained optimum of (11), clipped to the input set (10c).
    ClippedUnconstrained,
    /// The softened plan's first input ([`crate::StepOutcome::Softened`],
    /// [`InfeasiblePolicy::Soften`]) (extension beyond the paper).
    Softened,
    /// The first input of the problem relaxed to its largest feasible
    /// confidence ([`crate::StepOutcome::Relaxed`]) (extension beyond the
    /// paper, `safeguard = "recursive"`).
    Relaxed,
}
