//! Helpers shared by the theorem-level tests: seeded random matrices,
//! Monte Carlo utilities and the configuration of property tests and
//! snapshots here; random geometry in [`geometry`]; the §4 setup, cells and
//! controller inputs in [`section4`]; brute-force draws of `Ξ` in [`xi`];
//! QPs and their references in [`qp`], and those of the soft constraints in
//! [`soft`].
//! Nothing in this file calls the code under test.

pub mod geometry;
pub mod qp;
pub mod section4;
pub mod soft;
pub mod xi;

use nalgebra::{DMatrix, DVector};
use proptest::test_runner::{Config as ProptestConfig, FileFailurePersistence, RngSeed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The smallest eigenvalue of a symmetric matrix.
pub fn lmin(s: &DMatrix<f64>) -> f64 {
    s.clone().symmetric_eigenvalues().min()
}

/// The largest eigenvalue of a symmetric matrix.
pub fn lmax(s: &DMatrix<f64>) -> f64 {
    s.clone().symmetric_eigenvalues().max()
}

/// A seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A matrix of independent standard normal entries.
pub fn gaussian_matrix(rng: &mut impl Rng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.sample(StandardNormal))
}

/// A vector of independent standard normal entries.
pub fn gaussian_vector(rng: &mut impl Rng, n: usize) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.sample(StandardNormal))
}

/// A random symmetric positive-definite matrix `W Wᵀ / d + floor · I`.
pub fn random_spd(rng: &mut impl Rng, d: usize, floor: f64) -> DMatrix<f64> {
    let w = gaussian_matrix(rng, d, d);
    let s = &w * w.transpose() / d as f64 + DMatrix::identity(d, d) * floor;
    (&s + s.transpose()) * 0.5
}

/// A random matrix scaled to spectral radius `rho` (strictly stable for
/// `rho < 1`).
pub fn random_stable(rng: &mut impl Rng, n: usize, rho: f64) -> DMatrix<f64> {
    let a = gaussian_matrix(rng, n, n);
    let r = a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    a * (rho / r)
}

/// A draw of `N(mu, L Lᵀ)` given the lower Cholesky factor `L`.
pub fn draw(rng: &mut impl Rng, mu: &DVector<f64>, chol: &DMatrix<f64>) -> DVector<f64> {
    mu + chol * gaussian_vector(rng, mu.len())
}

/// Lower Cholesky factor of a symmetric positive-definite matrix.
pub fn chol(s: &DMatrix<f64>) -> DMatrix<f64> {
    s.clone().cholesky().expect("test matrix is SPD").l()
}

/// Sample mean and (unbiased) sample covariance of the columns of `samples`.
pub fn sample_moments(samples: &[DVector<f64>]) -> (DVector<f64>, DMatrix<f64>) {
    let d = samples[0].len();
    let n = samples.len() as f64;
    let mut mean = DVector::zeros(d);
    for s in samples {
        mean += s;
    }
    mean /= n;
    let mut cov = DMatrix::zeros(d, d);
    for s in samples {
        let c = s - &mean;
        cov += &c * c.transpose();
    }
    (mean, cov / (n - 1.0))
}

/// Largest standardised deviation of a sample covariance from the true one:
/// `max_ij |Ŝ_ij − S_ij| / se_ij`, with the Gaussian standard error
/// `se_ij = √((S_ii S_jj + S_ij²) / N)` (Anderson, *An Introduction to
/// Multivariate Statistical Analysis*, 3rd ed., Thm. 3.4.4).
pub fn max_covariance_z(sample: &DMatrix<f64>, truth: &DMatrix<f64>, n: usize) -> f64 {
    let mut z = 0.0_f64;
    for i in 0..truth.nrows() {
        for j in 0..truth.ncols() {
            let se = ((truth[(i, i)] * truth[(j, j)] + truth[(i, j)].powi(2)) / n as f64).sqrt();
            z = z.max((sample[(i, j)] - truth[(i, j)]).abs() / se);
        }
    }
    z
}

/// A random continuous-time system `(A_C, B_C, C)` with `n` states, `m`
/// inputs and `p` outputs: independent standard normal entries, `A_C`
/// scaled by `1/√n` so that its eigenvalues lie in a disc of radius about
/// one (Girko's circular law), whatever `n`. Controllability and
/// observability hold with probability one; the caller checks them (the
/// crate's constructor refuses the rare draw that fails).
pub fn random_system(
    rng: &mut impl Rng,
    n: usize,
    m: usize,
    p: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let A_C = gaussian_matrix(rng, n, n) / (n as f64).sqrt();
    let B_C = gaussian_matrix(rng, n, m);
    let C = gaussian_matrix(rng, p, n);
    (A_C, B_C, C)
}

/// The spectral norm `‖X‖₂`, the largest singular value.
pub fn spectral_norm(x: &DMatrix<f64>) -> f64 {
    x.singular_values().max()
}

/// The configuration of every property test of this target: `cases` cases
/// from the fixed seed `seed`, and failing cases kept in, and replayed
/// first from, `proofs_tests/<file>.proptest-regressions` beside the test's
/// source file. (`WithSource` names that file; proptest's default,
/// `SourceParallel`, would look in a `proptest-regressions/` directory
/// beside `proofs_tests/`, because `main.rs` is in `proofs_tests/`.)
pub fn proptest_config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

/// insta's settings for the snapshots in `golden/`: the path is relative to
/// the asserting file in `proofs_tests/`, and the snapshot names carry no
/// module prefix.
pub fn golden() -> insta::Settings {
    let mut s = insta::Settings::clone_current();
    s.set_snapshot_path("../golden");
    s.set_prepend_module_to_snapshot(false);
    s
}

/// A scenario that trips the quadrotor's tilt guard within a second: the
/// vehicles may tilt up to 88° and the controller asks for up to 87° to
/// hold a gust of 30 m/s per control step from t = 0.
pub fn tilting() -> ccmpc::experiment::Scenario {
    let mut s = ccmpc::experiment::Scenario::default();
    s.timing.duration = 2.0;
    s.quadrotor.angle_limit = 88f64.to_radians();
    s.controller.u_max_deg = 87.0;
    s.gust.start = 0.0;
    s.gust.end = 2.0;
    s.gust.mu_d = vec![0.0, 30.0, 0.0, 30.0];
    s
}
