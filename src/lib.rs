//! # ccmpc — chance-constrained MPC for Voronoi-based multi-agent deployment
//!
//! Reference implementation of T. Chevet, C. Stoica Maniu, C. Vlad and
//! Y. Zhang, *Chance-Constrained MPC for Voronoi-based Multi-Agent System
//! Deployment* (IFAC World Congress, 2020). Modules map one to one to the
//! paper's equations; `docs/equations.md` maps each equation to its item and
//! to the tests that check it.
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

pub mod controller;
pub mod paper;
pub mod sim;
pub mod verification;
