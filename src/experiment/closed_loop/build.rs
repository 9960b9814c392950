//! What the closed loop is built from, once: plants, fleet, noise, vehicles.

use nalgebra::{DVector, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{sim_error, ExperimentError, Vehicle};
use crate::deployment::{DeploymentAgent, Fleet};
use crate::experiment::scenario::{diag, Scenario};
use crate::experiment::tally::AgentMetrics;
use crate::ext_offset_free::{augmented_settings, augmented_setup, planar_acceleration};
use crate::geometry::ConvexPolygon;
use crate::qp::SelectedBackend;
use crate::setup::{PositionSetup, SetupError};
use crate::sim::quadrotor::{QuadState, VX, VY, X, Y, Z};
use crate::sim::{Agent, MeasurementNoise, ProcessNoise};

/// Builds the augmented prediction and 1 ms plants of `estimated`
/// ([`augmented_setup`], [`planar_acceleration`]), `Q_d` =
/// `prediction_disturbance_lqe_Q`, `fast_disturbance_lqe_Q`, `Σ_w` =
/// `disturbance_walk`.
fn augmented(
    scenario: &Scenario,
    pred: &PositionSetup,
    fast: &PositionSetup,
) -> Result<(PositionSetup, PositionSetup), ExperimentError> {
    let c = &scenario.controller;
    let (B_dC, C_d) = planar_acceleration();
    let walk = diag(&c.disturbance_walk);
    let pred_a = augmented_setup(
        pred,
        &c.prediction_weights(),
        (&B_dC, &C_d),
        &diag(&c.prediction_disturbance_lqe_Q),
        &walk,
    )?;
    let fast_a = augmented_setup(
        fast,
        &c.fast_weights(),
        (&B_dC, &C_d),
        &diag(&c.fast_disturbance_lqe_Q),
        &walk,
    )?;
    Ok((pred_a, fast_a))
}

/// What a run is built on: the region, the plants at `T_out` (controller)
/// and `T_in` (noise, 1 ms observer), the augmented 1 ms plant of
/// `estimated`, and its `n_d` disturbance states after the 4 of (18) (0
/// otherwise).
pub(super) struct Plants {
    pub(super) region: ConvexPolygon,
    pub(super) pred: PositionSetup,
    pub(super) fast: PositionSetup,
    pub(super) estimator: Option<PositionSetup>,
    pub(super) n_d: usize,
}

/// Builds the [`Plants`] of a validated `scenario`.
pub(super) fn plants(scenario: &Scenario) -> Result<Plants, ExperimentError> {
    scenario.validate()?;
    let (c, t) = (&scenario.controller, &scenario.timing);
    let region = ConvexPolygon::from_vertices(scenario.region.vertices.clone())
        .map_err(ExperimentError::Region)?;
    let pred = scenario.position_setup(t.T_out, &c.prediction_weights())?;
    let fast = scenario.position_setup(t.T_in, &c.fast_weights())?;
    // Under `estimated` the controller and the 1 ms observer run on the
    // augmented plants; the simulation's noise stays that of `fast`.
    let (pred, estimator) = if c.disturbance.estimates_mean() {
        let (pred_a, fast_a) = augmented(scenario, &pred, &fast)?;
        (pred_a, Some(fast_a))
    } else {
        (pred, None)
    };
    let estimating = estimator.as_ref().unwrap_or(&fast);
    let n_d = estimating.plant.model().n() - fast.plant.model().n();
    Ok(Plants {
        region,
        pred,
        fast,
        estimator,
        n_d,
    })
}

/// Builds the fleet: one [`deployment_agent`] per vehicle.
pub(super) fn fleet(
    scenario: &Scenario,
    region: ConvexPolygon,
    (pred, fast): (&PositionSetup, &PositionSetup),
    n_d: usize,
) -> Result<Fleet<SelectedBackend>, ExperimentError> {
    let agent = deployment_agent(scenario, (pred, fast), n_d)?;
    Fleet::new(region, vec![agent; scenario.agents.len()])
        .map_err(|source| ExperimentError::Round { t: 0.0, source })
}

/// Builds the agent of [`fleet`]: the controller on `pred` with the
/// scenario's settings, back end and policies, `fast` its estimator.
pub(super) fn deployment_agent(
    scenario: &Scenario,
    (pred, fast): (&PositionSetup, &PositionSetup),
    n_d: usize,
) -> Result<DeploymentAgent<SelectedBackend>, ExperimentError> {
    let c = &scenario.controller;
    let backend = c
        .qp_backend
        .backend()
        .map_err(|e| SetupError::Controller(e.into()))?;
    let estimated = c.disturbance.estimates_mean();
    let settings = if estimated {
        augmented_settings(c.settings(), n_d)
    } else {
        c.settings()
    };
    let ctrl = pred.controller_with_backend(settings, backend)?;
    DeploymentAgent::new(ctrl, c.policies())
        .and_then(|a| a.with_estimator(&fast.plant))
        .and_then(|a| {
            if estimated {
                a.with_disturbance_states(n_d)
            } else {
                Ok(a)
            }
        })
        .map_err(ExperimentError::Agent)
}

impl Scenario {
    /// Builds the [`DeploymentAgent`] each vehicle of [`run`](super::run)
    /// runs: the controller at `T_out` with the scenario's settings, back end
    /// and policies, the 1 ms observer its estimator; under `estimated`
    /// ([`crate::ext_offset_free`]) both augmented, `x̂` then
    /// `[x, v_x, y, v_y, d_x, d_y]`.
    ///
    /// # Errors
    /// [`ExperimentError::Scenario`] if [`Scenario::validate`] fails;
    /// [`ExperimentError::Setup`] if a model, observer or controller cannot
    /// be built, [`ExperimentError::OffsetFree`] if the augmented plants
    /// cannot; [`ExperimentError::Agent`] if the agent refuses its estimator
    /// or disturbance states.
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::Scenario;
    /// use ccmpc::ext_offset_free::DisturbancePolicy;
    /// let agent = Scenario::default().deployment_agent().unwrap();
    /// assert_eq!(agent.plant().model().n(), 4);
    /// let mut s = Scenario::default();
    /// s.controller.disturbance = DisturbancePolicy::Estimated;
    /// assert_eq!(s.deployment_agent().unwrap().plant().model().n(), 6);
    /// ```
    pub fn deployment_agent(&self) -> Result<DeploymentAgent<SelectedBackend>, ExperimentError> {
        self.validate()?;
        let (c, t) = (&self.controller, &self.timing);
        let pred = self.position_setup(t.T_out, &c.prediction_weights())?;
        let fast = self.position_setup(t.T_in, &c.fast_weights())?;
        if c.disturbance.estimates_mean() {
            let (pred_a, fast_a) = augmented(self, &pred, &fast)?;
            let n_d = pred_a.plant.model().n() - pred.plant.model().n();
            deployment_agent(self, (&pred_a, &fast_a), n_d)
        } else {
            deployment_agent(self, (&pred, &fast), 0)
        }
    }
}

/// Builds the process noise (mean set per inner step) and measurement noise
/// of the fast plant, or none.
pub(super) fn noise(
    scenario: &Scenario,
    fast: &PositionSetup,
) -> Result<(ProcessNoise, MeasurementNoise), ExperimentError> {
    if !scenario.noise.enabled {
        return Ok((ProcessNoise::none(), MeasurementNoise::none()));
    }
    let n = fast.plant.model().n();
    let process = ProcessNoise::from_covariance(&DVector::zeros(n), fast.plant.Sigma_delta())
        .map_err(sim_error(0, 0.0))?;
    let measurement =
        MeasurementNoise::from_covariance(fast.plant.Sigma_gamma()).map_err(sim_error(0, 0.0))?;
    Ok((process, measurement))
}

/// Builds vehicle `i` hovering at its start, its estimate the true state
/// (§4.4), its noise stream `i` of the seed.
pub(super) fn vehicle(
    scenario: &Scenario,
    measurement: &MeasurementNoise,
    n_d: usize,
    i: usize,
) -> Result<Vehicle, ExperimentError> {
    // The disturbance estimate d̂ starts at 0.
    let mut params = scenario.quadrotor;
    params.T_s_in = scenario.timing.T_in;
    let start = &scenario.agents[i];
    let mut s = QuadState::zeros();
    s[X] = start.position[0];
    s[Y] = start.position[1];
    s[Z] = start.altitude;
    s[VX] = start.velocity[0];
    s[VY] = start.velocity[1];
    let plant = Agent::new(params, s, Vector2::zeros()).map_err(sim_error(i, 0.0))?;
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.noise.seed);
    rng.set_stream(i as u64);
    let y_prev = plant.measure(measurement, &mut rng);
    Ok(Vehicle {
        x_hat: DVector::from_iterator(
            4 + n_d,
            plant
                .position_state()
                .iter()
                .copied()
                .chain(std::iter::repeat_n(0.0, n_d)),
        ),
        y_prev,
        plant,
        command: Vector2::zeros(),
        input_map: scenario.controller.input_map,
        rng,
        r: DVector::zeros(2),
        y: DVector::zeros(2),
        next: DVector::zeros(4 + n_d),
        metrics: AgentMetrics::default(),
    })
}
