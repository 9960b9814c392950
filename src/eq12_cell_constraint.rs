//! Eq. (12): the Voronoi-cell constraint over the horizon, and the extended cell.
//!
//! $$ H_{i,u} G_u U_i(k) \le \theta_{i,u}(k) - H_{i,u} F \hat x_i(k)
//!    - H_{i,u}\,(G_\varepsilon E_i(k) + G_\gamma \Gamma_i(k)), \qquad
//!    H_{i,u} = I_{N_p} \otimes H_i, \quad \theta_{i,u} = 1_{N_p} \otimes \theta_i $$
//!
//! The extended cell `H_i ∈ ℝ^{s×n}` (§2.2) is `H_{i,W} ∈ ℝ^{s×2}` with
//! `n₁` zero columns inserted after its first column and `n₂` after its
//! second, so that `H_i x = H_{i,W} [x; y]` for the layout
//! [`StateLayout`].

use nalgebra::DMatrix;

use crate::eq01_continuous_model::StateLayout;
use crate::linalg::{check_shape, InputError};

/// The extended cell matrix `H_i` of §2.2 from the planar `H_{i,W}`.
///
/// Column `0` of `H_i` is column `0` of `H_{i,W}`, column `1 + n₁` is
/// column `1`, every other column is zero.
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
