//! The parts of [`Ccmpc::step`]: prediction terms of (11) and (17), the cell
//! rows, the softening, and the clipped unconstrained plan.

use nalgebra::DVector;

use super::{Ccmpc, ControllerError, Plan, StepInput, StepOutcome};
use crate::eq01_continuous_model::StateLayout;
use crate::eq12_cell_constraint::write_position_rows;
use crate::eq15_disturbance_covariance::constant_mu_Delta;
use crate::ext_soft_constraints::{SoftWeights, SoftenedQp};
use crate::linalg::{check_finite_vec, check_vec_len};
use crate::qp::{QpBackend, QpSolution, QpStatus};

impl<B: QpBackend> Ccmpc<B> {
    /// Solves the infeasible QP (10) with its cell rows softened
    /// ([`SoftenedQp::problem_10`]), returning [`StepOutcome::Softened`] or
    /// [`StepOutcome::SolverFailed`] and the iterations (extension beyond the
    /// paper); [`Ccmpc::last_qp`] keeps the hard QP.
    pub(super) fn soften(
        &mut self,
        weights: SoftWeights,
        q: &DVector<f64>,
    ) -> Result<(StepOutcome, u32), ControllerError> {
        let m = self.data.plant.model().m();
        let soft = SoftenedQp::problem_10(&self.qp, weights)?;
        let sol = soft.solve(&mut self.backend)?;
        let outcome = match sol.status {
            QpStatus::Solved => StepOutcome::Softened {
                max_slack: sol.max_slack(),
                plan: Plan {
                    u: sol.U.rows(0, m).into_owned(),
                    cost: self.data.cost.value(q, &sol.U),
                    U: sol.U,
                },
            },
            status => StepOutcome::SolverFailed {
                status,
                last_iterate: sol.U,
            },
        };
        Ok((outcome, sol.iterations))
    }

    /// Writes the cell rows (12) with the tightening `b` into the QP buffer.
    pub(super) fn write_cell(
        &mut self,
        input: &StepInput<'_>,
        free_pos: &[[f64; 2]],
        b: &DVector<f64>,
    ) -> Result<(), ControllerError> {
        let qp = &mut self.qp;
        write_position_rows(
            input.H_W,
            input.theta,
            &self.data.G_u_pos,
            free_pos,
            b,
            &mut qp.G,
            &mut qp.h,
        )?;
        check_finite_vec("h", &qp.h)?;
        Ok(())
    }

    /// Writes the cell rows with `b` and solves the QP.
    pub(super) fn solve_cell(
        &mut self,
        input: &StepInput<'_>,
        free_pos: &[[f64; 2]],
        b: &DVector<f64>,
    ) -> Result<QpSolution, ControllerError> {
        self.write_cell(input, free_pos, b)?;
        // The QP is assembled here from validated inputs (finite, the right
        // shapes, P symmetric by construction).
        Ok(self.backend.solve_validated(&self.qp)?)
    }

    /// Computes the predicted error's mean `G_ε μ_E(k)`,
    /// `μ_E = F_ε μ_ε(k−1) + G_δ^ε μ_Δ` (`μ_Δ`: `N_p` copies of `μ_δ`); under
    /// `feedforward` ([`crate::ext_offset_free`]) `μ_E = F_ε μ_ε(k−1)`.
    pub(super) fn mean_response(
        &self,
        mu_eps_prev: &DVector<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<DVector<f64>, ControllerError> {
        let d = &*self.data;
        let mu_Delta = constant_mu_Delta(mu_delta, d.settings.N_p);
        let mu_E = match &d.G_delta {
            None => d.disturbance.mu_E(mu_eps_prev, &mu_Delta)?,
            // Feedforward: the mean drives the estimate (free response),
            // not the error, whose μ_Δ is then 0.
            Some(_) => {
                let zero = DVector::zeros(mu_Delta.len());
                d.disturbance.mu_E(mu_eps_prev, &zero)?
            }
        };
        Ok(&d.prediction.G_eps * mu_E)
    }

    /// Computes the terms shared by (11) and (17): the free response `F x̂`
    /// (`F x̂ + G_δ M_Δ` under `feedforward`) and
    /// `q = 2 G_uᵀ Q (F x̂ + G_ε μ_E − X⁰) − 2 R U⁰`.
    pub(super) fn prediction_terms(
        &self,
        input: &StepInput<'_>,
        mu_delta: &DVector<f64>,
        G_eps_mu: DVector<f64>,
    ) -> Result<PredictionTerms, ControllerError> {
        let d = &*self.data;
        let (n, N_p) = (d.plant.model().n(), d.settings.N_p);
        let mut free = &d.prediction.F * input.x_hat;
        if let Some(G_delta) = &d.G_delta {
            free.gemv(1.0, G_delta, &constant_mu_Delta(mu_delta, N_p), 1.0);
        }
        let mut deviation = &free + &G_eps_mu;
        for (i, v) in deviation.iter_mut().enumerate() {
            *v -= input.objective.x0[i % n];
        }
        let q = d
            .cost
            .linear_term(&deviation, input.objective.U0(N_p).as_ref())?;
        Ok(PredictionTerms { free, G_eps_mu, q })
    }

    /// Computes the minimiser of (11) without (12), `U = −P⁻¹ q`, clipped
    /// element-wise to (10c): a last-resort input ([`crate::InfeasiblePolicy`]).
    ///
    /// # Errors
    /// [`ControllerError`] for malformed input, as [`Ccmpc::step`].
    pub fn clipped_unconstrained_plan(
        &self,
        input: &StepInput<'_>,
    ) -> Result<DVector<f64>, ControllerError> {
        let d = &*self.data;
        check_vec_len("x_hat", input.x_hat, d.plant.model().n())?;
        check_finite_vec("x_hat", input.x_hat)?;
        let mu_delta = self.mu_delta(input.mu_d)?;
        let mean = self.mean_response(input.moments_prev.mu_eps(), &mu_delta)?;
        let q = self.prediction_terms(input, &mu_delta, mean)?.q;
        let U = d.P_cholesky.solve(&(-q));
        Ok(d.input.clip(&U))
    }
}

/// Extracts `[x, y]` of each of the `N_p` blocks of a stacked state vector.
pub(super) fn stacked_positions(
    v: &DVector<f64>,
    layout: StateLayout,
    N_p: usize,
) -> Vec<[f64; 2]> {
    let (n, ix, iy) = (layout.n(), layout.x_index(), layout.y_index());
    (0..N_p).map(|l| [v[l * n + ix], v[l * n + iy]]).collect()
}

/// What [`Ccmpc`]'s `prediction_terms` computes for a step.
pub(super) struct PredictionTerms {
    /// `F x̂(k)` (feedforward: `F x̂(k) + G_δ M_Δ`).
    pub(super) free: DVector<f64>,
    /// `G_ε μ_E(k)`.
    pub(super) G_eps_mu: DVector<f64>,
    /// The linear term `q` of (11).
    pub(super) q: DVector<f64>,
}
