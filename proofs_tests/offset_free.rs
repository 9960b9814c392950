//! Extension beyond the paper (`ccmpc::ext_offset_free`): the steady-state
//! target, the augmented model's detectability and observer, Proposition 2
//! on the augmented plant, and the stationary offset of the unconstrained
//! closed loop (analytic). The closed-loop runs are in `offset_free_runs`.

use crate::common::*;
use approx::assert_relative_eq;
use ccmpc::controller::StepInput;
use ccmpc::eq01_continuous_model::{ContinuousModel, StateLayout, GRAVITY};
use ccmpc::eq02_discretisation::DiscreteModel;
use ccmpc::eq03_observer::LqeWeights;
use ccmpc::eq10_problem::ObjectivePoint;
use ccmpc::ext_offset_free::{
    augmented_setup, check_detectable, planar_acceleration, DisturbancePolicy, OffsetFreeError,
    TargetMap,
};
use ccmpc::prop2_positive_definite::certify_sigma_Xi;
use ccmpc::{
    AgentPolicies, Ccmpc, CcmpcSettings, ConvexPolygon, DeploymentAgent, PositionSetup,
    TargetPolicy,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// The gust of §4.4 as a mean of the continuous dynamics.
fn gust() -> DVector<f64> {
    DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0])
}

/// §4: holding a point against the gust needs, by hand from
/// `v̇_x = g θ + 2`, `v̇_y = −g φ + 2`, the attitude `θ = −2/g`, `φ = 2/g`
/// at rest; a gust beyond `g tan`-free reach of the bound saturates.
#[test]
fn the_section_4_target_is_the_hand_derived_attitude() {
    let model = DiscreteModel::paper_model_18(0.2).unwrap();
    let map = TargetMap::new(&model).unwrap();
    let u_max = DVector::from_element(2, 0.5);
    let t = map
        .target(&model.mu_delta(&gust()).unwrap(), [3.0, -4.0], &u_max)
        .unwrap();
    assert_relative_eq!(
        t.x_s,
        DVector::from_vec(vec![3.0, 0.0, -4.0, 0.0]),
        epsilon = 1e-9
    );
    assert_relative_eq!(t.u_s[0], 2.0 / GRAVITY, epsilon = 1e-9);
    assert_relative_eq!(t.u_s[1], -2.0 / GRAVITY, epsilon = 1e-9);
    assert!(!t.saturated);
    // 10 m/s² along x needs θ = −1.02 rad: beyond 0.5, clipped and flagged.
    let strong = DVector::from_vec(vec![0.0, 10.0, 0.0, 0.0]);
    let t = map
        .target(&model.mu_delta(&strong).unwrap(), [0.0, 0.0], &u_max)
        .unwrap();
    assert!(t.saturated);
    assert_relative_eq!(t.u_s[1], -0.5, epsilon = 1e-15);
    assert_relative_eq!(t.u_s[0], 0.0, epsilon = 1e-9);
}

proptest! {
    #![proptest_config(proptest_config(48, 2026))]

    /// For random models (`n ≤ 6`, `m` = 2 or 3) and data, `(x_s, u_s)`
    /// solves `[A − I, B; S, 0] [x_s; u_s] = [−μ_δ; c]`, checked by the
    /// residual of the equations written out.
    #[test]
    fn the_target_solves_its_equations(
        seed in any::<u64>(), n1 in 0usize..3, n2 in 0usize..3, m in 2usize..4,
    ) {
        let mut r = rng(seed);
        let n = n1 + n2 + 2;
        let (A_C, B_C, C) = random_system(&mut r, n, m, 2);
        let cont = ContinuousModel::new(A_C, B_C, C, StateLayout::new(n1, n2));
        prop_assume!(cont.is_ok());
        let model = DiscreteModel::from_continuous(&cont.unwrap(), 0.1).unwrap();
        let map = TargetMap::new(&model);
        prop_assume!(map.is_ok());
        let mu = gaussian_vector(&mut r, n);
        let c = [gaussian_vector(&mut r, 1)[0], gaussian_vector(&mut r, 1)[0]];
        let t = map.unwrap().target(&mu, c, &DVector::from_element(m, 1e9)).unwrap();
        let residual = (model.A() - DMatrix::identity(n, n)) * &t.x_s + model.B() * &t.u_s + &mu;
        let scale = 1.0 + t.x_s.amax() + t.u_s.amax() + mu.amax();
        prop_assert!(residual.amax() <= 1e-9 * scale, "residual {}", residual.amax());
        prop_assert!((t.x_s[0] - c[0]).abs() <= 1e-9 * scale);
        prop_assert!((t.x_s[1 + n1] - c[1]).abs() <= 1e-9 * scale);
    }
}

/// The detectability condition refuses what cannot be estimated: three
/// disturbances from two outputs (`n_d > p`), and a constant position
/// offset (the rank test, `docs/offset_free.md`).
#[test]
fn undetectable_disturbance_models_are_refused() {
    let model = DiscreteModel::paper_model_18(0.2).unwrap();
    let three = DMatrix::from_row_slice(4, 3, &[0., 0., 0., 1., 0., 0., 0., 0., 0., 0., 1., 1.]);
    let err = check_detectable(&model, &three, &DMatrix::zeros(2, 3)).unwrap_err();
    assert!(
        matches!(
            err,
            OffsetFreeError::NotDetectable {
                expected: 7,
                p: 2,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("n_d <= p = 2"), "{err}");
    let (b_dc, c_d) = planar_acceleration();
    assert!(check_detectable(&model, &b_dc, &c_d).is_ok());
    // A non-finite entry is refused by name before the rank test (whose
    // singular values it would make NaN).
    for (name, b, c) in [
        (
            "B_dC",
            b_dc.map(|v| if v == 0.0 { v } else { f64::NAN }),
            c_d.clone(),
        ),
        ("C_d", b_dc.clone(), c_d.map(|_| f64::INFINITY)),
    ] {
        let err = check_detectable(&model, &b, &c).unwrap_err();
        assert!(matches!(err, OffsetFreeError::Input(_)), "{err}");
        assert!(err.to_string().contains(name), "{err}");
    }
}

/// The paper's 1 ms plant augmented as `estimated` does it.
fn fast_augmented() -> PositionSetup {
    let fast = PositionSetup::paper_fast_observer().unwrap();
    let (b_dc, c_d) = planar_acceleration();
    augmented_setup(
        &fast,
        &LqeWeights::paper_fast_observer(),
        (&b_dc, &c_d),
        &(DMatrix::identity(2, 2) * 1e3),
        &(DMatrix::identity(2, 2) * 1e-6),
    )
    .unwrap()
}

/// The augmented observer's error converges for a constant disturbance:
/// the truth is simulated with the *unaugmented* model and `Φ B_{d,C} d`
/// (an independent route to the augmented exponential), driven by a
/// sinusoidal input, measured exactly; after 20 s the estimate of `d` is
/// within 1e-6 of it and the state's within 1e-9 m.
#[test]
fn the_augmented_observer_converges_for_a_constant_disturbance() {
    let fast = PositionSetup::paper_fast_observer().unwrap();
    let model = fast.plant.model();
    let aug = fast_augmented();
    let (model_a, obs_a) = (aug.plant.model(), aug.plant.observer());
    let (b_dc, _) = planar_acceleration();
    let d = DVector::from_vec(vec![2.0, -1.5]);
    let push = model.Phi() * &b_dc * &d;
    let mut x = DVector::from_vec(vec![1.0, 0.0, -2.0, 0.5]);
    let mut x_hat = DVector::zeros(6);
    for k in 0..20_000 {
        let t = k as f64 * 1e-3;
        let u = DVector::from_vec(vec![0.1 * t.sin(), 0.05 * (2.0 * t).cos()]);
        let y = model.C() * &x;
        x_hat = obs_a.predict(model_a, &x_hat, &u, &y).unwrap();
        x = model.A() * &x + model.B() * &u + &push;
    }
    assert_relative_eq!(x_hat.rows(4, 2).into_owned(), d, epsilon = 1e-6);
    assert_relative_eq!(x_hat.rows(0, 4).into_owned(), x, epsilon = 1e-9);
}

/// The 0.2 s plant `pred` augmented as `estimated` does it (the default
/// weights), and the §4.2 controller on it with no weight on `d̂`.
pub(crate) fn estimated_controller(pred: &PositionSetup) -> (PositionSetup, Ccmpc) {
    let (b_dc, c_d) = planar_acceleration();
    let aug = augmented_setup(
        pred,
        &LqeWeights::paper_prediction(),
        (&b_dc, &c_d),
        &(DMatrix::identity(2, 2) * ccmpc::ext_offset_free::DEFAULT_PREDICTION_Q_D),
        &(DMatrix::identity(2, 2) * ccmpc::ext_offset_free::DEFAULT_DISTURBANCE_WALK),
    )
    .unwrap();
    let settings = ccmpc::ext_offset_free::augmented_settings(CcmpcSettings::default(), 2);
    let ctrl = Ccmpc::new(&aug.plant, settings).unwrap();
    (aug, ctrl)
}

/// Proposition 2 on the augmented prediction plant: the controller's
/// constructor certifies `C = Σ_Ξ|_{Σ_ε = 0}`, and `Σ_Ξ` itself has a
/// Cholesky certificate at the stationary `Σ_ε` of the augmented
/// observer, whose disturbance block is the estimate's error covariance.
#[test]
fn proposition_2_holds_on_the_augmented_plant() {
    let (aug, ctrl) = estimated_controller(&PositionSetup::paper_prediction().unwrap());
    let Sigma_eps = aug.plant.steady_state_error_covariance().unwrap();
    assert!(Sigma_eps[(4, 4)] > 0.0 && Sigma_eps[(5, 5)] > 0.0);
    let cert = certify_sigma_Xi(&ctrl.disturbance().sigma_Xi(&Sigma_eps).unwrap()).unwrap();
    assert!(cert.min_eigenvalue > 0.0);
    // (n + p) N_p = (6 + 2) · 10 degrees of freedom.
    assert_eq!(ctrl.disturbance().dim(), 80);
}

/// The affine law `u(x̂) = K x̂ + k` of the unconstrained optimum of (11)
/// (its first input) for the objective `objective(x̂)`, by exact finite
/// differences around `x̂₀` (the law is affine, the clip inactive near the
/// target).
fn affine_law(
    ctrl: &Ccmpc,
    x0: &DVector<f64>,
    mu_d: &DVector<f64>,
    objective: &dyn Fn(&DVector<f64>) -> ObjectivePoint,
) -> (DMatrix<f64>, DVector<f64>) {
    let cell = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let (H_W, theta) = cell.halfplanes();
    let n = x0.len();
    let moments = ctrl.plant().initial_moments().unwrap();
    let u = |x: &DVector<f64>| {
        let obj = objective(x);
        let input = StepInput {
            x_hat: x,
            H_W: &H_W,
            theta: &theta,
            objective: &obj,
            mu_d,
            moments_prev: &moments,
        };
        let U = ctrl.clipped_unconstrained_plan(&input).unwrap();
        assert!(U.amax() < 0.5, "the clip must be inactive: {}", U.amax());
        U.rows(0, 2).into_owned()
    };
    let u0 = u(x0);
    let mut K = DMatrix::zeros(2, n);
    for i in 0..n {
        let mut x = x0.clone();
        x[i] += 1e-3;
        K.set_column(i, &((u(&x) - &u0) / 1e-3));
    }
    let k = &u0 - &K * x0;
    (K, k)
}

/// A linear observer `x̂⁺ = A_o x̂ + B_o u + c_o + L_o (y − C_o x̂)`.
struct LinearObserver<'a> {
    A_o: &'a DMatrix<f64>,
    B_o: &'a DMatrix<f64>,
    C_o: &'a DMatrix<f64>,
    L_o: &'a DMatrix<f64>,
    c_o: &'a DVector<f64>,
}

/// The stationary point of the noise-free linear closed loop
/// `x⁺ = A x + B u + w`, `y = C x`, the observer `o`, `u = K x̂ + k`: the
/// solution of the linear fixed-point equations.
fn stationary_point(
    (A, B, C, w): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DVector<f64>),
    o: &LinearObserver<'_>,
    (K, k): (&DMatrix<f64>, &DVector<f64>),
) -> (DVector<f64>, DVector<f64>) {
    let (n, no) = (A.nrows(), o.A_o.nrows());
    let mut M = DMatrix::zeros(n + no, n + no);
    M.view_mut((0, 0), (n, n)).copy_from(A);
    M.view_mut((0, n), (n, no)).copy_from(&(B * K));
    M.view_mut((n, 0), (no, n)).copy_from(&(o.L_o * C));
    M.view_mut((n, n), (no, no))
        .copy_from(&(o.A_o + o.B_o * K - o.L_o * o.C_o));
    let mut b = DVector::zeros(n + no);
    b.rows_mut(0, n).copy_from(&(B * k + w));
    b.rows_mut(n, no).copy_from(&(o.B_o * k + o.c_o));
    let z = (DMatrix::identity(n + no, n + no) - M)
        .lu()
        .solve(&b)
        .unwrap();
    (z.rows(0, n).into_owned(), z.rows(n, no).into_owned())
}

/// The analytic check of the offset: the unconstrained closed loop of the
/// linear §4 model (0.2 s) under the constant gust has its stationary
/// position exactly at the centre under `feedforward` and `estimated`
/// (to 1e-9 m), and about a metre away under the paper's policy (which
/// shows that the check has the power to see an offset).
#[test]
fn the_unconstrained_closed_loop_has_no_stationary_offset() {
    let pred = PositionSetup::paper_prediction().unwrap();
    let model = pred.plant.model();
    let (A, B, C, L) = (model.A(), model.B(), model.C(), pred.plant.observer().L());
    let w = model.mu_delta(&gust()).unwrap();
    let c = [2.0, -3.0];
    let at_rest = DVector::from_vec(vec![c[0], 0.0, c[1], 0.0]);
    let u_max = DVector::from_element(2, 1.0);

    // The paper: x⁰ = (c, 0), u⁰ = 0, the observer ignores the gust.
    let paper = pred.controller(CcmpcSettings::default()).unwrap();
    let rest = ObjectivePoint {
        x0: at_rest.clone(),
        u0: DVector::zeros(2),
    };
    let (K, k) = affine_law(&paper, &at_rest, &gust(), &|_| rest.clone());
    let zero = DVector::zeros(4);
    let (x, _) = stationary_point(
        (A, B, C, &w),
        &LinearObserver {
            A_o: A,
            B_o: B,
            C_o: C,
            L_o: L,
            c_o: &zero,
        },
        (&K, &k),
    );
    let paper_offset = (x[0] - c[0]).hypot(x[2] - c[1]);
    assert!(paper_offset > 0.3, "paper offset {paper_offset}");

    // Feedforward: the target, and μ_δ in the observer.
    let ff = pred
        .controller(CcmpcSettings::default().with_disturbance(DisturbancePolicy::Feedforward))
        .unwrap();
    let t = TargetMap::new(model)
        .unwrap()
        .target(&w, c, &u_max)
        .unwrap();
    let target = ObjectivePoint {
        x0: t.x_s.clone(),
        u0: t.u_s.clone(),
    };
    let (K, k) = affine_law(&ff, &t.x_s, &gust(), &|_| target.clone());
    let (x, x_hat) = stationary_point(
        (A, B, C, &w),
        &LinearObserver {
            A_o: A,
            B_o: B,
            C_o: C,
            L_o: L,
            c_o: &w,
        },
        (&K, &k),
    );
    assert_relative_eq!(x[0], c[0], epsilon = 1e-9);
    assert_relative_eq!(x[2], c[1], epsilon = 1e-9);
    assert_relative_eq!(x_hat, x, epsilon = 1e-9);

    // Estimated: the augmented plant, the target of d̂, nothing known.
    let (aug, est) = estimated_controller(&pred);
    let (model_a, obs_a) = (aug.plant.model(), aug.plant.observer());
    let map = TargetMap::augmented(model_a, 2).unwrap();
    let objective = |x_hat: &DVector<f64>| {
        let a = map.augmented_mean(x_hat).unwrap().unwrap();
        let t = map.target(&a.mean, c, &u_max).unwrap();
        let x0 = DVector::from_iterator(6, t.x_s.iter().chain(a.d_hat.iter()).copied());
        ObjectivePoint { x0, u0: t.u_s }
    };
    let mut x0 = DVector::zeros(6);
    x0.rows_mut(0, 4).copy_from(&at_rest);
    x0[4] = 2.0;
    x0[5] = 2.0;
    let (K, k) = affine_law(&est, &x0, &DVector::zeros(6), &objective);
    let (x, x_hat) = stationary_point(
        (A, B, C, &w),
        &LinearObserver {
            A_o: model_a.A(),
            B_o: model_a.B(),
            C_o: model_a.C(),
            L_o: obs_a.L(),
            c_o: &DVector::zeros(6),
        },
        (&K, &k),
    );
    assert_relative_eq!(x[0], c[0], epsilon = 1e-9);
    assert_relative_eq!(x[2], c[1], epsilon = 1e-9);
    // d̂ converges to the gust's acceleration.
    assert_relative_eq!(
        x_hat.rows(4, 2).into_owned(),
        DVector::from_vec(vec![2.0, 2.0]),
        epsilon = 1e-9
    );
}

/// Refusals a user can meet: one input cannot hold two coordinates
/// (`T` is 6 × 5), wind compensation conflicts with the steady-state
/// target, and `estimated` needs its disturbance states declared, which a
/// paper controller refuses.
#[test]
fn offset_free_misuse_is_refused_with_its_reason() {
    let mut r = rng(5);
    let (A_C, B_C, C) = random_system(&mut r, 4, 1, 2);
    let cont = ContinuousModel::new(A_C, B_C, C, StateLayout::new(1, 1)).unwrap();
    let model = DiscreteModel::from_continuous(&cont, 0.2).unwrap();
    let err = TargetMap::new(&model).unwrap_err();
    assert!(
        matches!(
            err,
            OffsetFreeError::TargetRank {
                rank: 5,
                expected: 6
            }
        ),
        "{err}"
    );

    let pred = PositionSetup::paper_prediction().unwrap();
    let ff = pred
        .controller(CcmpcSettings::default().with_disturbance(DisturbancePolicy::Feedforward))
        .unwrap();
    let policies = AgentPolicies {
        target: TargetPolicy::WindCompensated,
        ..AgentPolicies::default()
    };
    let err = DeploymentAgent::new(ff, policies).unwrap_err();
    assert_eq!(
        err.to_string(),
        "the disturbance policy `feedforward` computes its own steady-state target; expected target = paper, found wind_compensated"
    );

    let est = pred
        .controller(CcmpcSettings::default().with_disturbance(DisturbancePolicy::Estimated))
        .unwrap();
    let mut agent = DeploymentAgent::new(est, AgentPolicies::default()).unwrap();
    let cell = ConvexPolygon::rectangle(0.0, 10.0, 0.0, 10.0).unwrap();
    let err = agent
        .control(
            &DVector::from_vec(vec![5.0, 0.0, 5.0, 0.0]),
            &cell,
            &DVector::zeros(4),
        )
        .unwrap_err();
    assert!(err.to_string().starts_with("disturbance states:"), "{err}");
    let paper = DeploymentAgent::paper().unwrap();
    assert!(paper.with_disturbance_states(2).is_err());
}

/// Under `feedforward` the error's disturbance `δ − μ_δ` has mean 0:
/// Proposition 1's mean recursion is `μ_ε(k) = A_L μ_ε(k−1)`, where the
/// paper's adds `μ_δ`; the covariance recursion is the same; and the 1 ms
/// observer's prediction moves by exactly `μ_δ`.
#[test]
fn feedforward_moves_the_mean_from_the_error_to_the_estimate() {
    let pred = PositionSetup::paper_prediction().unwrap();
    let paper = pred.controller(CcmpcSettings::default()).unwrap();
    let ff = pred
        .controller(CcmpcSettings::default().with_disturbance(DisturbancePolicy::Feedforward))
        .unwrap();
    let v = DVector::from_vec(vec![0.1, -0.2, 0.3, 0.05]);
    let prev = pred
        .plant
        .initial_moments()
        .unwrap()
        .with_mu_eps(v.clone())
        .unwrap();
    let (m_paper, m_ff) = (
        paper.advance_moments(&prev, &gust()).unwrap(),
        ff.advance_moments(&prev, &gust()).unwrap(),
    );
    let A_L = pred.plant.observer().A_L();
    let mu_delta = pred.plant.model().mu_delta(&gust()).unwrap();
    assert_relative_eq!(m_ff.mu_eps().clone(), A_L * &v, epsilon = 1e-15);
    assert_relative_eq!(
        m_paper.mu_eps().clone(),
        A_L * &v + &mu_delta,
        epsilon = 1e-15
    );
    assert_relative_eq!(
        m_ff.Sigma_eps().clone(),
        m_paper.Sigma_eps().clone(),
        epsilon = 0.0
    );

    let fast = PositionSetup::paper_fast_observer().unwrap();
    let (model, obs) = (fast.plant.model(), fast.plant.observer());
    let mu_in = model.mu_delta(&gust()).unwrap();
    let (x, u, y) = (
        v.clone(),
        DVector::from_vec(vec![0.1, -0.1]),
        DVector::from_vec(vec![0.2, 0.1]),
    );
    let step = obs.predict_feedforward(model, &x, &u, &y, &mu_in).unwrap()
        - obs.predict(model, &x, &u, &y).unwrap();
    assert_relative_eq!(step, mu_in, epsilon = 1e-15);
}

/// §2.2 asks the objective point to be an equilibrium of the predicted
/// mean dynamics, `x⁰ = A x⁰ + B u⁰ + μ_δ`
/// (`ObjectivePoint::equilibrium_residual`): the steady-state target is one
/// under the gust, the paper's `(c, 0)` with `u⁰ = 0` is not (its residual
/// is `−μ_δ`), and without a gust both are.
#[test]
fn the_steady_state_target_is_an_equilibrium_and_the_papers_is_not_under_the_gust() {
    let model = DiscreteModel::paper_model_18(0.2).unwrap();
    let (A, B) = (model.A(), model.B());
    let mu = model.mu_delta(&gust()).unwrap();
    let t = TargetMap::new(&model)
        .unwrap()
        .target(&mu, [4.0, -1.0], &DVector::from_element(2, 1.0))
        .unwrap();
    let target = ObjectivePoint {
        x0: t.x_s,
        u0: t.u_s,
    };
    assert!(target.equilibrium_residual(A, B, &mu).unwrap().amax() < 1e-12);
    let paper = ObjectivePoint {
        x0: DVector::from_vec(vec![4.0, 0.0, -1.0, 0.0]),
        u0: DVector::zeros(2),
    };
    assert_relative_eq!(
        paper.equilibrium_residual(A, B, &mu).unwrap(),
        -&mu,
        epsilon = 1e-15
    );
    let zero = DVector::zeros(4);
    assert!(paper.equilibrium_residual(A, B, &zero).unwrap().amax() < 1e-15);
    // The target's u⁰ is not zero: B u⁰ = −μ_δ at rest.
    assert_relative_eq!(B * &target.u0, -&mu, epsilon = 1e-12);
}
