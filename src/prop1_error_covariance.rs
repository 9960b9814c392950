//! Proposition 1: `Σ_δ ≻ 0` and the recursions for `Σ_ε(k) ≻ 0` and `μ_ε(k)`.
//!
//! $$ \Sigma\_\varepsilon(k) = A\_L \Sigma\_\varepsilon(k-1) A\_L^\top + \Sigma\_\delta +
//!    L \Sigma\_\gamma L^\top \succ 0, \qquad
//!    \mu\_\varepsilon(k) = A\_L \mu\_\varepsilon(k-1) + \mu\_\delta . $$
//!
//! The covariance recursion is Proposition 1's proof. The mean recursion of
//! the error (4) is the crate's convention (`docs/errata.md#c5`): the
//! observer (3) does not model the known perturbation `p(t) = μ_d(t)`, and
//! `E[γ] = 0`. The paper gives no `Σ_ε(0)`
//! ([`ErrorMoments::with_default_initial`]). Each step is certified
//! ([`cholesky_certificate`]), not trusted to the proposition.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::eq03_observer::Observer;
use crate::linalg::stein::{solve_stein, SteinError};
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_symmetric, check_vec_len,
    cholesky_certificate, same_bits, symmetrize, InputError, PdCertificate,
};

/// Why a step of Proposition 1's recursions was refused.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Prop1Error {
    /// A malformed input, or a covariance (named) that is not `≻ 0`.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The steady-state Stein equation could not be solved.
    #[error("steady-state error covariance: {0}")]
    Stein(#[from] SteinError),
}

/// Mean and covariance of the estimation error `ε(k)` (Proposition 1).
///
/// Invariant, checked by every constructor: `Σ_ε` is square, finite,
/// symmetric and certified positive definite, and `μ_ε` is finite with one
/// entry per row of `Σ_ε`.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorMoments {
    Sigma_eps: DMatrix<f64>,
    mu_eps: DVector<f64>,
}

impl ErrorMoments {
    /// Creates the initial moments `Σ_ε(0) ≻ 0`, `μ_ε(0)`.
    ///
    /// # Errors
    /// [`Prop1Error::Input`] if `Σ_ε(0)` is not square, finite, symmetric and
    /// certified `≻ 0`, or `μ_ε(0)` is not finite of matching length.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use ccmpc::prop1_error_covariance::ErrorMoments;
    /// assert!(ErrorMoments::new(DMatrix::identity(4, 4), DVector::zeros(4)).is_ok());
    /// let err = ErrorMoments::new(DMatrix::zeros(4, 4), DVector::zeros(4)).unwrap_err();
    /// assert!(err.to_string().starts_with("Sigma_eps(0) is not positive definite"));
    /// ```
    pub fn new(Sigma_eps0: DMatrix<f64>, mu_eps0: DVector<f64>) -> Result<Self, Prop1Error> {
        let n = Sigma_eps0.nrows();
        check_shape("Sigma_eps(0)", &Sigma_eps0, n, n)?;
        check_vec_len("mu_eps(0)", &mu_eps0, n)?;
        check_finite_vec("mu_eps(0)", &mu_eps0)?;
        cholesky_certificate("Sigma_eps(0)", &Sigma_eps0)?;
        Ok(Self {
            Sigma_eps: symmetrize(&Sigma_eps0),
            mu_eps: mu_eps0,
        })
    }

    /// Creates the crate's default `Σ_ε(0) = Σ_δ`, `μ_ε(0) = 0`
    /// (`docs/errata.md#c6`).
    ///
    /// # Errors
    /// As [`ErrorMoments::new`] (`Σ_δ` must be `≻ 0`).
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::prop1_error_covariance::ErrorMoments;
    /// let m0 = ErrorMoments::with_default_initial(&(DMatrix::identity(2, 2) * 0.1)).unwrap();
    /// assert!(m0.mu_eps().amax() < 1e-300);
    /// ```
    pub fn with_default_initial(Sigma_delta: &DMatrix<f64>) -> Result<Self, Prop1Error> {
        Self::new(Sigma_delta.clone(), DVector::zeros(Sigma_delta.nrows()))
    }

    /// `Σ_ε(k) ≻ 0`.
    #[must_use]
    pub fn Sigma_eps(&self) -> &DMatrix<f64> {
        &self.Sigma_eps
    }

    /// `μ_ε(k)`.
    #[must_use]
    pub fn mu_eps(&self) -> &DVector<f64> {
        &self.mu_eps
    }

    /// Returns the moments with `μ_ε` replaced ([`crate::MuEpsPolicy`]).
    ///
    /// # Errors
    /// [`Prop1Error::Input`] if `mu_eps` does not have one finite entry per
    /// row of `Σ_ε`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use ccmpc::prop1_error_covariance::ErrorMoments;
    /// let m = ErrorMoments::new(DMatrix::identity(2, 2), DVector::zeros(2)).unwrap();
    /// let biased = m.with_mu_eps(DVector::from_vec(vec![0.5, 0.0])).unwrap();
    /// assert_eq!(biased.Sigma_eps(), m.Sigma_eps());
    /// assert!(m.with_mu_eps(DVector::zeros(3)).is_err());
    /// ```
    pub fn with_mu_eps(&self, mu_eps: DVector<f64>) -> Result<Self, Prop1Error> {
        check_vec_len("mu_eps", &mu_eps, self.Sigma_eps.nrows())?;
        check_finite_vec("mu_eps", &mu_eps)?;
        Ok(Self {
            Sigma_eps: self.Sigma_eps.clone(),
            mu_eps,
        })
    }

    /// Computes one step of both recursions of Proposition 1 (module docs),
    /// with `Σ_ε(k)` certified `≻ 0`.
    ///
    /// # Errors
    /// [`Prop1Error::Input`] if an input is malformed, asymmetric or not of
    /// the observer's size, `Σ_ε(k)` fails the certificate, or the recursion
    /// overflows ([`InputError::NonFinite`] naming `Sigma_eps(k)` or `mu_eps(k)`).
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use ccmpc::eq01_continuous_model::{ContinuousModel, GRAVITY};
    /// use ccmpc::eq02_discretisation::{sigma_delta, DiscreteModel};
    /// use ccmpc::eq03_observer::{LqeWeights, Observer};
    /// use ccmpc::prop1_error_covariance::ErrorMoments;
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
    /// let cont = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
    /// let s_d = DMatrix::from_diagonal(&DVector::from_vec(vec![0.001, 0.025, 0.001, 0.025]));
    /// let s_delta = sigma_delta(&cont, &s_d, 0.2).unwrap();
    /// let s_gamma = DMatrix::identity(2, 2) * 0.0011;
    /// let mu_delta = DVector::zeros(4);
    /// let m1 = ErrorMoments::with_default_initial(&s_delta).unwrap()
    ///     .step(&obs, &s_delta, &s_gamma, &mu_delta).unwrap();
    /// // Σ_ε(1) ⪰ Σ_δ: the new covariance is at least the fresh disturbance.
    /// assert!((m1.Sigma_eps() - &s_delta).symmetric_eigenvalues().min() > 0.0);
    /// ```
    pub fn step(
        &self,
        observer: &Observer,
        Sigma_delta: &DMatrix<f64>,
        Sigma_gamma: &DMatrix<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<ErrorMoments, Prop1Error> {
        let (n, p) = observer.L().shape();
        check_shape("Sigma_eps", &self.Sigma_eps, n, n)?;
        check_vec_len("mu_eps", &self.mu_eps, n)?;
        check_shape("Sigma_delta", Sigma_delta, n, n)?;
        check_shape("Sigma_gamma", Sigma_gamma, p, p)?;
        check_vec_len("mu_delta", mu_delta, n)?;
        check_finite("Sigma_delta", Sigma_delta)?;
        check_finite("Sigma_gamma", Sigma_gamma)?;
        check_finite_vec("mu_delta", mu_delta)?;
        check_symmetric("Sigma_delta", Sigma_delta)?;
        check_symmetric("Sigma_gamma", Sigma_gamma)?;
        let mut Sigma_eps = Sigma_delta.clone();
        Sigma_eps.quadform_tr(1.0, observer.A_L(), &self.Sigma_eps, 1.0);
        Sigma_eps.quadform_tr(1.0, observer.L(), Sigma_gamma, 1.0);
        let Sigma_eps = symmetrize(&Sigma_eps);
        // Finite inputs can overflow (entries near f64::MAX): the result is
        // refused by name rather than returned with inf or NaN entries.
        check_finite("Sigma_eps(k)", &Sigma_eps)?;
        // At the recursion's floating-point fixed point Σ_ε(k) is Σ_ε(k−1)
        // to the bit, which the invariant has certified already; the
        // certificate is a function of the matrix alone, so it is not
        // computed twice.
        if !same_bits(&Sigma_eps, &self.Sigma_eps) {
            cholesky_certificate("Sigma_eps(k)", &Sigma_eps)?;
        }
        let mut mu_eps = mu_delta.clone();
        mu_eps.gemv(1.0, observer.A_L(), &self.mu_eps, 1.0);
        check_finite_vec("mu_eps(k)", &mu_eps)?;
        Ok(ErrorMoments { Sigma_eps, mu_eps })
    }
}

/// Certifies the first claim of Proposition 1, `Σ_δ ≻ 0`.
///
/// # Errors
/// [`Prop1Error::Input`] unless `Σ_δ` is finite, symmetric and certified
/// by [`cholesky_certificate`].
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::prop1_error_covariance::certify_sigma_delta;
/// let cert = certify_sigma_delta(&DMatrix::identity(3, 3)).unwrap();
/// assert!((cert.min_eigenvalue - 1.0).abs() < 1e-15);
/// ```
pub fn certify_sigma_delta(Sigma_delta: &DMatrix<f64>) -> Result<PdCertificate, Prop1Error> {
    Ok(cholesky_certificate("Sigma_delta", Sigma_delta)?)
}

/// Solves for the limit of the covariance recursion, the Stein equation
///
/// $$ \Sigma\_\varepsilon^\infty = A\_L \Sigma\_\varepsilon^\infty A\_L^\top + \Sigma\_\delta +
///    L \Sigma\_\gamma L^\top , $$
///
/// unique as `ρ(A_L) < 1` ([`solve_stein`]).
///
/// # Errors
/// [`Prop1Error::Input`] for malformed `Σ_δ` or `Σ_γ`; [`Prop1Error::Stein`]
/// if the solver fails.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq02_discretisation::DiscreteModel;
/// use ccmpc::eq03_observer::{LqeWeights, Observer};
/// use ccmpc::prop1_error_covariance::steady_state_error_covariance;
/// let model = DiscreteModel::paper_model_18(0.2).unwrap();
/// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
/// let s = steady_state_error_covariance(&obs, &DMatrix::identity(4, 4), &DMatrix::identity(2, 2)).unwrap();
/// assert!(s.symmetric_eigenvalues().min() >= 1.0 - 1e-12); // ⪰ Σ_δ = I
/// ```
pub fn steady_state_error_covariance(
    observer: &Observer,
    Sigma_delta: &DMatrix<f64>,
    Sigma_gamma: &DMatrix<f64>,
) -> Result<DMatrix<f64>, Prop1Error> {
    let (n, p) = observer.L().shape();
    check_shape("Sigma_delta", Sigma_delta, n, n)?;
    check_shape("Sigma_gamma", Sigma_gamma, p, p)?;
    check_finite("Sigma_delta", Sigma_delta)?;
    check_finite("Sigma_gamma", Sigma_gamma)?;
    check_symmetric("Sigma_delta", Sigma_delta)?;
    check_symmetric("Sigma_gamma", Sigma_gamma)?;
    let mut Q = symmetrize(Sigma_delta);
    Q.quadform_tr(1.0, observer.L(), Sigma_gamma, 1.0);
    Ok(solve_stein(observer.A_L(), &symmetrize(&Q))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eq02_discretisation::DiscreteModel;
    use crate::eq03_observer::LqeWeights;
    use approx::assert_relative_eq;

    fn paper_observer() -> Observer {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap()
    }

    #[test]
    fn one_step_matches_the_formula_written_out() {
        // Independent evaluation with plain products (no quadform).
        let obs = paper_observer();
        let s0 = DMatrix::from_fn(4, 4, |i, j| if i == j { 2.0 } else { 0.1 });
        let mu0 = DVector::from_row_slice(&[1.0, -1.0, 0.5, 0.0]);
        let sd = DMatrix::identity(4, 4) * 0.3;
        let sg = DMatrix::identity(2, 2) * 0.5;
        let md = DVector::from_row_slice(&[0.0, 0.4, 0.0, 0.4]);
        let m1 = ErrorMoments::new(s0.clone(), mu0.clone())
            .unwrap()
            .step(&obs, &sd, &sg, &md)
            .unwrap();
        let A_L = obs.A_L();
        let L = obs.L();
        let expected = A_L * &s0 * A_L.transpose() + &sd + L * &sg * L.transpose();
        assert_relative_eq!(m1.Sigma_eps, expected, epsilon = 1e-13);
        assert_relative_eq!(m1.mu_eps, A_L * &mu0 + &md, epsilon = 1e-14);
    }

    #[test]
    fn indefinite_result_is_refused_with_its_name() {
        // Σ_δ = −I (a malformed "covariance") drives Σ_ε(1) indefinite: the
        // certificate must catch it rather than trust the proposition.
        let obs = paper_observer();
        let m0 = ErrorMoments::new(DMatrix::identity(4, 4) * 1e-6, DVector::zeros(4)).unwrap();
        let err = m0
            .step(
                &obs,
                &(-DMatrix::identity(4, 4)),
                &DMatrix::identity(2, 2),
                &DVector::zeros(4),
            )
            .unwrap_err();
        assert!(
            err.to_string()
                .starts_with("Sigma_eps(k) is not positive definite"),
            "{err}"
        );
    }

    #[test]
    fn sigma_delta_certificate_names_the_matrix() {
        let mut s = DMatrix::identity(2, 2);
        s[(1, 1)] = -2.0;
        let err = certify_sigma_delta(&s).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("Sigma_delta is not positive definite: smallest eigenvalue -2"),
            "{err}"
        );
    }

    #[test]
    fn shapes_are_checked() {
        let obs = paper_observer();
        let m0 = ErrorMoments::new(DMatrix::identity(4, 4), DVector::zeros(4)).unwrap();
        let err = m0
            .step(
                &obs,
                &DMatrix::identity(4, 4),
                &DMatrix::identity(4, 4),
                &DVector::zeros(4),
            )
            .unwrap_err();
        assert_eq!(err.to_string(), "Sigma_gamma is 4×4, expected 2×2");
        let err = ErrorMoments::new(DMatrix::identity(4, 4), DVector::zeros(3)).unwrap_err();
        assert_eq!(err.to_string(), "mu_eps(0) is 3×1, expected 4×1");
    }
}
