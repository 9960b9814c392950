//! Eq. (2): zero-order-hold discretisation, `Σ_δ` (Van Loan) and `μ_δ`.
//!
//! $$ x(k+1) = A x(k) + B u(k) + \delta(k), \qquad y(k) = C x(k) + \gamma(k), $$
//! $$ A = e^{A\_C T\_s}, \quad B = \int\_0^{T\_s} e^{A\_C \tau} d\tau \\, B\_C, \quad
//!    \delta(k) = \int\_0^{T\_s} e^{A\_C \tau} d\big((k+1) T\_s - \tau\big) d\tau. $$
//!
//! With `Φ = ∫₀^{T_s} e^{A_C τ} dτ`, a known perturbation mean `μ_d` held
//! constant over the sample gives `μ_δ = Φ μ_d`, and white noise of
//! intensity `Σ_d` gives (Proposition 1's proof; Franklin et al., 1998)
//!
//! $$ \Sigma\_\delta = \int\_0^{T\_s} e^{A\_C \tau} \Sigma\_d e^{A\_C^\top \tau} d\tau . $$

use nalgebra::{DMatrix, DVector};

use crate::eq01_continuous_model::{
    check_observable, check_sampling_period, ContinuousModel, ModelError, StateLayout, GRAVITY,
};
use crate::linalg::{
    check_finite_vec, check_shape, check_vec_len, cholesky_certificate, symmetrize, Num,
};

/// The sampled agent model (2): `A`, `B`, `C`, the integral `Φ` and `T_s`,
/// from [`DiscreteModel::from_continuous`] or [`DiscreteModel::paper_model_18`].
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteModel {
    A: DMatrix<f64>,
    B: DMatrix<f64>,
    C: DMatrix<f64>,
    Phi: DMatrix<f64>,
    T_s: f64,
    layout: StateLayout,
}

impl DiscreteModel {
    /// Discretises the model (1) by zero-order hold with period `T_s`, `A`
    /// and `Φ` from one exponential (Van Loan, 1978, *IEEE TAC* 23(3), Thm. 1):
    ///
    /// $$ \exp\left( \begin{bmatrix} A\_C & I\_n \\\\ 0 & 0 \end{bmatrix} T\_s \right)
    ///    = \begin{bmatrix} e^{A\_C T\_s} & \Phi \\\\ 0 & I\_n \end{bmatrix}, \qquad
    ///    \Phi = \int\_0^{T\_s} e^{A\_C \tau} d\tau, \quad B = \Phi B\_C . $$
    ///
    /// The paper assumes `(A, C)` observable; sampling can lose it, so it is
    /// checked.
    ///
    /// # Errors
    /// [`ModelError::BadSamplingPeriod`] unless `T_s` is finite and positive;
    /// [`ModelError::NotObservable`] if `(A, C)` is not observable;
    /// [`ModelError::Input`] if the exponential overflows.
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq01_continuous_model::{ContinuousModel, GRAVITY};
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// let cont = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
    /// let zoh = DiscreteModel::from_continuous(&cont, 0.2).unwrap();
    /// let printed = DiscreteModel::paper_model_18(0.2).unwrap();
    /// assert!((zoh.B() - printed.B()).amax() < 1e-14);
    /// assert!(DiscreteModel::from_continuous(&cont, -0.2).is_err());
    /// ```
    pub fn from_continuous(model: &ContinuousModel, T_s: f64) -> Result<Self, ModelError> {
        check_sampling_period(T_s)?;
        let n = model.n();
        let mut M = DMatrix::zeros(2 * n, 2 * n);
        M.view_mut((0, 0), (n, n)).copy_from(&(model.A_C() * T_s));
        M.view_mut((0, n), (n, n)).fill_diagonal(T_s);
        let E = M.exp();
        let A = E.view((0, 0), (n, n)).into_owned();
        let Phi = E.view((0, n), (n, n)).into_owned();
        crate::linalg::check_finite("A", &A)?;
        crate::linalg::check_finite("Phi", &Phi)?;
        let B = &Phi * model.B_C();
        check_observable(&format!("(A, C) at T_s = {}", Num(T_s)), &A, model.C())?;
        Ok(Self {
            A,
            B,
            C: model.C().clone(),
            Phi,
            T_s,
            layout: model.layout(),
        })
    }

    /// Builds the printed closed form (18) of §4.1 with `g` = [`GRAVITY`],
    ///
    /// $$ A = I\_2 \otimes \begin{bmatrix} 1 & T\_s \\\\ 0 & 1 \end{bmatrix}, \quad
    ///    B = \tfrac12 g T\_s \begin{bmatrix} 0 & 1 \\\\ -1 & 0 \end{bmatrix}
    ///        \otimes \begin{bmatrix} T\_s \\\\ 2 \end{bmatrix}, \quad
    ///    C = I\_2 \otimes [1 \\; 0], \quad
    ///    \Phi = I\_2 \otimes \begin{bmatrix} T\_s & T\_s^2/2 \\\\ 0 & T\_s \end{bmatrix}. $$
    ///
    /// entry by entry, `Φ` the per-axis `∫₀^{T_s} [[1, τ], [0, 1]] dτ`; equal
    /// to [`DiscreteModel::from_continuous`] of
    /// [`ContinuousModel::quadrotor_position`].
    ///
    /// # Errors
    /// [`ModelError::BadSamplingPeriod`] unless `T_s` is finite and positive.
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// let m = DiscreteModel::paper_model_18(0.2).unwrap();
    /// // v_y(k+1) = v_y(k) − g T_s φ(k)
    /// assert!((m.B()[(3, 0)] + 9.81 * 0.2).abs() < 1e-15);
    /// assert!((m.A()[(0, 1)] - 0.2).abs() < 1e-15);
    /// ```
    pub fn paper_model_18(T_s: f64) -> Result<Self, ModelError> {
        check_sampling_period(T_s)?;
        let g = GRAVITY;
        let t2 = T_s * T_s;
        #[rustfmt::skip]
        let A = DMatrix::from_row_slice(4, 4, &[
            1.0, T_s, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, T_s,
            0.0, 0.0, 0.0, 1.0,
        ]);
        // ½ g T_s [[0, 1], [−1, 0]] ⊗ [T_s; 2]
        #[rustfmt::skip]
        let B = DMatrix::from_row_slice(4, 2, &[
            0.0,              0.5 * g * t2,
            0.0,              g * T_s,
            -0.5 * g * t2,    0.0,
            -g * T_s,         0.0,
        ]);
        #[rustfmt::skip]
        let C = DMatrix::from_row_slice(2, 4, &[
            1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
        ]);
        #[rustfmt::skip]
        let Phi = DMatrix::from_row_slice(4, 4, &[
            T_s, 0.5 * t2, 0.0, 0.0,
            0.0, T_s,      0.0, 0.0,
            0.0, 0.0,      T_s, 0.5 * t2,
            0.0, 0.0,      0.0, T_s,
        ]);
        Ok(Self {
            A,
            B,
            C,
            Phi,
            T_s,
            layout: StateLayout::new(1, 1),
        })
    }

    /// State matrix `A = e^{A_C T_s}` (n×n).
    #[must_use]
    pub fn A(&self) -> &DMatrix<f64> {
        &self.A
    }

    /// Input matrix `B = Φ B_C` (n×m).
    #[must_use]
    pub fn B(&self) -> &DMatrix<f64> {
        &self.B
    }

    /// Output matrix `C` (p×n).
    #[must_use]
    pub fn C(&self) -> &DMatrix<f64> {
        &self.C
    }

    /// `Φ = ∫₀^{T_s} e^{A_C τ} dτ` (n×n).
    #[must_use]
    pub fn Phi(&self) -> &DMatrix<f64> {
        &self.Phi
    }

    /// The sampling period `T_s` in seconds.
    #[must_use]
    pub fn T_s(&self) -> f64 {
        self.T_s
    }

    /// The state layout `(n₁, n₂)`.
    #[must_use]
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// State dimension `n`.
    #[must_use]
    pub fn n(&self) -> usize {
        self.A.nrows()
    }

    /// Input dimension `m`.
    #[must_use]
    pub fn m(&self) -> usize {
        self.B.ncols()
    }

    /// Output dimension `p`.
    #[must_use]
    pub fn p(&self) -> usize {
        self.C.nrows()
    }

    /// Computes the sampled disturbance's mean `μ_δ = Φ μ_d` for a known `μ_d`
    /// constant over the sample (Assumption 1, `docs/errata.md#c5`).
    ///
    /// # Errors
    /// [`ModelError::Input`] if `μ_d` does not have `n` finite entries.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DVector;
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// let m = DiscreteModel::paper_model_18(0.2).unwrap();
    /// // The §4.4 gust: 2 m/s² on each velocity.
    /// let mu = m.mu_delta(&DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0])).unwrap();
    /// assert!((mu[0] - 0.5 * 0.04 * 2.0).abs() < 1e-15 && (mu[1] - 0.4).abs() < 1e-15);
    /// ```
    pub fn mu_delta(&self, mu_d: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        check_vec_len("mu_d", mu_d, self.n())?;
        check_finite_vec("mu_d", mu_d)?;
        Ok(&self.Phi * mu_d)
    }
}

/// Computes the covariance `Σ_δ` of the sampled process noise (2) (module
/// docs), exactly symmetric, from one exponential (Van Loan, 1978, *IEEE TAC*
/// 23(3), Thm. 1(d)):
///
/// $$ \exp\left( \begin{bmatrix} -A\_C & \Sigma\_d \\\\ 0 & A\_C^\top \end{bmatrix} T\_s \right)
///    = \begin{bmatrix} \cdot & F\_{12} \\\\ 0 & F\_{22} \end{bmatrix}, \qquad
///    \Sigma\_\delta = F\_{22}^\top F\_{12} . $$
///
/// # Errors
/// [`ModelError::BadSamplingPeriod`]; [`ModelError::Input`] if `Σ_d` is not
/// `n×n`, finite, symmetric and `≻ 0` (Assumption 1).
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::eq01_continuous_model::{ContinuousModel, GRAVITY};
/// use ccmpc::eq02_discretisation::sigma_delta;
/// let model = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
/// let sigma_d = DMatrix::from_diagonal(&DVector::from_vec(vec![0.001, 0.025, 0.001, 0.025]));
/// let s = sigma_delta(&model, &sigma_d, 0.2).unwrap();
/// // Velocity variance q_v T_s = 0.025 · 0.2 (closed form per axis).
/// assert!((s[(1, 1)] - 0.005).abs() < 1e-15);
/// ```
pub fn sigma_delta(
    model: &ContinuousModel,
    Sigma_d: &DMatrix<f64>,
    T_s: f64,
) -> Result<DMatrix<f64>, ModelError> {
    check_sampling_period(T_s)?;
    let n = model.n();
    check_shape("Sigma_d", Sigma_d, n, n)?;
    cholesky_certificate("Sigma_d", Sigma_d)?;
    let Sigma_d = symmetrize(Sigma_d);
    let mut M = DMatrix::zeros(2 * n, 2 * n);
    M.view_mut((0, 0), (n, n))
        .copy_from(&(model.A_C() * (-T_s)));
    M.view_mut((0, n), (n, n)).copy_from(&(&Sigma_d * T_s));
    M.view_mut((n, n), (n, n))
        .copy_from(&(model.A_C().transpose() * T_s));
    let E = M.exp();
    let F12 = E.view((0, n), (n, n));
    let F22 = E.view((n, n), (n, n));
    let S = F22.tr_mul(&F12);
    crate::linalg::check_finite("Sigma_delta", &S)?;
    Ok(symmetrize(&S))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn zoh_of_decoupled_lags_matches_hand_integration() {
        // Two decoupled first-order lags a₁ = −1, a₂ = 2 (diagonal A_C), the
        // smallest layout (n = 2). Hand integration per lag:
        // A = e^{a T}, Φ = (e^{a T} − 1)/a.
        let a = DMatrix::from_diagonal(&DVector::from_vec(vec![-1.0, 2.0]));
        let b = DMatrix::identity(2, 2);
        let c = DMatrix::identity(2, 2);
        let model = ContinuousModel::new(a, b, c, StateLayout::new(0, 0)).unwrap();
        let T = 0.3;
        let d = DiscreteModel::from_continuous(&model, T).unwrap();
        for (i, ai) in [-1.0_f64, 2.0].into_iter().enumerate() {
            assert_relative_eq!(d.A()[(i, i)], (ai * T).exp(), max_relative = 1e-14);
            assert_relative_eq!(
                d.Phi()[(i, i)],
                ((ai * T).exp() - 1.0) / ai,
                max_relative = 1e-14
            );
        }
        assert!(d.A()[(0, 1)].abs() < 1e-16 && d.Phi()[(1, 0)].abs() < 1e-16);
    }

    #[test]
    fn van_loan_of_a_scalar_lag_matches_hand_integration() {
        // ∫₀ᵀ e^{2aτ} q dτ = q (e^{2aT} − 1)/(2a) for each decoupled lag.
        let a = DMatrix::from_diagonal(&DVector::from_vec(vec![-1.0, 0.5]));
        let model = ContinuousModel::new(
            a,
            DMatrix::identity(2, 2),
            DMatrix::identity(2, 2),
            StateLayout::new(0, 0),
        )
        .unwrap();
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![0.3, 2.0]));
        let T = 0.7;
        let s = sigma_delta(&model, &q, T).unwrap();
        for (i, (ai, qi)) in [(-1.0_f64, 0.3), (0.5, 2.0)].into_iter().enumerate() {
            let expected = qi * ((2.0 * ai * T).exp() - 1.0) / (2.0 * ai);
            assert_relative_eq!(s[(i, i)], expected, max_relative = 1e-13);
        }
        assert!(s[(0, 1)].abs() < 1e-16);
    }

    // The model family's messages with computed and tiny values: `0.1 +
    // 0.05` reads `0.15`, `√2 · 10⁻¹⁹` reads `1.41421e-19`, `1e-3` reads
    // `0.001`.
    #[test]
    fn model_messages_write_computed_and_tiny_numbers_as_a_person_does() {
        let uncontrollable = ModelError::NotControllable {
            rank: 3,
            n: 4,
            sigma_min: 2f64.sqrt() * 1e-19,
            threshold: crate::prec::RANK_REL,
        };
        assert_eq!(
            uncontrollable.to_string(),
            "(A_C, B_C) is not controllable: the controllability matrix has numerical rank 3, \
             expected n = 4 (smallest singular value 1.41421e-19 ≤ 1e-10 = RANK_REL · σ_max)"
        );
        let chance = crate::eq13_chi_squared::alpha(60, 0.9 + (0.1 + 0.05)).unwrap_err();
        assert_eq!(
            chance.to_string(),
            "P = 1.05 is outside (0, 1): the chance level must be a probability strictly \
             between 0 and 1"
        );
        let mismatch = crate::plant::PlantError::SamplingTimeMismatch {
            model: 0.1 + 0.1,
            observer: 1e-3,
        };
        assert_eq!(
            mismatch.to_string(),
            "plant: the observer was designed for T_s = 0.001 s but the model is sampled at \
             T_s = 0.2 s; expected the same sampling time"
        );
        let unstable = crate::eq03_observer::ObserverError::Unstable {
            spectral_radius: 0.9 + (0.1 + 0.05),
            margin: crate::prec::STABILITY_MARGIN,
        };
        assert_eq!(
            unstable.to_string(),
            "observer is not stable: A_L = A − L C has spectral radius 1.05, expected < 1 − 1e-9"
        );
    }

    #[test]
    fn bad_sampling_periods_are_named() {
        let model = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
        for (T, shown) in [
            (0.0, "0"),
            (-0.2, "-0.2"),
            (-(0.1 + 0.05), "-0.15"),
            (-2f64.sqrt() * 1e-9, "-1.41421e-9"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            let err = DiscreteModel::from_continuous(&model, T).unwrap_err();
            assert_eq!(
                err.to_string(),
                format!("sampling period T_s = {shown} is invalid, expected a finite T_s > 0")
            );
            assert!(DiscreteModel::paper_model_18(T).is_err());
            let q = DMatrix::identity(4, 4);
            assert!(matches!(
                sigma_delta(&model, &q, T),
                Err(ModelError::BadSamplingPeriod { .. })
            ));
        }
    }

    #[test]
    fn sigma_d_must_be_positive_definite_symmetric_and_sized() {
        let model = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
        let mut q = DMatrix::from_diagonal(&DVector::from_vec(vec![0.001, 0.025, 0.0, 0.025]));
        let msg = sigma_delta(&model, &q, 0.2).unwrap_err().to_string();
        assert!(
            msg.starts_with("Sigma_d is not positive definite: smallest eigenvalue 0"),
            "{msg}"
        );
        q[(2, 2)] = -1.0;
        let msg = sigma_delta(&model, &q, 0.2).unwrap_err().to_string();
        assert!(msg.contains("smallest eigenvalue -1"), "{msg}");
        q[(2, 2)] = 1.0;
        q[(0, 1)] = 0.5;
        let msg = sigma_delta(&model, &q, 0.2).unwrap_err().to_string();
        assert!(msg.starts_with("Sigma_d is not symmetric"), "{msg}");
        let msg = sigma_delta(&model, &DMatrix::identity(3, 3), 0.2)
            .unwrap_err()
            .to_string();
        assert_eq!(msg, "Sigma_d is 3×3, expected 4×4");
    }

    #[test]
    fn mu_d_is_validated() {
        let m = DiscreteModel::paper_model_18(0.2).unwrap();
        let msg = m.mu_delta(&DVector::zeros(3)).unwrap_err().to_string();
        assert_eq!(msg, "mu_d is 3×1, expected 4×1");
        let mut v = DVector::zeros(4);
        v[3] = f64::INFINITY;
        let msg = m.mu_delta(&v).unwrap_err().to_string();
        assert_eq!(msg, "mu_d[3,0] = inf is not finite");
    }

    #[test]
    fn sampling_an_oscillator_at_half_its_period_loses_observability() {
        // ẋ = [[0, ω], [−ω, 0]] x, y = x₁: observable in continuous time, but
        // e^{A_C π/ω} = −I, so (A, C) has observability rank 1 (hand derivation).
        let w = 2.0;
        let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let model = ContinuousModel::new(a, b, c, StateLayout::new(0, 0)).unwrap();
        let T = std::f64::consts::PI / w;
        let err = DiscreteModel::from_continuous(&model, T).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(
            err,
            ModelError::NotObservable { rank: 1, n: 2, .. }
        ));
        assert!(
            msg.starts_with(
                "(A, C) at T_s = 1.5708 is not observable: the observability matrix has \
                 numerical rank 1, expected n = 2 (smallest singular value "
            ),
            "{msg}"
        );
        assert!(DiscreteModel::from_continuous(&model, 0.5 * T).is_ok());
    }
}
