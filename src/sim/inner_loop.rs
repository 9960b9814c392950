//! §4.3: the attitude and altitude controllers (feedback linearisation,
//! Voos, 2009), formulas as printed except for the thrust's exponent
//! (`docs/errata.md#e7`).
//!
//! $$ \tau\_x = (I\_z - I\_y) \omega\_y \omega\_z + I\_x K\_1 \omega\_x + K\_2 (\phi\_{\mathrm{ref}} - \phi), $$
//! $$ \tau\_y = (I\_x - I\_z) \omega\_z \omega\_x + I\_y K\_1 \omega\_y + K\_2 (\theta\_{\mathrm{ref}} - \theta), $$
//! $$ \tau\_z = (I\_y - I\_x) \omega\_x \omega\_y + I\_z K\_1 \omega\_z + K\_2 (\psi\_{\mathrm{ref}} - \psi), $$
//! $$ F = \frac{m \bigl(g + K\_3 v\_z + K\_4 (z\_{\mathrm{ref}} - z)\bigr)}{\cos\phi \cos\theta}. $$
//!
//! `τ_y, τ_z` are the cyclic permutations `(x, y, z) → (y, z, x)`,
//! `(φ, θ, ψ) → (θ, ψ, φ)` of the printed `τ_x`, and `ψ_ref = 0` in §4.
//!
//! **Closed loops.** The first term cancels the gyroscopic term of
//! `I ω̇ = −ω × (I ω) + τ`, so `ω̇_x = K₁ ω_x + (K₂/I_x)(φ_ref − φ)`
//! (`docs/errata.md#e8`: the printed `K₂` is not divided by `I_x`; kept so).
//! With `φ̇ ≈ ω_x` (exact when `θ = 0`) the roll loop is
//! `φ̈ = K₁ φ̇ + (K₂/I_x)(φ_ref − φ)`, poles the roots of
//! `s² − K₁ s + K₂/I_x`: for `K₁ = −200`, `K₂ = 100`, `I_x = 0.03`,
//! `s = −100 ± √(10⁴ − 10⁴/3) ≈ −18.35, −181.65` rad/s (yaw, `I_z = 0.04`:
//! `−13.40, −186.60`). The thrust gives exactly
//! `F cos φ cos θ / m − g = K₃ v_z + K₄ (z_ref − z)` whatever the tilt and yaw
//! (`R₃₃ = cos φ cos θ`): poles `−1.8 ± 0.872 i` for `K₃ = −3.6`, `K₄ = 4`.
//!
//! **Guard.** Below [`THRUST_TILT_COS_MIN`] the thrust law returns
//! [`SimError::TiltGuard`] instead of a huge or sign-flipped thrust.

use nalgebra::{Vector2, Vector3};

use super::quadrotor::{
    Actuation, Attitude, QuadState, QuadrotorParams, PHI, PSI, THETA, VZ, WX, WY, WZ, Z,
};
use super::{check_finite_scalar, SimError};
use crate::linalg::InputError;
use crate::prec::THRUST_TILT_COS_MIN;

/// Gains and references of the §4.3 inner loops; `Default` is §4.3/§4.4
/// (the constants of [`crate::paper`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InnerLoopParams {
    /// Rate-feedback gain `K₁` of the attitude loops, s⁻¹ (must be `< 0`).
    pub K_1: f64,
    /// Angle-feedback gain `K₂` of the attitude loops, N·m/rad (must be `> 0`).
    pub K_2: f64,
    /// Vertical-speed gain `K₃` of the altitude loop, s⁻¹ (must be `< 0`).
    pub K_3: f64,
    /// Altitude gain `K₄` of the altitude loop, s⁻² (must be `> 0`).
    pub K_4: f64,
    /// Altitude reference `z_ref`, m.
    pub z_ref: f64,
    /// Yaw reference `ψ_ref`, rad.
    pub psi_ref: f64,
}

impl Default for InnerLoopParams {
    fn default() -> Self {
        Self {
            K_1: crate::paper::K_1,
            K_2: crate::paper::K_2,
            K_3: crate::paper::K_3,
            K_4: crate::paper::K_4,
            z_ref: crate::paper::ALTITUDE,
            psi_ref: 0.0,
        }
    }
}

fn check_sign(name: &str, value: f64, negative: bool) -> Result<(), InputError> {
    let ok = value.is_finite() && if negative { value < 0.0 } else { value > 0.0 };
    if ok {
        Ok(())
    } else {
        Err(InputError::OutOfRange {
            name: name.to_owned(),
            value,
            expected: if negative {
                "(-∞, 0) (a Hurwitz closed loop needs it negative)".to_owned()
            } else {
                "(0, ∞) (a Hurwitz closed loop needs it positive)".to_owned()
            },
        })
    }
}

impl InnerLoopParams {
    /// Checks finiteness and the Hurwitz conditions of the linearised loops
    /// `s² − K₁ s + K₂/I` and `s² − K₃ s + K₄`: `K₁ < 0`, `K₂ > 0`, `K₃ < 0`,
    /// `K₄ > 0`.
    ///
    /// # Errors
    /// [`SimError::Input`] naming the first offending value.
    ///
    /// # Example
    /// ```
    /// use ccmpc::sim::InnerLoopParams;
    /// assert!(InnerLoopParams::default().validate().is_ok());
    /// let bad = InnerLoopParams { K_3: 3.6, ..Default::default() };
    /// assert!(bad.validate().unwrap_err().to_string().starts_with("K_3 = 3.6 is outside"));
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        check_sign("K_1", self.K_1, true)?;
        check_sign("K_2", self.K_2, false)?;
        check_sign("K_3", self.K_3, true)?;
        check_sign("K_4", self.K_4, false)?;
        check_finite_scalar("z_ref", self.z_ref)?;
        check_finite_scalar("psi_ref", self.psi_ref)?;
        Ok(())
    }
}

/// The §4.3 attitude and altitude controllers for one vehicle.
///
/// # Example
/// ```
/// use ccmpc::sim::quadrotor::{QuadState, Z};
/// use ccmpc::sim::{InnerLoop, InnerLoopParams, QuadrotorParams};
/// let ctl = InnerLoop::new(InnerLoopParams::default(), QuadrotorParams::default()).unwrap();
/// let mut s = QuadState::zeros();
/// s[Z] = 5.0; // at z_ref, level, at rest
/// let u = ctl.actuation(&s, &nalgebra::Vector2::zeros()).unwrap();
/// assert!((u.F - 1.4 * 9.81).abs() < 1e-12 && u.tau.amax() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnerLoop {
    gains: InnerLoopParams,
    quad: QuadrotorParams,
}

impl InnerLoop {
    /// The controllers for the vehicle `quad` with gains `gains`.
    ///
    /// # Errors
    /// Those of [`InnerLoopParams::validate`] and
    /// [`QuadrotorParams::validate`].
    pub fn new(gains: InnerLoopParams, quad: QuadrotorParams) -> Result<Self, SimError> {
        gains.validate()?;
        quad.validate()?;
        Ok(Self { gains, quad })
    }

    /// The gains.
    #[must_use]
    pub fn gains(&self) -> &InnerLoopParams {
        &self.gains
    }

    /// The torques `τ = [τ_x, τ_y, τ_z]` of §4.3 (module docs) for the
    /// references `φ_ref`, `θ_ref` and the gains' `ψ_ref`.
    #[must_use]
    pub fn torques(&self, s: &QuadState, phi_ref: f64, theta_ref: f64) -> Vector3<f64> {
        let InnerLoopParams {
            K_1, K_2, psi_ref, ..
        } = self.gains;
        let QuadrotorParams { I_x, I_y, I_z, .. } = self.quad;
        let (wx, wy, wz) = (s[WX], s[WY], s[WZ]);
        Vector3::new(
            (I_z - I_y) * wy * wz + I_x * K_1 * wx + K_2 * (phi_ref - s[PHI]),
            (I_x - I_z) * wz * wx + I_y * K_1 * wy + K_2 * (theta_ref - s[THETA]),
            (I_y - I_x) * wx * wy + I_z * K_1 * wz + K_2 * (psi_ref - s[PSI]),
        )
    }

    /// The thrust `F = m(g + K₃ v_z + K₄(z_ref − z)) / (cos φ cos θ)`.
    ///
    /// # Errors
    /// [`SimError::TiltGuard`] when `cos φ cos θ <` [`THRUST_TILT_COS_MIN`]
    /// (an inverted vehicle included) or is NaN.
    pub fn thrust(&self, s: &QuadState) -> Result<f64, SimError> {
        self.thrust_at(s, &Attitude::of(s))
    }

    /// [`InnerLoop::thrust`] with `attitude` given (must be [`Attitude::of`]`(s)`).
    fn thrust_at(&self, s: &QuadState, attitude: &Attitude) -> Result<f64, SimError> {
        let (phi, theta) = (s[PHI], s[THETA]);
        let cos_product = attitude.phi.1 * attitude.theta.1;
        // a NaN angle gives a NaN product, which must not pass either
        if cos_product.is_nan() || cos_product < THRUST_TILT_COS_MIN {
            return Err(SimError::TiltGuard {
                phi,
                theta,
                cos_product,
                guard: THRUST_TILT_COS_MIN,
            });
        }
        let InnerLoopParams {
            K_3, K_4, z_ref, ..
        } = self.gains;
        let QuadrotorParams { m, g, .. } = self.quad;
        Ok(m * (g + K_3 * s[VZ] + K_4 * (z_ref - s[Z])) / cos_product)
    }

    /// Thrust and torques for the references `[φ_ref, θ_ref]`, no external
    /// force.
    ///
    /// # Errors
    /// Those of [`InnerLoop::thrust`].
    pub fn actuation(
        &self,
        s: &QuadState,
        reference: &Vector2<f64>,
    ) -> Result<Actuation, SimError> {
        self.actuation_at(s, &Attitude::of(s), reference)
    }

    /// [`InnerLoop::actuation`] with `attitude` given (must be
    /// [`Attitude::of`]`(s)`).
    pub(crate) fn actuation_at(
        &self,
        s: &QuadState,
        attitude: &Attitude,
        reference: &Vector2<f64>,
    ) -> Result<Actuation, SimError> {
        let F = self.thrust_at(s, attitude)?;
        Ok(Actuation::new(
            F,
            self.torques(s, reference[0], reference[1]),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn ctl() -> InnerLoop {
        InnerLoop::new(InnerLoopParams::default(), QuadrotorParams::default()).unwrap()
    }

    #[test]
    fn torque_formula_is_the_printed_one_and_its_permutations() {
        // Hand-evaluated at ω = (1, 2, 3), (φ, θ, ψ) = (0.1, -0.2, 0.3),
        // references (0.2, 0.1), ψ_ref = 0, I = (0.03, 0.03, 0.04):
        // τ_x = (0.04-0.03)·2·3 + 0.03·(-200)·1 + 100·(0.2-0.1)   = 0.06 - 6 + 10  = 4.06
        // τ_y = (0.03-0.04)·3·1 + 0.03·(-200)·2 + 100·(0.1+0.2)   = -0.03 - 12 + 30 = 17.97
        // τ_z = (0.03-0.03)·1·2 + 0.04·(-200)·3 + 100·(0-0.3)     = 0 - 24 - 30 = -54
        let mut s = QuadState::zeros();
        s[PHI] = 0.1;
        s[THETA] = -0.2;
        s[PSI] = 0.3;
        s[WX] = 1.0;
        s[WY] = 2.0;
        s[WZ] = 3.0;
        let tau = ctl().torques(&s, 0.2, 0.1);
        assert_relative_eq!(tau[0], 4.06, max_relative = 1e-13);
        assert_relative_eq!(tau[1], 17.97, max_relative = 1e-13);
        assert_relative_eq!(tau[2], -54.0, max_relative = 1e-13);
    }

    #[test]
    fn thrust_divides_by_the_tilt_cosines() {
        // z = 4, v_z = 0.5, φ = θ = 30°: F = 1.4 (9.81 - 1.8 + 4) / (cos²30°)
        //                                  = 1.4 · 12.01 / 0.75 = 22.4186…
        let mut s = QuadState::zeros();
        s[Z] = 4.0;
        s[VZ] = 0.5;
        s[PHI] = std::f64::consts::FRAC_PI_6;
        s[THETA] = -std::f64::consts::FRAC_PI_6;
        let F = ctl().thrust(&s).unwrap();
        assert_relative_eq!(F, 1.4 * 12.01 / 0.75, max_relative = 1e-13);
    }

    #[test]
    fn tilt_guard_is_an_error_not_a_huge_thrust() {
        let mut s = QuadState::zeros();
        s[PHI] = 89.9_f64.to_radians();
        let e = ctl().thrust(&s).unwrap_err();
        assert!(matches!(e, SimError::TiltGuard { .. }));
        // Computed values to a few significant digits (cos 89.9° is
        // 0.0017453283658983088, 89.9° is 1.5690509975429023 rad), the guard
        // as written (0.05, not 5e-2).
        assert_eq!(
            e.to_string(),
            "thrust law undefined: cos φ cos θ = 0.00174533 (φ = 1.56905 rad, θ = 0 rad) \
             is below the guard 0.05; the vehicle is tilted too far for the altitude loop"
        );
        // inverted: the product is negative
        s[PHI] = std::f64::consts::PI;
        assert!(matches!(ctl().thrust(&s), Err(SimError::TiltGuard { .. })));
        s[PHI] = f64::NAN;
        assert!(matches!(ctl().thrust(&s), Err(SimError::TiltGuard { .. })));
    }

    #[test]
    fn gains_must_give_a_hurwitz_loop() {
        for (p, name) in [
            (
                InnerLoopParams {
                    K_1: 1.0,
                    ..Default::default()
                },
                "K_1 = 1 is outside (-∞, 0)",
            ),
            (
                InnerLoopParams {
                    K_2: 0.0,
                    ..Default::default()
                },
                "K_2 = 0 is outside (0, ∞)",
            ),
            (
                InnerLoopParams {
                    K_4: -4.0,
                    ..Default::default()
                },
                "K_4 = -4 is outside (0, ∞)",
            ),
        ] {
            let msg = p.validate().unwrap_err().to_string();
            assert!(msg.starts_with(name), "{msg}");
        }
        let p = InnerLoopParams {
            z_ref: f64::INFINITY,
            ..Default::default()
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "z_ref[0,0] = inf is not finite"
        );
    }
}
