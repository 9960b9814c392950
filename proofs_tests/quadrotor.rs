//! §4.1–§4.3: the simulated quadrotor and its inner loops against closed
//! forms and hand derivations.
//!
//! Where the inner loop is exactly linear (one attitude channel moving, or
//! the altitude channel with the attitude at rest) the plant seen by the
//! 1 ms controller is a double integrator with the input held over the step,
//! which RK4 integrates exactly; the simulation must then reproduce the
//! hand-derived sampled-data recursion to rounding. Against the paper's
//! continuous-time closed loops the 1 ms hold adds a delay of about
//! `T_s^in / 2`, so there the tolerance is `T_s^in · max |ẋ|` (twice the
//! first-order effect of that delay, `(T_s^in/2) |ẋ|`).

use approx::assert_relative_eq;
use ccmpc::sim::quadrotor::{
    Actuation, QuadState, Quadrotor, PHI, PSI, THETA, VX, VY, VZ, WX, WY, WZ, X, Y, Z,
};
use ccmpc::sim::{
    Agent, AgentParams, InnerLoop, InnerLoopParams, MeasurementNoise, ProcessNoise, QuadrotorParams,
};
use nalgebra::{DMatrix, DVector, Matrix4, Vector2, Vector3, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const DEG: f64 = std::f64::consts::PI / 180.0;
const H: f64 = 1e-3;

fn no_noise() -> (ProcessNoise, MeasurementNoise) {
    (ProcessNoise::none(), MeasurementNoise::none())
}

fn plant() -> (Quadrotor, InnerLoop) {
    (
        Quadrotor::new(QuadrotorParams::default()).unwrap(),
        InnerLoop::new(InnerLoopParams::default(), QuadrotorParams::default()).unwrap(),
    )
}

fn hover_state() -> QuadState {
    let mut s = QuadState::zeros();
    s[Z] = 5.0;
    s
}

/// Closed-loop inner step without the rate limiter: references applied as given.
fn closed_loop_step(
    quad: &Quadrotor,
    ctl: &InnerLoop,
    s: &QuadState,
    r: &Vector2<f64>,
) -> QuadState {
    quad.rk4_step(s, &ctl.actuation(s, r).unwrap(), H)
}

/// Step response `x(t)/x_ref` of `ẍ = a ẋ + b (x_ref − x)` from rest, and
/// its derivative, for real distinct roots `p₁, p₂` of `s² − a s + b`
/// (hand derivation: `1 − (p₂ e^{p₁ t} − p₁ e^{p₂ t}) / (p₂ − p₁)`).
fn overdamped_step(a: f64, b: f64, t: f64) -> (f64, f64) {
    let disc = (a * a - 4.0 * b).sqrt();
    let (p1, p2) = ((a + disc) / 2.0, (a - disc) / 2.0);
    let y = 1.0 - (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p2 - p1);
    let dy = -(p1 * p2) * ((p1 * t).exp() - (p2 * t).exp()) / (p2 - p1);
    (y, dy)
}

#[test]
fn hover_is_an_equilibrium_of_the_closed_loop() {
    // At z = z_ref, level, at rest, zero command: F = m g, τ = 0, so the
    // right-hand side vanishes; only rounding of m g / m − g remains.
    let mut agent = Agent::hovering(AgentParams::default(), 1.0, -1.0).unwrap();
    let s0 = *agent.state();
    let (w, v) = no_noise();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for _ in 0..1000 {
        agent.step(&Vector2::zeros(), &w, &v, &mut rng).unwrap();
    }
    assert!(
        (agent.state() - s0).amax() < 1e-12,
        "{}",
        agent.state() - s0
    );
    assert_relative_eq!(agent.time(), 1.0, max_relative = 1e-12);
}

#[test]
fn an_agent_step_is_the_inner_loop_then_the_plant_then_the_noise() {
    // `Agent::step` shares the sines and cosines of its state's angles
    // between the thrust law and the first RK4 stage: the step must be,
    // bit for bit, the public parts composed, each computing its own, from
    // a tilted, yawed, turning and moving state, with process noise drawn
    // from the same seeded stream.
    let params = AgentParams::default();
    let mut s = hover_state();
    s[PHI] = 0.2;
    s[THETA] = -0.15;
    s[PSI] = 0.3;
    s[WX] = 0.5;
    s[WY] = -0.4;
    s[WZ] = 0.25;
    s[VX] = 0.3;
    s[VY] = -0.2;
    s[VZ] = 0.1;
    let mut agent = Agent::new(params, s, Vector2::new(0.1, -0.05)).unwrap();
    let process = ProcessNoise::from_covariance(
        &DVector::from_column_slice(&[1e-4, 0.0, -2e-4, 0.0]),
        &(DMatrix::identity(4, 4) * 1e-6),
    )
    .unwrap();
    let measurement = MeasurementNoise::from_covariance(&(DMatrix::identity(2, 2) * 1e-4)).unwrap();
    let (quad, ctl) = (agent.quadrotor().to_owned(), agent.inner_loop().to_owned());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut twin = ChaCha8Rng::seed_from_u64(7);
    for k in 0..200 {
        let before = *agent.state();
        let command = Vector2::new(0.2 * (k as f64 * 0.05).sin(), -0.1);
        let rec = agent
            .step(&command, &process, &measurement, &mut rng)
            .unwrap();
        let actuation = ctl.actuation(&before, &rec.reference).unwrap();
        assert_eq!(rec.actuation, actuation, "step {k}");
        let mut next = quad.rk4_step(&before, &actuation, params.T_s_in);
        let delta = process.sample(&mut twin);
        for (d, i) in delta.iter().zip([X, VX, Y, VY]) {
            next[i] += d;
        }
        assert_eq!(rec.state, next, "step {k}");
        assert_eq!(*agent.state(), next, "step {k}");
        let _ = measurement.sample(&mut twin);
    }
    assert!(agent.state()[PSI].abs() > 0.01, "the yaw was exercised");
}

#[test]
fn attitude_poles_are_the_hand_derived_ones() {
    // docs/errata.md#e8: φ̈ = K₁ φ̇ + (K₂/I_x)(φ_ref − φ), characteristic
    // polynomial s² + 200 s + 10⁴/3: s = −100 ± √(10⁴ − 10⁴/3) =
    // −100 ± 81.650 = −18.350, −181.650 (hand computation, √(6666.67) = 81.650).
    let p = InnerLoopParams::default();
    let b = p.K_2 / 0.03;
    let disc = (p.K_1 * p.K_1 - 4.0 * b).sqrt();
    assert_relative_eq!((p.K_1 + disc) / 2.0, -18.350, epsilon = 1e-3);
    assert_relative_eq!((p.K_1 - disc) / 2.0, -181.650, epsilon = 1e-3);
}

#[test]
fn single_attitude_channel_reproduces_the_sampled_data_recursion_exactly() {
    // θ = 0 and ω_y = ω_z = 0 throughout make φ̇ = ω_x exact and the torque
    // cancel the gyroscopic term exactly, so the roll channel is the double
    // integrator φ̇ = ω, ω̇ = u with u_k = K₁ ω_k + (K₂/I_x)(φ_ref − φ_k) held
    // over the step; its exact update (hand derivation) is
    // φ⁺ = φ + h ω + h² u / 2, ω⁺ = ω + h u. RK4 is exact for it. Likewise
    // yaw with I_z (ψ̇ = ω_z when φ = θ = 0).
    let (quad, ctl) = plant();
    let p = InnerLoopParams::default();
    for (idx, widx, inertia, r) in [
        (PHI, WX, 0.03, Vector2::new(1.0 * DEG, 0.0)),
        (THETA, WY, 0.03, Vector2::new(0.0, -2.0 * DEG)),
        (PSI, WZ, 0.04, Vector2::zeros()),
    ] {
        let mut s = hover_state();
        let target = match idx {
            PHI => r[0],
            THETA => r[1],
            _ => {
                s[PSI] = 1.5 * DEG; // yaw is driven back to ψ_ref = 0
                0.0
            }
        };
        let (mut a, mut w) = (s[idx], 0.0);
        for _ in 0..300 {
            s = closed_loop_step(&quad, &ctl, &s, &r);
            let u = p.K_1 * w + p.K_2 / inertia * (target - a);
            a += H * w + 0.5 * H * H * u;
            w += H * u;
            // rounding: a few ulps of the angle per step, 300 steps
            assert_relative_eq!(s[idx], a, epsilon = 1e-14);
            assert_relative_eq!(s[widx], w, epsilon = 1e-12);
        }
        // nearly settled after 0.3 s: the slow pole leaves ≈ 1.1 e^{p₁ · 0.3}
        // of the initial error, 0.5 % for roll and pitch (p₁ = −18.35) and
        // 2 % for yaw (p₁ = −13.40)
        let initial = if idx == PSI { 1.5 * DEG } else { target };
        assert!((s[idx] - target).abs() < 0.05 * initial.abs(), "{}", s[idx]);
    }
}

#[test]
fn roll_step_follows_the_continuous_second_order_response() {
    // The paper's continuous inner loop: φ(t) = φ_ref · overdamped_step(K₁,
    // K₂/I_x, t). Tolerance T_s^in · max|φ̇| for the 1 ms hold (module docs).
    let (quad, ctl) = plant();
    let p = InnerLoopParams::default();
    let r = Vector2::new(1.0 * DEG, 0.0);
    let max_rate = (0..500)
        .map(|k| overdamped_step(p.K_1, p.K_2 / 0.03, k as f64 * H).1.abs())
        .fold(0.0, f64::max)
        * r[0];
    let tol = H * max_rate;
    let mut s = hover_state();
    let checks = [10, 20, 50, 100, 200, 400];
    for k in 1..=400 {
        s = closed_loop_step(&quad, &ctl, &s, &r);
        if checks.contains(&k) {
            let (y, _) = overdamped_step(p.K_1, p.K_2 / 0.03, k as f64 * H);
            assert_relative_eq!(s[PHI], r[0] * y, epsilon = tol);
        }
    }
}

#[test]
fn combined_roll_pitch_step_is_linear_to_second_order_in_the_angles() {
    // Both channels at once couple through W(φ, θ) (terms sin φ tan θ ω_y,
    // …) and the gyroscopic terms, all O(angle²) relative to the linear
    // response: at 2° (0.035 rad) that is ≈ 1.2e-3 of the step. Tolerance:
    // the hold term T_s^in · max|φ̇| plus 3 · angle² · step.
    let (quad, ctl) = plant();
    let p = InnerLoopParams::default();
    let amp = 2.0 * DEG;
    let r = Vector2::new(amp, -amp);
    let max_rate = (0..500)
        .map(|k| overdamped_step(p.K_1, p.K_2 / 0.03, k as f64 * H).1.abs())
        .fold(0.0, f64::max)
        * amp;
    let tol = H * max_rate + 3.0 * amp * amp * amp;
    let mut s = hover_state();
    for k in 1..=400 {
        s = closed_loop_step(&quad, &ctl, &s, &r);
        if k % 25 == 0 {
            let (y, _) = overdamped_step(p.K_1, p.K_2 / 0.03, k as f64 * H);
            assert_relative_eq!(s[PHI], amp * y, epsilon = tol);
            assert_relative_eq!(s[THETA], -amp * y, epsilon = tol);
        }
    }
    // yaw is only excited at second order and is regulated back to 0
    assert!(s[PSI].abs() < 3.0 * amp * amp, "ψ = {}", s[PSI]);
}

/// Altitude closed form: `e = z − z_ref`, `ë = K₃ ė − K₄ e`, roots
/// `σ ± i ω_d`, `σ = K₃/2`, `ω_d = √(K₄ − K₃²/4)` (hand derivation):
/// `e(t) = e^{σt}(e₀ cos ω_d t + (ė₀ − σ e₀)/ω_d sin ω_d t)` for `ė₀ = 0`,
/// and its derivative.
fn altitude_error(e0: f64, t: f64) -> (f64, f64) {
    let p = InnerLoopParams::default();
    let sigma = p.K_3 / 2.0;
    let wd = (p.K_4 - sigma * sigma).sqrt();
    let (a, b) = (e0, -sigma * e0 / wd);
    let (sn, cs) = (wd * t).sin_cos();
    let e = (sigma * t).exp() * (a * cs + b * sn);
    let de = (sigma * t).exp() * ((sigma * a + wd * b) * cs + (sigma * b - wd * a) * sn);
    (e, de)
}

#[test]
fn altitude_step_is_exact_whatever_the_tilt() {
    // Attitude at rest at its references (τ = 0, ω = 0 stays 0), so the
    // vertical acceleration is F cos φ cos θ / m − g = K₃ v_z + K₄(z_ref − z)
    // exactly when F divides by cos φ cos θ (docs/errata.md#e7); multiplying, as
    // printed, would leave (g + …)cos²φ cos²θ − g ≈ −0.9 m/s² at these angles.
    // Exact sampled-data update (double integrator, input held):
    // z⁺ = z + h v + h² a / 2, v⁺ = v + h a. Continuous closed form within
    // h · max|ż| (module docs). Poles −1.8 ± 0.872 i: check ω_d by hand:
    // √(4 − 3.24) = √0.76 = 0.87178.
    let p = InnerLoopParams::default();
    assert_relative_eq!(
        (p.K_4 - p.K_3 * p.K_3 / 4.0).sqrt(),
        0.87178,
        epsilon = 1e-5
    );
    let (quad, ctl) = plant();
    let max_rate = (0..4000)
        .map(|k| altitude_error(-1.0, k as f64 * H).1.abs())
        .fold(0.0, f64::max);
    for (phi, theta) in [
        (0.0, 0.0),
        (10.0 * DEG, -15.0 * DEG),
        (-25.0 * DEG, 20.0 * DEG),
    ] {
        let mut s = hover_state();
        s[Z] = 4.0;
        s[PHI] = phi;
        s[THETA] = theta;
        let r = Vector2::new(phi, theta);
        let (mut z, mut v) = (4.0, 0.0);
        for k in 1..=4000 {
            s = closed_loop_step(&quad, &ctl, &s, &r);
            let a = p.K_3 * v + p.K_4 * (p.z_ref - z);
            z += H * v + 0.5 * H * H * a;
            v += H * a;
            if k % 250 == 0 {
                assert_relative_eq!(s[Z], z, epsilon = 1e-12);
                assert_relative_eq!(s[VZ], v, epsilon = 1e-12);
                let (e, _) = altitude_error(-1.0, k as f64 * H);
                assert_relative_eq!(s[Z], p.z_ref + e, epsilon = H * max_rate);
            }
        }
        // the attitude never moved
        assert_relative_eq!(s[PHI], phi, epsilon = 1e-15);
        assert_relative_eq!(s[THETA], theta, epsilon = 1e-15);
    }
}

#[test]
fn frozen_attitude_reproduces_the_position_model_18() {
    // Attitude held (ω = 0, τ = 0), ψ = 0, thrust m g / (cos φ cos θ) from the
    // altitude loop at z = z_ref: exactly ẍ = g tan θ, ÿ = −g tan φ / cos θ
    // (third column of R_z R_y R_x, hand derivation), constant, so RK4 is
    // exact. To first order in the angles this is ẍ = g θ, ÿ = −g φ, whose
    // zero-order-hold discretisation over T_s is (18):
    // A = I₂ ⊗ [[1, T_s], [0, 1]], B = ½ g T_s [[0, 1], [−1, 0]] ⊗ [T_s; 2].
    // The exact and linear accelerations differ by a relative
    // tan a − a ≈ a³/3 and 1/cos a − 1 ≈ a²/2, both below a² (a = max angle).
    let (quad, ctl) = plant();
    let g = 9.81;
    let t_s = 0.2;
    let (phi, theta) = (0.5 * DEG, -0.8 * DEG);
    let mut s = hover_state();
    s[X] = 1.0;
    s[VX] = 0.3;
    s[Y] = -1.0;
    s[VY] = -0.2;
    s[PHI] = phi;
    s[THETA] = theta;
    let F = ctl.thrust(&s).unwrap();
    let hold = Actuation::new(F, Vector3::zeros());
    let x0 = Vector4::new(s[X], s[VX], s[Y], s[VY]);
    for _ in 0..200 {
        s = quad.rk4_step(&s, &hold, H);
    }
    let end = Vector4::new(s[X], s[VX], s[Y], s[VY]);
    // exact nonlinear, constant acceleration
    let (ax, ay) = (g * theta.tan(), -g * phi.tan() / theta.cos());
    let exact = Vector4::new(
        1.0 + 0.3 * t_s + 0.5 * ax * t_s * t_s,
        0.3 + ax * t_s,
        -1.0 - 0.2 * t_s + 0.5 * ay * t_s * t_s,
        -0.2 + ay * t_s,
    );
    assert_relative_eq!(end, exact, epsilon = 1e-12);
    // (18), Kronecker products written out
    let A = Matrix4::new(
        1.0, t_s, 0.0, 0.0, //
        0.0, 1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, t_s, //
        0.0, 0.0, 0.0, 1.0,
    );
    let half = 0.5 * g * t_s;
    let B = nalgebra::Matrix4x2::new(
        0.0,
        half * t_s,
        0.0,
        half * 2.0,
        -half * t_s,
        0.0,
        -half * 2.0,
        0.0,
    );
    let u = Vector2::new(phi, theta);
    let linear = A * x0 + B * u;
    let a2 = phi.abs().max(theta.abs()).powi(2);
    let forced = (B * u).amax();
    assert_relative_eq!(end, linear, epsilon = a2 * forced);
    // and the input really moved the state (the bound is not vacuous)
    assert!(forced > 1e-3);
}

/// The linearised chain behind a held command, hand-derived: ramp of the
/// rate limiter (`0.1°` per sample) → one attitude channel (exact
/// sampled-data double integrator, as above) → horizontal double integrator
/// `p̈ = g · angle(t)` integrated exactly over each step, the angle being
/// quadratic in time within the step: `v⁺ = v + g(a h + w h²/2 + u h³/6)`,
/// `p⁺ = p + v h + g(a h²/2 + w h³/6 + u h⁴/24)`.
fn linear_chain(command: f64, steps: usize) -> f64 {
    let p = InnerLoopParams::default();
    let (g, slope) = (9.81, 100.0 * DEG * H);
    let (mut r, mut a, mut w, mut pos, mut vel) = (0.0_f64, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..steps {
        r += (command - r).clamp(-slope, slope);
        let u = p.K_1 * w + p.K_2 / 0.03 * (r - a);
        pos += vel * H + g * (a * H * H / 2.0 + w * H.powi(3) / 6.0 + u * H.powi(4) / 24.0);
        vel += g * (a * H + w * H * H / 2.0 + u * H.powi(3) / 6.0);
        a += H * w + 0.5 * H * H * u;
        w += H * u;
    }
    pos
}

#[test]
fn small_angle_horizontal_response_matches_the_linear_double_integrator() {
    // Hold θ_cmd = 1° for 0.5 s: x follows ẍ = g θ (so +x for a positive
    // pitch), y stays put; hold φ_cmd = 1°: y follows ÿ = −g φ (so −y).
    // Relative deviation O(angle²): mainly tan θ − θ ≈ θ³/3, i.e. θ²/3
    // relative, plus the thrust held over a step while θ moves and the
    // resulting small altitude motion; tolerance θ² = 3.0e-4 at 1°.
    let (w, v) = no_noise();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let reference = linear_chain(1.0 * DEG, 500);
    assert!(reference > 0.01, "the agent moved: {reference}");
    for (cmd, moving, still, sign) in [
        (Vector2::new(0.0, 1.0 * DEG), X, Y, 1.0),
        (Vector2::new(1.0 * DEG, 0.0), Y, X, -1.0),
    ] {
        let mut agent = Agent::hovering(AgentParams::default(), 0.0, 0.0).unwrap();
        let mut last = None;
        for _ in 0..500 {
            last = Some(agent.step(&cmd, &w, &v, &mut rng).unwrap());
        }
        let rec = last.unwrap();
        assert_relative_eq!(
            rec.state[moving],
            sign * reference,
            max_relative = DEG * DEG
        );
        assert!(rec.state[still].abs() < 1e-15, "{}", rec.state[still]);
        // the references reached the command after 10 samples (0.1°/ms)
        assert_relative_eq!(rec.reference.amax(), 1.0 * DEG, max_relative = 1e-12);
    }
}

#[test]
fn rate_limited_references_are_returned_and_saturated() {
    // A 90° pitch command: references rise 0.1° per 1 ms and stop at 30°
    // (§4.2), reached after 300 steps.
    let mut agent = Agent::hovering(AgentParams::default(), 0.0, 0.0).unwrap();
    let (w, v) = no_noise();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let cmd = Vector2::new(0.0, 90.0 * DEG);
    for k in 1..=400 {
        let rec = agent.step(&cmd, &w, &v, &mut rng).unwrap();
        let expected = (0.1 * DEG * k as f64).min(30.0 * DEG);
        assert_relative_eq!(rec.reference[1], expected, max_relative = 1e-12);
        assert!(rec.reference[0].abs() < f64::MIN_POSITIVE);
    }
}

/// Σ_δ of one axis at T = 1 ms from the closed form of Van Loan's integral
/// for the double integrator (`docs/errata.md#c4`), §4.1's Σ_d.
fn sigma_delta_1ms() -> DMatrix<f64> {
    let (t, qx, qv) = (1e-3_f64, 0.001, 0.025);
    let axis = [
        qv * t.powi(3) / 3.0 + qx * t,
        qv * t * t / 2.0,
        qv * t * t / 2.0,
        qv * t,
    ];
    let mut s = DMatrix::zeros(4, 4);
    for (o, _) in [(0, ()), (2, ())] {
        s[(o, o)] = axis[0];
        s[(o, o + 1)] = axis[1];
        s[(o + 1, o)] = axis[2];
        s[(o + 1, o + 1)] = axis[3];
    }
    s
}

#[test]
fn process_and_measurement_noise_have_the_given_moments() {
    // From a fixed hover state the noiseless step is deterministic, so
    // (noisy step − noiseless step) is exactly δ in [x, v_x, y, v_y] and zero
    // elsewhere; measurement − position is γ. Monte Carlo with N = 20 000:
    // a mean within 4.5 σ/√N, a covariance entry within
    // 4.5 √((Σ_ii Σ_jj + Σ_ij²)/N) (variance of a Gaussian sample
    // covariance): a false failure has probability below 1e-4 over all
    // 24 + 5 checks.
    let n = 20_000;
    let sigma = sigma_delta_1ms();
    // gust of §4.4, μ_d = [0, 2, 0, 2]: μ_δ = ∫₀ᵀ e^{A τ} dτ μ_d = [T², 2T, T², 2T]
    let mu = DVector::from_vec(vec![1e-6, 2e-3, 1e-6, 2e-3]);
    let w = ProcessNoise::from_covariance(&mu, &sigma).unwrap();
    let sigma_gamma = DMatrix::identity(2, 2) * 0.0011;
    let v = MeasurementNoise::from_covariance(&sigma_gamma).unwrap();
    let start = Agent::hovering(AgentParams::default(), 1.0, -1.0).unwrap();
    let clean = {
        let mut a = start.clone();
        let (w0, v0) = no_noise();
        a.step(
            &Vector2::zeros(),
            &w0,
            &v0,
            &mut ChaCha8Rng::seed_from_u64(0),
        )
        .unwrap();
        *a.state()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut deltas = Vec::with_capacity(n);
    let mut gammas = Vec::with_capacity(n);
    for _ in 0..n {
        let mut a = start.clone();
        let rec = a.step(&Vector2::zeros(), &w, &v, &mut rng).unwrap();
        let diff = rec.state - clean;
        for i in [Z, VZ, PHI, THETA, PSI, WX, WY, WZ] {
            assert!(
                diff[i].abs() < f64::MIN_POSITIVE,
                "noise leaked into entry {i}"
            );
        }
        let d = Vector4::new(diff[X], diff[VX], diff[Y], diff[VY]);
        // the record's δ is what was added (up to the rounding of s + δ − s)
        assert_relative_eq!(d, rec.delta, epsilon = 1e-14);
        deltas.push(d);
        gammas.push(rec.measurement - Vector2::new(rec.state[X], rec.state[Y]));
    }
    let check = |samples: &[nalgebra::DVector<f64>], mean: &DVector<f64>, cov: &DMatrix<f64>| {
        let dim = mean.len();
        let m = samples.iter().fold(DVector::zeros(dim), |a, s| a + s) / n as f64;
        let c = samples.iter().fold(DMatrix::zeros(dim, dim), |a, s| {
            a + (s - &m) * (s - &m).transpose()
        }) / (n as f64 - 1.0);
        for i in 0..dim {
            let tol = 4.5 * (cov[(i, i)] / n as f64).sqrt();
            assert!(
                (m[i] - mean[i]).abs() < tol,
                "mean[{i}] = {} vs {}",
                m[i],
                mean[i]
            );
            for j in 0..=i {
                let sd = ((cov[(i, i)] * cov[(j, j)] + cov[(i, j)].powi(2)) / n as f64).sqrt();
                assert!(
                    (c[(i, j)] - cov[(i, j)]).abs() < 4.5 * sd,
                    "cov[{i},{j}] = {} vs {}",
                    c[(i, j)],
                    cov[(i, j)]
                );
            }
        }
    };
    let to_d = |v: &[f64]| DVector::from_column_slice(v);
    let deltas: Vec<_> = deltas.iter().map(|d| to_d(d.as_slice())).collect();
    let gammas: Vec<_> = gammas.iter().map(|g| to_d(g.as_slice())).collect();
    check(&deltas, &mu, &sigma);
    check(&gammas, &DVector::zeros(2), &sigma_gamma);
}

#[test]
fn same_seed_same_trajectory_other_seed_other_trajectory() {
    let w = ProcessNoise::from_covariance(&DVector::zeros(4), &sigma_delta_1ms()).unwrap();
    let v = MeasurementNoise::from_covariance(&(DMatrix::identity(2, 2) * 0.0011)).unwrap();
    let run = |seed: u64| {
        let mut agent = Agent::hovering(AgentParams::default(), 1.0, 1.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ys = Vec::new();
        for k in 0..2000 {
            let cmd = Vector2::new(5.0 * DEG * (k as f64 * 1e-3).sin(), -3.0 * DEG);
            ys.push(agent.step(&cmd, &w, &v, &mut rng).unwrap().measurement);
        }
        (*agent.state(), ys)
    };
    let (s1, y1) = run(7);
    let (s2, y2) = run(7);
    let bits = |s: &QuadState| s.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&s1), bits(&s2));
    assert!(y1
        .iter()
        .zip(&y2)
        .all(|(a, b)| a[0].to_bits() == b[0].to_bits() && a[1].to_bits() == b[1].to_bits()));
    let (s3, _) = run(8);
    assert!((s1 - s3).amax() > 1e-6, "a different seed changes the run");
}

#[test]
fn a_full_length_noisy_run_is_finite_and_holds_altitude() {
    // §4.4 length (30 000 steps of 1 ms) for one agent, with the gust mean
    // on and a constant command: no error, no NaN, the altitude loop holds
    // z near z_ref (vertical noise is not injected: only [x, v_x, y, v_y]).
    let w = ProcessNoise::from_covariance(
        &DVector::from_vec(vec![1e-6, 2e-3, 1e-6, 2e-3]),
        &sigma_delta_1ms(),
    )
    .unwrap();
    let v = MeasurementNoise::from_covariance(&(DMatrix::identity(2, 2) * 0.0011)).unwrap();
    let mut agent = Agent::hovering(AgentParams::default(), 1.0, -1.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..30_000 {
        agent
            .step(&Vector2::new(-5.0 * DEG, 5.0 * DEG), &w, &v, &mut rng)
            .unwrap();
    }
    assert_eq!(agent.steps(), 30_000);
    assert!(
        (agent.state()[Z] - 5.0).abs() < 1e-6,
        "z = {}",
        agent.state()[Z]
    );
    assert_relative_eq!(agent.state()[PHI], -5.0 * DEG, epsilon = 1e-9);
}

#[test]
fn errors_leave_the_agent_unchanged_and_name_the_problem() {
    let params = AgentParams {
        angle_limit: 89.0 * DEG,
        ..Default::default()
    };
    let mut agent = Agent::hovering(params, 0.0, 0.0).unwrap();
    let (w, v) = no_noise();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let e = agent
        .step(&Vector2::new(f64::NAN, 0.0), &w, &v, &mut rng)
        .unwrap_err();
    assert_eq!(e.to_string(), "angle command[0,0] = NaN is not finite");
    assert_eq!(agent.steps(), 0);
    // an 89° limit on both axes lets the vehicle tilt past the thrust guard
    let cmd = Vector2::new(89.0 * DEG, 89.0 * DEG);
    let err = loop {
        match agent.step(&cmd, &w, &v, &mut rng) {
            Ok(_) => assert!(agent.steps() < 5_000, "the guard never tripped"),
            Err(e) => break e,
        }
    };
    assert!(err.to_string().starts_with("thrust law undefined"), "{err}");
    let before = agent.clone();
    assert!(agent.step(&cmd, &w, &v, &mut rng).is_err());
    assert_eq!(agent, before);
    // a bad initial state
    let mut s = QuadState::zeros();
    s[WY] = f64::INFINITY;
    let e = Agent::new(AgentParams::default(), s, Vector2::zeros()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "state entry 10 = inf is not finite after step 0"
    );
}
