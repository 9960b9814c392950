//! The per-step CCMPC controller: equations (7)–(17) assembled into one solve.
//!
//! At control step `k` an agent knows its estimate `x̂(k)`, its Voronoi cell
//! `V_i(k) = {x : H_{i,W} x ≤ θ_i}`, the objective point `(x⁰, u⁰)`, the
//! known perturbation mean `μ_d`, and the moments `Σ_ε(k−1)`, `μ_ε(k−1)` of
//! its estimation error. [`Ccmpc::step`] then
//!
//! 1. builds `Σ_Ξ(k)` (15)–(16) and certifies it (Proposition 2),
//! 2. builds `μ_Ξ(k)` (15) from `μ_ε(k−1)` and `μ_Δ = 1_{N_p} ⊗ Φ μ_d`,
//! 3. extends the cell (§2.2), stacks it over the horizon (12) and computes
//!    the tightening `b` (17) with `α` from (13) — or, as an extension
//!    beyond the paper, by the policy of [`CcmpcSettings::tightening`]
//!    ([`crate::ext_tightening`]; the iterative risk allocation re-solves
//!    step 4 and reports in [`StepReport::risk_allocation`]),
//! 4. assembles the QP (10)–(11) and solves it with the chosen back end,
//! 5. reports the outcome: an optimum `U*`, or an explicit
//!    [`StepOutcome::Infeasible`] / [`StepOutcome::SolverFailed`] that the
//!    caller must handle (`docs/errata.md#e9`: the tightened cell is often
//!    empty; the controller never substitutes a silent zero input) — or,
//!    as an extension beyond the paper with [`CcmpcSettings::soften`] set,
//!    the infeasible QP's cell rows softened exactly
//!    ([`crate::ext_soft_constraints`]) and [`StepOutcome::Softened`]. A
//!    feasible QP is never softened: its step is [`StepOutcome::Optimal`]
//!    exactly as without the setting.
//!
//! Everything that does not change between steps (the prediction matrices,
//! the Hessian, the noise part of `Σ_E`, `α`) is computed once in
//! [`Ccmpc::new`] and shared, read-only, by every clone of the controller
//! (one per agent of a fleet).
//!
//! **Proposition 2 at run time.** `Σ_Ξ(k)` is certified through its split
//! `C + F̃ Σ_ε(k−1) F̃ᵀ`, with `C` certified once in [`Ccmpc::new`]
//! ([`SigmaXiSplit`]): each step costs a 4 × 4 certificate of `Σ_ε(k−1)`.
//!
//! **Cost of a step** (`docs/performance.md`). The tightening (17) is
//! computed by the block route of [`crate::eq17_closed_form_bound`] from the
//! position covariances `P_l` of the split, in `O(s N_p)`; the cell rows
//! (12) are written by their position route
//! ([`crate::eq12_cell_constraint::write_position_rows`]) into a QP buffer
//! of the layout of (10) ([`crate::eq10_problem::qp_with_input_rows`]) kept
//! between steps.

mod parts;
mod safeguard;
mod settings;
mod types;

pub use safeguard::{RecursiveInput, BISECTION_STEPS, RELAX_GAP, TAIL_STEPS};
pub use settings::CcmpcSettings;
pub use types::{ControllerError, Plan, StepInput, StepOutcome, StepReport};

use parts::{stacked_positions, CellBound, PredictionTerms};

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::deployment::Plant;
use crate::eq07_prediction::{feedforward_matrix, EstimatePrediction};
use crate::eq08_error_prediction::ErrorPrediction;
use crate::eq10_problem::{qp_with_input_rows, InputSet, ObjectivePoint};
use crate::eq11_cost::{CondensedCost, CostWeights};
use crate::eq12_cell_constraint::{position_rows, recession_direction};
use crate::eq13_chi_squared::{alpha, degrees_of_freedom};
use crate::eq15_disturbance_covariance::DisturbanceModel;
use crate::eq16_error_covariance::StackedNoise;
use crate::eq17_closed_form_bound::{block_bound, PositionRows};
use crate::ext_offset_free::DisturbancePolicy;
use crate::ext_safeguard::{Safeguard, SafeguardModel};
use crate::ext_tightening::bonferroni::KappaCache;
use crate::ext_tightening::risk_allocation::{allocate, Trial};
use crate::ext_tightening::{individual, positions, RowMoments, Tightening};
use crate::geometry::chebyshev::chebyshev_centre_fast;
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_vec_len, cholesky_certificate, same_bits,
    InputError,
};
use crate::prop1_error_covariance::ErrorMoments;
use crate::prop2_positive_definite::{PositionCovariance, SigmaXiSplit};
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpStatus};

/// The chance-constrained MPC of one agent, with its constant data
/// precomputed, generic over the QP back end (clarabel by default).
///
/// Cloning is cheap: the constant data are shared (an [`Arc`]); each clone
/// has its own back end, covariance cache and QP buffer.
#[derive(Debug, Clone)]
pub struct Ccmpc<B: QpBackend = ClarabelBackend> {
    data: Arc<Constant>,
    backend: B,
    /// The covariance-derived data of the last `Σ_ε(k−1)`: the moments
    /// converge, so consecutive steps usually share them.
    cache: Option<CovarianceCache>,
    /// `G_ε μ_E(k)` of the last `μ_ε(k−1)` and `μ_δ`: converged means
    /// (and a constant `μ_d`) repeat it to the bit.
    means: Option<MeanCache>,
    /// The QP of the last step, overwritten in place.
    qp: DenseQp,
    /// `κ` of [`Tightening::Bonferroni`] for the last number of cell rows.
    bonferroni: KappaCache,
    /// Extension: the safeguard's `κ` for the last row bound
    /// ([`Ccmpc::step_recursive`]).
    safe_kappa: Option<(usize, f64)>,
    /// Extension: the safeguard's `λ` of the last step (the bisection's
    /// first bracket).
    safe_lambda: Option<f64>,
}

/// What a controller computes once.
#[derive(Debug)]
struct Constant {
    plant: Plant,
    settings: CcmpcSettings,
    alpha: f64,
    /// `κ` of [`Tightening::Positions`] or [`Tightening::Individual`]
    /// (fixed per controller); `None` for the other policies.
    fixed_kappa: Option<f64>,
    prediction: EstimatePrediction,
    disturbance: DisturbanceModel,
    cost: CondensedCost,
    input: InputSet,
    /// Position rows of `G_u` (`2 N_p × m N_p`, [`position_rows`]).
    G_u_pos: DMatrix<f64>,
    /// Proposition 2's split of `Σ_Ξ(k)`, certified once.
    split: SigmaXiSplit,
    /// Cholesky factorisation of the Hessian `P` of (11) (certified in
    /// [`Ccmpc::new`]), for the unconstrained optimum.
    P_cholesky: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// Degrees of freedom `(n + p) N_p` of (13).
    dof: usize,
    /// Extension: the safeguard's input back-off `κ_u = Φ⁻¹(P)`.
    kappa_u: f64,
    /// Extension: the safeguard's data under
    /// [`crate::ext_safeguard::Safeguard::Recursive`], else `None`.
    safeguard: Option<SafeguardModel>,
    /// Extension: `G_δ` of [`feedforward_matrix`] under
    /// [`DisturbancePolicy::Feedforward`] ([`crate::ext_offset_free`]),
    /// else `None`.
    G_delta: Option<DMatrix<f64>>,
}

/// `Σ_ε(k−1)` and what Proposition 2 and (17) derive from the `Σ_Ξ(k)` it
/// gives.
#[derive(Debug, Clone)]
struct CovarianceCache {
    Sigma_eps_prev: DMatrix<f64>,
    /// `P_l`, the position covariances of (17).
    P_blocks: Vec<PositionCovariance>,
    /// `λ_min(Σ_Ξ(k))`.
    min_eigenvalue: f64,
}

/// The mean of the predicted error for one `μ_ε(k−1)` and `μ_δ`, kept
/// for the next step ([`Ccmpc`]'s `cached_mean`).
#[derive(Debug, Clone)]
struct MeanCache {
    mu_eps_prev: DVector<f64>,
    mu_delta: DVector<f64>,
    /// `G_ε μ_E(k)`.
    G_eps_mu: DVector<f64>,
}

impl Ccmpc<ClarabelBackend> {
    /// A controller for `plant` with the clarabel back end.
    ///
    /// # Errors
    /// As [`Ccmpc::with_backend`].
    pub fn new(plant: &Plant, settings: CcmpcSettings) -> Result<Self, ControllerError> {
        Self::with_backend(plant, settings, ClarabelBackend::default())
    }
}

impl<B: QpBackend> Ccmpc<B> {
    /// A controller for `plant` (its model enters (7), its observer's gain
    /// `L` and `A_L` enter (7)–(8), its `Σ_δ`, `Σ_γ` enter Proposition 1
    /// and (15)–(16)) with the QP back end `backend`.
    ///
    /// # Errors
    /// [`ControllerError`] if the settings are invalid for the plant's
    /// dimensions, or `Σ_Ξ` at `Σ_ε = 0` or the Hessian of (11) is not
    /// certified positive definite.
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
        let fixed_kappa = match settings.tightening {
            Tightening::Positions => Some(positions::kappa(N_p, settings.P)?),
            Tightening::Individual => Some(individual::kappa(settings.P)?),
            _ => None,
        };
        // Under `estimated` the disturbance is a state of the plant's model
        // (ext_offset_free::augmented_setup): the paper's prediction holds.
        let G_delta = if settings.disturbance == DisturbancePolicy::Feedforward {
            Some(feedforward_matrix(model.A(), N_p)?)
        } else {
            None
        };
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
        let dof = degrees_of_freedom(n, model.p(), N_p);
        let kappa_u = individual::kappa(settings.P)?;
        let data = Constant {
            kappa_u,
            dof,
            safeguard,
            G_delta,
            fixed_kappa,
            alpha: alpha(dof, settings.P)?,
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
            bonferroni: KappaCache::default(),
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
        self.data.alpha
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

    /// `μ_δ = Φ μ_d` for the controller's sampling period.
    ///
    /// # Errors
    /// [`InputError`] if `mu_d` has not `n` finite entries.
    pub fn mu_delta(&self, mu_d: &DVector<f64>) -> Result<DVector<f64>, InputError> {
        let model = self.data.plant.model();
        check_vec_len("mu_d", mu_d, model.n())?;
        check_finite_vec("mu_d", mu_d)?;
        Ok(model.Phi() * mu_d)
    }

    /// `Σ_ε(k)`, `μ_ε(k)` from `Σ_ε(k−1)`, `μ_ε(k−1)` and the known `μ_d`,
    /// by Proposition 1's recursion with the controller's `A_L`, `L`, `Σ_δ`
    /// and `Σ_γ`. Under [`DisturbancePolicy::Feedforward`]
    /// ([`crate::ext_offset_free`]) the observer adds `μ_δ` itself, the
    /// error's disturbance `δ − μ_δ` has mean 0, and the mean recursion is
    /// `μ_ε(k) = A_L μ_ε(k−1)`.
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

    /// The mean of the error's disturbance: `μ_δ`, or 0 under
    /// [`DisturbancePolicy::Feedforward`] (the observer subtracts it).
    fn error_mu_delta(&self, mu_d: &DVector<f64>) -> Result<DVector<f64>, InputError> {
        let mu_delta = self.mu_delta(mu_d)?;
        Ok(if self.data.G_delta.is_some() {
            DVector::zeros(mu_delta.len())
        } else {
            mu_delta
        })
    }

    /// The QP (10) of the last step, as handed to the back end (empty
    /// before the first step): `min ½ Uᵀ P U + qᵀ U` s.t. the `s N_p` cell
    /// rows (12) with (17), then the `2 m N_p` input rows (10c).
    #[must_use]
    pub fn last_qp(&self) -> &DenseQp {
        &self.qp
    }

    /// `G_ε μ_E(k)` ([`Ccmpc::mean_response`]): the cached one when
    /// `μ_ε(k−1)` and `μ_δ` are the cached ones to the bit (so it is what
    /// recomputing would give, bit for bit), else computed and cached.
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
    /// `λ_min(Σ_Ξ(k))` (Proposition 2): the cached ones when `Σ_ε(k−1)`
    /// is the cached `Σ_ε(k−1)` to the bit (`same_bits`: `−0.0` is not
    /// `0.0`, so the cache gives what recomputing would), else from the split
    /// `Σ_Ξ(k) = C + F̃ Σ_ε(k−1) F̃ᵀ` with `C` certified once (module docs).
    fn covariance_blocks(
        &mut self,
        Sigma_eps_prev: &DMatrix<f64>,
    ) -> Result<CovarianceCache, ControllerError> {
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

    /// One control step: builds and solves (10) with the bound (17).
    ///
    /// # Errors
    /// [`ControllerError`] for malformed input (wrong dimensions, non-finite
    /// values), a cell that is not bounded
    /// ([`ControllerError::UnboundedCell`]: no rows, one half-plane, …), an
    /// uncertified `Σ_Ξ`, an empty cell, or a back end that
    /// refuses the problem (the softened one included). An infeasible QP
    /// is an outcome, not an error: see [`StepOutcome`]. With
    /// [`CcmpcSettings::soften`], an infeasible QP whose cell is not empty
    /// is softened and solved again ([`StepOutcome::Softened`]);
    /// [`StepReport::iterations`] then counts both solves.
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepReport, ControllerError> {
        let data = Arc::clone(&self.data);
        let d = &*data;
        let model = d.plant.model();
        let (n, m, N_p) = (model.n(), model.m(), d.settings.N_p);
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
        let moments = input.moments_prev;
        check_vec_len("mu_eps", moments.mu_eps(), n)?;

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
        let policy = d.settings.tightening;
        let route = match policy {
            Tightening::Paper => {
                CellBound::Fixed(block_bound(input.H_W, &cov.P_blocks, &means, d.alpha)?)
            }
            Tightening::RiskAllocation => {
                CellBound::Allocated(RowMoments::new(input.H_W, &cov.P_blocks, &means)?)
            }
            Tightening::Positions | Tightening::Bonferroni | Tightening::Individual => {
                let rm = RowMoments::new(input.H_W, &cov.P_blocks, &means)?;
                let kappa = match d.fixed_kappa {
                    Some(kappa) => kappa,
                    None => self.bonferroni.kappa(d.settings.P, s, N_p)?,
                };
                CellBound::Fixed(rm.bound_uniform(kappa))
            }
        };
        self.cache = Some(cov);

        // (10) with (12): H_{i,u} G_u U ≤ θ_{i,u} − H_{i,u} F x̂ + b.
        let rows = s * N_p;
        if self.qp.h.len() != rows + 2 * m * N_p || self.qp.q.len() != m * N_p {
            self.qp = qp_with_input_rows(&d.cost.P, &d.input, rows)?;
        }
        let free_pos = stacked_positions(&free, layout, N_p);
        self.qp.q.copy_from(&q);
        let (b, sol, risk_allocation) = match route {
            CellBound::Allocated(rm) => {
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
            CellBound::Fixed(b) => {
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
