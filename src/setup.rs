//! The §4 position subsystem assembled ([`PositionSetup`]): the model (18)
//! at a sampling period, its steady-state LQE observer and the noise
//! covariances as a [`Plant`], and a controller on it; numbers from
//! [`crate::paper`].

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::controller::{Ccmpc, CcmpcSettings, ControllerError};
use crate::eq01_continuous_model::{ContinuousModel, ModelError};
use crate::eq02_discretisation::{sigma_delta, DiscreteModel};
use crate::eq03_observer::{LqeWeights, Observer, ObserverError};
use crate::paper::{GRAVITY, SIGMA_D_DIAG, SIGMA_GAMMA, T_IN, T_OUT};
use crate::plant::{Plant, PlantError};
use crate::qp::{ClarabelBackend, QpBackend};

/// The §4 data could not be assembled (only with modified inputs).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SetupError {
    /// The model or `Σ_δ`.
    #[error("the model: {0}")]
    Model(#[from] ModelError),
    /// The observer.
    #[error("the observer: {0}")]
    Observer(#[from] ObserverError),
    /// The plant (model, observer and covariances together).
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The controller.
    #[error("the controller: {0}")]
    Controller(#[from] ControllerError),
}

/// One discretisation of the position subsystem as a [`Plant`], with its
/// continuous data.
#[derive(Debug, Clone)]
pub struct PositionSetup {
    /// The continuous model whose ZOH is (18).
    pub continuous: ContinuousModel,
    /// `Σ_d` (continuous).
    pub Sigma_d: DMatrix<f64>,
    /// (18) at `T_s`, its steady-state LQE predictor, `Σ_δ` (Van Loan), `Σ_γ`.
    pub plant: Plant,
}

impl PositionSetup {
    /// Builds the position subsystem at `T_s` for gravity `g`, observer
    /// `weights`, `Σ_d = diag(sigma_d)`, `Σ_γ = diag(sigma_gamma)`.
    ///
    /// # Errors
    /// [`SetupError`] if the data are invalid.
    pub fn new(
        T_s: f64,
        g: f64,
        weights: &LqeWeights,
        sigma_d: &DVector<f64>,
        sigma_gamma: &DVector<f64>,
    ) -> Result<Self, SetupError> {
        let continuous = ContinuousModel::quadrotor_position(g)?;
        let model = DiscreteModel::from_continuous(&continuous, T_s)?;
        let observer = Observer::steady_state_lqe(&model, weights)?;
        let Sigma_d = DMatrix::from_diagonal(sigma_d);
        let Sigma_delta = sigma_delta(&continuous, &Sigma_d, T_s)?;
        let plant = Plant::new(
            model,
            observer,
            Sigma_delta,
            DMatrix::from_diagonal(sigma_gamma),
        )?;
        Ok(Self {
            continuous,
            Sigma_d,
            plant,
        })
    }

    /// The prediction model of §4.2: (18) at `T_s^out = 0.2 s`, LQE
    /// `Q = 100 I₄`, `R = I₂`, the noise of §4.1.
    ///
    /// # Errors
    /// None in practice (fixed data); that of the constructors it calls.
    pub fn paper_prediction() -> Result<Self, SetupError> {
        Self::new(
            T_OUT,
            GRAVITY,
            &LqeWeights::paper_prediction(),
            &sigma_d(),
            &sigma_gamma(),
        )
    }

    /// The fast observer of Fig. 1: (18) at `T_s^in = 1 ms`, LQE
    /// `Q = 10 I₄`, `R = I₂`, the noise of §4.1.
    ///
    /// # Errors
    /// As [`PositionSetup::paper_prediction`].
    pub fn paper_fast_observer() -> Result<Self, SetupError> {
        Self::new(
            T_IN,
            GRAVITY,
            &LqeWeights::paper_fast_observer(),
            &sigma_d(),
            &sigma_gamma(),
        )
    }

    /// Builds a CCMPC on this plant with `settings` and clarabel.
    ///
    /// # Errors
    /// [`SetupError::Controller`] for invalid settings.
    pub fn controller(&self, settings: CcmpcSettings) -> Result<Ccmpc, SetupError> {
        self.controller_with_backend(settings, ClarabelBackend::default())
    }

    /// Builds a CCMPC on this plant with `settings` and `backend`.
    ///
    /// # Errors
    /// [`SetupError::Controller`] for invalid settings.
    pub fn controller_with_backend<B: QpBackend>(
        &self,
        settings: CcmpcSettings,
        backend: B,
    ) -> Result<Ccmpc<B>, SetupError> {
        Ok(Ccmpc::with_backend(&self.plant, settings, backend)?)
    }
}

/// `Σ_d` of §4.1 as a diagonal.
fn sigma_d() -> DVector<f64> {
    DVector::from_column_slice(&SIGMA_D_DIAG)
}

/// `Σ_γ` of §4.1 as a diagonal.
fn sigma_gamma() -> DVector<f64> {
    DVector::from_element(2, SIGMA_GAMMA)
}

#[cfg(test)]
mod tests {
    // One test per link from a default to [`crate::paper`], the expected
    // values written out from §4.1–§4.4 (so a wrong constant fails too).
    use super::*;
    use crate::experiment::Scenario;
    use crate::paper::{N_P, P};
    use crate::sim::AgentParams;

    #[test]
    fn controller_settings_default_to_section_4_2() {
        let s = CcmpcSettings::default();
        assert_eq!((s.N_p, s.P.to_string()), (N_P, P.to_string()));
        assert_eq!(
            s.Q_step,
            DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 10.0, 1.0]))
        );
        assert_eq!(s.R_step, DMatrix::identity(2, 2) * 100.0);
        assert_eq!(
            s.u_max,
            DVector::from_element(2, std::f64::consts::FRAC_PI_6)
        );
    }

    #[test]
    fn lqe_weights_default_to_section_4_2() {
        let p = LqeWeights::paper_prediction();
        assert_eq!(
            (p.Q, p.R),
            (DMatrix::identity(4, 4) * 100.0, DMatrix::identity(2, 2))
        );
        let f = LqeWeights::paper_fast_observer();
        assert_eq!(
            (f.Q, f.R),
            (DMatrix::identity(4, 4) * 10.0, DMatrix::identity(2, 2))
        );
    }

    #[test]
    fn agent_params_default_to_sections_4_2_and_4_3() {
        let a = AgentParams::default();
        assert_eq!(a.rate_limit.to_bits(), 100.0_f64.to_radians().to_bits());
        assert_eq!(
            a.angle_limit.to_bits(),
            std::f64::consts::FRAC_PI_6.to_bits()
        );
        assert_eq!(a.T_s_in.to_string(), "0.001");
        let q = a.quadrotor;
        assert_eq!(
            [q.m, q.I_x, q.I_y, q.I_z, q.g].map(|v| v.to_string()),
            ["1.4", "0.03", "0.03", "0.04", "9.81"]
        );
        let l = a.inner_loop;
        assert_eq!(
            [l.K_1, l.K_2, l.K_3, l.K_4, l.z_ref, l.psi_ref].map(|v| v.to_string()),
            ["-200", "100", "-3.6", "4", "5", "0"]
        );
    }

    #[test]
    fn the_default_scenario_is_section_4_4() {
        let s = Scenario::default();
        assert_eq!(s.timing.duration.to_string(), "30");
        assert_eq!(
            [s.timing.T_out, s.timing.T_in].map(|v| v.to_string()),
            ["0.2", "0.001"]
        );
        assert_eq!(s.noise.Sigma_d, vec![0.001, 0.025, 0.001, 0.025]);
        assert_eq!(s.noise.Sigma_gamma, vec![0.0011, 0.0011]);
        assert_eq!(s.gust.mu_d, vec![0.0, 2.0, 0.0, 2.0]);
        assert_eq!(
            [s.gust.start, s.gust.end].map(|v| v.to_string()),
            ["12", "20"]
        );
        assert_eq!(
            s.region.vertices,
            vec![[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]]
        );
        let starts: Vec<[f64; 2]> = s.agents.iter().map(|a| a.position).collect();
        assert_eq!(
            starts,
            vec![[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]
        );
        assert!(s
            .agents
            .iter()
            .all(|a| a.altitude.to_string() == "5" && a.velocity.map(f64::to_bits) == [0; 2]));
        // The scenario's controller is the default controller (its angle
        // bound, written in degrees, converts to π/6 within one ulp), and its
        // observers are the §4.2 LQEs.
        let (from_scenario, default) = (s.controller.settings(), CcmpcSettings::default());
        assert_eq!(
            from_scenario
                .clone()
                .with_input_bound(default.u_max.clone()),
            default
        );
        assert!((from_scenario.u_max - default.u_max).amax() <= f64::EPSILON);
        assert_eq!(
            s.controller.prediction_weights(),
            LqeWeights::paper_prediction()
        );
        assert_eq!(
            s.controller.fast_weights(),
            LqeWeights::paper_fast_observer()
        );
        assert_eq!(s.quadrotor, AgentParams::default());
    }
}
