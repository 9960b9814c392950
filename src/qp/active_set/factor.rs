//! The factorisation the Goldfarb–Idnani method updates as constraints
//! enter and leave the active set (Goldfarb & Idnani 1983, §4).
//!
//! With `P = L Lᵀ` and `N` the `n × q` matrix of the active normals,
//!
//! $$ L^{-1} N = Q \begin{bmatrix} R \\\\ 0 \end{bmatrix}, \qquad
//!    J = L^{-\top} Q = \begin{bmatrix} J\_1 & J\_2 \end{bmatrix}, $$
//!
//! `Q` orthogonal, `R` upper triangular (`q × q`), `J_1` the first `q`
//! columns of `J`: the reduced inverse Hessian is `J_2 J_2ᵀ`, the
//! pseudo-inverse of `N` in the metric of `P` is `R⁻¹ J_1ᵀ`. An add or a
//! drop is a column of `R` appended or removed, with Givens rotations; each
//! costs `O(n²)` in preallocated storage.

use nalgebra::{DMatrix, DVector};

/// `(c, s, ρ)` with `[c s; −s c] [a; b] = [ρ; 0]`, `ρ = hypot(a, b)`; the
/// identity (`s = 0`, `ρ = a`) when `b = 0`, so a caller may skip `s = 0`.
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    if b == 0.0 {
        return (1.0, 0.0, a);
    }
    let rho = a.hypot(b);
    (a / rho, b / rho, rho)
}

/// Replaces columns `i`, `j` of `m` by `c m_i + s m_j` and `−s m_i + c m_j`.
fn rotate_columns(m: &mut DMatrix<f64>, i: usize, j: usize, c: f64, s: f64) {
    for r in 0..m.nrows() {
        let a = m[(r, i)];
        let b = m[(r, j)];
        m[(r, i)] = c * a + s * b;
        m[(r, j)] = -s * a + c * b;
    }
}

/// `J` and `R` of the current active set, in `n × n` storage.
#[derive(Debug, Clone)]
pub(super) struct Factor {
    /// `J = L⁻ᵀ Q`.
    pub(super) J: DMatrix<f64>,
    /// `R` in the leading `q × q` block (upper triangular).
    pub(super) R: DMatrix<f64>,
    /// Number of active constraints `q`.
    pub(super) q: usize,
}

impl Factor {
    /// Storage for `n` variables, with no active constraint.
    pub(super) fn new(n: usize) -> Self {
        Self {
            J: DMatrix::zeros(n, n),
            R: DMatrix::zeros(n, n),
            q: 0,
        }
    }

    /// Number of variables `n`.
    pub(super) fn n(&self) -> usize {
        self.J.nrows()
    }

    /// Empties the active set: `J = L⁻ᵀ` (so `Q = I`), `q = 0`.
    pub(super) fn reset(&mut self, J0: &DMatrix<f64>) {
        self.J.copy_from(J0);
        self.q = 0;
    }

    /// `d = Jᵀ n⁺`.
    pub(super) fn project(&self, n_plus: &DVector<f64>, d: &mut DVector<f64>) {
        d.gemv_tr(1.0, &self.J, n_plus, 0.0);
    }

    /// Primal step direction `z = J_2 d_2` (zero when `q = n`).
    pub(super) fn primal_direction(&self, d: &DVector<f64>, z: &mut DVector<f64>) {
        // At q = n, gemv over no columns with β = 0 writes zeros.
        let (n, q) = (self.n(), self.q);
        z.gemv(1.0, &self.J.columns(q, n - q), &d.rows(q, n - q), 0.0);
    }

    /// Dual step direction: solves `R r = d_1` into `r[..q]`.
    pub(super) fn dual_direction(&self, d: &DVector<f64>, r: &mut DVector<f64>) {
        for i in (0..self.q).rev() {
            let mut acc = d[i];
            for j in i + 1..self.q {
                acc -= self.R[(i, j)] * r[j];
            }
            r[i] = acc / self.R[(i, i)];
        }
    }

    /// Solves `Rᵀ v = w` (forward substitution) in place on `w[..q]`.
    pub(super) fn solve_rt_in_place(&self, w: &mut DVector<f64>) {
        for i in 0..self.q {
            let mut acc = w[i];
            for j in 0..i {
                acc -= self.R[(j, i)] * w[j];
            }
            w[i] = acc / self.R[(i, i)];
        }
    }

    /// Solves `R u = v` (back substitution) in place on `v[..q]`.
    pub(super) fn solve_r_in_place(&self, v: &mut DVector<f64>) {
        for i in (0..self.q).rev() {
            let mut acc = v[i];
            for j in i + 1..self.q {
                acc -= self.R[(i, j)] * v[j];
            }
            v[i] = acc / self.R[(i, i)];
        }
    }

    /// Appends the constraint whose `d = Jᵀ n⁺` is given (overwritten):
    /// rotates columns `q..n` of `J` to make `d_{q+1..n} = 0`; `R` gains the
    /// column `d_{0..=q}`. The caller has checked that `n⁺` is independent
    /// of the active normals (`d_2 ≠ 0`, numerically).
    ///
    /// # Panics
    /// If `q = n` already (programmer misuse).
    pub(super) fn add(&mut self, d: &mut DVector<f64>) {
        let n = self.n();
        let q = self.q;
        assert!(q < n, "active set already has n constraints");
        for j in (q + 1..n).rev() {
            let (c, s, rho) = givens(d[j - 1], d[j]);
            if s != 0.0 {
                rotate_columns(&mut self.J, j - 1, j, c, s);
            }
            d[j - 1] = rho;
            d[j] = 0.0;
        }
        for i in 0..=q {
            self.R[(i, q)] = d[i];
        }
        self.q = q + 1;
    }

    /// Removes the `k`-th active constraint (0-based): deletes column `k`
    /// of `R` and restores the triangle by Givens rotations, applied to `J`
    /// too.
    ///
    /// # Panics
    /// If `k ≥ q` (programmer misuse).
    pub(super) fn drop(&mut self, k: usize) {
        let q = self.q;
        assert!(k < q, "no active constraint {k} among {q}");
        for col in k..q - 1 {
            for i in 0..=col + 1 {
                self.R[(i, col)] = self.R[(i, col + 1)];
            }
        }
        for i in 0..q {
            self.R[(i, q - 1)] = 0.0;
        }
        for j in k..q - 1 {
            let (c, s, rho) = givens(self.R[(j, j)], self.R[(j + 1, j)]);
            self.R[(j, j)] = rho;
            self.R[(j + 1, j)] = 0.0;
            if s != 0.0 {
                for col in j + 1..q - 1 {
                    let a = self.R[(j, col)];
                    let b = self.R[(j + 1, col)];
                    self.R[(j, col)] = c * a + s * b;
                    self.R[(j + 1, col)] = -s * a + c * b;
                }
                rotate_columns(&mut self.J, j, j + 1, c, s);
            }
        }
        self.q = q - 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn adds_and_drops_keep_the_qr_identity() {
        // L⁻¹ N = Q R; with P = I, J = Q, so J_1 R = N and Jᵀ J = I.
        let n = 4;
        let normals = [
            [1.0, 2.0, 0.0, -1.0],
            [0.5, -1.0, 3.0, 0.0],
            [2.0, 0.0, 1.0, 1.0],
        ];
        let mut f = Factor::new(n);
        f.reset(&DMatrix::identity(n, n));
        let mut d = DVector::zeros(n);
        for nv in &normals {
            f.project(&DVector::from_row_slice(nv), &mut d);
            f.add(&mut d);
        }
        f.drop(1);
        let kept = [normals[0], normals[2]];
        let N = DMatrix::from_fn(n, 2, |r, c| kept[c][r]);
        let J1R = f.J.columns(0, 2) * f.R.view((0, 0), (2, 2));
        assert_relative_eq!(J1R, N, epsilon = 1e-12);
        assert_relative_eq!(
            f.J.transpose() * &f.J,
            DMatrix::identity(n, n),
            epsilon = 1e-12
        );
        assert!(f.R[(1, 0)].abs() < 1e-15, "R is not triangular");
    }
}
