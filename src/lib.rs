//! # ccmpc — chance-constrained MPC for Voronoi-based multi-agent deployment
//!
//! Reference implementation of T. Chevet, C. Stoica Maniu, C. Vlad and
//! Y. Zhang, *Chance-Constrained MPC for Voronoi-based Multi-Agent System
//! Deployment* (IFAC World Congress, 2020). Modules map one to one to the
//! paper's equations; `docs/equations.md` maps each equation to its item and
//! to the tests that check it, `docs/errata.md` lists where the paper is
//! wrong or silent and what the crate does instead.
//!
//! ## The common path
//!
//! ```
//! use ccmpc::{nalgebra::DVector, ConvexPolygon, DeploymentAgent};
//! let mut agent = DeploymentAgent::paper()?;                       // §4.2
//! let cell = ConvexPolygon::rectangle(0.0, 10.0, -10.0, 0.0)?;     // its cell
//! let x_hat = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);        // x̂(k)
//! let step = agent.control(&x_hat, &cell, &DVector::zeros(4))?;    // one step of §3
//! assert!(step.plan().is_some());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A [`Plant`] groups the model (2), its observer (3) and `Σ_δ`, `Σ_γ`; a
//! [`DeploymentAgent`] owns one controller, its error moments and its last
//! plan, and [`DeploymentAgent::control`] is the whole step of the paper;
//! a [`Fleet`] runs a round for all agents (cells, then agents in
//! parallel). Everything else stays public one level down.
//!
//! ## The pipeline of one control step
//!
//! 1. **Model.** [`eq01_continuous_model::ContinuousModel`] (1) is
//!    discretised by zero-order hold into
//!    [`eq02_discretisation::DiscreteModel`] (2), with the noise covariance
//!    `Σ_δ` by [`eq02_discretisation::sigma_delta`] (Van Loan).
//! 2. **Observer.** [`eq03_observer::Observer`] (3) with the steady-state
//!    LQE gain (a DARE, [`linalg::dare`]); its error (4) and estimate (5)
//!    dynamics; the error moments `Σ_ε(k)`, `μ_ε(k)` of Proposition 1
//!    ([`prop1_error_covariance::ErrorMoments`]).
//! 3. **Cell.** [`eq06_voronoi_cell::voronoi_cells`] (6) and
//!    [`geometry::chebyshev_centre`] give `H_{i,W} x ≤ θ_i` and the
//!    objective point.
//! 4. **Prediction.** (7)–(9): [`eq07_prediction::EstimatePrediction`],
//!    [`eq08_error_prediction::ErrorPrediction`],
//!    [`eq09_block_toeplitz`].
//! 5. **Chance constraint.** `Σ_Ξ`, `μ_Ξ` (15)–(16)
//!    ([`eq15_disturbance_covariance::DisturbanceModel`]), certified by
//!    Proposition 2 ([`prop2_positive_definite::certify_sigma_Xi`]); the level
//!    `α` (13) ([`eq13_chi_squared::alpha`]); the tightening `b` (17)
//!    ([`eq17_closed_form_bound::closed_form_bound`]), checked against the
//!    conic solve of (14) ([`eq14_bound_socp::socp_bound`]).
//! 6. **QP.** Cost (11) ([`eq11_cost::CondensedCost`]), cell constraint
//!    (12) ([`eq12_cell_constraint::HorizonCell`]), input set (10c) and the
//!    problem (10) ([`eq10_problem::assemble_qp`]), solved by a
//!    [`qp::QpBackend`]: clarabel or the dual active-set method.
//!
//! **Extension beyond the paper.** [`ext_tightening`] offers other
//! tightenings of the cell rows with a stated guarantee (`positions`,
//! `bonferroni`, `risk_allocation`: joint; `individual`: per row), chosen by
//! [`CcmpcSettings::with_tightening`]; the default is the paper's (17).
//!
//! [`controller::Ccmpc::step`] runs steps 4–6 from an estimate, a cell and
//! the moments, and returns an explicit [`controller::StepOutcome`];
//! [`DeploymentAgent::control`] adds the centre, the objective point, the
//! fallback and the moment update around it ([`deployment`]).
//! [`experiment`] closes the loop of §4 around the nonlinear quadrotors of
//! [`sim`]; [`paper`] holds the §4 data.
//!
//! ## Equation index
//!
//! | eq. | module | eq. | module |
//! |---|---|---|---|
//! | (1) | [`eq01_continuous_model`] | (10) | [`eq10_problem`] |
//! | (2) | [`eq02_discretisation`] | (11) | [`eq11_cost`] |
//! | (3) | [`eq03_observer`], [`linalg::dare`] | (12) | [`eq12_cell_constraint`] |
//! | (4) | [`eq04_error_dynamics`] | (13) | [`eq13_chi_squared`] |
//! | (5) | [`eq05_estimate_dynamics`] | (14) | [`eq14_bound_socp`] |
//! | Prop. 1 | [`prop1_error_covariance`] | (15) | [`eq15_disturbance_covariance`] |
//! | (6) | [`eq06_voronoi_cell`], [`geometry`] | (16) | [`eq16_error_covariance`] |
//! | (7) | [`eq07_prediction`] | (17) | [`eq17_closed_form_bound`] |
//! | (8) | [`eq08_error_prediction`] | Prop. 2 | [`prop2_positive_definite`] |
//! | (9) | [`eq09_block_toeplitz`] | (18) | [`paper`], [`eq02_discretisation::DiscreteModel::paper_model_18`] |
//!
//! Extension beyond the paper: [`ext_soft_constraints`], exact (L1)
//! softening of the cell rows of (10) when even the tightened cell is empty.
//!
//! ## Error policy
//!
//! Anything a user passes in is validated, and a bad input is a typed error
//! that names the value and what was expected: one `thiserror` enum per
//! concern, each `#[non_exhaustive]`, each wrapping
//! [`linalg::InputError`] for malformed matrices. Solver outcomes
//! (infeasible, iteration limit, reduced accuracy) are data, not errors:
//! they are returned as [`qp::QpStatus`] values that the caller must look
//! at. Nothing panics on user input; the few panics left are programmer
//! misuse and are documented in `# Panics` sections.
#![deny(missing_docs)]
#![deny(clippy::float_cmp)]
// The paper's symbols (`A_L`, `G_u`, `Sigma_Xi`) are used as identifiers so
// that the code reads beside the paper.
#![allow(non_snake_case)]

pub mod prec;

pub mod linalg;
pub mod qp;

pub mod eq01_continuous_model;
pub mod eq02_discretisation;
pub mod eq03_observer;
pub mod eq04_error_dynamics;
pub mod eq05_estimate_dynamics;
pub mod prop1_error_covariance;

pub mod eq06_voronoi_cell;
pub mod geometry;

pub mod eq07_prediction;
pub mod eq08_error_prediction;
pub mod eq09_block_toeplitz;
pub mod eq10_problem;
pub mod eq11_cost;
pub mod eq12_cell_constraint;
pub mod eq13_chi_squared;
pub mod eq14_bound_socp;
pub mod eq15_disturbance_covariance;
pub mod eq16_error_covariance;
pub mod eq17_closed_form_bound;
pub mod prop2_positive_definite;

pub mod ext_offset_free;
pub mod ext_safeguard;
pub mod ext_soft_constraints;

pub mod campaign;
pub mod controller;
pub mod deployment;
pub mod experiment;
pub mod ext_tightening;
pub mod paper;
mod parallel;
pub mod sim;
pub mod verification;

pub use nalgebra;

pub use controller::{Ccmpc, CcmpcSettings, ControllerError, Plan, StepOutcome, StepReport};
pub use deployment::{
    AgentError, AgentPolicies, AgentStep, AppliedInput, CentreRoute, DeploymentAgent, Fleet,
    FleetError, FleetRound, InfeasiblePolicy, MuEpsPolicy, Plant, PlantError, TargetPolicy,
};
pub use eq06_voronoi_cell::VoronoiCell;
pub use geometry::{ChebyshevCentre, ConvexPolygon, GeometryError};
pub use paper::{PositionSetup, SetupError};
pub use qp::{ClarabelBackend, QpBackend, QpStatus, SelectedBackend};

/// The README's code examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
