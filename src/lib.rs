//! # ccmpc — chance-constrained MPC for Voronoi-based multi-agent deployment
//!
//! Reference implementation of T. Chevet, C. Stoica Maniu, C. Vlad and
//! Y. Zhang, *Chance-Constrained MPC for Voronoi-based Multi-Agent System
//! Deployment* (IFAC World Congress, 2020), one module per equation.
//! `docs/equations.md` maps each equation to its item and tests;
//! `docs/errata.md` lists where the paper is wrong or silent.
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
//! A [`Plant`] groups the model (2), its observer (3) and `Σ_δ`, `Σ_γ`;
//! [`DeploymentAgent::control`] is the paper's whole step; a [`Fleet`] runs
//! a round for all agents.
//!
//! ## The pipeline of one control step
//!
//! 1. **Model.** [`eq01_continuous_model::ContinuousModel`] (1), sampled by
//!    zero-order hold into [`eq02_discretisation::DiscreteModel`] (2);
//!    `Σ_δ` by [`eq02_discretisation::sigma_delta`] (Van Loan).
//! 2. **Observer.** [`eq03_observer::Observer`] (3), steady-state LQE gain
//!    ([`linalg::dare`]); error (4) and estimate (5) dynamics; the moments
//!    `Σ_ε(k)`, `μ_ε(k)` of Proposition 1
//!    ([`prop1_error_covariance::ErrorMoments`]).
//! 3. **Cell.** [`eq06_voronoi_cell::voronoi_cells`] (6) and
//!    [`geometry::chebyshev_centre`]: `H_{i,W} x ≤ θ_i`, objective point.
//! 4. **Prediction.** (7)–(9): [`eq07_prediction::EstimatePrediction`],
//!    [`eq08_error_prediction::ErrorPrediction`], [`eq09_block_toeplitz`].
//! 5. **Chance constraint.** `Σ_Ξ`, `μ_Ξ` (15)–(16)
//!    ([`eq15_disturbance_covariance::DisturbanceModel`]), certified by
//!    Proposition 2 ([`prop2_positive_definite::certify_sigma_Xi`]); `α`
//!    (13) ([`eq13_chi_squared::alpha`]); `b` (17)
//!    ([`eq17_closed_form_bound::closed_form_bound`]), checked against (14)
//!    ([`eq14_bound_socp::socp_bound`]).
//! 6. **QP.** Cost (11) ([`eq11_cost::CondensedCost`]), cell constraint
//!    (12) ([`eq12_cell_constraint::HorizonCell`]), input set (10c), problem
//!    (10) ([`eq10_problem::assemble_qp`]), solved by a [`qp::QpBackend`]
//!    (clarabel or dual active set).
//!
//! [`controller::Ccmpc::step`] runs steps 4–6 and returns a
//! [`controller::StepOutcome`]; [`DeploymentAgent::control`] adds the
//! centre, objective point, fallback and moment update ([`deployment`]).
//! [`experiment`] closes the §4 loop around the quadrotors of [`sim`];
//! [`paper`] holds the §4 numbers, [`setup`] assembles them.
//!
//! **Extensions beyond the paper**, opt-in (the defaults are the paper's):
//! tightenings of the cell rows ([`ext_tightening`]), exact softening
//! ([`ext_soft_constraints`]), offset-free deployment ([`ext_offset_free`],
//! with the exact tilt of [`ext_input_map`]), the closed-loop safeguard
//! ([`ext_safeguard`]) and Monte Carlo campaigns
//! ([`campaign`]).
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
//! | (9) | [`eq09_block_toeplitz`] | (18) | [`setup`], [`eq02_discretisation::DiscreteModel::paper_model_18`] |
//!
//! ## Error policy
//!
//! Every input is validated; a bad one is a typed error naming the value
//! and what was expected (one `#[non_exhaustive]` `thiserror` enum per
//! concern, wrapping [`linalg::InputError`] for malformed matrices). Solver
//! outcomes (infeasible, iteration limit, reduced accuracy) are data, not
//! errors: [`qp::QpStatus`] values the caller must check. Nothing panics on
//! user input; the few panics left are programmer misuse, documented in
//! `# Panics` sections.
#![deny(missing_docs)]
#![deny(clippy::float_cmp)]
// The paper's symbols (`A_L`, `G_u`, `Sigma_Xi`) are identifiers.
#![allow(non_snake_case)]

pub mod paper;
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

pub mod plant;

pub mod ext_input_map;
pub mod ext_offset_free;
pub mod ext_safeguard;
pub mod ext_soft_constraints;
pub mod ext_tightening;

pub mod controller;
pub mod setup;

pub mod campaign;
pub mod deployment;
pub mod experiment;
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
pub use qp::{ClarabelBackend, QpBackend, QpStatus, SelectedBackend};
pub use setup::{PositionSetup, SetupError};

/// The README's code examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
