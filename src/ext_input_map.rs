//! How the CCMPC's input becomes the inner loops' angle references
//! (extension beyond the paper; `docs/offset_free.md#the-exact-tilt`).
//!
//! The position model (18) is linear in the tilt, `ẍ = g θ`, `ÿ = −g φ`,
//! while the quadrotor of §4.3 with its altitude loop holding `z` accelerates
//! as
//!
//! $$ \ddot x = g \tan\theta, \qquad \ddot y = -g \frac{\tan\phi}{\cos\theta} $$
//!
//! (`ψ = 0`; the thrust `F = m g / (\cos\phi \cos\theta)` of the altitude loop
//! at rest in `z`). [`InputMap::Linear`], the paper's and the default, sends
//! the input `u = [φ, θ]` as the references. [`InputMap::ExactTilt`] reads
//! `u` as the planar acceleration over `g` (so (18) is unchanged) and sends
//! its exact inverse,
//!
//! $$ \theta\_{\mathrm{ref}} = \arctan u\_\theta, \qquad
//!    \phi\_{\mathrm{ref}} = \arctan\big(u\_\phi \cos\theta\_{\mathrm{ref}}\big), $$
//!
//! which makes (18) exact wherever the attitude has settled on its
//! references; the observers read the references back through the forward
//! map ([`InputMap::model_input`]). The tilt bound `|φ|, |θ| ≤ β` of (10c)
//! becomes the inscribed box `|u_φ|, |u_θ| ≤ tan β`
//! ([`InputMap::input_bound`]): exact on `u_θ`, and on `u_φ` the image
//! `|u_φ| ≤ tan β / cos θ` only at `θ = 0`, so that (10c) stays a box.

use serde::{Deserialize, Serialize};

/// How the controller's input `u = [u_φ, u_θ]` becomes the angle references
/// `[φ_ref, θ_ref]` (module docs); `Linear` by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputMap {
    /// The paper: the references are the input, `[φ_ref, θ_ref] = u`.
    #[default]
    Linear,
    /// The input is the planar acceleration over `g`, inverted exactly for
    /// the quadrotor of §4.3 with its altitude loop.
    ExactTilt,
}

impl InputMap {
    /// The name used in scenario files (`"linear"`, `"exact_tilt"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Linear => "linear",
            Self::ExactTilt => "exact_tilt",
        }
    }

    /// The angle references `[φ_ref, θ_ref]` of the input `u = [u_φ, u_θ]`.
    ///
    /// # Example
    /// ```
    /// use ccmpc::ext_input_map::InputMap;
    /// let u = [0.2, -0.3];
    /// assert_eq!(InputMap::Linear.references(u), u);
    /// let r = InputMap::ExactTilt.references(u);
    /// // tan θ = u_θ, tan φ = u_φ cos θ (module docs), by hand.
    /// assert!((r[1].tan() + 0.3).abs() < 1e-15);
    /// assert!((r[0].tan() - 0.2 * r[1].cos()).abs() < 1e-15);
    /// ```
    #[must_use]
    pub fn references(self, u: [f64; 2]) -> [f64; 2] {
        match self {
            Self::Linear => u,
            Self::ExactTilt => {
                let theta = u[1].atan();
                [(u[0] * theta.cos()).atan(), theta]
            }
        }
    }

    /// The input `u` whose references are `r = [φ_ref, θ_ref]`, the inverse
    /// of [`InputMap::references`]: what the observers' model (18) is fed.
    #[must_use]
    pub fn model_input(self, r: [f64; 2]) -> [f64; 2] {
        match self {
            Self::Linear => r,
            Self::ExactTilt => [r[0].tan() / r[1].cos(), r[1].tan()],
        }
    }

    /// The bound of (10c) on each input entry for the tilt bound `β` (rad):
    /// `β`, or `tan β` (the inscribed box, module docs).
    #[must_use]
    pub fn input_bound(self, beta: f64) -> f64 {
        match self {
            Self::Linear => beta,
            Self::ExactTilt => beta.tan(),
        }
    }
}

impl std::fmt::Display for InputMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::quadrotor::{QuadState, Quadrotor, PHI, THETA, VX, VY, VZ, Z};
    use crate::sim::{InnerLoop, InnerLoopParams, QuadrotorParams};
    use nalgebra::Vector2;

    // The inverse against the simulated quadrotor: at rest in `z` at its
    // reference, no rates, the attitude on the references of `u`, the inner
    // loops' thrust and torques give the accelerations `g u_θ`, `−g u_φ` and
    // no vertical one, at tilts up to the 30° bound (a grid of `u` over the
    // box `|u| ≤ tan 30°`).
    #[test]
    fn the_exact_tilt_gives_the_model_accelerations_on_the_quadrotor() {
        let params = QuadrotorParams::default();
        let quad = Quadrotor::new(params).unwrap();
        let gains = InnerLoopParams::default();
        let inner = InnerLoop::new(gains, params).unwrap();
        let g = params.g;
        let bound = InputMap::ExactTilt.input_bound(std::f64::consts::FRAC_PI_6);
        let mut worst: f64 = 0.0;
        for i in 0..=8 {
            for j in 0..=8 {
                let u = [
                    bound * (f64::from(i) / 4.0 - 1.0),
                    bound * (f64::from(j) / 4.0 - 1.0),
                ];
                let r = InputMap::ExactTilt.references(u);
                assert!(r[0].abs() <= std::f64::consts::FRAC_PI_6 + 1e-15, "{r:?}");
                assert!(r[1].abs() <= std::f64::consts::FRAC_PI_6 + 1e-15, "{r:?}");
                let mut s = QuadState::zeros();
                s[Z] = gains.z_ref;
                s[PHI] = r[0];
                s[THETA] = r[1];
                let actuation = inner.actuation(&s, &Vector2::new(r[0], r[1])).unwrap();
                let ds = quad.derivative(&s, &actuation);
                let (ax, ay) = (g * u[1], -g * u[0]);
                let scale = g * (1.0 + bound);
                worst = worst
                    .max((ds[VX] - ax).abs() / scale)
                    .max((ds[VY] - ay).abs() / scale)
                    .max(ds[VZ].abs() / scale);
            }
        }
        assert!(worst <= 1e-9, "relative error {worst:e}");
        // The paper's map, by contrast, over-pushes by g (tan θ − θ).
        let mut s = QuadState::zeros();
        s[Z] = gains.z_ref;
        s[THETA] = std::f64::consts::FRAC_PI_6;
        let actuation = inner
            .actuation(&s, &Vector2::new(0.0, std::f64::consts::FRAC_PI_6))
            .unwrap();
        let ds = quad.derivative(&s, &actuation);
        let want = g * std::f64::consts::FRAC_PI_6.tan();
        assert!(
            (ds[VX] - want).abs() <= 1e-12 * want,
            "{} vs {want}",
            ds[VX]
        );
    }

    // Round trip: the model input of the references is the input (the
    // forward map inverts the inverse), and the linear map is the identity
    // bit for bit.
    #[test]
    fn the_model_input_inverts_the_references() {
        for u in [[0.0, 0.0], [0.3, -0.5], [-0.57, 0.57], [0.1, 0.0]] {
            let back = InputMap::ExactTilt.model_input(InputMap::ExactTilt.references(u));
            assert!((back[0] - u[0]).abs() <= 1e-15 && (back[1] - u[1]).abs() <= 1e-15);
            let lin = InputMap::Linear.model_input(InputMap::Linear.references(u));
            assert_eq!(lin.map(f64::to_bits), u.map(f64::to_bits));
        }
        assert_eq!(
            InputMap::Linear.input_bound(0.5).to_bits(),
            0.5_f64.to_bits()
        );
        let tan30 = 1.0 / 3.0_f64.sqrt();
        let b = InputMap::ExactTilt.input_bound(std::f64::consts::FRAC_PI_6);
        assert!((b - tan30).abs() <= 1e-15);
        assert_eq!(
            [
                InputMap::default().name(),
                InputMap::ExactTilt.to_string().as_str()
            ],
            ["linear", "exact_tilt"]
        );
    }
}
