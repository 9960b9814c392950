//! What one CCMPC step takes, what it returns, and why it can refuse.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::eq10_problem::ObjectivePoint;
use crate::eq11_cost::CostError;
use crate::eq13_chi_squared::ChanceError;
use crate::ext_safeguard::{SafeguardError, SafeguardReport};
use crate::ext_soft_constraints::SoftError;
use crate::ext_tightening::{RiskAllocationReport, TighteningError};
use crate::geometry::GeometryError;
use crate::linalg::{InputError, Num};
use crate::prop1_error_covariance::{ErrorMoments, Prop1Error};
use crate::prop2_positive_definite::Prop2Error;
use crate::qp::{QpError, QpStatus};

/// A controller that cannot be built or a step that cannot be posed; an
/// infeasible QP is *not* an error but [`StepOutcome::Infeasible`].
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ControllerError {
    /// Malformed matrices or vectors.
    #[error(transparent)]
    Input(#[from] InputError),
    /// Invalid chance level.
    #[error(transparent)]
    Chance(#[from] ChanceError),
    /// Invalid cost weights.
    #[error(transparent)]
    Cost(#[from] CostError),
    /// The error moments are invalid (Proposition 1).
    #[error(transparent)]
    Prop1(#[from] Prop1Error),
    /// `Σ_Ξ` is not certified positive definite (Proposition 2).
    #[error(transparent)]
    Prop2(#[from] Prop2Error),
    /// The QP back end refused the problem.
    #[error(transparent)]
    Qp(#[from] QpError),
    /// The cell `H_{i,W} x ≤ θ_i` is empty (its Chebyshev LP is infeasible).
    #[error("the cell H_W x <= theta is empty: its Chebyshev LP is {status} (expected a non-empty cell)")]
    EmptyCell {
        /// The Chebyshev LP's status.
        status: QpStatus,
    },
    /// The cell `H_{i,W} x ≤ θ_i` is not a bounded polygon: some `d ≠ 0` has
    /// `H_W d ≤ 0`, so (12) would not keep the agent in a cell of (6).
    #[error(
        "H_W has {rows} rows that do not bound the cell: H_W d <= 0 for d = ({}, {}); \
         expected a bounded cell (at least 3 rows whose normals positively span the plane)",
        Num(direction[0]),
        Num(direction[1])
    )]
    UnboundedCell {
        /// The number of rows of `H_W`.
        rows: usize,
        /// A direction `d ≠ 0` with `H_W d ≤ 0` (`(1, 0)` for no rows).
        direction: [f64; 2],
    },
    /// The cell could not be examined.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The tightening policy failed ([`crate::ext_tightening`]).
    #[error(transparent)]
    Tightening(#[from] TighteningError),
    /// The softening ([`super::CcmpcSettings::soften`]) has invalid weights
    /// or failed ([`crate::ext_soft_constraints`]).
    #[error("softening the cell rows: {0}")]
    Soft(#[from] SoftError),
    /// The safeguard cannot be built (extension beyond the paper).
    #[error(transparent)]
    Safeguard(#[from] SafeguardError),
    /// [`super::Ccmpc::step_recursive`] with `safeguard = "none"` (extension
    /// beyond the paper).
    #[error("a recursive step needs a controller with safeguard = \"recursive\" (found \"none\")")]
    SafeguardOff,
    /// A safeguarded step's back-off could not be computed (extension beyond
    /// the paper).
    #[error("the safeguarded step: {0}")]
    SafeguardStep(String),
}

/// What one control step needs to know (§3.2).
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// The state estimate `x̂(k)` (`n`).
    pub x_hat: &'a DVector<f64>,
    /// The planar cell `H_{i,W}` (`s × 2`) of (6).
    pub H_W: &'a DMatrix<f64>,
    /// Its right-hand side `θ_i` (`s`).
    pub theta: &'a DVector<f64>,
    /// The objective point `(x⁰, u⁰)`.
    pub objective: &'a ObjectivePoint,
    /// The known noise mean `μ_d` (`n`), constant over the horizon.
    pub mu_d: &'a DVector<f64>,
    /// `Σ_ε(k−1)` and `μ_ε(k−1)`.
    pub moments_prev: &'a ErrorMoments,
}

/// The optimal plan of a solved step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// `U*(k)`, the optimal input sequence (`m N_p`).
    pub U: DVector<f64>,
    /// `u*(k)`, its first input (`m`), applied.
    pub u: DVector<f64>,
    /// The optimal value of (11), `J(k) = ½ U*ᵀ P U* + qᵀ U*`.
    pub cost: f64,
}

/// The conclusion of one step.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// The QP was solved: apply `plan.u`.
    Optimal(Plan),
    /// The tightened constraints (12) with (17) and (10c) are infeasible (a
    /// solver certificate); the caller chooses what to apply.
    Infeasible {
        /// The back end's status ([`QpStatus::Infeasible`] or
        /// [`QpStatus::AlmostInfeasible`]).
        status: QpStatus,
    },
    /// (10) was infeasible, so its cell rows (12) were softened exactly
    /// ([`SoftenedQp::problem_10`](crate::ext_soft_constraints::SoftenedQp::problem_10),
    /// (10c) kept hard): `plan.u` violates the tightened cell by at most
    /// `max_slack` (extension beyond the paper,
    /// [`super::CcmpcSettings::soften`]). A feasible QP is never softened.
    Softened {
        /// The softened optimum; `plan.cost` is (11) without the slack
        /// penalty.
        plan: Plan,
        /// `max_i σ_i`, the largest violation of a tightened cell row (m for
        /// unit normals).
        max_slack: f64,
    },
    /// The back-offs were scaled to the largest feasible level, so `plan`'s
    /// constraints hold at `confidence < P` (extension beyond the paper,
    /// [`super::Ccmpc::step_recursive`]).
    Relaxed {
        /// The optimum of the relaxed problem.
        plan: Plan,
        /// `P_k`, the confidence of its back-off.
        confidence: f64,
    },
    /// The back end stopped without an optimum or a proof of infeasibility
    /// (iteration limit, numerical error, reduced accuracy).
    SolverFailed {
        /// The back end's status.
        status: QpStatus,
        /// Its last iterate, for diagnosis only.
        last_iterate: DVector<f64>,
    },
}

impl StepOutcome {
    /// Returns the plan of an `Optimal`, `Softened` or `Relaxed` outcome.
    #[must_use]
    pub fn plan(&self) -> Option<&Plan> {
        match self {
            StepOutcome::Optimal(p)
            | StepOutcome::Softened { plan: p, .. }
            | StepOutcome::Relaxed { plan: p, .. } => Some(p),
            _ => None,
        }
    }

    /// Returns the status of the solve that gave this answer:
    /// [`QpStatus::Solved`] for any plan (tell them apart with
    /// [`StepOutcome::label`]).
    #[must_use]
    pub fn status(&self) -> QpStatus {
        match self {
            StepOutcome::Optimal(_)
            | StepOutcome::Softened { .. }
            | StepOutcome::Relaxed { .. } => QpStatus::Solved,
            StepOutcome::Infeasible { status } | StepOutcome::SolverFailed { status, .. } => {
                *status
            }
        }
    }

    /// Returns the outcome's name as reports print it: `"solved"`,
    /// `"softened"`, `"relaxed"`, else `self.status().to_string()`
    /// (`"infeasible"`, `"max_iterations"`, …).
    ///
    /// # Example
    /// ```
    /// use ccmpc::{qp::QpStatus, StepOutcome};
    /// let o = StepOutcome::Infeasible { status: QpStatus::AlmostInfeasible };
    /// assert_eq!(o.label(), "almost_infeasible");
    /// assert_eq!(o.label(), o.status().to_string());
    /// ```
    #[must_use]
    pub fn label(&self) -> &'static str {
        match self {
            StepOutcome::Optimal(_) => "solved",
            StepOutcome::Softened { .. } => "softened",
            StepOutcome::Relaxed { .. } => "relaxed",
            StepOutcome::Infeasible { status } | StepOutcome::SolverFailed { status, .. } => {
                status.label()
            }
        }
    }
}

/// Everything a step computed, whatever its outcome.
#[derive(Debug, Clone, PartialEq)]
#[must_use = "the step may be infeasible: look at `outcome`"]
pub struct StepReport {
    /// The outcome.
    pub outcome: StepOutcome,
    /// The tightening `b` of (17) or of the chosen [`crate::ext_tightening`]
    /// policy (`s N_p`): row `l s + j` tightens facet `j` at step `l + 1`.
    pub tightening: DVector<f64>,
    /// The right-hand side `θ_{i,u} − H_{i,u} F x̂ + b` of the cell rows.
    pub cell_rhs: DVector<f64>,
    /// The back end's iterations (hard and softened solves together).
    pub iterations: u32,
    /// A certified lower bound on `λ_min(Σ_Ξ(k))` (Proposition 2): `λ_min`
    /// at `Σ_ε(k−1) = 0`, a bound for every `Σ_ε(k−1) ⪰ 0`.
    pub sigma_Xi_min_eigenvalue_bound: f64,
    /// The allocation of
    /// [`Tightening::RiskAllocation`](crate::ext_tightening::Tightening::RiskAllocation)
    /// and its QP solves ([`RiskAllocationReport::iterations`]) (extension
    /// beyond the paper); else `None`.
    pub risk_allocation: Option<RiskAllocationReport>,
    /// The safeguard's report ([`super::Ccmpc::step_recursive`]) (extension
    /// beyond the paper); `None` for the paper's step.
    pub safeguard: Option<SafeguardReport>,
}
