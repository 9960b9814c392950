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
//! `Σ_{Γ,1} = blkdiag(Σ_γ, 0_{p(N_p−1)})` (printed `(p−1)N_p`,
//! `docs/errata.md#e5`), then wrongly calls the cross term `T Σ_Δ + Σ_Δ Tᵀ`
//! of `G_δ^ε = I + T` positive semidefinite ([`proof_cross_term`]). The
//! conclusion holds by congruence, `G_δ^ε` being unit lower triangular:
//! `G_δ^ε Σ_Δ G_δ^{εᵀ} ≻ 0` whenever `Σ_Δ ≻ 0` (Sylvester's law of inertia,
//! Horn & Johnson 1990, Thm. 4.5.8), and `S(k) ⪰` that term `≻ 0`
//! (`docs/errata.md#e3`, `docs/verification.md`). [`certify_sigma_Xi`]
//! checks `Σ_Ξ` itself, since (13) inverts it (`docs/errata.md#e6`).

use nalgebra::DMatrix;
use thiserror::Error;

use crate::eq15_disturbance_covariance::DisturbanceModel;
use crate::eq17_closed_form_bound::PositionRows;
use crate::linalg::{check_shape, cholesky_certificate, InputError, PdCertificate};

/// Proposition 2 fails on the given data.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Prop2Error {
    /// `Σ_Ξ` has no certified Cholesky factor (or is malformed).
    #[error("Proposition 2 fails: {0}")]
    NotPositiveDefinite(#[from] InputError),
    /// The `Σ_ε(k−1)` given to [`SigmaXiSplit::update`] is malformed or not
    /// certified positive definite (Proposition 1's invariant is broken).
    #[error("the error covariance: {0}")]
    ErrorCovariance(InputError),
}

/// Certifies `Σ_Ξ(k) ≻ 0` with a Cholesky factor and a smallest eigenvalue
/// above the rounding margin of [`cholesky_certificate`].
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

/// Computes the cross term `T Σ_Δ + Σ_Δ Tᵀ`, `T = G_δ^ε − I`, that the
/// paper's proof wrongly calls positive semidefinite.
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

/// Builds `Σ_{Γ,1} = blkdiag(Σ_γ, 0_{p(N_p−1)})`, the matrix with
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

/// Computes the Schur complement `S = Σ_E − C Σ_Γ⁻¹ Cᵀ` of the `Σ_Γ` block of
/// `Σ_Ξ = [[Σ_E, C], [Cᵀ, Σ_Γ]]`, `n_E` the size of `Σ_E`.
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

/// Certifies Proposition 2 at every step of one controller, by the split
/// `Σ_Ξ(k) = C + F̃ Σ_ε(k−1) F̃ᵀ`, `C` = (15)–(16) at `Σ_ε(k−1) = 0`,
/// `F̃ = [F_ε; 0]`.
///
/// `C` is certified once ([`SigmaXiSplit::new`]), so `λ_min(Σ_Ξ(k)) ≥
/// λ_min(C)` (Weyl's monotonicity theorem, Horn & Johnson 1990,
/// Cor. 4.3.3), checked by [`SigmaXiSplit::update`] against the margin of
/// [`cholesky_certificate`] for the norm
/// `‖C‖₂ + ‖F_ε‖₂² ‖Σ_ε(k−1)‖₂ ≥ ‖Σ_Ξ(k)‖₂`. The `P_l` of (17)
/// ([`PositionRows`]) split alike, `P_l = P_l(C) + K_l Σ_ε(k−1) K_lᵀ`,
/// `K = G_pos F̃` (`O(n² N_p)` per update).
#[derive(Debug, Clone)]
pub struct SigmaXiSplit {
    /// `λ_min(C)`.
    min_eigenvalue_C: f64,
    /// `‖C‖₂`.
    norm_C: f64,
    /// `‖F_ε‖₂²`.
    norm_F_sq: f64,
    /// The `P_l` of `C`.
    P_blocks_C: Vec<PositionCovariance>,
    /// `K = G_pos F̃` (`2 N_p × n`).
    K: DMatrix<f64>,
    /// Size `(n + p) N_p` of `Ξ`.
    dim_Xi: usize,
}

/// A 2 × 2 position covariance `P_l` of the block route of (17).
pub type PositionCovariance = [[f64; 2]; 2];

/// What [`SigmaXiSplit::update`] derives from one `Σ_ε(k−1)`.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitUpdate {
    /// A certified lower bound on `λ_min(Σ_Ξ(k))`: `λ_min(C)`.
    pub min_eigenvalue_bound: f64,
    /// The position covariances `P_l`, `l = 1 … N_p`.
    pub P_blocks: Vec<PositionCovariance>,
}

impl SigmaXiSplit {
    /// Certifies `C = Σ_Ξ|_{Σ_ε(k−1) = 0}` and precomputes `K` and the
    /// `P_l(C)`.
    ///
    /// # Errors
    /// [`Prop2Error::NotPositiveDefinite`] if `C` has no certified Cholesky
    /// factor or the data are malformed.
    ///
    /// # Example
    /// ```
    /// use ccmpc::PositionSetup;
    /// use ccmpc::eq17_closed_form_bound::PositionRows;
    /// use ccmpc::prop2_positive_definite::SigmaXiSplit;
    /// let setup = PositionSetup::paper_prediction().unwrap();
    /// let ctrl = setup.controller(Default::default()).unwrap();
    /// let pred = ctrl.prediction();
    /// let rows = PositionRows::new(&pred.G_eps, &pred.G_gamma, setup.plant.model().layout()).unwrap();
    /// let split = SigmaXiSplit::new(ctrl.disturbance(), &rows).unwrap();
    /// let m0 = setup.plant.initial_moments().unwrap();
    /// let up = split.update(m0.Sigma_eps()).unwrap();
    /// assert!(up.min_eigenvalue_bound > 0.0);
    /// assert_eq!(up.P_blocks.len(), 10);
    /// ```
    pub fn new(disturbance: &DisturbanceModel, rows: &PositionRows) -> Result<Self, Prop2Error> {
        let n = disturbance.pred.n();
        let C = disturbance.sigma_Xi(&DMatrix::zeros(n, n))?;
        let cert = certify_sigma_Xi(&C)?;
        let F = &disturbance.pred.F_eps;
        check_shape("G_pos", &rows.G_pos, rows.G_pos.nrows(), C.nrows())?;
        let norm_F = F.clone().singular_values().max();
        Ok(Self {
            min_eigenvalue_C: cert.min_eigenvalue,
            norm_C: cert.max_eigenvalue,
            norm_F_sq: norm_F * norm_F,
            P_blocks_C: rows.covariances(&C)?,
            K: rows.G_pos.columns(0, F.nrows()) * F,
            dim_Xi: C.nrows(),
        })
    }

    /// Computes the certified lower bound on `λ_min(Σ_Ξ(k))` and the blocks
    /// `P_l` for `Σ_ε(k−1)`.
    ///
    /// # Errors
    /// [`Prop2Error::ErrorCovariance`] if `Σ_ε(k−1)` is malformed or not
    /// certified positive definite; [`Prop2Error::NotPositiveDefinite`] if
    /// `λ_min(C)` does not exceed the rounding margin for `‖Σ_Ξ(k)‖₂`.
    pub fn update(&self, Sigma_eps_prev: &DMatrix<f64>) -> Result<SplitUpdate, Prop2Error> {
        let n = self.K.ncols();
        check_shape("Sigma_eps", Sigma_eps_prev, n, n).map_err(Prop2Error::ErrorCovariance)?;
        let cert_eps = cholesky_certificate("Sigma_eps", Sigma_eps_prev)
            .map_err(Prop2Error::ErrorCovariance)?;
        let norm = self.norm_C + self.norm_F_sq * cert_eps.max_eigenvalue;
        let margin = crate::prec::PD_MARGIN_FACTOR * self.dim_Xi as f64 * f64::EPSILON * norm;
        if self.min_eigenvalue_C <= margin {
            return Err(Prop2Error::NotPositiveDefinite(
                InputError::NotPositiveDefinite {
                    name: "Sigma_Xi".to_owned(),
                    min_eigenvalue: self.min_eigenvalue_C,
                    margin,
                },
            ));
        }
        let KS = &self.K * Sigma_eps_prev;
        let P_blocks = self
            .P_blocks_C
            .iter()
            .enumerate()
            .map(|(l, c)| {
                let (kx, ky) = (self.K.row(2 * l), self.K.row(2 * l + 1));
                let xx = KS.row(2 * l).dot(&kx);
                let xy = 0.5 * (KS.row(2 * l).dot(&ky) + KS.row(2 * l + 1).dot(&kx));
                let yy = KS.row(2 * l + 1).dot(&ky);
                [[c[0][0] + xx, c[0][1] + xy], [c[1][0] + xy, c[1][1] + yy]]
            })
            .collect();
        Ok(SplitUpdate {
            min_eigenvalue_bound: self.min_eigenvalue_C,
            P_blocks,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::PositionSetup;
    use crate::CcmpcSettings;
    use approx::assert_relative_eq;

    // The §4 prediction controller, its position rows and its split.
    fn section_4_split() -> (crate::Ccmpc, PositionRows, SigmaXiSplit) {
        let setup = PositionSetup::paper_prediction().unwrap();
        let ctrl = setup.controller(CcmpcSettings::default()).unwrap();
        let pred = ctrl.prediction();
        let rows =
            PositionRows::new(&pred.G_eps, &pred.G_gamma, setup.plant.model().layout()).unwrap();
        let split = SigmaXiSplit::new(ctrl.disturbance(), &rows).unwrap();
        (ctrl, rows, split)
    }

    #[test]
    fn the_update_margin_grows_with_the_error_covariance() {
        // The update's margin is that of norm ‖C‖₂ + ‖F_ε‖₂² ‖Σ_ε(k−1)‖₂:
        // with Σ_ε(k−1) = s I it refuses exactly beyond
        // s* = (λ_min(C) / (16 · dim · ε) − ‖C‖₂) / ‖F_ε‖₂² (nalgebra's spectra).
        let (ctrl, _, split) = section_4_split();
        let C = ctrl.disturbance().sigma_Xi(&DMatrix::zeros(4, 4)).unwrap();
        let eig = C.clone().symmetric_eigenvalues();
        let (lmin, lmax) = (eig.min(), eig.max());
        let f = ctrl
            .disturbance()
            .pred
            .F_eps
            .clone()
            .singular_values()
            .max()
            .powi(2);
        let dim = C.nrows() as f64;
        let s_star = (lmin / (crate::prec::PD_MARGIN_FACTOR * dim * f64::EPSILON) - lmax) / f;
        // Neither norm near 1, so that a sum and a product of the two terms
        // give different margins (the test tells them apart).
        assert!(
            s_star > 0.0 && (f - 1.0).abs() > 0.2 && (lmax - 1.0).abs() > 0.2,
            "s* {s_star:e}, ‖F‖² {f}, ‖C‖ {lmax}"
        );
        let at = |s: f64| split.update(&(DMatrix::identity(4, 4) * s));
        let below = at(0.9 * s_star).unwrap();
        assert_relative_eq!(below.min_eigenvalue_bound, lmin, max_relative = 1e-9);
        assert!(matches!(
            at(1.1 * s_star),
            Err(Prop2Error::NotPositiveDefinite(_))
        ));
    }

    #[test]
    fn sigma_Gamma_1_has_the_block_of_the_first_step_only() {
        let g = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
        for N_p in [0, 1, 3] {
            let S = sigma_Gamma_1(&g, N_p);
            assert_eq!(S.shape(), (2 * N_p, 2 * N_p));
            let mut expected = DMatrix::zeros(2 * N_p, 2 * N_p);
            if N_p > 0 {
                expected.view_mut((0, 0), (2, 2)).copy_from(&g);
            }
            assert_eq!(S, expected);
        }
    }

    #[test]
    fn the_split_equals_the_dense_route_and_bounds_the_spectrum() {
        // Against the dense route (15)–(16) on the §4 data: the P_l, and
        // λ_min(C) ≤ λ_min(Σ_Ξ(k)), for a Σ_ε(k−1) far from zero.
        let (ctrl, rows, split) = section_4_split();
        let Sigma_eps = DMatrix::from_fn(4, 4, |i, j| if i == j { 0.5 + i as f64 } else { 0.1 });
        let up = split.update(&Sigma_eps).unwrap();
        let Sigma_Xi = ctrl.disturbance().sigma_Xi(&Sigma_eps).unwrap();
        let dense = rows.covariances(&Sigma_Xi).unwrap();
        assert_eq!(up.P_blocks.len(), dense.len());
        for (a, b) in up.P_blocks.iter().zip(&dense) {
            for r in 0..2 {
                for c in 0..2 {
                    assert_relative_eq!(a[r][c], b[r][c], max_relative = 1e-10);
                }
            }
        }
        let lmin = Sigma_Xi.symmetric_eigenvalues().min();
        assert!(up.min_eigenvalue_bound > 0.0 && up.min_eigenvalue_bound <= lmin * (1.0 + 1e-9));
        // At Σ_ε(k−1) → 0 the bound is attained (C itself).
        let C = ctrl.disturbance().sigma_Xi(&DMatrix::zeros(4, 4)).unwrap();
        assert_relative_eq!(
            up.min_eigenvalue_bound,
            C.symmetric_eigenvalues().min(),
            max_relative = 1e-8
        );
        // A Σ_ε(k−1) that is not positive definite is refused by name.
        let err = split.update(&(-DMatrix::identity(4, 4))).unwrap_err();
        assert!(matches!(err, Prop2Error::ErrorCovariance(_)), "{err}");
        assert!(
            err.to_string()
                .contains("Sigma_eps is not positive definite"),
            "{err}"
        );
    }
}
