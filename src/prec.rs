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
// Quadrotor simulation (src/sim)
// ---------------------------------------------------------------------------

/// Smallest `cos φ cos θ` for which the §4.3 thrust law
/// `F = m(g + K₃ v_z + K₄(z_ref − z)) / (cos φ cos θ)` is evaluated.
///
/// Below `0.05` (a tilt beyond about 87°) the law asks for more than twenty
/// times the hover thrust, which no quadrotor delivers, and the model is
/// close to the Euler-angle singularity `cos θ = 0`; at zero or below the
/// vehicle is on its side or inverted and the division flips the thrust's
/// sign. The §4 references are saturated at ±30°, where the product is at
/// least `cos² 30° = 0.75`, so the guard only trips for a user's wider limits
/// or a diverging simulation.
pub const THRUST_TILT_COS_MIN: f64 = 0.05;

// ---------------------------------------------------------------------------
// Model, observer, Riccati and Stein equations (eq01–eq05, Proposition 1).
// ---------------------------------------------------------------------------

/// Relative residual `‖X − A X Aᵀ − Q‖_F / max(1, ‖X‖_F)` below which a
/// solution of the Stein equation is accepted.
///
/// Smith's doubling sums `Σ_j A^j Q A^{jᵀ}` in `log₂` steps; each step is a
/// couple of products whose rounding is a few `ε ‖X‖`, so the residual of a
/// converged iterate is about `1e-15` relative. `1e-10` rejects a truncated
/// series (a spectral radius so close to one that the iteration cap is hit)
/// while leaving margin for ill-conditioned user data.
pub const STEIN_RESIDUAL_REL: f64 = 1e-10;

/// Relative change `‖X_{k+1} − X_k‖_F / ‖X_{k+1}‖_F` at which the doubling
/// iterations (Riccati and Stein) stop.
///
/// Both converge quadratically, so once the change is at rounding level
/// (a few `ε`) one more step adds nothing; `1e-15` is about `4.5 ε`. The
/// accepted answer is judged by its residual, not by this.
pub const DOUBLING_STEP_REL: f64 = 1e-15;

/// Maximum number of doubling steps (Riccati and Stein).
///
/// After `k` steps the doubling iterations have summed `2^k` terms of a series
/// whose ratio is `ρ²` (`ρ` the spectral radius of the closed loop); `2^64`
/// terms exhaust any `ρ ≤` [`STABILITY_MARGIN`], so hitting the cap means
/// the problem has no stabilising solution.
pub const DOUBLING_MAX_ITER: usize = 64;
