//! The condensed QP of problem (10), solved by the dual active-set method of
//! Goldfarb & Idnani, warm-started from the previous active set.
//!
//! $$ \min\_x \tfrac12 x^\top P x + q^\top x \quad \text{s.t.} \quad G x \le h,
//!    \qquad P \succ 0 . $$
//!
//! The method (Goldfarb & Idnani, *A numerically stable dual method for
//! solving strictly convex quadratic programs*, Math. Programming 27 (1983)
//! 1–33, §3 with the factorisation of §4), its tie and tolerance rules, the
//! warm start and the handling of degenerate rows:
//! `docs/solvers.md#the-qp-back-ends`. From `x = −P⁻¹ q` and no active row
//! it adds the most violated row (over `‖g_i‖₂`) at each step, dropping a
//! row when a multiplier would turn negative; the dual objective rises at
//! every step, so the method terminates in exact arithmetic. An add or drop (one iteration) costs
//! `O(n² + n q)`, the violation scan `O(m n)`; a solve after a
//! [`QpStatus::Solved`] one of the same `(n, m)` starts from its active set
//! ([`ActiveSetBackend::last_start`] says whether it did).
//!
//! # Status mapping
//!
//! - [`QpStatus::Solved`]: no row violated beyond
//!   [`ActiveSetSettings::feasibility_tol`], and the answer, recomputed,
//!   passes the stationarity check at [`ActiveSetSettings::stationarity_tol`].
//! - [`QpStatus::Infeasible`]: a row dependent on the active ones with
//!   multipliers that certify no common point (`docs/solvers.md#method`; `A = ∅`
//!   for a zero row with `h_i < 0`).
//! - [`QpStatus::MaxIterations`]: as many adds and drops made as
//!   [`ActiveSetSettings::max_iterations`].
//! - [`QpStatus::NumericalError`]: a non-finite iterate, or a failed
//!   stationarity check (accuracy lost in the updates).
//!
//! A `P` that is not positive definite, malformed dimensions and non-finite
//! data are [`QpError`]s, not statuses.

mod factor;
mod iteration;

use nalgebra::{DMatrix, DVector};

use super::{DenseQp, QpBackend, QpError, QpSolution, QpStatus};
use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_square, check_symmetric, check_vec_len,
    cholesky_certificate, InputError, Num,
};
use crate::prec::{
    ACTIVE_SET_DEPENDENCE_MAX, ACTIVE_SET_DEPENDENCE_REL, ACTIVE_SET_FEASIBILITY_REL,
    ACTIVE_SET_STATIONARITY_REL,
};
use factor::Factor;
use iteration::solve_core;

const BACKEND: &str = "active_set";

/// Settings of the dual active-set back end.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveSetSettings {
    /// Most adds and drops of one solve (default 1000; an MPC-sized QP,
    /// `n = 20`, `m = 120`, takes a few tens).
    pub max_iterations: u32,
    /// Relative primal and dual feasibility tolerance (default
    /// [`ACTIVE_SET_FEASIBILITY_REL`]).
    pub feasibility_tol: f64,
    /// Relative linear-dependence tolerance (default
    /// [`ACTIVE_SET_DEPENDENCE_REL`]; at most [`ACTIVE_SET_DEPENDENCE_MAX`],
    /// a rounding allowance: a larger one treats rows at visible angles as
    /// parallel).
    pub dependence_tol: f64,
    /// Relative stationarity tolerance of the final check (default
    /// [`ACTIVE_SET_STATIONARITY_REL`]).
    pub stationarity_tol: f64,
    /// Whether to start from the last optimal active set (default `true`).
    pub warm_start: bool,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            feasibility_tol: ACTIVE_SET_FEASIBILITY_REL,
            dependence_tol: ACTIVE_SET_DEPENDENCE_REL,
            stationarity_tol: ACTIVE_SET_STATIONARITY_REL,
            warm_start: true,
        }
    }
}

impl ActiveSetSettings {
    /// Sets [`ActiveSetSettings::max_iterations`].
    #[must_use]
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets [`ActiveSetSettings::warm_start`].
    #[must_use]
    pub fn with_warm_start(mut self, warm_start: bool) -> Self {
        self.warm_start = warm_start;
        self
    }

    /// Sets [`ActiveSetSettings::feasibility_tol`].
    #[must_use]
    pub fn with_feasibility_tol(mut self, tol: f64) -> Self {
        self.feasibility_tol = tol;
        self
    }

    /// Sets [`ActiveSetSettings::dependence_tol`].
    #[must_use]
    pub fn with_dependence_tol(mut self, tol: f64) -> Self {
        self.dependence_tol = tol;
        self
    }

    /// Sets [`ActiveSetSettings::stationarity_tol`].
    #[must_use]
    pub fn with_stationarity_tol(mut self, tol: f64) -> Self {
        self.stationarity_tol = tol;
        self
    }

    /// Checks the tolerances (feasibility, stationarity in `(0, 1)`,
    /// dependence in `(0, ACTIVE_SET_DEPENDENCE_MAX]`) and `max_iterations ≥ 1`.
    ///
    /// # Errors
    /// [`InputError::OutOfRange`] naming the setting.
    pub fn validate(&self) -> Result<(), InputError> {
        for (name, value) in [
            ("feasibility_tol", self.feasibility_tol),
            ("stationarity_tol", self.stationarity_tol),
        ] {
            if !(value > 0.0 && value < 1.0) {
                return Err(InputError::OutOfRange {
                    name: name.to_owned(),
                    value,
                    expected: "(0, 1)".to_owned(),
                });
            }
        }
        let value = self.dependence_tol;
        if !(value > 0.0 && value <= ACTIVE_SET_DEPENDENCE_MAX) {
            return Err(InputError::OutOfRange {
                name: "dependence_tol".to_owned(),
                value,
                expected: format!(
                    "(0, {}], a rounding allowance",
                    Num(ACTIVE_SET_DEPENDENCE_MAX)
                ),
            });
        }
        if self.max_iterations == 0 {
            return Err(InputError::OutOfRange {
                name: "max_iterations".to_owned(),
                value: 0.0,
                expected: "[1, 2³²)".to_owned(),
            });
        }
        Ok(())
    }
}

/// How the last solve started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// From the unconstrained minimum (no usable previous active set).
    Cold,
    /// From the previous optimal active set: `kept` of its `offered` rows
    /// passed the independence and dual-feasibility checks.
    Warm {
        /// Rows kept.
        kept: usize,
        /// Rows offered.
        offered: usize,
    },
}

/// Cached factorisation of the Hessian.
#[derive(Debug, Clone)]
struct Hessian {
    /// The matrix as given.
    P: DMatrix<f64>,
    /// `L⁻ᵀ` with `P = L Lᵀ`.
    J0: DMatrix<f64>,
}

/// Workspaces sized by `(n, m)`.
#[derive(Debug, Clone)]
struct Workspace {
    factor: Factor,
    x: DVector<f64>,
    x_unc: DVector<f64>,
    n_plus: DVector<f64>,
    d: DVector<f64>,
    z: DVector<f64>,
    r: DVector<f64>,
    w: DVector<f64>,
    u: DVector<f64>,
    px: DVector<f64>,
    gtz: DVector<f64>,
    gx: DVector<f64>,
    norm1: Vec<f64>,
    norm2: Vec<f64>,
    active: Vec<usize>,
    is_active: Vec<bool>,
}

impl Workspace {
    fn new(n: usize, m: usize) -> Self {
        Self {
            factor: Factor::new(n),
            x: DVector::zeros(n),
            x_unc: DVector::zeros(n),
            n_plus: DVector::zeros(n),
            d: DVector::zeros(n),
            z: DVector::zeros(n),
            r: DVector::zeros(n),
            w: DVector::zeros(n),
            u: DVector::zeros(n),
            px: DVector::zeros(n),
            gtz: DVector::zeros(n),
            gx: DVector::zeros(m),
            norm1: vec![0.0; m],
            norm2: vec![0.0; m],
            active: Vec::with_capacity(n),
            is_active: vec![false; m],
        }
    }

    fn dims(&self) -> (usize, usize) {
        (self.x.len(), self.gx.len())
    }
}

/// The dense dual active-set (Goldfarb–Idnani) back end for `P ≻ 0`,
/// warm-started ([module documentation](self)); it keeps the factor of `P`
/// between solves.
///
/// # Example
/// ```
/// use ccmpc::qp::{active_set::ActiveSetBackend, DenseQp, QpBackend, QpStatus};
/// use nalgebra::{DMatrix, DVector};
/// // min ½‖x − (2, −3)‖² s.t. |x_i| ≤ 1: the projection (1, −1).
/// let qp = DenseQp {
///     P: DMatrix::identity(2, 2),
///     q: DVector::from_vec(vec![-2.0, 3.0]),
///     G: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]),
///     h: DVector::from_element(4, 1.0),
/// };
/// let mut solver = ActiveSetBackend::default();
/// let sol = solver.solve(&qp)?;
/// assert_eq!(sol.status, QpStatus::Solved);
/// assert!((sol.x[0] - 1.0).abs() < 1e-12 && (sol.x[1] + 1.0).abs() < 1e-12);
/// assert!((sol.z[0] - 1.0).abs() < 1e-12 && (sol.z[3] - 2.0).abs() < 1e-12);
/// # Ok::<(), ccmpc::qp::QpError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ActiveSetBackend {
    settings: ActiveSetSettings,
    hessian: Option<Hessian>,
    ws: Workspace,
    warm: Vec<usize>,
    warm_dims: Option<(usize, usize)>,
    last_start: Start,
}

impl Default for ActiveSetBackend {
    fn default() -> Self {
        Self::build(ActiveSetSettings::default())
    }
}

impl ActiveSetBackend {
    /// A back end with the given settings.
    ///
    /// # Errors
    /// [`QpError::Input`] when the settings fail
    /// [`ActiveSetSettings::validate`].
    pub fn new(settings: ActiveSetSettings) -> Result<Self, QpError> {
        settings.validate()?;
        Ok(Self::build(settings))
    }

    fn build(settings: ActiveSetSettings) -> Self {
        Self {
            settings,
            hessian: None,
            ws: Workspace::new(0, 0),
            warm: Vec::new(),
            warm_dims: None,
            last_start: Start::Cold,
        }
    }

    /// The settings in use.
    #[must_use]
    pub fn settings(&self) -> &ActiveSetSettings {
        &self.settings
    }

    /// The active set (rows of `G`) of the last [`QpStatus::Solved`] solve,
    /// the next warm start.
    #[must_use]
    pub fn active_set(&self) -> &[usize] {
        &self.warm
    }

    /// How the last solve started.
    #[must_use]
    pub fn last_start(&self) -> Start {
        self.last_start
    }

    /// Forgets the remembered active set: the next solve starts cold.
    pub fn clear_warm_start(&mut self) {
        self.warm.clear();
        self.warm_dims = None;
    }

    /// Factors and stores the Hessian `P` for [`ActiveSetBackend::solve_with`]
    /// (and for [`QpBackend::solve`] while its `P` equals this one).
    ///
    /// # Errors
    /// [`QpError::Input`] when `P` is not square, finite, symmetric or
    /// positive definite ([`InputError::NotPositiveDefinite`], from
    /// [`cholesky_certificate`]), [`QpError::Setup`] if the certified factor
    /// is singular; the stored Hessian is then cleared.
    pub fn set_hessian(&mut self, P: &DMatrix<f64>) -> Result<(), QpError> {
        self.hessian = None;
        check_square("P", P)?;
        check_finite("P", P)?;
        check_symmetric("P", P)?;
        let cert = cholesky_certificate("P", P)?;
        let n = P.nrows();
        let L_inv = cert
            .cholesky_factor
            .solve_lower_triangular(&DMatrix::identity(n, n))
            .ok_or_else(|| QpError::Setup {
                backend: BACKEND,
                message: "the Cholesky factor of P is singular".to_owned(),
            })?;
        self.hessian = Some(Hessian {
            P: P.clone(),
            J0: L_inv.transpose(),
        });
        Ok(())
    }

    /// Solves the QP with the Hessian stored by
    /// [`ActiveSetBackend::set_hessian`].
    ///
    /// # Errors
    /// [`QpError::Setup`] without a stored Hessian; [`QpError::Input`] when
    /// `q`, `G`, `h` do not match its dimension or are not finite.
    ///
    /// # Example
    /// ```
    /// use ccmpc::qp::{active_set::ActiveSetBackend, QpStatus};
    /// use nalgebra::{DMatrix, DVector};
    /// let mut solver = ActiveSetBackend::default();
    /// solver.set_hessian(&DMatrix::identity(1, 1))?;
    /// let G = DMatrix::from_row_slice(1, 1, &[1.0]);
    /// let h = DVector::from_vec(vec![1.0]);
    /// // min ½x² − 2x s.t. x ≤ 1: x = 1, z = 1 (by hand).
    /// let sol = solver.solve_with(&DVector::from_vec(vec![-2.0]), &G, &h)?;
    /// assert_eq!(sol.status, QpStatus::Solved);
    /// assert!((sol.x[0] - 1.0).abs() < 1e-14 && (sol.z[0] - 1.0).abs() < 1e-14);
    /// # Ok::<(), ccmpc::qp::QpError>(())
    /// ```
    pub fn solve_with(
        &mut self,
        q: &DVector<f64>,
        G: &DMatrix<f64>,
        h: &DVector<f64>,
    ) -> Result<QpSolution, QpError> {
        let Some(hess) = &self.hessian else {
            return Err(QpError::Setup {
                backend: BACKEND,
                message: "no Hessian stored: call set_hessian first".to_owned(),
            });
        };
        let n = hess.J0.nrows();
        check_vec_len("q", q, n)?;
        check_shape("G", G, h.len(), n)?;
        check_finite_vec("q", q)?;
        check_finite("G", G)?;
        check_finite_vec("h", h)?;
        Ok(self.run(q, G, h))
    }

    /// Runs the method on validated data with the stored Hessian.
    fn run(&mut self, q: &DVector<f64>, G: &DMatrix<f64>, h: &DVector<f64>) -> QpSolution {
        let Some(hess) = &self.hessian else {
            unreachable!("run is called with a stored Hessian only");
        };
        let dims = (q.len(), h.len());
        if self.ws.dims() != dims {
            self.ws = Workspace::new(dims.0, dims.1);
        }
        let warm = if self.settings.warm_start && self.warm_dims == Some(dims) {
            Some(self.warm.as_slice())
        } else {
            None
        };
        let (sol, start) = solve_core(&self.settings, hess, &mut self.ws, warm, q, G, h);
        self.last_start = start;
        if sol.status == QpStatus::Solved {
            self.warm.clear();
            self.warm.extend_from_slice(&self.ws.active);
            self.warm_dims = Some(dims);
        }
        sol
    }
}

impl QpBackend for ActiveSetBackend {
    fn name(&self) -> &'static str {
        BACKEND
    }

    /// Solves `qp`, refactoring `P` only when it differs from the stored one.
    ///
    /// # Errors
    /// [`QpError::Input`] for malformed data (from [`DenseQp::validate`])
    /// and for a `P` that is not positive definite; [`QpError::Setup`] for
    /// a certified Cholesky factor that is singular
    /// ([`ActiveSetBackend::set_hessian`]).
    fn solve(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        qp.validate()?;
        self.solve_validated(qp)
    }

    fn solve_validated(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        if self.hessian.as_ref().is_none_or(|c| c.P != qp.P) {
            self.set_hessian(&qp.P)?;
        }
        Ok(self.run(&qp.q, &qp.G, &qp.h))
    }
}

#[cfg(test)]
mod tests;
