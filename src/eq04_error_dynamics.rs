//! Eq. (4): the estimation-error dynamics.
//!
//! $$ \varepsilon(k+1) = A\_L \varepsilon(k) + \delta(k) - L \gamma(k), \qquad
//!    \varepsilon(k) = x(k) - \hat x(k), \quad A\_L = A - L C, $$
//!
//! obtained by subtracting the observer (3) from the sampled model (2).

use nalgebra::DVector;

use crate::eq03_observer::{Observer, ObserverError};
use crate::linalg::{check_finite_vec, check_vec_len};

/// Computes one step of the estimation-error dynamics (4).
///
/// # Errors
/// [`ObserverError::Input`] if `ε` or `δ` does not have `n` entries, `γ`
/// not `p`, or an entry is not finite.
///
/// # Example
/// ```
/// use nalgebra::DVector;
/// use ccmpc::eq02_discretisation::DiscreteModel;
/// use ccmpc::eq03_observer::{LqeWeights, Observer};
/// use ccmpc::eq04_error_dynamics::error_step;
/// let model = DiscreteModel::paper_model_18(0.2).unwrap();
/// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
/// // Without noise the error decays: ‖ε(k+1)‖ ≤ ‖A_L‖ ‖ε(k)‖.
/// let eps = DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]);
/// let next = error_step(&obs, &eps, &DVector::zeros(4), &DVector::zeros(2)).unwrap();
/// assert!((next - obs.A_L().column(0)).amax() < 1e-15);
/// ```
pub fn error_step(
    observer: &Observer,
    eps: &DVector<f64>,
    delta: &DVector<f64>,
    gamma: &DVector<f64>,
) -> Result<DVector<f64>, ObserverError> {
    let (n, p) = observer.L().shape();
    check_vec_len("eps", eps, n)?;
    check_vec_len("delta", delta, n)?;
    check_vec_len("gamma", gamma, p)?;
    check_finite_vec("eps", eps)?;
    check_finite_vec("delta", delta)?;
    check_finite_vec("gamma", gamma)?;
    let mut next = delta.clone();
    next.gemv(1.0, observer.A_L(), eps, 1.0);
    next.gemv(-1.0, observer.L(), gamma, 1.0);
    Ok(next)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eq02_discretisation::DiscreteModel;
    use crate::eq03_observer::LqeWeights;
    use approx::assert_relative_eq;

    #[test]
    fn measurement_noise_enters_with_minus_l() {
        // ε(0) = 0, δ = 0: ε(1) = −L γ (sign of (4)).
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let gamma = DVector::from_row_slice(&[0.3, -0.7]);
        let next = error_step(&obs, &DVector::zeros(4), &DVector::zeros(4), &gamma).unwrap();
        assert_relative_eq!(next, -(obs.L() * &gamma), epsilon = 1e-15);
        let delta = DVector::from_row_slice(&[1.0, 2.0, 3.0, 4.0]);
        let next = error_step(&obs, &DVector::zeros(4), &delta, &DVector::zeros(2)).unwrap();
        assert_relative_eq!(next, delta, epsilon = 1e-15);
    }

    #[test]
    fn wrong_lengths_are_named() {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let err = error_step(
            &obs,
            &DVector::zeros(4),
            &DVector::zeros(4),
            &DVector::zeros(4),
        )
        .unwrap_err();
        assert_eq!(err.to_string(), "gamma is 4×1, expected 2×1");
    }
}
