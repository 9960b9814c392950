//! Eq. (5): the estimate dynamics written with the estimation error.
//!
//! $$ \hat x(k+1) = A \hat x(k) + B u(k) + L C \varepsilon(k) + L \gamma(k), $$
//!
//! obtained from (3) with `y(k) − ŷ(k) = C ε(k) + γ(k)`.

use nalgebra::DVector;

use crate::eq02_discretisation::DiscreteModel;
use crate::eq03_observer::{Observer, ObserverError};
use crate::linalg::{check_finite_vec, check_vec_len};

/// Computes one step of the estimate dynamics (5) from the estimation error.
///
/// # Errors
/// [`ObserverError::Input`] if `model` does not have the observer's
/// dimensions, a vector has the wrong length or a non-finite entry.
///
/// # Example
/// ```
/// use nalgebra::DVector;
/// use ccmpc::eq02_discretisation::DiscreteModel;
/// use ccmpc::eq03_observer::{LqeWeights, Observer};
/// use ccmpc::eq05_estimate_dynamics::estimate_step;
/// let model = DiscreteModel::paper_model_18(0.2).unwrap();
/// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
/// // With ε = 0 and γ = 0 the estimate follows the nominal model A x̂ + B u.
/// let x = DVector::from_vec(vec![1.0, 0.5, -1.0, 0.0]);
/// let u = DVector::from_vec(vec![0.1, 0.0]);
/// let next = estimate_step(&model, &obs, &x, &u, &DVector::zeros(4), &DVector::zeros(2)).unwrap();
/// assert!((next - (model.A() * &x + model.B() * &u)).amax() < 1e-15);
/// ```
pub fn estimate_step(
    model: &DiscreteModel,
    observer: &Observer,
    x_hat: &DVector<f64>,
    u: &DVector<f64>,
    eps: &DVector<f64>,
    gamma: &DVector<f64>,
) -> Result<DVector<f64>, ObserverError> {
    observer.check_model(model)?;
    let (n, m, p) = (model.n(), model.m(), model.p());
    check_vec_len("x_hat", x_hat, n)?;
    check_vec_len("u", u, m)?;
    check_vec_len("eps", eps, n)?;
    check_vec_len("gamma", gamma, p)?;
    check_finite_vec("x_hat", x_hat)?;
    check_finite_vec("u", u)?;
    check_finite_vec("eps", eps)?;
    check_finite_vec("gamma", gamma)?;
    // Output error y − ŷ = C ε + γ.
    let mut innovation = gamma.clone();
    innovation.gemv(1.0, model.C(), eps, 1.0);
    let mut next = model.A() * x_hat;
    next.gemv(1.0, model.B(), u, 1.0);
    next.gemv(1.0, observer.L(), &innovation, 1.0);
    Ok(next)
}

/// Computes one step of (5) for the observer that adds the known mean `μ_δ`
/// ([`Observer::predict_feedforward`]):
///
/// $$ \hat x\_i(k+1) = A \hat x\_i(k) + B u\_i(k) + L C \varepsilon\_i(k) +
///    L \gamma\_i(k) + \mu\_\delta . $$
///
/// Extension beyond the paper (`crate::ext_offset_free`, policies
/// `feedforward` and `estimated`).
///
/// # Errors
/// As [`estimate_step`], and [`ObserverError::Input`] if `mu_delta` has not
/// `n` finite entries.
pub fn estimate_step_feedforward(
    model: &DiscreteModel,
    observer: &Observer,
    x_hat: &DVector<f64>,
    u: &DVector<f64>,
    eps: &DVector<f64>,
    gamma: &DVector<f64>,
    mu_delta: &DVector<f64>,
) -> Result<DVector<f64>, ObserverError> {
    check_vec_len("mu_delta", mu_delta, model.n())?;
    check_finite_vec("mu_delta", mu_delta)?;
    Ok(estimate_step(model, observer, x_hat, u, eps, gamma)? + mu_delta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eq03_observer::LqeWeights;
    use approx::assert_relative_eq;

    #[test]
    fn error_enters_through_l_c() {
        // x̂ = 0, u = 0, γ = 0: x̂(k+1) = L C ε (hand substitution in (5)).
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let eps = DVector::from_row_slice(&[0.2, 5.0, -0.4, 7.0]);
        let next = estimate_step(
            &model,
            &obs,
            &DVector::zeros(4),
            &DVector::zeros(2),
            &eps,
            &DVector::zeros(2),
        )
        .unwrap();
        // Velocities are not measured: only ε_x = 0.2 and ε_y = −0.4 matter.
        let expected = obs.L() * DVector::from_row_slice(&[0.2, -0.4]);
        assert_relative_eq!(next, expected, epsilon = 1e-14);
    }

    #[test]
    fn mismatched_model_is_rejected() {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let other = crate::eq01_continuous_model::ContinuousModel::new(
            nalgebra::DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            nalgebra::DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            nalgebra::DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            crate::eq01_continuous_model::StateLayout::new(0, 0),
        )
        .unwrap();
        let other = DiscreteModel::from_continuous(&other, 0.2).unwrap();
        let err = estimate_step(
            &other,
            &obs,
            &DVector::zeros(2),
            &DVector::zeros(1),
            &DVector::zeros(2),
            &DVector::zeros(1),
        )
        .unwrap_err();
        assert_eq!(err.to_string(), "L is 4×2, expected 2×1");
    }
}
