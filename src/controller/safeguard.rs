//! Extension beyond the paper: the step of a controller with
//! `safeguard = "recursive"` ([`crate::ext_safeguard`], `docs/safety.md`).

use nalgebra::{DMatrix, DVector};

use super::{check_objective, check_vector, Ccmpc, ControllerError, Plan, StepOutcome, StepReport};
use crate::eq10_problem::ObjectivePoint;
use crate::ext_safeguard::{
    step_rows, BiasModel, MeanDynamics, NominalState, SafeRow, SafeguardCase, SafeguardModel,
    SafeguardReport,
};
use crate::ext_soft_constraints::{SoftWeights, SoftenedQp};
use crate::geometry::ConvexPolygon;
use crate::linalg::{check_finite, check_finite_vec, check_shape, InputError};
use crate::prop1_error_covariance::ErrorMoments;
use crate::qp::{ClarabelBackend, DenseQp, QpBackend, QpStatus};

/// The most steps after the horizon over which the terminal rows' mean is
/// bounded; the scan stops once an increment is below `1e-13` of the mean.
pub const TAIL_STEPS: usize = 2000;

/// How far below the LP's largest `λ` the relaxed problem is solved (for an
/// interior).
pub const RELAX_GAP: f64 = 1e-6;

/// The halvings of [`Ccmpc::step_recursive`]'s bisection on `λ` (active-set
/// back end; clarabel's fallback), of `[λ_prev, 1]` if the previous `λ_prev`
/// is still feasible (usually: Theorem 1 of `docs/safety.md`), else of
/// `[0, 1]`: `λ` to `2⁻¹⁰ ≈ 10⁻³` of the bracket.
pub const BISECTION_STEPS: usize = 10;

/// What [`Ccmpc::step_recursive`] takes.
#[derive(Debug, Clone, Copy)]
pub struct RecursiveInput<'a> {
    /// The estimate `x̂(k)` (`n`).
    pub x_hat: &'a DVector<f64>,
    /// The nominal state `z(k)` and the deviation's mean `μ_e(k)`.
    pub nominal: &'a NominalState,
    /// The region `W`.
    pub region: &'a ConvexPolygon,
    /// The agent's reference `w_i(k + l | k − 1)`, `l = 1 … N_p` (the last
    /// [`SafeguardReport::reference_next`]; at first, the estimated position).
    pub reference: &'a [[f64; 2]],
    /// Per horizon step, the neighbour references bounding the cell
    /// ([`crate::ext_safeguard::reference_neighbours`]).
    pub neighbours: &'a [Vec<[f64; 2]>],
    /// The fleet's size (the row count of `bonferroni`'s split).
    pub n_agents: usize,
    /// The objective point `(x⁰, u⁰)`.
    pub objective: &'a ObjectivePoint,
    /// The known mean `μ_d` (`n`), constant over the horizon.
    pub mu_d: &'a DVector<f64>,
    /// The motion of the estimator's error mean `b` (at `k`:
    /// `nominal.bias`).
    pub bias: &'a BiasModel,
    /// `Σ_ε(k−1)`, for the Proposition 2 certificate (`μ_ε(k−1)` unused).
    pub moments_prev: &'a ErrorMoments,
}

/// A reduced solve: the optimum in `w` and its largest slack, or the failed
/// status and last iterate.
type Solve = Result<(DVector<f64>, f64), (QpStatus, DVector<f64>)>;

/// The reduced rows `G w ≤ base − λ backoff`, the first `cell` cell rows.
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
    /// The safeguard's constant data, under `safeguard = "recursive"`.
    #[must_use]
    pub fn safeguard_model(&self) -> Option<&SafeguardModel> {
        self.data.safeguard.as_ref()
    }

    /// Performs one step under `safeguard = "recursive"`
    /// (`docs/safety.md#the-formulation`) (extension beyond the paper).
    ///
    /// Minimises (11) over `V` on `z + ē` and `v + K ē` (`ē` the deviation's
    /// mean given `x̂(k) − z(k)`), subject to the mean true position in the
    /// cell of the references (`W`'s facets tightened by `κ √(hᵀ P̄ h)`, the
    /// bisectors by `κ σ̄ + r`; the last step's facets for all later times),
    /// `|v + K μ_e| ≤ u_max − κ_u σ_u` (`κ_u = Φ⁻¹(P)`) and the terminal
    /// rest; if infeasible, relaxed or softened ([`SafeguardCase`];
    /// [`crate::CcmpcSettings::soften`]'s weights or the defaults).
    ///
    /// The plan holds `V` and, in `u`, the applied `v*(k) + K (x̂(k) − z(k))`
    /// clipped to (10c). [`Ccmpc::last_qp`] is the full-back-off problem in
    /// `w` (`V = S z + N w`); an interior-point back end drops redundant cell
    /// rows (same feasible set up to normals within `1e-14` of parallel and
    /// repeated rows within `1e-12 |θ|`).
    ///
    /// # Errors
    /// [`ControllerError::SafeguardOff`] without the safeguard;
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
        check_recursive_input(d.plant.model(), d.settings.N_p, input)?;
        // Proposition 2's certificate, as the paper's step reports it.
        let cov = self.covariance_blocks(input.moments_prev.Sigma_eps())?;
        let lmin = cov.min_eigenvalue;
        self.cache = Some(cov);

        // The bias b(t) of the estimate, and the estimate's mean drift
        // over a step: x̂ = x − b, so E[x̂⁺] = A x̂ + B u + c(t) with
        // c(t) = μ_δ + A b(t) − b(t+1).
        let mu_delta = self.mu_delta(input.mu_d)?;
        let dynamics = MeanDynamics {
            A_K: &sg.A_K,
            A: d.plant.model().A(),
            mu_delta: &mu_delta,
            bias: input.bias,
        };
        let means = DeviationMeans::new(sg, &dynamics, input, d.settings.N_p);
        let cost = reduced_cost(d, sg, input, &means)?;
        let rows_bound = input.region.normals().len() + input.n_agents.saturating_sub(1);
        let kappa = self.safeguard_kappa(rows_bound)?;
        let interior_point = self.backend.is_interior_point();
        let rows = SafeRows::new(d, sg, input, &means, (kappa, &cost.V_p), interior_point)?;
        let weights = d.settings.soften.unwrap_or_default();
        let (case, lambda, solved, iterations) =
            self.solve_safeguarded(&rows, (&sg.P_reduced, &cost.q_w), weights, interior_point)?;
        self.safe_lambda = solved.is_ok().then_some(lambda);
        let reduced = &rows.reduced;
        let h = &reduced.base - &reduced.backoff * lambda;
        let cell_rhs = h.rows(0, reduced.cell).into_owned();
        let tightening = DVector::from_iterator(
            reduced.cell,
            rows.fixed_part
                .iter()
                .zip(reduced.backoff.iter())
                .map(|(f, k)| -(f + lambda * k)),
        );
        let report = |outcome, safeguard| StepReport {
            outcome,
            tightening,
            cell_rhs,
            iterations,
            sigma_Xi_min_eigenvalue_bound: lmin,
            risk_allocation: None,
            safeguard,
        };
        let (w, slack) = match solved {
            Ok(plan) => plan,
            // The last iterate as nominal inputs, V = S z + N w.
            Err((status, last)) => {
                let last_iterate = &cost.V_p + &sg.N * &last;
                let failed = StepOutcome::SolverFailed {
                    status,
                    last_iterate,
                };
                return Ok(report(failed, None));
            }
        };
        let kappa_k = lambda * kappa;
        let confidence = match case {
            SafeguardCase::Full => d.settings.P,
            SafeguardCase::Relaxed => {
                d.rule
                    .confidence(d.settings.N_p, d.level.dof, kappa_k, rows_bound)
            }
            SafeguardCase::Softened => 0.0,
        };
        let planned = planned_step(d, sg, input, (&means, &cost, &rows), &w);
        let safeguard = SafeguardReport {
            case,
            kappa_full: kappa,
            kappa: kappa_k,
            confidence,
            next: planned.next,
            reference_next: planned.reference_next,
            first_cell: rows.first_cell,
            input_clipped: planned.input_clipped,
            coincident_references: rows.coincident,
        };
        let plan = planned.plan;
        let outcome = match case {
            SafeguardCase::Full => StepOutcome::Optimal(plan),
            SafeguardCase::Relaxed => StepOutcome::Relaxed { plan, confidence },
            SafeguardCase::Softened => StepOutcome::Softened {
                plan,
                max_slack: slack,
            },
        };
        Ok(report(outcome, Some(safeguard)))
    }

    /// Solves at the full back-off, else the largest feasible `λ`, else
    /// softened: the case, `λ`, the [`Solve`] and the iterations.
    fn solve_safeguarded(
        &mut self,
        rows: &SafeRows,
        (P_w, q_w): (&DMatrix<f64>, &DVector<f64>),
        weights: SoftWeights,
        interior_point: bool,
    ) -> Result<(SafeguardCase, f64, Solve, u32), ControllerError> {
        let reduced = &rows.reduced;
        self.qp = reduced.qp(P_w, q_w, 1.0);
        if interior_point {
            let keep = rows.kept_rows(self.qp.h.len());
            self.qp.G = self.qp.G.select_rows(&keep);
            self.qp.h = self.qp.h.select_rows(&keep);
        }
        let full = self.backend.solve_validated(&self.qp)?;
        let mut iterations = full.iterations;
        let status = full.status;
        if status == QpStatus::Solved {
            return Ok((SafeguardCase::Full, 1.0, Ok((full.x, 0.0)), iterations));
        }
        if !status.is_infeasible() {
            return Ok((SafeguardCase::Full, 1.0, Err((status, full.x)), iterations));
        }
        // The largest λ: by clarabel's LP on an interior-point back end (one
        // LP, then the QP), by bisection on the QP's own verdict on the
        // others (warm-started solves of a few µs each, where one
        // interior-point LP costs a millisecond).
        let (lam, its) = if interior_point {
            largest_lambda(reduced)?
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
                let sol = self.backend.solve_validated(&reduced.qp(P_w, q_w, l))?;
                iterations += sol.iterations;
                if sol.status == QpStatus::Solved {
                    solved = Some((l, sol.x));
                    break;
                }
            }
        }
        if solved.is_none() {
            // No LP, or the LP gave no usable λ (a reduced-accuracy stop, or
            // a λ the back end finds infeasible): bisection on the QP's own
            // verdict, from the previous step's λ or λ = 0.
            let (s, its) = self.bisect_lambda(reduced, P_w, q_w)?;
            iterations += its;
            solved = s;
        }
        Ok(match solved {
            Some((l, x)) => (SafeguardCase::Relaxed, l, Ok((x, 0.0)), iterations),
            None => {
                let (sol, its) = self.soften_reduced(reduced, P_w, q_w, weights)?;
                (SafeguardCase::Softened, 0.0, sol, iterations + its)
            }
        })
    }

    /// Bisects for the largest `λ` the back end solves, with its optimum;
    /// `None` if it fails at `λ = 0`.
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

    /// `κ` of the tightening for at most `rows` first-step cell rows, cached.
    fn safeguard_kappa(&mut self, rows: usize) -> Result<f64, ControllerError> {
        let d = &*self.data;
        super::cached_kappa(&mut self.safe_kappa, d.rule, &d.level, rows)
            .map_err(|e| ControllerError::SafeguardStep(e.to_string()))
    }

    /// Solves the reduced problem at `λ = 0` with its cell rows softened.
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

/// Refuses malformed or non-finite input, and references or neighbour lists
/// not one per horizon step.
fn check_recursive_input(
    model: &crate::eq02_discretisation::DiscreteModel,
    N_p: usize,
    input: &RecursiveInput<'_>,
) -> Result<(), InputError> {
    let (n, m) = (model.n(), model.m());
    check_vector("x_hat", input.x_hat, n)?;
    check_vector("z", &input.nominal.z, n)?;
    check_vector("mu_e", &input.nominal.mu_e, n)?;
    check_objective(input.objective, n, m)?;
    check_vector("bias", &input.nominal.bias, n)?;
    check_vector("b_ss", &input.bias.b_ss, n)?;
    check_shape("Phi_b", &input.bias.Phi, n, n)?;
    check_finite("Phi_b", &input.bias.Phi)?;
    check_count("reference", input.reference.len(), N_p, 2)?;
    check_count("neighbours", input.neighbours.len(), N_p, 1)?;
    check_points("reference", std::iter::once(input.reference))?;
    check_points("neighbours", input.neighbours.iter().map(Vec::as_slice))
}

/// The deviation's means over the horizon: unconditional (back-off) and
/// given `e(k) = x̂(k) − z(k)` (cost).
struct DeviationMeans {
    /// The estimate's bias `b(k + l)`, `l = 0 … N_p + 2`.
    b_path: Vec<DVector<f64>>,
    /// The mean true position's deviation `pos(μ_e + b)` at `k + l`,
    /// `l = 0 … N_p + 1`.
    mean_pos: Vec<[f64; 2]>,
    /// `K μ_e(k + l)`, stacked over `l = 0 … N_p − 1`.
    K_mu: DVector<f64>,
    /// `K ē(k + l)`, stacked likewise.
    K_ebar: DVector<f64>,
    /// `ē(k + l)`, `l = 1 … N_p`, stacked.
    E_bar: DVector<f64>,
    /// `μ_e(k + 1)`.
    mu_e_next: DVector<f64>,
    /// Per facet of `W`, [`terminal_tail`].
    tail: Vec<f64>,
}

impl DeviationMeans {
    /// Computes the step's means.
    fn new(
        sg: &SafeguardModel,
        dynamics: &MeanDynamics<'_>,
        input: &RecursiveInput<'_>,
        N_p: usize,
    ) -> Self {
        let (n, m) = (sg.A_K.nrows(), sg.K.nrows());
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
        let normals = input.region.normals();
        let tail = terminal_tail(sg, dynamics, &mean_pos[N_p..], tail_start, normals);
        Self {
            b_path,
            mean_pos,
            K_mu,
            K_ebar,
            E_bar,
            mu_e_next,
            tail,
        }
    }
}

/// The cost (11) on `z + ē` and `v + K ē`, in `w` (`V = S z + N w`).
struct ReducedCost {
    /// The linear term `q` of (11) in `V`.
    q: DVector<f64>,
    /// `S z`, the nominal inputs at `w = 0`.
    V_p: DVector<f64>,
    /// `Nᵀ q`, the linear term in `w`.
    q_w: DVector<f64>,
}

/// The [`ReducedCost`] of a step.
fn reduced_cost(
    d: &super::Constant,
    sg: &SafeguardModel,
    input: &RecursiveInput<'_>,
    means: &DeviationMeans,
) -> Result<ReducedCost, ControllerError> {
    let (n, m, N_p) = (sg.A_K.nrows(), sg.K.nrows(), d.settings.N_p);
    let z = &input.nominal.z;
    let mut deviation = means.E_bar.clone();
    deviation.gemv(1.0, &d.prediction.F, z, 1.0);
    for (i, v) in deviation.iter_mut().enumerate() {
        *v -= input.objective.x0[i % n];
    }
    let U0 = input
        .objective
        .U0(N_p)
        .unwrap_or_else(|| DVector::zeros(m * N_p))
        - &means.K_ebar;
    let mut q = d.cost.linear_term(&deviation, Some(&U0))?;
    let V_p = &sg.S * z;
    q.gemv(1.0, &d.cost.P, &V_p, 1.0);
    let q_w = sg.N.tr_mul(&q);
    Ok(ReducedCost { q, V_p, q_w })
}

/// The rows in `w`: per horizon step the cell's, then two per input entry.
struct SafeRows {
    /// `G w ≤ base − λ backoff`.
    reduced: Reduced,
    /// The cell rows of each horizon step.
    steps: Vec<Vec<SafeRow>>,
    /// Per cell row, the unscaled back-off plus the row's mean.
    fixed_part: Vec<f64>,
    /// Per cell row (interior-point only), normal and full-back-off
    /// right-hand side in the nominal position.
    planar: Vec<([f64; 2], f64)>,
    /// The first step's cell, normals and right-hand sides.
    first_cell: (Vec<[f64; 2]>, Vec<f64>),
    /// Neighbour references that coincided with the agent's own.
    coincident: usize,
    /// The nominal positions at `w = 0`, `F_pos z`.
    free_pos: DVector<f64>,
}

impl SafeRows {
    /// The rows of a step at back-off `κ` with `V_p = S z`.
    fn new(
        d: &super::Constant,
        sg: &SafeguardModel,
        input: &RecursiveInput<'_>,
        means: &DeviationMeans,
        (kappa, V_p): (f64, &DVector<f64>),
        interior_point: bool,
    ) -> Result<Self, ControllerError> {
        let (m, N_p) = (sg.K.nrows(), d.settings.N_p);
        let (normals, offsets) = (input.region.normals(), input.region.offsets());
        let r_free = sg.n_reduced();
        let free_pos = &sg.F_pos * &input.nominal.z;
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
                    means.tail[j]
                } else {
                    h[0] * means.mean_pos[l + 1][0] + h[1] * means.mean_pos[l + 1][1]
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
        let mut reduced = Reduced {
            G,
            base,
            backoff,
            cell: n_cell,
        };
        input_rows(
            &mut reduced,
            sg,
            &d.settings.u_max,
            (&means.K_mu, V_p),
            d.kappa_u,
        );
        check_finite_vec("the safeguard's right-hand sides", &reduced.base)?;
        Ok(Self {
            reduced,
            steps,
            fixed_part,
            planar,
            first_cell,
            coincident,
            free_pos,
        })
    }

    /// The rows an interior-point back end keeps: the non-redundant cell
    /// rows, then every input row.
    fn kept_rows(&self, rows: usize) -> Vec<usize> {
        let mut keep = Vec::with_capacity(rows);
        let mut start = 0;
        for step in &self.steps {
            let end = start + step.len();
            for (k, redundant) in redundant_rows(&self.planar[start..end])
                .into_iter()
                .enumerate()
            {
                if !redundant {
                    keep.push(start + k);
                }
            }
            start = end;
        }
        keep.extend(self.reduced.cell..rows);
        keep
    }
}

/// Writes the input rows `|v + K μ_e| ≤ u_max − κ_u σ_u` of (10c) in `w`.
fn input_rows(
    reduced: &mut Reduced,
    sg: &SafeguardModel,
    u_max: &DVector<f64>,
    (K_mu, V_p): (&DVector<f64>, &DVector<f64>),
    kappa_u: f64,
) {
    let (m, n_cell, r_free) = (sg.K.nrows(), reduced.cell, sg.n_reduced());
    let N_p = K_mu.len() / m;
    for l in 0..N_p {
        for j in 0..m {
            let idx = l * m + j;
            let (hi, lo) = (n_cell + 2 * idx, n_cell + 2 * idx + 1);
            for c in 0..r_free {
                let v = sg.N[(idx, c)];
                reduced.G[(hi, c)] = v;
                reduced.G[(lo, c)] = -v;
            }
            reduced.base[hi] = u_max[j] - K_mu[idx] - V_p[idx];
            reduced.base[lo] = u_max[j] + K_mu[idx] + V_p[idx];
            reduced.backoff[hi] = kappa_u * sg.sigma_u[j];
            reduced.backoff[lo] = kappa_u * sg.sigma_u[j];
        }
    }
}

/// What a plan `w` gives: the plan, next nominal state and reference.
struct PlannedStep {
    plan: Plan,
    next: NominalState,
    reference_next: Vec<[f64; 2]>,
    input_clipped: bool,
}

/// The [`PlannedStep`] of the plan `w`.
fn planned_step(
    d: &super::Constant,
    sg: &SafeguardModel,
    input: &RecursiveInput<'_>,
    (means, cost, rows): (&DeviationMeans, &ReducedCost, &SafeRows),
    w: &DVector<f64>,
) -> PlannedStep {
    let model = d.plant.model();
    let (m, N_p) = (model.m(), d.settings.N_p);
    let z = &input.nominal.z;
    let V = &cost.V_p + &sg.N * w;
    let v0 = V.rows(0, m).into_owned();
    let e_k = input.x_hat - z;
    let u_raw = &v0 + &sg.K * &e_k;
    let u = u_raw.zip_map(&d.settings.u_max, |v, b| v.clamp(-b, b));
    let input_clipped = u != u_raw;
    let z_next = model.A() * z + model.B() * &v0;
    let plan_pos = &rows.free_pos + &sg.G_pos * w;
    // w(k + 1 + l | k) for l = 1 … N_p: the plan's positions at
    // k + 2 … k + N_p, then its last one held at k + N_p + 1, each with
    // the mean of its time.
    let mean_pos = &means.mean_pos;
    let reference_next: Vec<[f64; 2]> = (1..=N_p)
        .map(|l| {
            let p = l.min(N_p - 1);
            [
                plan_pos[2 * p] + mean_pos[l + 1][0],
                plan_pos[2 * p + 1] + mean_pos[l + 1][1],
            ]
        })
        .collect();
    PlannedStep {
        plan: Plan {
            cost: d.cost.value(&cost.q, &V),
            U: V,
            u,
        },
        next: NominalState {
            z: z_next,
            mu_e: means.mu_e_next.clone(),
            bias: means.b_path[1].clone(),
        },
        reference_next,
        input_clipped,
    }
}

/// Refuses `found ≠ expected` entries of `name`, as a shape error.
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

/// Solves the LP in `(w, λ)` for the largest feasible `λ ∈ [0, 1]` of
/// `G w ≤ base − λ backoff`, with its iterations.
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

/// For each facet `h_j` of `W`, the largest mean `h_jᵀ d(t)` over
/// `t ≥ k + N_p` with `μ_d` held, so that the plan held at rest keeps its
/// facets for ever.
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

/// Flags the unit rows `hᵀ p ≤ c` whose line misses the set of the others
/// (of duplicates, all but one); none if the set is empty or unbounded.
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

    // The square `|x|, |y| ≤ 1` with `x + y ≤ 10` (redundant), `x ≤ 1` again
    // (one kept) and `x + y ≤ 1.5` (kept); an empty set keeps every row.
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
