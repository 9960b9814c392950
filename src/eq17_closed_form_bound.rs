//! Eq. (17): the closed-form tightening bound `b`.
//!
//! $$ (b\_i(k))\_l = -\sqrt{\alpha\\,(M\_i)\_l\\, \Sigma\_\Xi(k)\\, (M\_i)\_l^\top} -
//!    (M\_i)\_l\\, \mu\_\Xi(k) $$
//!
//! It is the minimum of `−(M_i)_l Ξ` over the ellipsoid (14),
//! `Ξ = μ_Ξ + Σ_Ξ^{1/2} z`, `‖z‖₂ ≤ √α`, reached at `z ∝ Σ_Ξ^{1/2} M_lᵀ`
//! (Cauchy–Schwarz; Gavilan et al., 2012, §4); [`crate::eq14_bound_socp`]
//! solves (14) as a check. The paper's bold `α` is the scalar of (13)
//! (`docs/errata.md#e17`).
//!
//! **Two routes.** [`closed_form_bound`] evaluates (17) densely from
//! `M = H_{i,u} [G_ε G_γ]` (`O(s N_p d²)`, `d = (n+p) N_p`). As
//! `H_{i,u} = I_{N_p} ⊗ H_i` reads positions only, row `l s + j` of `M` is
//! `h_jᵀ G_{pos,l}` (`h_j` row `j` of `H_{i,W}`, `G_{pos,l}` the position
//! rows of block `l` of `G = [G_ε G_γ]`), so
//!
//! $$ (b_i)_{l s + j} = -\sqrt{\alpha\\, h_j^\top P_l h_j} - h_j^\top m_l,
//!    \qquad P_l = G_{pos,l}\\, \Sigma_\Xi\\, G_{pos,l}^\top, \quad
//!    m_l = G_{pos,l}\\, \mu_\Xi , $$
//!
//! with `P_l` (2×2) the position block of `(G Σ_Ξ Gᵀ)_{ll}`, computed by
//! [`PositionRows`], [`PositionRows::covariances`] (`O(N_p d²)`) and
//! [`block_bound`] (`O(s N_p)`); `proofs_tests/fast_routes.rs` checks that
//! the routes agree.

use nalgebra::{DMatrix, DVector};

use crate::eq01_continuous_model::StateLayout;
use crate::linalg::{
    check_finite, check_finite_vec, check_positive, check_shape, check_vec_len, InputError,
};

/// Computes the bound `b` of Eq. (17) densely, one entry per row of `M`.
///
/// # Errors
/// [`InputError`] on mismatched dimensions, non-finite entries, `α ≤ 0`, or
/// a negative `M_l Σ_Ξ M_lᵀ` (`Σ_Ξ` not positive semidefinite; certify it
/// with [`crate::prop2_positive_definite`]).
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// // One row, Σ = 4 I₂, μ = 0, M = [1, 0], α = 9: b = −√(9·4) = −6.
/// let b = ccmpc::eq17_closed_form_bound::closed_form_bound(
///     &DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
///     &(DMatrix::identity(2, 2) * 4.0),
///     &DVector::zeros(2),
///     9.0,
/// ).unwrap();
/// assert!((b[0] + 6.0).abs() < 1e-12);
/// ```
pub fn closed_form_bound(
    M: &DMatrix<f64>,
    Sigma_Xi: &DMatrix<f64>,
    mu_Xi: &DVector<f64>,
    alpha: f64,
) -> Result<DVector<f64>, InputError> {
    let d = Sigma_Xi.nrows();
    check_shape("Sigma_Xi", Sigma_Xi, d, d)?;
    check_shape("M", M, M.nrows(), d)?;
    check_vec_len("mu_Xi", mu_Xi, d)?;
    check_finite("M", M)?;
    check_finite("Sigma_Xi", Sigma_Xi)?;
    check_finite_vec("mu_Xi", mu_Xi)?;
    check_positive("alpha", alpha)?;
    let MS = M * Sigma_Xi;
    let mut b = -(M * mu_Xi);
    for l in 0..M.nrows() {
        let q = MS.row(l).dot(&M.row(l));
        if q < 0.0 {
            return Err(InputError::NotPositiveDefinite {
                name: "Sigma_Xi".to_owned(),
                min_eigenvalue: q / M.row(l).norm_squared(),
                margin: 0.0,
            });
        }
        b[l] -= (alpha * q).sqrt();
    }
    Ok(b)
}

/// The position rows `G_{pos}` of `G = [G_ε G_γ]`, ordered as
/// [`position_rows`](crate::eq12_cell_constraint::position_rows).
#[derive(Debug, Clone, PartialEq)]
pub struct PositionRows {
    /// `G_{pos}` (`2 N_p × d`).
    pub G_pos: DMatrix<f64>,
    /// The horizon `N_p`.
    pub N_p: usize,
}

impl PositionRows {
    /// Picks the position rows of `[G_ε G_γ]` for `layout`.
    ///
    /// # Errors
    /// [`InputError::Shape`] if `G_eps`, `G_gamma` do not have `n N_p` rows
    /// for some `N_p ≥ 1` (`n = layout.n()`).
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq01_continuous_model::StateLayout;
    /// use ccmpc::eq17_closed_form_bound::PositionRows;
    /// // n = 4 (layout (1, 1)), N_p = 2: rows 0, 2, 4, 6 of [G_ε G_γ].
    /// let g_eps = DMatrix::from_fn(8, 8, |i, j| (10 * i + j) as f64);
    /// let g_gam = DMatrix::from_fn(8, 4, |i, j| -((10 * i + j) as f64));
    /// let rows = PositionRows::new(&g_eps, &g_gam, StateLayout::new(1, 1)).unwrap();
    /// assert_eq!(rows.G_pos.shape(), (4, 12));
    /// assert_eq!(rows.G_pos[(1, 0)], 20.0); // row 2 of G_ε
    /// assert_eq!(rows.G_pos[(3, 9)], -61.0); // row 6 of G_γ, column 1
    /// ```
    pub fn new(
        G_eps: &DMatrix<f64>,
        G_gamma: &DMatrix<f64>,
        layout: StateLayout,
    ) -> Result<Self, InputError> {
        let n = layout.n();
        let rows = G_eps.nrows();
        if rows == 0 || rows % n != 0 {
            return Err(InputError::Shape {
                name: "G_eps".to_owned(),
                rows,
                cols: G_eps.ncols(),
                expected_rows: n * (rows / n).max(1),
                expected_cols: G_eps.ncols(),
            });
        }
        check_shape("G_gamma", G_gamma, rows, G_gamma.ncols())?;
        let N_p = rows / n;
        let (de, dg) = (G_eps.ncols(), G_gamma.ncols());
        let mut G_pos = DMatrix::zeros(2 * N_p, de + dg);
        for l in 0..N_p {
            for (a, idx) in [layout.x_index(), layout.y_index()].into_iter().enumerate() {
                let r = l * n + idx;
                G_pos
                    .view_mut((2 * l + a, 0), (1, de))
                    .copy_from(&G_eps.row(r));
                G_pos
                    .view_mut((2 * l + a, de), (1, dg))
                    .copy_from(&G_gamma.row(r));
            }
        }
        Ok(Self { G_pos, N_p })
    }

    /// Computes the position covariances `P_l = G_{pos,l} Σ_Ξ G_{pos,l}ᵀ`,
    /// `l = 0, …, N_p − 1`.
    ///
    /// # Errors
    /// [`InputError`] if `Sigma_Xi` is not a finite `d × d` matrix.
    pub fn covariances(&self, Sigma_Xi: &DMatrix<f64>) -> Result<Vec<[[f64; 2]; 2]>, InputError> {
        let d = self.G_pos.ncols();
        check_shape("Sigma_Xi", Sigma_Xi, d, d)?;
        check_finite("Sigma_Xi", Sigma_Xi)?;
        let W = &self.G_pos * Sigma_Xi;
        Ok((0..self.N_p)
            .map(|l| {
                let (gx, gy) = (self.G_pos.row(2 * l), self.G_pos.row(2 * l + 1));
                let xx = W.row(2 * l).dot(&gx);
                // The two off-diagonal products agree to rounding; their mean
                // keeps P_l exactly symmetric.
                let xy = 0.5 * (W.row(2 * l).dot(&gy) + W.row(2 * l + 1).dot(&gx));
                let yy = W.row(2 * l + 1).dot(&gy);
                [[xx, xy], [xy, yy]]
            })
            .collect())
    }

    /// Computes the position means `m_l = G_{pos,l} μ_Ξ`, `l = 0, …, N_p − 1`.
    ///
    /// # Errors
    /// [`InputError`] if `mu_Xi` is not a finite vector of length `d`.
    pub fn means(&self, mu_Xi: &DVector<f64>) -> Result<Vec<[f64; 2]>, InputError> {
        check_vec_len("mu_Xi", mu_Xi, self.G_pos.ncols())?;
        check_finite_vec("mu_Xi", mu_Xi)?;
        let g = &self.G_pos * mu_Xi;
        Ok((0..self.N_p).map(|l| [g[2 * l], g[2 * l + 1]]).collect())
    }
}

/// Computes the bound `b` of Eq. (17) from the position blocks, in `O(s N_p)`,
/// ordered as [`closed_form_bound`] on
/// [`HorizonCell::disturbance_map`](crate::eq12_cell_constraint::HorizonCell::disturbance_map).
///
/// # Errors
/// [`InputError`] if `H_W` is not `s × 2` and finite, `covariances` and
/// `means` do not have one entry per step, `α ≤ 0`, or a form
/// `h_jᵀ P_l h_j` is negative (`Σ_Ξ` not positive semidefinite) or
/// overflows ([`InputError::Overflow`] naming row `j` of `H_W`).
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq17_closed_form_bound::block_bound;
/// // One facet x ≤ θ, one step, P = diag(4, 1), m = (0.5, 0), α = 9:
/// // b = −√(9·4) − 0.5 = −6.5 (by hand).
/// let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
/// let b = block_bound(&h, &[[[4.0, 0.0], [0.0, 1.0]]], &[[0.5, 0.0]], 9.0).unwrap();
/// assert!((b[0] + 6.5).abs() < 1e-12);
/// ```
pub fn block_bound(
    H_W: &DMatrix<f64>,
    covariances: &[[[f64; 2]; 2]],
    means: &[[f64; 2]],
    alpha: f64,
) -> Result<DVector<f64>, InputError> {
    check_positive("alpha", alpha)?;
    let (q, mean) = row_forms(H_W, covariances, means)?;
    Ok(q.zip_map(&mean, |q, m| -(alpha * q).sqrt() - m))
}

/// Computes the block route's per-row `q_{l s + j} = h_jᵀ P_l h_j` and
/// `h_jᵀ m_l`, in the order of (12); also used by `crate::ext_tightening`.
///
/// # Errors
/// As [`block_bound`] (without `α`).
pub(crate) fn row_forms(
    H_W: &DMatrix<f64>,
    covariances: &[[[f64; 2]; 2]],
    means: &[[f64; 2]],
) -> Result<(DVector<f64>, DVector<f64>), InputError> {
    let s = H_W.nrows();
    check_shape("H_W", H_W, s, 2)?;
    check_finite("H_W", H_W)?;
    if means.len() != covariances.len() {
        return Err(InputError::Shape {
            name: "means".to_owned(),
            rows: means.len(),
            cols: 2,
            expected_rows: covariances.len(),
            expected_cols: 2,
        });
    }
    let rows = s * covariances.len();
    let (mut q, mut mean) = (DVector::zeros(rows), DVector::zeros(rows));
    for (l, (P, m)) in covariances.iter().zip(means).enumerate() {
        for j in 0..s {
            let (hx, hy) = (H_W[(j, 0)], H_W[(j, 1)]);
            let v = hx * (P[0][0] * hx + P[0][1] * hy) + hy * (P[1][0] * hx + P[1][1] * hy);
            // P_l is finite (certified): a non-finite form is the row's
            // overflow, not an eigenvalue.
            if !v.is_finite() {
                return Err(InputError::Overflow {
                    name: "H_W".to_owned(),
                    row: j,
                    quantity: format!("h_{j}ᵀ P_{} h_{j}", l + 1),
                    value: v,
                });
            }
            if v < 0.0 {
                return Err(InputError::NotPositiveDefinite {
                    name: "Sigma_Xi".to_owned(),
                    min_eigenvalue: v / (hx * hx + hy * hy),
                    margin: 0.0,
                });
            }
            q[l * s + j] = v;
            mean[l * s + j] = hx * m[0] + hy * m[1];
        }
    }
    Ok((q, mean))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn hand_derived_correlated_case() {
        // Σ = [[2, 1], [1, 2]], μ = (1, −1), α = 4, rows M₁ = (1, 1),
        // M₂ = (1, −1): M Σ Mᵀ = diag(6, 2), M μ = (0, 2), so
        // b = (−√24, −√8 − 2) (by hand).
        let M = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]);
        let S = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let mu = DVector::from_vec(vec![1.0, -1.0]);
        let b = closed_form_bound(&M, &S, &mu, 4.0).unwrap();
        assert_relative_eq!(b[0], -(24.0_f64).sqrt(), max_relative = 1e-14);
        assert_relative_eq!(b[1], -(8.0_f64).sqrt() - 2.0, max_relative = 1e-14);
    }

    #[test]
    fn an_indefinite_covariance_is_an_error_not_a_nan() {
        let M = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
        let S = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let err = closed_form_bound(&M, &S, &DVector::zeros(2), 1.0).unwrap_err();
        assert!(matches!(err, InputError::NotPositiveDefinite { .. }));
        assert!(closed_form_bound(&M, &DMatrix::identity(2, 2), &DVector::zeros(2), 0.0).is_err());
    }

    #[test]
    fn block_bound_matches_the_hand_derived_correlated_case() {
        // The case above in block form: one step, H_W = [[1, 1], [1, −1]],
        // P = [[2, 1], [1, 2]], m = (1, −1), α = 4: b = (−√24, −√8 − 2).
        let H = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]);
        let b = block_bound(&H, &[[[2.0, 1.0], [1.0, 2.0]]], &[[1.0, -1.0]], 4.0).unwrap();
        assert_relative_eq!(b[0], -(24.0_f64).sqrt(), max_relative = 1e-14);
        assert_relative_eq!(b[1], -(8.0_f64).sqrt() - 2.0, max_relative = 1e-14);
        let bad = block_bound(&H, &[[[1.0, 2.0], [2.0, 1.0]]], &[[0.0, 0.0]], 4.0);
        assert!(matches!(bad, Err(InputError::NotPositiveDefinite { .. })));
        assert!(block_bound(&H, &[[[1.0, 0.0], [0.0, 1.0]]], &[], 4.0).is_err());
    }

    #[test]
    fn semidefinite_directions_and_the_reported_eigenvalue() {
        // A direction without variance gets no tightening, b_l = −M_l μ, on
        // both routes; a negative variance is refused with its Rayleigh
        // quotient M_l Σ M_lᵀ / ‖M_l‖² (the row is scaled by 3 so that the
        // quotient (−2) differs from the form (−18)).
        let row = DMatrix::from_row_slice(1, 2, &[0.0, 3.0]);
        let mu = DVector::from_vec(vec![1.0, 2.0]);
        let psd = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.0]));
        // Exact in floating point: any tolerance would do.
        let b = closed_form_bound(&row, &psd, &mu, 4.0).unwrap();
        assert_relative_eq!(b[0], -6.0, max_relative = 1e-15);
        let P = [[1.0, 0.0], [0.0, 0.0]];
        let b = block_bound(&row, &[P], &[[1.0, 2.0]], 4.0).unwrap();
        assert_relative_eq!(b[0], -6.0, max_relative = 1e-15);
        // Each axis in turn (a zero entry of the row would hide a wrong
        // square of that entry).
        for (h, d) in [([0.0, 3.0], [1.0, -2.0]), ([3.0, 0.0], [-2.0, 1.0])] {
            let row = DMatrix::from_row_slice(1, 2, &h);
            let indefinite = DMatrix::from_diagonal(&DVector::from_column_slice(&d));
            let P = [[d[0], 0.0], [0.0, d[1]]];
            for err in [
                closed_form_bound(&row, &indefinite, &mu, 4.0).unwrap_err(),
                block_bound(&row, &[P], &[[1.0, 2.0]], 4.0).unwrap_err(),
            ] {
                match err {
                    InputError::NotPositiveDefinite { min_eigenvalue, .. } => {
                        assert_relative_eq!(min_eigenvalue, -2.0, max_relative = 1e-15);
                    }
                    other => panic!("expected NotPositiveDefinite, got {other}"),
                }
            }
        }
    }

    #[test]
    fn position_rows_follow_the_layout() {
        // Layout (2, 1): n = 5, x at 0, y at 3; N_p = 2.
        let g_eps = DMatrix::from_fn(10, 10, |i, j| (100 * i + j) as f64);
        let g_gam = DMatrix::from_fn(10, 2, |i, j| -((100 * i + j) as f64));
        let rows = PositionRows::new(&g_eps, &g_gam, StateLayout::new(2, 1)).unwrap();
        let picked: Vec<f64> = (0..4).map(|r| rows.G_pos[(r, 0)]).collect();
        assert_eq!(picked, vec![0.0, 300.0, 500.0, 800.0]);
        // An exact copy: any tolerance would do.
        assert_relative_eq!(rows.G_pos[(3, 11)], -801.0, max_relative = 1e-15);
        assert!(PositionRows::new(&DMatrix::zeros(9, 3), &g_gam, StateLayout::new(2, 1)).is_err());
    }
}
