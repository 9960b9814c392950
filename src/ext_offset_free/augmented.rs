//! The augmented model of `estimated`: state and constant input disturbance.

use nalgebra::DMatrix;

use super::OffsetFreeError;
use crate::controller::CcmpcSettings;
use crate::eq01_continuous_model::{
    check_observable, numerical_rank, ContinuousModel, StateLayout,
};
use crate::eq02_discretisation::{sigma_delta, DiscreteModel};
use crate::eq03_observer::{LqeWeights, Observer};
use crate::linalg::{check_finite, check_shape};
use crate::plant::Plant;
use crate::setup::{PositionSetup, SetupError};

/// Builds the standard offset-free disturbance model of (1) `cont`
/// (Pannocchia & Rawlings, *AIChE J.* 49, 2003; Maeder, Borrelli & Morari,
/// *Automatica* 45, 2009):
///
/// $$ \begin{bmatrix} \dot x \\\\ \dot d \end{bmatrix} =
///    \begin{bmatrix} A\_C & B\_{d,C} \\\\ 0 & 0 \end{bmatrix}
///    \begin{bmatrix} x \\\\ d \end{bmatrix} +
///    \begin{bmatrix} B\_C \\\\ 0 \end{bmatrix} u + w, \qquad
///    y = \begin{bmatrix} C & C\_d \end{bmatrix} \begin{bmatrix} x \\\\ d \end{bmatrix}, $$
///
/// `d ∈ ℝ^{n_d}`, `B_{d,C} d` being the mean `μ_d` of (2); its zero-order
/// hold is `A_a = [[A, B_d], [0, I]]`, `B_d = Φ B_{d,C}`. The state
/// `[x, x₁ᵀ, y, x₂ᵀ, dᵀ]ᵀ` has layout `(n₁, n₂ + n_d)`: the positions keep
/// their indices. Not controllable (§2.1 asks it, nothing downstream needs
/// it); it must be detectable at `T_s` ([`check_detectable`]) and
/// observable.
///
/// # Errors
/// [`OffsetFreeError::Input`] for malformed `B_{d,C}`, `C_d`;
/// [`OffsetFreeError::NotDetectable`] if the rank condition fails at `T_s`;
/// [`OffsetFreeError::Setup`] if the augmented pair is not observable.
pub fn augmented_model(
    cont: &ContinuousModel,
    B_dC: &DMatrix<f64>,
    C_d: &DMatrix<f64>,
    T_s: f64,
) -> Result<ContinuousModel, OffsetFreeError> {
    let (n, m, p) = (cont.n(), cont.m(), cont.p());
    let n_d = B_dC.ncols();
    check_shape("B_dC", B_dC, n, n_d)?;
    check_shape("C_d", C_d, p, n_d)?;
    check_finite("B_dC", B_dC)?;
    check_finite("C_d", C_d)?;
    let sampled = DiscreteModel::from_continuous(cont, T_s).map_err(SetupError::from)?;
    check_detectable(&sampled, B_dC, C_d)?;
    let na = n + n_d;
    let mut A = DMatrix::zeros(na, na);
    A.view_mut((0, 0), (n, n)).copy_from(cont.A_C());
    A.view_mut((0, n), (n, n_d)).copy_from(B_dC);
    let mut B = DMatrix::zeros(na, m);
    B.view_mut((0, 0), (n, m)).copy_from(cont.B_C());
    let mut C = DMatrix::zeros(p, na);
    C.view_mut((0, 0), (p, n)).copy_from(cont.C());
    C.view_mut((0, n), (p, n_d)).copy_from(C_d);
    check_observable("(A_aC, C_a)", &A, &C).map_err(SetupError::from)?;
    let layout = cont.layout();
    let layout = StateLayout::new(layout.n1, layout.n2 + n_d);
    Ok(ContinuousModel::uncontrollable(A, B, C, layout))
}

/// Checks the disturbance model's detectability on the sampled model,
/// `B_d = Φ B_{d,C}`:
///
/// $$ \operatorname{rank} \begin{bmatrix} I - A & -B\_d \\\\ C & C\_d \end{bmatrix} = n + n\_d , $$
///
/// which needs `n_d ≤ p` (Pannocchia & Rawlings 2003, Prop. 1; the whole
/// condition with `(A, C)` observable, as (1) requires).
///
/// # Errors
/// [`OffsetFreeError::NotDetectable`] naming the rank found;
/// [`OffsetFreeError::Input`] for malformed matrices.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq02_discretisation::DiscreteModel;
/// use ccmpc::ext_offset_free::{check_detectable, planar_acceleration, OffsetFreeError};
/// let model = DiscreteModel::paper_model_18(0.2).unwrap();
/// let (b_dc, c_d) = planar_acceleration();
/// assert!(check_detectable(&model, &b_dc, &c_d).is_ok());
/// // A constant offset of the positions cannot be told apart from them.
/// let b_pos = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
/// let err = check_detectable(&model, &b_pos, &c_d).unwrap_err();
/// assert!(matches!(err, OffsetFreeError::NotDetectable { rank: 4, expected: 6, p: 2 }), "{err}");
/// ```
pub fn check_detectable(
    model: &DiscreteModel,
    B_dC: &DMatrix<f64>,
    C_d: &DMatrix<f64>,
) -> Result<(), OffsetFreeError> {
    let (n, p) = (model.n(), model.p());
    let n_d = B_dC.ncols();
    check_shape("B_dC", B_dC, n, n_d)?;
    check_shape("C_d", C_d, p, n_d)?;
    check_finite("B_dC", B_dC)?;
    check_finite("C_d", C_d)?;
    let B_d = model.Phi() * B_dC;
    let mut R = DMatrix::zeros(n + p, n + n_d);
    R.view_mut((0, 0), (n, n))
        .copy_from(&(DMatrix::identity(n, n) - model.A()));
    R.view_mut((0, n), (n, n_d)).copy_from(&(-B_d));
    R.view_mut((n, 0), (p, n)).copy_from(model.C());
    R.view_mut((n, n), (p, n_d)).copy_from(C_d);
    let (rank, _, _) = numerical_rank(&R);
    if rank < n + n_d {
        return Err(OffsetFreeError::NotDetectable {
            rank,
            expected: n + n_d,
            p,
        });
    }
    Ok(())
}

/// Returns `estimated`'s disturbance of the §4 model `[x, v_x, y, v_y]`: an
/// unmeasured acceleration per planar axis, `B_{d,C} = [e₂ e₄]`, `C_d = 0`
/// (where the §4.4 gust enters).
#[must_use]
pub fn planar_acceleration() -> (DMatrix<f64>, DMatrix<f64>) {
    let B_dC = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    (B_dC, DMatrix::zeros(2, 2))
}

/// Augments `setup` by `(B_{d,C}, C_d)` ([`augmented_model`]) at its `T_s`:
/// the steady-state LQE predictor with `blkdiag(Q, Q_d)`, `R` (`weights`:
/// those of `setup`'s observer) and `Σ_{d,a} = blkdiag(Σ_d, Σ_w)` sampled
/// by (2) (Van Loan), so Proposition 1 and (15)–(16) count `d − d̂` in `ε`.
/// `Σ_w ≻ 0`, the random walk of `d` (chosen in `docs/offset_free.md`),
/// makes `Σ_δ ≻ 0`: Proposition 2 holds for the augmented plant.
///
/// # Errors
/// [`OffsetFreeError`] if the model is not detectable, or the observer or
/// plant cannot be built (`Q_d` not `n_d × n_d`, `Σ_w` not positive
/// definite, …).
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::PositionSetup;
/// use ccmpc::eq03_observer::LqeWeights;
/// use ccmpc::ext_offset_free::{augmented_setup, planar_acceleration};
/// let base = PositionSetup::paper_prediction().unwrap();
/// let (b_dc, c_d) = planar_acceleration();
/// let q_d = DMatrix::identity(2, 2);
/// let sigma_w = DMatrix::identity(2, 2) * 1e-2;
/// let a = augmented_setup(&base, &LqeWeights::paper_prediction(), (&b_dc, &c_d), &q_d, &sigma_w)
///     .unwrap();
/// assert_eq!(a.plant.model().n(), 6);
/// assert_eq!(a.plant.model().layout().y_index(), 2);
/// // B_d = Φ B_{d,C}: the gust's acceleration over one 0.2 s step.
/// assert!((a.plant.model().A()[(0, 4)] - 0.02).abs() < 1e-12);
/// ```
pub fn augmented_setup(
    setup: &PositionSetup,
    weights: &LqeWeights,
    (B_dC, C_d): (&DMatrix<f64>, &DMatrix<f64>),
    Q_d: &DMatrix<f64>,
    Sigma_w: &DMatrix<f64>,
) -> Result<PositionSetup, OffsetFreeError> {
    let base = setup.plant.model();
    let (T_s, n, n_d) = (base.T_s(), base.n(), B_dC.ncols());
    check_shape("Q_d", Q_d, n_d, n_d)?;
    check_shape("Sigma_w", Sigma_w, n_d, n_d)?;
    let continuous = augmented_model(&setup.continuous, B_dC, C_d, T_s)?;
    let model = DiscreteModel::from_continuous(&continuous, T_s).map_err(SetupError::from)?;
    check_shape("Q", &weights.Q, n, n)?;
    let mut Q = DMatrix::zeros(n + n_d, n + n_d);
    Q.view_mut((0, 0), (n, n)).copy_from(&weights.Q);
    Q.view_mut((n, n), (n_d, n_d)).copy_from(Q_d);
    let weights = LqeWeights {
        Q,
        R: weights.R.clone(),
    };
    let observer = Observer::steady_state_lqe(&model, &weights).map_err(SetupError::from)?;
    let mut Sigma_d = DMatrix::zeros(n + n_d, n + n_d);
    Sigma_d.view_mut((0, 0), (n, n)).copy_from(&setup.Sigma_d);
    Sigma_d.view_mut((n, n), (n_d, n_d)).copy_from(Sigma_w);
    let Sigma_delta = sigma_delta(&continuous, &Sigma_d, T_s).map_err(SetupError::from)?;
    let plant = Plant::new(
        model,
        observer,
        Sigma_delta,
        setup.plant.Sigma_gamma().clone(),
    )
    .map_err(SetupError::from)?;
    Ok(PositionSetup {
        continuous,
        Sigma_d,
        plant,
    })
}

/// Adapts `settings` to [`augmented_setup`]'s plant with `n_d` disturbance
/// states: `Q_step` (`n × n`) padded with zeros for them (no input moves
/// them), policy [`DisturbancePolicy::Estimated`](super::DisturbancePolicy::Estimated).
/// A non-square `Q_step` is left for the controller to refuse by name.
///
/// # Example
/// ```
/// use ccmpc::CcmpcSettings;
/// use ccmpc::ext_offset_free::{augmented_settings, DisturbancePolicy};
/// let s = augmented_settings(CcmpcSettings::default(), 2);
/// assert_eq!(s.Q_step.shape(), (6, 6));
/// assert_eq!(s.Q_step[(0, 0)], CcmpcSettings::default().Q_step[(0, 0)]);
/// assert_eq!(s.Q_step.view((4, 0), (2, 6)).abs().max(), 0.0);
/// assert_eq!(s.disturbance, DisturbancePolicy::Estimated);
/// ```
#[must_use]
pub fn augmented_settings(settings: CcmpcSettings, n_d: usize) -> CcmpcSettings {
    let settings = settings.with_disturbance(super::DisturbancePolicy::Estimated);
    if !settings.Q_step.is_square() {
        // Left as it is, for the controller's check to name it.
        return settings;
    }
    let n = settings.Q_step.nrows();
    let mut Q = DMatrix::zeros(n + n_d, n + n_d);
    Q.view_mut((0, 0), (n, n)).copy_from(&settings.Q_step);
    let R = settings.R_step.clone();
    settings.with_weights(Q, R)
}
