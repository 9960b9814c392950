//! Tolerances, in one place, each with the reason for its value.
//!
//! Every numerical judgement the crate makes at run time (is this matrix
//! symmetric, is this Riccati solution converged, is this polygon convex)
//! uses a constant from this module, so that a reader can audit them
//! together. Test-only tolerances live beside the tests that use them and
//! say why there.

/// Relative asymmetry `‖S − Sᵀ‖_max / max(1, ‖S‖_max)` accepted for a
/// matrix that must be symmetric (a covariance or a weight).
///
/// Covariances assembled by products such as `A Σ Aᵀ` are symmetric only up
/// to rounding, a few units of `f64::EPSILON` times the entries' size; a
/// user's hand-written matrix is either exactly symmetric or wrong by far
/// more than this.
pub const SYMMETRY_REL: f64 = 1e-10;

/// Relative residual `‖R(P)‖_F / max(1, ‖P‖_F)` below which a solution of a
/// discrete algebraic Riccati equation is accepted.
///
/// The doubling iteration converges quadratically and stops at rounding
/// level, about `1e-14` relative for the well-conditioned problems of the
/// paper; `1e-10` leaves four orders of margin for harder user data while
/// still rejecting a non-converged iterate.
pub const DARE_RESIDUAL_REL: f64 = 1e-10;

/// Safety factor `c` in the positive-definiteness certificate
/// `λ_min(S) > c · dim · ε · ‖S‖₂`.
///
/// A backward-stable Cholesky factorisation or symmetric eigensolver returns
/// the exact answer for a matrix within `p(dim) · ε · ‖S‖₂` of `S` (Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., Thm. 10.3 and
/// §10.1.1, with `p` linear for the eigenvalue bound); a smallest eigenvalue
/// above that perturbation radius therefore cannot be an artefact of
/// rounding. The factor 16 covers the constants in those bounds.
pub const PD_MARGIN_FACTOR: f64 = 16.0;

/// Relative tolerance for a rank decision (controllability, observability):
/// a singular value `σ_i ≤ RANK_REL · σ_max` counts as zero.
///
/// `1e-10` is far above rounding in the Krylov matrices of the small models
/// this crate targets (`n ≤ 20`) and far below any physically meaningful
/// loss of controllability.
pub const RANK_REL: f64 = 1e-10;

/// Largest spectral radius of `A_L = A − L C` accepted as stable.
///
/// A radius within `1e-9` of one is numerically indistinguishable from a
/// marginally stable observer, whose error covariance does not converge.
pub const STABILITY_MARGIN: f64 = 1.0 - 1e-9;

// ---------------------------------------------------------------------------
// QP: the dual active-set back end (`crate::qp::active_set`).
// ---------------------------------------------------------------------------

/// Relative violation above which the active-set solver counts a
/// constraint `g_iᵀ x ≤ h_i` as violated: `g_iᵀ x − h_i > tol · s_i` with
/// the scale `s_i = 1 + |h_i| + ‖g_i‖₁ ‖x‖_∞`.
///
/// `s_i` bounds the magnitudes summed in `g_iᵀ x − h_i`, whose rounding
/// error is at most about `n · ε · s_i ≈ 7e-15 · s_i` for `n = 30`; `1e-12`
/// is two orders above that, so rounding never makes a satisfied
/// constraint look violated, and three below the `1e-9` a KKT check of
/// the answer demands.
pub const ACTIVE_SET_FEASIBILITY_REL: f64 = 1e-12;

/// Relative size `‖d₂‖ ≤ tol · ‖d‖` below which a constraint normal counts
/// as linearly dependent on the active normals in the Goldfarb–Idnani
/// method (`d = Jᵀ n⁺`, `d₂` its part outside the active span).
///
/// For an exactly dependent normal (a duplicated row, a vertex with more
/// than `n` tight constraints) rounding leaves `‖d₂‖ / ‖d‖` at a few
/// `ε · κ(L)`, about `1e-13` for a Hessian of condition `1e6`. Rows that
/// differ by `1e-9` are independent and stay so (ratio about `1e-9`), at
/// the price of an `R` with condition about `1e9`.
pub const ACTIVE_SET_DEPENDENCE_REL: f64 = 1e-11;

/// Relative stationarity residual `‖P x + q + Gᵀ z‖_∞ / (1 + ‖q‖_∞ +
/// ‖P x‖_∞ + ‖Gᵀ z‖_∞)` above which the active-set solver refuses to call
/// its answer solved and reports a numerical error.
///
/// The factor updates are backward stable, so a healthy solve ends near
/// `1e-15`; `1e-10` flags a real loss of accuracy while staying below the
/// `1e-9` of the crate's KKT check.
pub const ACTIVE_SET_STATIONARITY_REL: f64 = 1e-10;
