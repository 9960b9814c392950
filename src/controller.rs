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
//!    the tightening `b` (17) with `α` from (13),
//! 4. assembles the QP (10)–(11) and solves it with the chosen back end,
//! 5. reports the outcome: an optimum `U*`, or an explicit
//!    [`StepOutcome::Infeasible`] / [`StepOutcome::SolverFailed`] that the
//!    caller must handle (NOTES.md item 9: the tightened cell is often
//!    empty; the controller never substitutes a silent zero input).
//!
//! Everything that does not change between steps (the prediction matrices,
//! the Hessian, the noise part of `Σ_E`, `α`) is computed once in
//! [`Ccmpc::new`].

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::eq02_discretisation::DiscreteModel;
use crate::eq03_observer::Observer;
use crate::eq07_prediction::EstimatePrediction;
use crate::eq08_error_prediction::ErrorPrediction;
use crate::eq10_problem::{assemble_qp, InputSet, ObjectivePoint};
use crate::eq11_cost::{CondensedCost, CostError, CostWeights};
use crate::eq12_cell_constraint::{extend_cell, HorizonCell};
use crate::eq13_chi_squared::{alpha, degrees_of_freedom, ChanceError};
use crate::eq15_disturbance_covariance::{constant_mu_Delta, DisturbanceModel};
use crate::eq16_error_covariance::StackedNoise;
use crate::eq17_closed_form_bound::closed_form_bound;
use crate::geometry::{chebyshev_centre, GeometryError};
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_vec_len, cholesky_certificate, InputError,
};
use crate::prop1_error_covariance::{ErrorMoments, Prop1Error};
use crate::prop2_positive_definite::{certify_sigma_Xi, Prop2Error};
use crate::qp::{ClarabelBackend, QpBackend, QpError, QpStatus};

/// The controller's design parameters (§4.2 by default).
#[derive(Debug, Clone, PartialEq)]
pub struct CcmpcSettings {
    /// Prediction horizon `N_p` (§4.2: 10).
    pub N_p: usize,
    /// Chance level `P` of (13) (§4.2: 0.999).
    pub P: f64,
    /// Per-step state weight; `Q = I_{N_p} ⊗ Q_step` (§4.2: `diag(10, 1, 10, 1)`).
    pub Q_step: DMatrix<f64>,
    /// Per-step input weight; `R = I_{N_p} ⊗ R_step` (§4.2: `100 I₂`).
    pub R_step: DMatrix<f64>,
    /// Per-step input bound `u_max` of (10c) (§4.2: `π/6` rad per angle).
    pub u_max: DVector<f64>,
}

impl Default for CcmpcSettings {
    /// The values of §4.2.
    fn default() -> Self {
        Self {
            N_p: 10,
            P: 0.999,
            Q_step: DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 10.0, 1.0])),
            R_step: DMatrix::identity(2, 2) * 100.0,
            u_max: DVector::from_element(2, std::f64::consts::FRAC_PI_6),
        }
    }
}

impl CcmpcSettings {
    /// Sets the horizon `N_p`.
    #[must_use]
    pub fn with_horizon(mut self, N_p: usize) -> Self {
        self.N_p = N_p;
        self
    }

    /// Sets the chance level `P`.
    #[must_use]
    pub fn with_probability(mut self, P: f64) -> Self {
        self.P = P;
        self
    }

    /// Sets the per-step weights `Q_step`, `R_step`.
    #[must_use]
    pub fn with_weights(mut self, Q_step: DMatrix<f64>, R_step: DMatrix<f64>) -> Self {
        self.Q_step = Q_step;
        self.R_step = R_step;
        self
    }

    /// Sets the per-step input bound `u_max`.
    #[must_use]
    pub fn with_input_bound(mut self, u_max: DVector<f64>) -> Self {
        self.u_max = u_max;
        self
    }

    /// Checks the settings against a model with `n` states and `m` inputs.
    ///
    /// # Errors
    /// [`ControllerError`] naming the offending setting.
    pub fn validate(&self, n: usize, m: usize) -> Result<(), ControllerError> {
        crate::eq09_block_toeplitz::check_horizon(self.N_p)?;
        alpha(1, self.P)?;
        check_shape("Q_step", &self.Q_step, n, n)?;
        check_shape("R_step", &self.R_step, m, m)?;
        check_vec_len("u_max", &self.u_max, m)?;
        InputSet::uniform(&self.u_max, 1)?;
        CostWeights::new(self.Q_step.clone(), self.R_step.clone())?;
        Ok(())
    }
}

/// A controller that cannot be built or a step that cannot be posed.
///
/// An infeasible QP is *not* an error: it is [`StepOutcome::Infeasible`].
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
    /// The cell `H_{i,W} x ≤ θ_i` contains no point (its Chebyshev LP is
    /// infeasible).
    #[error("the cell H_W x <= theta is empty: its Chebyshev LP is {status} (expected a non-empty cell)")]
    EmptyCell {
        /// The Chebyshev LP's status.
        status: QpStatus,
    },
    /// The cell could not be examined.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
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
    /// The known mean `μ_d` of the process noise (`n`), taken constant
    /// over the horizon.
    pub mu_d: &'a DVector<f64>,
    /// `Σ_ε(k−1)` and `μ_ε(k−1)`.
    pub moments_prev: &'a ErrorMoments,
}

/// The optimal plan of a solved step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// `U*(k)`, the optimal input sequence (`m N_p`).
    pub U: DVector<f64>,
    /// `u*(k)`, its first input (`m`), the one applied.
    pub u: DVector<f64>,
    /// The optimal value of (11), `J(k) = ½ U*ᵀ P U* + qᵀ U*`.
    pub cost: f64,
}

/// The conclusion of one step.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    /// The QP was solved: apply `plan.u`.
    Optimal(Plan),
    /// The tightened constraints (12) with (17) and (10c) admit no input
    /// sequence (the solver found a certificate of infeasibility). The
    /// caller chooses what to apply.
    Infeasible {
        /// The back end's status ([`QpStatus::Infeasible`] or
        /// [`QpStatus::AlmostInfeasible`]).
        status: QpStatus,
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
    /// The plan if the step was solved.
    #[must_use]
    pub fn plan(&self) -> Option<&Plan> {
        match self {
            StepOutcome::Optimal(p) => Some(p),
            _ => None,
        }
    }

    /// The back end's status.
    #[must_use]
    pub fn status(&self) -> QpStatus {
        match self {
            StepOutcome::Optimal(_) => QpStatus::Solved,
            StepOutcome::Infeasible { status } | StepOutcome::SolverFailed { status, .. } => {
                *status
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
    /// The tightening `b` of (17) (`s N_p`): row `l s + j` tightens facet
    /// `j` at horizon step `l + 1`.
    pub tightening: DVector<f64>,
    /// The right-hand side `θ_{i,u} − H_{i,u} F x̂ + b` of the cell rows.
    pub cell_rhs: DVector<f64>,
    /// The back end's iteration count.
    pub iterations: u32,
    /// The smallest eigenvalue of `Σ_Ξ(k)` (Proposition 2's certificate).
    pub sigma_Xi_min_eigenvalue: f64,
}

/// The chance-constrained MPC of one agent, with its constant data
/// precomputed, generic over the QP back end (clarabel by default).
#[derive(Debug, Clone)]
pub struct Ccmpc<B: QpBackend = ClarabelBackend> {
    model: DiscreteModel,
    settings: CcmpcSettings,
    alpha: f64,
    Phi: DMatrix<f64>,
    prediction: EstimatePrediction,
    disturbance: DisturbanceModel,
    cost: CondensedCost,
    input: InputSet,
    Sigma_delta: DMatrix<f64>,
    Sigma_gamma: DMatrix<f64>,
    observer: Observer,
    backend: B,
    /// `Σ_ε(k−1)` of the last step and the `Σ_Ξ`, `λ_min` it gave: the
    /// moments converge, so consecutive steps usually share them.
    cache: Option<(DMatrix<f64>, DMatrix<f64>, f64)>,
}

impl Ccmpc<ClarabelBackend> {
    /// A controller with the clarabel back end.
    ///
    /// # Errors
    /// As [`Ccmpc::with_backend`].
    pub fn new(
        model: &DiscreteModel,
        observer: &Observer,
        Sigma_delta: &DMatrix<f64>,
        Sigma_gamma: &DMatrix<f64>,
        settings: CcmpcSettings,
    ) -> Result<Self, ControllerError> {
        Self::with_backend(
            model,
            observer,
            Sigma_delta,
            Sigma_gamma,
            settings,
            ClarabelBackend::default(),
        )
    }
}

impl<B: QpBackend> Ccmpc<B> {
    /// A controller for `model` with the prediction observer `observer`
    /// (its gain `L` and `A_L` enter (7)–(8)), the noise covariances `Σ_δ`
    /// (of the discretised noise, Proposition 1) and `Σ_γ`, and the QP
    /// back end `backend`.
    ///
    /// # Errors
    /// [`ControllerError`] if the settings are invalid, a covariance is not
    /// positive definite or a dimension disagrees with the model.
    pub fn with_backend(
        model: &DiscreteModel,
        observer: &Observer,
        Sigma_delta: &DMatrix<f64>,
        Sigma_gamma: &DMatrix<f64>,
        settings: CcmpcSettings,
        backend: B,
    ) -> Result<Self, ControllerError> {
        let (n, m, p) = (model.n(), model.m(), model.p());
        settings.validate(n, m)?;
        let N_p = settings.N_p;
        check_shape("Sigma_delta", Sigma_delta, n, n)?;
        check_shape("Sigma_gamma", Sigma_gamma, p, p)?;
        cholesky_certificate("Sigma_delta", Sigma_delta)?;
        cholesky_certificate("Sigma_gamma", Sigma_gamma)?;
        let (L, A_L) = (observer.L(), observer.A_L());
        check_shape("L", L, n, p)?;
        let prediction = EstimatePrediction::new(model.A(), model.B(), model.C(), L, N_p)?;
        let disturbance = DisturbanceModel::new(
            ErrorPrediction::new(A_L, L, N_p)?,
            StackedNoise::new(Sigma_delta, Sigma_gamma, N_p)?,
        )?;
        let I = DMatrix::identity(N_p, N_p);
        let weights =
            CostWeights::new(I.kronecker(&settings.Q_step), I.kronecker(&settings.R_step))?;
        let cost = CondensedCost::new(&prediction.G_u, &weights)?;
        Ok(Self {
            alpha: alpha(degrees_of_freedom(n, p, N_p), settings.P)?,
            Phi: model.Phi().clone(),
            input: InputSet::uniform(&settings.u_max, N_p)?,
            model: model.clone(),
            settings,
            prediction,
            disturbance,
            cost,
            Sigma_delta: Sigma_delta.clone(),
            Sigma_gamma: Sigma_gamma.clone(),
            observer: observer.clone(),
            backend,
            cache: None,
        })
    }

    /// The level `α` of (13).
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &CcmpcSettings {
        &self.settings
    }

    /// The prediction model (7).
    #[must_use]
    pub fn prediction(&self) -> &EstimatePrediction {
        &self.prediction
    }

    /// The disturbance statistics (15)–(16).
    #[must_use]
    pub fn disturbance(&self) -> &DisturbanceModel {
        &self.disturbance
    }

    /// The condensed cost (11).
    #[must_use]
    pub fn cost(&self) -> &CondensedCost {
        &self.cost
    }

    /// The input set (10c).
    #[must_use]
    pub fn input_set(&self) -> &InputSet {
        &self.input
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
        check_vec_len("mu_d", mu_d, self.model.n())?;
        check_finite_vec("mu_d", mu_d)?;
        Ok(&self.Phi * mu_d)
    }

    /// `Σ_ε(k)`, `μ_ε(k)` from `Σ_ε(k−1)`, `μ_ε(k−1)` and the known `μ_d`,
    /// by Proposition 1's recursion with the controller's `A_L`, `L`, `Σ_δ`
    /// and `Σ_γ`.
    ///
    /// # Errors
    /// [`ControllerError`] if the moments are malformed or `Σ_ε(k)` is not
    /// certified positive definite.
    pub fn advance_moments(
        &self,
        prev: &ErrorMoments,
        mu_d: &DVector<f64>,
    ) -> Result<ErrorMoments, ControllerError> {
        let mu_delta = self.mu_delta(mu_d)?;
        Ok(prev.step(
            &self.observer,
            &self.Sigma_delta,
            &self.Sigma_gamma,
            &mu_delta,
        )?)
    }

    /// `Σ_Ξ(k)` and its smallest eigenvalue, certified (Proposition 2),
    /// reusing the last step's when `Σ_ε(k−1)` is unchanged.
    fn certified_sigma_Xi(
        &mut self,
        Sigma_eps_prev: &DMatrix<f64>,
    ) -> Result<(DMatrix<f64>, f64), ControllerError> {
        if let Some((prev, sigma, lmin)) = &self.cache {
            if prev == Sigma_eps_prev {
                return Ok((sigma.clone(), *lmin));
            }
        }
        let sigma = self.disturbance.sigma_Xi(Sigma_eps_prev)?;
        let cert = certify_sigma_Xi(&sigma)?;
        self.cache = Some((Sigma_eps_prev.clone(), sigma.clone(), cert.min_eigenvalue));
        Ok((sigma, cert.min_eigenvalue))
    }

    /// One control step: builds and solves (10) with the bound (17).
    ///
    /// # Errors
    /// [`ControllerError`] for malformed input (wrong dimensions, non-finite
    /// values), an uncertified `Σ_Ξ`, an empty cell, or a back end that
    /// refuses the problem. An infeasible QP is an outcome, not an error:
    /// see [`StepOutcome`].
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepReport, ControllerError> {
        let (n, N_p) = (self.model.n(), self.settings.N_p);
        check_vec_len("x_hat", input.x_hat, n)?;
        check_finite_vec("x_hat", input.x_hat)?;
        check_shape("H_W", input.H_W, input.H_W.nrows(), 2)?;
        check_vec_len("theta", input.theta, input.H_W.nrows())?;
        check_finite("H_W", input.H_W)?;
        check_finite_vec("theta", input.theta)?;
        check_vec_len("x0", &input.objective.x0, n)?;
        check_vec_len("u0", &input.objective.u0, self.model.m())?;
        check_finite_vec("x0", &input.objective.x0)?;
        check_finite_vec("u0", &input.objective.u0)?;
        let moments = input.moments_prev;
        check_vec_len("mu_eps", &moments.mu_eps, n)?;

        // (15)–(16) and Proposition 2.
        let (Sigma_Xi, lmin) = self.certified_sigma_Xi(&moments.Sigma_eps)?;
        let mu_Delta = constant_mu_Delta(&self.mu_delta(input.mu_d)?, N_p);
        let mu_Xi = self.disturbance.mu_Xi(&moments.mu_eps, &mu_Delta)?;

        // (12) with (17).
        let H = extend_cell(input.H_W, self.model.layout())?;
        let cell = HorizonCell::new(H, input.theta.clone(), N_p)?;
        let pred = &self.prediction;
        let M = cell.disturbance_map(&pred.G_eps, &pred.G_gamma)?;
        let b = closed_form_bound(&M, &Sigma_Xi, &mu_Xi, self.alpha)?;
        let (G_cell, h_cell) = cell.tightened_rows(&pred.G_u, &pred.F, input.x_hat, &b)?;

        // (11): q = 2 G_uᵀ Q (F x̂ + G_ε μ_E − X⁰) − 2 R U⁰.
        let nN = n * N_p;
        let mu_E = mu_Xi.rows(0, nN);
        let deviation = &pred.F * input.x_hat + &pred.G_eps * mu_E - input.objective.X0(N_p);
        let q = self
            .cost
            .linear_term(&deviation, input.objective.U0(N_p).as_ref())?;

        // (10).
        let qp = assemble_qp(&self.cost.P, &q, &G_cell, &h_cell, &self.input)?;
        let sol = self.backend.solve(&qp)?;
        let m = self.model.m();
        let outcome = match sol.status {
            QpStatus::Solved => StepOutcome::Optimal(Plan {
                u: sol.x.rows(0, m).into_owned(),
                cost: self.cost.value(&q, &sol.x),
                U: sol.x,
            }),
            status if status.is_infeasible() => {
                // Is the cell itself empty (a caller's error), or only its
                // tightened version (an outcome)? The Chebyshev LP decides.
                let cheb = chebyshev_centre(input.H_W, input.theta)?;
                if cheb.status.is_infeasible() {
                    return Err(ControllerError::EmptyCell {
                        status: cheb.status,
                    });
                }
                StepOutcome::Infeasible { status }
            }
            status => StepOutcome::SolverFailed {
                status,
                last_iterate: sol.x,
            },
        };
        Ok(StepReport {
            outcome,
            tightening: b,
            cell_rhs: h_cell,
            iterations: sol.iterations,
            sigma_Xi_min_eigenvalue: lmin,
        })
    }
}

impl<B: QpBackend> Ccmpc<B> {
    /// The minimiser of the cost (11) without the cell constraint (12),
    /// `U = −P⁻¹ q`, clipped element-wise to the input set (10c): the
    /// last-resort input of a caller whose step had no optimum (see
    /// `experiment::InfeasiblePolicy`).
    ///
    /// # Errors
    /// [`ControllerError`] for malformed input, as [`Ccmpc::step`].
    pub fn clipped_unconstrained_plan(
        &self,
        input: &StepInput<'_>,
    ) -> Result<DVector<f64>, ControllerError> {
        let N_p = self.settings.N_p;
        check_vec_len("x_hat", input.x_hat, self.model.n())?;
        check_finite_vec("x_hat", input.x_hat)?;
        let mu_Delta = constant_mu_Delta(&self.mu_delta(input.mu_d)?, N_p);
        let mu_E = self
            .disturbance
            .mu_E(&input.moments_prev.mu_eps, &mu_Delta)?;
        let pred = &self.prediction;
        let deviation = &pred.F * input.x_hat + &pred.G_eps * mu_E - input.objective.X0(N_p);
        let q = self
            .cost
            .linear_term(&deviation, input.objective.U0(N_p).as_ref())?;
        let chol = cholesky_certificate("P", &self.cost.P)?;
        let L = &chol.cholesky_factor;
        let U = L
            .solve_lower_triangular(&(-q))
            .and_then(|w| L.transpose().solve_upper_triangular(&w))
            .ok_or_else(|| InputError::NotPositiveDefinite {
                name: "P".to_owned(),
                min_eigenvalue: chol.min_eigenvalue,
                margin: chol.margin,
            })?;
        Ok(self.input.clip(&U))
    }
}
