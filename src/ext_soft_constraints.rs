//! Extension beyond the paper: exact soft constraints, softening rows of a
//! [`DenseQp`] with slacks priced by an exact (L1) penalty, for when even
//! the tightened cell constraint (12) admits no input
//! (`docs/errata.md#e9`). Slacks `σ ≥ 0` enter the softened rows
//! `G_c U ≤ h_c`; the other rows (the input set (10c) in the controller's
//! layout) stay hard:
//!
//! $$ \min\_{U,\\, \sigma} \\ \tfrac12 U^\top P U + q^\top U +
//!    \rho\\, \mathbf 1^\top \sigma + \tfrac12 \varepsilon\\, \sigma^\top \sigma
//!    \quad \text{s.t.} \quad G\_c U \le h\_c + \sigma, \quad
//!    G\_r U \le h\_r, \quad \sigma \ge 0 , $$
//!
//! which is itself a [`DenseQp`] in `x = [U; σ]`:
//!
//! $$ P^\prime = \begin{bmatrix} P & 0 \\\\ 0 & \varepsilon I \end{bmatrix}, \quad
//!    q^\prime = \begin{bmatrix} q \\\\ \rho \mathbf 1 \end{bmatrix}, \quad
//!    \begin{bmatrix} G\_c & -I \\\\ G\_r & 0 \\\\ 0 & -I \end{bmatrix}
//!    \begin{bmatrix} U \\\\ \sigma \end{bmatrix} \le
//!    \begin{bmatrix} h\_c \\\\ h\_r \\\\ 0 \end{bmatrix} . $$
//!
//! The rows keep their order in `G`, the `n_σ` rows `−σ ≤ 0` last: the
//! first `m` multipliers are those of the hard rows.
//!
//! # Exactness
//!
//! *If the hard problem is feasible and `ρ ≥ ‖λ*_c‖_∞`, the largest optimal
//! multiplier of the softened rows, the softened problem's optimum is
//! `(U*, 0)` with `U*` the hard optimum* (Kerrigan & Maciejowski, UKACC
//! Control 2000; Nocedal & Wright, *Numerical Optimization*, 2nd ed.,
//! §17.2); choose `ρ` above the largest multiplier expected
//! ([`multiplier_norm`]). The proof, the converse, and the bound on the
//! total slack when the hard problem is infeasible:
//! `docs/tightening.md#exact-softening`.
//!
//! # Back ends
//!
//! Both [`QpBackend`]s solve the softened problem; the dual active-set
//! method of [`crate::qp::active_set`] needs `P' ≻ 0`, which holds exactly
//! when `P ≻ 0` (hence `ε > 0`). A back end reused between the hard and the
//! softened problem starts cold at each switch.

use std::ops::Range;

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::linalg::{check_vec_len, InputError, Num};
use crate::prec::SOFT_MULTIPLIER_KKT_REL;
use crate::qp::kkt::kkt_residuals;
use crate::qp::{DenseQp, QpBackend, QpError, QpSolution, QpStatus};

/// Default L1 weight `ρ`, for the QP (10) on the §4 data.
///
/// More than twenty times the multipliers that decide exactness on the §4
/// QPs (`Q = diag(10, 1, 10, 1)`, `R = 100 I₂`; unit-normal rows: cost per
/// metre): `‖λ*_c‖_∞` ≤ about 220 when feasible (agents across their
/// quadrant, objectives at its centre and near its facets), `ν` ≤ about
/// 460 on stripes 0.5–2 m wide
/// (`proofs_tests/soft_constraints.rs`:
/// `section_4_multipliers_lie_below_the_default_rho`,
/// `section_4_infeasible_qps_reach_the_least_violation`). Other weights,
/// units or horizons need another `ρ` ([`multiplier_norm`]).
pub const DEFAULT_RHO: f64 = 1e4;

/// Default quadratic weight `ε`.
///
/// It sets, for `ρ < ν`, the accuracy of the total slack (off by at most
/// `ε V*² / (2ρ)`, relative `5·10⁻⁶` per metre of `V*` with
/// [`DEFAULT_RHO`]), and the conditioning of `P' = blkdiag(P, ε I)`: on the
/// §4 QPs the softened `U` is within `2·10⁻¹¹` of the hard optimum at
/// `ε = 0.1`, `4·10⁻⁹` at `10⁻³` (`proofs_tests/soft_constraints.rs`).
/// Keep `ε/ρ` near `10⁻⁵` when changing `ρ`.
pub const DEFAULT_EPSILON: f64 = 1e-1;

/// The weights of the slack penalty `ρ 1ᵀσ + ½ ε σᵀσ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftWeights {
    /// L1 weight `ρ > 0` (default [`DEFAULT_RHO`]): exact for
    /// `ρ ≥ ‖λ*_c‖_∞`.
    pub rho: f64,
    /// Quadratic weight `ε > 0` (default [`DEFAULT_EPSILON`]): strict
    /// convexity in `σ`.
    pub epsilon: f64,
}

impl Default for SoftWeights {
    fn default() -> Self {
        Self {
            rho: DEFAULT_RHO,
            epsilon: DEFAULT_EPSILON,
        }
    }
}

impl SoftWeights {
    /// Sets [`SoftWeights::rho`].
    #[must_use]
    pub fn with_rho(mut self, rho: f64) -> Self {
        self.rho = rho;
        self
    }

    /// Sets [`SoftWeights::epsilon`].
    #[must_use]
    pub fn with_epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }

    /// Checks that `ρ` and `ε` are positive and finite.
    ///
    /// # Errors
    /// [`SoftError::Input`] ([`InputError::OutOfRange`]) naming `rho` or
    /// `epsilon`.
    pub fn validate(&self) -> Result<(), SoftError> {
        for (name, value, why) in [
            ("rho", self.rho, "the L1 weight must be positive and finite"),
            (
                "epsilon",
                self.epsilon,
                "the quadratic weight must be positive and finite",
            ),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(InputError::OutOfRange {
                    name: name.to_owned(),
                    value,
                    expected: format!("(0, ∞): {why}"),
                }
                .into());
            }
        }
        Ok(())
    }
}

/// Why a QP could not be softened, or its multipliers not read.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SoftError {
    /// Malformed QP data, weights out of range, or a wrong vector length.
    #[error("invalid data: {0}")]
    Input(#[from] InputError),
    /// The range of rows to soften is empty.
    #[error("the softened rows {start}..{end} are empty: soften at least one row")]
    EmptyRows {
        /// First row of the range.
        start: usize,
        /// One past its last row.
        end: usize,
    },
    /// The range of rows to soften reaches past the QP's rows.
    #[error("the softened rows {start}..{end} exceed the QP's {rows} rows")]
    RowsOutOfRange {
        /// First row of the range.
        start: usize,
        /// One past its last row.
        end: usize,
        /// Rows of the QP.
        rows: usize,
    },
    /// The QP does not end with the input rows (10c) `U ≤ U_max`,
    /// `−U ≤ U_max` of [`crate::eq10_problem::qp_with_input_rows`].
    #[error("the QP is not in the layout of (10): {reason}")]
    NotProblem10 {
        /// What differs.
        reason: String,
    },
    /// The hard QP's solution is no optimum.
    #[error("the hard QP is {status}, not solved: its multipliers are no optimum's")]
    NotSolved {
        /// The back end's status.
        status: QpStatus,
    },
    /// The hard QP's solution fails the KKT check of [`crate::qp::kkt`].
    #[error(
        "the hard QP's solution fails the KKT check: residual {residual} exceeds \
         {tolerance}, so its multipliers are not to be trusted",
        residual = Num(*residual),
        tolerance = Num(*tolerance)
    )]
    Inaccurate {
        /// Largest scaled KKT residual.
        residual: f64,
        /// The tolerance, [`SOFT_MULTIPLIER_KKT_REL`].
        tolerance: f64,
    },
}

/// Checks that `rows` is a non-empty range of the `m` rows of a QP.
fn check_rows(rows: &Range<usize>, m: usize) -> Result<(), SoftError> {
    if rows.start >= rows.end {
        return Err(SoftError::EmptyRows {
            start: rows.start,
            end: rows.end,
        });
    }
    if rows.end > m {
        return Err(SoftError::RowsOutOfRange {
            start: rows.start,
            end: rows.end,
            rows: m,
        });
    }
    Ok(())
}

/// Returns the rows of the cell constraint (12) in a QP of the layout of
/// (10) ([`crate::eq10_problem::assemble_qp`],
/// [`crate::controller::Ccmpc::last_qp`]): the first `s N_p` rows, before
/// the `2 m N_p` input rows (10c) `U ≤ U_max`, `−U ≤ U_max`.
///
/// # Errors
/// [`SoftError::NotProblem10`] if the last `2 m N_p` rows are missing or
/// not `[I; −I]`; [`SoftError::EmptyRows`] if there is no cell row.
///
/// # Example
/// ```
/// use ccmpc::eq10_problem::{qp_with_input_rows, InputSet};
/// use ccmpc::ext_soft_constraints::problem_10_cell_rows;
/// use nalgebra::{DMatrix, DVector};
/// let set = InputSet::uniform(&DVector::from_vec(vec![0.5]), 2)?;
/// let qp = qp_with_input_rows(&DMatrix::identity(2, 2), &set, 3)?;
/// assert_eq!(problem_10_cell_rows(&qp)?, 0..3);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn problem_10_cell_rows(qp: &DenseQp) -> Result<Range<usize>, SoftError> {
    let (n, m) = (qp.n_vars(), qp.G.nrows());
    if m < 2 * n || qp.G.ncols() != n {
        return Err(SoftError::NotProblem10 {
            reason: format!(
                "G is {m}×{}, expected 2·{n} input rows over {n} variables",
                qp.G.ncols()
            ),
        });
    }
    let cells = m - 2 * n;
    for j in 0..2 * n {
        let sign = if j < n { 1.0 } else { -1.0 };
        let row = qp.G.row(cells + j);
        // `qp_with_input_rows` writes these entries as exact ±1 and 0.
        #[allow(clippy::float_cmp)]
        let ok = row
            .iter()
            .enumerate()
            .all(|(c, &v)| v == if c == j % n { sign } else { 0.0 });
        if !ok {
            return Err(SoftError::NotProblem10 {
                reason: format!(
                    "row {} of G is not the input row {}e_{}",
                    cells + j,
                    if j < n { "" } else { "−" },
                    j % n
                ),
            });
        }
    }
    check_rows(&(0..cells), m)?;
    Ok(0..cells)
}

/// Computes `‖λ*_c‖_∞`, the largest multiplier of the rows `rows` at a
/// solved hard QP: the `ρ` above which softening them is exact.
///
/// The multipliers are [`QpSolution::z`], accepted only if `(x, z)` passes
/// the KKT check of [`crate::qp::kkt`] at [`SOFT_MULTIPLIER_KKT_REL`];
/// negative entries (rounding) count as zero.
///
/// # Errors
/// [`SoftError::NotSolved`] unless `sol` is [`QpStatus::Solved`];
/// [`SoftError::Inaccurate`] if it fails the KKT check;
/// [`SoftError::Input`] for a malformed `hard` or `sol` of wrong
/// dimensions; [`SoftError::EmptyRows`], [`SoftError::RowsOutOfRange`] for
/// a bad range.
///
/// # Example
/// ```
/// use ccmpc::ext_soft_constraints::multiplier_norm;
/// use ccmpc::qp::{ClarabelBackend, DenseQp, QpBackend};
/// use nalgebra::{DMatrix, DVector};
/// // min ½x² − 2x s.t. x ≤ 1: x* = 1, λ* = 1 (by hand).
/// let qp = DenseQp {
///     P: DMatrix::identity(1, 1),
///     q: DVector::from_vec(vec![-2.0]),
///     G: DMatrix::identity(1, 1),
///     h: DVector::from_vec(vec![1.0]),
/// };
/// let sol = ClarabelBackend::default().solve(&qp)?;
/// assert!((multiplier_norm(&qp, &sol, 0..1)? - 1.0).abs() < 1e-7);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn multiplier_norm(
    hard: &DenseQp,
    sol: &QpSolution,
    rows: Range<usize>,
) -> Result<f64, SoftError> {
    hard.validate()?;
    check_rows(&rows, hard.n_constraints())?;
    if sol.status != QpStatus::Solved {
        return Err(SoftError::NotSolved { status: sol.status });
    }
    check_vec_len("x", &sol.x, hard.n_vars())?;
    check_vec_len("z", &sol.z, hard.n_constraints())?;
    let residual = kkt_residuals(hard, &sol.x, &sol.z).max();
    // NaN fails too.
    if residual.is_nan() || residual > SOFT_MULTIPLIER_KKT_REL {
        return Err(SoftError::Inaccurate {
            residual,
            tolerance: SOFT_MULTIPLIER_KKT_REL,
        });
    }
    Ok(sol
        .z
        .rows(rows.start, rows.len())
        .iter()
        .fold(0.0, |a, &z| a.max(z)))
}

/// A [`DenseQp`] with some rows softened exactly: the QP in `[U; σ]` of
/// the module docs, and its solutions read back as `(U, σ)`.
///
/// # Example
/// ```
/// use ccmpc::ext_soft_constraints::{SoftWeights, SoftenedQp};
/// use ccmpc::qp::{ClarabelBackend, DenseQp, QpStatus};
/// use nalgebra::{DMatrix, DVector};
/// // x ≤ −1 (soft) and −x ≤ −1 (hard, x ≥ 1): infeasible when hard, least
/// // violation 2 at x = 1 (by hand), whatever the cost ½x².
/// let hard = DenseQp {
///     P: DMatrix::identity(1, 1),
///     q: DVector::zeros(1),
///     G: DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
///     h: DVector::from_element(2, -1.0),
/// };
/// let soft = SoftenedQp::new(&hard, 0..1, SoftWeights::default())?;
/// let sol = soft.solve(&mut ClarabelBackend::default())?;
/// assert_eq!(sol.status, QpStatus::Solved);
/// assert!((sol.U[0] - 1.0).abs() < 1e-6 && (sol.total_slack() - 2.0).abs() < 1e-6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SoftenedQp {
    qp: DenseQp,
    n: usize,
    m: usize,
    rows: Range<usize>,
    weights: SoftWeights,
}

impl SoftenedQp {
    /// Softens the rows `rows` of `hard` with `weights` (module docs).
    ///
    /// # Errors
    /// [`SoftError::Input`] if [`DenseQp::validate`] or
    /// [`SoftWeights::validate`] fails; [`SoftError::EmptyRows`],
    /// [`SoftError::RowsOutOfRange`] for a bad range.
    pub fn new(
        hard: &DenseQp,
        rows: Range<usize>,
        weights: SoftWeights,
    ) -> Result<Self, SoftError> {
        hard.validate()?;
        weights.validate()?;
        let (n, m) = (hard.n_vars(), hard.n_constraints());
        check_rows(&rows, m)?;
        let ns = rows.len();
        let mut P = DMatrix::zeros(n + ns, n + ns);
        P.view_mut((0, 0), (n, n)).copy_from(&hard.P);
        P.view_mut((n, n), (ns, ns)).fill_diagonal(weights.epsilon);
        let mut q = DVector::from_element(n + ns, weights.rho);
        q.rows_mut(0, n).copy_from(&hard.q);
        let mut G = DMatrix::zeros(m + ns, n + ns);
        G.view_mut((0, 0), (m, n)).copy_from(&hard.G);
        let mut h = DVector::zeros(m + ns);
        h.rows_mut(0, m).copy_from(&hard.h);
        for j in 0..ns {
            G[(rows.start + j, n + j)] = -1.0;
            G[(m + j, n + j)] = -1.0;
        }
        Ok(Self {
            qp: DenseQp { P, q, G, h },
            n,
            m,
            rows,
            weights,
        })
    }

    /// Softens the cell rows (12) of a QP of the layout of (10)
    /// ([`problem_10_cell_rows`]), keeping the input rows (10c) hard.
    ///
    /// # Errors
    /// As [`problem_10_cell_rows`] and [`SoftenedQp::new`].
    pub fn problem_10(hard: &DenseQp, weights: SoftWeights) -> Result<Self, SoftError> {
        let rows = problem_10_cell_rows(hard)?;
        Self::new(hard, rows, weights)
    }

    /// The softened QP in `[U; σ]`, to hand to any [`QpBackend`].
    #[must_use]
    pub fn qp(&self) -> &DenseQp {
        &self.qp
    }

    /// The softened rows of the hard QP.
    #[must_use]
    pub fn rows(&self) -> Range<usize> {
        self.rows.clone()
    }

    /// The weights.
    #[must_use]
    pub fn weights(&self) -> SoftWeights {
        self.weights
    }

    /// Variables `n` of the hard QP (the length of `U`).
    #[must_use]
    pub fn n_hard_vars(&self) -> usize {
        self.n
    }

    /// Slacks `n_σ`, one per softened row.
    #[must_use]
    pub fn n_slacks(&self) -> usize {
        self.rows.len()
    }

    /// Splits `x = [U; σ]` into `U` and `σ`.
    ///
    /// # Errors
    /// [`SoftError::Input`] when `x` has not `n + n_σ` entries.
    pub fn split(&self, x: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>), SoftError> {
        check_vec_len("x", x, self.n + self.n_slacks())?;
        Ok((
            x.rows(0, self.n).into_owned(),
            x.rows(self.n, self.n_slacks()).into_owned(),
        ))
    }

    /// Returns each softened row's violation `max(0, g_iᵀ U − h_i)` at `U`,
    /// recomputed from the plan (the returned slacks `σ` carry the back
    /// end's rounding, by cancellation when `ρ/ε` is large).
    #[must_use]
    pub fn violations(&self, U: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(
            self.rows.len(),
            self.rows.clone().map(|i| {
                let g = self.qp.G.row(i);
                let v: f64 = (0..self.n).map(|c| g[c] * U[c]).sum();
                (v - self.qp.h[i]).max(0.0)
            }),
        )
    }

    /// Reads a solution of [`SoftenedQp::qp`] as `(U, σ)` and the hard
    /// rows' multipliers.
    ///
    /// # Errors
    /// [`SoftError::Input`] if `sol` has not the softened QP's dimensions.
    pub fn read(&self, sol: QpSolution) -> Result<SoftSolution, SoftError> {
        let (U, sigma) = self.split(&sol.x)?;
        check_vec_len("z", &sol.z, self.m + self.n_slacks())?;
        let violation = self.violations(&U);
        Ok(SoftSolution {
            status: sol.status,
            violation,
            U,
            sigma,
            z: sol.z.rows(0, self.m).into_owned(),
            objective: sol.objective,
            iterations: sol.iterations,
        })
    }

    /// Solves the softened QP with `backend` and splits the answer.
    ///
    /// # Errors
    /// [`QpError`] if the back end refuses the problem (the dual active-set
    /// method: `P` not positive definite), or [`QpError::Setup`] if its
    /// solution has not the softened problem's dimensions.
    pub fn solve<B: QpBackend + ?Sized>(&self, backend: &mut B) -> Result<SoftSolution, QpError> {
        // The QP was assembled from validated data (`new`): finite, the
        // right shapes, P' symmetric by construction.
        let sol = backend.solve_validated(&self.qp)?;
        self.read(sol).map_err(|e| QpError::Setup {
            backend: backend.name(),
            message: e.to_string(),
        })
    }
}

/// A solution of a [`SoftenedQp`], split.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftSolution {
    /// The back end's status; only [`QpStatus::Solved`] is an optimum.
    pub status: QpStatus,
    /// The decision `U` of the hard QP.
    pub U: DVector<f64>,
    /// The slacks `σ`, as returned (possibly below zero by the back end's
    /// feasibility tolerance).
    pub sigma: DVector<f64>,
    /// Each softened row's violation at `U`, `max(0, g_iᵀ U − h_i)`
    /// ([`SoftenedQp::violations`]).
    pub violation: DVector<f64>,
    /// Multipliers of the hard QP's rows `G U ≤ h (+ σ)`.
    pub z: DVector<f64>,
    /// Objective of the softened QP, `½UᵀPU + qᵀU + ρ1ᵀσ + ½εσᵀσ`.
    pub objective: f64,
    /// Iterations the back end took.
    pub iterations: u32,
}

impl SoftSolution {
    /// Returns the largest violation of a softened row by the plan `U`
    /// (`0` if the hard problem was feasible and `ρ` is large enough).
    #[must_use]
    pub fn max_slack(&self) -> f64 {
        self.violation.max()
    }

    /// Returns the total violation of the softened rows by the plan `U`
    /// (the least, `V*`, for `ρ` large enough).
    #[must_use]
    pub fn total_slack(&self) -> f64 {
        self.violation.sum()
    }
}

#[cfg(test)]
#[path = "ext_soft_constraints_tests.rs"]
mod tests;
