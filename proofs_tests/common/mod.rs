//! Helpers shared by the theorem-level tests: seeded random matrices and
//! Monte Carlo utilities. Nothing here calls the code under test.
#![allow(dead_code, non_snake_case)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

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

/// `‖X‖₂ ≤ √(‖X‖₁ ‖X‖_∞)` (Hölder; Higham, *Accuracy and Stability*, 2nd
/// ed., §6.3): an upper bound on the spectral norm from the largest
/// absolute column and row sums, without an SVD.
pub fn spectral_norm_upper(x: &DMatrix<f64>) -> f64 {
    let one = (0..x.ncols())
        .map(|j| x.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let inf = (0..x.nrows())
        .map(|i| x.row(i).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    (one * inf).sqrt()
}

/// The spectral norm `‖X‖₂`, the largest singular value.
pub fn spectral_norm(x: &DMatrix<f64>) -> f64 {
    x.singular_values().max()
}
