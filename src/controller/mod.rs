//! The per-step CCMPC controller: equations (7)–(17) assembled into one solve.
//!
//! Given the estimate `x̂(k)`, the Voronoi cell
//! `V_i(k) = {x : H_{i,W} x ≤ θ_i}`, the objective point `(x⁰, u⁰)`, the
//! known mean `μ_d` and the moments `Σ_ε(k−1)`, `μ_ε(k−1)`, [`Ccmpc::step`]
//!
//! 1. builds `Σ_Ξ(k)` (15)–(16) and certifies it (Proposition 2),
//! 2. builds `μ_Ξ(k)` (15) from `μ_ε(k−1)` and `μ_Δ = 1_{N_p} ⊗ Φ μ_d`,
//! 3. extends the cell (§2.2), stacks it over the horizon (12) and computes
//!    the tightening `b` (17) with `α` from (13), or (extension beyond the
//!    paper) by the policy of [`CcmpcSettings::tightening`]
//!    ([`crate::ext_tightening`]),
//! 4. assembles the QP (10)–(11) and solves it with the chosen back end,
//! 5. reports an optimum `U*`, or an explicit [`StepOutcome::Infeasible`] /
//!    [`StepOutcome::SolverFailed`] that the caller must handle
//!    (`docs/errata.md#e9`: the tightened cell is often empty; no silent
//!    zero input), or (extension beyond the paper, [`CcmpcSettings::soften`])
//!    [`StepOutcome::Softened`]. A feasible QP is never softened.
//!
//! Constant data are computed once and shared by clones. `Σ_Ξ(k)` is
//! certified through its split `C + F̃ Σ_ε(k−1) F̃ᵀ`, `C` certified once
//! ([`SigmaXiSplit`]). Cost of a step: `docs/performance.md`.

mod parts;
mod safeguard;
mod settings;
mod types;

pub use safeguard::{RecursiveInput, BISECTION_STEPS, RELAX_GAP, TAIL_STEPS};
pub use settings::CcmpcSettings;
pub use types::{ControllerError, Plan, StepInput, StepOutcome, StepReport};

use parts::{stacked_positions, PredictionTerms};

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::eq07_prediction::EstimatePrediction;
use crate::eq08_error_prediction::ErrorPrediction;
use crate::eq10_problem::{qp_with_input_rows, InputSet, ObjectivePoint};
use crate::eq11_cost::{CondensedCost, CostWeights};
use crate::eq12_cell_constraint::{position_rows, recession_direction};
use crate::eq13_chi_squared::degrees_of_freedom;
use crate::eq15_disturbance_covariance::DisturbanceModel;
use crate::eq16_error_covariance::StackedNoise;
use crate::eq17_closed_form_bound::PositionRows;
use crate::ext_safeguard::{Safeguard, SafeguardModel};
use crate::ext_tightening::risk_allocation::{allocate, Trial};
use crate::ext_tightening::{
    individual, CellStatistics, Level, RowBound, TighteningError, TighteningRule,
};
use crate::geometry::chebyshev::chebyshev_centre_fast;
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_vec_len, cholesky_certificate, same_bits,
    InputError,
};
use crate::plant::Plant;
use crate::prop1_error_covariance::ErrorMoments;
use crate::prop2_positive_definite::{PositionCovariance, SigmaXiSplit};
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpStatus};

/// The chance-constrained MPC of one agent, generic over the QP back end
/// (clarabel by default); cheap to clone (shared constant data, an [`Arc`]).
#[derive(Debug, Clone)]
pub struct Ccmpc<B: QpBackend = ClarabelBackend> {
    data: Arc<Constant>,
    backend: B,
    /// The covariance-derived data of the last `Σ_ε(k−1)`.
    cache: Option<CovarianceCache>,
    /// `G_ε μ_E(k)` of the last `μ_ε(k−1)` and `μ_δ`.
    means: Option<MeanCache>,
    /// The QP of the last step, overwritten in place.
    qp: DenseQp,
    /// The tightening's `κ` for the last number of cell rows.
    kappa: Option<(usize, f64)>,
    /// The safeguard's `κ` for the last row bound (extension).
    safe_kappa: Option<(usize, f64)>,
    /// The safeguard's `λ` of the last step (extension).
    safe_lambda: Option<f64>,
}

/// What a controller computes once.
#[derive(Debug)]
struct Constant {
    plant: Plant,
    settings: CcmpcSettings,
    /// `P`, `N_p`, the degrees of freedom `(n + p) N_p` and `α` of (13).
    level: Level,
    /// The tightening policy's rule ([`crate::ext_tightening`]).
    rule: &'static dyn TighteningRule,
    prediction: EstimatePrediction,
    disturbance: DisturbanceModel,
    cost: CondensedCost,
    input: InputSet,
    /// Position rows of `G_u` (`2 N_p × m N_p`, [`position_rows`]).
    G_u_pos: DMatrix<f64>,
    /// Proposition 2's split of `Σ_Ξ(k)`, certified once.
    split: SigmaXiSplit,
    /// Cholesky factor of the Hessian `P` of (11).
    P_cholesky: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// The safeguard's input back-off `κ_u = Φ⁻¹(P)` (extension).
    kappa_u: f64,
    /// The safeguard's data, if on (extension).
    safeguard: Option<SafeguardModel>,
    /// `G_δ` under `feedforward` ([`crate::ext_offset_free`]) (extension).
    G_delta: Option<DMatrix<f64>>,
}

/// `Σ_ε(k−1)` and what Proposition 2 and (17) derive from it.
#[derive(Debug, Clone)]
struct CovarianceCache {
    Sigma_eps_prev: DMatrix<f64>,
    /// `P_l`, the position covariances of (17).
    P_blocks: Vec<PositionCovariance>,
    /// `λ_min(Σ_Ξ(k))`.
    min_eigenvalue: f64,
}

/// The predicted error's mean for one `μ_ε(k−1)` and `μ_δ`.
#[derive(Debug, Clone)]
struct MeanCache {
    mu_eps_prev: DVector<f64>,
    mu_delta: DVector<f64>,
    /// `G_ε μ_E(k)`.
    G_eps_mu: DVector<f64>,
}

impl Ccmpc<ClarabelBackend> {
    /// Builds a controller for `plant` with the clarabel back end.
    ///
    /// # Errors
    /// As [`Ccmpc::with_backend`].
    pub fn new(plant: &Plant, settings: CcmpcSettings) -> Result<Self, ControllerError> {
        Self::with_backend(plant, settings, ClarabelBackend::default())
    }
}

impl<B: QpBackend> Ccmpc<B> {
    /// Builds a controller for `plant` (model in (7), `L`, `A_L` in (7)–(8),
    /// `Σ_δ`, `Σ_γ` in Proposition 1 and (15)–(16)) with `backend`.
    ///
    /// # Errors
    /// [`ControllerError`] for settings invalid for the plant, or `Σ_Ξ` at
    /// `Σ_ε = 0` or the Hessian of (11) not certified positive definite.
    pub fn with_backend(
        plant: &Plant,
        settings: CcmpcSettings,
        backend: B,
    ) -> Result<Self, ControllerError> {
        let model = plant.model();
        let (n, m) = (model.n(), model.m());
        settings.validate(n, m)?;
        let N_p = settings.N_p;
        let observer = plant.observer();
        let (L, A_L) = (observer.L(), observer.A_L());
        let prediction = EstimatePrediction::new(model.A(), model.B(), model.C(), L, N_p)?;
        let disturbance = DisturbanceModel::new(
            ErrorPrediction::new(A_L, L, N_p)?,
            StackedNoise::new(plant.Sigma_delta(), plant.Sigma_gamma(), N_p)?,
        )?;
        let I = DMatrix::identity(N_p, N_p);
        let weights =
            CostWeights::new(I.kronecker(&settings.Q_step), I.kronecker(&settings.R_step))?;
        let cost = CondensedCost::new(&prediction.G_u, &weights)?;
        let layout = model.layout();
        let disturbance_rows = PositionRows::new(&prediction.G_eps, &prediction.G_gamma, layout)?;
        let G_u_pos = position_rows(&prediction.G_u, layout, N_p)?;
        let input = InputSet::uniform(&settings.u_max, N_p)?;
        let split = SigmaXiSplit::new(&disturbance, &disturbance_rows)?;
        cholesky_certificate("P", &cost.P)?;
        let P_cholesky =
            cost.P
                .clone()
                .cholesky()
                .ok_or_else(|| InputError::NotPositiveDefinite {
                    name: "P".to_owned(),
                    min_eigenvalue: f64::NAN,
                    margin: 0.0,
                })?;
        let qp = qp_with_input_rows(&cost.P, &input, 0)?;
        // Under `estimated` the disturbance is a state of the plant's model
        // (ext_offset_free::augmented_setup): the paper's prediction holds.
        let G_delta = settings.disturbance.prediction_matrix(model.A(), N_p)?;
        let safeguard = match settings.safeguard {
            Safeguard::None => None,
            Safeguard::Recursive => Some(SafeguardModel::new(
                plant,
                &prediction,
                &cost.P,
                (&settings.Q_step, &settings.R_step),
                settings.disturbance,
            )?),
        };
        let level = Level::new(settings.P, N_p, degrees_of_freedom(n, model.p(), N_p))?;
        let rule = settings.tightening.rule();
        rule.kappa(&level, 1)?; // the policy's refusal of P, at construction
        let kappa_u = individual::kappa(settings.P)?;
        let data = Constant {
            kappa_u,
            safeguard,
            G_delta,
            level,
            rule,
            plant: plant.clone(),
            settings,
            prediction,
            disturbance,
            cost,
            input,
            G_u_pos,
            split,
            P_cholesky,
        };
        Ok(Self {
            data: Arc::new(data),
            backend,
            cache: None,
            means: None,
            qp,
            kappa: None,
            safe_kappa: None,
            safe_lambda: None,
        })
    }

    /// The plant the controller predicts with.
    #[must_use]
    pub fn plant(&self) -> &Plant {
        &self.data.plant
    }

    /// The level `α` of (13).
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.data.level.alpha
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &CcmpcSettings {
        &self.data.settings
    }

    /// The prediction model (7).
    #[must_use]
    pub fn prediction(&self) -> &EstimatePrediction {
        &self.data.prediction
    }

    /// The disturbance statistics (15)–(16).
    #[must_use]
    pub fn disturbance(&self) -> &DisturbanceModel {
        &self.data.disturbance
    }

    /// The condensed cost (11).
    #[must_use]
    pub fn cost(&self) -> &CondensedCost {
        &self.data.cost
    }

    /// The input set (10c).
    #[must_use]
    pub fn input_set(&self) -> &InputSet {
        &self.data.input
    }

    /// The QP back end.
    #[must_use]
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// Computes `μ_δ = Φ μ_d` for the controller's sampling period.
    ///
    /// # Errors
    /// [`InputError`] if `mu_d` has not `n` finite entries.
    pub fn mu_delta(&self, mu_d: &DVector<f64>) -> Result<DVector<f64>, InputError> {
        let model = self.data.plant.model();
        check_vec_len("mu_d", mu_d, model.n())?;
        check_finite_vec("mu_d", mu_d)?;
        Ok(model.Phi() * mu_d)
    }

    /// Advances the moments to `Σ_ε(k)`, `μ_ε(k)` by Proposition 1; under
    /// `feedforward` `μ_ε(k) = A_L μ_ε(k−1)`.
    ///
    /// # Errors
    /// [`ControllerError`] if the moments are malformed or `Σ_ε(k)` is not
    /// certified positive definite.
    pub fn advance_moments(
        &self,
        prev: &ErrorMoments,
        mu_d: &DVector<f64>,
    ) -> Result<ErrorMoments, ControllerError> {
        let mu_delta = self.error_mu_delta(mu_d)?;
        Ok(self.data.plant.advance_moments(prev, &mu_delta)?)
    }

    /// The error's disturbance mean: `μ_δ`, or 0 under `feedforward`.
    fn error_mu_delta(&self, mu_d: &DVector<f64>) -> Result<DVector<f64>, InputError> {
        let mu_delta = self.mu_delta(mu_d)?;
        Ok(if self.data.G_delta.is_some() {
            DVector::zeros(mu_delta.len())
        } else {
            mu_delta
        })
    }

    /// The QP (10) of the last step (empty before the first):
    /// `min ½ Uᵀ P U + qᵀ U` s.t. the `s N_p` cell rows (12) with (17), then
    /// the `2 m N_p` input rows (10c).
    #[must_use]
    pub fn last_qp(&self) -> &DenseQp {
        &self.qp
    }

    /// `G_ε μ_E(k)` ([`Ccmpc::mean_response`]), cached on bit-equal inputs.
    fn cached_mean(
        &mut self,
        mu_eps_prev: &DVector<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<DVector<f64>, ControllerError> {
        if let Some(c) = &self.means {
            if same_bits(&c.mu_eps_prev, mu_eps_prev) && same_bits(&c.mu_delta, mu_delta) {
                return Ok(c.G_eps_mu.clone());
            }
        }
        let G_eps_mu = self.mean_response(mu_eps_prev, mu_delta)?;
        self.means = Some(MeanCache {
            mu_eps_prev: mu_eps_prev.clone(),
            mu_delta: mu_delta.clone(),
            G_eps_mu: G_eps_mu.clone(),
        });
        Ok(G_eps_mu)
    }

    /// The position covariances `P_l` of (17) and a certified lower bound on
    /// `λ_min(Σ_Ξ(k))` (Proposition 2), cached on a bit-equal `Σ_ε(k−1)`.
    fn covariance_blocks(
        &mut self,
        Sigma_eps_prev: &DMatrix<f64>,
    ) -> Result<CovarianceCache, ControllerError> {
        // Bit equality (`−0.0` is not `0.0`): a hit gives what recomputing would.
        if let Some(c) = self.cache.take() {
            if same_bits(&c.Sigma_eps_prev, Sigma_eps_prev) {
                return Ok(c);
            }
        }
        let up = self.data.split.update(Sigma_eps_prev)?;
        Ok(CovarianceCache {
            Sigma_eps_prev: Sigma_eps_prev.clone(),
            P_blocks: up.P_blocks,
            min_eigenvalue: up.min_eigenvalue_bound,
        })
    }

    /// Performs one control step: solves (10) with the bound (17).
    ///
    /// # Errors
    /// [`ControllerError`] for malformed input, an unbounded cell
    /// ([`ControllerError::UnboundedCell`]), an uncertified `Σ_Ξ`, an empty
    /// cell ([`ControllerError::EmptyCell`]), or a back end that refuses the
    /// (hard or softened) problem. An infeasible QP is an outcome, not an
    /// error: see [`StepOutcome`].
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepReport, ControllerError> {
        let data = Arc::clone(&self.data);
        let d = &*data;
        let model = d.plant.model();
        let (n, m, N_p) = (model.n(), model.m(), d.settings.N_p);
        let s = input.H_W.nrows();
        check_step_input(input, n, m)?;
        let moments = input.moments_prev;

        // (15)–(16) and Proposition 2, once per covariance.
        let cov = self.covariance_blocks(moments.Sigma_eps())?;
        let lmin = cov.min_eigenvalue;
        let mu_delta = self.mu_delta(input.mu_d)?;
        let mean = self.cached_mean(moments.mu_eps(), &mu_delta)?;
        let PredictionTerms { free, G_eps_mu, q } =
            self.prediction_terms(input, &mu_delta, mean)?;

        // (17) by the block route: G μ_Ξ = G_ε μ_E (μ_Γ = 0).
        let layout = model.layout();
        let means = stacked_positions(&G_eps_mu, layout, N_p);
        // The paper's (17), or an extension's κ (crate::ext_tightening).
        let kappa = cached_kappa(&mut self.kappa, d.rule, &d.level, s)?;
        let cell = CellStatistics {
            H_W: input.H_W,
            covariances: &cov.P_blocks,
            means: &means,
        };
        // Malformed statistics are the step's input error, as the paper's
        // route reports them.
        let route = d.rule.bound(&d.level, &cell, kappa).map_err(|e| match e {
            TighteningError::Input(e) => ControllerError::Input(e),
            e => e.into(),
        })?;
        self.cache = Some(cov);

        // (10) with (12): H_{i,u} G_u U ≤ θ_{i,u} − H_{i,u} F x̂ + b.
        let rows = s * N_p;
        if self.qp.h.len() != rows + 2 * m * N_p || self.qp.q.len() != m * N_p {
            self.qp = qp_with_input_rows(&d.cost.P, &d.input, rows)?;
        }
        let free_pos = stacked_positions(&free, layout, N_p);
        self.qp.q.copy_from(&q);
        let (b, sol, risk_allocation) = match route {
            RowBound::Allocated(rm) => {
                let a = allocate(&rm, d.settings.P, &d.settings.risk_allocation, |b| {
                    let sol = self.solve_cell(input, &free_pos, b)?;
                    let qp = &self.qp;
                    let slack = qp.h.rows(0, rows) - qp.G.rows(0, rows) * &sol.x;
                    Ok::<_, ControllerError>(Trial {
                        solved: sol.status == QpStatus::Solved,
                        cost: sol.objective,
                        slack,
                        payload: sol,
                    })
                })?;
                if !a.is_last_trial {
                    self.write_cell(input, &free_pos, &a.b)?;
                }
                (a.b, a.payload, Some(a.report))
            }
            RowBound::Fixed(b) => {
                let sol = self.solve_cell(input, &free_pos, &b)?;
                (b, sol, None)
            }
        };
        let mut soft_iterations = 0;
        let outcome = match sol.status {
            QpStatus::Solved => StepOutcome::Optimal(Plan {
                u: sol.x.rows(0, m).into_owned(),
                cost: d.cost.value(&q, &sol.x),
                U: sol.x,
            }),
            status if status.is_infeasible() => {
                // Is the cell itself empty (a caller's error), or only its
                // tightened version (an outcome)? The Chebyshev LP decides.
                let cheb = chebyshev_centre_fast(input.H_W, input.theta)?;
                if cheb.status.is_infeasible() {
                    return Err(ControllerError::EmptyCell {
                        status: cheb.status,
                    });
                }
                match d.settings.soften {
                    None => StepOutcome::Infeasible { status },
                    Some(weights) => {
                        let (outcome, its) = self.soften(weights, &q)?;
                        soft_iterations = its;
                        outcome
                    }
                }
            }
            // Every other status is a failure of the back end, never a
            // verdict on the problem: in particular the Hessian P of (11)
            // is certified ≻ 0 and (10c) bounds U, so the QP always has a
            // minimiser when feasible, and an "unbounded" status can only
            // be numerical (clarabel's is mapped to NumericalError, see
            // `qp::clarabel_backend`).
            status => StepOutcome::SolverFailed {
                status,
                last_iterate: sol.x,
            },
        };
        Ok(StepReport {
            outcome,
            tightening: b,
            cell_rhs: self.qp.h.rows(0, rows).into_owned(),
            iterations: sol.iterations + soft_iterations,
            sigma_Xi_min_eigenvalue_bound: lmin,
            risk_allocation,
            safeguard: None,
        })
    }
}

/// `κ` of `rule` at `level` for `rows` rows, cached in `slot`.
fn cached_kappa(
    slot: &mut Option<(usize, f64)>,
    rule: &dyn TighteningRule,
    level: &Level,
    rows: usize,
) -> Result<f64, TighteningError> {
    match *slot {
        Some((r, k)) if r == rows => Ok(k),
        _ => {
            let k = rule.kappa(level, rows)?;
            *slot = Some((rows, k));
            Ok(k)
        }
    }
}

/// Refuses a step's malformed input: the estimate, the cell (`s × 2`,
/// finite, bounded), the objective and the error mean.
fn check_step_input(input: &StepInput<'_>, n: usize, m: usize) -> Result<(), ControllerError> {
    let s = input.H_W.nrows();
    check_vector("x_hat", input.x_hat, n)?;
    check_shape("H_W", input.H_W, s, 2)?;
    check_vec_len("theta", input.theta, s)?;
    check_finite("H_W", input.H_W)?;
    check_finite_vec("theta", input.theta)?;
    if let Some(direction) = recession_direction(input.H_W) {
        return Err(ControllerError::UnboundedCell { rows: s, direction });
    }
    check_objective(input.objective, n, m)?;
    Ok(check_vec_len("mu_eps", input.moments_prev.mu_eps(), n)?)
}

/// Refuses a vector `v` named `name` that has not `n` finite entries.
fn check_vector(name: &str, v: &DVector<f64>, n: usize) -> Result<(), InputError> {
    check_vec_len(name, v, n)?;
    check_finite_vec(name, v)
}

/// Refuses an objective point whose `x⁰` has not `n` finite entries or
/// whose `u⁰` has not `m` (the lengths first, then the values).
fn check_objective(objective: &ObjectivePoint, n: usize, m: usize) -> Result<(), InputError> {
    check_vec_len("x0", &objective.x0, n)?;
    check_vec_len("u0", &objective.u0, m)?;
    check_finite_vec("x0", &objective.x0)?;
    check_finite_vec("u0", &objective.u0)
}
