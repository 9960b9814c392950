//! The choices the paper leaves open in the deployment loop, named: how
//! `μ_ε(k−1)` is obtained, which objective point is tracked, and what is
//! applied when the QP (10) has no optimum (`docs/errata.md#e9`,
//! `#e10`, `#e14`). The defaults are the crate's reading of the paper; the alternatives are there to
//! be compared (`examples/policies.rs`, `docs/reproduction.md`).

use serde::{Deserialize, Serialize};

/// How `μ_ε(k−1)`, the mean estimation error the controller assumes, is
/// obtained (the paper does not say: `docs/errata.md#e14`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuEpsPolicy {
    /// Proposition 1's recursion `μ_ε(k) = A_L μ_ε(k−1) + μ_δ` with the
    /// prediction model at `T_s^out` (the literal reading of §3).
    #[default]
    Propagated,
    /// The steady-state bias of the observer that actually produces the
    /// estimate (the 1 ms observer of Fig. 1 in §4), `(I − A_L^in)⁻¹ μ_δ^in`,
    /// for the current `μ_d` ([`crate::Plant::steady_state_bias_map`]).
    FastObserverSteadyState,
    /// `μ_ε = 0`: the controller ignores the estimate's bias.
    Zero,
}

/// The objective point `(x⁰, u⁰)` of each agent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetPolicy {
    /// §4.2: `x⁰` the Chebyshev centre at rest (the position coordinates of
    /// the state set to the centre, every other coordinate 0), `u⁰ = 0`.
    #[default]
    Paper,
    /// `u⁰` solves `x⁰ = A x⁰ + B u⁰ + μ_δ` in the least-squares sense for
    /// the known `μ_d`, each entry clipped to its input bound
    /// (`docs/errata.md#e10`).
    WindCompensated,
}

/// What the agent applies when its QP has no optimum.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InfeasiblePolicy {
    /// The previous optimal plan shifted by one step while it lasts, else
    /// the unconstrained optimum of (11) clipped to the input set (10c).
    #[default]
    ShiftPreviousPlan,
    /// Extension beyond the paper: the controller softens the cell rows of
    /// an infeasible QP exactly ([`crate::CcmpcSettings::soften`],
    /// [`crate::ext_soft_constraints`]) and the agent applies the softened
    /// plan's first input ([`AppliedInput::Softened`]), keeping the plan as
    /// its last plan. A step whose softened solve fails
    /// ([`crate::StepOutcome::SolverFailed`]) falls back as
    /// [`InfeasiblePolicy::ShiftPreviousPlan`]. An agent refuses this
    /// policy on a controller without softening
    /// ([`crate::AgentError::SofteningDisabled`]).
    Soften,
}

/// How an agent computes its cell's Chebyshev centre, the objective point
/// of §2.2.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CentreRoute {
    /// clarabel's LP ([`crate::geometry::chebyshev_centre`]), the
    /// reference.
    #[default]
    Clarabel,
    /// Extension beyond the paper, for speed (large fleets, with the
    /// active-set back end: no interior-point solve in a step): the vertex
    /// enumeration ([`crate::geometry::chebyshev::chebyshev_centre_fast`]),
    /// which defines the centre by the same refinement and falls back to
    /// clarabel where it cannot decide. The two agree to `1e-9 · scale` on
    /// random cells (`proofs_tests/fast_routes.rs`), but the midpoint of a
    /// nearly rectangular cell's optimal segment is ill-conditioned: in
    /// the noise-free §4.4 run the closed loops part by up to `1.3e-4` m
    /// after the gust (`docs/performance.md#centre-route`).
    Enumeration,
}

/// The policies of one agent; `Default` is the crate's reading of the
/// paper (propagated `μ_ε`, §4.2's objective point, shifted plan, the
/// centre by clarabel's LP).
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
    /// Extension beyond the paper: the first input of the softened plan of
    /// an infeasible QP ([`crate::StepOutcome::Softened`],
    /// [`InfeasiblePolicy::Soften`]).
    Softened,
    /// Extension beyond the paper (`safeguard = "recursive"`): the first
    /// input of the optimum of the problem relaxed to its largest feasible
    /// confidence ([`crate::StepOutcome::Relaxed`]).
    Relaxed,
}
