//! Extension beyond the paper: a closed loop that is safe by construction
//! (`[controller] safeguard = "recursive"`; `docs/safety.md`).
//!
//! The paper's chance constraint holds for one open-loop prediction; in
//! closed loop the next problem can be infeasible (`docs/errata.md#e9`,
//! `docs/campaigns.md`). The safeguard makes every step have an optimum
//! (`docs/safety.md#the-formulation`):
//!
//! 1. **Indirect feedback** (Hewing, Wabersich & Zeilinger, Automatica 119,
//!    109095, 2020): a nominal state `z⁺ = A z + B v`, never reset, and
//!    `u = v + K (x̂ − z)` ([`SafeguardModel`]); `e = x̂ − z` and `ε` are
//!    driven by the noise alone, so the true position `z + e + ε` has a
//!    known mean and a covariance bounded by `P̄`; the constraints on `z` are
//!    tightened by that mean and `κ √(hᵀ P̄ h)`.
//! 2. **Cells of the plans** (Park, Kim et al., IEEE RA-L 2022, with the
//!    bisectors of (6); the buffered Voronoi cells of Zhou, Wang,
//!    Bandyopadhyay & Schwager, IEEE RA-L 2(2), 2017): the mean true
//!    position stays behind the bisectors of the agents' previous plans,
//!    less `κ σ̄ + r` (`σ̄² = λ_max(P̄)`, `r` the safety radius). Needs the
//!    neighbours' plans: an extension of the paper's Assumption 2.
//! 3. **A terminal constraint**: the nominal state at rest at the horizon's
//!    end.
//! 4. **The largest feasible confidence**: if the full back-off admits no
//!    plan, it is scaled by the largest feasible `λ ∈ [0, 1]`, reporting
//!    `κ_k = λ κ` and `P_k ≤ P` ([`SafeguardCase::Relaxed`]); only a
//!    problem infeasible at `λ = 0` is softened ([`SafeguardCase::Softened`]).
//!
//! The previous plan, shifted and extended at rest, then satisfies the next
//! step's constraints: feasibility by induction
//! (`docs/safety.md#recursive-feasibility`; `estimated`:
//! `docs/safety.md#under-estimated`). The step is
//! [`crate::Ccmpc::step_recursive`].

mod model;

pub use model::{SafeguardModel, SAFEGUARD_CHECK_REL};

use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::ext_tightening::{Level, Tightening};
use crate::linalg::Num;

/// Whether the closed loop is made safe by construction (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Safeguard {
    /// The paper's problem (10), exactly (the default).
    #[default]
    None,
    /// The recursive safeguard of the module docs.
    Recursive,
}

impl Safeguard {
    /// The name used in scenario files (`"none"`, `"recursive"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Safeguard::None => "none",
            Safeguard::Recursive => "recursive",
        }
    }
}

impl std::fmt::Display for Safeguard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// Why the safeguard cannot be built for a controller.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SafeguardError {
    /// An unsupported combination.
    #[error("safeguard = \"recursive\" does not support {what}")]
    Unsupported {
        /// What.
        what: String,
    },
    /// Rest is not an equilibrium of the model with zero input.
    #[error(
        "safeguard = \"recursive\" needs rest at any position to be an equilibrium with zero input: A e_{coordinate} - e_{coordinate} has an entry of {residual} (expected 0)",
        residual = Num(*residual)
    )]
    NoRest {
        /// The position coordinate (`"x"` or `"y"`).
        coordinate: &'static str,
        /// The largest entry of `A e − e`.
        residual: f64,
    },
    /// The horizon cannot bring the non-position states to rest.
    #[error("safeguard = \"recursive\" needs the horizon to bring every non-position state to rest: the terminal map has rank {rank}, expected {expected}")]
    TerminalRank {
        /// Its numerical rank.
        rank: usize,
        /// The number of non-position states.
        expected: usize,
    },
    /// The LQR gain `K` could not be computed.
    #[error("safeguard = \"recursive\": the LQR gain of (A, B) with Q_step, R_step: {0}")]
    Lqr(String),
    /// The deviation's stationary covariance could not be computed.
    #[error("safeguard = \"recursive\": the stationary covariance of the deviation: {0}")]
    Covariance(String),
    /// `Σ_ε(0)` exceeds the stationary covariance, so `Σ_∞` does not bound
    /// the first steps.
    #[error(
        "safeguard = \"recursive\" needs the initial error covariance below the stationary one: Σ_∞ − blkdiag(0, Σ_ε(0)) has eigenvalue {min_eigenvalue} (expected ≥ 0)",
        min_eigenvalue = Num(*min_eigenvalue)
    )]
    InitialCovariance {
        /// The smallest eigenvalue of `Σ_∞ − blkdiag(0, Σ_ε(0))`.
        min_eigenvalue: f64,
    },
    /// The safety radius is not a finite length `≥ 0`.
    #[error("safety_radius = {value}: expected a finite length >= 0 (m)", value = Num(*value))]
    SafetyRadius {
        /// The value given.
        value: f64,
    },
}

/// What the safeguard made of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SafeguardCase {
    /// The full back-off `κ` had an optimum: confidence `P`.
    Full,
    /// Only `κ_k = λ κ < κ` admits a plan: confidence `P_k < P`.
    Relaxed,
    /// Not even `λ = 0` is feasible: the cell rows were softened exactly and
    /// the least violation applied.
    Softened,
}

impl SafeguardCase {
    /// The name reports print (`"full"`, `"relaxed"`, `"softened"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            SafeguardCase::Full => "full",
            SafeguardCase::Relaxed => "relaxed",
            SafeguardCase::Softened => "softened",
        }
    }
}

/// An agent's nominal state under the safeguard, between steps.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalState {
    /// `z(k)` (`n`).
    pub z: DVector<f64>,
    /// The mean `μ_e(k)` of the deviation `e(k) = x̂(k) − z(k)`.
    pub mu_e: DVector<f64>,
    /// The mean `b(k)` of the estimation error `x(k) − x̂(k)`.
    pub bias: DVector<f64>,
}

impl NominalState {
    /// Starts from a first estimate: `z(0) = x̂(0)`, `μ_e(0) = 0`, `b(0) = 0`.
    #[must_use]
    pub fn start(x_hat: &DVector<f64>) -> Self {
        Self {
            z: x_hat.clone(),
            mu_e: DVector::zeros(x_hat.len()),
            bias: DVector::zeros(x_hat.len()),
        }
    }
}

/// The estimator's error mean `b` over one control period, `μ_d` constant:
/// `b⁺ = Φ_b (b − b_ss) + b_ss`. At the control period `Φ_b = A_L`,
/// `b_ss = (I − A_L)⁻¹ Φ μ_d` (Proposition 1); for §4's 1 ms observer
/// `Φ_b = (A_L^in)^200`; for a feedforward observer `b_ss = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasModel {
    /// `Φ_b` (`n × n`).
    pub Phi: nalgebra::DMatrix<f64>,
    /// `b_ss`, the steady-state bias under the current `μ_d`.
    pub b_ss: DVector<f64>,
}

impl BiasModel {
    /// `b(k + 1)` from `b(k)`.
    #[must_use]
    pub fn next(&self, b: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(b.len());
        self.next_into(b, &mut out);
        out
    }

    /// Writes `b(k + 1) = Φ_b (b(k) − b_ss) + b_ss` into `out`.
    pub fn next_into(&self, b: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.Phi, &(b - &self.b_ss), 0.0);
        *out += &self.b_ss;
    }
}

/// The means of a safeguarded agent over one control period with `μ_d`
/// held (`docs/safety.md#the-formulation`, item 1): `b` moves as
/// [`BiasModel`], and `μ_e⁺ = A_K μ_e + c`, with `c = μ_δ + A b − b⁺` the
/// estimate's mean drift beyond `A x̂ + B u`.
#[derive(Debug, Clone, Copy)]
pub struct MeanDynamics<'a> {
    /// `A_K = A + B K`.
    pub A_K: &'a nalgebra::DMatrix<f64>,
    /// The model's `A`.
    pub A: &'a nalgebra::DMatrix<f64>,
    /// `μ_δ = Φ μ_d`.
    pub mu_delta: &'a DVector<f64>,
    /// The estimator's bias dynamics.
    pub bias: &'a BiasModel,
}

impl MeanDynamics<'_> {
    /// Writes `b⁺` into `b_next` and the drift `c = μ_δ + A b − b⁺` into `c`.
    pub fn drift_into(&self, b: &DVector<f64>, b_next: &mut DVector<f64>, c: &mut DVector<f64>) {
        self.bias.next_into(b, b_next);
        c.copy_from(self.mu_delta);
        *c -= &*b_next;
        c.gemv(1.0, self.A, b, 1.0);
    }

    /// Advances `(μ_e, b)`, leaving the previous `b` in `scratch[0]` and
    /// `μ_e` in `scratch[2]`.
    pub fn advance(
        &self,
        mu_e: &mut DVector<f64>,
        b: &mut DVector<f64>,
        scratch: &mut [DVector<f64>; 3],
    ) {
        let [b_next, c, me_next] = scratch;
        self.drift_into(b, b_next, c);
        me_next.copy_from(c);
        me_next.gemv(1.0, self.A_K, mu_e, 1.0);
        std::mem::swap(mu_e, me_next);
        std::mem::swap(b, b_next);
    }
}

/// What the safeguard reports of a step ([`crate::StepReport::safeguard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SafeguardReport {
    /// The step's case.
    pub case: SafeguardCase,
    /// The policy's full back-off `κ`.
    pub kappa_full: f64,
    /// The applied plan's back-off `κ_k = λ κ` (`0` if softened).
    pub kappa: f64,
    /// `P_k`, the level of `κ_k` ([`confidence`]); 0 if softened (no
    /// guarantee).
    pub confidence: f64,
    /// The next step's nominal state.
    pub next: NominalState,
    /// The reference shared for the next step: the plan's mean true
    /// positions `w(k + 2 … k + N_p + 1 | k)`, the last one at rest.
    pub reference_next: Vec<[f64; 2]>,
    /// The first step's cell of the plans without back-off (rows `h`,
    /// right-hand sides `θ`): `W` and the bisectors for `k + 1`.
    pub first_cell: (Vec<[f64; 2]>, Vec<f64>),
    /// Whether the applied `v + K e` was clipped to the input set (10c) (the
    /// deviation is then not the linear process of the proof).
    pub input_clipped: bool,
    /// Neighbour references that coincided with the agent's own at some
    /// horizon step (their rows left out).
    pub coincident_references: usize,
}

/// Computes the back-off `κ` of `policy` at level `P` under the safeguard
/// (`dof = (n + p) N_p`, at most `rows` first-step cell rows).
///
/// The rule's uniform `κ` (the table of [`crate::ext_tightening`]);
/// `risk_allocation` keeps its Bonferroni split (reallocating would break
/// the induction).
///
/// # Errors
/// The policy's refusal of `P` or of no rows, as its message.
pub fn kappa(
    policy: Tightening,
    P: f64,
    N_p: usize,
    dof: usize,
    rows: usize,
) -> Result<f64, String> {
    Level::new(P, N_p, dof)
        .and_then(|level| policy.rule().kappa(&level, rows))
        .map_err(|e| e.to_string())
}

/// Computes `P_k`, the level whose back-off is `κ_k` (the inverse of
/// [`kappa`] in `P`), clamped to `[0, 1]`: `F_{χ²(dof)}(κ²)` (paper),
/// `F_{χ²(2N_p)}(κ²)` (positions), `1 − rows N_p Φ̄(κ)` (bonferroni, risk
/// allocation), `Φ(κ)` (individual).
#[must_use]
pub fn confidence(policy: Tightening, kappa: f64, N_p: usize, dof: usize, rows: usize) -> f64 {
    policy.rule().confidence(N_p, dof, kappa, rows)
}

/// Per horizon step `l = 1 … N_p`, the neighbour references bounding a cell.
pub type PlanNeighbours = Vec<Vec<[f64; 2]>>;

/// One row of a horizon step: the mean true position `p̄` must satisfy
/// `hᵀ p̄ ≤ θ − fixed − λ κ σ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeRow {
    /// The unit normal `h`.
    pub h: [f64; 2],
    /// The untightened right-hand side `θ` (a facet of `W`, or a bisector).
    pub theta: f64,
    /// The unscaled back-off: `r` on a bisector, 0 on a facet of `W`.
    pub fixed: f64,
    /// `σ` of `λ κ σ`: `√(hᵀ P̄ h)` on a facet of `W`, `σ̄` on a bisector.
    pub sigma: f64,
}

/// Builds the rows of one horizon step: `W`'s facets `(h_j, θ_j)` (unit
/// normals), then per neighbour reference `b` the bisector with the own
/// reference `a` (normal `(b − a)/|b − a|`, through `(a + b)/2`); a
/// neighbour at `a` is left out and counted.
#[must_use]
pub fn step_rows(
    model: &SafeguardModel,
    region: (&[[f64; 2]], &[f64]),
    own: [f64; 2],
    neighbours: &[[f64; 2]],
    safety_radius: f64,
) -> (Vec<SafeRow>, usize) {
    let (normals, offsets) = region;
    let mut rows = Vec::with_capacity(normals.len() + neighbours.len());
    for (h, &theta) in normals.iter().zip(offsets) {
        rows.push(SafeRow {
            h: *h,
            theta,
            fixed: 0.0,
            sigma: model.row_sigma(*h),
        });
    }
    let mut coincident = 0;
    for b in neighbours {
        let d = [b[0] - own[0], b[1] - own[1]];
        let len = d[0].hypot(d[1]);
        let scale = 1.0 + own[0].abs().max(own[1].abs());
        if len <= 1e-12 * scale {
            coincident += 1;
            continue;
        }
        let h = [d[0] / len, d[1] / len];
        let mid = [0.5 * (own[0] + b[0]), 0.5 * (own[1] + b[1])];
        rows.push(SafeRow {
            h,
            theta: h[0] * mid[0] + h[1] * mid[1],
            fixed: safety_radius,
            sigma: model.sigma_bar,
        });
    }
    (rows, coincident)
}

/// Lists, per agent, the agents whose references bound its cell at one
/// horizon step: all others up to [`ALL_PAIRS_MAX`] agents, else the
/// Delaunay neighbours (all others if the triangulation fails).
#[must_use]
pub fn reference_neighbours(points: &[[f64; 2]]) -> Vec<Vec<usize>> {
    let n = points.len();
    let all = || {
        (0..n)
            .map(|i| (0..n).filter(|&j| j != i).collect())
            .collect()
    };
    if n <= ALL_PAIRS_MAX {
        return all();
    }
    crate::eq06_voronoi_cell::delaunay_neighbours(points).unwrap_or_else(|_| all())
}

/// Lists, per agent and horizon step, the neighbour references bounding its
/// cell of the plans ([`reference_neighbours`] per step); `refs[i]` has
/// `N_p` points (a shorter one is held at its last point, an empty one
/// taken at the origin: callers pass `N_p` points, and
/// [`crate::experiment::VehicleRun`] refuses any other reference it is
/// given).
#[must_use]
pub fn plan_neighbours(refs: &[Vec<[f64; 2]>], N_p: usize) -> Vec<PlanNeighbours> {
    let at = |r: &Vec<[f64; 2]>, l: usize| r.get(l).or(r.last()).copied().unwrap_or([0.0, 0.0]);
    let per_step: Vec<Vec<Vec<usize>>> = (0..N_p)
        .map(|l| {
            let points: Vec<[f64; 2]> = refs.iter().map(|r| at(r, l)).collect();
            reference_neighbours(&points)
        })
        .collect();
    (0..refs.len())
        .map(|i| {
            (0..N_p)
                .map(|l| per_step[l][i].iter().map(|&j| at(&refs[j], l)).collect())
                .collect()
        })
        .collect()
}

/// The largest fleet whose cells take every other agent's bisector; above
/// it the Delaunay neighbours only, which bound the same cells.
pub const ALL_PAIRS_MAX: usize = 32;

#[cfg(test)]
mod tests;
