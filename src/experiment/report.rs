//! What a run of the §4 closed loop reports: a row per agent per outer step
//! (`trajectory.csv`), a sample per agent every 10 ms (Fig. 3), the summary
//! of §4.4's claims (`summary.json`), and the sinks that take rows as they
//! come ([`RunSink`]).

use std::collections::BTreeMap;
use std::io::Write;

use serde::{Deserialize, Serialize};

use super::scenario::{MuEpsPolicy, QpBackendChoice, TargetPolicy};
use crate::deployment::AppliedInput;
use crate::qp::QpStatus;

/// The header of `trajectory.csv`.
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
    /// Status of the QP whose plan was returned, or why none
    /// ([`crate::StepOutcome::status`]; `solved` for a softened step).
    pub status: QpStatus,
    /// The outcome's label ([`crate::StepOutcome::label`]): `status`'s
    /// text, or `softened`; printed in `trajectory.csv` and status counts.
    pub label: String,
    /// What was applied.
    pub applied: AppliedInput,
    /// The command `[φ, θ]` applied over the step, rad.
    pub command: [f64; 2],
    /// The optimal (or softened) plan `U*(k)` (`m N_p`), if any.
    pub plan: Option<Vec<f64>>,
    /// Wall time of the controller step, µs (not reproducible; excluded
    /// from golden snapshots).
    pub solve_us: f64,
    /// Mean back-off `−b` of the step's tightening `b ≤ 0`
    /// ([`crate::StepReport::tightening`]) over the horizon's cell rows, m
    /// (unit-norm rows). Not in `trajectory.csv`.
    #[serde(default)]
    pub mean_backoff: f64,
    /// Confidence `P_k < P` of a relaxed step, 0 if softened (no guarantee),
    /// `None` in full or without the safeguard (extension beyond the paper,
    /// `safeguard = "recursive"`). Not in `trajectory.csv`.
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
    /// Distance from the true position to the current centre, m.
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
    /// Start of its last stay within 0.1 m before the gust (or the end), s.
    pub settled_within_0_1: Option<f64>,
    /// First time within 0.01 m, s.
    pub first_within_0_01: Option<f64>,
    /// The same for 0.01 m, s.
    pub settled_within_0_01: Option<f64>,
    /// Mean of (position − centre) over the second half of the gust, m.
    pub gust_offset: Option<[f64; 2]>,
    /// Norm of `gust_offset`.
    pub gust_offset_norm: Option<f64>,
    /// Mean distance to the centre over the last quarter after the gust, m.
    pub recovered_distance: Option<f64>,
    /// Outer steps per outcome label ([`StepRow::label`]).
    pub status_counts: BTreeMap<String, usize>,
    /// Outer steps that applied a softened plan (extension beyond the
    /// paper, `infeasible = "soften"`).
    pub softened_steps: usize,
    /// Outer steps that applied the shifted previous plan.
    pub shifted_plan_steps: usize,
    /// Outer steps that applied the clipped unconstrained optimum.
    pub clipped_unconstrained_steps: usize,
    /// Inner steps with the true position outside the current cell.
    pub inner_steps_outside_cell: usize,
    /// Largest distance outside that cell, m (0 if never outside).
    pub max_cell_violation: f64,
    /// Outer steps with the estimate outside `W` (its nearest point of `W`
    /// stood in for it in the tessellation).
    pub outer_steps_estimate_outside_region: usize,
    /// Inner steps with the true position outside `W` (also counted in
    /// [`AgentSummary::inner_steps_outside_cell`]).
    #[serde(default)]
    pub inner_steps_outside_region: usize,
    /// Outer steps with the generator coincident with another's (to
    /// `GEOM_COINCIDENT_REL · scale(W)`), the cell split by the tie-break
    /// rule (beyond the paper; `docs/robustness.md#coincident-generators`).
    pub outer_steps_tied: usize,
    /// Outer steps whose steady-state target (extension beyond the paper,
    /// `disturbance = "feedforward"` or `"estimated"`) was clipped to (10c)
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
    /// The disturbance policy (extension beyond the paper,
    /// [`crate::ext_offset_free`]; `paper` for §4).
    pub disturbance: crate::ext_offset_free::DisturbancePolicy,
    /// How the input became the angle references (extension beyond the
    /// paper, [`crate::ext_input_map`]; `linear` for §4).
    pub input_map: crate::ext_input_map::InputMap,
    /// `α` of (13).
    pub alpha: f64,
    /// [`AgentSummary::status_counts`], all agents.
    pub status_counts: BTreeMap<String, usize>,
    /// Infeasible QPs that were not softened, all agents.
    pub infeasible_steps: usize,
    /// Smallest distance between two true positions, inner steps, m.
    pub min_inter_agent_distance: f64,
    /// When it occurred, s.
    pub min_inter_agent_distance_t: f64,
    /// Inner steps, all agents, with a true position outside its cell.
    pub inner_steps_outside_cell: usize,
    /// Inner steps, all agents, with a true position outside `W`.
    #[serde(default)]
    pub inner_steps_outside_region: usize,
    /// Rounds with coincident generators split by the tie-break rule
    /// (`docs/robustness.md#coincident-generators`).
    pub rounds_with_ties: usize,
    /// The fast observer's steady-state RMS position error `√(Σ_xx + Σ_yy)`
    /// from its discrete Lyapunov (Stein) equation, m (`docs/errata.md#e15`;
    /// the paper's claim: [`crate::paper::ESTIMATION_ERROR_CLAIM`]).
    pub fast_observer_theoretical_rms_error: f64,
    /// Per agent.
    pub per_agent: Vec<AgentSummary>,
    /// Wall time of the run, s (not reproducible).
    pub wall_time_s: f64,
    /// Why the run stopped early ([`super::ExperimentError::Stopped`]);
    /// `null` for a complete run. The other fields cover the part simulated.
    pub stopped: Option<RunStop>,
    /// The agents lost during the run, and when (extension beyond the
    /// paper, [`super::RunCollector::lose`]); absent from `summary.json`
    /// when none was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lost: Vec<LostAgent>,
}

/// An agent that left the run early ([`super::RunCollector::lose`];
/// extension beyond the paper, which assumes every agent throughout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LostAgent {
    /// The agent (0-based, as [`StepRow::agent`]).
    pub agent: usize,
    /// Time of the first outer step without it, s.
    pub t: f64,
    /// Time of the outer step it was back from, s, if it rejoined
    /// ([`super::RunCollector::rejoin`]).
    pub rejoined: Option<f64>,
}

/// Why, when and where a run stopped before its end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStop {
    /// The failure's message.
    pub reason: String,
    /// Simulated time of the failure, s.
    pub t: f64,
    /// The agent that failed, if one did ([`StepRow::agent`]).
    pub agent: Option<usize>,
}

/// Everything a run produced ([`super::run`]). A stopped run streamed to a
/// [`RunSink`] ([`super::run_with`]) has no rows or samples here.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// One row per agent per outer step, in time then agent order.
    pub rows: Vec<StepRow>,
    /// Per agent, a sample every 10 ms.
    pub fine: Vec<Vec<FineSample>>,
    /// The summary.
    pub summary: Summary,
}

/// Where a run puts its rows and 10 ms samples as it computes them
/// ([`super::run_with`]; extension beyond the paper's experiment).
///
/// Each outer step hands over its rows in agent order, then its inner
/// steps' samples, agent by agent, each in time order. An error stops the
/// run ([`super::ExperimentError::Output`] in
/// [`super::ExperimentError::Stopped`]).
pub trait RunSink {
    /// Takes one agent at one outer step.
    ///
    /// # Errors
    /// An I/O error.
    fn row(&mut self, row: StepRow) -> std::io::Result<()>;

    /// Takes one 10 ms sample of `agent`.
    ///
    /// # Errors
    /// An I/O error.
    fn fine(&mut self, agent: usize, sample: FineSample) -> std::io::Result<()>;
}

/// The sink that keeps everything, for [`super::run`] (`fine` made with
/// one list per agent).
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

/// A sink writing `trajectory.csv` as the run goes ([`write_csv`]'s
/// format); the 10 ms samples are dropped.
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
    /// Creates the sink, writing [`CSV_HEADER`] to `out`.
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

/// Writes `trajectory.csv`: [`CSV_HEADER`], then a line per row (`status`
/// is [`StepRow::label`]).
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
