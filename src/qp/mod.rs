//! Dense QPs of the condensed MPC problem (10), the crate's solver
//! outcomes, and the back ends that solve them.
//!
//! $$ \min\_x \tfrac12 x^\top P x + q^\top x \quad \text{s.t.} \quad G x \le h $$
//!
//! Every back end maps its statuses onto [`QpStatus`] (data, not errors);
//! only [`QpStatus::Solved`] is an optimum. [`kkt`] checks one with code
//! shared with no back end.

pub mod active_set;
mod clarabel_backend;
pub mod kkt;

pub use clarabel_backend::ClarabelBackend;
pub(crate) use clarabel_backend::{dense_to_csc, map_clarabel_status};

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::linalg::{
    check_finite, check_finite_vec, check_shape, check_symmetric, check_vec_len, InputError,
};

/// A dense convex QP `min ½ xᵀ P x + qᵀ x` s.t. `G x ≤ h`, `P` symmetric
/// positive semidefinite.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQp {
    /// Hessian `P` (`n × n`, symmetric).
    pub P: DMatrix<f64>,
    /// Linear term `q` (`n`).
    pub q: DVector<f64>,
    /// Constraint matrix `G` (`m × n`).
    pub G: DMatrix<f64>,
    /// Constraint bound `h` (`m`).
    pub h: DVector<f64>,
}

impl DenseQp {
    /// Number of decision variables `n`.
    #[must_use]
    pub fn n_vars(&self) -> usize {
        self.q.len()
    }

    /// Number of inequality constraints `m`.
    #[must_use]
    pub fn n_constraints(&self) -> usize {
        self.h.len()
    }

    /// Objective value `½ xᵀ P x + qᵀ x`.
    #[must_use]
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        0.5 * x.dot(&(&self.P * x)) + self.q.dot(x)
    }

    /// Checks dimensions, finiteness and the symmetry of `P`.
    ///
    /// # Errors
    /// [`InputError`] naming `P`, `q`, `G` or `h`.
    pub fn validate(&self) -> Result<(), InputError> {
        let n = self.q.len();
        check_shape("P", &self.P, n, n)?;
        check_shape("G", &self.G, self.h.len(), n)?;
        check_vec_len("h", &self.h, self.G.nrows())?;
        check_finite("P", &self.P)?;
        check_finite_vec("q", &self.q)?;
        check_finite("G", &self.G)?;
        check_finite_vec("h", &self.h)?;
        check_symmetric("P", &self.P)
    }
}

/// Outcome of a QP solve; only [`QpStatus::Solved`] is an optimum at the
/// requested accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum QpStatus {
    /// Optimal to the solver's tolerances.
    Solved,
    /// Meets the relaxed tolerances only (clarabel's `AlmostSolved`); never
    /// accepted silently as an optimum.
    AlmostSolved,
    /// A certificate of primal infeasibility was found.
    Infeasible,
    /// Infeasible to relaxed tolerances only.
    AlmostInfeasible,
    /// The objective is unbounded below (cannot happen for `P ≻ 0`).
    Unbounded,
    /// Unbounded to relaxed tolerances only.
    AlmostUnbounded,
    /// The iteration limit was reached first.
    MaxIterations,
    /// The time limit was reached first.
    MaxTime,
    /// The solver stopped on a numerical error (a singular factorisation, a
    /// step that lost feasibility, a cycling active set).
    NumericalError,
    /// The solver stopped because it made no progress.
    InsufficientProgress,
    /// The solver did not run, or was stopped by a callback.
    NotSolved,
}

impl QpStatus {
    /// `true` only for [`QpStatus::Solved`].
    #[must_use]
    pub fn is_solved(self) -> bool {
        self == QpStatus::Solved
    }

    /// `true` for [`QpStatus::Infeasible`] and [`QpStatus::AlmostInfeasible`].
    #[must_use]
    pub fn is_infeasible(self) -> bool {
        matches!(self, QpStatus::Infeasible | QpStatus::AlmostInfeasible)
    }
}

impl QpStatus {
    /// The status's [`Display`](std::fmt::Display) text, `snake_case`
    /// (`"solved"`, `"infeasible"`, …).
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            QpStatus::Solved => "solved",
            QpStatus::AlmostSolved => "almost_solved",
            QpStatus::Infeasible => "infeasible",
            QpStatus::AlmostInfeasible => "almost_infeasible",
            QpStatus::Unbounded => "unbounded",
            QpStatus::AlmostUnbounded => "almost_unbounded",
            QpStatus::MaxIterations => "max_iterations",
            QpStatus::MaxTime => "max_time",
            QpStatus::NumericalError => "numerical_error",
            QpStatus::InsufficientProgress => "insufficient_progress",
            QpStatus::NotSolved => "not_solved",
        }
    }
}

impl std::fmt::Display for QpStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// A back end's answer: the status and the last iterate (an optimum only
/// when [`QpStatus::Solved`]).
#[derive(Debug, Clone)]
pub struct QpSolution {
    /// The outcome.
    pub status: QpStatus,
    /// Primal iterate `x`.
    pub x: DVector<f64>,
    /// Multipliers `z ≥ 0` of `G x ≤ h` at the last iterate.
    pub z: DVector<f64>,
    /// Objective `½ xᵀ P x + qᵀ x` at `x`.
    pub objective: f64,
    /// Iterations the back end took.
    pub iterations: u32,
}

/// A QP that could not be handed to a back end at all.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum QpError {
    /// The problem data are malformed.
    #[error("invalid QP data: {0}")]
    Input(#[from] InputError),
    /// The back end refused the problem or its settings.
    #[error("the {backend} back end refused the problem: {message}")]
    Setup {
        /// Name of the back end.
        backend: &'static str,
        /// The back end's own message.
        message: String,
    },
}

/// A solver for [`DenseQp`]: [`ClarabelBackend`] (interior point, the
/// reference) or the dual active-set solver of [`active_set`].
pub trait QpBackend {
    /// Short name used in reports (`"clarabel"`, `"active_set"`).
    fn name(&self) -> &'static str;

    /// Solves `qp`; every solver conclusion, infeasibility included, is a
    /// [`QpSolution::status`], not an error.
    ///
    /// # Errors
    /// [`QpError`] when the data are malformed or the back end refuses them.
    fn solve(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError>;

    /// Solves a QP known to be well formed (shapes, finite, `P` symmetric),
    /// skipping [`DenseQp::validate`]; a malformed `qp` gives an unspecified
    /// but memory-safe result. The default forwards to [`QpBackend::solve`].
    ///
    /// # Errors
    /// As [`QpBackend::solve`], less the validation.
    fn solve_validated(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        self.solve(qp)
    }

    /// Whether every solve starts cold at a cost growing with the problem
    /// (interior point): the recursive safeguard then drops rows it proves
    /// redundant and finds its largest feasible back-off scaling by one LP,
    /// else bisects on a fixed row set (`docs/safety.md#the-formulation`).
    /// `false` unless overridden.
    fn is_interior_point(&self) -> bool {
        false
    }
}

/// A back end chosen at run time (e.g. from a scenario file), itself a
/// [`QpBackend`].
#[derive(Debug, Clone)]
// One per agent, never stored in bulk: the size difference is irrelevant.
#[allow(clippy::large_enum_variant)]
pub enum SelectedBackend {
    /// clarabel, the reference.
    Clarabel(ClarabelBackend),
    /// The dual active-set solver (boxed: it is large).
    ActiveSet(Box<active_set::ActiveSetBackend>),
}

impl SelectedBackend {
    /// Both back ends with default settings, under their report names.
    #[must_use]
    pub fn both() -> Vec<(&'static str, SelectedBackend)> {
        vec![
            (
                "clarabel",
                SelectedBackend::Clarabel(ClarabelBackend::default()),
            ),
            ("active_set", SelectedBackend::ActiveSet(Box::default())),
        ]
    }
}

impl QpBackend for SelectedBackend {
    fn name(&self) -> &'static str {
        match self {
            SelectedBackend::Clarabel(b) => b.name(),
            SelectedBackend::ActiveSet(b) => b.name(),
        }
    }

    fn solve(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        match self {
            SelectedBackend::Clarabel(b) => b.solve(qp),
            SelectedBackend::ActiveSet(b) => b.solve(qp),
        }
    }

    fn solve_validated(&mut self, qp: &DenseQp) -> Result<QpSolution, QpError> {
        match self {
            SelectedBackend::Clarabel(b) => b.solve_validated(qp),
            SelectedBackend::ActiveSet(b) => b.solve_validated(qp),
        }
    }

    fn is_interior_point(&self) -> bool {
        match self {
            SelectedBackend::Clarabel(b) => b.is_interior_point(),
            SelectedBackend::ActiveSet(b) => b.is_interior_point(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [QpStatus; 11] = [
        QpStatus::Solved,
        QpStatus::AlmostSolved,
        QpStatus::Infeasible,
        QpStatus::AlmostInfeasible,
        QpStatus::Unbounded,
        QpStatus::AlmostUnbounded,
        QpStatus::MaxIterations,
        QpStatus::MaxTime,
        QpStatus::NumericalError,
        QpStatus::InsufficientProgress,
        QpStatus::NotSolved,
    ];

    // Only `Solved` is an optimum; only the two infeasibility verdicts
    // are infeasible.
    #[test]
    fn only_solved_is_solved() {
        for s in ALL {
            assert_eq!(s.is_solved(), s == QpStatus::Solved, "{s:?}");
            assert_eq!(
                s.is_infeasible(),
                matches!(s, QpStatus::Infeasible | QpStatus::AlmostInfeasible),
                "{s:?}"
            );
        }
    }

    #[test]
    fn both_back_ends_are_named_and_solve() {
        // Each back end names itself as `both` does; min ½x² − x s.t. x ≤ ½
        // has x = ½ (by hand).
        let qp = DenseQp {
            P: DMatrix::from_element(1, 1, 1.0),
            q: DVector::from_element(1, -1.0),
            G: DMatrix::from_element(1, 1, 1.0),
            h: DVector::from_element(1, 0.5),
        };
        let mut names = Vec::new();
        for (name, mut b) in SelectedBackend::both() {
            assert_eq!(b.name(), name);
            let sol = b.solve(&qp).unwrap();
            assert_eq!(sol.status, QpStatus::Solved, "{name}");
            assert!((sol.x[0] - 0.5).abs() < 1e-6, "{name}: {}", sol.x[0]);
            names.push(name);
        }
        assert_eq!(names, ["clarabel", "active_set"]);
    }
}
