//! Eq. (14): the tightening bound solved numerically as a second-order-cone program.
//!
//! $$ (b\_i(k))\_l = \min\_{\Xi} \\; -(M\_i)\_l\\, \Xi \quad \text{s.t.} \quad
//!    (\Xi - \mu\_\Xi)^\top \Sigma\_\Xi^{-1} (\Xi - \mu\_\Xi) \le \alpha $$
//!
//! With `Σ_Ξ = L Lᵀ` the constraint is the cone `‖L⁻¹(Ξ − μ_Ξ)‖₂ ≤ √α`,
//! given to clarabel as `A Ξ + s = c`, `s ∈ K_soc`:
//!
//! $$ s = \begin{bmatrix} \sqrt\alpha \\\\ L^{-1}\Xi - L^{-1}\mu\_\Xi \end{bmatrix}
//!    \\;\Longleftrightarrow\\; A = \begin{bmatrix} 0 \\\\ -L^{-1} \end{bmatrix},\\;
//!    c = \begin{bmatrix} \sqrt\alpha \\\\ -L^{-1}\mu\_\Xi \end{bmatrix}. $$
//!
//! It is an independent check of the closed form (17).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::linalg::{
    check_finite, check_finite_vec, check_positive, check_shape, check_vec_len,
    cholesky_certificate, InputError,
};
use crate::qp::{dense_to_csc, QpStatus};

/// The bound problem could not be posed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SocpError {
    /// Malformed data, or `Σ_Ξ` not positive definite.
    #[error("invalid data for the bound problem (14): {0}")]
    Input(#[from] InputError),
    /// clarabel refused the problem.
    #[error("clarabel refused the bound problem (14): {0}")]
    Setup(String),
}

/// One row of (14) as solved by clarabel.
#[derive(Debug, Clone, PartialEq)]
pub struct SocpRow {
    /// The optimal value `(b)_l` (meaningful if `status` is `Solved`).
    pub b: f64,
    /// The minimiser `Ξ*`.
    pub Xi: DVector<f64>,
    /// The solver's outcome.
    pub status: QpStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Solves (14) for every row of `M`, one cone program per row (clarabel,
/// tolerances `1e-10`).
///
/// # Errors
/// [`SocpError::Input`] on malformed data or a `Σ_Ξ` without certified
/// Cholesky factor; [`SocpError::Setup`] if clarabel refuses the problem.
/// An unsolved row is reported in its [`SocpRow::status`], not as an error.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// let rows = ccmpc::eq14_bound_socp::socp_bound(
///     &DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
///     &(DMatrix::identity(2, 2) * 4.0),
///     &DVector::zeros(2),
///     9.0,
/// ).unwrap();
/// assert!(rows[0].status.is_solved());
/// assert!((rows[0].b + 6.0).abs() < 1e-6); // −√(9·4), the closed form (17)
/// ```
pub fn socp_bound(
    M: &DMatrix<f64>,
    Sigma_Xi: &DMatrix<f64>,
    mu_Xi: &DVector<f64>,
    alpha: f64,
) -> Result<Vec<SocpRow>, SocpError> {
    let d = Sigma_Xi.nrows();
    check_shape("M", M, M.nrows(), d)?;
    check_vec_len("mu_Xi", mu_Xi, d)?;
    check_finite("M", M)?;
    check_finite_vec("mu_Xi", mu_Xi)?;
    check_positive("alpha", alpha)?;
    let cert = cholesky_certificate("Sigma_Xi", Sigma_Xi)?;
    let L_inv = cert
        .cholesky_factor
        .solve_lower_triangular(&DMatrix::identity(d, d))
        .ok_or_else(|| SocpError::Setup("singular Cholesky factor".to_owned()))?;
    let mut A = DMatrix::zeros(d + 1, d);
    A.view_mut((1, 0), (d, d)).copy_from(&(-&L_inv));
    let mut c = DVector::zeros(d + 1);
    c[0] = alpha.sqrt();
    c.rows_mut(1, d).copy_from(&(-(&L_inv * mu_Xi)));
    let A_csc = dense_to_csc(&A);
    let P = CscMatrix::zeros((d, d));
    let cones = [SupportedConeT::SecondOrderConeT(d + 1)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| SocpError::Setup(e.to_string()))?;
    let mut rows = Vec::with_capacity(M.nrows());
    for l in 0..M.nrows() {
        let q: Vec<f64> = M.row(l).iter().map(|v| -v).collect();
        let mut solver = DefaultSolver::new(&P, &q, &A_csc, c.as_slice(), &cones, settings.clone())
            .map_err(|e| SocpError::Setup(e.to_string()))?;
        solver.solve();
        let sol = &solver.solution;
        rows.push(SocpRow {
            b: sol.obj_val,
            Xi: DVector::from_column_slice(&sol.x),
            status: crate::qp::map_clarabel_status(sol.status),
            iterations: sol.iterations,
        });
    }
    Ok(rows)
}
