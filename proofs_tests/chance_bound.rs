//! Theorem-level checks of §3.3: the level α of (13), the covariance and
//! mean of Ξ (15)–(16), the bound problem (14) against its closed form
//! (17), and Proposition 2's proof.

use crate::common::xi::{disturbance, simulate_xi, Toy};
use crate::common::*;
use approx::assert_relative_eq;
use ccmpc::eq08_error_prediction::ErrorPrediction;
use ccmpc::eq13_chi_squared::{alpha, degrees_of_freedom};
use ccmpc::eq14_bound_socp::socp_bound;
use ccmpc::eq15_disturbance_covariance::{constant_mu_Delta, DisturbanceModel};
use ccmpc::eq16_error_covariance::StackedNoise;
use ccmpc::eq17_closed_form_bound::closed_form_bound;
use ccmpc::prop2_positive_definite::{
    certify_sigma_Xi, proof_cross_term, schur_complement, sigma_Gamma_1,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// §4.2: "the chi-squared variable … has 60 degrees of freedom. Thus, if P
/// is chosen to be 0.999, … α = 99.607". The snapshot pins nine decimals
/// (the value agrees with mpmath to 1e-12 relative, `eq13` unit tests).
#[test]
fn alpha_of_the_paper_is_pinned() {
    let dof = degrees_of_freedom(4, 2, 10);
    let a = alpha(dof, 0.999).unwrap();
    assert_relative_eq!(a, 99.607, max_relative = 5e-6);
    golden().bind(|| {
        insta::assert_snapshot!(
            "alpha_60_0999",
            format!("dof = {dof}, P = 0.999, alpha = {a:.9}")
        );
    });
}

/// Random instance of (14): `d`-dimensional Ξ, `rows` rows of `M`.
fn instance(seed: u64, d: usize, rows: usize) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, f64) {
    let mut r = rng(seed);
    let sigma = random_spd(&mut r, d, 0.05);
    let m = gaussian_matrix(&mut r, rows, d);
    let mu = gaussian_vector(&mut r, d);
    let a = 1.0 + 99.0 * rand::Rng::random::<f64>(&mut r);
    (m, sigma, mu, a)
}

proptest! {
    #![proptest_config(proptest_config(40, 2021))]

    /// (14) solved as a conic program equals the closed form (17) within
    /// 1e-6 relative: the closed form is the exact minimum of a linear
    /// function over an ellipsoid, and clarabel runs at 1e-10 tolerances,
    /// so the two must agree to far better than the 1e-6 asked.
    #[test]
    fn conic_solve_of_14_equals_closed_form_17(seed in any::<u64>(), d in 1usize..16, rows in 1usize..5) {
        let (m, sigma, mu, a) = instance(seed, d, rows);
        let closed = closed_form_bound(&m, &sigma, &mu, a).unwrap();
        let conic = socp_bound(&m, &sigma, &mu, a).unwrap();
        prop_assert_eq!(conic.len(), rows, "one program per row of M");
        for (l, row) in conic.iter().enumerate() {
            prop_assert!(row.status.is_solved(), "row {l}: {:?}", row.status);
            prop_assert!((row.b - closed[l]).abs() <= 1e-6 * closed[l].abs().max(1.0),
                "row {l}: conic {} vs closed {}", row.b, closed[l]);
            // The minimiser lies on the ellipsoid's boundary: Y = α.
            let dev = &row.Xi - &mu;
            let y = dev.dot(&sigma.clone().cholesky().unwrap().solve(&dev));
            prop_assert!((y - a).abs() <= 1e-5 * a, "Y = {y}, alpha = {a}");
        }
    }
}

/// The same comparison at the paper's size, `(n + p) N_p = 60`, `α` from
/// (13) with `P = 0.999`.
#[test]
fn conic_and_closed_form_agree_at_the_paper_size() {
    let (m, sigma, mu, _) = instance(7, 60, 6);
    let a = alpha(60, 0.999).unwrap();
    let closed = closed_form_bound(&m, &sigma, &mu, a).unwrap();
    let conic = socp_bound(&m, &sigma, &mu, a).unwrap();
    assert_eq!(conic.len(), 6, "one program per row of M");
    for (l, row) in conic.iter().enumerate() {
        assert!(row.status.is_solved());
        assert_relative_eq!(row.b, closed[l], max_relative = 1e-6);
    }
}

/// (13) gives a level `α > 0`, and only such a level defines the ellipsoid
/// of (14): both routes refuse `α ∈ {−1, 0, ∞, NaN}` with a message naming
/// `alpha`, and accept the smallest positive normal number.
#[test]
fn both_routes_refuse_a_level_outside_0_inf() {
    let (m, sigma, mu, _) = instance(3, 2, 1);
    for a in [-1.0, 0.0, f64::INFINITY, f64::NAN] {
        let conic = socp_bound(&m, &sigma, &mu, a).unwrap_err().to_string();
        let closed = closed_form_bound(&m, &sigma, &mu, a)
            .unwrap_err()
            .to_string();
        for msg in [conic, closed] {
            assert!(
                msg.contains("alpha") && msg.contains("(0, ∞)"),
                "α = {a}: {msg}"
            );
        }
    }
    assert!(socp_bound(&m, &sigma, &mu, f64::MIN_POSITIVE).is_ok());
    assert!(closed_form_bound(&m, &sigma, &mu, f64::MIN_POSITIVE).is_ok());
}

/// A small system (`n = 2`, `p = 1`, `N_p = 3`) on which (15) can be
/// checked by brute force.
fn toy(seed: u64) -> Toy {
    let mut r = rng(seed);
    Toy {
        A_L: random_stable(&mut r, 2, 0.8),
        L: gaussian_matrix(&mut r, 2, 1),
        Sigma_delta: random_spd(&mut r, 2, 0.1),
        Sigma_gamma: random_spd(&mut r, 1, 0.5),
        Sigma_eps: random_spd(&mut r, 2, 0.1),
        N_p: 3,
    }
}

/// (15) equals the sample covariance of simulated Ξ within Monte Carlo
/// error. Each entry is compared in units of its Gaussian standard error;
/// 5 units over 81 entries has a false-alarm probability below 5e-5. The
/// same data reject the matrix without its cross block (the block is large,
/// `docs/errata.md#e4`), which shows that the test has the power to catch it.
#[test]
fn sigma_Xi_equals_the_sample_covariance_of_simulated_Xi() {
    let t = toy(11);
    let dm = disturbance(&t);
    let sigma = dm.sigma_Xi(&t.Sigma_eps).unwrap();
    let n_samples = 40_000;
    let zero = DVector::zeros(2);
    let samples = simulate_xi(&t, &zero, &zero, n_samples, 12);
    let (_, cov) = sample_moments(&samples);
    let z = max_covariance_z(&cov, &sigma, n_samples);
    assert!(z < 5.0, "largest standardised deviation {z}");

    let mut no_cross = sigma.clone();
    let (nN, pN) = dm.cross.shape();
    no_cross.view_mut((0, nN), (nN, pN)).fill(0.0);
    no_cross.view_mut((nN, 0), (pN, nN)).fill(0.0);
    assert!(max_covariance_z(&cov, &no_cross, n_samples) > 20.0);
}

/// `μ_Ξ = [F_ε μ_ε + G_δ^ε μ_Δ; 0]` equals the sample mean, within 5
/// standard errors per entry.
#[test]
fn mu_Xi_equals_the_sample_mean_of_simulated_Xi() {
    let t = toy(21);
    let dm = disturbance(&t);
    let (mu_eps, mu_delta) = (
        DVector::from_vec(vec![0.3, -0.2]),
        DVector::from_vec(vec![0.5, 1.0]),
    );
    let mu = dm
        .mu_Xi(&mu_eps, &constant_mu_Delta(&mu_delta, t.N_p))
        .unwrap();
    let sigma = dm.sigma_Xi(&t.Sigma_eps).unwrap();
    let n_samples = 20_000;
    let (mean, _) = sample_moments(&simulate_xi(&t, &mu_eps, &mu_delta, n_samples, 22));
    for i in 0..mu.len() {
        let se = (sigma[(i, i)] / n_samples as f64).sqrt();
        assert!(
            (mean[i] - mu[i]).abs() < 5.0 * se,
            "entry {i}: {} vs {}",
            mean[i],
            mu[i]
        );
    }
    assert!(mu.rows(6, 3).iter().all(|v| *v == 0.0), "μ_Γ = 0");
}

proptest! {
    #![proptest_config(proptest_config(32, 2022))]

    /// Proposition 2 on random systems: the conclusion `Σ_Ξ ≻ 0` holds
    /// (certified), the Schur complement equals the proof's
    /// `F_ε Σ_ε F_εᵀ + G_δ^ε Σ_Δ G_δ^{εᵀ} + G_γ^ε Σ_{Γ,1} G_γ^{εᵀ}` with
    /// `Σ_{Γ,1} = blkdiag(Σ_γ, 0_{p(N_p−1)})`, and the proof's intermediate
    /// claim `T Σ_Δ + Σ_Δ Tᵀ ⪰ 0` is false (`docs/errata.md#e3`).
    #[test]
    fn proposition_2_conclusion_holds_while_its_intermediate_claim_fails(
        seed in any::<u64>(), n in 1usize..5, p in 1usize..3, n_p in 2usize..8,
    ) {
        let mut r = rng(seed);
        let A_L = random_stable(&mut r, n, 0.9);
        let L = gaussian_matrix(&mut r, n, p);
        let Sigma_delta = random_spd(&mut r, n, 0.01);
        let Sigma_gamma = random_spd(&mut r, p, 0.01);
        let Sigma_eps = random_spd(&mut r, n, 0.01);
        let pred = ErrorPrediction::new(&A_L, &L, n_p).unwrap();
        let noise = StackedNoise::new(&Sigma_delta, &Sigma_gamma, n_p).unwrap();
        let dm = DisturbanceModel::new(pred.clone(), noise.clone()).unwrap();
        let sigma = dm.sigma_Xi(&Sigma_eps).unwrap();
        prop_assert!(certify_sigma_Xi(&sigma).is_ok());

        let s = schur_complement(&sigma, n * n_p).unwrap();
        let (Fe, Gd, Gg) = (&pred.F_eps, &pred.G_delta_eps, &pred.G_gamma_eps);
        let proof = Fe * &Sigma_eps * Fe.transpose()
            + Gd * &noise.Sigma_Delta * Gd.transpose()
            + Gg * sigma_Gamma_1(&Sigma_gamma, n_p) * Gg.transpose();
        let scale = proof.amax();
        prop_assert!((&s - &proof).amax() <= 1e-9 * scale, "Schur complement differs from the proof's S(k)");

        let cross = proof_cross_term(Gd, &noise.Sigma_Delta).unwrap();
        prop_assert!(cross.trace().abs() <= 1e-12 * cross.amax().max(1.0));
        let min_eig = cross.symmetric_eigenvalues().min();
        prop_assert!(min_eig < -1e-8 * cross.amax(), "cross term is PSD: min eig {min_eig}");
    }
}
