//! The constant data of the recursive safeguard: the feedback `K`, the
//! deviation's stationary covariance, the row and input back-offs, and the
//! terminal constraint eliminated from the decision.

use nalgebra::{DMatrix, DVector};

use super::{NominalState, SafeguardError};
use crate::deployment::Plant;
use crate::eq01_continuous_model::StateLayout;
use crate::eq07_prediction::EstimatePrediction;
use crate::ext_offset_free::DisturbancePolicy;
use crate::linalg::dare::{predictor_gain, solve_filter_dare};
use crate::linalg::stein::solve_stein;
use crate::linalg::{cholesky_certificate, symmetrize};

/// Relative tolerance of the checks of [`SafeguardModel::new`]: the rank of
/// the terminal map, the rest equilibrium `A e_pos = e_pos`, and
/// `Σ_ζ(0) ⪯ Σ_∞`.
pub const SAFEGUARD_CHECK_REL: f64 = 1e-9;

/// What the recursive safeguard computes once per controller
/// ([`crate::ext_safeguard`], `docs/safety.md#the-formulation`).
///
/// - `K`: the LQR gain of `(A, B)` with the controller's per-step weights
///   `Q_step`, `R_step` (the control DARE, solved as the filter DARE of
///   `(Aᵀ, Bᵀ)`), so `A_K = A + B K` is stable;
/// - `M = [[A_K, L C], [0, A_L]]`, the dynamics of the zero-mean part of
///   `ζ = (e, ε)`, `e = x̂ − z` the deviation of the estimate from the
///   nominal state and `ε` the estimation error, driven by
///   `w = (L γ, δ − μ_δ − L γ)` of covariance `W`;
/// - under `disturbance = "estimated"`, on the augmented plant's physical
///   states only (`docs/safety.md#under-estimated`): `K = [K_x, 0]`, and
///   `ζ = (e_x, ε)` with the term `−B_d ε_d` in `e_x`'s row of `M`;
/// - `Σ_∞ = M Σ_∞ Mᵀ + W` (a Stein equation), which bounds the covariance of
///   `ζ(t)` at every `t` because `Σ_ζ(0) = blkdiag(0, Σ_ε(0)) ⪯ Σ_∞` is
///   checked here;
/// - `P̄`, the position block of the covariance of `e + ε` (the true
///   position's deviation from the nominal one), its largest eigenvalue
///   `σ̄²`, and `σ_u`, the standard deviation of each entry of `K e`;
/// - the terminal constraint "at rest at the end of the horizon"
///   (`T V = −T_F z`, the non-position states of `z(k + N_p)` zero),
///   eliminated: `V = S z + N w`, `w` the free inputs, `T N = 0` and
///   `T S = −T_F` (by pivoted elimination: [`SafeguardModel::N`]), and the
///   reduced Hessian `Nᵀ P N`.
#[derive(Debug, Clone)]
pub struct SafeguardModel {
    /// `K` (`m × n`).
    pub K: DMatrix<f64>,
    /// `A_K = A + B K`.
    pub A_K: DMatrix<f64>,
    /// `L C` of the controller's observer.
    pub LC: DMatrix<f64>,
    /// `A_L = A − L C`.
    pub A_L: DMatrix<f64>,
    /// `Σ_∞` (`(n − n_d + n)²`), the stationary covariance of `(e_x, ε)`
    /// (`e_x = e` without disturbance states).
    pub Sigma: DMatrix<f64>,
    /// `P̄`, the `2 × 2` covariance of the position of `e + ε`.
    pub P_pos: [[f64; 2]; 2],
    /// `σ̄ = √λ_max(P̄)`, m.
    pub sigma_bar: f64,
    /// `σ_u`: the standard deviation of each entry of `K e` (`m`).
    pub sigma_u: DVector<f64>,
    /// `S` (`m N_p × n`): the inputs that bring `z` to rest with the free
    /// inputs at 0 (`T S = −T_F`), nonzero on the `n − 2` pivot inputs only.
    pub S: DMatrix<f64>,
    /// `N` (`m N_p × r`, `r = m N_p − (n − 2)`): a basis of the inputs
    /// that leave the terminal state unchanged (`T N = 0`), the identity on
    /// the free inputs and dense on the pivot inputs only.
    pub N: DMatrix<f64>,
    /// `Nᵀ P N`, the reduced Hessian of (11).
    pub P_reduced: DMatrix<f64>,
    /// Positions of `F + G_u S` (`2 N_p × n`): the free response of the
    /// nominal positions with the particular input.
    pub F_pos: DMatrix<f64>,
    /// Positions of `G_u N` (`2 N_p × r`).
    pub G_pos: DMatrix<f64>,
    /// Its transpose (`r × 2 N_p`), whose columns the step reads.
    pub G_pos_t: DMatrix<f64>,
    /// `n_d`: the disturbance states of the augmented plant under
    /// `estimated` (its last `n_d` states), 0 otherwise.
    pub disturbance_states: usize,
    /// `Φ⁻¹ [B_d; 0]` (`n × n_d`, empty without disturbance states): the
    /// mean `μ_d` that a disturbance estimate `d̂` stands for, whose
    /// `μ_δ = Φ μ_d` is `B_d d̂` on the physical states and 0 on `d`.
    pub estimate_mean: DMatrix<f64>,
    layout: StateLayout,
}

impl SafeguardModel {
    /// The safeguard's data for `plant`, the prediction `prediction` of the
    /// controller, its Hessian `P` of (11), its weights and policy.
    ///
    /// # Errors
    /// [`SafeguardError`]: `disturbance = "estimated"` on a plant without
    /// disturbance states, a model whose rest states are not an equilibrium with zero
    /// input or whose terminal map has not full rank, an LQR or Stein
    /// equation without a stabilising solution, or an initial error
    /// covariance `Σ_ε(0)` above the stationary one.
    pub fn new(
        plant: &Plant,
        prediction: &EstimatePrediction,
        P: &DMatrix<f64>,
        weights: (&DMatrix<f64>, &DMatrix<f64>),
        disturbance: DisturbancePolicy,
    ) -> Result<Self, SafeguardError> {
        let model = plant.model();
        let (A, B, C) = (model.A(), model.B(), model.C());
        let (n, m) = (model.n(), model.m());
        let layout = model.layout();
        let N_p = prediction.N_p;
        let (ix, iy) = (layout.x_index(), layout.y_index());
        // Under `estimated`, the trailing disturbance states: the feedback
        // and the deviation live on the others (`docs/safety.md#under-estimated`).
        let n_d = if disturbance == DisturbancePolicy::Estimated {
            let n_d = disturbance_states(A, B);
            if n_d == 0 || ix >= n - n_d || iy >= n - n_d {
                return Err(SafeguardError::Unsupported {
                    what: "disturbance = \"estimated\" on a plant without disturbance states (expected the augmented plant of ext_offset_free::augmented_setup, whose last states d hold constant and no input reaches)".to_owned(),
                });
            }
            // The truth is taken with its disturbance mean in δ (its d is
            // 0), which needs an output that d does not enter.
            if C.columns(n - n_d, n_d).iter().any(|v| *v != 0.0) {
                return Err(SafeguardError::Unsupported {
                    what: "disturbance = \"estimated\" with a disturbance model whose C_d is not 0 (the disturbance must enter the states, as ext_offset_free::planar_acceleration's does, not the output)".to_owned(),
                });
            }
            n_d
        } else {
            0
        };
        let n_x = n - n_d;
        // Rest at any position is an equilibrium with zero input.
        for (name, i) in [("x", ix), ("y", iy)] {
            let mut e = DVector::zeros(n);
            e[i] = 1.0;
            let residual = (A * &e - &e).amax();
            if residual > SAFEGUARD_CHECK_REL * A.amax().max(1.0) {
                return Err(SafeguardError::NoRest {
                    coordinate: name,
                    residual,
                });
            }
        }
        // K by the control DARE of the physical states, the filter DARE of
        // (A_xᵀ, B_xᵀ); 0 on the disturbance states.
        let (Q_step, R_step) = weights;
        let A_x = A.view((0, 0), (n_x, n_x)).into_owned();
        let B_x = B.rows(0, n_x).into_owned();
        let Q_x = Q_step.view((0, 0), (n_x, n_x)).into_owned();
        let (At, Bt) = (A_x.transpose(), B_x.transpose());
        let dare = solve_filter_dare(&At, &Bt, &Q_x, R_step)
            .map_err(|e| SafeguardError::Lqr(e.to_string()))?;
        let gain = predictor_gain(&At, &Bt, R_step, &dare.P)
            .map_err(|e| SafeguardError::Lqr(e.to_string()))?;
        let K_x = -gain.transpose();
        let mut K = DMatrix::zeros(m, n);
        K.columns_mut(0, n_x).copy_from(&K_x);
        let A_K = A + B * &K;
        let observer = plant.observer();
        let (L, A_L) = (observer.L(), observer.A_L().clone());
        let LC = L * C;
        // ζ⁺ = M ζ + w, ζ = (e_x, ε): e_x⁺ = A_Kx e_x + (L C)_x ε + B_d e_d +
        // L_x γ with e_d = −ε_d (the estimate's d̂ is both the deviation's
        // and, negated, the error's disturbance part).
        let nz = n_x + n;
        let mut M = DMatrix::zeros(nz, nz);
        M.view_mut((0, 0), (n_x, n_x))
            .copy_from(&A_K.view((0, 0), (n_x, n_x)));
        M.view_mut((0, n_x), (n_x, n)).copy_from(&LC.rows(0, n_x));
        if n_d > 0 {
            let mut c = M.view_mut((0, n_x + n_x), (n_x, n_d));
            c -= A.view((0, n_x), (n_x, n_d));
        }
        M.view_mut((n_x, n_x), (n, n)).copy_from(&A_L);
        let LSL = L * plant.Sigma_gamma() * L.transpose();
        let mut W = DMatrix::zeros(nz, nz);
        W.view_mut((0, 0), (n_x, n_x))
            .copy_from(&LSL.view((0, 0), (n_x, n_x)));
        W.view_mut((0, n_x), (n_x, n))
            .copy_from(&(-LSL.rows(0, n_x)));
        W.view_mut((n_x, 0), (n, n_x))
            .copy_from(&(-LSL.columns(0, n_x)));
        W.view_mut((n_x, n_x), (n, n))
            .copy_from(&(plant.Sigma_delta() + &LSL));
        let W = symmetrize(&W);
        let Sigma = solve_stein(&M, &W).map_err(|e| SafeguardError::Covariance(e.to_string()))?;
        // Σ_ζ(0) = blkdiag(0, Σ_ε(0)) ⪯ Σ_∞, so Σ_ζ(t) ⪯ Σ_∞ for all t.
        let moments = plant
            .initial_moments()
            .map_err(|e| SafeguardError::Covariance(e.to_string()))?;
        let mut gap = Sigma.clone();
        let mut g = gap.view_mut((n_x, n_x), (n, n));
        g -= moments.Sigma_eps();
        let gap = symmetrize(&gap);
        let min_eig = gap.symmetric_eigenvalues().min();
        if min_eig < -SAFEGUARD_CHECK_REL * Sigma.amax() {
            return Err(SafeguardError::InitialCovariance {
                min_eigenvalue: min_eig,
            });
        }
        // Cov(e_x + ε_x) = J Σ Jᵀ, J = [I, I 0].
        let mut J = DMatrix::zeros(n_x, nz);
        J.view_mut((0, 0), (n_x, n_x)).fill_with_identity();
        J.view_mut((0, n_x), (n_x, n_x)).fill_with_identity();
        let cov_true = symmetrize(&(&J * &Sigma * J.transpose()));
        let P_pos = [
            [cov_true[(ix, ix)], cov_true[(ix, iy)]],
            [cov_true[(iy, ix)], cov_true[(iy, iy)]],
        ];
        let sigma_bar = largest_eigenvalue_2x2(&P_pos).max(0.0).sqrt();
        let Sigma_e = Sigma.view((0, 0), (n_x, n_x)).into_owned();
        let cov_u = symmetrize(&(&K_x * Sigma_e * K_x.transpose()));
        let sigma_u = DVector::from_iterator(m, (0..m).map(|j| cov_u[(j, j)].max(0.0).sqrt()));
        // Terminal: the non-position states of z(k + N_p) are zero (the
        // disturbance states of z are 0 throughout).
        let rest: Vec<usize> = (0..n_x).filter(|&i| i != ix && i != iy).collect();
        let last = (N_p - 1) * n;
        let T = DMatrix::from_fn(rest.len(), m * N_p, |r, c| {
            prediction.G_u[(last + rest[r], c)]
        });
        let T_F = DMatrix::from_fn(rest.len(), n, |r, c| prediction.F[(last + rest[r], c)]);
        let (S, N) = terminal_elimination(&T, &T_F)?;
        let P_reduced = symmetrize(&(N.transpose() * P * &N));
        cholesky_certificate("N^T P N", &P_reduced)
            .map_err(|e| SafeguardError::Covariance(e.to_string()))?;
        let F_full = &prediction.F + &prediction.G_u * &S;
        let G_full = &prediction.G_u * &N;
        let pos_rows = |Mx: &DMatrix<f64>| {
            DMatrix::from_fn(2 * N_p, Mx.ncols(), |r, c| {
                let (l, axis) = (r / 2, r % 2);
                Mx[(l * n + if axis == 0 { ix } else { iy }, c)]
            })
        };
        let G_pos = pos_rows(&G_full);
        let estimate_mean = if n_d == 0 {
            DMatrix::zeros(n, 0)
        } else {
            let mut B_d = DMatrix::zeros(n, n_d);
            B_d.rows_mut(0, n_x)
                .copy_from(&A.view((0, n_x), (n_x, n_d)));
            model
                .Phi()
                .clone()
                .lu()
                .solve(&B_d)
                .ok_or_else(|| SafeguardError::Unsupported {
                    what: "disturbance = \"estimated\" with a singular Φ".to_owned(),
                })?
        };
        Ok(Self {
            F_pos: pos_rows(&F_full),
            G_pos_t: G_pos.transpose(),
            G_pos,
            K,
            A_K,
            LC,
            A_L,
            Sigma,
            P_pos,
            sigma_bar,
            sigma_u,
            S,
            N,
            P_reduced,
            disturbance_states: n_d,
            estimate_mean,
            layout,
        })
    }

    /// The nominal state of an agent whose estimate is `x_hat` when the
    /// safeguard starts (or restarts after a failed back end, carrying the
    /// estimation error's mean `bias`): `z = x̂` with its disturbance states
    /// 0, `μ_e = 0` and `b` the given bias or 0, with the disturbance means
    /// of [`SafeguardModel::certain`]. Without disturbance states it is
    /// [`NominalState::start`] with the bias carried.
    #[must_use]
    pub fn start(&self, x_hat: &DVector<f64>, bias: Option<&DVector<f64>>) -> NominalState {
        let mut state = NominalState::start(x_hat);
        if let Some(b) = bias {
            state.bias.copy_from(b);
        }
        state.z = self.without_disturbance(state.z);
        self.certain(state, x_hat)
    }

    /// `state` for a step from the estimate `x_hat` under `estimated`: the
    /// means of the disturbance parts set from the estimate's `d̂`
    /// (`b_d = −d̂`, `μ_{e,d} = d̂`), as [`SafeguardModel::step_mean`] takes
    /// `d̂` for the mean (certainty equivalence); `state` itself without
    /// disturbance states.
    #[must_use]
    pub fn certain(&self, mut state: NominalState, x_hat: &DVector<f64>) -> NominalState {
        let n = x_hat.len();
        if state.z.len() != n || state.bias.len() != n || state.mu_e.len() != n {
            return state;
        }
        for i in n.saturating_sub(self.disturbance_states)..n {
            state.bias[i] = -x_hat[i];
            state.mu_e[i] = x_hat[i];
        }
        state
    }

    /// `x` with its disturbance states set to 0 (the nominal state has
    /// none); `x` itself without disturbance states.
    #[must_use]
    pub fn without_disturbance(&self, mut x: DVector<f64>) -> DVector<f64> {
        let n_x = x.len().saturating_sub(self.disturbance_states);
        x.rows_mut(n_x, x.len() - n_x).fill(0.0);
        x
    }

    /// The mean `μ_d` of the step under `estimated`: the given `mu_d` plus
    /// the one the estimate's disturbance part `d̂` stands for,
    /// `Φ⁻¹ [B_d; 0] d̂` ([`SafeguardModel::estimate_mean`]), so that the
    /// step takes `μ_δ = B_d d̂(k)` as known (certainty equivalence,
    /// `docs/safety.md#under-estimated`); `mu_d` itself under every other
    /// policy.
    #[must_use]
    pub fn step_mean(&self, x_hat: &DVector<f64>, mu_d: &DVector<f64>) -> DVector<f64> {
        let n_d = self.disturbance_states;
        if n_d == 0 || x_hat.len() != mu_d.len() || x_hat.len() < n_d {
            return mu_d.clone();
        }
        let d_hat = x_hat.rows(x_hat.len() - n_d, n_d);
        let mut out = mu_d.clone();
        out.gemv(1.0, &self.estimate_mean, &d_hat, 1.0);
        out
    }

    /// `√(hᵀ P̄ h)`, the standard deviation of a unit row `h` on the true
    /// position's deviation from the nominal one.
    #[must_use]
    pub fn row_sigma(&self, h: [f64; 2]) -> f64 {
        let p = &self.P_pos;
        let v = h[0] * (p[0][0] * h[0] + p[0][1] * h[1]) + h[1] * (p[1][0] * h[0] + p[1][1] * h[1]);
        v.max(0.0).sqrt()
    }

    /// The planar position of a state vector in the model's layout.
    #[must_use]
    pub fn position(&self, x: &DVector<f64>) -> [f64; 2] {
        [x[self.layout.x_index()], x[self.layout.y_index()]]
    }

    /// The model's state layout.
    #[must_use]
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// The number of reduced decision variables `r`.
    #[must_use]
    pub fn n_reduced(&self) -> usize {
        self.N.ncols()
    }
}

/// The number of trailing states that hold constant and that no input or
/// other state reaches: the last `k` rows of `A` are `[0, I_k]` and those
/// of `B` are 0, for the largest such `k < n − 1` (the disturbance states
/// of an augmented plant; 0 for a plant without them).
// Exact comparisons: the structure is exact, a disturbance state's rows
// are `[0, …, 1, …, 0]` and 0 as the matrix exponential of the augmented
// model gives them.
#[allow(clippy::float_cmp)]
fn disturbance_states(A: &DMatrix<f64>, B: &DMatrix<f64>) -> usize {
    let n = A.nrows();
    let constant = |r: usize| {
        B.row(r).iter().all(|v| *v == 0.0)
            && A.row(r)
                .iter()
                .enumerate()
                .all(|(c, v)| if c == r { *v == 1.0 } else { *v == 0.0 })
    };
    let mut k = 0;
    while k + 2 < n && constant(n - 1 - k) {
        k += 1;
    }
    k
}

/// The largest eigenvalue of a symmetric `2 × 2` matrix.
fn largest_eigenvalue_2x2(p: &[[f64; 2]; 2]) -> f64 {
    let (a, b, d) = (p[0][0], 0.5 * (p[0][1] + p[1][0]), p[1][1]);
    let mean = 0.5 * (a + d);
    mean + (0.25 * (a - d) * (a - d) + b * b).sqrt()
}

/// `S` and `N` of the terminal constraint `T V = −T_F z`, by elimination:
/// `rows` pivot inputs are chosen greedily (the column of `T` with the
/// largest norm once the chosen ones are projected out, so the pivot block
/// is well conditioned; the latest such input on ties), the others are
/// free; `V_piv = −T_piv⁻¹ (T_F z +
/// T_free V_free)`. So `N` is the identity on the free inputs and dense on
/// the pivots only, which keeps the input rows of the reduced problem
/// sparse (clarabel's factorisation is as fast as on (10)); refuses a `T`
/// without full row rank.
fn terminal_elimination(
    T: &DMatrix<f64>,
    T_F: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), SafeguardError> {
    let (rows, cols) = T.shape();
    if rows == 0 {
        return Ok((
            DMatrix::zeros(cols, T_F.ncols()),
            DMatrix::identity(cols, cols),
        ));
    }
    let scale = T.column_iter().map(|c| c.norm()).fold(0.0, f64::max);
    let mut residual: Vec<DVector<f64>> = T.column_iter().map(|c| c.into_owned()).collect();
    let mut pivots = Vec::with_capacity(rows);
    for rank in 0..rows {
        // The latest input among the largest (to a relative 1e-9): a
        // plan's early steps then do not depend on the pivots, which keeps
        // the cell rows of early steps as sparse as in (10).
        let (best, norm) = residual
            .iter()
            .enumerate()
            .rev()
            .filter(|(j, _)| !pivots.contains(j))
            .map(|(j, c)| (j, c.norm()))
            .fold((usize::MAX, -1.0), |a, b| {
                if b.1 > a.1 * (1.0 + 1e-9) {
                    b
                } else {
                    a
                }
            });
        if best == usize::MAX || norm <= SAFEGUARD_CHECK_REL * scale.max(f64::MIN_POSITIVE) {
            return Err(SafeguardError::TerminalRank {
                rank,
                expected: rows,
            });
        }
        let q = &residual[best] / norm;
        for c in &mut residual {
            let d = q.dot(c);
            *c -= &q * d;
        }
        pivots.push(best);
    }
    let free: Vec<usize> = (0..cols).filter(|j| !pivots.contains(j)).collect();
    let T_piv = DMatrix::from_fn(rows, rows, |r, c| T[(r, pivots[c])]);
    let T_free = DMatrix::from_fn(rows, free.len(), |r, c| T[(r, free[c])]);
    let lu = T_piv.lu();
    let (Some(piv_F), Some(piv_free)) = (lu.solve(T_F), lu.solve(&T_free)) else {
        return Err(SafeguardError::TerminalRank {
            rank: 0,
            expected: rows,
        });
    };
    let mut S = DMatrix::zeros(cols, T_F.ncols());
    let mut N = DMatrix::zeros(cols, free.len());
    for (k, &f) in free.iter().enumerate() {
        N[(f, k)] = 1.0;
    }
    for (r, &p) in pivots.iter().enumerate() {
        S.row_mut(p).copy_from(&(-piv_F.row(r)));
        N.row_mut(p).copy_from(&(-piv_free.row(r)));
    }
    Ok((S, N))
}
