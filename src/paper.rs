//! The numbers of §4 of the paper, as constants.
//!
//! Every §4 default derives from them, each link tested in `setup::tests`:
//! [`crate::CcmpcSettings::default`], [`crate::experiment::Scenario`],
//! [`crate::eq03_observer::LqeWeights::paper_prediction`],
//! [`crate::eq03_observer::LqeWeights::paper_fast_observer`],
//! [`crate::sim::AgentParams`], [`crate::sim::QuadrotorParams`],
//! [`crate::sim::InnerLoopParams`], [`crate::setup::PositionSetup`].
//!
//! | symbol | value | constant | source |
//! |---|---|---|---|
//! | `Σ_d` | `diag(0.001, 0.025, 0.001, 0.025)` | [`SIGMA_D_DIAG`] | §4.1 |
//! | `Σ_γ` | `0.0011 I₂` | [`SIGMA_GAMMA`] | §4.1 |
//! | `g` | 9.81 m/s² | [`GRAVITY`] | §4.1, §4.3 |
//! | `T_s^out`, `T_s^in` | 0.2 s, 1 ms | [`T_OUT`], [`T_IN`] | §4.2 |
//! | LQE of `L` | `Q = 100 I₄`, `R = I₂` at `T_s^out` | [`PREDICTION_LQE_Q`], [`PREDICTION_LQE_R`] | §4.2 |
//! | LQE of the 1 ms observer | `Q = 10 I₄`, `R = I₂` at `T_s^in` | [`FAST_LQE_Q`], [`FAST_LQE_R`] | §4.2 |
//! | `N_p`, `P` | 10, 0.999 | [`N_P`], [`P`] | §4.2 |
//! | `Q`, `R` per step | `diag(10, 1, 10, 1)`, `100 I₂` | [`Q_STEP_DIAG`], [`R_STEP_DIAG`] | §4.2 |
//! | angle bound | ±30° = ±π/6 | [`U_MAX_DEG`], [`U_MAX_RAD`] | §4.2 |
//! | angle rate limit | 100°/s | [`RATE_LIMIT_DEG_S`] | §4.2 |
//! | `m`, `I_x = I_y`, `I_z` | 1.4 kg, 0.03, 0.04 kg·m² | [`MASS`], [`I_XY`], [`I_Z`] | §4.3 |
//! | `K₁ … K₄` | −200, 100, −3.6, 4 | [`K_1`], [`K_2`], [`K_3`], [`K_4`] | §4.3 |
//! | `W` | `[−10, 10]²` m | [`REGION_HALF_WIDTH`] | §4.4 |
//! | starts, altitude | `(±1, ±1)`, 5 m | [`STARTS`], [`ALTITUDE`] | §4.4 |
//! | gust | `μ_d = (0, 2, 0, 2)` for 12 s ≤ t < 20 s | [`GUST_MU_D`], [`GUST_START`], [`GUST_END`] | §4.4 |
//! | run length | 30 s (the span of Fig. 3) | [`DURATION`] | §4.4 |
//! | estimation-error claim | `‖ε₂‖ < 6·10⁻³` m | [`ESTIMATION_ERROR_CLAIM`] | §4.4, Fig. 3 |

/// Gravitational acceleration `g`, m·s⁻², of (18) and the quadrotor (§4.1,
/// §4.3).
pub const GRAVITY: f64 = 9.81;

/// Diagonal of `Σ_d` (§4.1).
pub const SIGMA_D_DIAG: [f64; 4] = [0.001, 0.025, 0.001, 0.025];
/// `Σ_γ = SIGMA_GAMMA · I₂` (§4.1).
pub const SIGMA_GAMMA: f64 = 0.0011;
/// `T_s^out`, s (§4.2).
pub const T_OUT: f64 = 0.2;
/// `T_s^in`, s (§4.2).
pub const T_IN: f64 = 1e-3;
/// LQE weight `Q = PREDICTION_LQE_Q · I₄` of the prediction observer (§4.2).
pub const PREDICTION_LQE_Q: f64 = 100.0;
/// LQE weight `R = PREDICTION_LQE_R · I₂` of the prediction observer (§4.2).
pub const PREDICTION_LQE_R: f64 = 1.0;
/// LQE weight `Q = FAST_LQE_Q · I₄` of the 1 ms observer (§4.2).
pub const FAST_LQE_Q: f64 = 10.0;
/// LQE weight `R = FAST_LQE_R · I₂` of the 1 ms observer (§4.2).
pub const FAST_LQE_R: f64 = 1.0;
/// Prediction horizon `N_p` (§4.2).
pub const N_P: usize = 10;
/// Chance level `P` of (13) (§4.2).
pub const P: f64 = 0.999;
/// Diagonal of the per-step state weight (§4.2).
pub const Q_STEP_DIAG: [f64; 4] = [10.0, 1.0, 10.0, 1.0];
/// Diagonal of the per-step input weight (§4.2).
pub const R_STEP_DIAG: [f64; 2] = [100.0, 100.0];
/// Bound on each angle command and reference, degrees (§4.2).
pub const U_MAX_DEG: f64 = 30.0;
/// The same bound in radians, `π/6` rounded once (`U_MAX_DEG.to_radians()`
/// is one ulp below it).
pub const U_MAX_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// Rate limit of the angle references, degrees per second (§4.2).
pub const RATE_LIMIT_DEG_S: f64 = 100.0;
/// Quadrotor mass, kg (§4.3).
pub const MASS: f64 = 1.4;
/// Moments of inertia `I_x = I_y`, kg·m² (§4.3).
pub const I_XY: f64 = 0.03;
/// Moment of inertia `I_z`, kg·m² (§4.3).
pub const I_Z: f64 = 0.04;
/// Rate-feedback gain `K₁` of the attitude loops (§4.3).
pub const K_1: f64 = -200.0;
/// Angle-feedback gain `K₂` of the attitude loops (§4.3).
pub const K_2: f64 = 100.0;
/// Vertical-speed gain `K₃` of the altitude loop (§4.3).
pub const K_3: f64 = -3.6;
/// Altitude gain `K₄` of the altitude loop (§4.3).
pub const K_4: f64 = 4.0;
/// `W = [−REGION_HALF_WIDTH, REGION_HALF_WIDTH]²`, m (§4.4).
pub const REGION_HALF_WIDTH: f64 = 10.0;
/// The agents' planar starts, m (§4.4).
pub const STARTS: [[f64; 2]; 4] = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
/// The hovering altitude and reference `z_ref`, m (§4.4).
pub const ALTITUDE: f64 = 5.0;
/// `μ_d` during the gust, m/s² on the velocity derivatives (§4.4;
/// `docs/errata.md#e19`).
pub const GUST_MU_D: [f64; 4] = [0.0, 2.0, 0.0, 2.0];
/// Start of the gust, s (§4.4).
pub const GUST_START: f64 = 12.0;
/// End of the gust, s (§4.4).
pub const GUST_END: f64 = 20.0;
/// Simulated time, s: the span of Fig. 3 (§4.4).
pub const DURATION: f64 = 30.0;
/// The paper's bound on agent 2's estimation error, m (§4.4, Fig. 3); the
/// stated noise does not reproduce it (`docs/errata.md#e15`).
pub const ESTIMATION_ERROR_CLAIM: f64 = 6e-3;

#[cfg(test)]
mod tests {
    // The constants against the paper's printed values (§4.1–§4.4).
    use super::*;

    #[test]
    fn the_constants_are_the_papers_printed_values() {
        assert_eq!(
            SIGMA_D_DIAG.map(|v| v.to_string()),
            ["0.001", "0.025", "0.001", "0.025"]
        );
        assert_eq!(SIGMA_GAMMA.to_string(), "0.0011");
        assert_eq!([T_OUT, T_IN].map(|v| v.to_string()), ["0.2", "0.001"]);
        assert_eq!(N_P, 10);
        assert_eq!(P.to_string(), "0.999");
        assert_eq!(Q_STEP_DIAG.map(|v| v.to_string()), ["10", "1", "10", "1"]);
        assert_eq!(R_STEP_DIAG.map(|v| v.to_string()), ["100", "100"]);
        assert_eq!(
            [U_MAX_DEG, RATE_LIMIT_DEG_S].map(|v| v.to_string()),
            ["30", "100"]
        );
        assert_eq!(
            [MASS, I_XY, I_Z].map(|v| v.to_string()),
            ["1.4", "0.03", "0.04"]
        );
        assert_eq!(
            [K_1, K_2, K_3, K_4].map(|v| v.to_string()),
            ["-200", "100", "-3.6", "4"]
        );
        assert_eq!(GUST_MU_D.map(|v| v.to_string()), ["0", "2", "0", "2"]);
        assert_eq!(
            [GUST_START, GUST_END, DURATION, ALTITUDE].map(|v| v.to_string()),
            ["12", "20", "30", "5"]
        );
        assert_eq!(GRAVITY.to_string(), "9.81");
        // π/6 and 30° agree to one unit in the last place.
        assert!((U_MAX_RAD - U_MAX_DEG.to_radians()).abs() <= f64::EPSILON * U_MAX_RAD);
    }
}
