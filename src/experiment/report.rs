//! What a run of the §4 closed loop reports: one row per agent per outer
//! step (`trajectory.csv`), a sample every 10 ms per agent (Fig. 3), and the
//! summary of §4.4's claims (`summary.json`), built in one pass per agent.

use std::collections::BTreeMap;
use std::io::Write;

use serde::{Deserialize, Serialize};

use super::scenario::{MuEpsPolicy, QpBackendChoice, Scenario, TargetPolicy};
use crate::deployment::AppliedInput;
use crate::qp::QpStatus;

/// The header of `trajectory.csv`, one row per agent per outer step.
pub const CSV_HEADER: &str =
    "t,agent,x,vx,y,vy,z,x_hat,vx_hat,y_hat,vy_hat,cx,cy,radius,status,solve_us";

/// One agent at one outer step: what `trajectory.csv` holds, plus the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// Time `k T_s^out`, s.
    pub t: f64,
    /// Agent index (0-based).
    pub agent: usize,
    /// True state `[x, v_x, y, v_y]`.
    pub state: [f64; 4],
    /// True altitude `z`.
    pub z: f64,
    /// The estimate `x̂(k)` sent to the controller.
    pub x_hat: [f64; 4],
    /// The Chebyshev centre of the cell.
    pub centre: [f64; 2],
    /// Its radius.
    pub radius: f64,
    /// The status of the QP whose plan was returned, or why there is none
    /// ([`crate::StepOutcome::status`]: `solved` for a softened step too).
    pub status: QpStatus,
    /// The outcome's label ([`crate::StepOutcome::label`]): `status`'s
    /// text, or `softened` for a softened step; what `trajectory.csv`'s
    /// `status` column and the status counts print.
    pub label: String,
    /// What was applied.
    pub applied: AppliedInput,
    /// The command `[φ, θ]` applied over the step, rad.
    pub command: [f64; 2],
    /// The optimal (or softened) plan `U*(k)` when the step had one
    /// (`m N_p`).
    pub plan: Option<Vec<f64>>,
    /// Wall time of the controller step, µs (not reproducible; excluded
    /// from golden snapshots).
    pub solve_us: f64,
    /// The cell's vertices.
    pub cell: Vec<[f64; 2]>,
}

/// One agent every 10 ms: the quantities of Fig. 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FineSample {
    /// Time, s.
    pub t: f64,
    /// Distance from the true position to the current Chebyshev centre, m.
    pub distance_to_centre: f64,
    /// Distance from the true to the estimated position, m.
    pub estimation_error: f64,
}

/// The figures §4.4 talks about, for one agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentSummary {
    /// Agent index.
    pub agent: usize,
    /// True position at the end of the run.
    pub final_position: [f64; 2],
    /// Its cell's Chebyshev centre at the last outer step.
    pub final_centre: [f64; 2],
    /// Distance between the two.
    pub final_distance: f64,
    /// Largest `‖(x − x̂, y − ŷ)‖` over every inner step, m.
    pub max_estimation_error: f64,
    /// Root mean square of the same, m.
    pub rms_estimation_error: f64,
    /// First time the true position came within 0.1 m of its centre, s.
    pub first_within_0_1: Option<f64>,
    /// Time after which it stayed within 0.1 m until the gust (or the end), s.
    pub settled_within_0_1: Option<f64>,
    /// First time within 0.01 m, s.
    pub first_within_0_01: Option<f64>,
    /// Time after which it stayed within 0.01 m until the gust (or the end), s.
    pub settled_within_0_01: Option<f64>,
    /// Mean of (position − centre) over the second half of the gust, m.
    pub gust_offset: Option<[f64; 2]>,
    /// Norm of `gust_offset`.
    pub gust_offset_norm: Option<f64>,
    /// Mean distance to the centre over the last quarter of the time after
    /// the gust, m.
    pub recovered_distance: Option<f64>,
    /// Outer steps per outcome label ([`StepRow::label`]: the QP's status,
    /// or `softened`).
    pub status_counts: BTreeMap<String, usize>,
    /// Outer steps whose infeasible QP was softened and the softened plan
    /// applied (extension beyond the paper, `infeasible = "soften"`).
    pub softened_steps: usize,
    /// Outer steps where the previous plan was applied shifted.
    pub shifted_plan_steps: usize,
    /// Outer steps where the clipped unconstrained optimum was applied.
    pub clipped_unconstrained_steps: usize,
    /// Inner steps with the true position outside the cell of the current
    /// outer step.
    pub inner_steps_outside_cell: usize,
    /// Largest distance outside that cell, m (0 if never outside).
    pub max_cell_violation: f64,
    /// Outer steps at which the agent's estimate lay outside `W`, so that
    /// its nearest point of `W` stood in for it in the tessellation.
    pub outer_steps_estimate_outside_region: usize,
    /// Outer steps at which the agent's generator coincided with another's
    /// (to `GEOM_COINCIDENT_REL · scale(W)`), so that their common cell was
    /// split by the tie-break rule (beyond the paper;
    /// `docs/robustness.md#coincident-generators`).
    pub outer_steps_tied: usize,
    /// Outer steps whose steady-state target (extension beyond the paper,
    /// `disturbance = "feedforward"` or `"estimated"`) needed an input
    /// outside (10c) and was clipped
    /// ([`crate::ext_offset_free::SteadyStateTarget::saturated`]); 0 under
    /// the paper's policy.
    pub outer_steps_target_saturated: usize,
}

/// What a run measured: the answers to §4.4's claims.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The scenario's name.
    pub scenario: String,
    /// Number of agents.
    pub agents: usize,
    /// Outer steps simulated.
    pub outer_steps: usize,
    /// The noise seed.
    pub seed: u64,
    /// Whether noise was simulated.
    pub noise_enabled: bool,
    /// The `μ_ε` policy.
    pub mu_eps_policy: MuEpsPolicy,
    /// The target policy.
    pub target_policy: TargetPolicy,
    /// The QP back end.
    pub qp_backend: QpBackendChoice,
    /// The tightening policy (extension beyond the paper; `paper` for §4).
    pub tightening: crate::ext_tightening::Tightening,
    /// How the gust's mean enters the controller (extension beyond the
    /// paper, [`crate::ext_offset_free`]; `paper` for §4).
    pub disturbance: crate::ext_offset_free::DisturbancePolicy,
    /// `α` of (13).
    pub alpha: f64,
    /// Outer steps per outcome label, all agents (as
    /// [`AgentSummary::status_counts`]).
    pub status_counts: BTreeMap<String, usize>,
    /// Infeasible QPs that were not softened, all agents.
    pub infeasible_steps: usize,
    /// Smallest distance between two true positions over every inner step, m.
    pub min_inter_agent_distance: f64,
    /// When it occurred, s.
    pub min_inter_agent_distance_t: f64,
    /// Inner steps, all agents, with a true position outside its cell.
    pub inner_steps_outside_cell: usize,
    /// Outer steps (rounds) with at least one group of coincident
    /// generators, whose cell the tie-break rule split
    /// (`docs/robustness.md#coincident-generators`).
    pub rounds_with_ties: usize,
    /// The fast observer's theoretical steady-state RMS position error
    /// `√(Σ_xx + Σ_yy)` from its discrete Lyapunov (Stein) equation, m
    /// (`docs/errata.md#e15`; the paper's claim is
    /// [`crate::paper::ESTIMATION_ERROR_CLAIM`]).
    pub fast_observer_theoretical_rms_error: f64,
    /// Per agent.
    pub per_agent: Vec<AgentSummary>,
    /// Wall time of the run, s (not reproducible).
    pub wall_time_s: f64,
    /// Why the run stopped before the end of the scenario, when it did
    /// ([`super::ExperimentError::Stopped`]); `null` in `summary.json` for
    /// a complete run. The other fields then describe the part simulated.
    pub stopped: Option<RunStop>,
}

/// Why, when and where a run stopped before its end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStop {
    /// What failed, as its message reads.
    pub reason: String,
    /// The simulated time of the failure, s.
    pub t: f64,
    /// The agent whose simulation failed, if the failure was one agent's
    /// (0-based, as [`StepRow::agent`]).
    pub agent: Option<usize>,
}

/// Everything a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// One row per agent per outer step, in time then agent order.
    pub rows: Vec<StepRow>,
    /// Per agent, a sample every 10 ms.
    pub fine: Vec<Vec<FineSample>>,
    /// The summary.
    pub summary: Summary,
}

/// What the inner steps measure of one agent, accumulated as the run goes.
#[derive(Debug, Clone, Default)]
pub(crate) struct AgentMetrics {
    /// Largest estimation error, m.
    pub(crate) err_max: f64,
    /// Sum of squared estimation errors, m².
    pub(crate) err_sq: f64,
    /// Inner steps with the true position outside the current cell.
    pub(crate) outside: usize,
    /// Largest distance outside the cell, m.
    pub(crate) violation: f64,
    /// Outer steps with the estimate outside `W`.
    pub(crate) estimate_outside: usize,
    /// Outer steps in a tie group.
    pub(crate) tied: usize,
    /// Outer steps with a saturated steady-state target.
    pub(crate) target_saturated: usize,
}

impl AgentMetrics {
    /// One inner step: estimation error `e`, cell violation `v` of the true
    /// position (positive outside).
    pub(crate) fn record(&mut self, e: f64, v: f64) {
        self.err_max = self.err_max.max(e);
        self.err_sq += e * e;
        if v > 0.0 {
            self.outside += 1;
            self.violation = self.violation.max(v);
        }
    }
}

/// How far a run went: the inner steps taken, the simulated time reached
/// (`duration` for a complete run) and why it stopped, if it did.
pub(crate) struct Extent {
    pub(crate) inner_steps: usize,
    pub(crate) end: f64,
    pub(crate) stopped: Option<RunStop>,
    pub(crate) rounds_with_ties: usize,
}

/// The summary of a run: per agent from its rows (grouped in one pass),
/// its 10 ms samples, its metrics and its final position, and the fleet's
/// totals, over the part of the run that `extent` says was simulated.
#[allow(clippy::too_many_arguments)]
pub(crate) fn summarise(
    scenario: &Scenario,
    rows: &[StepRow],
    fine: &[Vec<FineSample>],
    metrics: &[AgentMetrics],
    final_positions: &[[f64; 2]],
    alpha: f64,
    min_dist: (f64, f64),
    fast_observer_rms: f64,
    extent: Extent,
    wall_time_s: f64,
) -> Summary {
    let inner_steps = extent.inner_steps.max(1);
    let n_agents = final_positions.len();
    let mut by_agent: Vec<Vec<&StepRow>> = vec![Vec::new(); n_agents];
    for r in rows {
        by_agent[r.agent].push(r);
    }
    let per_agent = (0..n_agents)
        .map(|i| {
            let m = &metrics[i];
            let final_centre = by_agent[i].last().map_or([f64::NAN; 2], |r| r.centre);
            agent_summary(
                i,
                scenario,
                extent.end,
                &fine[i],
                &by_agent[i],
                final_positions[i],
                final_centre,
                (m.err_max, (m.err_sq / inner_steps as f64).sqrt()),
                (m.outside, m.violation),
                (m.estimate_outside, m.tied, m.target_saturated),
            )
        })
        .collect();
    let c = &scenario.controller;
    Summary {
        scenario: scenario.name.clone(),
        agents: n_agents,
        outer_steps: by_agent.first().map_or(0, Vec::len),
        seed: scenario.noise.seed,
        noise_enabled: scenario.noise.enabled,
        mu_eps_policy: c.mu_eps,
        target_policy: c.target,
        qp_backend: c.qp_backend,
        tightening: c.tightening,
        disturbance: c.disturbance,
        alpha,
        status_counts: count_statuses(rows.iter()),
        infeasible_steps: rows.iter().filter(|r| r.status.is_infeasible()).count(),
        min_inter_agent_distance: min_dist.0,
        min_inter_agent_distance_t: min_dist.1,
        inner_steps_outside_cell: metrics.iter().map(|m| m.outside).sum(),
        rounds_with_ties: extent.rounds_with_ties,
        fast_observer_theoretical_rms_error: fast_observer_rms,
        per_agent,
        wall_time_s,
        stopped: extent.stopped,
    }
}

fn count_statuses<'a>(rows: impl Iterator<Item = &'a StepRow>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in rows {
        *m.entry(r.label.clone()).or_insert(0) += 1;
    }
    m
}

/// First time within `band`, and the start of the last stretch within it
/// that lasts until `until`.
fn band_times(fine: &[FineSample], band: f64, until: f64) -> (Option<f64>, Option<f64>) {
    let window: Vec<&FineSample> = fine.iter().filter(|s| s.t < until).collect();
    let first = window
        .iter()
        .find(|s| s.distance_to_centre < band)
        .map(|s| s.t);
    let mut settled = None;
    for s in &window {
        if s.distance_to_centre < band {
            settled.get_or_insert(s.t);
        } else {
            settled = None;
        }
    }
    (first, settled)
}

#[allow(clippy::too_many_arguments)]
fn agent_summary(
    agent: usize,
    scenario: &Scenario,
    end: f64,
    fine: &[FineSample],
    rows: &[&StepRow],
    final_position: [f64; 2],
    final_centre: [f64; 2],
    (max_estimation_error, rms_estimation_error): (f64, f64),
    (inner_steps_outside_cell, max_cell_violation): (usize, f64),
    (outer_steps_estimate_outside_region, outer_steps_tied, outer_steps_target_saturated): (
        usize,
        usize,
        usize,
    ),
) -> AgentSummary {
    let gust = &scenario.gust;
    let has_gust = gust.start < end && gust.end > gust.start;
    let until = if has_gust { gust.start } else { end };
    let (first_within_0_1, settled_within_0_1) = band_times(fine, 0.1, until);
    let (first_within_0_01, settled_within_0_01) = band_times(fine, 0.01, until);
    let mean_offset = |from: f64, to: f64| -> Option<[f64; 2]> {
        let sel: Vec<&&StepRow> = rows.iter().filter(|r| r.t >= from && r.t < to).collect();
        if sel.is_empty() {
            return None;
        }
        let n = sel.len() as f64;
        let dx = sel.iter().map(|r| r.state[0] - r.centre[0]).sum::<f64>() / n;
        let dy = sel.iter().map(|r| r.state[2] - r.centre[1]).sum::<f64>() / n;
        Some([dx, dy])
    };
    let gust_offset = if has_gust {
        mean_offset(0.5 * (gust.start + gust.end.min(end)), gust.end.min(end))
    } else {
        None
    };
    let recovered_distance = if has_gust && gust.end < end {
        let from = end - 0.25 * (end - gust.end);
        let sel: Vec<f64> = fine
            .iter()
            .filter(|s| s.t >= from)
            .map(|s| s.distance_to_centre)
            .collect();
        (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
    } else {
        None
    };
    AgentSummary {
        agent,
        final_position,
        final_centre,
        final_distance: (final_position[0] - final_centre[0])
            .hypot(final_position[1] - final_centre[1]),
        max_estimation_error,
        rms_estimation_error,
        first_within_0_1,
        settled_within_0_1,
        first_within_0_01,
        settled_within_0_01,
        gust_offset_norm: gust_offset.map(|o| o[0].hypot(o[1])),
        gust_offset,
        recovered_distance,
        status_counts: count_statuses(rows.iter().copied()),
        softened_steps: rows
            .iter()
            .filter(|r| r.applied == AppliedInput::Softened)
            .count(),
        shifted_plan_steps: rows
            .iter()
            .filter(|r| matches!(r.applied, AppliedInput::ShiftedPlan(_)))
            .count(),
        clipped_unconstrained_steps: rows
            .iter()
            .filter(|r| r.applied == AppliedInput::ClippedUnconstrained)
            .count(),
        inner_steps_outside_cell,
        max_cell_violation,
        outer_steps_estimate_outside_region,
        outer_steps_tied,
        outer_steps_target_saturated,
    }
}

/// Writes `trajectory.csv`: [`CSV_HEADER`], then one line per row (the
/// `status` column is [`StepRow::label`]).
///
/// # Errors
/// Any I/O error of `out`.
pub fn write_csv(rows: &[StepRow], mut out: impl Write) -> std::io::Result<()> {
    writeln!(out, "{CSV_HEADER}")?;
    for r in rows {
        writeln!(
            out,
            "{:.3},{},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{},{:.1}",
            r.t,
            r.agent,
            r.state[0],
            r.state[1],
            r.state[2],
            r.state[3],
            r.z,
            r.x_hat[0],
            r.x_hat[1],
            r.x_hat[2],
            r.x_hat[3],
            r.centre[0],
            r.centre[1],
            r.radius,
            r.label,
            r.solve_us
        )?;
    }
    Ok(())
}
