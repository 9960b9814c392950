//! Proposition 2: `Σ_Ξ(k) ≻ 0`, as a certificate or a typed error.
//!
//! **Proposition 2.** *The covariance matrix `Σ_Ξ(k)` of (15) is positive
//! definite for all `k > 0`.*
//!
//! The paper's proof takes the Schur complement of `Σ_Γ ≻ 0` in (15),
//!
//! $$ S(k) = \Sigma\_E(k) - G\_\gamma^\varepsilon \Sigma\_{\Gamma,L} \Sigma\_\Gamma^{-1}
//!    \Sigma\_{\Gamma,L}^\top G\_\gamma^{\varepsilon\top}
//!    = F\_\varepsilon \Sigma\_\varepsilon(k-1) F\_\varepsilon^\top +
//!    G\_\delta^\varepsilon \Sigma\_\Delta G\_\delta^{\varepsilon\top} +
//!    G\_\gamma^\varepsilon \Sigma\_{\Gamma,1} G\_\gamma^{\varepsilon\top}, $$
//!
//! with `Σ_{Γ,1} = blkdiag(Σ_γ, 0_{p(N_p−1)})` (the paper prints the zero
//! block's size as `(p−1)N_p`, NOTES.md item 5), and then claims that
//! `G_δ^ε Σ_Δ G_δ^{εᵀ} ≻ 0` because, writing `G_δ^ε = I + T` with `T`
//! strictly lower block-triangular, the cross term `T Σ_Δ + Σ_Δ Tᵀ` is
//! positive semidefinite "since its eigenvalues are all 0". That step is
//! false: the cross term is symmetric with zero diagonal blocks, hence zero
//! trace, so whenever it is non-zero it has a negative eigenvalue
//! ([`proof_cross_term`] exhibits it on the §4 data). The conclusion holds
//! by congruence: `G_δ^ε` is unit lower triangular, hence invertible, so
//! `G_δ^ε Σ_Δ G_δ^{εᵀ} ≻ 0` whenever `Σ_Δ ≻ 0` (Sylvester's law of inertia,
//! Horn & Johnson 1990, Thm. 4.5.8), and `S(k) ⪰` that term `≻ 0`
//! (`docs/errata.md`).
//!
//! Numerically, [`certify_sigma_Xi`] checks the conclusion on the actual
//! matrix at run time: (13) inverts `Σ_Ξ` and a rounding-level eigenvalue
//! would make the bound meaningless (NOTES.md item 6).

use nalgebra::DMatrix;
use thiserror::Error;

use crate::linalg::{check_shape, cholesky_certificate, InputError, PdCertificate};

/// Proposition 2 fails on the given data.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Prop2Error {
    /// `Σ_Ξ` has no certified Cholesky factor (or is malformed).
    #[error("Proposition 2 fails: {0}")]
    NotPositiveDefinite(#[from] InputError),
}

/// Certifies `Σ_Ξ(k) ≻ 0` (Proposition 2) with a Cholesky factor and its
/// smallest eigenvalue above the rounding margin of
/// [`cholesky_certificate`].
///
/// # Errors
/// [`Prop2Error::NotPositiveDefinite`] with the smallest eigenvalue and the
/// margin it failed to exceed.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// let cert = ccmpc::prop2_positive_definite::certify_sigma_Xi(&DMatrix::identity(3, 3)).unwrap();
/// assert!(cert.min_eigenvalue > cert.margin);
/// ```
pub fn certify_sigma_Xi(Sigma_Xi: &DMatrix<f64>) -> Result<PdCertificate, Prop2Error> {
    Ok(cholesky_certificate("Sigma_Xi", Sigma_Xi)?)
}

/// The cross term `T Σ_Δ + Σ_Δ Tᵀ`, `T = G_δ^ε − I`, of the paper's proof,
/// which the proof wrongly calls positive semidefinite.
///
/// # Errors
/// [`InputError::Shape`] if the matrices are not square of one size.
pub fn proof_cross_term(
    G_delta_eps: &DMatrix<f64>,
    Sigma_Delta: &DMatrix<f64>,
) -> Result<DMatrix<f64>, InputError> {
    let d = G_delta_eps.nrows();
    check_shape("G_delta_eps", G_delta_eps, d, d)?;
    check_shape("Sigma_Delta", Sigma_Delta, d, d)?;
    let T = G_delta_eps - DMatrix::identity(d, d);
    Ok(&T * Sigma_Delta + Sigma_Delta * T.transpose())
}

/// `Σ_{Γ,1} = blkdiag(Σ_γ, 0_{p(N_p−1)})`, the matrix with
/// `Σ_Γ − Σ_{Γ,L} Σ_Γ⁻¹ Σ_{Γ,L}ᵀ = Σ_{Γ,1}` in the proof.
#[must_use]
pub fn sigma_Gamma_1(Sigma_gamma: &DMatrix<f64>, N_p: usize) -> DMatrix<f64> {
    let p = Sigma_gamma.nrows();
    let mut S = DMatrix::zeros(p * N_p, p * N_p);
    if N_p > 0 {
        S.view_mut((0, 0), (p, p)).copy_from(Sigma_gamma);
    }
    S
}

/// The Schur complement `S = Σ_E − C Σ_Γ⁻¹ Cᵀ` of the `Σ_Γ` block of
/// `Σ_Ξ = [[Σ_E, C], [Cᵀ, Σ_Γ]]`, where `n_E` is the size of `Σ_E`.
///
/// # Errors
/// [`InputError`] if `Σ_Ξ` is not square or its `Σ_Γ` block has no
/// certified Cholesky factor.
pub fn schur_complement(Sigma_Xi: &DMatrix<f64>, n_E: usize) -> Result<DMatrix<f64>, InputError> {
    let d = Sigma_Xi.nrows();
    check_shape("Sigma_Xi", Sigma_Xi, d, d)?;
    let pN = d.saturating_sub(n_E);
    let Sigma_Gamma = Sigma_Xi.view((n_E, n_E), (pN, pN)).into_owned();
    let cert = cholesky_certificate("Sigma_Gamma", &Sigma_Gamma)?;
    let C = Sigma_Xi.view((0, n_E), (n_E, pN)).into_owned();
    // C Σ_Γ⁻¹ Cᵀ = (L⁻¹ Cᵀ)ᵀ (L⁻¹ Cᵀ).
    let W = cert
        .cholesky_factor
        .solve_lower_triangular(&C.transpose())
        .ok_or_else(|| InputError::NotPositiveDefinite {
            name: "Sigma_Gamma".to_owned(),
            min_eigenvalue: cert.min_eigenvalue,
            margin: cert.margin,
        })?;
    Ok(Sigma_Xi.view((0, 0), (n_E, n_E)) - W.transpose() * W)
}
