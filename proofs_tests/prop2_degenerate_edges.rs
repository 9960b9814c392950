//! The degenerate edges of Proposition 2, where the positive-definiteness
//! certificate must refuse rather than pass by rounding: a nearly singular
//! `Σ_γ`, an exactly singular one, and a horizon long enough to turn a thin
//! pass into a refusal. The certificate and its margin are those of
//! `verify_propositions` (`λ_min(S) > 16 · dim · ε · ‖S‖₂`).

use crate::common::section4::{controller_with_sigma_gamma, paper_setup};
use crate::common::xi::disturbance_model;
use crate::common::{lmax, lmin};
use ccmpc::controller::ControllerError;
use ccmpc::linalg::{cholesky_certificate, InputError};
use ccmpc::prec::PD_MARGIN_FACTOR;
use ccmpc::prop2_positive_definite::{certify_sigma_Xi, Prop2Error};
use ccmpc::setup::SetupError;
use nalgebra::{DMatrix, DVector};

const EPS: f64 = f64::EPSILON;

/// A nearly singular `Σ_γ = diag(0.0011, 1e-15)`: `Σ_γ` itself passes its
/// certificate (margin `16 · 2 · ε · 0.0011 ≈ 7.8e-18`), but `Σ_Ξ` has
/// `λ_min ≤ 1e-15` (its `Σ_Γ` block is a principal submatrix, Cauchy
/// interlacing) against a margin `16 · 60 · ε · ‖Σ_Ξ‖₂ ≈ 2e-13 ‖Σ_Ξ‖₂`.
/// Positive in exact arithmetic (the quantitative bound is `1e-15/κ² > 0`),
/// but within rounding of singular. The controller certifies `Σ_Ξ` at
/// `Σ_ε(k−1) = 0` when it is built (a lower bound for every later step, by
/// Weyl's monotonicity), so it refuses to be built, with Proposition 2's
/// typed error, rather than return plans computed from a meaningless
/// `Σ_Ξ⁻¹`.
#[test]
fn a_nearly_singular_sigma_gamma_makes_the_controller_fail_loudly() {
    let s = paper_setup();
    let Sigma_gamma = DMatrix::from_diagonal(&DVector::from_vec(vec![0.0011, 1e-15]));
    assert!(cholesky_certificate("Sigma_gamma", &Sigma_gamma).is_ok());
    let err = controller_with_sigma_gamma(&s, &Sigma_gamma).unwrap_err();
    let msg = err.to_string();
    eprintln!("{msg}");
    assert!(
        msg.starts_with("the controller: Proposition 2 fails: Sigma_Xi is not positive definite"),
        "{msg}"
    );
    match err {
        SetupError::Controller(ControllerError::Prop2(Prop2Error::NotPositiveDefinite(
            InputError::NotPositiveDefinite {
                min_eigenvalue,
                margin,
                ..
            },
        ))) => {
            assert!(
                min_eigenvalue <= margin && margin > 1e-15,
                "{min_eigenvalue} {margin}"
            );
        }
        other => panic!("unexpected error {other:?}"),
    }
}

/// An exactly singular `Σ_γ = diag(0.0011, 0)`: the controller refuses it
/// at construction, and `Σ_Ξ` built from it by hand (bypassing that check)
/// is refused by the certificate although its plain Cholesky factorisation
/// may go through on rounding.
#[test]
fn an_exactly_singular_sigma_gamma_is_refused_twice() {
    let s = paper_setup();
    let Sigma_gamma = DMatrix::from_diagonal(&DVector::from_vec(vec![0.0011, 0.0]));
    let err = controller_with_sigma_gamma(&s, &Sigma_gamma).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("plant: Sigma_gamma is not positive definite"),
        "{err}"
    );
    let dm = disturbance_model(
        s.plant.observer().A_L(),
        s.plant.observer().L(),
        s.plant.Sigma_delta(),
        &Sigma_gamma,
        10,
    );
    let sigma = dm.sigma_Xi(s.plant.Sigma_delta()).unwrap();
    let err = certify_sigma_Xi(&sigma).unwrap_err();
    assert!(
        err.to_string().starts_with("Proposition 2 fails: Sigma_Xi"),
        "{err}"
    );
}

/// The margin grows with the dimension `(n + p) N_p`, so a `Σ_Ξ` whose
/// smallest eigenvalue is a few margins at `N_p = 10` is refused at
/// `N_p = 100`: the `N_p = 10` matrix is a principal submatrix of the
/// `N_p = 100` one (same `Ξ` entries, first ten blocks of `E` and `Γ`), so
/// by interlacing `λ_min` can only fall and `‖Σ_Ξ‖₂` only rise, while the
/// margin's dimension factor grows tenfold. `Σ_γ = diag(0.0011, s)` with
/// `s` chosen so that `λ_min(Σ_Ξ) ≈ 3` margins at `N_p = 10`.
#[test]
fn a_long_horizon_turns_a_thin_pass_into_a_loud_refusal() {
    let s = paper_setup();
    let (A_L, L) = (s.plant.observer().A_L(), s.plant.observer().L());
    let prev = s.plant.Sigma_delta().clone();
    let sigma_for = |small: f64, N_p: usize| {
        let Sigma_gamma = DMatrix::from_diagonal(&DVector::from_vec(vec![0.0011, small]));
        disturbance_model(A_L, L, s.plant.Sigma_delta(), &Sigma_gamma, N_p)
            .sigma_Xi(&prev)
            .unwrap()
    };
    // λ_min(Σ_Ξ) is linear in s for s far below the other eigenvalues:
    // measure the slope at s₀ = 1e-9, then aim at 3 margins.
    let s0 = 1e-9;
    let slope = lmin(&sigma_for(s0, 10)) / s0;
    let margin10 = PD_MARGIN_FACTOR * 60.0 * EPS * lmax(&sigma_for(s0, 10));
    let small = 3.0 * margin10 / slope;
    let short = certify_sigma_Xi(&sigma_for(small, 10)).unwrap();
    assert!(short.min_eigenvalue > 2.0 * short.margin && short.min_eigenvalue < 4.0 * short.margin);
    let long = certify_sigma_Xi(&sigma_for(small, 100)).unwrap_err();
    eprintln!(
        "s = {small:.3e}: N_p = 10 passes (λ_min = {:.3e}, margin {:.3e}); N_p = 100: {long}",
        short.min_eigenvalue, short.margin
    );
    assert!(long
        .to_string()
        .starts_with("Proposition 2 fails: Sigma_Xi is not positive definite"));
}
