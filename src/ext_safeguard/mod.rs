//! Extension beyond the paper: a closed loop that is safe by construction
//! (`[controller] safeguard = "recursive"`; `docs/safety.md`).
//!
//! The paper's chance constraint holds for one open-loop prediction; in
//! closed loop the next problem is posed from a new estimate and new cells,
//! and can be infeasible, after which nothing is guaranteed
//! (`docs/errata.md#e9`, `docs/campaigns.md`). The safeguard changes the
//! problem each agent solves so that every step has an optimum:
//!
//! 1. **Indirect feedback** (Hewing, Wabersich & Zeilinger, Automatica 119,
//!    109095, 2020). Each agent keeps a nominal state `z`, `z⁺ = A z + B v`,
//!    started at its first estimate and never reset; it applies
//!    `u = v + K (x̂ − z)` with the LQR gain `K` ([`SafeguardModel`]). The
//!    deviation `e = x̂ − z` and the estimation error `ε` then form a linear
//!    system driven by the noise alone, which no decision changes, so the
//!    true position `z + e + ε` has a known mean and a covariance bounded by
//!    the stationary `P̄` at every time. The constraints act on `z`,
//!    tightened by that mean and `κ √(hᵀ P̄ h)`: a constraint on the *true*
//!    position, for the closed loop.
//! 2. **Cells of the plans** (the safe-corridor argument of Park, Kim et
//!    al., IEEE RA-L 2022, with the bisectors of the Voronoi cell (6)). The
//!    agents share their previous nominal plans; at horizon step `l` agent
//!    `i` keeps the mean of its true position on its side of the bisector of
//!    its and agent `j`'s previous planned positions for that time, less
//!    the margin `κ σ̄ + r` (`σ̄² = λ_max(P̄)`, `r` the safety radius), as in
//!    the buffered Voronoi cells of Zhou, Wang, Bandyopadhyay & Schwager
//!    (IEEE RA-L 2(2), 2017). This needs the neighbours' plans: an
//!    extension of the paper's Assumption 2.
//! 3. **A terminal constraint**: the nominal state is at rest at the end of
//!    the horizon, so a plan extended by one step of holding still is a
//!    plan ([`SafeguardModel`] eliminates the constraint from the decision).
//! 4. **The largest feasible confidence**: where the full back-off admits no
//!    plan (the start, a change of `μ_d`), the back-offs are scaled by the
//!    largest `λ ∈ [0, 1]` for which the problem is feasible (one LP, or a
//!    bisection on the back end's verdicts), and
//!    the step reports `κ_k = λ κ` and the confidence `P_k ≤ P` it stands
//!    for ([`SafeguardCase::Relaxed`]); only a problem infeasible without
//!    any back-off is softened ([`SafeguardCase::Softened`]).
//!
//! Then the previous plan, shifted by one step and extended at rest,
//! satisfies every constraint of the next step, so the problem stays
//! feasible by induction (`docs/safety.md#recursive-feasibility`).
//!
//! Under `disturbance = "estimated"` the feedback and the deviation are
//! those of the augmented plant's physical states, and the estimate's `d̂`
//! stands for the disturbance mean ([`SafeguardModel::step_mean`],
//! `docs/safety.md#under-estimated`).
//!
//! The agent's side (its nominal state and plan, the exchange of plans in a
//! fleet) is in [`crate::deployment`]; the step itself is
//! [`crate::Ccmpc::step_recursive`].

mod model;

pub use model::{SafeguardModel, SAFEGUARD_CHECK_REL};

use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};
use thiserror::Error;

use crate::eq13_chi_squared::alpha;
use crate::ext_tightening::{bonferroni, individual, positions, upper_tail, Tightening};

/// Whether the controller's closed loop is made safe by construction
/// (module docs). `None` by default: the paper's problem (10), exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Safeguard {
    /// The paper's problem (10) with the chosen tightening, fallbacks and
    /// softening as configured.
    #[default]
    None,
    /// Indirect feedback, cells of the plans, a terminal rest and the
    /// largest feasible confidence (module docs).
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
    /// A combination the safeguard does not support.
    #[error("safeguard = \"recursive\" does not support {what}")]
    Unsupported {
        /// What.
        what: String,
    },
    /// Holding still is not an equilibrium of the model with zero input.
    #[error("safeguard = \"recursive\" needs rest at any position to be an equilibrium with zero input: A e_{coordinate} - e_{coordinate} has an entry of {residual:e} (expected 0)")]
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
    /// `Σ_ε(0)` is larger than the stationary covariance, so `Σ_∞` does not
    /// bound the first steps.
    #[error("safeguard = \"recursive\" needs the initial error covariance below the stationary one: Σ_∞ − blkdiag(0, Σ_ε(0)) has eigenvalue {min_eigenvalue:e} (expected ≥ 0)")]
    InitialCovariance {
        /// The smallest eigenvalue of `Σ_∞ − blkdiag(0, Σ_ε(0))`.
        min_eigenvalue: f64,
    },
    /// The safety radius is not a finite length `≥ 0`.
    #[error("safety_radius = {value}: expected a finite length >= 0 (m)")]
    SafetyRadius {
        /// The value given.
        value: f64,
    },
}

/// What the safeguard made of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SafeguardCase {
    /// The problem with the full back-off `κ` had an optimum: the step's
    /// confidence is `P`.
    Full,
    /// Only a scaled back-off `κ_k = λ κ < κ` admits a plan (the largest
    /// such `λ`): the optimum of that problem, at confidence
    /// [`SafeguardReport::confidence`] `P_k < P`.
    Relaxed,
    /// Not even the problem without back-off (`λ = 0`) is feasible: its cell
    /// rows were softened exactly and the least violation applied.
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

/// The nominal state of an agent under the safeguard, between steps.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalState {
    /// `z(k)` (`n`).
    pub z: DVector<f64>,
    /// The mean `μ_e(k)` of the deviation `e(k) = x̂(k) − z(k)` over the
    /// noise from the start (`0` at the start).
    pub mu_e: DVector<f64>,
    /// The mean `b(k)` of the estimation error `x(k) − x̂(k)` of the
    /// observer that produces `x̂` (`0` at the start, where the estimate is
    /// the true state's mean).
    pub bias: DVector<f64>,
}

impl NominalState {
    /// The nominal state of an agent whose first estimate is `x_hat`:
    /// `z(0) = x̂(0)`, `μ_e(0) = 0`, `b(0) = 0`.
    #[must_use]
    pub fn start(x_hat: &DVector<f64>) -> Self {
        Self {
            z: x_hat.clone(),
            mu_e: DVector::zeros(x_hat.len()),
            bias: DVector::zeros(x_hat.len()),
        }
    }
}

/// How the mean `b` of the estimation error of the observer that produces
/// `x̂` moves over one control period under a constant `μ_d`:
/// `b⁺ = Φ_b (b − b_ss) + b_ss`. For an observer at the control period
/// itself `Φ_b = A_L` and `b_ss = (I − A_L)⁻¹ Φ μ_d` (Proposition 1's mean
/// recursion); for §4's 1 ms observer `Φ_b = (A_L^in)^200` and `b_ss` its
/// steady-state bias; for a feedforward observer `b_ss = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasModel {
    /// `Φ_b` (`n × n`).
    pub Phi: nalgebra::DMatrix<f64>,
    /// `b_ss`, the bias the mean converges to under the current `μ_d`.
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

    /// `b(k + 1) = Φ_b (b(k) − b_ss) + b_ss` written into `out`.
    pub fn next_into(&self, b: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.Phi, &(b - &self.b_ss), 0.0);
        *out += &self.b_ss;
    }
}

/// The means of a safeguarded agent over one control period with `μ_d`
/// held (docs/safety.md, item 1 of the formulation): the estimator's bias
/// moves as [`BiasModel`], and the deviation's mean as
/// `μ_e⁺ = A_K μ_e + c`, with `c = μ_δ + A b − b⁺` the estimate's mean drift
/// beyond `A x̂ + B u`. The one recursion of the step's means, its terminal
/// tail and the agent's fallback.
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
    /// `b⁺` into `b_next` and the drift `c = μ_δ + A b − b⁺` into `c`.
    pub fn drift_into(&self, b: &DVector<f64>, b_next: &mut DVector<f64>, c: &mut DVector<f64>) {
        self.bias.next_into(b, b_next);
        c.copy_from(self.mu_delta);
        *c -= &*b_next;
        c.gemv(1.0, self.A, b, 1.0);
    }

    /// One step of `(μ_e, b)` in place; `scratch` holds three vectors of
    /// the state's size, and after the call `scratch[0]` the previous `b`
    /// and `scratch[2]` the previous `μ_e`.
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
    /// Which case the step was.
    pub case: SafeguardCase,
    /// The policy's full back-off `κ`.
    pub kappa_full: f64,
    /// The back-off the applied plan satisfies, `κ_k = λ κ` (`κ` for
    /// [`SafeguardCase::Full`], `0` for [`SafeguardCase::Softened`]).
    pub kappa: f64,
    /// `P_k`, the policy's confidence level whose back-off is `κ_k`
    /// ([`confidence`]): `P` for a full step, `< P` for a relaxed one, 0
    /// for a softened one (no guarantee).
    pub confidence: f64,
    /// The nominal state and deviation mean of the next step.
    pub next: NominalState,
    /// The plan's mean true positions `w(k + 2 … k + N_p + 1 | k)`, the last
    /// one the plan extended at rest: what the agent shares for the next
    /// step's cells.
    pub reference_next: Vec<[f64; 2]>,
    /// The first step's cell of the plans, without back-off: `W` and the
    /// bisectors with every neighbour's reference for `k + 1` (rows `h`,
    /// right-hand sides `θ`), the cell whose exits a run counts.
    pub first_cell: (Vec<[f64; 2]>, Vec<f64>),
    /// Whether the applied `v + K e` left the input set (10c) and was
    /// clipped to it (the deviation is then not the linear process of the
    /// proof for that step).
    pub input_clipped: bool,
    /// Neighbour references that coincided with the agent's own at some
    /// horizon step (no bisector: the row was left out).
    pub coincident_references: usize,
}

/// The back-off `κ` of `policy` at level `P` under the safeguard, for a
/// horizon `N_p`, a state with `n` entries and `p` outputs, and a first-step
/// cell of at most `rows` rows (the region's facets and the other agents).
///
/// `paper`: `√α` of (13); `positions`: `√χ²_{2N_p}⁻¹(P)`; `bonferroni` and
/// `risk_allocation` (whose uniform split the safeguard keeps: reallocating
/// from step to step would break the induction): `Φ⁻¹(1 − (1 − P)/(rows
/// N_p))`; `individual`: `Φ⁻¹(P)`.
///
/// # Errors
/// The policy's own refusal of `P` or of no rows, as its message.
pub fn kappa(
    policy: Tightening,
    P: f64,
    N_p: usize,
    dof: usize,
    rows: usize,
) -> Result<f64, String> {
    match policy {
        Tightening::Paper => alpha(dof, P).map(f64::sqrt).map_err(|e| e.to_string()),
        Tightening::Positions => positions::kappa(N_p, P).map_err(|e| e.to_string()),
        Tightening::Bonferroni | Tightening::RiskAllocation => {
            bonferroni::kappa(P, rows, N_p).map_err(|e| e.to_string())
        }
        Tightening::Individual => individual::kappa(P).map_err(|e| e.to_string()),
    }
}

/// `P_k`, the level of `policy` whose back-off is `κ_k` (the inverse of
/// [`kappa`] in `P`, with the same `N_p`, `dof` and `rows`), clamped to
/// `[0, 1]`: `F_{χ²(dof)}(κ²)` (paper), `F_{χ²(2N_p)}(κ²)` (positions),
/// `1 − rows N_p Φ̄(κ)` (bonferroni, risk allocation), `Φ(κ)` (individual).
#[must_use]
pub fn confidence(policy: Tightening, kappa: f64, N_p: usize, dof: usize, rows: usize) -> f64 {
    let k = kappa.max(0.0);
    let chi = |dof: usize| {
        ChiSquared::new(dof as f64)
            .map(|d| d.cdf(k * k))
            .unwrap_or(0.0)
    };
    let p = match policy {
        Tightening::Paper => chi(dof),
        Tightening::Positions => chi(2 * N_p),
        Tightening::Bonferroni | Tightening::RiskAllocation => {
            1.0 - (rows * N_p) as f64 * upper_tail(k)
        }
        Tightening::Individual => 1.0 - upper_tail(k),
    };
    p.clamp(0.0, 1.0)
}

/// Per horizon step `l = 1 … N_p`, the references of the agents whose
/// bisector bounds an agent's cell of the plans at `k + l`.
pub type PlanNeighbours = Vec<Vec<[f64; 2]>>;

/// One row of a horizon step of the safeguard's problem: the mean of the
/// true position `p̄` must satisfy `hᵀ p̄ ≤ θ − fixed − λ κ σ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeRow {
    /// The unit normal `h`.
    pub h: [f64; 2],
    /// The untightened right-hand side `θ` (a facet of `W`, or the bisector
    /// of two references).
    pub theta: f64,
    /// The back-off that does not scale with `λ`: the safety radius `r` on
    /// a bisector, 0 on a facet of `W`.
    pub fixed: f64,
    /// The standard deviation the back-off `λ κ σ` scales: `√(hᵀ P̄ h)` on
    /// a facet of `W`, `σ̄` on a bisector.
    pub sigma: f64,
}

/// The rows of one horizon step: `W`'s facets `(h_j, θ_j)` (unit normals),
/// then one bisector per neighbour reference `b` of the agent's own
/// reference `a` (normal `(b − a)/|b − a|`, through `(a + b)/2`), leaving
/// out a neighbour at `a` itself (returned in the count).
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

/// The agents whose references bound agent `i`'s cell at one horizon step,
/// for every agent: every other agent for fleets of at most
/// [`ALL_PAIRS_MAX`] agents, else the Delaunay neighbours of the references
/// (every other agent again if the triangulation refuses them, e.g. two
/// references at one point).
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

/// For every agent, per horizon step, the references of the agents whose
/// bisector bounds its cell of the plans ([`reference_neighbours`] of each
/// step's references): `refs[i]` is agent `i`'s reference, `N_p` points
/// each (a shorter one is held at its last point; an empty one at
/// `fill(i)`).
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

/// The largest fleet whose cells of the plans take every other agent's
/// bisector ([`reference_neighbours`]); above it, the Delaunay neighbours
/// only, which bound the same cells.
pub const ALL_PAIRS_MAX: usize = 32;

#[cfg(test)]
mod tests;
