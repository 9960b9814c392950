//! One agent of the deployment: [`DeploymentAgent::control`] is what §3 asks
//! of agent `i` at step `k`, given the estimate `x̂(k)` from outside.

use std::borrow::Cow;
use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use super::policy::{
    AgentPolicies, AppliedInput, CentreRoute, InfeasiblePolicy, MuEpsPolicy, TargetPolicy,
};
use super::{Plant, PlantError};
use crate::controller::RecursiveInput;
use crate::controller::{
    Ccmpc, CcmpcSettings, ControllerError, Plan, StepInput, StepOutcome, StepReport,
};
use crate::eq03_observer::ObserverError;
use crate::eq05_estimate_dynamics::{estimate_step, estimate_step_feedforward};
use crate::eq10_problem::ObjectivePoint;
use crate::ext_offset_free::{
    AugmentedMean, DisturbancePolicy, OffsetFreeError, SteadyStateTarget, TargetMap,
};
use crate::ext_safeguard::{BiasModel, MeanDynamics, NominalState, Safeguard};
use crate::geometry::chebyshev::chebyshev_centre_fast;
use crate::geometry::{chebyshev_centre, ChebyshevCentre, ConvexPolygon, GeometryError};
use crate::linalg::check_vec_len;
use crate::prop1_error_covariance::{ErrorMoments, Prop1Error};
use crate::qp::{ClarabelBackend, QpBackend, QpStatus};
use crate::setup::{PositionSetup, SetupError};

/// A control step that could not be taken; an infeasible QP is not one (see
/// [`InfeasiblePolicy`], [`AgentStep::applied`]).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum AgentError {
    /// The controller refused the step ([`Ccmpc::step`]'s errors).
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The cell could not be examined.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The cell's Chebyshev LP was not solved: no objective.
    #[error("the Chebyshev LP of the cell is {status}: the cell has no objective point")]
    NoCentre {
        /// The LP's status.
        status: QpStatus,
    },
    /// The (estimator's) plant is unusable for a policy.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The §4 data could not be assembled ([`DeploymentAgent::paper`]).
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The error moments are invalid (Proposition 1).
    #[error(transparent)]
    Moments(#[from] Prop1Error),
    /// The estimate dynamics (5) could not be evaluated.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// [`TargetPolicy::WindCompensated`] needs `Bᵀ B ≻ 0`, and `B` has not
    /// full column rank.
    #[error("the wind-compensated target needs B with full column rank; B is {rows}×{cols} and B^T B has no Cholesky factor")]
    TargetUnavailable {
        /// Rows of `B`.
        rows: usize,
        /// Columns of `B`.
        cols: usize,
    },
    /// [`InfeasiblePolicy::Soften`] on a controller whose
    /// [`CcmpcSettings::soften`] is `None`.
    #[error("the infeasible policy `soften` needs a controller that softens: build it with CcmpcSettings::with_softening (found soften = None)")]
    SofteningDisabled,
    /// An offset-free disturbance policy (its own steady-state target) with
    /// [`TargetPolicy::WindCompensated`] (extension beyond the paper).
    #[error("the disturbance policy `{disturbance}` computes its own steady-state target; expected target = paper, found wind_compensated")]
    TargetConflict {
        /// The controller's disturbance policy.
        disturbance: DisturbancePolicy,
    },
    /// An offset-free policy's steady-state target cannot be built (extension
    /// beyond the paper).
    #[error(transparent)]
    OffsetFree(#[from] OffsetFreeError),
    /// Disturbance states declared
    /// ([`DeploymentAgent::with_disturbance_states`]) without `estimated`, or
    /// `estimated` without them (extension beyond the paper).
    #[error("disturbance states: the controller's disturbance policy is `{disturbance}`; expected `estimated` with DeploymentAgent::with_disturbance_states")]
    DisturbanceStates {
        /// The controller's disturbance policy.
        disturbance: DisturbancePolicy,
    },
    /// The estimator's plant has another state size.
    #[error("the estimator's plant has {found} states, the controller's has {expected}")]
    EstimatorSize {
        /// The controller's `n`.
        expected: usize,
        /// The estimator's `n`.
        found: usize,
    },
}

/// What one control step of an agent applied, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentStep {
    /// The input `u(k)` applied over the step (`m`).
    pub u: DVector<f64>,
    /// Where `u(k)` came from.
    pub applied: AppliedInput,
    /// The cell's Chebyshev centre (the objective's position).
    pub centre: ChebyshevCentre,
    /// The objective point `(x⁰, u⁰)` the step tracked.
    pub objective: ObjectivePoint,
    /// Everything the CCMPC step computed.
    pub report: StepReport,
    /// Wall time of [`Ccmpc::step`] alone (not reproducible).
    pub solve_time: Duration,
    /// `x̂(k+1)` by (5) with the applied `u(k)`, `ε(k) = μ_ε(k)`, `γ(k) = 0`
    /// (offset-free: plus `μ_δ`, [`estimate_step_feedforward`]).
    pub predicted_estimate: DVector<f64>,
    /// An offset-free policy's steady-state target, whose `(x_s, u_s)` is
    /// [`AgentStep::objective`] (extension beyond the paper); else `None`.
    pub steady_state: Option<SteadyStateTarget>,
    /// Under `safeguard = "recursive"`, the cell of the next true position
    /// before back-off ([`crate::ext_safeguard::SafeguardReport::first_cell`])
    /// (extension beyond the paper); else `None`.
    pub safe_cell: Option<ConvexPolygon>,
}

impl AgentStep {
    /// The step's plan, if it has one ([`StepOutcome::plan`]).
    #[must_use]
    pub fn plan(&self) -> Option<&Plan> {
        self.report.outcome.plan()
    }
}

/// What a safeguarded step starts from ([`DeploymentAgent::recursive_parts`]).
type RecursiveParts = (Vec<[f64; 2]>, NominalState, DVector<f64>, BiasModel);

/// The applied input, how it was obtained, and the last plan kept.
type AppliedPlan = (DVector<f64>, AppliedInput, Option<(DVector<f64>, usize)>);

/// `W`, the neighbours' references per horizon step, and the fleet's size.
pub(crate) type Recursive<'a> = (&'a ConvexPolygon, &'a [Vec<[f64; 2]>], usize);

/// The agent's state after a prepared step, not yet committed.
#[derive(Debug)]
pub(crate) struct Pending {
    moments: ErrorMoments,
    last_plan: Option<(DVector<f64>, usize)>,
    nominal: Option<(NominalState, Vec<[f64; 2]>)>,
}

/// One agent of a deployment: its CCMPC, error moments, last plan and
/// policies.
#[derive(Debug, Clone)]
pub struct DeploymentAgent<B: QpBackend = ClarabelBackend> {
    ctrl: Ccmpc<B>,
    moments: ErrorMoments,
    /// The last plan `U*` and how many steps it has been shifted.
    last_plan: Option<(DVector<f64>, usize)>,
    policies: AgentPolicies,
    /// `(I − A_L^est)⁻¹ Φ^est` of the estimator.
    estimator_bias: DMatrix<f64>,
    /// `Φ_b = A_L^N` of the estimator, `N` its steps per control period.
    estimator_bias_step: DMatrix<f64>,
    /// The Cholesky factor of `Bᵀ B` ([`TargetPolicy::WindCompensated`]).
    wind_factor: Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>,
    /// The offset-free policy's target map.
    target_map: Option<TargetMap>,
    /// The next step's nominal state and reference (extension beyond the
    /// paper).
    nominal: Option<(NominalState, Vec<[f64; 2]>)>,
}

impl DeploymentAgent<ClarabelBackend> {
    /// Builds the agent of §4: the plant of §4.2 ((18) at 0.2 s, its LQE, the
    /// noise of §4.1), the §4.2 settings, default policies, and the 1 ms
    /// observer of Fig. 1 as estimator.
    ///
    /// # Errors
    /// None in practice (the data are fixed).
    ///
    /// # Example
    /// ```
    /// let agent = ccmpc::DeploymentAgent::paper().unwrap();
    /// assert!((agent.controller().alpha() - 99.607).abs() < 1e-3);
    /// ```
    pub fn paper() -> Result<Self, AgentError> {
        let setup = PositionSetup::paper_prediction()?;
        let fast = PositionSetup::paper_fast_observer()?;
        Self::new(
            setup.controller(CcmpcSettings::default())?,
            AgentPolicies::default(),
        )?
        .with_estimator(&fast.plant)
    }
}

impl<B: QpBackend> DeploymentAgent<B> {
    /// Builds an agent, moments at [`Plant::initial_moments`], estimate from
    /// the controller's own observer (see [`DeploymentAgent::with_estimator`]).
    ///
    /// # Errors
    /// [`AgentError::TargetUnavailable`] (`B` without full column rank for
    /// [`TargetPolicy::WindCompensated`]); [`AgentError::Plant`] (no steady
    /// error mean); [`AgentError::Moments`] (the initial moments);
    /// [`AgentError::OffsetFree`] (the target map of `feedforward`);
    /// [`AgentError::SofteningDisabled`]; [`AgentError::TargetConflict`].
    pub fn new(ctrl: Ccmpc<B>, policies: AgentPolicies) -> Result<Self, AgentError> {
        if policies.infeasible == InfeasiblePolicy::Soften && ctrl.settings().soften.is_none() {
            return Err(AgentError::SofteningDisabled);
        }
        let plant = ctrl.plant();
        let disturbance = ctrl.settings().disturbance;
        if disturbance.is_offset_free() && policies.target == TargetPolicy::WindCompensated {
            return Err(AgentError::TargetConflict { disturbance });
        }
        // `estimated` waits for `with_disturbance_states`.
        let target_map = disturbance
            .observer_adds_mean()
            .then(|| TargetMap::new(plant.model()))
            .transpose()?;
        let moments = plant.initial_moments()?;
        let estimator_bias = plant.steady_state_bias_map()?;
        let estimator_bias_step = plant.observer().A_L().clone();
        let wind_factor = match policies.target {
            TargetPolicy::Paper => None,
            TargetPolicy::WindCompensated => {
                let B = plant.model().B();
                Some(
                    (B.transpose() * B)
                        .cholesky()
                        .ok_or(AgentError::TargetUnavailable {
                            rows: B.nrows(),
                            cols: B.ncols(),
                        })?,
                )
            }
        };
        Ok(Self {
            ctrl,
            moments,
            last_plan: None,
            policies,
            estimator_bias,
            estimator_bias_step,
            wind_factor,
            target_map,
            nominal: None,
        })
    }

    /// Sets the plant of the observer producing `x̂` (§4: the 1 ms observer
    /// of Fig. 1), for [`MuEpsPolicy::FastObserverSteadyState`] and the
    /// [`crate::ext_safeguard::BiasModel`].
    ///
    /// # Errors
    /// [`AgentError::EstimatorSize`] if `estimator` has another state size;
    /// [`AgentError::Plant`] if its error mean has no steady state.
    pub fn with_estimator(mut self, estimator: &Plant) -> Result<Self, AgentError> {
        let (expected, found) = (self.ctrl.plant().model().n(), estimator.model().n());
        if expected != found {
            return Err(AgentError::EstimatorSize { expected, found });
        }
        self.estimator_bias = estimator.steady_state_bias_map()?;
        // Its error mean over one control period: N of its steps.
        let ratio = self.ctrl.plant().model().T_s() / estimator.model().T_s();
        let steps = (ratio.round() as usize).max(1);
        self.estimator_bias_step = estimator.observer().A_L().pow(steps as u32);
        Ok(self)
    }

    /// Declares the last `n_d` states the disturbance
    /// ([`DisturbancePolicy::Estimated`] on
    /// [`crate::ext_offset_free::augmented_setup`]) (extension beyond the
    /// paper); the objective point is then `(x_s, d̂)`, `u_s` of
    /// [`TargetMap::augmented`].
    ///
    /// # Errors
    /// [`AgentError::OffsetFree`] (no target map for `n_d`);
    /// [`AgentError::DisturbanceStates`] (policy not `estimated`).
    pub fn with_disturbance_states(mut self, n_d: usize) -> Result<Self, AgentError> {
        let disturbance = self.ctrl.settings().disturbance;
        if !disturbance.estimates_mean() {
            return Err(AgentError::DisturbanceStates { disturbance });
        }
        self.target_map = Some(TargetMap::augmented(self.ctrl.plant().model(), n_d)?);
        Ok(self)
    }

    /// Sets the error moments `Σ_ε(k−1)`, `μ_ε(k−1)` of the next step.
    ///
    /// # Errors
    /// [`AgentError::Moments`] for a wrong state size.
    pub fn with_moments(mut self, moments: ErrorMoments) -> Result<Self, AgentError> {
        self.set_moments(moments)?;
        Ok(self)
    }

    /// Sets the next step's error moments in place.
    ///
    /// # Errors
    /// As [`DeploymentAgent::with_moments`]; the agent is unchanged then.
    pub fn set_moments(&mut self, moments: ErrorMoments) -> Result<(), AgentError> {
        let n = self.ctrl.plant().model().n();
        check_vec_len("mu_eps", moments.mu_eps(), n).map_err(Prop1Error::from)?;
        self.moments = moments;
        Ok(())
    }

    /// The controller.
    #[must_use]
    pub fn controller(&self) -> &Ccmpc<B> {
        &self.ctrl
    }

    /// The plant the controller predicts with.
    #[must_use]
    pub fn plant(&self) -> &Plant {
        self.ctrl.plant()
    }

    /// The next step's moments `Σ_ε(k−1)`, propagated `μ_ε(k−1)`.
    #[must_use]
    pub fn moments(&self) -> &ErrorMoments {
        &self.moments
    }

    /// The policies.
    #[must_use]
    pub fn policies(&self) -> &AgentPolicies {
        &self.policies
    }

    /// The last plan `U*` and how many steps it has been shifted.
    #[must_use]
    pub fn last_plan(&self) -> Option<(&DVector<f64>, usize)> {
        self.last_plan.as_ref().map(|(U, k)| (U, *k))
    }

    /// Performs one control step from `x̂(k)`, the cell and the known `μ_d`.
    ///
    /// 1. The objective point `x⁰ = c` at rest, `c` the cell's Chebyshev
    ///    centre (§2.2), and `u⁰` by the [`TargetPolicy`].
    /// 2. `μ_ε(k−1)` by the [`MuEpsPolicy`].
    /// 3. The CCMPC step (10)–(17) ([`Ccmpc::step`]).
    /// 4. Its first input if it has a plan, else the [`InfeasiblePolicy`]'s.
    /// 5. `Σ_ε(k)`, `μ_ε(k)` by Proposition 1.
    ///
    /// # Errors
    /// [`AgentError`] if the cell has no Chebyshev centre, an input is
    /// malformed, or the controller refuses the step; the agent is then
    /// unchanged.
    ///
    /// # Example
    /// ```
    /// use ccmpc::{nalgebra::DVector, AppliedInput, ConvexPolygon, DeploymentAgent};
    /// let mut agent = DeploymentAgent::paper().unwrap();
    /// let cell = ConvexPolygon::rectangle(0.0, 10.0, -10.0, 0.0).unwrap();
    /// let x_hat = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
    /// let step = agent.control(&x_hat, &cell, &DVector::zeros(4)).unwrap();
    /// assert_eq!(step.applied, AppliedInput::Optimal);
    /// assert_eq!(step.centre.centre, [5.0, -5.0]);
    /// // The objective (5, −5) pulls the agent right and down: a positive
    /// // pitch (ẍ = g θ) and a positive roll (ÿ = −g φ).
    /// assert!(step.u[1] > 0.0 && step.u[0] > 0.0);
    /// ```
    pub fn control(
        &mut self,
        x_hat: &DVector<f64>,
        cell: &ConvexPolygon,
        mu_d: &DVector<f64>,
    ) -> Result<AgentStep, AgentError> {
        let (step, pending) = self.prepare(x_hat, cell, mu_d)?;
        self.commit(pending);
        Ok(step)
    }

    /// Extension beyond the paper: the reference `w(k + l | k − 1)`,
    /// `l = 1 … N_p`, for the neighbours' cells; before the first step,
    /// `x_hat`'s position.
    ///
    /// # Errors
    /// [`AgentError::Controller`] for an estimate of the wrong length.
    pub fn reference(&self, x_hat: &DVector<f64>) -> Result<Vec<[f64; 2]>, AgentError> {
        if let Some((_, r)) = &self.nominal {
            return Ok(r.clone());
        }
        let model = self.ctrl.plant().model();
        check_vec_len("x_hat", x_hat, model.n()).map_err(ControllerError::from)?;
        let layout = model.layout();
        let p = [x_hat[layout.x_index()], x_hat[layout.y_index()]];
        Ok(vec![p; self.ctrl.settings().N_p])
    }

    /// The next step's nominal state (`None` before the first) (extension
    /// beyond the paper).
    #[must_use]
    pub fn nominal(&self) -> Option<&NominalState> {
        self.nominal.as_ref().map(|(s, _)| s)
    }

    /// Performs one safeguarded step in a fleet ([`Ccmpc::step_recursive`]),
    /// the objective from the Voronoi `cell` (6), the constraints from `region`
    /// (`W`) and `neighbours` (extension beyond the paper).
    ///
    /// # Errors
    /// As [`DeploymentAgent::control`]; [`ControllerError::SafeguardOff`]
    /// without the safeguard. The agent is unchanged then.
    pub fn control_recursive(
        &mut self,
        x_hat: &DVector<f64>,
        cell: &ConvexPolygon,
        region: &ConvexPolygon,
        neighbours: &[Vec<[f64; 2]>],
        n_agents: usize,
        mu_d: &DVector<f64>,
    ) -> Result<AgentStep, AgentError> {
        let (step, pending) =
            self.prepare_with(x_hat, cell, mu_d, Some((region, neighbours, n_agents)))?;
        self.commit(pending);
        Ok(step)
    }

    /// The estimator's [`BiasModel`] under `μ_d` (`b_ss = 0` if feedforward).
    fn bias_model(&self, mu_d: &DVector<f64>) -> BiasModel {
        let disturbance = self.ctrl.settings().disturbance;
        BiasModel {
            Phi: self.estimator_bias_step.clone(),
            b_ss: disturbance.error_mean(&self.estimator_bias * mu_d),
        }
    }

    /// The means `d(k + j) = pos(μ_e + b)`, `j = 0 … steps`, and the state at
    /// `k + 1`.
    fn mean_path(
        &self,
        state: &NominalState,
        mu_d: &DVector<f64>,
        steps: usize,
    ) -> Result<(Vec<[f64; 2]>, NominalState), ControllerError> {
        let model = self.ctrl.plant().model();
        let Some(sg) = self.ctrl.safeguard_model() else {
            return Err(ControllerError::SafeguardOff);
        };
        let (bias, mu_delta) = (self.bias_model(mu_d), self.ctrl.mu_delta(mu_d)?);
        let dynamics = MeanDynamics {
            A_K: &sg.A_K,
            A: model.A(),
            mu_delta: &mu_delta,
            bias: &bias,
        };
        let layout = model.layout();
        let (ix, iy) = (layout.x_index(), layout.y_index());
        let (mut me, mut b) = (state.mu_e.clone(), state.bias.clone());
        let n = me.len();
        let mut scratch = [DVector::zeros(n), DVector::zeros(n), DVector::zeros(n)];
        let mut path = Vec::with_capacity(steps + 1);
        let mut next_state = None;
        for j in 0..=steps {
            path.push([me[ix] + b[ix], me[iy] + b[iy]]);
            dynamics.advance(&mut me, &mut b, &mut scratch);
            if j == 0 {
                next_state = Some(NominalState {
                    z: state.z.clone(),
                    mu_e: me.clone(),
                    bias: b.clone(),
                });
            }
        }
        Ok((path, next_state.expect("steps ≥ 0 gives one state")))
    }

    /// The safeguard's fallback when its back end fails: the last nominal
    /// plan's next `v + K (x̂ − z)`, clipped; once spent,
    /// [`shift_previous_plan`] with the nominal state restarted at `x̂`.
    fn shift_nominal(
        &self,
        plan: &mut Option<(DVector<f64>, usize)>,
        nominal: &mut Option<(NominalState, Vec<[f64; 2]>)>,
        x_hat: &DVector<f64>,
        input: &StepInput<'_>,
        mu_d: &DVector<f64>,
    ) -> Result<(DVector<f64>, AppliedInput), ControllerError> {
        let (m, N_p) = (self.ctrl.plant().model().m(), self.ctrl.settings().N_p);
        let model = self.ctrl.plant().model();
        if let (Some((V, shift)), Some((state, reference)), Some(sg)) =
            (plan.as_mut(), nominal.as_mut(), self.ctrl.safeguard_model())
        {
            if *shift + 1 < N_p {
                *shift += 1;
                // Under `estimated` the means of the disturbance parts are
                // the estimate's, as in a step.
                *state = sg.certain(state.clone(), x_hat);
                let v = V.rows(m * *shift, m).into_owned();
                let u = &v + &sg.K * (x_hat - &state.z);
                let u = u.zip_map(&self.ctrl.settings().u_max, |v, b| v.clamp(-b, b));
                // The deviation's mean and the bias advance as in a step;
                // the held last point moves by d(k + N_p + 1) − d(k + N_p).
                let (path, next) = self.mean_path(state, mu_d, N_p + 1)?;
                reference.remove(0);
                let last = reference[reference.len() - 1];
                reference.push([
                    last[0] + path[N_p + 1][0] - path[N_p][0],
                    last[1] + path[N_p + 1][1] - path[N_p][1],
                ]);
                state.mu_e = next.mu_e;
                state.bias = next.bias;
                state.z = model.A() * &state.z + model.B() * &v;
                return Ok((u, AppliedInput::ShiftedPlan(*shift)));
            }
        }
        // Restart at x̂(k): μ_e(k) = 0, the bias carried on.
        let sg = self
            .ctrl
            .safeguard_model()
            .ok_or(ControllerError::SafeguardOff)?;
        let start = sg.start(x_hat, nominal.as_ref().map(|(state, _)| &state.bias));
        let (u, applied) = shift_previous_plan(plan, &self.ctrl, input)?;
        let (_, mut next) = self.mean_path(&start, mu_d, 0)?;
        next.z = sg.without_disturbance(model.A() * x_hat + model.B() * &u);
        // No plan: the reference is the position held, with the mean of
        // each later time.
        let (path, _) = self.mean_path(&next, mu_d, N_p)?;
        let layout = model.layout();
        let p = [next.z[layout.x_index()], next.z[layout.y_index()]];
        let reference = (1..=N_p)
            .map(|l| [p[0] + path[l][0], p[1] + path[l][1]])
            .collect();
        *nominal = Some((next, reference));
        Ok((u, applied))
    }

    /// [`DeploymentAgent::control`] without the commit: the step and the
    /// [`Pending`] state.
    pub(crate) fn prepare(
        &mut self,
        x_hat: &DVector<f64>,
        cell: &ConvexPolygon,
        mu_d: &DVector<f64>,
    ) -> Result<(AgentStep, Pending), AgentError> {
        if self.ctrl.settings().safeguard == Safeguard::Recursive {
            // One agent alone: its cell is a fixed region.
            let none = vec![Vec::new(); self.ctrl.settings().N_p];
            return self.prepare_with(x_hat, cell, mu_d, Some((cell, &none, 1)));
        }
        self.prepare_with(x_hat, cell, mu_d, None)
    }

    /// [`DeploymentAgent::prepare`], or with `recursive` the safeguarded step.
    pub(crate) fn prepare_with(
        &mut self,
        x_hat: &DVector<f64>,
        cell: &ConvexPolygon,
        mu_d: &DVector<f64>,
        recursive: Option<Recursive<'_>>,
    ) -> Result<(AgentStep, Pending), AgentError> {
        let disturbance = self.ctrl.settings().disturbance;
        if disturbance.estimates_mean() && self.target_map.is_none() {
            return Err(AgentError::DisturbanceStates { disturbance });
        }
        let (H_W, theta) = cell.halfplanes();
        let centre = self.centre(&H_W, &theta)?;
        let mu_delta = self.ctrl.mu_delta(mu_d).map_err(ControllerError::from)?;
        let (objective, steady_state) = self.objective(&centre, x_hat, &mu_delta)?;
        let moments_prev = match self.policies.mu_eps {
            MuEpsPolicy::Propagated => Cow::Borrowed(&self.moments),
            // A feedforward estimator adds μ_δ itself: no bias.
            MuEpsPolicy::FastObserverSteadyState => Cow::Owned(
                self.moments
                    .with_mu_eps(disturbance.error_mean(&self.estimator_bias * mu_d))?,
            ),
            MuEpsPolicy::Zero => Cow::Owned(self.moments.with_mu_eps(DVector::zeros(mu_d.len()))?),
        };
        let input = StepInput {
            x_hat,
            H_W: &H_W,
            theta: &theta,
            objective: &objective,
            mu_d,
            moments_prev: &moments_prev,
        };
        let started = Instant::now();
        let mut nominal = self.nominal.clone();
        // The report, and under the safeguard the step's mean
        // (SafeguardModel::step_mean), which its fallback uses too.
        let (report, step_mu_d) = match recursive {
            None => (self.ctrl.step(&input)?, None),
            Some((region, neighbours, n_agents)) => {
                let (reference, state, step_mu_d, bias) = self.recursive_parts(x_hat, mu_d)?;
                let report = self.ctrl.step_recursive(&RecursiveInput {
                    x_hat,
                    nominal: &state,
                    region,
                    reference: &reference,
                    neighbours,
                    n_agents,
                    objective: &objective,
                    mu_d: &step_mu_d,
                    bias: &bias,
                    moments_prev: &moments_prev,
                })?;
                (report, Some(step_mu_d))
            }
        };
        let solve_time = started.elapsed();
        let mut safe_cell = None;
        if let Some(sg) = &report.safeguard {
            nominal = Some((sg.next.clone(), sg.reference_next.clone()));
            let (h, theta) = &sg.first_cell;
            let H = DMatrix::from_fn(h.len(), 2, |r, c| h[r][c]);
            safe_cell = ConvexPolygon::from_halfplanes(&H, &DVector::from_column_slice(theta)).ok();
        }
        let (u, applied, last_plan) =
            self.applied_input(&report, step_mu_d.as_ref(), &mut nominal, x_hat, &input)?;
        let moments = self.ctrl.advance_moments(&self.moments, mu_d)?;
        let predicted_estimate = self.predicted_estimate(x_hat, &u, &moments, &mu_delta)?;
        let step = AgentStep {
            u,
            applied,
            centre,
            objective,
            report,
            solve_time,
            predicted_estimate,
            steady_state,
            safe_cell,
        };
        Ok((
            step,
            Pending {
                moments,
                last_plan,
                nominal,
            },
        ))
    }

    /// The Chebyshev centre of `H_W x ≤ θ` by the agent's [`CentreRoute`].
    ///
    /// # Errors
    /// [`AgentError::Geometry`] (malformed cell); [`AgentError::NoCentre`].
    fn centre(
        &self,
        H_W: &DMatrix<f64>,
        theta: &DVector<f64>,
    ) -> Result<ChebyshevCentre, AgentError> {
        let centre = match self.policies.centre {
            CentreRoute::Clarabel => chebyshev_centre(H_W, theta)?,
            CentreRoute::Enumeration => chebyshev_centre_fast(H_W, theta)?,
        };
        if !centre.status.is_solved() {
            return Err(AgentError::NoCentre {
                status: centre.status,
            });
        }
        Ok(centre)
    }

    /// A safeguarded step's reference, nominal state, step mean
    /// ([`crate::ext_safeguard::SafeguardModel::step_mean`]) and bias model.
    ///
    /// # Errors
    /// [`ControllerError::SafeguardOff`]; as [`DeploymentAgent::reference`].
    fn recursive_parts(
        &self,
        x_hat: &DVector<f64>,
        mu_d: &DVector<f64>,
    ) -> Result<RecursiveParts, AgentError> {
        let reference = self.reference(x_hat)?;
        let sg = self
            .ctrl
            .safeguard_model()
            .ok_or(ControllerError::SafeguardOff)?;
        let state = match &self.nominal {
            Some((state, _)) => sg.certain(state.clone(), x_hat),
            None => sg.start(x_hat, None),
        };
        let step_mu_d = sg.step_mean(x_hat, mu_d);
        let bias = self.bias_model(&step_mu_d);
        Ok((reference, state, step_mu_d, bias))
    }

    /// The applied input: the step's plan, else the safeguard's shifted
    /// nominal plan, else the [`InfeasiblePolicy`].
    ///
    /// # Errors
    /// [`ControllerError`] if the fallback fails.
    fn applied_input(
        &self,
        report: &StepReport,
        step_mu_d: Option<&DVector<f64>>,
        nominal: &mut Option<(NominalState, Vec<[f64; 2]>)>,
        x_hat: &DVector<f64>,
        input: &StepInput<'_>,
    ) -> Result<AppliedPlan, ControllerError> {
        Ok(match (report.outcome.plan(), step_mu_d) {
            // An optimal plan, or a softened or relaxed one (only a
            // controller with softening or the safeguard returns those).
            (Some(plan), _) => {
                let applied = match report.outcome {
                    StepOutcome::Softened { .. } => AppliedInput::Softened,
                    StepOutcome::Relaxed { .. } => AppliedInput::Relaxed,
                    _ => AppliedInput::Optimal,
                };
                (plan.u.clone(), applied, Some((plan.U.clone(), 0)))
            }
            (None, Some(step_mu_d)) => {
                // The safeguard's back end failed: the shifted nominal plan
                // is the candidate of the induction, so the nominal state
                // advances with it.
                let mut last_plan = self.last_plan.clone();
                let (u, applied) =
                    self.shift_nominal(&mut last_plan, nominal, x_hat, input, step_mu_d)?;
                (u, applied, last_plan)
            }
            (None, None) => match self.policies.infeasible {
                InfeasiblePolicy::ShiftPreviousPlan | InfeasiblePolicy::Soften => {
                    let mut last_plan = self.last_plan.clone();
                    let (u, applied) = shift_previous_plan(&mut last_plan, &self.ctrl, input)?;
                    (u, applied, last_plan)
                }
            },
        })
    }

    /// The predicted `x̂(k + 1)` by (5).
    ///
    /// # Errors
    /// [`ObserverError`] for malformed data.
    fn predicted_estimate(
        &self,
        x_hat: &DVector<f64>,
        u: &DVector<f64>,
        moments: &ErrorMoments,
        mu_delta: &DVector<f64>,
    ) -> Result<DVector<f64>, ObserverError> {
        let plant = self.ctrl.plant();
        let gamma = DVector::zeros(plant.model().p());
        let (model, observer) = (plant.model(), plant.observer());
        match self.ctrl.settings().disturbance.observer_input(mu_delta) {
            Some(mu_delta) => estimate_step_feedforward(
                model,
                observer,
                x_hat,
                u,
                moments.mu_eps(),
                &gamma,
                mu_delta,
            ),
            None => estimate_step(model, observer, x_hat, u, moments.mu_eps(), &gamma),
        }
    }

    /// Makes a prepared step the agent's state.
    pub(crate) fn commit(&mut self, pending: Pending) {
        self.moments = pending.moments;
        self.last_plan = pending.last_plan;
        self.nominal = pending.nominal;
    }

    /// The objective point: `x⁰` at the centre, at rest, and the
    /// [`TargetPolicy`]'s `u⁰`; or an offset-free policy's target of
    /// [`TargetMap`], returned too.
    fn objective(
        &self,
        centre: &ChebyshevCentre,
        x_hat: &DVector<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<(ObjectivePoint, Option<SteadyStateTarget>), ControllerError> {
        if let Some(map) = &self.target_map {
            let u_max = &self.ctrl.settings().u_max;
            let (t, x0) = match map.augmented_mean(x_hat)? {
                // Estimated: the mean B_d d̂, and x⁰ = (x_s, d̂).
                Some(AugmentedMean { mean, d_hat }) => {
                    let t = map.target(&mean, centre.centre, u_max)?;
                    let x0 = DVector::from_iterator(
                        t.x_s.len() + d_hat.len(),
                        t.x_s.iter().chain(d_hat.iter()).copied(),
                    );
                    (t, x0)
                }
                None => {
                    let t = map.target(mu_delta, centre.centre, u_max)?;
                    let x0 = t.x_s.clone();
                    (t, x0)
                }
            };
            let objective = ObjectivePoint {
                x0,
                u0: t.u_s.clone(),
            };
            return Ok((objective, Some(t)));
        }
        let model = self.ctrl.plant().model();
        let layout = model.layout();
        let mut x0 = DVector::zeros(model.n());
        x0[layout.x_index()] = centre.centre[0];
        x0[layout.y_index()] = centre.centre[1];
        let u0 = match &self.wind_factor {
            None => DVector::zeros(model.m()),
            // u⁰ = argmin ‖B u⁰ + μ_δ‖₂, each entry clipped to its bound.
            Some(ch) => {
                let u_max = &self.ctrl.settings().u_max;
                let u = ch.solve(&(-(model.B().transpose() * mu_delta)));
                u.zip_map(u_max, |v, b| v.clamp(-b, b))
            }
        };
        Ok((ObjectivePoint { x0, u0 }, None))
    }
}

/// [`InfeasiblePolicy::ShiftPreviousPlan`]: the last plan's next input while
/// it lasts, else [`Ccmpc::clipped_unconstrained_plan`].
fn shift_previous_plan<B: QpBackend>(
    plan: &mut Option<(DVector<f64>, usize)>,
    ctrl: &Ccmpc<B>,
    input: &StepInput<'_>,
) -> Result<(DVector<f64>, AppliedInput), ControllerError> {
    let (m, N_p) = (ctrl.plant().model().m(), ctrl.settings().N_p);
    if let Some((U, shift)) = plan {
        if *shift + 1 < N_p {
            *shift += 1;
            return Ok((
                U.rows(m * *shift, m).into_owned(),
                AppliedInput::ShiftedPlan(*shift),
            ));
        }
    }
    *plan = None;
    let U = ctrl.clipped_unconstrained_plan(input)?;
    Ok((
        U.rows(0, m).into_owned(),
        AppliedInput::ClippedUnconstrained,
    ))
}
