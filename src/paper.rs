//! The numbers of §4 of the paper, in one place, and the position
//! subsystem they assemble: the model (18), its two observers and the noise
//! covariances.
//!
//! Every default that reproduces §4 is derived from the constants below:
//! [`CcmpcSettings::default`], the `Default` of
//! [`crate::experiment::Scenario`], [`LqeWeights::paper_prediction`] and
//! [`LqeWeights::paper_fast_observer`], and the `Default`s of
//! [`crate::sim::AgentParams`], [`crate::sim::QuadrotorParams`] and
//! [`crate::sim::InnerLoopParams`]. A test per link checks that each
//! default equals its constants (`paper::tests`).
//!
//! | symbol | value | constant | source |
//! |---|---|---|---|
//! | `Σ_d` | `diag(0.001, 0.025, 0.001, 0.025)` | [`SIGMA_D_DIAG`] | §4.1 |
//! | `Σ_γ` | `0.0011 I₂` | [`SIGMA_GAMMA`] | §4.1 |
//! | `g` | 9.81 m/s² | [`GRAVITY`] | §4.1, §4.3 |
//! | `T_s^out`, `T_s^in` | 0.2 s, 1 ms | [`T_OUT`], [`T_IN`] | §4.2 |
//! | LQE of `L` | `Q = 100 I₄`, `R = I₂` at `T_s^out` | [`PREDICTION_LQE_Q`], [`PREDICTION_LQE_R`] | §4.2 |
//! | LQE of the 1 ms observer | `Q = 10 I₄`, `R = I₂` at `T_s^in` | [`FAST_LQE_Q`], [`FAST_LQE_R`] | §4.2 |
//! | `N_p`, `P` | 10, 0.999 | [`N_P`], [`P`] | §4.2 |
//! | `Q`, `R` per step | `diag(10, 1, 10, 1)`, `100 I₂` | [`Q_STEP_DIAG`], [`R_STEP_DIAG`] | §4.2 |
//! | angle bound | ±30° = ±π/6 | [`U_MAX_DEG`], [`U_MAX_RAD`] | §4.2 |
//! | angle rate limit | 100°/s | [`RATE_LIMIT_DEG_S`] | §4.2 |
//! | `m`, `I_x = I_y`, `I_z` | 1.4 kg, 0.03, 0.04 kg·m² | [`MASS`], [`I_XY`], [`I_Z`] | §4.3 |
//! | `K₁ … K₄` | −200, 100, −3.6, 4 | [`K_1`], [`K_2`], [`K_3`], [`K_4`] | §4.3 |
//! | `W` | `[−10, 10]²` m | [`REGION_HALF_WIDTH`] | §4.4 |
//! | starts, altitude | `(±1, ±1)`, 5 m | [`STARTS`], [`ALTITUDE`] | §4.4 |
//! | gust | `μ_d = (0, 2, 0, 2)` for 12 s ≤ t < 20 s | [`GUST_MU_D`], [`GUST_START`], [`GUST_END`] | §4.4 |
//! | run length | 30 s (the span of Fig. 3) | [`DURATION`] | §4.4 |
//! | estimation-error claim | `‖ε₂‖ < 6·10⁻³` m | [`ESTIMATION_ERROR_CLAIM`] | §4.4, Fig. 3 |

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::controller::{Ccmpc, CcmpcSettings, ControllerError};
use crate::deployment::{Plant, PlantError};
use crate::eq01_continuous_model::{ContinuousModel, ModelError};
use crate::eq02_discretisation::{sigma_delta, DiscreteModel};
use crate::eq03_observer::{LqeWeights, Observer, ObserverError};
use crate::qp::{ClarabelBackend, QpBackend};

/// Gravitational acceleration `g = 9.81 m·s⁻²` used in the model (18) of
/// §4.1 and by the quadrotor of §4.3.
pub const GRAVITY: f64 = 9.81;

/// Diagonal of `Σ_d` (§4.1).
pub const SIGMA_D_DIAG: [f64; 4] = [0.001, 0.025, 0.001, 0.025];
/// `Σ_γ = SIGMA_GAMMA · I₂` (§4.1).
pub const SIGMA_GAMMA: f64 = 0.0011;
/// `T_s^out`, s (§4.2).
pub const T_OUT: f64 = 0.2;
/// `T_s^in`, s (§4.2).
pub const T_IN: f64 = 1e-3;
/// LQE weight `Q = PREDICTION_LQE_Q · I₄` of the prediction observer (§4.2).
pub const PREDICTION_LQE_Q: f64 = 100.0;
/// LQE weight `R = PREDICTION_LQE_R · I₂` of the prediction observer (§4.2).
pub const PREDICTION_LQE_R: f64 = 1.0;
/// LQE weight `Q = FAST_LQE_Q · I₄` of the 1 ms observer (§4.2).
pub const FAST_LQE_Q: f64 = 10.0;
/// LQE weight `R = FAST_LQE_R · I₂` of the 1 ms observer (§4.2).
pub const FAST_LQE_R: f64 = 1.0;
/// Prediction horizon `N_p` (§4.2).
pub const N_P: usize = 10;
/// Chance level `P` of (13) (§4.2).
pub const P: f64 = 0.999;
/// Diagonal of the per-step state weight (§4.2).
pub const Q_STEP_DIAG: [f64; 4] = [10.0, 1.0, 10.0, 1.0];
/// Diagonal of the per-step input weight (§4.2).
pub const R_STEP_DIAG: [f64; 2] = [100.0, 100.0];
/// Bound on each angle command and reference, degrees (§4.2), as a
/// scenario file writes it.
pub const U_MAX_DEG: f64 = 30.0;
/// The same bound in radians, `π/6` rounded once (the library defaults
/// [`CcmpcSettings::default`] and [`crate::sim::AgentParams`] use it;
/// `U_MAX_DEG.to_radians()` is one unit in the last place below it).
pub const U_MAX_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// Rate limit of the angle references, degrees per second (§4.2).
pub const RATE_LIMIT_DEG_S: f64 = 100.0;
/// Quadrotor mass, kg (§4.3).
pub const MASS: f64 = 1.4;
/// Moments of inertia `I_x = I_y`, kg·m² (§4.3).
pub const I_XY: f64 = 0.03;
/// Moment of inertia `I_z`, kg·m² (§4.3).
pub const I_Z: f64 = 0.04;
/// Rate-feedback gain `K₁` of the attitude loops (§4.3).
pub const K_1: f64 = -200.0;
/// Angle-feedback gain `K₂` of the attitude loops (§4.3).
pub const K_2: f64 = 100.0;
/// Vertical-speed gain `K₃` of the altitude loop (§4.3).
pub const K_3: f64 = -3.6;
/// Altitude gain `K₄` of the altitude loop (§4.3).
pub const K_4: f64 = 4.0;
/// `W = [−REGION_HALF_WIDTH, REGION_HALF_WIDTH]²`, m (§4.4).
pub const REGION_HALF_WIDTH: f64 = 10.0;
/// The agents' planar starts, m (§4.4).
pub const STARTS: [[f64; 2]; 4] = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
/// The hovering altitude, m, the altitude reference `z_ref` too (§4.4).
pub const ALTITUDE: f64 = 5.0;
/// `μ_d` during the gust (§4.4; it enters the velocity derivatives, m/s²,
/// `docs/errata.md#e19`).
pub const GUST_MU_D: [f64; 4] = [0.0, 2.0, 0.0, 2.0];
/// Start of the gust, s (§4.4).
pub const GUST_START: f64 = 12.0;
/// End of the gust, s (§4.4).
pub const GUST_END: f64 = 20.0;
/// Simulated time, s: the span of Fig. 3 (§4.4).
pub const DURATION: f64 = 30.0;
/// The paper's claim for agent 2's estimation error, m (§4.4, Fig. 3),
/// which the stated noise does not reproduce (`docs/errata.md#e15`).
pub const ESTIMATION_ERROR_CLAIM: f64 = 6e-3;

/// The §4 data could not be assembled (only with user-modified inputs).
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

/// One discretisation of the position subsystem, with its observer and
/// noise covariances as a [`Plant`], and the continuous data it came from.
#[derive(Debug, Clone)]
pub struct PositionSetup {
    /// The continuous model whose ZOH is (18).
    pub continuous: ContinuousModel,
    /// `Σ_d` (continuous).
    pub Sigma_d: DMatrix<f64>,
    /// (18) at the chosen `T_s`, its steady-state LQE predictor, `Σ_δ` at
    /// `T_s` (Van Loan) and `Σ_γ`.
    pub plant: Plant,
}

impl PositionSetup {
    /// The position subsystem at `T_s` for gravity `g`, with observer
    /// weights `weights` and noise `Σ_d = diag(sigma_d)`,
    /// `Σ_γ = diag(sigma_gamma)`.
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
    /// None in practice (the data are fixed); the `Result` carries the
    /// validation of the constructors it calls.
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

    /// A CCMPC on this setup's plant with `settings` and the clarabel back
    /// end.
    ///
    /// # Errors
    /// [`SetupError::Controller`] for invalid settings.
    pub fn controller(&self, settings: CcmpcSettings) -> Result<Ccmpc, SetupError> {
        self.controller_with_backend(settings, ClarabelBackend::default())
    }

    /// A CCMPC on this setup's plant with `settings` and the back end
    /// `backend`.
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
    //! One test per link from a default to the constants above. The
    //! expected values are written out from the paper's text (§4.1–§4.4),
    //! independently of the constants, so a wrong constant fails too.
    use super::*;
    use crate::experiment::Scenario;
    use crate::sim::AgentParams;

    #[test]
    fn the_constants_are_the_papers_printed_values() {
        assert_eq!(
            SIGMA_D_DIAG.map(|v| v.to_string()),
            ["0.001", "0.025", "0.001", "0.025"]
        );
        assert_eq!(SIGMA_GAMMA.to_string(), "0.0011");
        assert_eq!([T_OUT, T_IN].map(|v| v.to_string()), ["0.2", "0.001"]);
        assert_eq!(N_P, 10);
        assert_eq!(P.to_string(), "0.999");
        assert_eq!(Q_STEP_DIAG.map(|v| v.to_string()), ["10", "1", "10", "1"]);
        assert_eq!(R_STEP_DIAG.map(|v| v.to_string()), ["100", "100"]);
        assert_eq!(
            [U_MAX_DEG, RATE_LIMIT_DEG_S].map(|v| v.to_string()),
            ["30", "100"]
        );
        assert_eq!(
            [MASS, I_XY, I_Z].map(|v| v.to_string()),
            ["1.4", "0.03", "0.04"]
        );
        assert_eq!(
            [K_1, K_2, K_3, K_4].map(|v| v.to_string()),
            ["-200", "100", "-3.6", "4"]
        );
        assert_eq!(GUST_MU_D.map(|v| v.to_string()), ["0", "2", "0", "2"]);
        assert_eq!(
            [GUST_START, GUST_END, DURATION, ALTITUDE].map(|v| v.to_string()),
            ["12", "20", "30", "5"]
        );
        assert_eq!(GRAVITY.to_string(), "9.81");
        // π/6 and 30° agree to one unit in the last place.
        assert!((U_MAX_RAD - U_MAX_DEG.to_radians()).abs() <= f64::EPSILON * U_MAX_RAD);
    }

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
