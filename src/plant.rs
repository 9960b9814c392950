//! The plant an agent's controller predicts with: the discrete model (2),
//! its observer (3) and the covariances `Σ_δ`, `Σ_γ` of Proposition 1,
//! validated once ([`Plant::new`]) for (7)–(8), Proposition 1 and (15)–(16).

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::eq02_discretisation::DiscreteModel;
use crate::eq03_observer::Observer;
use crate::linalg::{
    check_finite, check_shape, check_symmetric, cholesky_certificate, InputError, Num,
};
use crate::prop1_error_covariance::{steady_state_error_covariance, ErrorMoments, Prop1Error};

/// A plant that cannot be assembled.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A matrix is malformed or a covariance not certified positive
    /// definite (named: `L`, `Sigma_delta`, `Sigma_gamma`).
    #[error("plant: {0}")]
    Input(#[from] InputError),
    /// The observer was designed at another sampling period than the model's
    /// (its `A_L = A − L C` is not this model's error dynamics).
    #[error(
        "plant: the observer was designed for T_s = {observer} s but the model is sampled at T_s = {model} s; expected the same sampling time",
        observer = Num(*observer),
        model = Num(*model)
    )]
    SamplingTimeMismatch {
        /// The model's sampling period [`DiscreteModel::T_s`], s.
        model: f64,
        /// The period the observer was designed for, [`Observer::T_s`], s.
        observer: f64,
    },
    /// `I − A_L` could not be factorised: no computed steady-state error mean.
    #[error(
        "plant: I - A_L is numerically singular (spectral radius of A_L = {spectral_radius}): the estimation error's mean has no steady state",
        spectral_radius = Num(*spectral_radius)
    )]
    NoSteadyState {
        /// `ρ(A_L)`.
        spectral_radius: f64,
    },
}

/// The model (2), its observer (3), and the covariances `Σ_δ` (discretised
/// process noise) and `Σ_γ` (measurement noise); always consistent (built
/// only by [`Plant::new`], read through getters).
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    model: DiscreteModel,
    observer: Observer,
    Sigma_delta: DMatrix<f64>,
    Sigma_gamma: DMatrix<f64>,
}

impl Plant {
    /// Builds the plant, checking that `L` is `n × p`, the observer was
    /// designed at the model's `T_s`, and `Σ_δ` (`n × n`), `Σ_γ` (`p × p`)
    /// are finite, symmetric and certified positive definite
    /// ([`cholesky_certificate`]).
    ///
    /// # Errors
    /// [`PlantError::Input`] naming the first offending matrix;
    /// [`PlantError::SamplingTimeMismatch`] naming both sampling times.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::eq03_observer::{LqeWeights, Observer};
    /// use ccmpc::Plant;
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// let observer = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
    /// let plant = Plant::new(model.clone(), observer.clone(),
    ///     DMatrix::identity(4, 4) * 1e-3, DMatrix::identity(2, 2) * 1e-3).unwrap();
    /// assert_eq!(plant.model().n(), 4);
    /// // A covariance that is not positive definite is refused by name.
    /// let err = Plant::new(model, observer, DMatrix::identity(4, 4), -DMatrix::identity(2, 2))
    ///     .unwrap_err();
    /// assert!(err.to_string().starts_with("plant: Sigma_gamma is not positive definite"), "{err}");
    /// ```
    pub fn new(
        model: DiscreteModel,
        observer: Observer,
        Sigma_delta: DMatrix<f64>,
        Sigma_gamma: DMatrix<f64>,
    ) -> Result<Self, PlantError> {
        let (n, p) = (model.n(), model.p());
        check_shape("L", observer.L(), n, p)?;
        // The same period, to the bit: the observer's A_L was computed from
        // a model built with exactly this T_s.
        #[allow(clippy::float_cmp)]
        if observer.T_s() != model.T_s() {
            return Err(PlantError::SamplingTimeMismatch {
                model: model.T_s(),
                observer: observer.T_s(),
            });
        }
        for (name, S, size) in [
            ("Sigma_delta", &Sigma_delta, n),
            ("Sigma_gamma", &Sigma_gamma, p),
        ] {
            check_shape(name, S, size, size)?;
            check_finite(name, S)?;
            check_symmetric(name, S)?;
            cholesky_certificate(name, S)?;
        }
        Ok(Self {
            model,
            observer,
            Sigma_delta,
            Sigma_gamma,
        })
    }

    /// The discrete model (2).
    #[must_use]
    pub fn model(&self) -> &DiscreteModel {
        &self.model
    }

    /// The observer (3).
    #[must_use]
    pub fn observer(&self) -> &Observer {
        &self.observer
    }

    /// `Σ_δ`, the covariance of `δ(k)`.
    #[must_use]
    pub fn Sigma_delta(&self) -> &DMatrix<f64> {
        &self.Sigma_delta
    }

    /// `Σ_γ`, the covariance of `γ(k)`.
    #[must_use]
    pub fn Sigma_gamma(&self) -> &DMatrix<f64> {
        &self.Sigma_gamma
    }

    /// The crate's initial error moments, where the paper is silent:
    /// `Σ_ε(0) = Σ_δ`, `μ_ε(0) = 0` ([`ErrorMoments::with_default_initial`]).
    ///
    /// # Errors
    /// None in practice (`Σ_δ` is certified); that of
    /// [`ErrorMoments::with_default_initial`].
    pub fn initial_moments(&self) -> Result<ErrorMoments, Prop1Error> {
        ErrorMoments::with_default_initial(&self.Sigma_delta)
    }

    /// Steps Proposition 1's recursions with this plant and the known mean
    /// `μ_δ = Φ μ_d` ([`ErrorMoments::step`]).
    ///
    /// # Errors
    /// As [`ErrorMoments::step`]: [`InputError::NonFinite`] naming
    /// `mu_delta`, `mu_eps(k)` or `Sigma_eps(k)`.
    pub fn advance_moments(
        &self,
        prev: &ErrorMoments,
        mu_delta: &DVector<f64>,
    ) -> Result<ErrorMoments, Prop1Error> {
        prev.step(
            &self.observer,
            &self.Sigma_delta,
            &self.Sigma_gamma,
            mu_delta,
        )
    }

    /// The limit `Σ_ε^∞` of Proposition 1's covariance recursion
    /// ([`steady_state_error_covariance`]).
    ///
    /// # Errors
    /// As [`steady_state_error_covariance`].
    pub fn steady_state_error_covariance(&self) -> Result<DMatrix<f64>, Prop1Error> {
        steady_state_error_covariance(&self.observer, &self.Sigma_delta, &self.Sigma_gamma)
    }

    /// The steady-state error mean under a constant known `μ_d`, as a map:
    /// `μ_ε^∞ = (I − A_L)⁻¹ Φ μ_d`, the fixed point of
    /// `μ_ε(k) = A_L μ_ε(k−1) + Φ μ_d` (Proposition 1; `ρ(A_L) < 1`).
    ///
    /// # Errors
    /// [`PlantError::NoSteadyState`] if the LU of `I − A_L` fails.
    pub fn steady_state_bias_map(&self) -> Result<DMatrix<f64>, PlantError> {
        let n = self.model.n();
        (DMatrix::identity(n, n) - self.observer.A_L())
            .lu()
            .solve(self.model.Phi())
            .ok_or(PlantError::NoSteadyState {
                spectral_radius: self.observer.spectral_radius(),
            })
    }
}
