//! Eq. (12): the Voronoi-cell constraint over the horizon, and the extended cell.
//!
//! $$ H\_{i,u} G\_u U\_i(k) \le \theta\_{i,u}(k) - H\_{i,u} F \hat x\_i(k) -
//!    H\_{i,u}\\,(G\_\varepsilon E\_i(k) + G\_\gamma \Gamma\_i(k)), \qquad
//!    H\_{i,u} = I\_{N\_p} \otimes H\_i, \quad \theta\_{i,u} = 1\_{N\_p} \otimes \theta\_i $$
//!
//! The extended cell `H_i ∈ ℝ^{s×n}` (§2.2) is `H_{i,W} ∈ ℝ^{s×2}` with
//! zero columns for the other states of the [`StateLayout`], so that
//! `H_i x = H_{i,W} [x; y]`.

use nalgebra::{DMatrix, DVector};

use crate::eq01_continuous_model::StateLayout;
use crate::linalg::{check_finite, check_finite_vec, check_shape, check_vec_len, InputError};

/// Builds the extended cell matrix `H_i` of §2.2 from the planar `H_{i,W}`.
///
/// # Errors
/// [`InputError::Shape`] if `H_W` does not have two columns.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq01_continuous_model::StateLayout;
/// use ccmpc::eq12_cell_constraint::extend_cell;
/// let h_w = DMatrix::from_row_slice(1, 2, &[3.0, 4.0]);
/// let h = extend_cell(&h_w, StateLayout::new(1, 1)).unwrap();
/// assert_eq!(h, DMatrix::from_row_slice(1, 4, &[3.0, 0.0, 4.0, 0.0]));
/// ```
pub fn extend_cell(H_W: &DMatrix<f64>, layout: StateLayout) -> Result<DMatrix<f64>, InputError> {
    check_shape("H_W", H_W, H_W.nrows(), 2)?;
    let mut H = DMatrix::zeros(H_W.nrows(), layout.n());
    H.set_column(layout.x_index(), &H_W.column(0));
    H.set_column(layout.y_index(), &H_W.column(1));
    Ok(H)
}

/// The cell stacked over the horizon, `H_{i,u}` and `θ_{i,u}` of Eq. (12).
#[derive(Debug, Clone, PartialEq)]
pub struct HorizonCell {
    /// The extended cell `H_i` (`s × n`).
    pub H: DMatrix<f64>,
    /// The right-hand side `θ_i` (`s`).
    pub theta: DVector<f64>,
    /// The horizon `N_p`.
    pub N_p: usize,
}

impl HorizonCell {
    /// Stacks the extended cell `(H_i, θ_i)` over `N_p` steps.
    ///
    /// # Errors
    /// [`InputError`] if `theta` does not have one entry per row of `H`, an
    /// entry is not finite, or `N_p = 0`.
    pub fn new(H: DMatrix<f64>, theta: DVector<f64>, N_p: usize) -> Result<Self, InputError> {
        crate::eq09_block_toeplitz::check_horizon(N_p)?;
        check_vec_len("theta", &theta, H.nrows())?;
        check_finite("H", &H)?;
        check_finite_vec("theta", &theta)?;
        Ok(Self { H, theta, N_p })
    }

    /// Number of facets `s` of the cell.
    #[must_use]
    pub fn s(&self) -> usize {
        self.H.nrows()
    }

    /// `H_{i,u} = I_{N_p} ⊗ H_i`, formed densely (`s N_p × n N_p`).
    #[must_use]
    pub fn H_u(&self) -> DMatrix<f64> {
        DMatrix::identity(self.N_p, self.N_p).kronecker(&self.H)
    }

    /// `θ_{i,u} = 1_{N_p} ⊗ θ_i`.
    #[must_use]
    pub fn theta_u(&self) -> DVector<f64> {
        let s = self.s();
        DVector::from_fn(s * self.N_p, |r, _| self.theta[r % s])
    }

    /// Computes `H_{i,u} X` block by block.
    ///
    /// # Errors
    /// [`InputError::Shape`] if `X` does not have `n N_p` rows.
    pub fn apply(&self, X: &DMatrix<f64>) -> Result<DMatrix<f64>, InputError> {
        let (s, n) = self.H.shape();
        check_shape("X", X, n * self.N_p, X.ncols())?;
        let mut out = DMatrix::zeros(s * self.N_p, X.ncols());
        for l in 0..self.N_p {
            out.view_mut((l * s, 0), (s, X.ncols())).gemm(
                1.0,
                &self.H,
                &X.view((l * n, 0), (n, X.ncols())),
                0.0,
            );
        }
        Ok(out)
    }

    /// Computes the disturbance map `M_i = H_{i,u} [G_ε  G_γ]` of §3.3, which
    /// multiplies `Ξ = [E; Γ]` in (12).
    ///
    /// # Errors
    /// [`InputError::Shape`] if `G_eps`, `G_gamma` do not have `n N_p` rows.
    pub fn disturbance_map(
        &self,
        G_eps: &DMatrix<f64>,
        G_gamma: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, InputError> {
        check_shape("G_gamma", G_gamma, G_eps.nrows(), G_gamma.ncols())?;
        let mut G = DMatrix::zeros(G_eps.nrows(), G_eps.ncols() + G_gamma.ncols());
        G.view_mut((0, 0), G_eps.shape()).copy_from(G_eps);
        G.view_mut((0, G_eps.ncols()), G_gamma.shape())
            .copy_from(G_gamma);
        self.apply(&G)
    }

    /// Computes the rows `(H_{i,u} G_u, θ_{i,u} − H_{i,u} F x̂ + b)` of (12)
    /// with `−H_{i,u}(G_ε E + G_γ Γ)` replaced by its bound `b ≤ −M_i Ξ` (§3.3).
    ///
    /// # Errors
    /// [`InputError`] on mismatched dimensions or a non-finite entry.
    pub fn tightened_rows(
        &self,
        G_u: &DMatrix<f64>,
        F: &DMatrix<f64>,
        x_hat: &DVector<f64>,
        b: &DVector<f64>,
    ) -> Result<(DMatrix<f64>, DVector<f64>), InputError> {
        let rows = self.s() * self.N_p;
        check_vec_len("x_hat", x_hat, self.H.ncols())?;
        check_finite_vec("x_hat", x_hat)?;
        check_vec_len("b", b, rows)?;
        check_finite_vec("b", b)?;
        let HG = self.apply(G_u)?;
        let free = F * x_hat;
        let Hfree = self.apply(&DMatrix::from_column_slice(free.len(), 1, free.as_slice()))?;
        let h = self.theta_u() - Hfree.column(0) + b;
        Ok((HG, h))
    }
}

/// Picks the position rows of a stacked prediction matrix, the only rows
/// `H_{i,u} G` reads: row `2l` (`2l + 1`) is the `x` (`y`) row of block `l`
/// of `G`.
///
/// # Errors
/// [`InputError::Shape`] if `G` does not have `n N_p` rows for the layout.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq01_continuous_model::StateLayout;
/// use ccmpc::eq12_cell_constraint::position_rows;
/// let G = DMatrix::from_fn(8, 1, |i, _| i as f64); // n = 4, N_p = 2
/// let pos = position_rows(&G, StateLayout::new(1, 1), 2).unwrap();
/// assert_eq!(pos.column(0).as_slice(), &[0.0, 2.0, 4.0, 6.0]);
/// ```
pub fn position_rows(
    G: &DMatrix<f64>,
    layout: StateLayout,
    N_p: usize,
) -> Result<DMatrix<f64>, InputError> {
    let n = layout.n();
    check_shape("G", G, n * N_p, G.ncols())?;
    let idx = [layout.x_index(), layout.y_index()];
    Ok(DMatrix::from_fn(2 * N_p, G.ncols(), |r, c| {
        G[((r / 2) * n + idx[r % 2], c)]
    }))
}

/// Writes the rows of [`HorizonCell::tightened_rows`] into the first `s N_p`
/// rows of a QP buffer, in `O(s N_p m N_p)`:
///
/// $$ (G)\_{l s + j} = h\_j^\top G\_{u,\mathrm{pos},l}, \qquad
///    h\_{l s + j} = \theta\_j - h\_j^\top (F \hat x)\_{\mathrm{pos},l} + b\_{l s + j}, $$
///
/// `h_j` row `j` of `H_{i,W}`, `G_{u,pos,l}` and `(F x̂)_{pos,l}` the position
/// rows of block `l` ([`position_rows`]).
///
/// # Errors
/// [`InputError::Shape`] on mismatched dimensions (`N_p = free_pos.len()`),
/// or unless `G` has at least `s N_p` rows and `h` as many as `G`.
#[allow(clippy::too_many_arguments)]
pub fn write_position_rows(
    H_W: &DMatrix<f64>,
    theta: &DVector<f64>,
    G_u_pos: &DMatrix<f64>,
    free_pos: &[[f64; 2]],
    b: &DVector<f64>,
    G: &mut DMatrix<f64>,
    h: &mut DVector<f64>,
) -> Result<(), InputError> {
    let s = H_W.nrows();
    let N_p = free_pos.len();
    let cols = G.ncols();
    check_shape("H_W", H_W, s, 2)?;
    check_vec_len("theta", theta, s)?;
    check_shape("G_u_pos", G_u_pos, 2 * N_p, cols)?;
    check_vec_len("b", b, s * N_p)?;
    if G.nrows() < s * N_p || h.len() != G.nrows() {
        return Err(InputError::Shape {
            name: "G".to_owned(),
            rows: G.nrows(),
            cols,
            expected_rows: s * N_p,
            expected_cols: cols,
        });
    }
    for (l, f) in free_pos.iter().enumerate() {
        let (gx, gy) = (G_u_pos.row(2 * l), G_u_pos.row(2 * l + 1));
        for j in 0..s {
            let (hx, hy) = (H_W[(j, 0)], H_W[(j, 1)]);
            let r = l * s + j;
            for c in 0..cols {
                G[(r, c)] = hx * gx[c] + hy * gy[c];
            }
            h[r] = theta[j] - (hx * f[0] + hy * f[1]) + b[r];
        }
    }
    Ok(())
}

/// A direction `d ≠ 0` with `H_W d ≤ 0`, along which a non-empty cell
/// `{x : H_W x ≤ θ}` is unbounded; `None` when every such cell is bounded.
pub(crate) fn recession_direction(H_W: &DMatrix<f64>) -> Option<[f64; 2]> {
    // A non-zero d in the cone has some non-zero row active, h_jᵀ d = 0, so
    // the 2 s candidates ±(−h_{j,y}, h_{j,x}) decide; no non-zero row: (1, 0).
    // Exact for the candidate's own row; a nearly parallel pair of rows goes
    // by the sign of its rounded cross product.
    let row = |j: usize| [H_W[(j, 0)], H_W[(j, 1)]];
    let in_cone =
        |d: [f64; 2]| (0..H_W.nrows()).all(|k| row(k)[0] * d[0] + row(k)[1] * d[1] <= 0.0);
    let mut any_row = false;
    for h in (0..H_W.nrows()).map(row) {
        if h[0] == 0.0 && h[1] == 0.0 {
            continue;
        }
        any_row = true;
        for d in [[-h[1], h[0]], [h[1], -h[0]]] {
            if in_cone(d) {
                return Some(d);
            }
        }
    }
    (!any_row).then_some([1.0, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn cell() -> HorizonCell {
        // A triangle's three facets, extended for n = 4 (layout (1, 1)).
        let H_W = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, -0.6, -0.8]);
        let H = extend_cell(&H_W, StateLayout::new(1, 1)).unwrap();
        HorizonCell::new(H, DVector::from_vec(vec![2.0, 3.0, 1.0]), 3).unwrap()
    }

    #[test]
    fn block_application_equals_the_kronecker_product() {
        let c = cell();
        let X = DMatrix::from_fn(12, 5, |i, j| ((i + 2 * j) as f64 * 0.7).sin());
        assert_relative_eq!(c.apply(&X).unwrap(), c.H_u() * &X, epsilon = 1e-14);
        assert_eq!(
            c.theta_u().as_slice(),
            &[2.0, 3.0, 1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 1.0]
        );
    }

    #[test]
    fn tightened_rows_are_the_dense_formula_of_12() {
        let c = cell();
        let G_u = DMatrix::from_fn(12, 6, |i, j| {
            if j <= i / 2 {
                0.1 * (1 + i - j) as f64
            } else {
                0.0
            }
        });
        let F = DMatrix::from_fn(12, 4, |i, j| ((i * 4 + j) as f64).cos());
        let x_hat = DVector::from_vec(vec![0.5, -1.0, 0.25, 2.0]);
        let b = DVector::from_fn(9, |i, _| -0.1 * i as f64);
        let (G, h) = c.tightened_rows(&G_u, &F, &x_hat, &b).unwrap();
        let H_u = c.H_u();
        assert_relative_eq!(G, &H_u * &G_u, epsilon = 1e-14);
        assert_relative_eq!(h, c.theta_u() - &H_u * &F * &x_hat + &b, epsilon = 1e-14);
    }

    #[test]
    fn the_position_route_writes_the_dense_rows_of_12() {
        // The dense formula H_{i,u} G_u, θ_{i,u} − H_{i,u} F x̂ + b, against
        // the position route on the same data (layout (1, 1), N_p = 3).
        let c = cell();
        let layout = StateLayout::new(1, 1);
        let G_u = DMatrix::from_fn(12, 6, |i, j| ((3 * i + 7 * j) as f64 * 0.37).sin());
        let F = DMatrix::from_fn(12, 4, |i, j| ((i * 4 + j) as f64).cos());
        let x_hat = DVector::from_vec(vec![0.5, -1.0, 0.25, 2.0]);
        let b = DVector::from_fn(9, |i, _| -0.1 * i as f64 - 0.05);
        let (G_dense, h_dense) = c.tightened_rows(&G_u, &F, &x_hat, &b).unwrap();
        let free = &F * &x_hat;
        let free_pos: Vec<[f64; 2]> = (0..3).map(|l| [free[4 * l], free[4 * l + 2]]).collect();
        let H_W = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, -0.6, -0.8]);
        let G_u_pos = position_rows(&G_u, layout, 3).unwrap();
        // A buffer with two extra rows below the cell rows, left untouched.
        let mut G = DMatrix::from_element(11, 6, 7.0);
        let mut h = DVector::from_element(11, 7.0);
        write_position_rows(&H_W, &c.theta, &G_u_pos, &free_pos, &b, &mut G, &mut h).unwrap();
        assert_relative_eq!(G.rows(0, 9).into_owned(), G_dense, epsilon = 1e-14);
        assert_relative_eq!(h.rows(0, 9).into_owned(), h_dense, epsilon = 1e-14);
        assert!(G
            .rows(9, 2)
            .iter()
            .chain(h.rows(9, 2).iter())
            .all(|v| v.to_bits() == 7.0_f64.to_bits()));
        // A buffer too small for s N_p rows is refused.
        let (mut G_small, mut h_small) = (DMatrix::zeros(8, 6), DVector::zeros(8));
        let err = write_position_rows(
            &H_W,
            &c.theta,
            &G_u_pos,
            &free_pos,
            &b,
            &mut G_small,
            &mut h_small,
        );
        // It names the rows it needs, s N_p = 9.
        assert!(matches!(
            err,
            Err(InputError::Shape {
                rows: 8,
                expected_rows: 9,
                ..
            })
        ));
        // A buffer of exactly s N_p rows is enough.
        let (mut G_exact, mut h_exact) = (DMatrix::zeros(9, 6), DVector::zeros(9));
        write_position_rows(
            &H_W,
            &c.theta,
            &G_u_pos,
            &free_pos,
            &b,
            &mut G_exact,
            &mut h_exact,
        )
        .unwrap();
        assert_relative_eq!(G_exact, G_dense, epsilon = 1e-14);
        // No rows to write (no facets, or N_p = 0): the buffer is left as
        // it is, without a panic.
        let none = DVector::zeros(0);
        let (mut G_keep, mut h_keep) = (
            DMatrix::from_element(2, 6, 7.0),
            DVector::from_element(2, 7.0),
        );
        let no_facets = DMatrix::zeros(0, 2);
        write_position_rows(
            &no_facets,
            &none,
            &G_u_pos,
            &free_pos,
            &none,
            &mut G_keep,
            &mut h_keep,
        )
        .unwrap();
        write_position_rows(
            &H_W,
            &c.theta,
            &DMatrix::zeros(0, 6),
            &[],
            &none,
            &mut G_keep,
            &mut h_keep,
        )
        .unwrap();
        assert!(G_keep
            .iter()
            .chain(h_keep.iter())
            .all(|v| v.to_bits() == 7.0_f64.to_bits()));
    }

    #[test]
    fn recession_directions_lie_in_the_cone() {
        // Seeded random rows: a direction returned is non-zero and in the
        // cone H d ≤ 0; None only when none of 3 600 directions on the
        // circle is in it.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let in_cone = |H: &DMatrix<f64>, d: [f64; 2]| {
            (0..H.nrows()).all(|k| H[(k, 0)] * d[0] + H[(k, 1)] * d[1] <= 0.0)
        };
        let (mut some, mut none) = (0, 0);
        for _ in 0..2000 {
            let s = rng.random_range(1..8);
            let mut H = DMatrix::<f64>::zeros(s, 2);
            for k in 0..s {
                let row = match rng.random_range(0..5) {
                    0 => [2.0, 0.0],
                    1 => [0.0, -1.5],
                    2 => [0.0, 0.0],
                    3 if k > 0 => [-H[(k - 1, 0)], -H[(k - 1, 1)]],
                    _ => {
                        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        [a.cos(), a.sin()]
                    }
                };
                H[(k, 0)] = row[0];
                H[(k, 1)] = row[1];
            }
            let sampled = (0..3600).any(|i| {
                let a = i as f64 * std::f64::consts::TAU / 3600.0;
                in_cone(&H, [a.cos(), a.sin()])
            });
            match recession_direction(&H) {
                Some(d) => {
                    assert!(d[0] != 0.0 || d[1] != 0.0);
                    assert!(in_cone(&H, d), "{H} {d:?}");
                    some += 1;
                }
                None => {
                    assert!(!sampled, "a direction of the cone was missed: {H}");
                    none += 1;
                }
            }
        }
        assert!(some > 200 && none > 200, "{some} {none}");
    }

    #[test]
    fn the_extended_cell_reads_the_position_only() {
        // H_i x = H_{i,W} [x; y] for a layout with n₁ = 2, n₂ = 1.
        let layout = StateLayout::new(2, 1);
        let H_W = DMatrix::from_row_slice(2, 2, &[0.6, 0.8, -1.0, 0.0]);
        let H = extend_cell(&H_W, layout).unwrap();
        let x = DVector::from_vec(vec![1.5, 9.0, -7.0, 2.5, 4.0]);
        let pos = DVector::from_vec(vec![x[layout.x_index()], x[layout.y_index()]]);
        assert_relative_eq!(&H * &x, &H_W * pos, epsilon = 1e-15);
        assert!(extend_cell(&DMatrix::zeros(2, 3), layout).is_err());
    }
}
