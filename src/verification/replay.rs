//! Open-loop replay of a plan `U*` through (4)–(5), and the cell coverage
//! it measures.

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use crate::eq02_discretisation::DiscreteModel;
use crate::eq03_observer::Observer;
use crate::eq12_cell_constraint::extend_cell;
use crate::linalg::{check_finite, check_finite_vec, check_vec_len, InputError};
use crate::plant::Plant;
use crate::prop1_error_covariance::ErrorMoments;

use super::statistics::{BinomialCount, Gaussian};
use super::VerificationError;

/// The prediction model (4)–(5) of one agent, to replay a plan open loop.
#[derive(Debug, Clone)]
pub struct PlanReplay {
    model: DiscreteModel,
    observer: Observer,
    delta: Gaussian,
    gamma: Gaussian,
}

/// One plan to replay: the state at step `k` and the controller's plan.
#[derive(Debug, Clone, Copy)]
pub struct ReplayInput<'a> {
    /// The estimate `x̂(k)` (`n`).
    pub x_hat: &'a DVector<f64>,
    /// The plan `U*(k)` (`m N_p`).
    pub U: &'a DVector<f64>,
    /// The planar cell `H_{i,W}` (`s × 2`) the plan was made for.
    pub H_W: &'a DMatrix<f64>,
    /// Its right-hand side `θ_i` (`s`).
    pub theta: &'a DVector<f64>,
    /// The moments `Σ_ε(k)`, `μ_ε(k)` of `ε(k)` (not `ε(k−1)`).
    pub eps: &'a ErrorMoments,
    /// The known mean `μ_δ` of `δ` over the horizon (`n`).
    pub mu_delta: &'a DVector<f64>,
}

/// What a replay measured.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanCoverage {
    /// Entry `l − 1`: draws with `x̂(k+l) ∈ V_{i,x}(k)`, `l = 1 … N_p`.
    pub estimate_per_step: Vec<BinomialCount>,
    /// Draws with every `x̂(k+l)` in the cell, the event (10b) promises
    /// with probability at least `P`.
    pub estimate_joint: BinomialCount,
    /// Entry `l − 1`: draws with the true `x(k+l) = x̂(k+l) + ε(k+l)` in the
    /// cell.
    pub true_per_step: Vec<BinomialCount>,
    /// Draws with every true `x(k+l)` in the cell.
    pub true_joint: BinomialCount,
    /// Sample mean of `h_j x̂(k+l)`, row `(l − 1) s + j` (the order of
    /// [`crate::controller::StepReport::tightening`]).
    pub row_mean: DVector<f64>,
    /// Sample standard deviation of `h_j x̂(k+l)`, same order.
    pub row_std: DVector<f64>,
}

impl PlanReplay {
    /// Builds the replay model of `plant`: `A`, `B`, `C`, the observer's
    /// `L`, `A_L`, and the noise laws `δ ∼ N(μ_δ, Σ_δ)`, `γ ∼ N(0, Σ_γ)`.
    ///
    /// # Errors
    /// [`VerificationError::Input`] if a covariance has no Cholesky factor
    /// (never for a plant [`Plant::new`] accepted).
    pub fn new(plant: &Plant) -> Result<Self, VerificationError> {
        let model = plant.model();
        let (n, p) = (model.n(), model.p());
        Ok(Self {
            model: model.clone(),
            observer: plant.observer().clone(),
            delta: Gaussian::new(DVector::zeros(n), plant.Sigma_delta())?,
            gamma: Gaussian::new(DVector::zeros(p), plant.Sigma_gamma())?,
        })
    }

    /// Replays `input.U` open loop over `samples` noise draws, counting how
    /// often the predicted estimates (and the true states) stay in the cell.
    ///
    /// Each draw starts from `ε(k) ∼ N(μ_ε(k), Σ_ε(k))` and runs, for
    /// `l = 0 … N_p − 1`, the estimate (5) and the error (4),
    ///
    /// $$ \hat x(k+l+1) = A \hat x(k+l) + B u(k+l) + L C \varepsilon(k+l) + L \gamma(k+l), $$
    /// $$ \varepsilon(k+l+1) = A_L \varepsilon(k+l) + \delta(k+l) - L \gamma(k+l), $$
    ///
    /// with `γ, δ` drawn independently each step. None of the controller's
    /// stacked matrices (7)–(9), (15)–(17) is used, so the replay checks them.
    ///
    /// # Errors
    /// [`VerificationError::Input`] for mismatched lengths (`U` needs
    /// `m N_p` entries, `N_p ≥ 1`), non-finite entries, or a `Σ_ε(k)` not
    /// certified positive definite; [`VerificationError::NoSamples`] for
    /// `samples = 0`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use rand::SeedableRng;
    /// use ccmpc::setup::PositionSetup;
    /// use ccmpc::prop1_error_covariance::ErrorMoments;
    /// use ccmpc::verification::{PlanReplay, ReplayInput};
    /// let s = PositionSetup::paper_prediction().unwrap();
    /// let replay = PlanReplay::new(&s.plant).unwrap();
    /// // Hover at the centre of the quadrant [0, 10]² with a zero plan.
    /// let H_W = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
    /// let theta = DVector::from_vec(vec![10.0, 0.0, 10.0, 0.0]);
    /// let eps = s.plant.initial_moments().unwrap();
    /// let input = ReplayInput {
    ///     x_hat: &DVector::from_vec(vec![5.0, 0.0, 5.0, 0.0]),
    ///     U: &DVector::zeros(20),
    ///     H_W: &H_W,
    ///     theta: &theta,
    ///     eps: &eps,
    ///     mu_delta: &DVector::zeros(4),
    /// };
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    /// let cov = replay.coverage(&input, 200, &mut rng).unwrap();
    /// assert_eq!(cov.estimate_joint.hits, 200);
    /// assert_eq!(cov.estimate_per_step.len(), 10);
    /// ```
    pub fn coverage(
        &self,
        input: &ReplayInput<'_>,
        samples: usize,
        rng: &mut impl Rng,
    ) -> Result<PlanCoverage, VerificationError> {
        let (n, m) = (self.model.n(), self.model.m());
        check_vec_len("x_hat", input.x_hat, n)?;
        check_finite_vec("x_hat", input.x_hat)?;
        check_finite_vec("U", input.U)?;
        let N_p = input.U.len() / m;
        if N_p == 0 || input.U.len() != m * N_p {
            return Err(InputError::Shape {
                name: "U".to_owned(),
                rows: input.U.len(),
                cols: 1,
                expected_rows: m * N_p.max(1),
                expected_cols: 1,
            }
            .into());
        }
        check_vec_len("theta", input.theta, input.H_W.nrows())?;
        check_finite("H_W", input.H_W)?;
        check_finite_vec("theta", input.theta)?;
        check_vec_len("mu_delta", input.mu_delta, n)?;
        check_finite_vec("mu_delta", input.mu_delta)?;
        check_vec_len("mu_eps", input.eps.mu_eps(), n)?;
        let H = extend_cell(input.H_W, self.model.layout())?;
        let s = H.nrows();
        let eps_law = Gaussian::new(input.eps.mu_eps().clone(), input.eps.Sigma_eps())?;
        if samples == 0 {
            return Err(VerificationError::NoSamples {
                what: "PlanReplay::coverage".to_owned(),
            });
        }
        let (A, B, C) = (self.model.A(), self.model.B(), self.model.C());
        let (L, A_L) = (self.observer.L(), self.observer.A_L());
        let LC = L * C;
        let inside = |h: &DVector<f64>| (0..s).all(|j| h[j] <= input.theta[j]);
        let mut estimate_per_step = vec![BinomialCount::default(); N_p];
        let mut true_per_step = vec![BinomialCount::default(); N_p];
        let mut estimate_joint = BinomialCount::default();
        let mut true_joint = BinomialCount::default();
        let mut sum: DVector<f64> = DVector::zeros(s * N_p);
        let mut sum_sq: DVector<f64> = DVector::zeros(s * N_p);
        for _ in 0..samples {
            let mut x_hat = input.x_hat.clone();
            let mut eps = eps_law.sample(rng);
            let (mut all_est, mut all_true) = (true, true);
            for l in 0..N_p {
                let u = input.U.rows(l * m, m);
                let gamma = self.gamma.sample(rng);
                let delta = self.delta.sample(rng) + input.mu_delta;
                let x_next = A * &x_hat + B * u + &LC * &eps + L * &gamma;
                eps = A_L * &eps + delta - L * &gamma;
                x_hat = x_next;
                let h_est = &H * &x_hat;
                let h_true = &H * (&x_hat + &eps);
                let (in_est, in_true) = (inside(&h_est), inside(&h_true));
                estimate_per_step[l].record(in_est);
                true_per_step[l].record(in_true);
                all_est &= in_est;
                all_true &= in_true;
                for j in 0..s {
                    sum[l * s + j] += h_est[j];
                    sum_sq[l * s + j] += h_est[j] * h_est[j];
                }
            }
            estimate_joint.record(all_est);
            true_joint.record(all_true);
        }
        let N = samples as f64;
        let row_mean: DVector<f64> = &sum / N;
        let row_std = DVector::from_fn(s * N_p, |r, _| {
            if samples > 1 {
                ((sum_sq[r] - N * row_mean[r] * row_mean[r]) / (N - 1.0))
                    .max(0.0)
                    .sqrt()
            } else {
                0.0
            }
        });
        Ok(PlanCoverage {
            estimate_per_step,
            estimate_joint,
            true_per_step,
            true_joint,
            row_mean,
            row_std,
        })
    }
}
