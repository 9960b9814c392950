//! Eq. (11): the condensed quadratic cost.
//!
//! $$ J(k) = U\_i(k)^\top (G\_u^\top Q G\_u + R)\\, U\_i(k) +
//!    2\\,(F \hat x\_i(k) + G\_\varepsilon \mu\_E(k) - X\_i^0)^\top Q\\, G\_u U\_i(k) $$
//!
//! It is (10a) with (7) substituted, less the terms free of `U`; an input
//! target `u⁰ ≠ 0` (§3.2) adds `−2 U⁰ᵀ R U`. In QP form,
//!
//! $$ P = 2\\,(G\_u^\top Q G\_u + R), \qquad
//!    q = 2\\,G\_u^\top Q\\,(F\hat x + G\_\varepsilon \mu\_E - X^0) - 2 R U^0 , $$
//!
//! so that `J(k) = ½ Uᵀ P U + qᵀ U` exactly (`docs/errata.md#c7`).

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_symmetric, check_vec_len,
    cholesky_certificate, symmetrize, InputError, Num,
};

/// Invalid cost weights.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CostError {
    /// A weight is malformed.
    #[error("invalid cost weight: {0}")]
    Input(#[from] InputError),
    /// `Q` has an eigenvalue below `−16 ε n max|Q_ij|` (rounding).
    #[error(
        "Q must be positive semidefinite, its smallest eigenvalue is {min_eigenvalue}",
        min_eigenvalue = Num(*min_eigenvalue)
    )]
    QNotPositiveSemidefinite {
        /// The smallest eigenvalue of `Q`.
        min_eigenvalue: f64,
    },
}

/// The weights `Q ∈ ℝ^{n N_p × n N_p}` and `R ∈ ℝ^{m N_p × m N_p}` of (10a).
///
/// Any symmetric `Q ⪰ 0`, `R ≻ 0` is accepted (the paper: diagonal `Q, R ≻ 0`).
#[derive(Debug, Clone, PartialEq)]
pub struct CostWeights {
    /// State weight `Q`.
    pub Q: DMatrix<f64>,
    /// Input weight `R`.
    pub R: DMatrix<f64>,
}

impl CostWeights {
    /// Validates the weights.
    ///
    /// # Errors
    /// [`CostError::Input`] if a weight is not square, symmetric and finite
    /// or `R` is not positive definite; [`CostError::QNotPositiveSemidefinite`].
    pub fn new(Q: DMatrix<f64>, R: DMatrix<f64>) -> Result<Self, CostError> {
        for (name, m) in [("Q", &Q), ("R", &R)] {
            check_finite(name, m)?;
            check_symmetric(name, m)?;
        }
        cholesky_certificate("R", &R)?;
        let min_eigenvalue = symmetrize(&Q).symmetric_eigenvalues().min();
        if min_eigenvalue
            < -crate::prec::PD_MARGIN_FACTOR * f64::EPSILON * Q.amax() * Q.nrows() as f64
        {
            return Err(CostError::QNotPositiveSemidefinite { min_eigenvalue });
        }
        Ok(Self { Q, R })
    }

    /// Builds `Q = I_{N_p} ⊗ diag(q)`, `R = I_{N_p} ⊗ diag(r)`, as in §4.2
    /// (`q = (10, 1, 10, 1)`, `r = (100, 100)`).
    ///
    /// # Errors
    /// As [`CostWeights::new`], and [`CostError::Input`] if `N_p = 0`.
    pub fn block_diagonal(
        q: &DVector<f64>,
        r: &DVector<f64>,
        N_p: usize,
    ) -> Result<Self, CostError> {
        crate::eq09_block_toeplitz::check_horizon(N_p)?;
        let I = DMatrix::identity(N_p, N_p);
        Self::new(
            I.kronecker(&DMatrix::from_diagonal(q)),
            I.kronecker(&DMatrix::from_diagonal(r)),
        )
    }
}

/// The constant QP data of the condensed cost (11).
#[derive(Debug, Clone, PartialEq)]
pub struct CondensedCost {
    /// Hessian `P`.
    pub P: DMatrix<f64>,
    /// `2 G_uᵀ Q` (`m N_p × n N_p`).
    pub QG2: DMatrix<f64>,
    /// `2 R`.
    pub R2: DMatrix<f64>,
}

impl CondensedCost {
    /// Builds the constant parts of (11).
    ///
    /// # Errors
    /// [`InputError::Shape`] if the weights do not match `G_u`.
    pub fn new(G_u: &DMatrix<f64>, weights: &CostWeights) -> Result<Self, InputError> {
        let (nN, mN) = G_u.shape();
        check_shape("Q", &weights.Q, nN, nN)?;
        check_shape("R", &weights.R, mN, mN)?;
        let QG2 = G_u.transpose() * &weights.Q * 2.0;
        let P = symmetrize(&(&QG2 * G_u + &weights.R * 2.0));
        Ok(Self {
            P,
            QG2,
            R2: &weights.R * 2.0,
        })
    }

    /// Computes the linear term `q` of (11) from the deviation
    /// `F x̂ + G_ε μ_E − X⁰` and `U⁰` (`None`: `U⁰ = 0`).
    ///
    /// # Errors
    /// [`InputError`] on wrong lengths or non-finite entries.
    pub fn linear_term(
        &self,
        deviation: &DVector<f64>,
        U0: Option<&DVector<f64>>,
    ) -> Result<DVector<f64>, InputError> {
        check_vec_len("F x_hat + G_eps mu_E - X0", deviation, self.QG2.ncols())?;
        check_finite_vec("F x_hat + G_eps mu_E - X0", deviation)?;
        let mut q = &self.QG2 * deviation;
        if let Some(U0) = U0 {
            check_vec_len("U0", U0, self.R2.nrows())?;
            check_finite_vec("U0", U0)?;
            q -= &self.R2 * U0;
        }
        Ok(q)
    }

    /// Evaluates (11), `J(k) = ½ Uᵀ P U + qᵀ U`.
    #[must_use]
    pub fn value(&self, q: &DVector<f64>, U: &DVector<f64>) -> f64 {
        0.5 * U.dot(&(&self.P * U)) + q.dot(U)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn cost_differences_equal_those_of_the_definition() {
        // Differences of (10a), (X̄ − X⁰)ᵀ Q (X̄ − X⁰) + (U − U⁰)ᵀ R (U − U⁰)
        // with X̄ = F x̂ + G_u U + G_ε μ_E, between two inputs equal those of
        // (11): a wrong factor 2, sign or transpose in P or q fails.
        let (nN, mN) = (6, 4);
        let G_u = DMatrix::from_fn(nN, mN, |i, j| ((i * 7 + j * 3) % 5) as f64 - 1.7);
        let Q = DMatrix::from_diagonal(&DVector::from_fn(nN, |i, _| 1.0 + i as f64));
        let R = DMatrix::from_diagonal(&DVector::from_fn(mN, |i, _| 0.5 + i as f64));
        let weights = CostWeights::new(Q.clone(), R.clone()).unwrap();
        let cost = CondensedCost::new(&G_u, &weights).unwrap();
        let free = DVector::from_fn(nN, |i, _| (i as f64 * 0.37).sin()); // F x̂ + G_ε μ_E − X⁰
        let U0 = DVector::from_fn(mN, |i, _| 0.1 * i as f64);
        let q = cost.linear_term(&free, Some(&U0)).unwrap();
        let definition = |U: &DVector<f64>| {
            let e = &free + &G_u * U;
            let du = U - &U0;
            e.dot(&(&Q * &e)) + du.dot(&(&R * &du))
        };
        let U1 = DVector::from_fn(mN, |i, _| 0.3 - 0.2 * i as f64);
        let U2 = DVector::from_fn(mN, |i, _| (i as f64).cos());
        assert_relative_eq!(
            cost.value(&q, &U1) - cost.value(&q, &U2),
            definition(&U1) - definition(&U2),
            max_relative = 1e-12
        );
        // Without U⁰ the linear term is the paper's 2 G_uᵀ Q (…).
        let q0 = cost.linear_term(&free, None).unwrap();
        assert_relative_eq!(q0, G_u.transpose() * &Q * &free * 2.0, max_relative = 1e-12);
        assert_relative_eq!(
            cost.P,
            (G_u.transpose() * &Q * &G_u + &R) * 2.0,
            max_relative = 1e-12
        );
    }

    #[test]
    fn weights_are_validated() {
        let bad_r = CostWeights::new(DMatrix::identity(2, 2), DMatrix::zeros(2, 2));
        assert!(bad_r
            .unwrap_err()
            .to_string()
            .contains("R is not positive definite"));
        let bad_q = CostWeights::new(
            DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, -1.0])),
            DMatrix::identity(2, 2),
        );
        assert!(matches!(
            bad_q,
            Err(CostError::QNotPositiveSemidefinite { .. })
        ));
        let psd_q = CostWeights::new(DMatrix::zeros(2, 2), DMatrix::identity(2, 2));
        assert!(psd_q.is_ok(), "Q = 0 is positive semidefinite");
    }
}
