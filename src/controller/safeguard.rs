//! Extension beyond the paper: the step of a controller with
//! `safeguard = "recursive"` ([`crate::ext_safeguard`], `docs/safety.md`).

use nalgebra::{DMatrix, DVector};

use super::{check_objective, check_vector, Ccmpc, ControllerError, Plan, StepOutcome, StepReport};
use crate::eq10_problem::ObjectivePoint;
use crate::ext_safeguard::{
    confidence, step_rows, BiasModel, MeanDynamics, NominalState, SafeRow, SafeguardCase,
    SafeguardModel, SafeguardReport,
};
use crate::ext_soft_constraints::{SoftWeights, SoftenedQp};
use crate::geometry::ConvexPolygon;
use crate::linalg::{check_finite, check_finite_vec, check_shape, InputError};
use crate::prop1_error_covariance::ErrorMoments;
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpStatus};

/// Steps after the horizon over which the terminal row's mean is bounded
/// ([`Ccmpc::step_recursive`]): the means converge geometrically (the
/// bias by its stable `Φ_b`, the deviation's mean by `A_K`, stable on the
/// physical states; under `estimated` its disturbance part follows the
/// bias's, `μ_{e,d} + b_d` constant), and the scan stops earlier once an
/// increment is below `1e-13` of the mean.
pub const TAIL_STEPS: usize = 2000;

/// How far below the LP's largest feasible `λ` the relaxed problem is
/// solved, so that its feasible set has an interior for the back end.
pub const RELAX_GAP: f64 = 1e-6;

/// The halvings of [`Ccmpc::step_recursive`]'s bisection on `λ` (the
/// active-set back end's route, and clarabel's when its LP gives no usable
/// `λ`): from the bracket `[λ_prev, 1]` when the previous step's `λ_prev`
/// is still feasible (Theorem 1 of docs/safety.md: usually), else `[0, 1]`,
/// so `λ` to `2⁻¹⁰ ≈ 10⁻³` of the bracket.
pub const BISECTION_STEPS: usize = 10;

/// What one step of a safeguarded controller takes
/// ([`Ccmpc::step_recursive`]).
#[derive(Debug, Clone, Copy)]
pub struct RecursiveInput<'a> {
    /// The estimate `x̂(k)` (`n`).
    pub x_hat: &'a DVector<f64>,
    /// The nominal state `z(k)` and the deviation's mean `μ_e(k)`.
    pub nominal: &'a NominalState,
    /// The region `W`.
    pub region: &'a ConvexPolygon,
    /// The agent's own reference `w_i(k + l | k − 1)`, `l = 1 … N_p`: its
    /// previous plan's mean true positions shifted by one step and extended
    /// at rest (at the start, its estimated position at every step).
    pub reference: &'a [[f64; 2]],
    /// Per horizon step `l = 1 … N_p`, the references of the agents whose
    /// bisector bounds the agent's cell at `k + l`
    /// ([`crate::ext_safeguard::reference_neighbours`]).
    pub neighbours: &'a [Vec<[f64; 2]>],
    /// The number of agents of the fleet (for the row count of
    /// `bonferroni`'s split: `W`'s facets and the other agents).
    pub n_agents: usize,
    /// The objective point `(x⁰, u⁰)`.
    pub objective: &'a ObjectivePoint,
    /// The known mean `μ_d` (`n`), taken constant over the horizon.
    pub mu_d: &'a DVector<f64>,
    /// How the mean `b` of the estimation error of the observer that
    /// produces `x̂` moves under the current `μ_d` (its value at `k` is
    /// `nominal.bias`).
    pub bias: &'a BiasModel,
    /// `Σ_ε(k−1)` (its `μ_ε(k−1)` is not used: the mean is the bias), for
    /// Proposition 2's certificate that the step reports.
    pub moments_prev: &'a ErrorMoments,
}

/// A solve of the reduced problem: its optimum in `w` and its largest
/// slack (0 unless softened), or the status and last iterate in `w` of the
/// solve that failed.
type Solve = Result<(DVector<f64>, f64), (QpStatus, DVector<f64>)>;

/// The reduced problem of a step before its back-off is chosen: rows
/// `G w ≤ base − λ backoff`, the first `cell` of them the cell rows.
struct Reduced {
    G: DMatrix<f64>,
    base: DVector<f64>,
    backoff: DVector<f64>,
    cell: usize,
}

impl Reduced {
    fn qp(&self, P: &DMatrix<f64>, q: &DVector<f64>, lambda: f64) -> DenseQp {
        DenseQp {
            P: P.clone(),
            q: q.clone(),
            G: self.G.clone(),
            h: &self.base - &self.backoff * lambda,
        }
    }
}

impl<B: QpBackend> Ccmpc<B> {
    /// The safeguard's constant data, if the controller has
    /// `safeguard = "recursive"`.
    #[must_use]
    pub fn safeguard_model(&self) -> Option<&SafeguardModel> {
        self.data.safeguard.as_ref()
    }

    /// Extension beyond the paper: one step of a controller with
    /// `safeguard = "recursive"` ([`crate::ext_safeguard`],
    /// `docs/safety.md#the-formulation`).
    ///
    /// Minimises (11) over the nominal inputs `V`, with the predicted
    /// estimate `z + ē` (`ē` the deviation's mean given `x̂(k) − z(k)`) and
    /// the applied inputs `v + K ē`, subject to: at every horizon step `l`,
    /// the mean true position in the cell of the references (`W`'s facets
    /// tightened by `κ √(hᵀ P̄ h)`, the bisectors by `κ σ̄ + r`; the last step's
    /// facets by the largest mean of the rest of time), the inputs `|v + K
    /// μ_e| ≤ u_max − κ_u σ_u` (`κ_u = Φ⁻¹(P)`), and the terminal rest. A
    /// problem without a feasible point is solved at the largest feasible
    /// scaling `λ` of the back-offs ([`SafeguardCase::Relaxed`]: on an
    /// interior-point back end by one LP, on another by bisection on the
    /// back end's own verdicts, [`BISECTION_STEPS`] halvings), or, if
    /// even `λ = 0` admits no plan, softened ([`SafeguardCase::Softened`],
    /// with [`crate::CcmpcSettings::soften`]'s weights or the defaults).
    ///
    /// The outcome's plan holds the nominal inputs `V` and, in `u`, the
    /// applied `v*(k) + K (x̂(k) − z(k))`, clipped to (10c).
    /// [`Ccmpc::last_qp`] is then the problem with the full back-off in the
    /// reduced variables `w` (`V = S z + N w`, [`SafeguardModel`]) as the
    /// back end solved it: its cell rows, horizon step by horizon step (on
    /// an interior-point back end, [`QpBackend::is_interior_point`],
    /// without the rows that the step's other rows make redundant: the same
    /// feasible set up to the geometry's tolerances, normals within
    /// `1e-14` of parallel and repeated rows within `1e-12 |θ|`), then two
    /// input rows per input entry.
    ///
    /// # Errors
    /// [`ControllerError::Safeguard`] on a controller without the safeguard;
    /// [`ControllerError::Input`] for malformed input (lengths, non-finite
    /// values, `N_p` references); a back end that refuses the problem.
    pub fn step_recursive(
        &mut self,
        input: &RecursiveInput<'_>,
    ) -> Result<StepReport, ControllerError> {
        let data = std::sync::Arc::clone(&self.data);
        let d = &*data;
        let Some(sg) = d.safeguard.as_ref() else {
            return Err(ControllerError::SafeguardOff);
        };
        let model = d.plant.model();
        let (n, m, N_p) = (model.n(), model.m(), d.settings.N_p);
        check_vector("x_hat", input.x_hat, n)?;
        check_vector("z", &input.nominal.z, n)?;
        check_vector("mu_e", &input.nominal.mu_e, n)?;
        check_objective(input.objective, n, m)?;
        check_vector("bias", &input.nominal.bias, n)?;
        check_vector("b_ss", &input.bias.b_ss, n)?;
        check_shape("Phi_b", &input.bias.Phi, n, n)?;
        check_finite("Phi_b", &input.bias.Phi)?;
        // One point per horizon step (`reference`), one list per step
        // (`neighbours`).
        check_count("reference", input.reference.len(), N_p, 2)?;
        check_count("neighbours", input.neighbours.len(), N_p, 1)?;
        check_points("reference", std::iter::once(input.reference))?;
        check_points("neighbours", input.neighbours.iter().map(Vec::as_slice))?;
        // Proposition 2's certificate, as the paper's step reports it.
        let cov = self.covariance_blocks(input.moments_prev.Sigma_eps())?;
        let lmin = cov.min_eigenvalue;
        self.cache = Some(cov);

        // The deviation's means: unconditional (for the back-off) and
        // given e(k) = x̂(k) − z(k) (for the cost).
        let mu_delta = self.mu_delta(input.mu_d)?;
        // The bias b(t) of the estimate, and the estimate's mean drift
        // over a step: x̂ = x − b, so E[x̂⁺] = A x̂ + B u + c(t) with
        // c(t) = μ_δ + A b(t) − b(t+1).
        let A = model.A();
        let dynamics = MeanDynamics {
            A_K: &sg.A_K,
            A,
            mu_delta: &mu_delta,
            bias: input.bias,
        };
        let mut b_path = vec![input.nominal.bias.clone()];
        let mut drifts: Vec<DVector<f64>> = Vec::with_capacity(N_p + 2);
        for l in 0..N_p + 2 {
            let (mut b_next, mut c) = (DVector::zeros(n), DVector::zeros(n));
            dynamics.drift_into(&b_path[l], &mut b_next, &mut c);
            b_path.push(b_next);
            drifts.push(c);
        }
        let z = &input.nominal.z;
        let mut me = input.nominal.mu_e.clone();
        let mut ebar = input.x_hat - z;
        let mut mean_pos = Vec::with_capacity(N_p + 2);
        let mut K_mu = DVector::zeros(m * N_p);
        let mut K_ebar = DVector::zeros(m * N_p);
        let mut E_bar = DVector::zeros(n * N_p);
        let mut mu_e_next = drifts[0].clone();
        mu_e_next.gemv(1.0, &sg.A_K, &me, 1.0);
        let mut next = DVector::zeros(n);
        let (ix, iy) = (sg.layout().x_index(), sg.layout().y_index());
        for (l, (b, c)) in b_path.iter().zip(&drifts).enumerate() {
            mean_pos.push([me[ix] + b[ix], me[iy] + b[iy]]);
            if l < N_p {
                K_mu.rows_mut(l * m, m).gemv(1.0, &sg.K, &me, 0.0);
                K_ebar.rows_mut(l * m, m).gemv(1.0, &sg.K, &ebar, 0.0);
            }
            next.copy_from(c);
            next.gemv(1.0, &sg.A_K, &ebar, 1.0);
            std::mem::swap(&mut ebar, &mut next);
            if l < N_p {
                E_bar.rows_mut(l * n, n).copy_from(&ebar);
            }
            next.copy_from(c);
            next.gemv(1.0, &sg.A_K, &me, 1.0);
            std::mem::swap(&mut me, &mut next);
        }
        let tail_start = (me, b_path[N_p + 2].clone());
        let (normals, offsets) = (input.region.normals(), input.region.offsets());
        let tail = terminal_tail(sg, &dynamics, &mean_pos[N_p..], tail_start, normals);

        // The cost (11) on z + ē and v + K ē.
        let mut deviation = E_bar;
        deviation.gemv(1.0, &d.prediction.F, z, 1.0);
        for (i, v) in deviation.iter_mut().enumerate() {
            *v -= input.objective.x0[i % n];
        }
        let U0 = input
            .objective
            .U0(N_p)
            .unwrap_or_else(|| DVector::zeros(m * N_p))
            - &K_ebar;
        let mut q = d.cost.linear_term(&deviation, Some(&U0))?;
        let V_p = &sg.S * z;
        q.gemv(1.0, &d.cost.P, &V_p, 1.0);
        let q_w = sg.N.tr_mul(&q);

        // The rows, in w with V = S z + N w: per horizon step the cell's,
        // then two per input entry.
        let rows_bound = normals.len() + input.n_agents.saturating_sub(1);
        let kappa = self.safeguard_kappa(rows_bound)?;
        let kappa_u = d.kappa_u;
        let r_free = sg.n_reduced();
        let free_pos = &sg.F_pos * z;
        let mut coincident = 0;
        let mut first_cell = (Vec::new(), Vec::new());
        let steps: Vec<Vec<SafeRow>> = (0..N_p)
            .map(|l| {
                let (rows, c) = step_rows(
                    sg,
                    (normals, offsets),
                    input.reference[l],
                    &input.neighbours[l],
                    d.settings.safety_radius,
                );
                coincident += c;
                rows
            })
            .collect();
        let n_cell: usize = steps.iter().map(Vec::len).sum();
        let n_rows = n_cell + 2 * m * N_p;
        let mut G = DMatrix::zeros(n_rows, r_free);
        let mut base = DVector::zeros(n_rows);
        let mut backoff = DVector::zeros(n_rows);
        let mut fixed_part = Vec::with_capacity(n_cell);
        // Per cell row on an interior-point back end: its normal and
        // right-hand side in the nominal position at the full back-off, for
        // the redundancy test.
        let interior_point = self.backend.is_interior_point();
        let mut planar = Vec::with_capacity(if interior_point { n_cell } else { 0 });
        let G_pos_t = &sg.G_pos_t;
        let mut i = 0;
        for (l, rows) in steps.iter().enumerate() {
            for (j, row) in rows.iter().enumerate() {
                let SafeRow {
                    h,
                    theta,
                    fixed,
                    sigma,
                } = *row;
                if l == 0 {
                    first_cell.0.push(h);
                    first_cell.1.push(theta);
                }
                let (gx, gy) = (G_pos_t.column(2 * l), G_pos_t.column(2 * l + 1));
                for c in 0..r_free {
                    G[(i, c)] = h[0] * gx[c] + h[1] * gy[c];
                }
                let mean = if l == N_p - 1 && j < normals.len() {
                    tail[j]
                } else {
                    h[0] * mean_pos[l + 1][0] + h[1] * mean_pos[l + 1][1]
                };
                let free = h[0] * free_pos[2 * l] + h[1] * free_pos[2 * l + 1];
                base[i] = theta - fixed - mean - free;
                backoff[i] = kappa * sigma;
                fixed_part.push(fixed + mean);
                if interior_point {
                    planar.push((h, theta - fixed - mean - kappa * sigma));
                }
                i += 1;
            }
        }
        let u_max = &d.settings.u_max;
        for l in 0..N_p {
            for j in 0..m {
                let idx = l * m + j;
                let (hi, lo) = (n_cell + 2 * idx, n_cell + 2 * idx + 1);
                for c in 0..r_free {
                    let v = sg.N[(idx, c)];
                    G[(hi, c)] = v;
                    G[(lo, c)] = -v;
                }
                base[hi] = u_max[j] - K_mu[idx] - V_p[idx];
                base[lo] = u_max[j] + K_mu[idx] + V_p[idx];
                backoff[hi] = kappa_u * sg.sigma_u[j];
                backoff[lo] = kappa_u * sg.sigma_u[j];
            }
        }
        check_finite_vec("the safeguard's right-hand sides", &base)?;
        let reduced = Reduced {
            G,
            base,
            backoff,
            cell: n_cell,
        };

        // Full back-off, else the largest feasible λ, else softened. On an
        // interior-point back end the full problem is solved without its
        // redundant cell rows (the same feasible set up to the geometry's
        // tolerances, a smaller KKT system).
        let P_w = &sg.P_reduced;
        let mut iterations = 0;
        self.qp = reduced.qp(P_w, &q_w, 1.0);
        if interior_point {
            let mut keep = Vec::with_capacity(self.qp.h.len());
            let mut start = 0;
            for rows in &steps {
                let end = start + rows.len();
                for (k, redundant) in redundant_rows(&planar[start..end]).into_iter().enumerate() {
                    if !redundant {
                        keep.push(start + k);
                    }
                }
                start = end;
            }
            keep.extend(n_cell..self.qp.h.len());
            self.qp.G = self.qp.G.select_rows(&keep);
            self.qp.h = self.qp.h.select_rows(&keep);
        }
        let full = self.backend.solve_validated(&self.qp)?;
        iterations += full.iterations;
        // The case, its λ, and the plan in w with its largest slack, or the
        // status and last iterate of the solve that failed.
        let (case, lambda, solved): (_, _, Solve) = match full.status {
            QpStatus::Solved => (SafeguardCase::Full, 1.0, Ok((full.x, 0.0))),
            s if s.is_infeasible() => {
                // The largest λ: by clarabel's LP on an interior-point back
                // end (one LP, then the QP), by bisection on the QP's own
                // verdict on the others (warm-started solves of a few µs
                // each, where one interior-point LP costs a millisecond).
                let (lam, its) = if interior_point {
                    largest_lambda(&reduced)?
                } else {
                    (None, 0)
                };
                iterations += its;
                let mut solved = None;
                if let Some(lam) = lam {
                    for l in [
                        (lam - RELAX_GAP).max(0.0),
                        (0.999 * lam - RELAX_GAP).max(0.0),
                    ] {
                        let sol = self.backend.solve_validated(&reduced.qp(P_w, &q_w, l))?;
                        iterations += sol.iterations;
                        if sol.status == QpStatus::Solved {
                            solved = Some((l, sol.x));
                            break;
                        }
                    }
                }
                if solved.is_none() {
                    // No LP, or the LP gave no usable λ (a reduced-accuracy
                    // stop, or a λ the back end finds infeasible): bisection
                    // on the QP's own verdict, from the previous step's λ
                    // or λ = 0.
                    let (s, its) = self.bisect_lambda(&reduced, P_w, &q_w)?;
                    iterations += its;
                    solved = s;
                }
                match solved {
                    Some((l, x)) => (SafeguardCase::Relaxed, l, Ok((x, 0.0))),
                    None => {
                        let weights = d.settings.soften.unwrap_or_default();
                        let (sol, its) = self.soften_reduced(&reduced, P_w, &q_w, weights)?;
                        iterations += its;
                        (SafeguardCase::Softened, 0.0, sol)
                    }
                }
            }
            s => (SafeguardCase::Full, 1.0, Err((s, full.x))),
        };
        self.safe_lambda = solved.is_ok().then_some(lambda);
        let h = &reduced.base - &reduced.backoff * lambda;
        let cell_rhs = h.rows(0, n_cell).into_owned();
        let tightening = DVector::from_iterator(
            n_cell,
            fixed_part
                .iter()
                .zip(reduced.backoff.iter())
                .map(|(f, k)| -(f + lambda * k)),
        );
        let (w, slack) = match solved {
            Ok(plan) => plan,
            Err((status, last)) => {
                return Ok(StepReport {
                    // The last iterate as nominal inputs, V = S z + N w.
                    outcome: StepOutcome::SolverFailed {
                        status,
                        last_iterate: &V_p + &sg.N * &last,
                    },
                    tightening,
                    cell_rhs,
                    iterations,
                    sigma_Xi_min_eigenvalue_bound: lmin,
                    risk_allocation: None,
                    safeguard: None,
                });
            }
        };
        let V = &V_p + &sg.N * &w;
        let v0 = V.rows(0, m).into_owned();
        let e_k = input.x_hat - z;
        let u_raw = &v0 + &sg.K * &e_k;
        let u = u_raw.zip_map(&d.settings.u_max, |v, b| v.clamp(-b, b));
        let input_clipped = u != u_raw;
        let z_next = model.A() * z + model.B() * &v0;
        let plan_pos = &free_pos + &sg.G_pos * &w;
        // w(k + 1 + l | k) for l = 1 … N_p: the plan's positions at
        // k + 2 … k + N_p, then its last one held at k + N_p + 1, each with
        // the mean of its time.
        let reference_next: Vec<[f64; 2]> = (1..=N_p)
            .map(|l| {
                let p = l.min(N_p - 1);
                [
                    plan_pos[2 * p] + mean_pos[l + 1][0],
                    plan_pos[2 * p + 1] + mean_pos[l + 1][1],
                ]
            })
            .collect();
        let kappa_k = lambda * kappa;
        let report = SafeguardReport {
            case,
            kappa_full: kappa,
            kappa: kappa_k,
            confidence: match case {
                SafeguardCase::Full => d.settings.P,
                SafeguardCase::Relaxed => {
                    confidence(d.settings.tightening, kappa_k, N_p, d.dof, rows_bound)
                }
                SafeguardCase::Softened => 0.0,
            },
            next: NominalState {
                z: z_next,
                mu_e: mu_e_next,
                bias: b_path[1].clone(),
            },
            reference_next,
            first_cell,
            input_clipped,
            coincident_references: coincident,
        };
        let plan = Plan {
            cost: d.cost.value(&q, &V),
            U: V,
            u,
        };
        let outcome = match case {
            SafeguardCase::Full => StepOutcome::Optimal(plan),
            SafeguardCase::Relaxed => StepOutcome::Relaxed {
                plan,
                confidence: report.confidence,
            },
            SafeguardCase::Softened => StepOutcome::Softened {
                plan,
                max_slack: slack,
            },
        };
        Ok(StepReport {
            outcome,
            tightening,
            cell_rhs,
            iterations,
            sigma_Xi_min_eigenvalue_bound: lmin,
            risk_allocation: None,
            safeguard: Some(report),
        })
    }

    /// The largest `λ` (to [`BISECTION_STEPS`] halvings) at which the back
    /// end solves the reduced problem, with its optimum; `None` if it does
    /// not solve it at `λ = 0`.
    #[allow(clippy::type_complexity)]
    fn bisect_lambda(
        &mut self,
        reduced: &Reduced,
        P_w: &DMatrix<f64>,
        q_w: &DVector<f64>,
    ) -> Result<(Option<(f64, DVector<f64>)>, u32), ControllerError> {
        let mut its = 0;
        // The previous step's λ first (feasible again by Theorem 1 when the
        // fleet's references moved as planned), then λ = 0.
        let mut start = None;
        let prev = self.safe_lambda.filter(|l| *l > 0.0 && *l < 1.0);
        for l in prev.into_iter().chain(std::iter::once(0.0)) {
            let sol = self.backend.solve_validated(&reduced.qp(P_w, q_w, l))?;
            its += sol.iterations;
            if sol.status == QpStatus::Solved {
                start = Some((l, sol.x));
                break;
            }
        }
        let Some((lo, best)) = start else {
            return Ok((None, its));
        };
        let (mut lo, mut hi, mut best) = (lo, 1.0, best);
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (lo + hi);
            let sol = self.backend.solve_validated(&reduced.qp(P_w, q_w, mid))?;
            its += sol.iterations;
            if sol.status == QpStatus::Solved {
                lo = mid;
                best = sol.x;
            } else {
                hi = mid;
            }
        }
        Ok((Some((lo, best)), its))
    }

    /// `κ` of the controller's tightening for first-step cells of at most
    /// `rows` rows ([`crate::ext_safeguard::kappa`]), kept for the last
    /// `rows` (a fleet's is fixed).
    fn safeguard_kappa(&mut self, rows: usize) -> Result<f64, ControllerError> {
        if let Some((r, k)) = self.safe_kappa {
            if r == rows {
                return Ok(k);
            }
        }
        let d = &*self.data;
        let k = crate::ext_safeguard::kappa(
            d.settings.tightening,
            d.settings.P,
            d.settings.N_p,
            d.dof,
            rows,
        )
        .map_err(ControllerError::SafeguardStep)?;
        self.safe_kappa = Some((rows, k));
        Ok(k)
    }

    /// The reduced problem at `λ = 0` with its cell rows softened: its plan
    /// in `w` and largest slack, or its status and last iterate in `w`.
    fn soften_reduced(
        &mut self,
        reduced: &Reduced,
        P_w: &DMatrix<f64>,
        q_w: &DVector<f64>,
        weights: SoftWeights,
    ) -> Result<(Solve, u32), ControllerError> {
        let hard = reduced.qp(P_w, q_w, 0.0);
        let soft = SoftenedQp::new(&hard, 0..reduced.cell, weights)?;
        let sol = soft.solve(&mut self.backend)?;
        let its = sol.iterations;
        Ok(match sol.status {
            QpStatus::Solved => {
                let slack = sol.max_slack();
                (Ok((sol.U, slack)), its)
            }
            status => (Err((status, sol.U)), its),
        })
    }
}

/// Refuses `found` entries of `name` where `expected` (one per horizon
/// step) are needed, as a shape `found × cols` against `expected × cols`.
fn check_count(name: &str, found: usize, expected: usize, cols: usize) -> Result<(), InputError> {
    if found == expected {
        return Ok(());
    }
    Err(InputError::Shape {
        name: name.to_owned(),
        rows: found,
        cols,
        expected_rows: expected,
        expected_cols: cols,
    })
}

/// Refuses a non-finite point of `lists`, naming `name[list][point]`.
fn check_points<'a>(
    name: &str,
    lists: impl Iterator<Item = &'a [[f64; 2]]>,
) -> Result<(), InputError> {
    for (row, list) in lists.enumerate() {
        for (col, p) in list.iter().enumerate() {
            for v in p {
                if !v.is_finite() {
                    return Err(InputError::NonFinite {
                        name: name.to_owned(),
                        row,
                        col,
                        value: *v,
                    });
                }
            }
        }
    }
    Ok(())
}

/// The largest `λ ∈ [0, 1]` for which `G w ≤ base − λ backoff` has a point
/// (an LP in `(w, λ)`, by clarabel), `None` if not even `λ = 0` has one or
/// clarabel stops without an answer; and the LP's iterations.
fn largest_lambda(reduced: &Reduced) -> Result<(Option<f64>, u32), ControllerError> {
    let (rows, r) = reduced.G.shape();
    let mut G = DMatrix::zeros(rows + 2, r + 1);
    G.view_mut((0, 0), (rows, r)).copy_from(&reduced.G);
    G.view_mut((0, r), (rows, 1)).copy_from(&reduced.backoff);
    let mut h = DVector::zeros(rows + 2);
    h.rows_mut(0, rows).copy_from(&reduced.base);
    G[(rows, r)] = 1.0; // λ ≤ 1
    h[rows] = 1.0;
    G[(rows + 1, r)] = -1.0; // λ ≥ 0
    let mut q = DVector::zeros(r + 1);
    q[r] = -1.0;
    let lp = DenseQp {
        P: DMatrix::zeros(r + 1, r + 1),
        q,
        G,
        h,
    };
    let sol = ClarabelBackend::default().solve_validated(&lp)?;
    // A reduced-accuracy stop is only a candidate: the QP at that λ must
    // still be solved for the step to be relaxed.
    Ok(match sol.status {
        QpStatus::Solved | QpStatus::AlmostSolved => {
            (Some(sol.x[r].clamp(0.0, 1.0)), sol.iterations)
        }
        _ => (None, sol.iterations),
    })
}

/// For each facet `h_j` of `W`, the largest mean `h_jᵀ d(t)` of the true
/// position's deviation over `t ≥ k + N_p` (with `μ_d` held): the means at
/// `k + N_p` and `k + N_p + 1` (`known`), then the recursion from
/// `start = (μ_e, b)` at `k + N_p + 2`, scanned for at most [`TAIL_STEPS`]
/// steps and stopped once an increment is below `1e-13` of the mean: the
/// terminal rows' mean, so that the plan held at rest after the horizon
/// keeps its facets for the rest of time.
fn terminal_tail(
    sg: &SafeguardModel,
    dynamics: &MeanDynamics<'_>,
    known: &[[f64; 2]],
    start: (DVector<f64>, DVector<f64>),
    normals: &[[f64; 2]],
) -> Vec<f64> {
    let mut best = vec![f64::NEG_INFINITY; normals.len()];
    let visit = |p: [f64; 2], best: &mut Vec<f64>| {
        for (b, h) in best.iter_mut().zip(normals) {
            *b = b.max(h[0] * p[0] + h[1] * p[1]);
        }
    };
    for p in known {
        visit(*p, &mut best);
    }
    let (mut me, mut b) = start;
    let (ix, iy) = (sg.layout().x_index(), sg.layout().y_index());
    let at = |me: &DVector<f64>, b: &DVector<f64>| [me[ix] + b[ix], me[iy] + b[iy]];
    // No mean and no forcing: the mean stays 0 for ever.
    if dynamics.mu_delta.iter().all(|v| *v == 0.0)
        && dynamics.bias.b_ss.iter().all(|v| *v == 0.0)
        && me.iter().chain(b.iter()).all(|v| *v == 0.0)
    {
        visit([0.0, 0.0], &mut best);
        return best;
    }
    let n = me.len();
    let mut scratch = [DVector::zeros(n), DVector::zeros(n), DVector::zeros(n)];
    for _ in 0..TAIL_STEPS {
        visit(at(&me, &b), &mut best);
        dynamics.advance(&mut me, &mut b, &mut scratch);
        let [b_prev, _, me_prev] = &scratch;
        let change = me
            .iter()
            .zip(me_prev.iter())
            .chain(b.iter().zip(b_prev.iter()))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let size = me.amax().max(b.amax());
        if change <= 1e-13 * (1.0 + size) {
            visit(at(&me, &b), &mut best);
            break;
        }
    }
    best
}

/// Which of one horizon step's unit rows `hᵀ p ≤ c` are redundant: those
/// whose line meets the set of the others nowhere (the `O(s²)` line
/// segments of the geometry's half-plane intersection; of rows that are
/// one up to rounding, all but one). None if no row's line meets the set
/// (an empty set: the problem is infeasible anyway, and every row stays)
/// or a segment is unbounded.
fn redundant_rows(rows: &[([f64; 2], f64)]) -> Vec<bool> {
    use crate::geometry::clip::{halfplane_segments, HpOutcome};
    let normals: Vec<[f64; 2]> = rows.iter().map(|r| r.0).collect();
    let offsets: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let mut segments = Vec::with_capacity(rows.len());
    let outcome = halfplane_segments(&normals, &offsets, 0.0, &mut segments);
    if outcome == HpOutcome::Unbounded || segments.is_empty() {
        return vec![false; rows.len()];
    }
    let mut redundant = vec![true; rows.len()];
    for seg in &segments {
        redundant[seg.row] = false;
    }
    redundant
}

#[cfg(test)]
mod tests {
    use super::redundant_rows;

    /// The square `|x|, |y| ≤ 1` with `x + y ≤ 10` (redundant), `x ≤ 1`
    /// again (one of the two kept) and `x + y ≤ 1.5` (cuts a corner: kept);
    /// an empty set keeps every row.
    #[test]
    fn redundant_rows_are_those_whose_line_misses_the_set() {
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let rows = [
            ([1.0, 0.0], 1.0),
            ([0.0, 1.0], 1.0),
            ([-1.0, 0.0], 1.0),
            ([0.0, -1.0], 1.0),
            ([r, r], 10.0 * r),
            ([1.0, 0.0], 1.0),
            ([r, r], 1.5 * r),
        ];
        let red = redundant_rows(&rows);
        assert_eq!(red, [false, false, false, false, true, true, false]);
        // x ≤ −1 and x ≥ 1: empty.
        let empty = [
            ([1.0, 0.0], -1.0),
            ([-1.0, 0.0], -1.0),
            ([0.0, 1.0], 1.0),
            ([0.0, -1.0], 1.0),
        ];
        assert_eq!(redundant_rows(&empty), [false; 4]);
    }
}
