//! The §4 position subsystem as the controller-level tests use it: the
//! setup of §4.1–§4.2, its controller, the moments before the first step,
//! plan replay, rectangular cells, objective points and the per-step input
//! of `Ccmpc::step`. The tests build these through here, so that a change
//! of the crate's constructors or of `StepInput` is made in one place.

use ccmpc::controller::{Ccmpc, CcmpcSettings, StepInput};
use ccmpc::eq10_problem::ObjectivePoint;
use ccmpc::prop1_error_covariance::ErrorMoments;
use ccmpc::setup::{PositionSetup, SetupError};
use ccmpc::verification::PlanReplay;
use ccmpc::Plant;
use nalgebra::{DMatrix, DVector};
use std::sync::OnceLock;

/// The §4 prediction setup: (18) at 0.2 s, the LQE predictor of §4.2 and
/// the noise of §4.1.
pub fn paper_setup() -> PositionSetup {
    PositionSetup::paper_prediction().expect("the §4 setup is valid")
}

/// The controller of `setup` with the default settings (§4.2: `N_p = 10`,
/// `P = 0.999`, clarabel).
pub fn paper_controller(setup: &PositionSetup) -> Ccmpc {
    setup
        .controller(CcmpcSettings::default())
        .expect("the §4 controller is valid")
}

/// A controller on `setup`'s model, observer and `Σ_δ` with the default
/// settings, but with the measurement noise `Sigma_gamma` in place of
/// `setup`'s; the construction's error, if any (of the plant or of the
/// controller), is the caller's to check.
pub fn controller_with_sigma_gamma(
    setup: &PositionSetup,
    Sigma_gamma: &DMatrix<f64>,
) -> Result<Ccmpc, SetupError> {
    let p = &setup.plant;
    let plant = Plant::new(
        p.model().clone(),
        p.observer().clone(),
        p.Sigma_delta().clone(),
        Sigma_gamma.clone(),
    )?;
    Ok(Ccmpc::new(&plant, CcmpcSettings::default())?)
}

/// `Σ_ε(−1) = Σ_δ`, `μ_ε(−1) = 0`: the moments the controller assumes
/// before its first step.
pub fn default_moments(setup: &PositionSetup) -> ErrorMoments {
    setup.plant.initial_moments().expect("Σ_δ of §4 is valid")
}

/// Open-loop replay of plans through (4)–(5) on `setup`'s model, observer
/// and noise.
pub fn plan_replay(setup: &PositionSetup) -> PlanReplay {
    PlanReplay::new(&setup.plant).expect("the §4 setup can be replayed")
}

/// `{x_min ≤ x ≤ x_max, y_min ≤ y ≤ y_max}` as `H_W x ≤ θ`, rows in the
/// order `x ≤`, `−x ≤`, `y ≤`, `−y ≤` (written out here, not taken from
/// the crate's polygon code; an empty rectangle, `x_min > x_max`, is
/// allowed).
pub fn rectangle(x_min: f64, x_max: f64, y_min: f64, y_max: f64) -> (DMatrix<f64>, DVector<f64>) {
    (
        DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]),
        DVector::from_vec(vec![x_max, -x_min, y_max, -y_min]),
    )
}

/// The objective point at rest at `(cx, cy)`: `x⁰ = (cx, 0, cy, 0)`,
/// `u⁰ = 0`.
pub fn objective(cx: f64, cy: f64) -> ObjectivePoint {
    ObjectivePoint {
        x0: DVector::from_vec(vec![cx, 0.0, cy, 0.0]),
        u0: DVector::zeros(2),
    }
}

/// `μ_d = 0`, no known disturbance, for the §4 state (`n = 4`); `'static`
/// so that a `StepInput` of any lifetime can borrow it.
pub fn no_gust() -> &'static DVector<f64> {
    static ZERO: OnceLock<DVector<f64>> = OnceLock::new();
    ZERO.get_or_init(|| DVector::zeros(4))
}

/// The input of one `Ccmpc::step`: estimate `x̂(k)`, cell `(H_W, θ)`,
/// objective and the moments `Σ_ε(k−1)`, `μ_ε(k−1)`, with no known
/// disturbance ([`no_gust`]). With one, `StepInput { mu_d, ..step_input(…) }`.
pub fn step_input<'a>(
    x_hat: &'a DVector<f64>,
    (H_W, theta): (&'a DMatrix<f64>, &'a DVector<f64>),
    objective: &'a ObjectivePoint,
    moments_prev: &'a ErrorMoments,
) -> StepInput<'a> {
    StepInput {
        x_hat,
        H_W,
        theta,
        objective,
        mu_d: no_gust(),
        moments_prev,
    }
}
