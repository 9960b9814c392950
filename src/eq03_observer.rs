//! Eq. (3): the Luenberger predictor and its steady-state Kalman gain `L`.
//!
//! $$ \hat x(k+1) = A \hat x(k) + B u(k) + L \big(y(k) - \hat y(k)\big), \qquad
//!    \hat y(k) = C \hat x(k), \qquad A\_L = A - L C \text{ stable}. $$
//!
//! **Erratum** (`docs/errata.md#e2`): `L ∈ ℝ^{n×p}`, as it multiplies
//! `y − ŷ ∈ ℝ^p`, not §2.1's `ℝ^{n×m}` (equal in §4, `m = p = 2`).
//!
//! **Choice of gain** (`docs/errata.md#c3`): §4.2's "linear quadratic
//! estimator" in the *predictor* form (3) is the Kalman predictor gain
//!
//! $$ L = A P C^\top (C P C^\top + R)^{-1}, \qquad
//!    P = A P A^\top - A P C^\top (C P C^\top + R)^{-1} C P A^\top + Q, $$
//!
//! `P` the stabilising DARE solution: `L = A M`, not MATLAB's `dlqe` *filter*
//! gain `M = P Cᵀ (C P Cᵀ + R)⁻¹`.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::eq02_discretisation::DiscreteModel;
use crate::linalg::dare::{predictor_gain, solve_filter_dare, DareError, DareSolution};
use crate::linalg::{check_finite, check_finite_vec, check_shape, check_vec_len, spectral_radius};
use crate::linalg::{InputError, Num};
use crate::prec::STABILITY_MARGIN;

/// `next ← Σ_t M_t v_t` (each `M_t` with `N` rows), bit-identical to
/// nalgebra's `gemv` applied term after term.
fn affine_sum<const N: usize>(next: &mut [f64], terms: [(&DMatrix<f64>, &DVector<f64>); 3]) {
    // Added in gemv's order; −0 is the exact identity of `+` (gemv starts
    // from the first product).
    let mut sum = [-0.0_f64; N];
    for (matrix, vector) in terms {
        for (column, &v) in matrix.as_slice().chunks_exact(N).zip(vector.as_slice()) {
            let column: &[f64; N] = column.try_into().expect("a column has N entries");
            for (s, &m) in sum.iter_mut().zip(column) {
                *s += m * v;
            }
        }
    }
    next.copy_from_slice(&sum);
}

/// Weights of the linear quadratic estimator (§4.2).
#[derive(Debug, Clone, PartialEq)]
pub struct LqeWeights {
    /// Process-noise weight `Q ∈ ℝ^{n×n}`, symmetric `⪰ 0`.
    pub Q: DMatrix<f64>,
    /// Measurement-noise weight `R ∈ ℝ^{p×p}`, symmetric `≻ 0`.
    pub R: DMatrix<f64>,
}

impl LqeWeights {
    /// The prediction model's observer weights of §4.2, `Q = 100 I₄`,
    /// `R = I₂` (with (18) at `T_s = 0.2 s`).
    #[must_use]
    pub fn paper_prediction() -> Self {
        Self {
            Q: DMatrix::from_diagonal_element(4, 4, crate::paper::PREDICTION_LQE_Q),
            R: DMatrix::from_diagonal_element(2, 2, crate::paper::PREDICTION_LQE_R),
        }
    }

    /// The fast observer weights of Fig. 1, §4.2, `Q = 10 I₄`, `R = I₂`
    /// (with (18) at `T_s = 1 ms`).
    #[must_use]
    pub fn paper_fast_observer() -> Self {
        Self {
            Q: DMatrix::from_diagonal_element(4, 4, crate::paper::FAST_LQE_Q),
            R: DMatrix::from_diagonal_element(2, 2, crate::paper::FAST_LQE_R),
        }
    }
}

/// Why an observer could not be built or stepped.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ObserverError {
    /// A malformed matrix or vector (shape, NaN).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The LQE gain's Riccati equation could not be solved.
    #[error("LQE Riccati equation: {0}")]
    Riccati(#[from] DareError),
    /// The observer is not stable: `ρ(A − L C) ≥` [`STABILITY_MARGIN`].
    #[error(
        "observer is not stable: A_L = A − L C has spectral radius {spectral_radius}, expected < 1 − {gap}",
        spectral_radius = Num(*spectral_radius),
        gap = Num(1.0 - *margin)
    )]
    Unstable {
        /// `ρ(A_L)`.
        spectral_radius: f64,
        /// [`STABILITY_MARGIN`].
        margin: f64,
    },
}

/// A stable Luenberger predictor (3) for one model and sampling time `T_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Observer {
    L: DMatrix<f64>,
    A_L: DMatrix<f64>,
    spectral_radius: f64,
    T_s: f64,
    riccati: Option<DareSolution>,
}

impl Observer {
    /// Builds the steady-state Kalman predictor (linear quadratic estimator)
    /// of §4.2 (module docs; [`solve_filter_dare`]).
    ///
    /// # Errors
    /// [`ObserverError::Input`] if `Q` is not `n×n` or `R` not `p×p`;
    /// [`ObserverError::Riccati`] if the DARE has no accepted stabilising
    /// solution; [`ObserverError::Unstable`] (not expected once `P` is
    /// accepted).
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::eq03_observer::{LqeWeights, Observer};
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
    /// assert!(obs.spectral_radius() < 1.0);
    /// assert_eq!(obs.L().shape(), (4, 2)); // n × p
    /// assert!(obs.riccati().unwrap().relative_residual < 1e-10);
    /// ```
    pub fn steady_state_lqe(
        model: &DiscreteModel,
        weights: &LqeWeights,
    ) -> Result<Self, ObserverError> {
        let (n, p) = (model.n(), model.p());
        check_shape("Q", &weights.Q, n, n)?;
        check_shape("R", &weights.R, p, p)?;
        let sol = solve_filter_dare(model.A(), model.C(), &weights.Q, &weights.R)?;
        let L = predictor_gain(model.A(), model.C(), &weights.R, &sol.P)?;
        let mut obs = Self::from_gain(model, L)?;
        obs.riccati = Some(sol);
        Ok(obs)
    }

    /// Builds an observer (3) from a gain `L ∈ ℝ^{n×p}`, requiring
    /// `ρ(A_L) <` [`STABILITY_MARGIN`].
    ///
    /// # Errors
    /// [`ObserverError::Input`] if `L` is not `n×p` (`docs/errata.md#e2`) or not
    /// finite; [`ObserverError::Unstable`] naming `ρ(A_L)`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::eq03_observer::{Observer, ObserverError};
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// // L = 0 leaves the double integrator's eigenvalue 1: not stable.
    /// let err = Observer::from_gain(&model, DMatrix::zeros(4, 2)).unwrap_err();
    /// assert!(matches!(err, ObserverError::Unstable { .. }));
    /// ```
    pub fn from_gain(model: &DiscreteModel, L: DMatrix<f64>) -> Result<Self, ObserverError> {
        check_shape("L", &L, model.n(), model.p())?;
        check_finite("L", &L)?;
        let A_L = model.A() - &L * model.C();
        let rho = spectral_radius("A_L", &A_L)?;
        if rho.is_nan() || rho >= STABILITY_MARGIN {
            return Err(ObserverError::Unstable {
                spectral_radius: rho,
                margin: STABILITY_MARGIN,
            });
        }
        Ok(Self {
            L,
            A_L,
            spectral_radius: rho,
            T_s: model.T_s(),
            riccati: None,
        })
    }

    /// The observer gain `L ∈ ℝ^{n×p}`.
    #[must_use]
    pub fn L(&self) -> &DMatrix<f64> {
        &self.L
    }

    /// The error-dynamics matrix `A_L = A − L C`.
    #[must_use]
    pub fn A_L(&self) -> &DMatrix<f64> {
        &self.A_L
    }

    /// `ρ(A_L)`, below one.
    #[must_use]
    pub fn spectral_radius(&self) -> f64 {
        self.spectral_radius
    }

    /// The sampling time `T_s` of the model the observer was designed for
    /// (`A_L` holds for that model only).
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::eq03_observer::{LqeWeights, Observer};
    /// let fast = DiscreteModel::paper_model_18(1e-3).unwrap();
    /// let obs = Observer::steady_state_lqe(&fast, &LqeWeights::paper_fast_observer()).unwrap();
    /// assert_eq!(obs.T_s(), fast.T_s());
    /// ```
    #[must_use]
    pub fn T_s(&self) -> f64 {
        self.T_s
    }

    /// The DARE solution behind an LQE gain; `None` for [`Observer::from_gain`].
    #[must_use]
    pub fn riccati(&self) -> Option<&DareSolution> {
        self.riccati.as_ref()
    }

    /// Checks that `model` has the observer's dimensions.
    pub(crate) fn check_model(&self, model: &DiscreteModel) -> Result<(), InputError> {
        check_shape("L", &self.L, model.n(), model.p())
    }

    /// Computes one step of the predictor (3),
    ///
    /// $$ \hat x(k+1) = A \hat x(k) + B u(k) + L \big(y(k) - C \hat x(k)\big)
    ///    = A\_L \hat x(k) + B u(k) + L y(k), $$
    ///
    /// in the second form.
    ///
    /// # Errors
    /// [`ObserverError::Input`] if `model` does not have the observer's
    /// dimensions, a vector has the wrong length or a non-finite entry, or
    /// the estimate overflows.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DVector;
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::eq03_observer::{LqeWeights, Observer};
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
    /// // A hovering agent at rest at the origin, measured exactly: the estimate stays.
    /// let x = obs.predict(&model, &DVector::zeros(4), &DVector::zeros(2), &DVector::zeros(2)).unwrap();
    /// assert!(x.amax() < 1e-15);
    /// ```
    pub fn predict(
        &self,
        model: &DiscreteModel,
        x_hat: &DVector<f64>,
        u: &DVector<f64>,
        y: &DVector<f64>,
    ) -> Result<DVector<f64>, ObserverError> {
        self.check_model(model)?;
        let mut next = DVector::zeros(model.n());
        self.predict_into(model, x_hat, u, y, None, &mut next)?;
        Ok(next)
    }

    /// [`Observer::predict`] (or [`Observer::predict_feedforward`] with
    /// `mu_delta`) into `next` (`n` entries), without allocating; same bits.
    pub(crate) fn predict_into(
        &self,
        model: &DiscreteModel,
        x_hat: &DVector<f64>,
        u: &DVector<f64>,
        y: &DVector<f64>,
        mu_delta: Option<&DVector<f64>>,
        next: &mut DVector<f64>,
    ) -> Result<(), ObserverError> {
        self.check_model(model)?;
        check_vec_len("x_hat", x_hat, model.n())?;
        check_vec_len("u", u, model.m())?;
        check_vec_len("y", y, model.p())?;
        if let Some(mu) = mu_delta {
            check_vec_len("mu_delta", mu, model.n())?;
        }
        check_vec_len("next", next, model.n())?;
        let terms = [(&self.A_L, x_hat), (model.B(), u), (&self.L, y)];
        // The simulation's state sizes (4; 6 with disturbance states) on
        // fixed-size arrays (docs/performance.md).
        match model.n() {
            4 => affine_sum::<4>(next.as_mut_slice(), terms),
            6 => affine_sum::<6>(next.as_mut_slice(), terms),
            _ => {
                next.gemv(1.0, &self.A_L, x_hat, 0.0);
                next.gemv(1.0, model.B(), u, 1.0);
                next.gemv(1.0, &self.L, y, 1.0);
            }
        }
        if let Some(mu) = mu_delta {
            *next += mu;
        }
        // Every input entry enters the sum (0 · NaN = NaN), so a finite
        // result has finite inputs: check them only to name the culprit.
        if next.as_slice().iter().all(|v| v.is_finite()) {
            return Ok(());
        }
        check_finite_vec("x_hat", x_hat)?;
        check_finite_vec("u", u)?;
        check_finite_vec("y", y)?;
        if let Some(mu) = mu_delta {
            check_finite_vec("mu_delta", mu)?;
        }
        check_finite_vec("the next estimate", next)?;
        Ok(())
    }

    /// Computes one predictor step with the known mean `μ_δ = Φ μ_d` added,
    /// `x̂(k+1) = A_L x̂ + B u + L y + μ_δ` (`δ − μ_δ` then has mean 0).
    ///
    /// Extension beyond the paper (`crate::ext_offset_free`, policy
    /// `feedforward`).
    ///
    /// # Errors
    /// As [`Observer::predict`], and [`ObserverError::Input`] if `mu_delta`
    /// has not `n` finite entries.
    pub fn predict_feedforward(
        &self,
        model: &DiscreteModel,
        x_hat: &DVector<f64>,
        u: &DVector<f64>,
        y: &DVector<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<DVector<f64>, ObserverError> {
        let mut next = DVector::zeros(model.n());
        self.predict_into(model, x_hat, u, y, Some(mu_delta), &mut next)?;
        Ok(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_non_finite_input_or_result_is_named() {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let (x, u, y) = (DVector::zeros(4), DVector::zeros(2), DVector::zeros(2));
        let mut bad = y.clone();
        bad[1] = f64::INFINITY;
        let e = obs.predict(&model, &x, &u, &bad).unwrap_err();
        assert_eq!(e.to_string(), "y[1,0] = inf is not finite");
        let mut bad = u.clone();
        bad[0] = f64::NAN;
        let e = obs.predict(&model, &x, &bad, &y).unwrap_err();
        assert_eq!(e.to_string(), "u[0,0] = NaN is not finite");
        // Finite inputs whose sum overflows: the result is named.
        let e = obs
            .predict(
                &model,
                &DVector::from_element(4, f64::MAX),
                &u,
                &DVector::from_element(2, f64::MAX),
            )
            .unwrap_err();
        assert!(e.to_string().starts_with("the next estimate["), "{e}");
    }

    #[test]
    fn the_spectral_radius_is_that_of_a_l() {
        // Independently: the largest modulus of A_L's complex eigenvalues.
        for (T_s, w) in [
            (0.2, LqeWeights::paper_prediction()),
            (0.001, LqeWeights::paper_fast_observer()),
        ] {
            let model = DiscreteModel::paper_model_18(T_s).unwrap();
            let obs = Observer::steady_state_lqe(&model, &w).unwrap();
            let rho = obs
                .A_L()
                .complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            assert_relative_eq!(obs.spectral_radius(), rho, max_relative = 1e-12);
            assert!(rho > 0.5 && rho < 1.0, "T_s = {T_s}: {rho}");
        }
    }

    #[test]
    fn paper_observers_are_stable_with_small_residual() {
        // §4.2: (18) at 0.2 s with Q = 100 I, R = I, and at 1 ms with Q = 10 I, R = I.
        for (T, w) in [
            (0.2, LqeWeights::paper_prediction()),
            (1e-3, LqeWeights::paper_fast_observer()),
        ] {
            let model = DiscreteModel::paper_model_18(T).unwrap();
            let obs = Observer::steady_state_lqe(&model, &w).unwrap();
            let sol = obs.riccati().unwrap();
            assert!(sol.relative_residual < 1e-10, "{}", sol.relative_residual);
            assert!(obs.spectral_radius() < 1.0);
        }
    }

    #[test]
    fn gain_is_a_times_the_filter_gain() {
        // L = A M with M = P Cᵀ (C P Cᵀ + R)⁻¹ (docs/errata.md#c3), M formed here by
        // an explicit inverse, independent of the Cholesky solve in `predictor_gain`.
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let w = LqeWeights::paper_prediction();
        let obs = Observer::steady_state_lqe(&model, &w).unwrap();
        let P = &obs.riccati().unwrap().P;
        let C = model.C();
        let S_inv = (C * P * C.transpose() + &w.R).try_inverse().unwrap();
        let M = P * C.transpose() * S_inv;
        assert_relative_eq!(obs.L(), &(model.A() * M), max_relative = 1e-12);
    }

    #[test]
    fn unstable_gain_names_the_spectral_radius() {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let mut L = DMatrix::zeros(4, 2);
        L[(0, 0)] = 3.0;
        L[(2, 1)] = 0.5;
        // Hand derivation: A_L is block diagonal; the x-axis block
        // [[1 − 3, T], [0, 1]] is triangular with eigenvalues −2 and 1, the y-axis
        // block [[0.5, T], [0, 1]] has 0.5 and 1, so ρ(A_L) = 2.
        let err = Observer::from_gain(&model, L).unwrap_err();
        let msg = err.to_string();
        match err {
            ObserverError::Unstable {
                spectral_radius, ..
            } => {
                assert_relative_eq!(spectral_radius, 2.0, max_relative = 1e-12);
            }
            other => panic!("unexpected {other}"),
        }
        assert!(
            msg.starts_with("observer is not stable: A_L = A − L C has spectral radius 2"),
            "{msg}"
        );
    }

    #[test]
    fn gain_must_be_n_by_p() {
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let err = Observer::from_gain(&model, DMatrix::zeros(2, 4)).unwrap_err();
        assert_eq!(err.to_string(), "L is 2×4, expected 4×2");
        let mut L = DMatrix::zeros(4, 2);
        L[(1, 1)] = f64::NAN;
        let err = Observer::from_gain(&model, L).unwrap_err();
        assert_eq!(err.to_string(), "L[1,1] = NaN is not finite");
    }

    // `next ← A_L x̂ + B u + L y` as nalgebra's three `gemv`s compute it.
    fn by_gemv(t: &[(DMatrix<f64>, DVector<f64>); 3]) -> DVector<f64> {
        let mut next = DVector::zeros(t[0].0.nrows());
        next.gemv(1.0, &t[0].0, &t[0].1, 0.0);
        next.gemv(1.0, &t[1].0, &t[1].1, 1.0);
        next.gemv(1.0, &t[2].0, &t[2].1, 1.0);
        next
    }

    #[test]
    fn the_fixed_size_sum_is_gemvs_to_the_bit() {
        // The fixed-size paths (n = 4, 6) against gemv on seeded data of
        // mixed magnitudes (the order of additions shows in the last bits),
        // and the generic path (n = 5); then signed zeros: all −0 give −0,
        // all +0 give +0.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut draw = |r: usize, c: usize| {
            DMatrix::from_fn(r, c, |_, _| {
                rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-8..8))
            })
        };
        let mut differs_from_a_plain_sum = false;
        for n in [4, 5, 6] {
            for _ in 0..200 {
                let terms = [
                    (
                        draw(n, n),
                        DVector::from_column_slice(draw(n, 1).as_slice()),
                    ),
                    (
                        draw(n, 3),
                        DVector::from_column_slice(draw(3, 1).as_slice()),
                    ),
                    (
                        draw(n, 2),
                        DVector::from_column_slice(draw(2, 1).as_slice()),
                    ),
                ];
                let mut next = DVector::from_element(n, f64::NAN);
                match n {
                    4 => {
                        affine_sum::<4>(next.as_mut_slice(), terms.each_ref().map(|(m, v)| (m, v)))
                    }
                    6 => {
                        affine_sum::<6>(next.as_mut_slice(), terms.each_ref().map(|(m, v)| (m, v)))
                    }
                    _ => next = by_gemv(&terms),
                }
                let expected = by_gemv(&terms);
                for i in 0..n {
                    assert_eq!(next[i].to_bits(), expected[i].to_bits(), "n = {n}, row {i}");
                }
                let plain = &terms[0].0 * &terms[0].1
                    + (&terms[1].0 * &terms[1].1 + &terms[2].0 * &terms[2].1);
                differs_from_a_plain_sum |= plain != expected;
            }
        }
        assert!(differs_from_a_plain_sum, "the data tell the orders apart");
        for (entry, expected) in [(-0.0, -0.0_f64), (0.0, 0.0)] {
            let terms = [
                (
                    DMatrix::from_element(4, 4, entry),
                    DVector::from_element(4, 1.0),
                ),
                (
                    DMatrix::from_element(4, 2, entry),
                    DVector::from_element(2, 2.0),
                ),
                (
                    DMatrix::from_element(4, 2, entry),
                    DVector::from_element(2, 0.5),
                ),
            ];
            assert_eq!(by_gemv(&terms)[0].to_bits(), expected.to_bits());
            let mut next = [f64::NAN; 4];
            affine_sum::<4>(&mut next, terms.each_ref().map(|(m, v)| (m, v)));
            assert!(
                next.iter().all(|v| v.to_bits() == expected.to_bits()),
                "{next:?}"
            );
        }
    }

    #[test]
    fn predict_matches_the_innovation_form() {
        // (3) as printed, A x̂ + B u + L (y − C x̂), against the A_L form used in `predict`.
        let model = DiscreteModel::paper_model_18(0.2).unwrap();
        let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
        let x = DVector::from_row_slice(&[1.0, -0.5, 2.0, 0.3]);
        let u = DVector::from_row_slice(&[0.1, -0.2]);
        let y = DVector::from_row_slice(&[0.9, 2.2]);
        let expected = model.A() * &x + model.B() * &u + obs.L() * (&y - model.C() * &x);
        let got = obs.predict(&model, &x, &u, &y).unwrap();
        assert_relative_eq!(got, expected, epsilon = 1e-13);
        let err = obs.predict(&model, &x, &y, &DVector::zeros(3)).unwrap_err();
        assert_eq!(err.to_string(), "y is 3×1, expected 2×1");
    }
}
