//! The data of §4 of the paper, assembled: the position model (18), its two
//! observers, the noise covariances and the controller of §4.2.
//!
//! | symbol | value | source |
//! |---|---|---|
//! | `Σ_d` | `diag(0.001, 0.025, 0.001, 0.025)` | §4.1 |
//! | `Σ_γ` | `0.0011 I₂` | §4.1 |
//! | `T_s^out`, `T_s^in` | 0.2 s, 1 ms | §4.2 |
//! | LQE of `L` | `Q = 100 I₄`, `R = I₂` at `T_s^out` | §4.2 |
//! | LQE of the 1 ms observer | `Q = 10 I₄`, `R = I₂` at `T_s^in` | §4.2 |
//! | controller | [`CcmpcSettings::default`] | §4.2 |

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::controller::{Ccmpc, CcmpcSettings, ControllerError};
use crate::eq01_continuous_model::{ContinuousModel, ModelError, GRAVITY};
use crate::eq02_discretisation::{sigma_delta, DiscreteModel};
use crate::eq03_observer::{LqeWeights, Observer, ObserverError};

/// Diagonal of `Σ_d` (§4.1).
pub const SIGMA_D_DIAG: [f64; 4] = [0.001, 0.025, 0.001, 0.025];
/// `Σ_γ = SIGMA_GAMMA · I₂` (§4.1).
pub const SIGMA_GAMMA: f64 = 0.0011;
/// `T_s^out`, s (§4.2).
pub const T_OUT: f64 = 0.2;
/// `T_s^in`, s (§4.2).
pub const T_IN: f64 = 1e-3;

/// The §4 data could not be assembled (only with user-modified inputs).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SetupError {
    /// The model or `Σ_δ`.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The observer.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// The controller.
    #[error(transparent)]
    Controller(#[from] ControllerError),
}

/// One discretisation of the position subsystem with its observer and
/// noise covariances.
#[derive(Debug, Clone)]
pub struct PositionSetup {
    /// The continuous model whose ZOH is (18).
    pub continuous: ContinuousModel,
    /// (18) at the chosen `T_s`.
    pub model: DiscreteModel,
    /// The steady-state LQE predictor.
    pub observer: Observer,
    /// `Σ_d` (continuous).
    pub Sigma_d: DMatrix<f64>,
    /// `Σ_δ` at the chosen `T_s` (Van Loan).
    pub Sigma_delta: DMatrix<f64>,
    /// `Σ_γ`.
    pub Sigma_gamma: DMatrix<f64>,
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
        Ok(Self {
            continuous,
            model,
            observer,
            Sigma_d,
            Sigma_delta,
            Sigma_gamma: DMatrix::from_diagonal(sigma_gamma),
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

    /// A CCMPC on this setup with `settings` and the clarabel back end.
    ///
    /// # Errors
    /// [`SetupError::Controller`] for invalid settings.
    pub fn controller(&self, settings: CcmpcSettings) -> Result<Ccmpc, SetupError> {
        Ok(Ccmpc::new(
            &self.model,
            &self.observer,
            &self.Sigma_delta,
            &self.Sigma_gamma,
            settings,
        )?)
    }
}

fn sigma_d() -> DVector<f64> {
    DVector::from_column_slice(&SIGMA_D_DIAG)
}

fn sigma_gamma() -> DVector<f64> {
    DVector::from_element(2, SIGMA_GAMMA)
}
