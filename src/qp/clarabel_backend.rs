//! The reference QP back end: clarabel's interior-point solver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use super::{DenseQp, QpBackend, QpError, QpSolution, QpStatus};
use crate::linalg::cholesky_certificate;

/// Maps a clarabel status onto [`QpStatus`] one to one
/// ([`status_for_hessian`] then corrects one verdict).
pub(crate) fn map_clarabel_status(status: SolverStatus) -> QpStatus {
    match status {
        SolverStatus::Solved => QpStatus::Solved,
        SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible => QpStatus::Infeasible,
        SolverStatus::AlmostPrimalInfeasible => QpStatus::AlmostInfeasible,
        SolverStatus::DualInfeasible => QpStatus::Unbounded,
        SolverStatus::AlmostDualInfeasible => QpStatus::AlmostUnbounded,
        SolverStatus::MaxIterations => QpStatus::MaxIterations,
        SolverStatus::MaxTime => QpStatus::MaxTime,
        SolverStatus::NumericalError => QpStatus::NumericalError,
        SolverStatus::InsufficientProgress => QpStatus::InsufficientProgress,
        SolverStatus::Unsolved | SolverStatus::CallbackTerminated => QpStatus::NotSolved,
    }
}

/// `status` corrected for `P ≻ 0`, under which a feasible QP has a
/// minimiser: a dual-infeasibility verdict ([`QpStatus::Unbounded`],
/// [`QpStatus::AlmostUnbounded`]) becomes [`QpStatus::NumericalError`]
/// (clarabel gives one for a far minimiser, e.g. `P = 10⁻⁸ I`,
/// `q = −10⁸ 1`, `x ≥ 0`, `x* = 10¹⁶ 1`). `P ≻ 0` is decided by
/// [`cholesky_certificate`] on that verdict only; for an LP (`P = 0`) the
/// verdict stands.
pub(crate) fn status_for_hessian(status: QpStatus, P: &DMatrix<f64>) -> QpStatus {
    match status {
        QpStatus::Unbounded | QpStatus::AlmostUnbounded if cholesky_certificate("P", P).is_ok() => {
            QpStatus::NumericalError
        }
        other => other,
    }
}

/// Compressed-column copy of a dense matrix, dropping exact zeros.
#[must_use]
pub(crate) fn dense_to_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    csc_filtered(m, |_, _| true)
}

/// Compressed-column copy of the upper triangle (diagonal included) of a
/// dense matrix, dropping exact zeros, as clarabel expects for `P`.
#[must_use]
pub(crate) fn upper_triangle_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    csc_filtered(m, |r, c| r <= c)
}

fn csc_filtered(m: &DMatrix<f64>, keep: impl Fn(usize, usize) -> bool) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(m.ncols() + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in 0..m.ncols() {
        for r in 0..m.nrows() {
            let v = m[(r, c)];
            if v != 0.0 && keep(r, c) {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}

/// clarabel as a [`QpBackend`]: `G x + s = h`, `s` in the non-negative cone.
#[derive(Debug, Clone)]
pub struct ClarabelBackend {
    settings: DefaultSettings<f64>,
}

impl Default for ClarabelBackend {
    fn default() -> Self {
        Self::new(default_settings())
    }
}

/// clarabel's defaults with printing off.
pub(crate) fn default_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap_or_default()
}

impl ClarabelBackend {
    /// A back end with the given clarabel settings.
    #[must_use]
    pub fn new(settings: DefaultSettings<f64>) -> Self {
        Self { settings }
    }

    /// The clarabel settings in use.
    #[must_use]
    pub fn settings(&self) -> &DefaultSettings<f64> {
        &self.settings
    }
}

impl QpBackend for ClarabelBackend {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    /// `true`: clarabel is an interior-point method.
    fn is_interior_point(&self) -> bool {
        true
    }

    fn solve(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        qp.validate()?;
        self.solve_validated(qp)
    }

    fn solve_validated(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        let p = upper_triangle_csc(&qp.P);
        let a = dense_to_csc(&qp.G);
        let cones = [SupportedConeT::NonnegativeConeT(qp.n_constraints())];
        let mut solver = DefaultSolver::new(
            &p,
            qp.q.as_slice(),
            &a,
            qp.h.as_slice(),
            &cones,
            self.settings.clone(),
        )
        .map_err(|e| QpError::Setup {
            backend: "clarabel",
            message: e.to_string(),
        })?;
        solver.solve();
        let sol = &solver.solution;
        let x = DVector::from_column_slice(&sol.x);
        Ok(QpSolution {
            status: status_for_hessian(map_clarabel_status(sol.status), &qp.P),
            objective: qp.objective(&x),
            z: DVector::from_column_slice(&sol.z),
            x,
            iterations: sol.iterations,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_qp_has_the_clipped_optimum() {
        // min ½‖x − (2, −3)‖² s.t. |x_i| ≤ 1: the projection (1, −1),
        // multipliers (1, 2) on the active bounds (derived by hand).
        let qp = DenseQp {
            P: DMatrix::identity(2, 2),
            q: DVector::from_vec(vec![-2.0, 3.0]),
            G: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]),
            h: DVector::from_element(4, 1.0),
        };
        let sol = ClarabelBackend::default().solve(&qp).unwrap();
        assert_eq!(sol.status, QpStatus::Solved);
        assert!((sol.x[0] - 1.0).abs() < 1e-7 && (sol.x[1] + 1.0).abs() < 1e-7);
        assert!((sol.z[0] - 1.0).abs() < 1e-6 && (sol.z[3] - 2.0).abs() < 1e-6);
    }

    #[test]
    fn contradictory_bounds_are_reported_infeasible() {
        // x ≤ −1 and −x ≤ −1 (x ≥ 1): no point.
        let qp = DenseQp {
            P: DMatrix::identity(1, 1),
            q: DVector::zeros(1),
            G: DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
            h: DVector::from_element(2, -1.0),
        };
        let sol = ClarabelBackend::default().solve(&qp).unwrap();
        assert!(sol.status.is_infeasible(), "{:?}", sol.status);
    }

    #[test]
    fn malformed_data_is_an_error_not_a_status() {
        let qp = DenseQp {
            P: DMatrix::identity(2, 2),
            q: DVector::zeros(2),
            G: DMatrix::zeros(1, 3),
            h: DVector::zeros(1),
        };
        let err = ClarabelBackend::default().solve(&qp).unwrap_err();
        assert_eq!(err.to_string(), "invalid QP data: G is 1×3, expected 1×2");
    }
}
