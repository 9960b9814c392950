//! The deployment loop of the paper as a library: a [`Plant`], one
//! [`DeploymentAgent`] per vehicle, and a [`Fleet`] that runs a control
//! round for all of them.
//!
//! ```text
//! Fleet::round(estimates, μ_d)
//!   ├─ Voronoi cells (6) of the estimated positions        eq06_voronoi_cell
//!   └─ per agent, in parallel: DeploymentAgent::control
//!        ├─ Chebyshev centre → objective point (§2.2)       geometry::chebyshev
//!        ├─ CCMPC step (7)–(17)                             controller::Ccmpc::step
//!        ├─ fallback when there is no optimum               InfeasiblePolicy
//!        └─ error moments, Proposition 1                    prop1_error_covariance
//! ```
//!
//! The building blocks stay public one level down ([`crate::controller`],
//! the `eqNN_*` modules) for those who need another loop.

mod agent;
mod fleet;
mod plant;
mod policy;

pub use agent::{AgentError, AgentStep, DeploymentAgent};
pub(crate) use fleet::generator;
pub use fleet::{Fleet, FleetError, FleetRound};
pub use plant::{Plant, PlantError};
pub use policy::{
    AgentPolicies, AppliedInput, CentreRoute, InfeasiblePolicy, MuEpsPolicy, TargetPolicy,
};
