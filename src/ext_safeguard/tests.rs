// Unit tests of the safeguard's constant data, back-offs and rows.

use approx::assert_relative_eq;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::*;
use crate::setup::PositionSetup;
use crate::CcmpcSettings;

fn paper_controller() -> crate::Ccmpc {
    PositionSetup::paper_prediction()
        .unwrap()
        .controller(CcmpcSettings::default().with_safeguard(Safeguard::Recursive, 0.0))
        .unwrap()
}

fn normal(rng: &mut ChaCha8Rng, n: usize) -> DVector<f64> {
    DVector::from_fn(n, |_, _| StandardNormal.sample(rng))
}

// Every `V = S z + N w` brings `z(k + N_p)` to rest; `N` has full column
// rank (singular values ≥ 1) and `n − 2 = 2` dense rows; the reduced
// Hessian is `Nᵀ P N`.
#[test]
fn the_terminal_elimination_brings_every_plan_to_rest() {
    let ctrl = paper_controller();
    let sg = ctrl.safeguard_model().unwrap();
    let pred = ctrl.prediction();
    let (n, N_p) = (4, pred.N_p);
    assert_eq!(sg.N.shape(), (2 * N_p, 2 * N_p - 2));
    let smin = sg.N.clone().svd(false, false).singular_values.min();
    assert!(smin >= 1.0 - 1e-12, "{smin}");
    let unit_rows = (0..2 * N_p)
        .filter(|&r| sg.N.row(r).iter().filter(|v| **v != 0.0).count() == 1)
        .count();
    assert_eq!(unit_rows, 2 * N_p - 2);
    // The pivots are the last inputs (ties broken towards late inputs), so
    // the first N_p − 1 steps' positions do not depend on them: the
    // reduced rows of early steps are as sparse as in (10).
    for r in 0..2 * N_p - 2 {
        assert_eq!(
            sg.N.row(r).iter().filter(|v| **v != 0.0).count(),
            1,
            "row {r}"
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..20 {
        let z = normal(&mut rng, n) * 5.0;
        let w = normal(&mut rng, sg.n_reduced());
        let V = &sg.S * &z + &sg.N * &w;
        let X = &pred.F * &z + &pred.G_u * &V;
        let last = (N_p - 1) * n;
        assert!(
            X[last + 1].abs() < 1e-9 && X[last + 3].abs() < 1e-9,
            "{}",
            X.rows(last, n)
        );
        // The positions of the reduced maps are those of the full ones.
        let p = &sg.F_pos * &z + &sg.G_pos * &w;
        for l in 0..N_p {
            assert_relative_eq!(p[2 * l], X[l * n], epsilon = 1e-9);
            assert_relative_eq!(p[2 * l + 1], X[l * n + 2], epsilon = 1e-9);
        }
    }
    assert_relative_eq!(
        sg.P_reduced,
        sg.N.transpose() * &ctrl.cost().P * &sg.N,
        epsilon = 1e-9
    );
}

// `K` is the LQR gain (the backward Riccati recursion from `P = Q`
// converges to it) and `A + B K` is stable.
#[test]
fn K_is_the_limit_of_the_riccati_recursion() {
    let ctrl = paper_controller();
    let sg = ctrl.safeguard_model().unwrap();
    let model = ctrl.plant().model();
    let (A, B) = (model.A(), model.B());
    let s = ctrl.settings();
    let mut P = s.Q_step.clone();
    let mut K = DMatrix::zeros(2, 4);
    for _ in 0..5000 {
        let S = &s.R_step + B.transpose() * &P * B;
        K = -S
            .clone()
            .cholesky()
            .unwrap()
            .solve(&(B.transpose() * &P * A));
        P = &s.Q_step + A.transpose() * &P * A + A.transpose() * &P * B * &K;
        P = (&P + P.transpose()) * 0.5;
    }
    assert_relative_eq!(sg.K, K, epsilon = 1e-9, max_relative = 1e-9);
    let rho = crate::linalg::spectral_radius("A_K", &sg.A_K).unwrap();
    assert!(rho < 1.0, "{rho}");
}

// The stationary covariance is the limit of the recursion of `ζ = (e, ε)`
// from `blkdiag(0, Σ_ε(0))`, which stays below it at every step.
#[test]
fn the_deviation_covariance_is_bounded_by_its_limit_at_every_step() {
    let ctrl = paper_controller();
    let sg = ctrl.safeguard_model().unwrap();
    let plant = ctrl.plant();
    let n = 4;
    let (L, A_L) = (plant.observer().L(), plant.observer().A_L());
    let mut M = DMatrix::zeros(8, 8);
    M.view_mut((0, 0), (n, n)).copy_from(&sg.A_K);
    M.view_mut((0, n), (n, n))
        .copy_from(&(L * plant.model().C()));
    M.view_mut((n, n), (n, n)).copy_from(A_L);
    let LSL = L * plant.Sigma_gamma() * L.transpose();
    let mut W = DMatrix::zeros(8, 8);
    W.view_mut((0, 0), (n, n)).copy_from(&LSL);
    W.view_mut((0, n), (n, n)).copy_from(&(-&LSL));
    W.view_mut((n, 0), (n, n)).copy_from(&(-&LSL));
    W.view_mut((n, n), (n, n))
        .copy_from(&(plant.Sigma_delta() + &LSL));
    let mut S = DMatrix::zeros(8, 8);
    S.view_mut((n, n), (n, n))
        .copy_from(plant.initial_moments().unwrap().Sigma_eps());
    for _ in 0..400 {
        let gap = &sg.Sigma - &S;
        let lmin = ((&gap + gap.transpose()) * 0.5)
            .symmetric_eigenvalues()
            .min();
        assert!(lmin > -1e-12, "{lmin}");
        S = &M * &S * M.transpose() + &W;
    }
    assert_relative_eq!(S, sg.Sigma, epsilon = 1e-12);
}

// The true position's deviation from the nominal one, simulated on the
// linear model with `u = v + K (x̂ − z)` for arbitrary `v`, has the
// covariance `P̄` to 10 % (Monte Carlo, 4000 runs of 60 steps).
#[test]
fn the_simulated_deviation_has_the_covariance_of_the_model() {
    // The sample variance of a Gaussian has a relative standard error
    // `√(2/4000) = 2.2 %`, so 10 % is above four of them.
    let ctrl = paper_controller();
    let sg = ctrl.safeguard_model().unwrap().clone();
    let plant = ctrl.plant();
    let (model, obs) = (plant.model(), plant.observer());
    let chol_d = plant.Sigma_delta().clone().cholesky().unwrap().l();
    let chol_g = plant.Sigma_gamma().clone().cholesky().unwrap().l();
    let chol_e = plant
        .initial_moments()
        .unwrap()
        .Sigma_eps()
        .clone()
        .cholesky()
        .unwrap()
        .l();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let runs = 4000;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for _ in 0..runs {
        let x_hat0 = normal(&mut rng, 4) * 3.0;
        let mut x = &x_hat0 + &chol_e * normal(&mut rng, 4);
        let mut x_hat = x_hat0.clone();
        let mut z = x_hat0;
        for _ in 0..60 {
            let v = normal(&mut rng, 2) * 0.2;
            let u = &v + &sg.K * (&x_hat - &z);
            let y = model.C() * &x + &chol_g * normal(&mut rng, 2);
            x_hat = obs.predict(model, &x_hat, &u, &y).unwrap();
            x = model.A() * &x + model.B() * &u + &chol_d * normal(&mut rng, 4);
            z = model.A() * &z + model.B() * &v;
        }
        let (dx, dy) = (x[0] - z[0], x[2] - z[2]);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let r = runs as f64;
    assert_relative_eq!(sxx / r, sg.P_pos[0][0], max_relative = 0.1);
    assert_relative_eq!(syy / r, sg.P_pos[1][1], max_relative = 0.1);
    assert!((sxy / r).abs() < 0.1 * sg.P_pos[0][0], "{}", sxy / r);
}

// `confidence` inverts `kappa` for every policy, and is monotone in `κ`.
#[test]
fn confidence_inverts_the_back_off_of_every_policy() {
    for policy in [
        Tightening::Paper,
        Tightening::Positions,
        Tightening::Bonferroni,
        Tightening::RiskAllocation,
        Tightening::Individual,
    ] {
        for P in [0.9, 0.99, 0.999] {
            let k = kappa(policy, P, 10, 60, 7).unwrap();
            let back = confidence(policy, k, 10, 60, 7);
            assert_relative_eq!(back, P, epsilon = 1e-9);
            assert!(
                confidence(policy, 0.9 * k, 10, 60, 7) < back,
                "{policy} {P}"
            );
        }
    }
    // Bonferroni's split: Φ⁻¹(1 − 0.001/70) = 4.184564, by bisection on
    // Φ̄(x) = erfc(x/√2)/2 = 1.4285714e-5 with Python's math.erfc (not
    // statrs, which the crate's quantile uses).
    let k = kappa(Tightening::Bonferroni, 0.999, 10, 60, 7).unwrap();
    assert!((k - 4.184564).abs() < 1e-5, "{k}");
    // 1 − 70 Φ̄(0) = 1 − 35 < 0: no guarantee, clamped to 0.
    assert!(confidence(Tightening::Bonferroni, 0.0, 10, 60, 7).abs() < 1e-300);
}

// A bisector row goes through the midpoint of the two references, with
// its normal towards the neighbour; the agent's own reference meets it
// with the slack `|b − a| / 2`; a coinciding reference gives no row.
#[test]
fn bisector_rows_pass_through_the_midpoint() {
    let ctrl = paper_controller();
    let sg = ctrl.safeguard_model().unwrap();
    let w = crate::ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let (a, b) = ([1.0, 1.0], [4.0, 5.0]);
    let (rows, coincident) = step_rows(sg, (w.normals(), w.offsets()), a, &[b, a], 0.25);
    assert_eq!((rows.len(), coincident), (5, 1));
    let r = rows[4];
    assert_relative_eq!(r.h[0], 0.6, epsilon = 1e-15);
    assert_relative_eq!(r.h[1], 0.8, epsilon = 1e-15);
    // Midpoint (2.5, 3): 0.6 · 2.5 + 0.8 · 3 = 3.9.
    assert_relative_eq!(r.theta, 3.9, epsilon = 1e-14);
    assert_eq!((r.fixed, r.sigma), (0.25, sg.sigma_bar));
    let slack = r.theta - (r.h[0] * a[0] + r.h[1] * a[1]);
    assert_relative_eq!(slack, 2.5, epsilon = 1e-14); // |b − a| / 2 = 5 / 2
                                                      // The facets of W keep their own σ = √(hᵀ P̄ h).
    assert_relative_eq!(rows[0].sigma, sg.P_pos[1][1].sqrt(), epsilon = 1e-15);
}

// Above `ALL_PAIRS_MAX` agents only the Delaunay neighbours bound a cell;
// below, every other agent.
#[test]
fn reference_neighbours_are_all_pairs_for_small_fleets() {
    let pts: Vec<[f64; 2]> = (0..4).map(|i| [i as f64, 0.0]).collect();
    assert_eq!(reference_neighbours(&pts)[0], vec![1, 2, 3]);
    let line: Vec<[f64; 2]> = (0..40).map(|i| [i as f64, 0.0]).collect();
    assert_eq!(reference_neighbours(&line)[5], vec![4, 6]);
}

// The safeguard refuses what it cannot support, naming it.
#[test]
fn the_safeguard_refuses_what_it_does_not_support() {
    let setup = PositionSetup::paper_prediction().unwrap();
    let s = CcmpcSettings::default().with_safeguard(Safeguard::Recursive, -1.0);
    let e = setup.controller(s).unwrap_err().to_string();
    assert!(e.contains("safety_radius = -1"), "{e}");
    // `estimated` on a plant without disturbance states.
    let s = CcmpcSettings::default()
        .with_safeguard(Safeguard::Recursive, 0.0)
        .with_disturbance(crate::ext_offset_free::DisturbancePolicy::Estimated);
    let e = setup.controller(s).unwrap_err().to_string();
    assert!(
        e.contains(
            "does not support disturbance = \"estimated\" on a plant without disturbance states"
        ),
        "{e}"
    );
    // `estimated` with a disturbance that enters the output (C_d ≠ 0).
    use crate::ext_offset_free::{augmented_settings, augmented_setup, planar_acceleration};
    let (b_dc, _) = planar_acceleration();
    let c_d = DMatrix::identity(2, 2) * 0.1;
    let q_d = DMatrix::identity(2, 2);
    let walk = DMatrix::identity(2, 2) * 1e-6;
    let weights = crate::eq03_observer::LqeWeights::paper_prediction();
    let aug = augmented_setup(&setup, &weights, (&b_dc, &c_d), &q_d, &walk).unwrap();
    let s = augmented_settings(
        CcmpcSettings::default().with_safeguard(Safeguard::Recursive, 0.0),
        2,
    );
    let e = aug.controller(s).unwrap_err().to_string();
    assert!(e.contains("whose C_d is not 0"), "{e}");
    assert_eq!(Safeguard::default(), Safeguard::None);
    assert_eq!(Safeguard::Recursive.to_string(), "recursive");
}

// The §4.4 controller under `estimated` with the safeguard (augmented
// plant `[x, v_x, y, v_y, d_x, d_y]`).
fn estimated_controller() -> crate::Ccmpc<crate::SelectedBackend> {
    let mut s = crate::experiment::Scenario::default();
    s.controller.disturbance = crate::ext_offset_free::DisturbancePolicy::Estimated;
    s.controller.safeguard = Safeguard::Recursive;
    s.deployment_agent().unwrap().controller().clone()
}

// Under `estimated` the safeguard finds the two disturbance states, puts
// no feedback on them (`K` is the unaugmented controller's), and takes `d̂`
// for `μ_d = Φ⁻¹ [B_d; 0] d̂` (`μ_δ = B_d d̂` on the physical states, 0 on
// `d`).
#[test]
fn under_estimated_the_feedback_and_the_mean_are_on_the_physical_states() {
    let ctrl = estimated_controller();
    let sg = ctrl.safeguard_model().unwrap();
    assert_eq!(sg.disturbance_states, 2);
    assert_eq!(sg.Sigma.shape(), (10, 10));
    let plain = paper_controller();
    let K = &plain.safeguard_model().unwrap().K;
    assert_relative_eq!(sg.K.columns(0, 4).into_owned(), K, epsilon = 1e-12);
    assert!(sg.K.columns(4, 2).iter().all(|v| *v == 0.0));
    let model = ctrl.plant().model();
    let d_hat = DVector::from_vec(vec![0.7, -1.3]);
    let mut x_hat = DVector::from_vec(vec![1.0, 0.5, -2.0, 0.1, 0.0, 0.0]);
    x_hat.rows_mut(4, 2).copy_from(&d_hat);
    let mu_d = sg.step_mean(&x_hat, &DVector::zeros(6));
    let mu_delta = model.Phi() * &mu_d;
    let B_d_d = model.A().view((0, 4), (4, 2)) * &d_hat;
    assert_relative_eq!(mu_delta.rows(0, 4).into_owned(), B_d_d, epsilon = 1e-12);
    assert!(mu_delta.rows(4, 2).amax() < 1e-15, "{mu_delta}");
    // B_d = Φ B_{d,C}: the gust's acceleration 0.7 m/s² on v_x over 0.2 s.
    assert_relative_eq!(mu_delta[1], 0.7 * 0.2, epsilon = 1e-12);
    // Without disturbance states the mean is the given one.
    let plain_sg = plain.safeguard_model().unwrap();
    let m4 = DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0]);
    assert_eq!(plain_sg.step_mean(&x_hat.rows(0, 4).into_owned(), &m4), m4);
    // The nominal state has no disturbance part; its mean is the estimate's.
    let start = sg.start(&x_hat, None);
    assert!(start.z.rows(4, 2).iter().all(|v| *v == 0.0));
    assert_eq!(start.mu_e.rows(4, 2).into_owned(), d_hat);
    assert_eq!(start.bias.rows(4, 2).into_owned(), -&d_hat);
    assert_eq!(start.z.rows(0, 4), x_hat.rows(0, 4));
}

// Under `estimated` (no disturbance: `d̂` is noise) the simulated deviation
// has the covariance `P̄` as in
// `the_simulated_deviation_has_the_covariance_of_the_model`, and the
// reduction to `ζ = (e_x, ε)` with `e_d = −ε_d` matches the closed loop's
// covariance recursion to 1e-9 once the model-only walk `Σ_w` is removed.
#[test]
fn under_estimated_the_simulated_deviation_has_the_covariance_of_the_model() {
    let ctrl = estimated_controller();
    let sg = ctrl.safeguard_model().unwrap().clone();
    let plant = ctrl.plant();
    let (model, obs) = (plant.model(), plant.observer());
    let truth = PositionSetup::paper_prediction().unwrap().plant;
    let (A, B, C) = (truth.model().A(), truth.model().B(), truth.model().C());
    let chol_d = truth.Sigma_delta().clone().cholesky().unwrap().l();
    let chol_g = truth.Sigma_gamma().clone().cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let runs = 4000;
    let (mut sxx, mut syy) = (0.0, 0.0);
    for _ in 0..runs {
        let mut x = normal(&mut rng, 4) * 3.0;
        let mut x_hat = DVector::zeros(6);
        x_hat.rows_mut(0, 4).copy_from(&x);
        let mut z = x_hat.clone();
        for _ in 0..60 {
            let v = normal(&mut rng, 2) * 0.2;
            let u = &v + &sg.K * (&x_hat - &z);
            let y = C * &x + &chol_g * normal(&mut rng, 2);
            x_hat = obs.predict(model, &x_hat, &u, &y).unwrap();
            x = A * &x + B * &u + &chol_d * normal(&mut rng, 4);
            z = model.A() * &z + model.B() * &v;
        }
        assert!(z.rows(4, 2).iter().all(|v| *v == 0.0));
        let (dx, dy) = (x[0] - z[0], x[2] - z[2]);
        sxx += dx * dx;
        syy += dy * dy;
    }
    let r = runs as f64;
    assert_relative_eq!(sxx / r, sg.P_pos[0][0], max_relative = 0.1);
    assert_relative_eq!(syy / r, sg.P_pos[1][1], max_relative = 0.1);
    // An independent reference: the covariance of `(x − z_x, x̂ − z)` of
    // the closed loop as it is written (truth, augmented observer, nominal
    // state, no reduction to `(e_x, ε)`), iterated to its limit, with the
    // truth's noise the physical block of the augmented plant's `Σ_δ`. Its
    // `P̄` agrees with the model's to the walk `Σ_w` that only the model
    // has; the model without the term `−B_d ε_d`, or with its sign
    // flipped, is off by more than 5e-4 (the equation agrees to 1e-9).
    let (n_x, n) = (4, 6);
    let (Aa, Ba, Ca, L) = (model.A(), model.B(), model.C(), obs.L());
    let mut T = DMatrix::zeros(10, 10);
    T.view_mut((0, 0), (n_x, n_x))
        .copy_from(&Aa.view((0, 0), (n_x, n_x)));
    T.view_mut((0, n_x), (n_x, n))
        .copy_from(&(Ba.rows(0, n_x) * &sg.K));
    let LC1 = L * Ca.columns(0, n_x);
    T.view_mut((n_x, 0), (n, n_x)).copy_from(&LC1);
    T.view_mut((n_x, n_x), (n, n))
        .copy_from(&(Aa + Ba * &sg.K - L * Ca));
    let Sd = plant.Sigma_delta().view((0, 0), (n_x, n_x)).into_owned();
    let LSL = L * plant.Sigma_gamma() * L.transpose();
    let mut Wf = DMatrix::zeros(10, 10);
    Wf.view_mut((0, 0), (n_x, n_x)).copy_from(&Sd);
    Wf.view_mut((n_x, n_x), (n, n)).copy_from(&LSL);
    let mut S = DMatrix::zeros(10, 10);
    for _ in 0..5000 {
        S = &T * &S * T.transpose() + &Wf;
    }
    let full = S[(0, 0)];
    // P̄_xx of the model's equation (the ε_d term with the given sign) for
    // a noise Σ_δ of the augmented error.
    let model_p = |sign: f64, Sigma_delta: &DMatrix<f64>| {
        let mut M = DMatrix::zeros(10, 10);
        M.view_mut((0, 0), (n_x, n_x))
            .copy_from(&sg.A_K.view((0, 0), (n_x, n_x)));
        M.view_mut((0, n_x), (n_x, n))
            .copy_from(&sg.LC.rows(0, n_x));
        let mut c = M.view_mut((0, n_x + n_x), (n_x, 2));
        c -= model.A().view((0, n_x), (n_x, 2)) * sign;
        M.view_mut((n_x, n_x), (n, n)).copy_from(&sg.A_L);
        let mut W = DMatrix::zeros(10, 10);
        W.view_mut((0, 0), (n_x, n_x))
            .copy_from(&LSL.view((0, 0), (n_x, n_x)));
        W.view_mut((0, n_x), (n_x, n))
            .copy_from(&(-LSL.rows(0, n_x)));
        W.view_mut((n_x, 0), (n, n_x))
            .copy_from(&(-LSL.columns(0, n_x)));
        W.view_mut((n_x, n_x), (n, n))
            .copy_from(&(Sigma_delta + &LSL));
        let Sw = crate::linalg::stein::solve_stein(&M, &W).unwrap();
        Sw[(0, 0)] + 2.0 * Sw[(0, n_x)] + Sw[(n_x, n_x)]
    };
    // The shipped model is the equation with the augmented plant's Σ_δ.
    assert_relative_eq!(
        model_p(1.0, plant.Sigma_delta()),
        sg.P_pos[0][0],
        max_relative = 1e-12
    );
    // Without the walk (the truth's noise), the equation is the closed loop.
    let mut no_walk = DMatrix::zeros(n, n);
    no_walk.view_mut((0, 0), (n_x, n_x)).copy_from(&Sd);
    assert_relative_eq!(model_p(1.0, &no_walk), full, max_relative = 1e-9);
    for sign in [0.0, -1.0] {
        let p = model_p(sign, &no_walk);
        assert!(
            (p / full - 1.0).abs() > 5e-4,
            "sign {sign}: {p} against {full}"
        );
    }
    // The walk only widens P̄, and by less than 1 %.
    assert!(sg.P_pos[0][0] >= full && sg.P_pos[0][0] < 1.01 * full);
}

// The extensions' messages with computed and tiny values: `0.1 + 0.05`
// reads `0.15`, `√2 · 10⁻⁹` reads `1.41421e-9`, `1e-6` reads `1e-6`.
#[test]
fn extension_messages_write_computed_and_tiny_numbers_as_a_person_does() {
    let tiny = 2f64.sqrt() * 1e-9;
    let radius = SafeguardError::SafetyRadius {
        value: -(0.1 + 0.05),
    };
    assert_eq!(
        radius.to_string(),
        "safety_radius = -0.15: expected a finite length >= 0 (m)"
    );
    let rest = SafeguardError::NoRest {
        coordinate: "x",
        residual: tiny,
    };
    assert_eq!(
        rest.to_string(),
        "safeguard = \"recursive\" needs rest at any position to be an equilibrium with zero \
         input: A e_x - e_x has an entry of 1.41421e-9 (expected 0)"
    );
    let inaccurate = crate::ext_soft_constraints::SoftError::Inaccurate {
        residual: 0.1 + 0.05,
        tolerance: crate::prec::SOFT_MULTIPLIER_KKT_REL,
    };
    assert_eq!(
        inaccurate.to_string(),
        "the hard QP's solution fails the KKT check: residual 0.15 exceeds 1e-6, so its \
         multipliers are not to be trusted"
    );
    let unbounded = crate::ControllerError::UnboundedCell {
        rows: 2,
        direction: [0.1 + 0.05, -tiny],
    };
    assert_eq!(
        unbounded.to_string(),
        "H_W has 2 rows that do not bound the cell: H_W d <= 0 for d = (0.15, -1.41421e-9); \
         expected a bounded cell (at least 3 rows whose normals positively span the plane)"
    );
}
