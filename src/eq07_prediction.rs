//! Eq. (7): the stacked prediction of the estimated state.
//!
//! $$ \hat X\_i(k) = F \hat x\_i(k) + G\_u U\_i(k) + G\_\varepsilon E\_i(k) +
//!    G\_\gamma \Gamma\_i(k) $$
//!
//! with `X̂(k) = [x̂(k+1); …; x̂(k+N_p)]` and `U, E, Γ` stacked from `k`,
//! `E(k) = [ε(k); …; ε(k+N_p−1)]` (`docs/errata.md#c2`): (5) unrolled `N_p`
//! times.

use nalgebra::{DMatrix, DVector};

use crate::eq09_block_toeplitz::{block_toeplitz, stacked_powers};
use crate::linalg::{check_shape, check_vec_len, InputError};

/// The matrices `F`, `G_u`, `G_ε`, `G_γ` of (7).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatePrediction {
    /// `F = [A; A²; …; A^{N_p}]` (`n N_p × n`).
    pub F: DMatrix<f64>,
    /// `G_u`: (9) with `B` (`n N_p × m N_p`).
    pub G_u: DMatrix<f64>,
    /// `G_ε`: (9) with `B → L C` (`n N_p × n N_p`).
    pub G_eps: DMatrix<f64>,
    /// `G_γ`: (9) with `B → L` (`n N_p × p N_p`).
    pub G_gamma: DMatrix<f64>,
    /// The horizon `N_p`.
    pub N_p: usize,
}

impl EstimatePrediction {
    /// Builds (7) from `(A, B, C)` and the gain `L ∈ ℝ^{n×p}`
    /// (`docs/errata.md#e2`).
    ///
    /// # Errors
    /// [`InputError`] on inconsistent dimensions, non-finite entries or
    /// `N_p = 0`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq07_prediction::EstimatePrediction;
    /// let (a, b) = (DMatrix::from_element(1, 1, 1.0), DMatrix::from_element(1, 1, 0.5));
    /// let (c, l) = (DMatrix::from_element(1, 1, 1.0), DMatrix::from_element(1, 1, 0.2));
    /// let pred = EstimatePrediction::new(&a, &b, &c, &l, 3).unwrap();
    /// assert_eq!(pred.G_u.shape(), (3, 3));
    /// assert_eq!(pred.G_gamma[(2, 0)], 0.2); // A² L with A = 1
    /// ```
    pub fn new(
        A: &DMatrix<f64>,
        B: &DMatrix<f64>,
        C: &DMatrix<f64>,
        L: &DMatrix<f64>,
        N_p: usize,
    ) -> Result<Self, InputError> {
        let n = A.nrows();
        check_shape("C", C, C.nrows(), n)?;
        check_shape("L", L, n, C.nrows())?;
        Ok(Self {
            F: stacked_powers(A, N_p)?,
            G_u: block_toeplitz(A, B, N_p)?,
            G_eps: block_toeplitz(A, &(L * C), N_p)?,
            G_gamma: block_toeplitz(A, L, N_p)?,
            N_p,
        })
    }

    /// State dimension `n`.
    #[must_use]
    pub fn n(&self) -> usize {
        self.F.ncols()
    }

    /// Computes the prediction `X̂(k)` of Eq. (7).
    ///
    /// # Errors
    /// [`InputError::Shape`] if a vector has the wrong length.
    pub fn predict(
        &self,
        x_hat: &DVector<f64>,
        U: &DVector<f64>,
        E: &DVector<f64>,
        Gamma: &DVector<f64>,
    ) -> Result<DVector<f64>, InputError> {
        check_vec_len("x_hat", x_hat, self.n())?;
        check_vec_len("U", U, self.G_u.ncols())?;
        check_vec_len("E", E, self.G_eps.ncols())?;
        check_vec_len("Gamma", Gamma, self.G_gamma.ncols())?;
        Ok(&self.F * x_hat + &self.G_u * U + &self.G_eps * E + &self.G_gamma * Gamma)
    }
}

/// Builds `G_δ`, the Toeplitz matrix (9) of `(A, I_n)`, which adds the mean
/// `μ_δ` of [`crate::eq05_estimate_dynamics::estimate_step_feedforward`] to
/// (7):
///
/// $$ \hat X\_i(k) = F \hat x\_i(k) + G\_u U\_i(k) + G\_\varepsilon E\_i(k) +
///    G\_\gamma \Gamma\_i(k) + G\_\delta M\_\Delta, \qquad
///    M\_\Delta = \mathbf 1\_{N\_p} \otimes \mu\_\delta . $$
///
/// Extension beyond the paper (`crate::ext_offset_free`, policies
/// `feedforward` and `estimated`).
///
/// # Errors
/// [`InputError`] if `A` is not square and finite, or `N_p = 0`.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use ccmpc::eq07_prediction::feedforward_matrix;
/// // A = 2, N_p = 3: block (l, j) = A^{l−j} for j ≤ l.
/// let g = feedforward_matrix(&DMatrix::from_element(1, 1, 2.0), 3).unwrap();
/// assert_eq!(g.row(2).iter().copied().collect::<Vec<_>>(), vec![4.0, 2.0, 1.0]);
/// ```
pub fn feedforward_matrix(A: &DMatrix<f64>, N_p: usize) -> Result<DMatrix<f64>, InputError> {
    let n = A.nrows();
    block_toeplitz(A, &DMatrix::identity(n, n), N_p)
}
