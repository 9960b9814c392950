//! The closed loop of Fig. 1 for a whole fleet, and its reproduction figures.
//!
//! Per outer step `k` (every `T_s^out`):
//!
//! 1. every agent's Voronoi cell (6) is computed from the fleet's
//!    **estimated** positions (Assumption 2: each agent knows the others'
//!    positions; the estimates are what a fleet would share), by the Delaunay
//!    route, with its Chebyshev centre;
//! 2. each agent solves its CCMPC step with `x̂(k)` from its 1 ms observer,
//!    the known `μ_d(t)`, its error moments `Σ_ε(k−1)` (Proposition 1's
//!    recursion at `T_s^out`) and `μ_ε(k−1)` by the scenario's
//!    [`MuEpsPolicy`];
//! 3. a step without an optimum is handled by the scenario's
//!    [`InfeasiblePolicy`], and counted.
//!
//! Per inner step (every `T_s^in`), each agent's rate limiter, inner loops,
//! RK4 step, process noise and measurement advance ([`crate::sim::Agent`]),
//! and its fast observer (3) at `T_s^in` is driven by the rate-limited
//! references and the measurement (Fig. 1).

use std::collections::BTreeMap;
use std::io::Write;
use std::time::Instant;

use nalgebra::{DMatrix, DVector, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::scenario::{
    InfeasiblePolicy, MuEpsPolicy, QpBackendChoice, Scenario, ScenarioError, TargetPolicy,
};
use crate::controller::{Ccmpc, CcmpcSettings, ControllerError, StepInput, StepOutcome};
use crate::eq03_observer::{LqeWeights, ObserverError};
use crate::eq06_voronoi_cell::voronoi_cells;
use crate::eq10_problem::ObjectivePoint;
use crate::geometry::{ConvexPolygon, GeometryError};
use crate::paper::{PositionSetup, SetupError};
use crate::prop1_error_covariance::{steady_state_error_covariance, ErrorMoments, Prop1Error};
use crate::qp::active_set::ActiveSetBackend;
use crate::qp::{ClarabelBackend, QpError, QpStatus, SelectedBackend};
use crate::sim::quadrotor::{QuadState, VX, VY, X, Y, Z};
use crate::sim::{Agent, MeasurementNoise, ProcessNoise, SimError};

/// The header of `trajectory.csv`, one row per agent per outer step.
pub const CSV_HEADER: &str =
    "t,agent,x,vx,y,vy,z,x_hat,vx_hat,y_hat,vy_hat,cx,cy,radius,status,solve_us";

/// A run that could not be completed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The model, an observer or the controller could not be built.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The fast observer could not be stepped.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// The error moments failed Proposition 1's certificate.
    #[error(transparent)]
    Prop1(#[from] Prop1Error),
    /// A controller step could not be posed.
    #[error("agent {agent} at t = {t} s: {source}")]
    Controller {
        /// The agent.
        agent: usize,
        /// The time.
        t: f64,
        /// What failed.
        source: ControllerError,
    },
    /// The cells could not be computed (e.g. an estimate left `W`).
    #[error("at t = {t} s: {source}")]
    Geometry {
        /// The time.
        t: f64,
        /// What failed.
        source: GeometryError,
    },
    /// The Chebyshev LP of a cell was not solved.
    #[error("agent {agent} at t = {t} s: the Chebyshev LP of its cell is {status}")]
    Chebyshev {
        /// The agent.
        agent: usize,
        /// The time.
        t: f64,
        /// The LP's status.
        status: QpStatus,
    },
    /// The nonlinear simulation failed.
    #[error("agent {agent} at t = {t} s: {source}")]
    Simulation {
        /// The agent.
        agent: usize,
        /// The time.
        t: f64,
        /// What failed.
        source: SimError,
    },
}

/// What an agent applied over an outer step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AppliedInput {
    /// The step's optimal `u*(k)`.
    Optimal,
    /// The last optimal plan, shifted by this many steps
    /// ([`InfeasiblePolicy::ShiftPreviousPlan`]).
    ShiftedPlan(usize),
    /// The unconstrained optimum of (11), clipped to the input set (10c).
    ClippedUnconstrained,
}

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
    /// The QP's status.
    pub status: QpStatus,
    /// What was applied.
    pub applied: AppliedInput,
    /// The command `[φ, θ]` applied over the step, rad.
    pub command: [f64; 2],
    /// The optimal plan `U*(k)` when the step was solved (`m N_p`).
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
    /// Outer steps per QP status.
    pub status_counts: BTreeMap<String, usize>,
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
    /// `α` of (13).
    pub alpha: f64,
    /// Outer steps per QP status, all agents.
    pub status_counts: BTreeMap<String, usize>,
    /// Infeasible QPs, all agents.
    pub infeasible_steps: usize,
    /// Smallest distance between two true positions over every inner step, m.
    pub min_inter_agent_distance: f64,
    /// When it occurred, s.
    pub min_inter_agent_distance_t: f64,
    /// Inner steps, all agents, with a true position outside its cell.
    pub inner_steps_outside_cell: usize,
    /// The fast observer's theoretical steady-state RMS position error
    /// `√(Σ_xx + Σ_yy)` from its discrete Lyapunov (Stein) equation, m
    /// (NOTES.md item 15).
    pub fast_observer_theoretical_rms_error: f64,
    /// The paper's claim for agent 2's estimation error, m.
    pub paper_estimation_error_bound: f64,
    /// Per agent.
    pub per_agent: Vec<AgentSummary>,
    /// Wall time of the run, s (not reproducible).
    pub wall_time_s: f64,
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

fn diag(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_column_slice(v))
}

struct AgentRun {
    plant: Agent,
    x_hat: DVector<f64>,
    y_prev: Vector2<f64>,
    ctrl: Ccmpc<SelectedBackend>,
    moments: ErrorMoments,
    command: Vector2<f64>,
    plan: Option<(DVector<f64>, usize)>,
    rng: ChaCha8Rng,
}

/// Simulates `scenario`.
///
/// # Errors
/// [`ExperimentError`] for an invalid scenario, a model that cannot be
/// built, cells that cannot be computed (two estimates at one point), a
/// controller step that cannot be posed, or a failed nonlinear step. An
/// infeasible QP is not an error: it is counted and handled by the
/// scenario's policy; an estimate outside `W` is counted
/// ([`AgentSummary::outer_steps_estimate_outside_region`]).
///
/// # Example
/// ```
/// use ccmpc::experiment::{run, Scenario};
/// let mut s = Scenario::default();
/// s.timing.duration = 0.4;
/// let r = run(&s).unwrap();
/// assert_eq!(r.rows.len(), 2 * 4);
/// assert_eq!(r.summary.infeasible_steps, 0);
/// ```
pub fn run(scenario: &Scenario) -> Result<RunResult, ExperimentError> {
    scenario.validate()?;
    let wall = Instant::now();
    let c = &scenario.controller;
    let t = &scenario.timing;
    let g = scenario.quadrotor.quadrotor.g;
    let region = ConvexPolygon::from_vertices(scenario.region.vertices.clone())
        .map_err(|source| ExperimentError::Geometry { t: 0.0, source })?;
    let sigma_d = DVector::from_column_slice(&scenario.noise.Sigma_d);
    let sigma_gamma = DVector::from_column_slice(&scenario.noise.Sigma_gamma);
    let pred = PositionSetup::new(
        t.T_out,
        g,
        &LqeWeights {
            Q: diag(&c.prediction_lqe_Q),
            R: diag(&c.prediction_lqe_R),
        },
        &sigma_d,
        &sigma_gamma,
    )?;
    let fast = PositionSetup::new(
        t.T_in,
        g,
        &LqeWeights {
            Q: diag(&c.fast_lqe_Q),
            R: diag(&c.fast_lqe_R),
        },
        &sigma_d,
        &sigma_gamma,
    )?;
    let settings = CcmpcSettings {
        N_p: c.N_p,
        P: c.P,
        Q_step: diag(&c.Q_step),
        R_step: diag(&c.R_step),
        u_max: DVector::from_element(2, c.u_max_deg.to_radians()),
    };
    let backend = match c.qp_backend {
        QpBackendChoice::Clarabel => SelectedBackend::Clarabel(ClarabelBackend::default()),
        QpBackendChoice::ActiveSet => SelectedBackend::ActiveSet(Box::new(
            ActiveSetBackend::new(Default::default())
                .map_err(|e: QpError| SetupError::Controller(e.into()))?,
        )),
    };
    let ctrl = Ccmpc::with_backend(
        &pred.model,
        &pred.observer,
        &pred.Sigma_delta,
        &pred.Sigma_gamma,
        settings,
        backend,
    )
    .map_err(SetupError::Controller)?;
    let alpha = ctrl.alpha();
    let mut params = scenario.quadrotor;
    params.T_s_in = t.T_in;
    let noisy = scenario.noise.enabled;
    let process_base = if noisy {
        ProcessNoise::from_covariance(&DVector::zeros(4), &fast.Sigma_delta)
    } else {
        Ok(ProcessNoise::none())
    }
    .map_err(|source| ExperimentError::Simulation {
        agent: 0,
        t: 0.0,
        source,
    })?;
    let measurement = if noisy {
        MeasurementNoise::from_covariance(&fast.Sigma_gamma)
    } else {
        Ok(MeasurementNoise::none())
    }
    .map_err(|source| ExperimentError::Simulation {
        agent: 0,
        t: 0.0,
        source,
    })?;

    // Agents: true state, estimate initialised to it (§4.4), moments
    // Σ_ε(0) = Σ_δ, μ_ε(0) = 0 (NOTES.md).
    let mut agents = Vec::with_capacity(scenario.agents.len());
    for (i, start) in scenario.agents.iter().enumerate() {
        let mut s = QuadState::zeros();
        s[X] = start.position[0];
        s[Y] = start.position[1];
        s[Z] = start.altitude;
        s[VX] = start.velocity[0];
        s[VY] = start.velocity[1];
        let plant = Agent::new(params, s, Vector2::zeros()).map_err(|source| {
            ExperimentError::Simulation {
                agent: i,
                t: 0.0,
                source,
            }
        })?;
        let mut rng = ChaCha8Rng::seed_from_u64(scenario.noise.seed);
        rng.set_stream(i as u64);
        let y_prev = plant.measure(&measurement, &mut rng);
        let p = plant.position_state();
        agents.push(AgentRun {
            x_hat: DVector::from_column_slice(p.as_slice()),
            y_prev,
            plant,
            ctrl: ctrl.clone(),
            moments: ErrorMoments::with_default_initial(&pred.Sigma_delta)?,
            command: Vector2::zeros(),
            plan: None,
            rng,
        });
    }

    let n_agents = agents.len();
    let ratio = (t.T_out / t.T_in).round() as usize;
    let outer_steps = (t.duration / t.T_out).round() as usize;
    let fine_every = ((0.01 / t.T_in).round() as usize).max(1);
    let mut rows = Vec::with_capacity(outer_steps * n_agents);
    let mut fine: Vec<Vec<FineSample>> = vec![Vec::new(); n_agents];
    let mut err_max = vec![0.0_f64; n_agents];
    let mut err_sq = vec![0.0_f64; n_agents];
    let mut outside = vec![0_usize; n_agents];
    let mut violation = vec![0.0_f64; n_agents];
    let mut estimate_outside = vec![0_usize; n_agents];
    let mut min_dist = (f64::INFINITY, 0.0);
    let fast_bias_map = (DMatrix::identity(4, 4) - fast.observer.A_L())
        .lu()
        .solve(fast.model.Phi());

    for k in 0..outer_steps {
        let time = k as f64 * t.T_out;
        // The tessellation needs every position in W. An estimate outside W
        // (possible after infeasible steps) is replaced by its nearest point
        // of W for the cells only, and counted.
        let positions: Vec<[f64; 2]> = agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let p = [a.x_hat[0], a.x_hat[2]];
                if region.violation(p) > 0.0 {
                    estimate_outside[i] += 1;
                    region.nearest_point(p)
                } else {
                    p
                }
            })
            .collect();
        let cells = voronoi_cells(&region, &positions)
            .map_err(|source| ExperimentError::Geometry { t: time, source })?;
        let mu_d = DVector::from_vec(scenario.gust.mu_d(time));
        for (i, (a, cell)) in agents.iter_mut().zip(cells.iter()).enumerate() {
            let cheb = cell
                .chebyshev()
                .map_err(|source| ExperimentError::Geometry { t: time, source })?;
            if !cheb.status.is_solved() {
                return Err(ExperimentError::Chebyshev {
                    agent: i,
                    t: time,
                    status: cheb.status,
                });
            }
            let ctrl_err = |source| ExperimentError::Controller {
                agent: i,
                t: time,
                source,
            };
            let mu_delta = a.ctrl.mu_delta(&mu_d).map_err(|e| ctrl_err(e.into()))?;
            let x0 = DVector::from_vec(vec![cheb.centre[0], 0.0, cheb.centre[1], 0.0]);
            let u0 = match c.target {
                TargetPolicy::Paper => DVector::zeros(2),
                TargetPolicy::WindCompensated => {
                    wind_compensating_input(&pred, &mu_delta, c.u_max_deg.to_radians())
                }
            };
            let objective = ObjectivePoint { x0, u0 };
            let mu_eps = match c.mu_eps {
                MuEpsPolicy::Propagated => a.moments.mu_eps.clone(),
                MuEpsPolicy::FastObserverSteadyState => match &fast_bias_map {
                    Some(map) => map * &mu_d,
                    None => DVector::zeros(4),
                },
                MuEpsPolicy::Zero => DVector::zeros(4),
            };
            let moments_prev = ErrorMoments {
                Sigma_eps: a.moments.Sigma_eps.clone(),
                mu_eps,
            };
            let input = StepInput {
                x_hat: &a.x_hat,
                H_W: &cell.H_W,
                theta: &cell.theta,
                objective: &objective,
                mu_d: &mu_d,
                moments_prev: &moments_prev,
            };
            let started = Instant::now();
            let report = a.ctrl.step(&input).map_err(ctrl_err)?;
            let solve_us = started.elapsed().as_secs_f64() * 1e6;
            let status = report.outcome.status();
            let plan = report.outcome.plan().map(|p| p.U.as_slice().to_vec());
            let applied = match &report.outcome {
                StepOutcome::Optimal(plan) => {
                    a.command = Vector2::new(plan.u[0], plan.u[1]);
                    a.plan = Some((plan.U.clone(), 0));
                    AppliedInput::Optimal
                }
                _ => match c.infeasible {
                    InfeasiblePolicy::ShiftPreviousPlan => {
                        fallback(&mut a.plan, &mut a.command, &a.ctrl, &input, c.N_p)
                            .map_err(ctrl_err)?
                    }
                },
            };
            a.moments = a
                .ctrl
                .advance_moments(&a.moments, &mu_d)
                .map_err(ctrl_err)?;
            let p = a.plant.position_state();
            rows.push(StepRow {
                t: time,
                agent: i,
                state: [p[0], p[1], p[2], p[3]],
                z: a.plant.state()[Z],
                x_hat: [a.x_hat[0], a.x_hat[1], a.x_hat[2], a.x_hat[3]],
                centre: cheb.centre,
                radius: cheb.radius,
                status,
                applied,
                command: [a.command[0], a.command[1]],
                plan,
                solve_us,
                cell: cell.vertices().to_vec(),
            });
        }

        // Inner loop: T_out / T_in steps of every agent.
        for j in 0..ratio {
            let t_in = time + j as f64 * t.T_in;
            let mu_in = fast
                .model
                .mu_delta(&DVector::from_vec(scenario.gust.mu_d(t_in)))
                .map_err(|e| ExperimentError::Setup(e.into()))?;
            let process =
                process_base
                    .with_mean(&mu_in)
                    .map_err(|source| ExperimentError::Simulation {
                        agent: 0,
                        t: t_in,
                        source,
                    })?;
            for (i, a) in agents.iter_mut().enumerate() {
                let rec = a
                    .plant
                    .step(&a.command, &process, &measurement, &mut a.rng)
                    .map_err(|source| ExperimentError::Simulation {
                        agent: i,
                        t: t_in,
                        source,
                    })?;
                let r = DVector::from_column_slice(rec.reference.as_slice());
                let y = DVector::from_column_slice(a.y_prev.as_slice());
                a.x_hat = fast.observer.predict(&fast.model, &a.x_hat, &r, &y)?;
                a.y_prev = rec.measurement;
                let pos = [rec.state[X], rec.state[Y]];
                let e = (pos[0] - a.x_hat[0]).hypot(pos[1] - a.x_hat[2]);
                err_max[i] = err_max[i].max(e);
                err_sq[i] += e * e;
                let cell = &cells[i];
                let v = (0..cell.theta.len())
                    .map(|r| cell.H_W[(r, 0)] * pos[0] + cell.H_W[(r, 1)] * pos[1] - cell.theta[r])
                    .fold(f64::NEG_INFINITY, f64::max);
                if v > 0.0 {
                    outside[i] += 1;
                    violation[i] = violation[i].max(v);
                }
                if (j + 1) % fine_every == 0 {
                    let row = &rows[rows.len() - n_agents + i];
                    fine[i].push(FineSample {
                        t: t_in + t.T_in,
                        distance_to_centre: (pos[0] - row.centre[0]).hypot(pos[1] - row.centre[1]),
                        estimation_error: e,
                    });
                }
            }
            for i in 0..n_agents {
                for l in i + 1..n_agents {
                    let (a, b) = (agents[i].plant.state(), agents[l].plant.state());
                    let d = (a[X] - b[X]).hypot(a[Y] - b[Y]);
                    if d < min_dist.0 {
                        min_dist = (d, t_in + t.T_in);
                    }
                }
            }
        }
    }

    let inner_total = (outer_steps * ratio).max(1) as f64;
    let ss = steady_state_error_covariance(&fast.observer, &fast.Sigma_delta, &fast.Sigma_gamma)?;
    let per_agent: Vec<AgentSummary> = (0..n_agents)
        .map(|i| {
            let s = agents[i].plant.state();
            let last = rows.iter().rev().find(|r| r.agent == i);
            let final_centre = last.map_or([f64::NAN; 2], |r| r.centre);
            let final_position = [s[X], s[Y]];
            let mine: Vec<&StepRow> = rows.iter().filter(|r| r.agent == i).collect();
            agent_summary(
                i,
                scenario,
                &fine[i],
                &mine,
                final_position,
                final_centre,
                (err_max[i], (err_sq[i] / inner_total).sqrt()),
                (outside[i], violation[i]),
                estimate_outside[i],
            )
        })
        .collect();
    let status_counts = count_statuses(rows.iter());
    let infeasible_steps = rows.iter().filter(|r| r.status.is_infeasible()).count();
    let summary = Summary {
        scenario: scenario.name.clone(),
        agents: n_agents,
        outer_steps,
        seed: scenario.noise.seed,
        noise_enabled: noisy,
        mu_eps_policy: c.mu_eps,
        target_policy: c.target,
        qp_backend: c.qp_backend,
        alpha,
        status_counts,
        infeasible_steps,
        min_inter_agent_distance: min_dist.0,
        min_inter_agent_distance_t: min_dist.1,
        inner_steps_outside_cell: outside.iter().sum(),
        fast_observer_theoretical_rms_error: (ss[(0, 0)] + ss[(2, 2)]).sqrt(),
        paper_estimation_error_bound: 6e-3,
        per_agent,
        wall_time_s: wall.elapsed().as_secs_f64(),
    };
    Ok(RunResult {
        rows,
        fine,
        summary,
    })
}

/// The input `u⁰` with `B u⁰ = −μ_δ` in the least-squares sense (NOTES.md
/// item 10: it makes `(x⁰, u⁰)` an equilibrium of the mean dynamics), each
/// entry clipped to `±u_max`.
fn wind_compensating_input(
    pred: &PositionSetup,
    mu_delta: &DVector<f64>,
    u_max: f64,
) -> DVector<f64> {
    let B = pred.model.B();
    match (B.transpose() * B).cholesky() {
        Some(ch) => ch
            .solve(&(-(B.transpose() * mu_delta)))
            .map(|u| u.clamp(-u_max, u_max)),
        None => DVector::zeros(B.ncols()),
    }
}

/// [`InfeasiblePolicy::ShiftPreviousPlan`]: the next input of the last
/// optimal plan while it lasts, else the unconstrained optimum of (11)
/// clipped to the input set.
fn fallback(
    plan: &mut Option<(DVector<f64>, usize)>,
    command: &mut Vector2<f64>,
    ctrl: &Ccmpc<SelectedBackend>,
    input: &StepInput<'_>,
    N_p: usize,
) -> Result<AppliedInput, ControllerError> {
    if let Some((U, shift)) = plan {
        if *shift + 1 < N_p {
            *shift += 1;
            *command = Vector2::new(U[2 * *shift], U[2 * *shift + 1]);
            return Ok(AppliedInput::ShiftedPlan(*shift));
        }
    }
    *plan = None;
    let U = ctrl.clipped_unconstrained_plan(input)?;
    *command = Vector2::new(U[0], U[1]);
    Ok(AppliedInput::ClippedUnconstrained)
}

fn count_statuses<'a>(rows: impl Iterator<Item = &'a StepRow>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in rows {
        *m.entry(r.status.to_string()).or_insert(0) += 1;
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
    fine: &[FineSample],
    rows: &[&StepRow],
    final_position: [f64; 2],
    final_centre: [f64; 2],
    (max_estimation_error, rms_estimation_error): (f64, f64),
    (inner_steps_outside_cell, max_cell_violation): (usize, f64),
    outer_steps_estimate_outside_region: usize,
) -> AgentSummary {
    let gust = &scenario.gust;
    let end = scenario.timing.duration;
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
    }
}

/// Writes `trajectory.csv`: [`CSV_HEADER`], then one line per row.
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
            r.status,
            r.solve_us
        )?;
    }
    Ok(())
}
