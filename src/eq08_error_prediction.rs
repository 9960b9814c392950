//! Eq. (8): the stacked prediction of the estimation error.
//!
//! $$ E\_i(k+1) = F\_\varepsilon \varepsilon\_i(k) + G\_\delta^\varepsilon \Delta\_i(k) -
//!    G\_\gamma^\varepsilon \Gamma\_i(k) $$
//!
//! It is (4) unrolled `N_p` times. The paper prints `G_δ^ε` as `G_ε^ε` in
//! (8) (`docs/errata.md#e1`).

use nalgebra::{DMatrix, DVector};

use crate::eq09_block_toeplitz::{block_toeplitz, stacked_powers};
use crate::linalg::{check_shape, check_vec_len, InputError};

/// The matrices `F_ε`, `G_δ^ε`, `G_γ^ε` of (8).
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorPrediction {
    /// `F_ε = [A_L; …; A_L^{N_p}]` (`n N_p × n`).
    pub F_eps: DMatrix<f64>,
    /// `G_δ^ε`: (9) with `A → A_L`, `B → I_n` (`n N_p × n N_p`), unit
    /// lower block-triangular.
    pub G_delta_eps: DMatrix<f64>,
    /// `G_γ^ε`: (9) with `A → A_L`, `B → L` (`n N_p × p N_p`).
    pub G_gamma_eps: DMatrix<f64>,
    /// The horizon `N_p`.
    pub N_p: usize,
}

impl ErrorPrediction {
    /// Builds (8) from `A_L = A − L C` and `L`.
    ///
    /// # Errors
    /// [`InputError`] on inconsistent dimensions, non-finite entries or
    /// `N_p = 0`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq08_error_prediction::ErrorPrediction;
    /// let a_l = DMatrix::from_element(1, 1, 0.5);
    /// let l = DMatrix::from_element(1, 1, 0.3);
    /// let pred = ErrorPrediction::new(&a_l, &l, 2).unwrap();
    /// assert_eq!(pred.F_eps.as_slice(), &[0.5, 0.25]);
    /// assert_eq!(pred.G_delta_eps[(1, 0)], 0.5);
    /// ```
    pub fn new(A_L: &DMatrix<f64>, L: &DMatrix<f64>, N_p: usize) -> Result<Self, InputError> {
        let n = A_L.nrows();
        check_shape("L", L, n, L.ncols())?;
        Ok(Self {
            F_eps: stacked_powers(A_L, N_p)?,
            G_delta_eps: block_toeplitz(A_L, &DMatrix::identity(n, n), N_p)?,
            G_gamma_eps: block_toeplitz(A_L, L, N_p)?,
            N_p,
        })
    }

    /// State dimension `n`.
    #[must_use]
    pub fn n(&self) -> usize {
        self.F_eps.ncols()
    }

    /// Computes the prediction `E(k+1)` of Eq. (8).
    ///
    /// # Errors
    /// [`InputError::Shape`] if a vector has the wrong length.
    pub fn predict(
        &self,
        eps: &DVector<f64>,
        Delta: &DVector<f64>,
        Gamma: &DVector<f64>,
    ) -> Result<DVector<f64>, InputError> {
        check_vec_len("eps", eps, self.n())?;
        check_vec_len("Delta", Delta, self.G_delta_eps.ncols())?;
        check_vec_len("Gamma", Gamma, self.G_gamma_eps.ncols())?;
        Ok(&self.F_eps * eps + &self.G_delta_eps * Delta - &self.G_gamma_eps * Gamma)
    }
}
