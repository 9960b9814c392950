//! The Goldfarb–Idnani iteration (Goldfarb & Idnani 1983, §3, steps 0–2)
//! on validated data.
//!
//! $$ x \leftarrow x + t z, \qquad u^+ \leftarrow u^+ + t \begin{bmatrix} -r \\\\ 1
//!    \end{bmatrix}, \qquad t = \min(t\_1, t\_2) . $$

use nalgebra::{DMatrix, DVector};

use super::factor::Factor;
use super::{ActiveSetSettings, Hessian, Start, Workspace};
use crate::qp::{QpSolution, QpStatus};

/// `g_iᵀ x`.
fn row_dot(G: &DMatrix<f64>, i: usize, x: &DVector<f64>) -> f64 {
    (0..G.ncols()).map(|c| G[(i, c)] * x[c]).sum()
}

/// `n⁺ = −g_i`.
fn load_normal(G: &DMatrix<f64>, i: usize, n_plus: &mut DVector<f64>) {
    for c in 0..G.ncols() {
        n_plus[c] = -G[(i, c)];
    }
}

/// `(‖d₂‖ ≤ tol ‖d‖, ‖d₂‖)`: whether the normal of `d = Jᵀ n⁺` is in the
/// span of the active normals (always at `q = n`, where `‖d₂‖ = 0`).
fn dependence(f: &Factor, d: &DVector<f64>, tol: f64) -> (bool, f64) {
    let q = f.q;
    let d2 = d.rows(q, f.n() - q).norm();
    (d2 <= tol * d.norm(), d2)
}

/// The equality-constrained minimum on the active set and its multipliers:
/// `x = x_u + J₁ R⁻ᵀ w`, `u = R⁻¹ R⁻ᵀ w`, `w_j = g_{A_j}ᵀ x_u − h_{A_j}`.
fn eqp_point(ws: &mut Workspace, G: &DMatrix<f64>, h: &DVector<f64>) {
    let q = ws.factor.q;
    for j in 0..q {
        let i = ws.active[j];
        ws.w[j] = row_dot(G, i, &ws.x_unc) - h[i];
    }
    ws.factor.solve_rt_in_place(&mut ws.w);
    // At q = 0 the product is over no columns and `x = x_u` (β = 1).
    ws.x.copy_from(&ws.x_unc);
    ws.x.gemv(1.0, &ws.factor.J.columns(0, q), &ws.w.rows(0, q), 1.0);
    for j in 0..q {
        ws.u[j] = ws.w[j];
    }
    ws.factor.solve_r_in_place(&mut ws.u);
}

/// Recomputes `(x, u)`, dropping the most negative row while a multiplier
/// is below `−tol (1 + ‖u‖_∞)`; clips the rest at zero.
fn recompute_and_prune(ws: &mut Workspace, G: &DMatrix<f64>, h: &DVector<f64>, tol: f64) {
    loop {
        eqp_point(ws, G, h);
        let q = ws.factor.q;
        let scale = 1.0 + (0..q).fold(0.0_f64, |a, j| a.max(ws.u[j].abs()));
        let worst = (0..q)
            .filter(|&j| ws.u[j] < -tol * scale)
            .min_by(|&a, &b| ws.u[a].total_cmp(&ws.u[b]));
        match worst {
            Some(k) => {
                let i = ws.active.remove(k);
                ws.is_active[i] = false;
                ws.factor.drop(k);
            }
            None => {
                for j in 0..q {
                    ws.u[j] = ws.u[j].max(0.0);
                }
                return;
            }
        }
    }
}

/// Packs the outcome of one solve into a [`QpSolution`].
fn pack(
    status: QpStatus,
    ws: &Workspace,
    P: &DMatrix<f64>,
    q: &DVector<f64>,
    m: usize,
    iterations: u32,
) -> QpSolution {
    let mut z = DVector::zeros(m);
    for (j, &i) in ws.active.iter().enumerate() {
        z[i] = ws.u[j];
    }
    let x = ws.x.clone();
    let objective = 0.5 * x.dot(&(P * &x)) + q.dot(&x);
    QpSolution {
        status,
        x,
        z,
        objective,
        iterations,
    }
}

/// The Goldfarb–Idnani iteration (module docs) on validated data.
pub(super) fn solve_core(
    s: &ActiveSetSettings,
    hess: &Hessian,
    ws: &mut Workspace,
    warm: Option<&[usize]>,
    q: &DVector<f64>,
    G: &DMatrix<f64>,
    h: &DVector<f64>,
) -> (QpSolution, Start) {
    let (n, m) = ws.dims();
    let P = &hess.P;

    // Row norms, for the scaled violation and the tolerances.
    ws.norm1.fill(0.0);
    ws.norm2.fill(0.0);
    for c in 0..n {
        for i in 0..m {
            let g = G[(i, c)];
            ws.norm1[i] += g.abs();
            ws.norm2[i] += g * g;
        }
    }
    for v in &mut ws.norm2 {
        *v = v.sqrt();
    }

    // Unconstrained minimum x_u = −L⁻ᵀ L⁻¹ q, optimal for A = ∅.
    ws.w.gemv_tr(1.0, &hess.J0, q, 0.0);
    ws.x_unc.gemv(-1.0, &hess.J0, &ws.w, 0.0);
    ws.factor.reset(&hess.J0);
    ws.active.clear();
    ws.is_active.fill(false);

    let start = match warm {
        Some(set) if !set.is_empty() => {
            // `set` is the active set of the last solved problem of the same
            // `(n, m)` (`ActiveSetBackend::run`): its rows are distinct and
            // below `m`. Their normals are those of the new `G`, which may be
            // zero or dependent now.
            for &i in set {
                if ws.norm2[i] <= 0.0 {
                    continue;
                }
                load_normal(G, i, &mut ws.n_plus);
                ws.factor.project(&ws.n_plus, &mut ws.d);
                if dependence(&ws.factor, &ws.d, s.dependence_tol).0 {
                    continue;
                }
                ws.factor.add(&mut ws.d);
                ws.active.push(i);
                ws.is_active[i] = true;
            }
            recompute_and_prune(ws, G, h, s.feasibility_tol);
            Start::Warm {
                kept: ws.active.len(),
                offered: set.len(),
            }
        }
        _ => {
            ws.x.copy_from(&ws.x_unc);
            Start::Cold
        }
    };

    let mut iterations = 0_u32;
    // Whether (x, u) were last computed from the factorisation rather than
    // by step updates.
    let mut fresh = true;
    loop {
        if !ws.x.iter().all(|v| v.is_finite()) {
            return (
                pack(QpStatus::NumericalError, ws, P, q, m, iterations),
                start,
            );
        }
        // Step 1: the most violated row, by violation over ‖g_i‖₂.
        ws.gx.gemv(1.0, G, &ws.x, 0.0);
        let x_inf = ws.x.amax();
        let mut best: Option<usize> = None;
        let mut best_score = 0.0;
        for i in 0..m {
            if ws.is_active[i] {
                continue;
            }
            let violation = ws.gx[i] - h[i];
            let tol = s.feasibility_tol * (1.0 + h[i].abs() + ws.norm1[i] * x_inf);
            if violation > tol {
                if ws.norm2[i] <= 0.0 {
                    // 0 ≤ h_i < 0: no point satisfies this row.
                    return (pack(QpStatus::Infeasible, ws, P, q, m, iterations), start);
                }
                let score = violation / ws.norm2[i];
                if score > best_score {
                    best_score = score;
                    best = Some(i);
                }
            }
        }
        let Some(p) = best else {
            if !fresh {
                fresh = true;
                recompute_and_prune(ws, G, h, s.feasibility_tol);
                continue;
            }
            let status = if stationary(ws, P, q, G, s.stationarity_tol) {
                QpStatus::Solved
            } else {
                QpStatus::NumericalError
            };
            return (pack(status, ws, P, q, m, iterations), start);
        };

        // Step 2: make row p tight, dropping blocking rows on the way.
        load_normal(G, p, &mut ws.n_plus);
        let mut u_plus = 0.0;
        loop {
            if iterations >= s.max_iterations {
                return (
                    pack(QpStatus::MaxIterations, ws, P, q, m, iterations),
                    start,
                );
            }
            iterations += 1;
            fresh = false;
            let qa = ws.factor.q;
            ws.factor.project(&ws.n_plus, &mut ws.d);
            let (dependent, d2) = dependence(&ws.factor, &ws.d, s.dependence_tol);
            ws.factor.dual_direction(&ws.d, &mut ws.r);
            // Partial step t₁: the first multiplier to reach zero, over the
            // coefficients r_j that are not zero to the dependence tolerance.
            let mut t1 = f64::INFINITY;
            let mut block = None;
            for j in 0..qa {
                if ws.r[j] * ws.norm2[ws.active[j]] > s.dependence_tol * ws.norm2[p] {
                    let ratio = ws.u[j] / ws.r[j];
                    if ratio < t1 {
                        t1 = ratio;
                        block = Some(j);
                    }
                }
            }
            // Full step t₂: makes row p tight (zᵀn⁺ = ‖d₂‖²).
            let t2 = if dependent {
                f64::INFINITY
            } else {
                let slack = h[p] - row_dot(G, p, &ws.x);
                (-slack).max(0.0) / (d2 * d2)
            };
            let (t, block) = match block {
                Some(k) if t1 < t2 => (t1, Some(k)),
                _ if t2.is_finite() => (t2, None),
                // No step under the tolerance: before calling the rows
                // infeasible, take the exact rule `r_j > 0`, so that
                // Infeasible means `n⁺ = N r` with every `r_j ≤ 0`, which
                // certifies that rows `A ∪ {p}` have no common point.
                _ => match exact_block(ws, qa) {
                    Some((ratio, k)) => (ratio, Some(k)),
                    None => {
                        return (pack(QpStatus::Infeasible, ws, P, q, m, iterations), start);
                    }
                },
            };
            if !dependent {
                ws.factor.primal_direction(&ws.d, &mut ws.z);
                ws.x.axpy(t, &ws.z, 1.0);
            }
            for j in 0..qa {
                ws.u[j] = (ws.u[j] - t * ws.r[j]).max(0.0);
            }
            u_plus += t;
            match block {
                None => {
                    ws.factor.add(&mut ws.d);
                    ws.active.push(p);
                    ws.is_active[p] = true;
                    ws.u[qa] = u_plus;
                    break;
                }
                Some(k) => {
                    let i = ws.active.remove(k);
                    ws.is_active[i] = false;
                    for j in k..qa - 1 {
                        ws.u[j] = ws.u[j + 1];
                    }
                    ws.factor.drop(k);
                }
            }
        }
    }
}

/// The exact rule's partial step: `min u_j / r_j` over every `r_j > 0` of
/// the `qa` active rows, the first index of a tie.
fn exact_block(ws: &Workspace, qa: usize) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for j in 0..qa {
        if ws.r[j] > 0.0 {
            let ratio = ws.u[j] / ws.r[j];
            if best.is_none_or(|(t, _)| ratio < t) {
                best = Some((ratio, j));
            }
        }
    }
    best
}

/// Final check: `‖P x + q + Gᵀ z‖_∞ ≤ tol (1 + ‖q‖_∞ + ‖P x‖_∞ + ‖Gᵀ z‖_∞)`.
fn stationary(
    ws: &mut Workspace,
    P: &DMatrix<f64>,
    q: &DVector<f64>,
    G: &DMatrix<f64>,
    tol: f64,
) -> bool {
    ws.px.gemv(1.0, P, &ws.x, 0.0);
    ws.gtz.fill(0.0);
    for (j, &i) in ws.active.iter().enumerate() {
        let uj = ws.u[j];
        for c in 0..G.ncols() {
            ws.gtz[c] += uj * G[(i, c)];
        }
    }
    let mut residual = 0.0_f64;
    for c in 0..q.len() {
        residual = residual.max((ws.px[c] + q[c] + ws.gtz[c]).abs());
    }
    let scale = 1.0 + q.amax() + ws.px.amax() + ws.gtz.amax();
    residual.is_finite() && residual <= tol * scale
}
