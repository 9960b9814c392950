//! The stacked predictions (7) and (8) against step-by-step runs of (5) and
//! (4): the test that catches an index shift, a transposed block or a
//! wrong power in the Toeplitz matrices (9).

use crate::common::*;
use approx::assert_relative_eq;
use ccmpc::eq01_continuous_model::{ContinuousModel, StateLayout};
use ccmpc::eq02_discretisation::DiscreteModel;
use ccmpc::eq03_observer::{LqeWeights, Observer};
use ccmpc::eq04_error_dynamics::error_step;
use ccmpc::eq05_estimate_dynamics::{estimate_step, estimate_step_feedforward};
use ccmpc::eq07_prediction::{feedforward_matrix, EstimatePrediction};
use ccmpc::eq08_error_prediction::ErrorPrediction;
use nalgebra::DVector;
use proptest::prelude::*;

/// A random controllable/observable continuous model with `n = n1 + n2 + 2`
/// states, discretised at `T_s`, with its steady-state LQE predictor.
fn random_agent(
    seed: u64,
    n1: usize,
    n2: usize,
    m: usize,
    p: usize,
) -> Option<(DiscreteModel, Observer)> {
    let mut r = rng(seed);
    let n = n1 + n2 + 2;
    let A_C = gaussian_matrix(&mut r, n, n) * 0.5;
    let B_C = gaussian_matrix(&mut r, n, m);
    let C = gaussian_matrix(&mut r, p, n);
    let cont = ContinuousModel::new(A_C, B_C, C, StateLayout::new(n1, n2)).ok()?;
    let model = DiscreteModel::from_continuous(&cont, 0.1).ok()?;
    let w = LqeWeights {
        Q: random_spd(&mut r, n, 0.1),
        R: random_spd(&mut r, p, 0.1),
    };
    let obs = Observer::steady_state_lqe(&model, &w).ok()?;
    Some((model, obs))
}

/// Runs (5) and (4) step by step and compares with (7) and (8), for
/// `N_p` steps of random `U`, `E`, `Γ`, `Δ`.
/// A random start `x̂(k)` and stacked `U`, `E`, `Γ` for `N_p` steps.
fn draws(
    r: &mut rand_chacha::ChaCha8Rng,
    model: &DiscreteModel,
    N_p: usize,
) -> (DVector<f64>, DVector<f64>, DVector<f64>, DVector<f64>) {
    let (n, m, p) = (model.n(), model.m(), model.p());
    (
        gaussian_vector(r, n),
        gaussian_vector(r, m * N_p),
        gaussian_vector(r, n * N_p),
        gaussian_vector(r, p * N_p),
    )
}

fn check(model: &DiscreteModel, obs: &Observer, N_p: usize, seed: u64) {
    let (n, m, p) = (model.n(), model.m(), model.p());
    let mut r = rng(seed);
    let (x0, U, E, Gamma) = draws(&mut r, model, N_p);
    let Delta = gaussian_vector(&mut r, n * N_p);
    let eps0 = gaussian_vector(&mut r, n);

    // (5) step by step: x̂(k+l+1) from u(k+l), ε(k+l), γ(k+l).
    let stacked = EstimatePrediction::new(model.A(), model.B(), model.C(), obs.L(), N_p)
        .unwrap()
        .predict(&x0, &U, &E, &Gamma)
        .unwrap();
    let mut x = x0.clone();
    for l in 0..N_p {
        x = estimate_step(
            model,
            obs,
            &x,
            &U.rows(l * m, m).into_owned(),
            &E.rows(l * n, n).into_owned(),
            &Gamma.rows(l * p, p).into_owned(),
        )
        .unwrap();
        let scale = 1.0 + x.amax();
        assert_relative_eq!(
            stacked.rows(l * n, n).into_owned(),
            x,
            epsilon = 1e-10 * scale
        );
    }

    // (4) step by step: ε(k+l+1) from δ(k+l), γ(k+l).
    let stacked = ErrorPrediction::new(obs.A_L(), obs.L(), N_p)
        .unwrap()
        .predict(&eps0, &Delta, &Gamma)
        .unwrap();
    let mut e: DVector<f64> = eps0;
    for l in 0..N_p {
        e = error_step(
            obs,
            &e,
            &Delta.rows(l * n, n).into_owned(),
            &Gamma.rows(l * p, p).into_owned(),
        )
        .unwrap();
        let scale = 1.0 + e.amax();
        assert_relative_eq!(
            stacked.rows(l * n, n).into_owned(),
            e,
            epsilon = 1e-10 * scale
        );
    }
}

/// Extension beyond the paper (`feedforward`): the stacked prediction (7)
/// plus `G_δ M_Δ`, `M_Δ = 1_{N_p} ⊗ μ_δ`, against a step-by-step run of
/// the estimate dynamics with the mean in the observer, for random `U`,
/// `E`, `Γ` and `μ_δ`. The paper's (7) alone misses the run by the
/// accumulated mean, which the last assertion checks (the test would
/// notice a dropped term).
fn check_feedforward(model: &DiscreteModel, obs: &Observer, N_p: usize, seed: u64) {
    let (n, m, p) = (model.n(), model.m(), model.p());
    let mut r = rng(seed);
    let (x0, U, E, Gamma) = draws(&mut r, model, N_p);
    let mu_delta = gaussian_vector(&mut r, n);
    let paper = EstimatePrediction::new(model.A(), model.B(), model.C(), obs.L(), N_p)
        .unwrap()
        .predict(&x0, &U, &E, &Gamma)
        .unwrap();
    let M_Delta = DVector::from_iterator(n * N_p, (0..n * N_p).map(|i| mu_delta[i % n]));
    let stacked = &paper + feedforward_matrix(model.A(), N_p).unwrap() * M_Delta;
    let mut x = x0;
    for l in 0..N_p {
        x = estimate_step_feedforward(
            model,
            obs,
            &x,
            &U.rows(l * m, m).into_owned(),
            &E.rows(l * n, n).into_owned(),
            &Gamma.rows(l * p, p).into_owned(),
            &mu_delta,
        )
        .unwrap();
        let scale = 1.0 + x.amax();
        assert_relative_eq!(
            stacked.rows(l * n, n).into_owned(),
            x,
            epsilon = 1e-10 * scale
        );
    }
    // After the first step the paper's prediction is off by at least μ_δ.
    let last = (N_p - 1) * n;
    assert!((paper.rows(last, n) - &x).amax() > 1e-6 * mu_delta.amax());
}

#[test]
fn section_4_model_predictions_equal_step_by_step_runs() {
    let model = DiscreteModel::paper_model_18(0.2).unwrap();
    let obs = Observer::steady_state_lqe(&model, &LqeWeights::paper_prediction()).unwrap();
    for seed in 0..5 {
        check(&model, &obs, 10, seed);
        check_feedforward(&model, &obs, 10, seed);
    }
}

proptest! {
    #![proptest_config(proptest_config(48, 2021))]

    /// Random sizes (`n ≤ 7`, `m, p ≤ 3`, `N_p ≤ 15`) and data.
    #[test]
    fn random_model_predictions_equal_step_by_step_runs(
        seed in any::<u64>(), n1 in 0usize..3, n2 in 0usize..3, m in 1usize..4, p in 1usize..4, n_p in 1usize..16,
    ) {
        // Random models are controllable and observable almost surely; a
        // draw the constructors refuse is skipped, not passed.
        let agent = random_agent(seed, n1, n2, m, p);
        prop_assume!(agent.is_some());
        let (model, obs) = agent.unwrap();
        check(&model, &obs, n_p, seed ^ 0x5eed);
        check_feedforward(&model, &obs, n_p, seed ^ 0xfeed);
    }
}
