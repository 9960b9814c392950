//! §4: the nonlinear 12-state quadrotor model (Chevet et al., 2020; Voos, 2009)
//! and its classical fourth-order Runge–Kutta step.
//!
//! $$ \dot p = v, \qquad
//!    m \dot v = R(\phi, \theta, \psi) (0, 0, F)^\top - m g e\_z + f\_{\mathrm{ext}}, $$
//! $$ (\dot\phi, \dot\theta, \dot\psi)^\top = W(\phi, \theta) \omega, \qquad
//!    I \dot\omega = -\omega \times (I \omega) + \tau, \qquad
//!    I = \operatorname{diag}(I\_x, I\_y, I\_z). $$
//!
//! **State order** (indices are the constants of this module):
//!
//! | index | 0 | 1 | 2 | 3 | 4 | 5 | 6 | 7 | 8 | 9 | 10 | 11 |
//! |---|---|---|---|---|---|---|---|---|---|---|---|---|
//! | symbol | `x` | `y` | `z` | `v_x` | `v_y` | `v_z` | `φ` | `θ` | `ψ` | `ω_x` | `ω_y` | `ω_z` |
//!
//! `p`, `v` are in the world frame (`z` up); `φ, θ, ψ` are ZYX Euler angles
//! (`R = R_z(ψ) R_y(θ) R_x(φ)` maps body to world); `ω` is the body rate, `F`
//! the thrust along body `z`, `τ` the body torque.
//!
//! With `ψ = 0`, `F = m g` and small angles, `ẍ ≈ g θ`, `ÿ ≈ −g φ`: the
//! continuous form of the position model (18), whose zero-order hold is
//! `B = ½ g T_s [[0, 1], [−1, 0]] ⊗ [T_s; 2]` for the state `[x, v_x, y, v_y]`
//! and the input `[φ, θ]`.

use nalgebra::{Matrix3, SVector, Vector3};

use super::{check_positive, SimError};

/// The 12-state vector `[x, y, z, v_x, v_y, v_z, φ, θ, ψ, ω_x, ω_y, ω_z]`.
pub type QuadState = SVector<f64, 12>;

/// Index of `x` in [`QuadState`].
pub const X: usize = 0;
/// Index of `y`.
pub const Y: usize = 1;
/// Index of `z` (altitude, up).
pub const Z: usize = 2;
/// Index of `v_x`.
pub const VX: usize = 3;
/// Index of `v_y`.
pub const VY: usize = 4;
/// Index of `v_z`.
pub const VZ: usize = 5;
/// Index of the roll angle `φ`.
pub const PHI: usize = 6;
/// Index of the pitch angle `θ`.
pub const THETA: usize = 7;
/// Index of the yaw angle `ψ`.
pub const PSI: usize = 8;
/// Index of the body rate `ω_x`.
pub const WX: usize = 9;
/// Index of the body rate `ω_y`.
pub const WY: usize = 10;
/// Index of the body rate `ω_z`.
pub const WZ: usize = 11;

/// Returns `(sin x, cos x)` as the plant evaluates them: msun's `sincos` (the
/// `libm` crate), below one ulp and the same on every platform.
///
/// It differs from the platform's `sin`/`cos` in the last bit on about 2 % of
/// §4's attitude angles (`sin_cos_is_faithful`), moving no golden value
/// (`docs/performance.md#the-plants-trigonometry`).
#[inline]
#[must_use]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// The sines and cosines of a state's Euler angles, each pair by [`sin_cos`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// `(sin φ, cos φ)`.
    pub phi: (f64, f64),
    /// `(sin θ, cos θ)`.
    pub theta: (f64, f64),
    /// `(sin ψ, cos ψ)`.
    pub psi: (f64, f64),
}

impl Attitude {
    /// The sines and cosines of `s`'s roll, pitch and yaw.
    ///
    /// # Example
    /// ```
    /// use ccmpc::sim::quadrotor::{Attitude, QuadState, PHI};
    /// let mut s = QuadState::zeros();
    /// s[PHI] = std::f64::consts::FRAC_PI_6;
    /// let a = Attitude::of(&s);
    /// assert!((a.phi.0 - 0.5).abs() < 1e-15 && a.theta == (0.0, 1.0));
    /// ```
    #[must_use]
    pub fn of(s: &QuadState) -> Self {
        Self {
            phi: sin_cos(s[PHI]),
            theta: sin_cos(s[THETA]),
            psi: sin_cos(s[PSI]),
        }
    }
}

/// Indices of the paper's position subsystem `[x, v_x, y, v_y]` (§4.1) in
/// [`QuadState`].
pub const POSITION_SUBSYSTEM: [usize; 4] = [X, VX, Y, VY];

/// Physical parameters of the quadrotor; `Default` is §4.3 (the constants
/// of [`crate::paper`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadrotorParams {
    /// Mass `m`, kg.
    pub m: f64,
    /// Moment of inertia about the body `x` axis, kg·m².
    pub I_x: f64,
    /// Moment of inertia about the body `y` axis, kg·m².
    pub I_y: f64,
    /// Moment of inertia about the body `z` axis, kg·m².
    pub I_z: f64,
    /// Gravitational acceleration `g`, m·s⁻².
    pub g: f64,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self {
            m: crate::paper::MASS,
            I_x: crate::paper::I_XY,
            I_y: crate::paper::I_XY,
            I_z: crate::paper::I_Z,
            g: crate::paper::GRAVITY,
        }
    }
}

impl QuadrotorParams {
    /// Checks that every parameter is finite and strictly positive.
    ///
    /// # Errors
    /// [`SimError::Input`] with
    /// [`InputError::OutOfRange`](crate::linalg::InputError::OutOfRange)
    /// naming the first offending parameter.
    ///
    /// # Example
    /// ```
    /// use ccmpc::sim::QuadrotorParams;
    /// assert!(QuadrotorParams::default().validate().is_ok());
    /// let bad = QuadrotorParams { m: -1.0, ..Default::default() };
    /// assert_eq!(bad.validate().unwrap_err().to_string(), "m = -1 is outside (0, ∞)");
    /// ```
    pub fn validate(&self) -> Result<(), SimError> {
        check_positive("m", self.m)?;
        check_positive("I_x", self.I_x)?;
        check_positive("I_y", self.I_y)?;
        check_positive("I_z", self.I_z)?;
        check_positive("g", self.g)?;
        Ok(())
    }
}

/// The inputs held over one integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Total thrust `F` along the body `z` axis, N.
    pub F: f64,
    /// Body torque `τ = [τ_x, τ_y, τ_z]`, N·m.
    pub tau: Vector3<f64>,
    /// External force in the world frame, N (zero in §4, whose disturbance is
    /// [`ProcessNoise`](super::ProcessNoise)).
    pub f_ext: Vector3<f64>,
}

impl Actuation {
    /// Thrust `F` and torque `τ`, no external force.
    #[must_use]
    pub fn new(F: f64, tau: Vector3<f64>) -> Self {
        Self {
            F,
            tau,
            f_ext: Vector3::zeros(),
        }
    }
}

/// ZYX rotation matrix `R(φ, θ, ψ) = R_z(ψ) R_y(θ) R_x(φ)`, body to world;
/// entry by entry (`c_φ = cos φ`, `s_φ = sin φ`, …):
///
/// | | column 1 | column 2 | column 3 (thrust direction) |
/// |---|---|---|---|
/// | row 1 | `c_θ c_ψ` | `s_φ s_θ c_ψ − c_φ s_ψ` | `c_φ s_θ c_ψ + s_φ s_ψ` |
/// | row 2 | `c_θ s_ψ` | `s_φ s_θ s_ψ + c_φ c_ψ` | `c_φ s_θ s_ψ − s_φ c_ψ` |
/// | row 3 | `−s_θ` | `s_φ c_θ` | `c_φ c_θ` |
///
/// # Example
/// ```
/// use ccmpc::sim::quadrotor::rotation_matrix;
/// let r = rotation_matrix(0.0, 0.0, std::f64::consts::FRAC_PI_2);
/// // a yaw of 90° maps the body x axis onto the world y axis
/// assert!((r[(1, 0)] - 1.0).abs() < 1e-15);
/// ```
#[must_use]
pub fn rotation_matrix(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = sin_cos(phi);
    let (st, ct) = sin_cos(theta);
    let (sp, cp) = sin_cos(psi);
    Matrix3::new(
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        ct * sp,
        sf * st * sp + cf * cp,
        cf * st * sp - sf * cp,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// ZYX Euler-angle kinematics matrix `W(φ, θ)` with `[φ̇, θ̇, ψ̇]ᵀ = W ω`.
///
/// $$ \dot\phi = \omega\_x + (\sin\phi \ \omega\_y + \cos\phi \ \omega\_z) \tan\theta, \quad
///    \dot\theta = \cos\phi \ \omega\_y - \sin\phi \ \omega\_z, \quad
///    \dot\psi = (\sin\phi \ \omega\_y + \cos\phi \ \omega\_z) / \cos\theta $$
///
/// i.e. the rows `[1, s_φ t_θ, c_φ t_θ]`, `[0, c_φ, −s_φ]`,
/// `[0, s_φ / c_θ, c_φ / c_θ]` (`t_θ = tan θ`).
///
/// Singular at `cos θ = 0` (gimbal lock), where entries are infinite.
///
/// # Example
/// ```
/// use ccmpc::sim::quadrotor::euler_rate_matrix;
/// assert!((euler_rate_matrix(0.0, 0.0) - nalgebra::Matrix3::identity()).amax() < 1e-15);
/// ```
#[must_use]
pub fn euler_rate_matrix(phi: f64, theta: f64) -> Matrix3<f64> {
    let (sf, cf) = sin_cos(phi);
    let (st, ct) = sin_cos(theta);
    let tt = st / ct;
    Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct)
}

/// An [`Actuation`]'s `F/m`, `f_ext/m` and torque, shared by an RK4 step's stages.
struct Forcing {
    F_over_m: f64,
    f_ext_over_m: Vector3<f64>,
    tau: Vector3<f64>,
}

impl Forcing {
    fn of(u: &Actuation, params: &QuadrotorParams) -> Self {
        Self {
            F_over_m: u.F / params.m,
            f_ext_over_m: u.f_ext / params.m,
            tau: u.tau,
        }
    }
}

/// The quadrotor with validated parameters: right-hand side and RK4 step.
///
/// # Example
/// ```
/// use ccmpc::sim::quadrotor::{Actuation, QuadState, Quadrotor, Z};
/// use ccmpc::sim::QuadrotorParams;
/// let quad = Quadrotor::new(QuadrotorParams::default()).unwrap();
/// let mut s = QuadState::zeros();
/// s[Z] = 5.0;
/// // hover: thrust m g, no torque, is an equilibrium
/// let hover = Actuation::new(1.4 * 9.81, nalgebra::Vector3::zeros());
/// let next = quad.rk4_step(&s, &hover, 1e-3);
/// assert!((next - s).amax() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrotor {
    params: QuadrotorParams,
}

impl Quadrotor {
    /// A quadrotor with validated parameters.
    ///
    /// # Errors
    /// Those of [`QuadrotorParams::validate`].
    pub fn new(params: QuadrotorParams) -> Result<Self, SimError> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The physical parameters.
    #[must_use]
    pub fn params(&self) -> &QuadrotorParams {
        &self.params
    }

    /// The right-hand side `ṡ = f(s, F, τ, f_ext)` of the model (module docs).
    #[must_use]
    pub fn derivative(&self, s: &QuadState, u: &Actuation) -> QuadState {
        self.derivative_at(s, &Attitude::of(s), &Forcing::of(u, &self.params))
    }

    /// [`Quadrotor::derivative`] with `attitude` (must be [`Attitude::of`]`(s)`)
    /// and the forcing given.
    fn derivative_at(&self, s: &QuadState, attitude: &Attitude, u: &Forcing) -> QuadState {
        let QuadrotorParams {
            I_x, I_y, I_z, g, ..
        } = self.params;
        let (wx, wy, wz) = (s[WX], s[WY], s[WZ]);
        let Attitude {
            phi: (sf, cf),
            theta: (st, ct),
            psi: (sp, cp),
        } = *attitude;
        // third column of R: the body z axis in the world frame
        let b3 = Vector3::new(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct);
        let acc = b3 * u.F_over_m + u.f_ext_over_m - Vector3::new(0.0, 0.0, g);
        // W(φ, θ) ω
        let tt = st / ct;
        let phi_dot = wx + (sf * wy + cf * wz) * tt;
        let theta_dot = cf * wy - sf * wz;
        let psi_dot = (sf * wy + cf * wz) / ct;
        // I ω̇ = −ω × (I ω) + τ, componentwise for diagonal I
        let wx_dot = ((I_y - I_z) * wy * wz + u.tau[0]) / I_x;
        let wy_dot = ((I_z - I_x) * wz * wx + u.tau[1]) / I_y;
        let wz_dot = ((I_x - I_y) * wx * wy + u.tau[2]) / I_z;
        QuadState::from([
            s[VX], s[VY], s[VZ], acc[0], acc[1], acc[2], phi_dot, theta_dot, psi_dot, wx_dot,
            wy_dot, wz_dot,
        ])
    }

    /// One classical RK4 step of size `h` with the actuation held constant.
    ///
    /// $$ s\_{k+1} = s\_k + \tfrac{h}{6}(k\_1 + 2 k\_2 + 2 k\_3 + k\_4) $$
    ///
    /// The global error is `O(h⁴)`; inputs are not checked
    /// ([`Agent`](super::Agent) validates once).
    #[must_use]
    pub fn rk4_step(&self, s: &QuadState, u: &Actuation, h: f64) -> QuadState {
        self.rk4_step_at(s, &Attitude::of(s), u, h)
    }

    /// [`Quadrotor::rk4_step`] with `attitude` given (must be
    /// [`Attitude::of`]`(s)`).
    pub(crate) fn rk4_step_at(
        &self,
        s: &QuadState,
        attitude: &Attitude,
        u: &Actuation,
        h: f64,
    ) -> QuadState {
        let u = &Forcing::of(u, &self.params);
        let stage = |s: &QuadState| self.derivative_at(s, &Attitude::of(s), u);
        let k1 = self.derivative_at(s, attitude, u);
        let k2 = stage(&(s + k1 * (0.5 * h)));
        let k3 = stage(&(s + k2 * (0.5 * h)));
        let k4 = stage(&(s + k3 * h));
        s + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
    }

    /// Rotational kinetic energy `½ ωᵀ I ω` of a state.
    #[must_use]
    pub fn rotational_energy(&self, s: &QuadState) -> f64 {
        let p = &self.params;
        0.5 * (p.I_x * s[WX] * s[WX] + p.I_y * s[WY] * s[WY] + p.I_z * s[WZ] * s[WZ])
    }

    /// Body angular momentum `I ω` of a state.
    #[must_use]
    pub fn angular_momentum(&self, s: &QuadState) -> Vector3<f64> {
        let p = &self.params;
        Vector3::new(p.I_x * s[WX], p.I_y * s[WY], p.I_z * s[WZ])
    }

    /// The hover thrust `m g`.
    #[must_use]
    pub fn hover_thrust(&self) -> f64 {
        self.params.m * self.params.g
    }
}

/// Checks that every entry of a state is finite.
pub(crate) fn check_state_finite(s: &QuadState, step: u64) -> Result<(), SimError> {
    match s.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SimError::NonFiniteState {
            index,
            value: s[index],
            step,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    fn run(quad: &Quadrotor, s0: &QuadState, u: &Actuation, h: f64, n: usize) -> QuadState {
        (0..n).fold(*s0, |s, _| quad.rk4_step(&s, u, h))
    }

    fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0)
    }

    #[test]
    fn rotation_matrix_is_nalgebras_roll_pitch_yaw() {
        // Independent reference: nalgebra's `from_euler_angles(roll, pitch,
        // yaw)` applies roll, then pitch, then yaw, i.e. R_z(ψ) R_y(θ) R_x(φ).
        for (f, t, p) in [(0.3, -0.2, 1.1), (-1.0, 0.7, -2.5), (0.0, 0.0, 0.4)] {
            let ours = rotation_matrix(f, t, p);
            let theirs = Rotation3::from_euler_angles(f, t, p).into_inner();
            assert_relative_eq!(ours, theirs, epsilon = 1e-15);
        }
    }

    #[test]
    fn euler_rate_matrix_is_consistent_with_rdot_equals_r_skew_omega() {
        // Body-rate kinematics Ṙ = R [ω]×; differentiating R along the Euler
        // rates W ω by central differences must give it (error O(ε²) ≈ 1e-10
        // for ε = 1e-5 and angles/rates of order one; tolerance 1e-8).
        let (f, t, p) = (0.4, -0.3, 0.9);
        let w = Vector3::new(0.7, -1.2, 0.5);
        let rates = euler_rate_matrix(f, t) * w;
        let eps = 1e-5;
        let rp = rotation_matrix(f + eps * rates[0], t + eps * rates[1], p + eps * rates[2]);
        let rm = rotation_matrix(f - eps * rates[0], t - eps * rates[1], p - eps * rates[2]);
        let rdot = (rp - rm) / (2.0 * eps);
        assert_relative_eq!(rdot, rotation_matrix(f, t, p) * skew(&w), epsilon = 1e-8);
    }

    #[test]
    fn an_external_force_accelerates_by_itself_over_the_mass() {
        // No thrust, no torque, at rest and level: v̇ = f_ext/m − g e_z,
        // constant, so p(t) = p₀ + ½ a t² and v(t) = a t, which RK4
        // integrates exactly (only rounding remains). f_ext = m (0.5, −2,
        // g + 0.25) gives a = (0.5, −2, 0.25), by hand; the attitude stays.
        let quad = Quadrotor::new(QuadrotorParams::default()).unwrap();
        let m = quad.params().m;
        let g = quad.params().g;
        let u = Actuation {
            F: 0.0,
            tau: Vector3::zeros(),
            f_ext: Vector3::new(0.5 * m, -2.0 * m, (g + 0.25) * m),
        };
        let mut s0 = QuadState::zeros();
        s0[Z] = 5.0;
        let end = run(&quad, &s0, &u, 1e-3, 1000);
        let a = [0.5, -2.0, 0.25];
        for (k, &ak) in a.iter().enumerate() {
            assert_relative_eq!(end[X + k], s0[X + k] + 0.5 * ak, max_relative = 1e-12);
            assert_relative_eq!(end[VX + k], ak, max_relative = 1e-12);
        }
        assert!(end.fixed_rows::<6>(PHI).amax() < 1e-15);
    }

    #[test]
    fn constant_yaw_rate_gives_psi_equal_omega_z_t() {
        // ω = (0, 0, ω_z) is a principal axis: ω × Iω = 0, so ω stays
        // constant, and with φ = θ = 0, W = I, so ψ(t) = ω_z t. RK4 is exact
        // for a linear-in-time ψ, so only rounding remains.
        let quad = Quadrotor::new(QuadrotorParams::default()).unwrap();
        let mut s = QuadState::zeros();
        s[WZ] = 0.7;
        let u = Actuation::new(quad.hover_thrust(), Vector3::zeros());
        let end = run(&quad, &s, &u, 1e-3, 2000);
        assert_relative_eq!(end[PSI], 0.7 * 2.0, max_relative = 1e-12);
        assert!(end[PHI].abs() < 1e-15 && end[THETA].abs() < 1e-15);
        // likewise a roll rate with θ = 0: φ(t) = ω_x t
        let mut s = QuadState::zeros();
        s[WX] = -0.4;
        let end = run(&quad, &s, &u, 1e-3, 1000);
        assert_relative_eq!(end[PHI], -0.4, max_relative = 1e-12);
    }

    #[test]
    fn torque_free_rotation_conserves_energy_and_angular_momentum() {
        // Euler's equations conserve ½ωᵀIω and |Iω|, and the world-frame
        // momentum R(φ,θ,ψ) I ω. The first two hold for either sign of the
        // gyroscopic term (ω × Iω ⟂ ω and ⟂ Iω); the third does not:
        // d/dt(R I ω) = R(ω × Iω + I ω̇) is zero only for I ω̇ = −ω × Iω.
        // Distinct inertias, so that the motion is not a mere precession.
        let params = QuadrotorParams {
            I_x: 0.02,
            I_y: 0.03,
            I_z: 0.05,
            ..Default::default()
        };
        let quad = Quadrotor::new(params).unwrap();
        let mut s = QuadState::zeros();
        s[WX] = 0.3;
        s[WY] = -0.2;
        s[WZ] = 2.0;
        s[PHI] = 0.1;
        let u = Actuation::new(3.0, Vector3::zeros()); // any thrust: it does not enter ω̇
        let world =
            |s: &QuadState| rotation_matrix(s[PHI], s[THETA], s[PSI]) * quad.angular_momentum(s);
        let (e0, h0, hw0) = (
            quad.rotational_energy(&s),
            quad.angular_momentum(&s).norm(),
            world(&s),
        );
        let mut max_theta = 0.0_f64;
        let mut x = s;
        for _ in 0..2000 {
            x = quad.rk4_step(&x, &u, 1e-3);
            max_theta = max_theta.max(x[THETA].abs());
        }
        assert!(max_theta < 1.0, "stayed away from the Euler singularity");
        // the body momentum really moved (so the test is not vacuous)
        assert!((quad.angular_momentum(&x) - quad.angular_momentum(&s)).norm() > 1e-3);
        // RK4 at h = 1 ms with rates ≤ 2 rad/s: global error ≈ (h ω)⁴ ≈ 1.6e-11
        // relative; 1e-9 leaves two orders of margin.
        assert_relative_eq!(quad.rotational_energy(&x), e0, max_relative = 1e-9);
        assert_relative_eq!(quad.angular_momentum(&x).norm(), h0, max_relative = 1e-9);
        assert_relative_eq!(world(&x), hw0, epsilon = 1e-9 * hw0.norm());
    }

    #[test]
    fn axisymmetric_body_precesses_with_the_closed_form_rate() {
        // I_x = I_y (§4.3): ω_z is constant and ω_x + i ω_y rotates as
        // e^{iλt} with λ = (I_z − I_x) ω_z / I_x (Euler's equations,
        // Goldstein, Classical Mechanics, §5.6). A wrong gyroscopic sign
        // reverses the direction of precession.
        let quad = Quadrotor::new(QuadrotorParams::default()).unwrap();
        let mut s = QuadState::zeros();
        s[WX] = 0.5;
        s[WZ] = 3.0;
        let lambda: f64 = (0.04 - 0.03) / 0.03 * 3.0;
        let u = Actuation::new(0.0, Vector3::zeros());
        let end = run(&quad, &s, &u, 1e-3, 1500);
        let t: f64 = 1.5;
        assert_relative_eq!(end[WX], 0.5 * (lambda * t).cos(), epsilon = 1e-10);
        assert_relative_eq!(end[WY], 0.5 * (lambda * t).sin(), epsilon = 1e-10);
        assert_relative_eq!(end[WZ], 3.0, epsilon = 1e-12);
    }

    #[test]
    fn rk4_global_error_is_fourth_order() {
        // A smooth manoeuvre with every block active (thrust off hover,
        // torques, gyroscopic coupling, tilt, yaw). Global error e(h) =
        // C h⁴ (1 + O(h)); the rates here are about 1 s⁻¹, so at h = 1/50 s
        // the O(h) correction is a few per cent, and e(h)/e(h/2) must lie
        // within ±12.5 % of 2⁴ = 16 (a third-order method gives 8, a
        // fifth-order one 32).
        let quad = Quadrotor::new(QuadrotorParams::default()).unwrap();
        let mut s = QuadState::zeros();
        s[VX] = 1.0;
        s[PHI] = 0.1;
        s[THETA] = -0.1;
        s[PSI] = 0.2;
        s[WX] = 0.5;
        s[WY] = -0.3;
        s[WZ] = 0.8;
        let u = Actuation::new(1.1 * quad.hover_thrust(), Vector3::new(0.01, -0.02, 0.005));
        // reference: h = 1/6400; its own error is (1/128)⁴ ≈ 4e-9 of e(1/50)
        let reference = run(&quad, &s, &u, 1.0 / 6400.0, 6400);
        let err = |n: usize| (run(&quad, &s, &u, 1.0 / n as f64, n) - reference).norm();
        let (e1, e2, e3) = (err(50), err(100), err(200));
        assert!(e1 > 1e-9, "errors well above rounding: {e1}");
        for ratio in [e1 / e2, e2 / e3] {
            assert!((14.0..=18.0).contains(&ratio), "e(h)/e(h/2) = {ratio}");
        }
    }

    // Ulps between two finite doubles of one sign.
    fn ulps(a: f64, b: f64) -> u64 {
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} {b}");
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn sin_cos_is_faithful() {
        // Against the platform's sin and cos (both below one ulp, so at
        // most one ulp apart) on a grid of the attitude range of §4 and
        // beyond (up to ±3 rad, where msun reduces the argument), and
        // exactly at 0.
        let mut differ = 0usize;
        let n = 20_000;
        for k in 0..=n {
            let x = -3.0 + 6.0 * k as f64 / n as f64 + 1e-7;
            let (s, c) = sin_cos(x);
            assert!(ulps(s, x.sin()) <= 1 && ulps(c, x.cos()) <= 1, "x = {x}");
            // The thrust law's `libm::cos` is the same value (inner_loop).
            assert_eq!(libm::cos(x).to_bits(), c.to_bits(), "x = {x}");
            differ += usize::from(ulps(s, x.sin()) + ulps(c, x.cos()) > 0);
        }
        assert!(differ < n / 10, "{differ} of {n} differ");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        // An identity the approximation must keep to rounding.
        for x in [0.3, -0.7, 1.2, 2.9] {
            let (s, c) = sin_cos(x);
            assert!((s * s + c * c - 1.0).abs() < 4.0 * f64::EPSILON);
        }
    }
}
