//! What a run of the §4 closed loop reports: one row per agent per outer
//! step (`trajectory.csv`), a sample every 10 ms per agent (Fig. 3), and the
//! summary of §4.4's claims (`summary.json`, built as the run goes:
//! `tally.rs`), and the sinks that take rows as they come ([`RunSink`]).

use std::collections::BTreeMap;
use std::io::Write;

use serde::{Deserialize, Serialize};

use super::scenario::{MuEpsPolicy, QpBackendChoice, TargetPolicy};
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
    /// The mean back-off `−b` of the step's tightening `b ≤ 0`
    /// ([`crate::StepReport::tightening`]) over the cell rows of the
    /// horizon, m (the rows have unit norm): how far inside its cell the
    /// policy keeps the predicted estimates, the conservatism a campaign
    /// plots. Not in `trajectory.csv`.
    #[serde(default)]
    pub mean_backoff: f64,
    /// Extension beyond the paper (`safeguard = "recursive"`): the
    /// confidence `P_k < P` of a relaxed step, 0 for a softened one (no
    /// guarantee), `None` for a step in full or without the safeguard. Not
    /// in `trajectory.csv`.
    #[serde(default)]
    pub confidence: Option<f64>,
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
    /// Inner steps with the true position outside `W` (each is also
    /// outside its cell, so it is counted in
    /// [`AgentSummary::inner_steps_outside_cell`] too).
    #[serde(default)]
    pub inner_steps_outside_region: usize,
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
    /// Inner steps simulated (each taken by every agent).
    #[serde(default)]
    pub inner_steps: usize,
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
    /// How the Chebyshev centres were computed ([`crate::CentreRoute`]).
    #[serde(default)]
    pub centre_lp: crate::CentreRoute,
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
    /// Inner steps, all agents, with a true position outside `W`.
    #[serde(default)]
    pub inner_steps_outside_region: usize,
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
    /// The agents lost during the run, and when (extension beyond the
    /// paper: a fleet of processes that loses one,
    /// [`super::RunCollector::lose`]); absent from `summary.json` when
    /// none was, as in every in-process run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lost: Vec<LostAgent>,
}

/// An agent that left the run before its end ([`super::RunCollector::lose`];
/// extension beyond the paper, which assumes every agent there throughout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LostAgent {
    /// The agent (0-based, as [`StepRow::agent`]).
    pub agent: usize,
    /// The time of the first outer step without it, s.
    pub t: f64,
    /// The time of the outer step from which it was back, s, if it
    /// rejoined ([`super::RunCollector::rejoin`]).
    pub rejoined: Option<f64>,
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

/// Everything a run produced ([`super::run`]). The partial result of a
/// run streamed to a [`RunSink`] ([`super::run_with`]) that stopped has
/// neither rows nor samples: they went to the sink.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// One row per agent per outer step, in time then agent order.
    pub rows: Vec<StepRow>,
    /// Per agent, a sample every 10 ms.
    pub fine: Vec<Vec<FineSample>>,
    /// The summary.
    pub summary: Summary,
}

/// Where a run puts its rows and its 10 ms samples as it computes them
/// ([`super::run_with`]), so that a long run or a large fleet need not
/// hold them (an extension beyond the paper's experiment; [`super::run`]
/// collects them into a [`RunResult`]).
///
/// Each outer step hands over its rows, agent by agent, then the 10 ms
/// samples of the inner steps that follow it, agent by agent and in time
/// order for each agent. An error stops the run
/// ([`super::ExperimentError::Output`], inside
/// [`super::ExperimentError::Stopped`]).
pub trait RunSink {
    /// One agent at one outer step.
    ///
    /// # Errors
    /// Whatever keeps the sink from taking it (an I/O error).
    fn row(&mut self, row: StepRow) -> std::io::Result<()>;

    /// One 10 ms sample of `agent`.
    ///
    /// # Errors
    /// Whatever keeps the sink from taking it (an I/O error).
    fn fine(&mut self, agent: usize, sample: FineSample) -> std::io::Result<()>;
}

/// The sink that keeps everything, for [`super::run`]'s [`RunResult`]
/// (`fine` made with one list per agent).
#[derive(Debug)]
pub(crate) struct Collected {
    pub(crate) rows: Vec<StepRow>,
    pub(crate) fine: Vec<Vec<FineSample>>,
}

impl RunSink for Collected {
    fn row(&mut self, row: StepRow) -> std::io::Result<()> {
        self.rows.push(row);
        Ok(())
    }
    fn fine(&mut self, agent: usize, sample: FineSample) -> std::io::Result<()> {
        self.fine[agent].push(sample);
        Ok(())
    }
}

/// `trajectory.csv` written as the run goes: [`CSV_HEADER`] when made,
/// then one line per row ([`write_csv`]'s format); the 10 ms samples are
/// not written.
///
/// # Example
/// ```
/// use ccmpc::experiment::{run_with, CsvSink, Scenario, CSV_HEADER};
/// let mut s = Scenario::default();
/// s.timing.duration = 0.4;
/// let mut csv = CsvSink::new(Vec::new()).unwrap();
/// let summary = run_with(&s, &mut csv).unwrap();
/// let text = String::from_utf8(csv.finish().unwrap()).unwrap();
/// assert!(text.starts_with(CSV_HEADER));
/// assert_eq!(text.lines().count(), 1 + summary.outer_steps * summary.agents);
/// ```
#[derive(Debug)]
pub struct CsvSink<W: Write> {
    out: W,
}

impl<W: Write> CsvSink<W> {
    /// A sink writing to `out`, the header written.
    ///
    /// # Errors
    /// Any I/O error of `out`.
    pub fn new(mut out: W) -> std::io::Result<Self> {
        writeln!(out, "{CSV_HEADER}")?;
        Ok(Self { out })
    }

    /// Flushes and returns the writer.
    ///
    /// # Errors
    /// Any I/O error of the flush.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> RunSink for CsvSink<W> {
    fn row(&mut self, row: StepRow) -> std::io::Result<()> {
        write_row(&row, &mut self.out)
    }
    fn fine(&mut self, _agent: usize, _sample: FineSample) -> std::io::Result<()> {
        Ok(())
    }
}

/// Writes `trajectory.csv`: [`CSV_HEADER`], then one line per row (the
/// `status` column is [`StepRow::label`]).
///
/// # Errors
/// Any I/O error of `out`.
pub fn write_csv(rows: &[StepRow], mut out: impl Write) -> std::io::Result<()> {
    writeln!(out, "{CSV_HEADER}")?;
    rows.iter().try_for_each(|r| write_row(r, &mut out))
}

/// One line of `trajectory.csv`.
fn write_row(r: &StepRow, out: &mut impl Write) -> std::io::Result<()> {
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
    )
}
