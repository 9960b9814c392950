//! Why a fleet's round could not be completed.

use thiserror::Error;

use super::agent::AgentError;
use crate::geometry::GeometryError;
use crate::linalg::InputError;

/// A round that could not be completed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FleetError {
    /// A fleet needs at least one agent.
    #[error("a fleet needs at least one agent")]
    NoAgents,
    /// One estimate per agent is needed.
    #[error("{found} estimates for a fleet of {expected} agents")]
    EstimateCount {
        /// Agents in the fleet.
        expected: usize,
        /// Estimates given.
        found: usize,
    },
    /// An agent's estimate is malformed.
    #[error("agent {agent}: {source}")]
    Estimate {
        /// The agent.
        agent: usize,
        /// What is wrong with it.
        source: InputError,
    },
    /// The cells could not be computed (a numerically empty cell, or a
    /// coordinate the triangulation refuses).
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// Safeguarded agents must share one horizon, and this one's differs
    /// (extension beyond the paper).
    #[error("agent {agent}: safeguard = \"recursive\" needs one horizon for the fleet: N_p = {found}, expected {expected} (the first safeguarded agent's)")]
    SafeguardHorizon {
        /// The agent.
        agent: usize,
        /// Its horizon.
        found: usize,
        /// The first safeguarded agent's.
        expected: usize,
    },
    /// An agent's control step could not be taken.
    #[error("agent {agent}: {source}")]
    Agent {
        /// The agent (its index in the fleet).
        agent: usize,
        /// What failed.
        source: AgentError,
    },
}
