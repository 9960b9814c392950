//! The paper's deployment loop: a [`Plant`], a [`DeploymentAgent`] per
//! vehicle, a [`Fleet`] running the rounds.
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
//! For another loop, use [`crate::controller`] and the `eqNN_*` modules.

mod agent;
mod fleet;
mod fleet_error;
mod policy;
mod round;

pub use crate::plant::{Plant, PlantError};
pub use agent::{AgentError, AgentStep, DeploymentAgent};
pub use fleet::{Fleet, FleetRound};
pub use fleet_error::FleetError;
pub use policy::{
    AgentPolicies, AppliedInput, CentreRoute, InfeasiblePolicy, MuEpsPolicy, TargetPolicy,
};
pub(crate) use round::{Member, Round};
