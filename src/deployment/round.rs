//! One control round, shared by [`crate::Fleet`] and
//! [`crate::experiment::VehicleRun`]: the cells (6) of the estimated
//! positions (and, under the safeguard, the plans' neighbours), then an
//! agent's step in its cell.

use nalgebra::DVector;

use super::agent::{AgentError, AgentStep, DeploymentAgent, Pending};
use super::fleet_error::FleetError;
use crate::eq02_discretisation::DiscreteModel;
use crate::eq06_voronoi_cell::{voronoi_partition, TieGroup, VoronoiCell};
use crate::ext_safeguard::{plan_neighbours, PlanNeighbours};
use crate::geometry::ConvexPolygon;
use crate::linalg::{check_finite_vec, check_vec_len, InputError};
use crate::qp::QpBackend;

/// An agent of a round: identifier (for errors), model, estimate `x̂(k)`.
pub(crate) type Member<'a> = (usize, &'a DiscreteModel, &'a DVector<f64>);

/// The cells of one round (and the safeguard's plan neighbours), in member
/// order.
#[derive(Debug, Clone)]
pub(crate) struct Round {
    /// The Voronoi cell of each member.
    pub(crate) cells: Vec<VoronoiCell>,
    /// The members whose generators tie (indices into the members).
    pub(crate) ties: Vec<TieGroup>,
    /// Whether each member's estimate was outside `W` (generator clamped).
    pub(crate) outside: Vec<bool>,
    /// Per member, the references bounding its cell of the plans (`None`:
    /// not safeguarded).
    plans: Vec<Option<PlanNeighbours>>,
}

impl Round {
    /// Partitions `region` by the members' estimated positions.
    ///
    /// # Errors
    /// [`FleetError::Estimate`] (naming the member) for an estimate of the
    /// wrong length or not finite; [`FleetError::Geometry`] if the
    /// partition fails.
    pub(crate) fn partition(
        region: &ConvexPolygon,
        members: &[Member<'_>],
    ) -> Result<Self, FleetError> {
        let mut outside = Vec::with_capacity(members.len());
        let mut positions = Vec::with_capacity(members.len());
        for &(agent, model, x_hat) in members {
            let (p, out) = generator(region, model, x_hat)
                .map_err(|source| FleetError::Estimate { agent, source })?;
            outside.push(out);
            positions.push(p);
        }
        let partition = voronoi_partition(region, &positions)?;
        Ok(Self {
            cells: partition.cells,
            ties: partition.ties,
            outside,
            plans: vec![None; members.len()],
        })
    }

    /// Adds the safeguard's plan neighbours for the members flagged in
    /// `guarded`, from every member's reference over `N_p`
    /// ([`plan_neighbours`]).
    pub(crate) fn with_plans(
        mut self,
        references: &[Vec<[f64; 2]>],
        N_p: usize,
        guarded: &[bool],
    ) -> Self {
        self.plans = plan_neighbours(references, N_p)
            .into_iter()
            .zip(guarded)
            .map(|(nb, &g)| g.then_some(nb))
            .collect();
        self
    }

    /// Computes member `index`'s step in its cell, uncommitted (safeguarded
    /// if [`Round::with_plans`] flagged it).
    ///
    /// # Errors
    /// As [`DeploymentAgent::control`].
    pub(crate) fn prepare<B: QpBackend>(
        &self,
        index: usize,
        agent: &mut DeploymentAgent<B>,
        x_hat: &DVector<f64>,
        region: &ConvexPolygon,
        mu_d: &DVector<f64>,
    ) -> Result<(AgentStep, Pending), AgentError> {
        let cell = &self.cells[index].polygon;
        match &self.plans[index] {
            Some(nb) => agent.prepare_with(x_hat, cell, mu_d, Some((region, nb, self.cells.len()))),
            None => agent.prepare(x_hat, cell, mu_d),
        }
    }
}

/// The Voronoi generator of `x_hat`: its position, or the nearest point of
/// `region` (and `true`) when outside.
///
/// # Errors
/// [`InputError`] for an estimate of the wrong length or not finite.
pub(crate) fn generator(
    region: &ConvexPolygon,
    model: &DiscreteModel,
    x_hat: &DVector<f64>,
) -> Result<([f64; 2], bool), InputError> {
    check_vec_len("x_hat", x_hat, model.n())?;
    check_finite_vec("x_hat", x_hat)?;
    let layout = model.layout();
    let p = [x_hat[layout.x_index()], x_hat[layout.y_index()]];
    Ok(if region.violation(p) > 0.0 {
        (region.nearest_point(p), true)
    } else {
        (p, false)
    })
}
