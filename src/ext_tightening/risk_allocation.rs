//! Extension beyond the paper: iterative risk allocation (Ono & Williams,
//! AAAI 2008; MIT-CSAIL-TR-2008-013).
//!
//! $$ \kappa\_i = \Phi^{-1}(1 - \delta\_i), \qquad \sum\_{i=1}^{s N\_p} \delta\_i \le 1 - P,
//!    \qquad b\_i = -\kappa\_i\\, \sigma\_i - h\_j^\top m\_l \quad (i = l s + j), $$
//!
//! with `σ_i = √(h_jᵀ P_l h_j)` ([`RowMoments`]): from the Bonferroni split
//! ([`super::bonferroni`]), each inactive row gives up risk and the active
//! rows share it, re-solving until the cost settles
//! ([`RiskAllocationSettings`]; Ono & Williams' Algorithm 1, step by step
//! in `docs/tightening.md#how-risk-allocation-iterates`).
//!
//! **Guarantee: joint over the horizon**: every allocation sums to at most
//! `1 − P` and row `i` is violated with probability exactly `δ_i` (Boole's
//! inequality); the returned iterate ([`RiskAllocationReport`]) is never
//! worse than the Bonferroni solve. It costs optimality, not the guarantee.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::{
    bonferroni, upper_quantile, upper_tail, CellStatistics, Level, RowBound, RowMoments,
    TighteningError, TighteningRule,
};

/// The rule of [`super::Tightening::RiskAllocation`]: the bound is iterated
/// by [`allocate`]; the uniform back-off (kept by the safeguard) is the
/// Bonferroni split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RiskAllocation;

impl TighteningRule for RiskAllocation {
    fn kappa(&self, level: &Level, rows: usize) -> Result<f64, TighteningError> {
        bonferroni::kappa(level.P, rows, level.N_p)
    }

    fn confidence(&self, N_p: usize, _dof: usize, kappa: f64, rows: usize) -> f64 {
        bonferroni::level_of(kappa, rows, N_p)
    }

    fn bound(
        &self,
        _level: &Level,
        cell: &CellStatistics<'_>,
        _kappa: f64,
    ) -> Result<RowBound, TighteningError> {
        let rows = RowMoments::new(cell.H_W, cell.covariances, cell.means)?;
        Ok(RowBound::Allocated(rows))
    }
}
use crate::linalg::InputError;
use crate::prec::ACTIVE_ROW_SLACK;

/// The settings of the iterative risk allocation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RiskAllocationSettings {
    /// Most QP solves per control step, the Bonferroni solve included
    /// (default 8; 1 is the Bonferroni policy).
    pub max_iterations: u32,
    /// The weight `λ ∈ [0, 1)` in `δ ← λ δ + (1 − λ) p` (default 0.5).
    pub lambda: f64,
    /// Stop when the cost changes by at most `cost_tolerance · max(1, |J|)`
    /// (default `1e-6`).
    pub cost_tolerance: f64,
}

impl Default for RiskAllocationSettings {
    fn default() -> Self {
        Self {
            max_iterations: 8,
            lambda: 0.5,
            cost_tolerance: 1e-6,
        }
    }
}

impl RiskAllocationSettings {
    /// Sets the iteration bound.
    #[must_use]
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Checks `max_iterations ≥ 1`, `0 ≤ λ < 1`, finite `cost_tolerance ≥ 0`.
    ///
    /// # Errors
    /// [`InputError::OutOfRange`] naming the setting.
    ///
    /// # Example
    /// ```
    /// use ccmpc::ext_tightening::RiskAllocationSettings;
    /// assert!(RiskAllocationSettings::default().validate().is_ok());
    /// let bad = RiskAllocationSettings { lambda: 1.0, ..Default::default() };
    /// assert!(bad.validate().unwrap_err().to_string().contains("lambda"));
    /// ```
    pub fn validate(&self) -> Result<(), InputError> {
        let out = |name: &str, value: f64, expected: &str| InputError::OutOfRange {
            name: name.to_owned(),
            value,
            expected: expected.to_owned(),
        };
        if self.max_iterations == 0 {
            return Err(out(
                "risk_allocation.max_iterations",
                0.0,
                "at least 1 QP solve",
            ));
        }
        if !(self.lambda >= 0.0 && self.lambda < 1.0) {
            return Err(out("risk_allocation.lambda", self.lambda, "[0, 1)"));
        }
        if !(self.cost_tolerance >= 0.0 && self.cost_tolerance.is_finite()) {
            return Err(out(
                "risk_allocation.cost_tolerance",
                self.cost_tolerance,
                "a finite number ≥ 0",
            ));
        }
        Ok(())
    }
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AllocationStop {
    /// The first (Bonferroni) solve had no optimum; the step has none.
    FirstSolveFailed,
    /// No row, or every row, was active: no risk to move.
    NothingToMove,
    /// The cost changed by at most the tolerance.
    Converged,
    /// `max_iterations` QPs were solved.
    IterationLimit,
    /// A re-solve had no optimum: the last accepted plan was kept.
    ResolveFailed,
}

/// What the iterative risk allocation did in one step.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskAllocationReport {
    /// The risk `δ_i` of each row (order of (12)) of the returned plan;
    /// `Σ δ_i ≤ budget`.
    pub delta: DVector<f64>,
    /// The budget `1 − P`.
    pub budget: f64,
    /// The Bonferroni risk per row, `(1 − P)/(s N_p)`.
    pub bonferroni_delta: f64,
    /// QP solves made, the Bonferroni solve included (`≤ max_iterations`).
    pub iterations: u32,
    /// Rows active at the returned plan.
    pub active_rows: usize,
    /// Why it stopped.
    pub stop: AllocationStop,
}

impl RiskAllocationReport {
    /// The risk spent, `Σ δ_i`.
    #[must_use]
    pub fn spent(&self) -> f64 {
        self.delta.sum()
    }
}

/// One QP solve for a given bound `b`, as the caller reports it.
#[derive(Debug, Clone)]
pub struct Trial<T> {
    /// Whether the QP was solved to optimality.
    pub solved: bool,
    /// Its optimal cost (ignored when not solved).
    pub cost: f64,
    /// The slack `h_i − G_i U*` of each cell row (ignored when not solved).
    pub slack: DVector<f64>,
    /// The caller's solution, handed back for the accepted trial.
    pub payload: T,
}

/// The result of [`allocate`].
#[derive(Debug, Clone)]
pub struct Allocated<T> {
    /// The accepted trial's payload (the first trial's if it failed).
    pub payload: T,
    /// The bound `b` of the accepted allocation.
    pub b: DVector<f64>,
    /// What the allocation did.
    pub report: RiskAllocationReport,
    /// Whether the accepted trial was the last `solve` call; if not, the
    /// caller's QP must be rewritten with [`Allocated::b`].
    pub is_last_trial: bool,
}

fn active(slack: &DVector<f64>) -> Vec<bool> {
    slack.iter().map(|&v| v <= ACTIVE_ROW_SLACK).collect()
}

/// Runs the iterative risk allocation (module docs), `solve(b)` solving the
/// QP with the cell rows tightened by `b`.
///
/// # Errors
/// [`TighteningError`] (through `E`) for invalid settings, `P ∉ (0, 1)`, no
/// rows, or `slack` of the wrong length; the errors of `solve`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::ext_tightening::{risk_allocation, RowMoments, TighteningError};
/// // Two rows x ≤ θ at two steps, σ = 1, mean 0: the first is active in
/// // every solve, the second has slack 10 (a stand-in for a QP).
/// let h = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
/// let I = [[1.0, 0.0], [0.0, 1.0]];
/// let rows = RowMoments::new(&h, &[I, I], &[[0.0, 0.0], [0.0, 0.0]]).unwrap();
/// let settings = risk_allocation::RiskAllocationSettings::default();
/// let mut cost = 1.0;
/// let out = risk_allocation::allocate(&rows, 0.9, &settings, |b: &DVector<f64>| {
///     cost *= 0.5; // a cost that keeps falling: the iteration limit stops it
///     Ok::<_, TighteningError>(risk_allocation::Trial {
///         solved: true,
///         cost,
///         slack: DVector::from_vec(vec![0.0, 10.0]),
///         payload: b.clone(),
///     })
/// }).unwrap();
/// assert!(out.report.spent() <= 0.1);
/// assert!(out.report.delta[0] > 0.05 && out.report.delta[1] < 0.05);
/// assert_eq!(out.report.iterations, settings.max_iterations);
/// ```
pub fn allocate<T, E: From<TighteningError>>(
    rows: &RowMoments,
    P: f64,
    settings: &RiskAllocationSettings,
    mut solve: impl FnMut(&DVector<f64>) -> Result<Trial<T>, E>,
) -> Result<Allocated<T>, E> {
    settings.validate().map_err(TighteningError::from)?;
    let R = rows.len();
    let delta_B = bonferroni::risk_per_row(P, rows.s, rows.N_p())?;
    let budget = 1.0 - P;
    let b = bonferroni::bound(rows, P)?;
    let trial = solve(&b)?;
    let check_slack = |t: &Trial<T>| -> Result<(), TighteningError> {
        crate::linalg::check_vec_len("slack", &t.slack, R)?;
        Ok(())
    };
    let mut delta = DVector::from_element(R, delta_B);
    let mut kappa =
        DVector::from_element(R, upper_quantile(delta_B).map_err(TighteningError::from)?);
    let report = |delta: &DVector<f64>, iterations, active_rows, stop| RiskAllocationReport {
        delta: delta.clone(),
        budget,
        bonferroni_delta: delta_B,
        iterations,
        active_rows,
        stop,
    };
    if !trial.solved {
        return Ok(Allocated {
            payload: trial.payload,
            b,
            report: report(&delta, 1, 0, AllocationStop::FirstSolveFailed),
            is_last_trial: true,
        });
    }
    check_slack(&trial)?;
    let mut is_active = active(&trial.slack);
    let mut slack = trial.slack;
    let mut cost = trial.cost;
    let mut accepted = (
        trial.payload,
        b,
        delta.clone(),
        is_active.iter().filter(|a| **a).count(),
    );
    let mut is_last_trial = true;
    let mut iterations = 1;
    let mut stop = AllocationStop::IterationLimit;
    while iterations < settings.max_iterations {
        let n_active = is_active.iter().filter(|a| **a).count();
        if n_active == 0 || n_active == R {
            stop = AllocationStop::NothingToMove;
            break;
        }
        // 3. Inactive rows give risk up, down to a convex combination of
        // their risk and their violation probability at the solution.
        let mut next = delta.clone();
        for i in (0..R).filter(|&i| !is_active[i]) {
            let p = upper_tail(kappa[i] + slack[i] / rows.sd[i]).min(delta[i]);
            next[i] = settings.lambda * delta[i] + (1.0 - settings.lambda) * p;
        }
        // 4. The active rows share what was freed, equally.
        let share = (budget - next.sum()).max(0.0) / n_active as f64;
        for i in (0..R).filter(|&i| is_active[i]) {
            next[i] += share;
        }
        if next.sum() > budget {
            // Rounding in the sum: give the active rows nothing this time.
            for i in (0..R).filter(|&i| is_active[i]) {
                next[i] = delta[i];
            }
        }
        if next.sum() > budget || next.iter().any(|d| !(*d > 0.0 && *d < 1.0)) {
            // Cannot happen (the inactive rows only give risk up); the last
            // accepted allocation stands.
            stop = AllocationStop::NothingToMove;
            break;
        }
        delta = next;
        for i in 0..R {
            kappa[i] = upper_quantile(delta[i]).map_err(TighteningError::from)?;
        }
        let b = DVector::from_fn(R, |i, _| -kappa[i] * rows.sd[i] - rows.mean[i]);
        let trial = solve(&b)?;
        iterations += 1;
        if !trial.solved {
            is_last_trial = false;
            stop = AllocationStop::ResolveFailed;
            break;
        }
        check_slack(&trial)?;
        is_active = active(&trial.slack);
        let keeps_bonferroni = (0..R).all(|i| !is_active[i] || delta[i] >= delta_B);
        let converged =
            (trial.cost - cost).abs() <= settings.cost_tolerance * trial.cost.abs().max(1.0);
        slack = trial.slack;
        cost = trial.cost;
        if keeps_bonferroni {
            let n = is_active.iter().filter(|a| **a).count();
            accepted = (trial.payload, b, delta.clone(), n);
            is_last_trial = true;
            if converged {
                stop = AllocationStop::Converged;
                break;
            }
        } else {
            is_last_trial = false;
        }
    }
    let (payload, b, delta_acc, n_active) = accepted;
    Ok(Allocated {
        payload,
        b,
        report: report(&delta_acc, iterations, n_active, stop),
        is_last_trial,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn two_steps() -> RowMoments {
        let h = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 0.0]);
        let I = [[1.0, 0.0], [0.0, 1.0]];
        RowMoments::new(&h, &[I, I], &[[0.0, 0.0], [0.0, 0.0]]).unwrap()
    }

    fn trial(solved: bool, cost: f64, slack: &[f64]) -> Trial<()> {
        Trial {
            solved,
            cost,
            slack: DVector::from_column_slice(slack),
            payload: (),
        }
    }

    #[test]
    fn the_first_solve_is_bonferroni_and_a_failed_one_ends_the_step() {
        let rows = two_steps();
        let s = RiskAllocationSettings::default();
        let mut calls = 0;
        let out = allocate(&rows, 0.9, &s, |b: &DVector<f64>| {
            calls += 1;
            let expected = bonferroni::bound(&rows, 0.9).unwrap();
            assert_eq!(b, &expected);
            Ok::<_, TighteningError>(trial(false, 0.0, &[0.0; 4]))
        })
        .unwrap();
        assert_eq!((calls, out.report.iterations), (1, 1));
        assert_eq!(out.report.stop, AllocationStop::FirstSolveFailed);
    }

    #[test]
    fn a_failed_resolve_keeps_the_accepted_allocation_within_budget() {
        let rows = two_steps();
        let s = RiskAllocationSettings::default();
        let mut k = 0;
        let out = allocate(&rows, 0.9, &s, |_b: &DVector<f64>| {
            k += 1;
            let solved = k < 3;
            Ok::<_, TighteningError>(trial(solved, 10.0 - k as f64, &[0.0, 1.0, 2.0, 0.0]))
        })
        .unwrap();
        assert_eq!(out.report.stop, AllocationStop::ResolveFailed);
        assert_eq!(out.report.iterations, 3);
        assert!(!out.is_last_trial);
        assert!(out.report.spent() <= out.report.budget);
        // Rows 0 and 3 were active in both solved trials: more than Bonferroni.
        let dB = out.report.bonferroni_delta;
        assert!(out.report.delta[0] > dB && out.report.delta[3] > dB);
        assert!(out.report.delta[1] < dB && out.report.delta[2] < dB);
        assert_eq!(out.report.active_rows, 2);
    }

    #[test]
    fn nothing_to_move_when_every_row_is_active_and_settings_are_checked() {
        let rows = two_steps();
        let s = RiskAllocationSettings::default();
        let out = allocate(&rows, 0.9, &s, |_b: &DVector<f64>| {
            Ok::<_, TighteningError>(trial(true, 1.0, &[0.0; 4]))
        })
        .unwrap();
        assert_eq!(
            (out.report.stop, out.report.iterations),
            (AllocationStop::NothingToMove, 1)
        );
        let bad = s.with_max_iterations(0);
        assert!(allocate(&rows, 0.9, &bad, |_b: &DVector<f64>| {
            Ok::<_, TighteningError>(trial(true, 1.0, &[0.0; 4]))
        })
        .is_err());
        let short = allocate(&rows, 0.9, &s, |_b: &DVector<f64>| {
            Ok::<_, TighteningError>(trial(true, 1.0, &[0.0; 3]))
        });
        assert!(short.is_err());
    }
}
