//! The recursive safeguard's constant data: `K`, the stationary covariance,
//! the back-offs and the eliminated terminal constraint.

use nalgebra::{DMatrix, DVector};

use super::{NominalState, SafeguardError};
use crate::eq01_continuous_model::StateLayout;
use crate::eq02_discretisation::DiscreteModel;
use crate::eq07_prediction::EstimatePrediction;
use crate::ext_offset_free::DisturbancePolicy;
use crate::linalg::dare::{predictor_gain, solve_filter_dare};
use crate::linalg::stein::solve_stein;
use crate::linalg::{cholesky_certificate, symmetrize};
use crate::plant::Plant;

/// Relative tolerance of [`SafeguardModel::new`]'s checks: the terminal
/// map's rank, the rest equilibrium `A e_pos = e_pos`, and `Σ_ζ(0) ⪯ Σ_∞`.
pub const SAFEGUARD_CHECK_REL: f64 = 1e-9;

/// The recursive safeguard's data, computed once per controller
/// ([`crate::ext_safeguard`], `docs/safety.md#the-formulation`).
///
/// - `K`: the LQR gain of `(A, B)` with `Q_step`, `R_step` (`A_K = A + B K`
///   stable);
/// - `M = [[A_K, L C], [0, A_L]]`, the dynamics of the zero-mean part of
///   `ζ = (e, ε)`, driven by `w = (L γ, δ − μ_δ − L γ)` of covariance `W`
///   (under `estimated`, `docs/safety.md#under-estimated`: `K = [K_x, 0]`,
///   `ζ = (e_x, ε)`, `−B_d ε_d` in `e_x`'s row);
/// - `Σ_∞ = M Σ_∞ Mᵀ + W`, which bounds the covariance of `ζ(t)` at every
///   `t` because `Σ_ζ(0) = blkdiag(0, Σ_ε(0)) ⪯ Σ_∞` is checked here;
/// - `P̄`, the position block of `Cov(e + ε)`, and `σ_u`, the standard
///   deviation of each entry of `K e`;
/// - the terminal rest `T V = −T_F z` eliminated: `V = S z + N w`.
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
    /// `Σ_∞` (`(n − n_d + n)²`), the stationary covariance of `(e_x, ε)`.
    pub Sigma: DMatrix<f64>,
    /// `P̄`, the `2 × 2` covariance of the position of `e + ε`.
    pub P_pos: [[f64; 2]; 2],
    /// `σ̄ = √λ_max(P̄)`, m.
    pub sigma_bar: f64,
    /// `σ_u`: the standard deviation of each entry of `K e` (`m`).
    pub sigma_u: DVector<f64>,
    /// `S` (`m N_p × n`, `T S = −T_F`), nonzero on the `n − 2` pivot inputs.
    pub S: DMatrix<f64>,
    /// `N` (`m N_p × r`, `r = m N_p − (n − 2)`): a basis of `T N = 0`, the
    /// identity on the free inputs.
    pub N: DMatrix<f64>,
    /// `Nᵀ P N`, the reduced Hessian of (11).
    pub P_reduced: DMatrix<f64>,
    /// Positions of `F + G_u S` (`2 N_p × n`).
    pub F_pos: DMatrix<f64>,
    /// Positions of `G_u N` (`2 N_p × r`).
    pub G_pos: DMatrix<f64>,
    /// Its transpose (`r × 2 N_p`).
    pub G_pos_t: DMatrix<f64>,
    /// `n_d`: the trailing disturbance states under `estimated`, else 0.
    pub disturbance_states: usize,
    /// `Φ⁻¹ [B_d; 0]` (`n × n_d`): the mean `μ_d` an estimate `d̂` stands for.
    pub estimate_mean: DMatrix<f64>,
    layout: StateLayout,
}

impl SafeguardModel {
    /// Computes the safeguard's data from the controller's plant, prediction,
    /// Hessian `P` of (11), weights and policy.
    ///
    /// # Errors
    /// [`SafeguardError`]: `estimated` on a plant without disturbance
    /// states, with `C_d ≠ 0` or with a singular `Φ` (`Unsupported`), rest
    /// not an equilibrium (`NoRest`), a terminal map without full rank
    /// (`TerminalRank`), no stabilising LQR or Stein solution (`Lqr`,
    /// `Covariance`), a reduced Hessian `Nᵀ P N` or initial moments that
    /// cannot be certified (`Covariance`), or `Σ_ε(0)` above the stationary
    /// covariance (`InitialCovariance`).
    pub fn new(
        plant: &Plant,
        prediction: &EstimatePrediction,
        P: &DMatrix<f64>,
        weights: (&DMatrix<f64>, &DMatrix<f64>),
        disturbance: DisturbancePolicy,
    ) -> Result<Self, SafeguardError> {
        let model = plant.model();
        let (A, B) = (model.A(), model.B());
        let (n, m) = (model.n(), model.m());
        let layout = model.layout();
        let N_p = prediction.N_p;
        let (ix, iy) = (layout.x_index(), layout.y_index());
        let n_d = checked_disturbance_states(model, disturbance)?;
        let n_x = n - n_d;
        check_rest(A, (ix, iy))?;
        // K by the control DARE of the physical states, the filter DARE of
        // (A_xᵀ, B_xᵀ); 0 on the disturbance states.
        let K_x = lqr_gain(A, B, weights, n_x)?;
        let mut K = DMatrix::zeros(m, n);
        K.columns_mut(0, n_x).copy_from(&K_x);
        let A_K = A + B * &K;
        let (L, A_L) = (plant.observer().L(), plant.observer().A_L().clone());
        let LC = L * model.C();
        let Sigma = deviation_covariance(plant, (&A_K, &LC, &A_L), n_x)?;
        check_initial_covariance(plant, &Sigma, n_x)?;
        // Cov(e_x + ε_x) = J Σ Jᵀ, J = [I, I 0].
        let nz = n_x + n;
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
        let terminal = Terminal::new(prediction, P, n_x, (ix, iy))?;
        let pos_rows = |Mx: &DMatrix<f64>| {
            DMatrix::from_fn(2 * N_p, Mx.ncols(), |r, c| {
                let (l, axis) = (r / 2, r % 2);
                Mx[(l * n + if axis == 0 { ix } else { iy }, c)]
            })
        };
        let F_full = &prediction.F + &prediction.G_u * &terminal.S;
        let G_pos = pos_rows(&(&prediction.G_u * &terminal.N));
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
            S: terminal.S,
            N: terminal.N,
            P_reduced: terminal.P_reduced,
            disturbance_states: n_d,
            estimate_mean: estimate_mean(model, n_d)?,
            layout,
        })
    }

    /// Starts (or restarts, carrying `bias`) the nominal state at `x̂`:
    /// `z = x̂` (disturbance states 0), `μ_e = 0`, `b = bias` or 0, then
    /// [`SafeguardModel::certain`].
    #[must_use]
    pub fn start(&self, x_hat: &DVector<f64>, bias: Option<&DVector<f64>>) -> NominalState {
        let mut state = NominalState::start(x_hat);
        if let Some(b) = bias {
            state.bias.copy_from(b);
        }
        state.z = self.without_disturbance(state.z);
        self.certain(state, x_hat)
    }

    /// Sets the disturbance parts' means from the estimate's `d̂`
    /// (`b_d = −d̂`, `μ_{e,d} = d̂`; certainty equivalence, as
    /// [`SafeguardModel::step_mean`]); a no-op without disturbance states.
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

    /// Returns `x` with its disturbance states set to 0.
    #[must_use]
    pub fn without_disturbance(&self, mut x: DVector<f64>) -> DVector<f64> {
        let n_x = x.len().saturating_sub(self.disturbance_states);
        x.rows_mut(n_x, x.len() - n_x).fill(0.0);
        x
    }

    /// Returns the step's mean `μ_d`: under `estimated`, `mu_d` plus
    /// `Φ⁻¹ [B_d; 0] d̂`, so `μ_δ = B_d d̂(k)` is taken as known (certainty
    /// equivalence, `docs/safety.md#under-estimated`); else `mu_d`.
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

    /// Returns `√(hᵀ P̄ h)`, the standard deviation along a unit row `h`.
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

/// The largest eigenvalue of a symmetric `2 × 2` matrix.
fn largest_eigenvalue_2x2(p: &[[f64; 2]; 2]) -> f64 {
    let (a, b, d) = (p[0][0], 0.5 * (p[0][1] + p[1][0]), p[1][1]);
    let mean = 0.5 * (a + d);
    mean + (0.25 * (a - d) * (a - d) + b * b).sqrt()
}

/// Eliminates `T V = −T_F z` into `S` and `N`: greedy pivot inputs (largest
/// residual column norm, latest on ties), `V_piv = −T_piv⁻¹ (T_F z +
/// T_free V_free)`; refuses a `T` without full row rank.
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

/// Counts the disturbance states under `estimated`, else returns 0.
///
/// # Errors
/// [`SafeguardError::Unsupported`] under `estimated` for a plant without
/// disturbance states, or one whose `C_d` is not 0.
fn checked_disturbance_states(
    model: &DiscreteModel,
    disturbance: DisturbancePolicy,
) -> Result<usize, SafeguardError> {
    let Some(n_d) = disturbance.disturbance_states(model) else {
        return Ok(0);
    };
    let n = model.n();
    let (ix, iy) = (model.layout().x_index(), model.layout().y_index());
    if n_d == 0 || ix >= n - n_d || iy >= n - n_d {
        return Err(SafeguardError::Unsupported {
            what: "disturbance = \"estimated\" on a plant without disturbance states (expected the augmented plant of ext_offset_free::augmented_setup, whose last states d hold constant and no input reaches)".to_owned(),
        });
    }
    // The truth is taken with its disturbance mean in δ (its d is 0), which
    // needs an output that d does not enter.
    if model.C().columns(n - n_d, n_d).iter().any(|v| *v != 0.0) {
        return Err(SafeguardError::Unsupported {
            what: "disturbance = \"estimated\" with a disturbance model whose C_d is not 0 (the disturbance must enter the states, as ext_offset_free::planar_acceleration's does, not the output)".to_owned(),
        });
    }
    Ok(n_d)
}

/// Refuses a model in which rest at any position is not an equilibrium
/// with zero input.
fn check_rest(A: &DMatrix<f64>, (ix, iy): (usize, usize)) -> Result<(), SafeguardError> {
    for (name, i) in [("x", ix), ("y", iy)] {
        let mut e = DVector::zeros(A.nrows());
        e[i] = 1.0;
        let residual = (A * &e - &e).amax();
        if residual > SAFEGUARD_CHECK_REL * A.amax().max(1.0) {
            return Err(SafeguardError::NoRest {
                coordinate: name,
                residual,
            });
        }
    }
    Ok(())
}

/// Computes the LQR gain `K_x` of the first `n_x` states (the filter DARE
/// of `(A_xᵀ, B_xᵀ)`).
fn lqr_gain(
    A: &DMatrix<f64>,
    B: &DMatrix<f64>,
    (Q_step, R_step): (&DMatrix<f64>, &DMatrix<f64>),
    n_x: usize,
) -> Result<DMatrix<f64>, SafeguardError> {
    let A_x = A.view((0, 0), (n_x, n_x)).into_owned();
    let B_x = B.rows(0, n_x).into_owned();
    let Q_x = Q_step.view((0, 0), (n_x, n_x)).into_owned();
    let (At, Bt) = (A_x.transpose(), B_x.transpose());
    let dare = solve_filter_dare(&At, &Bt, &Q_x, R_step)
        .map_err(|e| SafeguardError::Lqr(e.to_string()))?;
    let gain = predictor_gain(&At, &Bt, R_step, &dare.P)
        .map_err(|e| SafeguardError::Lqr(e.to_string()))?;
    Ok(-gain.transpose())
}

/// Solves the Stein equation of `ζ⁺ = M ζ + w`, `ζ = (e_x, ε)`:
/// `e_x⁺ = A_Kx e_x + (L C)_x ε + B_d e_d + L_x γ` with `e_d = −ε_d`,
/// `ε⁺ = A_L ε + δ − L γ`.
fn deviation_covariance(
    plant: &Plant,
    (A_K, LC, A_L): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    n_x: usize,
) -> Result<DMatrix<f64>, SafeguardError> {
    let (A, L) = (plant.model().A(), plant.observer().L());
    let n = A.nrows();
    let n_d = n - n_x;
    let nz = n_x + n;
    let mut M = DMatrix::zeros(nz, nz);
    M.view_mut((0, 0), (n_x, n_x))
        .copy_from(&A_K.view((0, 0), (n_x, n_x)));
    M.view_mut((0, n_x), (n_x, n)).copy_from(&LC.rows(0, n_x));
    if n_d > 0 {
        let mut c = M.view_mut((0, n_x + n_x), (n_x, n_d));
        c -= A.view((0, n_x), (n_x, n_d));
    }
    M.view_mut((n_x, n_x), (n, n)).copy_from(A_L);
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
    solve_stein(&M, &W).map_err(|e| SafeguardError::Covariance(e.to_string()))
}

/// Refuses an initial error covariance above the stationary one:
/// `Σ_ζ(0) = blkdiag(0, Σ_ε(0)) ⪯ Σ_∞` makes `Σ_ζ(t) ⪯ Σ_∞` for all `t`.
fn check_initial_covariance(
    plant: &Plant,
    Sigma: &DMatrix<f64>,
    n_x: usize,
) -> Result<(), SafeguardError> {
    let n = plant.model().n();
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
    Ok(())
}

/// The terminal rest eliminated: `V = S z + N w` and `Nᵀ P N`.
struct Terminal {
    S: DMatrix<f64>,
    N: DMatrix<f64>,
    P_reduced: DMatrix<f64>,
}

impl Terminal {
    /// The elimination for `prediction` with Hessian `P`.
    fn new(
        prediction: &EstimatePrediction,
        P: &DMatrix<f64>,
        n_x: usize,
        (ix, iy): (usize, usize),
    ) -> Result<Self, SafeguardError> {
        let (n, N_p) = (prediction.F.ncols(), prediction.N_p);
        let m_N = prediction.G_u.ncols();
        let rest: Vec<usize> = (0..n_x).filter(|&i| i != ix && i != iy).collect();
        let last = (N_p - 1) * n;
        let T = DMatrix::from_fn(rest.len(), m_N, |r, c| prediction.G_u[(last + rest[r], c)]);
        let T_F = DMatrix::from_fn(rest.len(), n, |r, c| prediction.F[(last + rest[r], c)]);
        let (S, N) = terminal_elimination(&T, &T_F)?;
        let P_reduced = symmetrize(&(N.transpose() * P * &N));
        cholesky_certificate("N^T P N", &P_reduced)
            .map_err(|e| SafeguardError::Covariance(e.to_string()))?;
        Ok(Self { S, N, P_reduced })
    }
}

/// Computes `Φ⁻¹ [B_d; 0]` ([`SafeguardModel::estimate_mean`]).
fn estimate_mean(model: &DiscreteModel, n_d: usize) -> Result<DMatrix<f64>, SafeguardError> {
    let n = model.n();
    if n_d == 0 {
        return Ok(DMatrix::zeros(n, 0));
    }
    let n_x = n - n_d;
    let mut B_d = DMatrix::zeros(n, n_d);
    B_d.rows_mut(0, n_x)
        .copy_from(&model.A().view((0, n_x), (n_x, n_d)));
    model
        .Phi()
        .clone()
        .lu()
        .solve(&B_d)
        .ok_or_else(|| SafeguardError::Unsupported {
            what: "disturbance = \"estimated\" with a singular Φ".to_owned(),
        })
}
