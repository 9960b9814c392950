//! Eq. (15): the covariance `Σ_Ξ` and the mean `μ_Ξ` of the disturbance vector `Ξ`.
//!
//! $$ \Sigma\_\Xi(k) = \begin{bmatrix} \Sigma\_E(k) & -G\_\gamma^\varepsilon \Sigma\_{\Gamma,L} \\\\
//!    -\Sigma\_{\Gamma,L}^\top G\_\gamma^{\varepsilon\top} & \Sigma\_\Gamma \end{bmatrix},
//!    \qquad \mu\_\Xi(k) = \begin{bmatrix} \mu\_E(k) \\\\ 0 \end{bmatrix} $$
//!
//! with `Ξ(k) = [E(k); Γ(k)]` and
//! `Cov(E(k), Γ(k)) = −G_γ^ε Cov(Γ(k−1), Γ(k)) = −G_γ^ε Σ_{Γ,L}` by (8).
//! The lower-left block is its transpose (printed `−Σ_{Γ,L}ᵀ G_γ^ε`,
//! `docs/errata.md#e4`). The mean is
//! `μ_E(k) = F_ε μ_ε(k−1) + G_δ^ε μ_Δ(k−1)`, `μ_Γ = 0` (`docs/errata.md#c5`).

use nalgebra::{DMatrix, DVector};

use crate::eq08_error_prediction::ErrorPrediction;
use crate::eq16_error_covariance::{ErrorCovariance, StackedNoise};
use crate::linalg::{check_finite_vec, check_vec_len, InputError};

/// The constant blocks of (15) and (16), computed once per controller.
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceModel {
    /// The error prediction matrices of (8).
    pub pred: ErrorPrediction,
    /// The stacked noise covariances.
    pub noise: StackedNoise,
    /// The constant part of (16).
    pub error_cov: ErrorCovariance,
    /// The upper-right block `Cov(E(k), Γ(k))` (`n N_p × p N_p`).
    pub cross: DMatrix<f64>,
}

impl DisturbanceModel {
    /// Precomputes the constant parts of (15)–(16).
    ///
    /// # Errors
    /// [`InputError::Shape`] if `pred` and `noise` disagree on dimensions.
    pub fn new(pred: ErrorPrediction, noise: StackedNoise) -> Result<Self, InputError> {
        let error_cov = ErrorCovariance::new(&pred, &noise)?;
        let cross = -(&pred.G_gamma_eps * &noise.Sigma_Gamma_L);
        Ok(Self {
            pred,
            noise,
            error_cov,
            cross,
        })
    }

    /// Size `(n + p) N_p` of `Ξ`.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.cross.nrows() + self.cross.ncols()
    }

    /// Computes `Σ_Ξ(k)` of Eq. (15) from `Σ_ε(k−1)`.
    ///
    /// # Errors
    /// [`InputError`] unless `Sigma_eps_prev` is finite, symmetric, `n × n`.
    pub fn sigma_Xi(&self, Sigma_eps_prev: &DMatrix<f64>) -> Result<DMatrix<f64>, InputError> {
        let Sigma_E = self.error_cov.sigma_E(&self.pred, Sigma_eps_prev)?;
        let (nN, pN) = self.cross.shape();
        let mut S = DMatrix::zeros(nN + pN, nN + pN);
        S.view_mut((0, 0), (nN, nN)).copy_from(&Sigma_E);
        S.view_mut((0, nN), (nN, pN)).copy_from(&self.cross);
        S.view_mut((nN, 0), (pN, nN))
            .copy_from(&self.cross.transpose());
        S.view_mut((nN, nN), (pN, pN))
            .copy_from(&self.noise.Sigma_Gamma);
        Ok(S)
    }

    /// Computes `μ_E(k)` from `μ_ε(k−1)` and
    /// `μ_Δ = [μ_δ(k−1); …; μ_δ(k+N_p−2)]` ([`constant_mu_Delta`]).
    ///
    /// # Errors
    /// [`InputError`] on a wrong length or a non-finite entry.
    pub fn mu_E(
        &self,
        mu_eps_prev: &DVector<f64>,
        mu_Delta: &DVector<f64>,
    ) -> Result<DVector<f64>, InputError> {
        check_vec_len("mu_eps", mu_eps_prev, self.pred.n())?;
        check_vec_len("mu_Delta", mu_Delta, self.pred.G_delta_eps.ncols())?;
        check_finite_vec("mu_eps", mu_eps_prev)?;
        check_finite_vec("mu_Delta", mu_Delta)?;
        Ok(&self.pred.F_eps * mu_eps_prev + &self.pred.G_delta_eps * mu_Delta)
    }

    /// Computes `μ_Ξ(k) = [μ_E(k); 0]` of Eq. (15) (`μ_Γ = 0`, Assumption 1).
    ///
    /// # Errors
    /// As [`DisturbanceModel::mu_E`].
    pub fn mu_Xi(
        &self,
        mu_eps_prev: &DVector<f64>,
        mu_Delta: &DVector<f64>,
    ) -> Result<DVector<f64>, InputError> {
        let mu_E = self.mu_E(mu_eps_prev, mu_Delta)?;
        let mut mu = DVector::zeros(self.dim());
        mu.rows_mut(0, mu_E.len()).copy_from(&mu_E);
        Ok(mu)
    }
}

/// Builds `μ_Δ = 1_{N_p} ⊗ μ_δ` for a perturbation constant over the horizon.
#[must_use]
pub fn constant_mu_Delta(mu_delta: &DVector<f64>, N_p: usize) -> DVector<f64> {
    let n = mu_delta.len();
    DVector::from_fn(n * N_p, |i, _| mu_delta[i % n])
}
