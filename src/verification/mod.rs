//! Eqs. (10b), (13) and (17) under Monte Carlo: how often the chance
//! constraints hold, and the statistics that judge a measured frequency.
//!
//! The controller replaces (10b) by the rows (12) tightened with (17), which
//! holds for every `Ξ` in the ellipsoid `{Y ≤ α}` of (13), so with
//! probability at least `P` (Gavilan et al., 2012):
//!
//! $$ \mathbb P\big(b \le -M \Xi\big) \ge \mathbb P(Y \le \alpha) = P, \qquad
//!    Y = (\Xi - \mu_\Xi)^\top \Sigma_\Xi^{-1} (\Xi - \mu_\Xi) \sim \chi^2\big((n+p)N_p\big). $$
//!
//! * [`Gaussian`]: seeded draws of `N(μ, Σ)`, the statistic `Y` of (13);
//! * [`BinomialCount`]: the exact one-sided binomial p-value of "the
//!   coverage is at least `P`", Clopper–Pearson bounds;
//! * [`ks_statistic`], [`dkw_critical_value`], [`chi_squared_fit`]: the
//!   Kolmogorov–Smirnov test at the Dvoretzky–Kiefer–Wolfowitz–Massart
//!   critical value, a false-alarm bound at every sample size;
//! * [`row_miss_probabilities`], [`joint_coverage_bounds`],
//!   [`quantile_bound`]: exact per-row miss probabilities, Fréchet bounds on
//!   the joint coverage, the bounds (17) is compared with;
//! * [`joint_coverage`]: the Monte Carlo frequency of `b ≤ −M Ξ`, every row
//!   at once;
//! * [`PlanReplay`]: a plan `U*` replayed open loop through (4)–(5), counting
//!   how often every `x̂(k+l)` (and true `x(k+l)`) stays in the cell.
//!
//! `docs/verification.md` lists what the tests check with these and the
//! long runs' results.

mod coverage;
mod replay;
mod statistics;

pub use coverage::{
    joint_coverage, joint_coverage_bounds, quantile_bound, row_miss_probabilities, CoverageBounds,
    JointCoverage,
};
pub use replay::{PlanCoverage, PlanReplay, ReplayInput};
pub use statistics::{
    chi_squared_fit, dkw_critical_value, ks_statistic, BinomialCount, Gaussian, GoodnessOfFit,
};

use thiserror::Error;

use crate::linalg::InputError;

/// Why a verification quantity could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum VerificationError {
    /// Malformed data, a covariance not certified positive definite, or a
    /// scalar out of range.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A statistic was asked of an empty sample.
    #[error("{what} needs at least one sample, got 0")]
    NoSamples {
        /// What was asked.
        what: String,
    },
    /// A count with more hits than trials.
    #[error("a binomial count has {hits} hits out of {trials} trials, expected hits ≤ trials")]
    BadCount {
        /// Hits.
        hits: u64,
        /// Trials.
        trials: u64,
    },
}

fn check_open_unit(name: &str, value: f64) -> Result<(), InputError> {
    if value > 0.0 && value < 1.0 {
        Ok(())
    } else {
        Err(InputError::OutOfRange {
            name: name.to_owned(),
            value,
            expected: "(0, 1)".to_owned(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn binomial_p_values_match_hand_sums() {
        // 2 misses in 5 trials at P = 0.5: P(Bin(5, ½) ≥ 2) = 1 − (1 + 5)/32
        // = 26/32 (by hand); hits ≥ 3 at P = ½: (10 + 5 + 1)/32.
        let c = BinomialCount::new(3, 5).unwrap();
        assert_relative_eq!(
            c.p_value_at_least(0.5).unwrap(),
            26.0 / 32.0,
            max_relative = 1e-12
        );
        assert_relative_eq!(
            c.p_value_at_most(0.5).unwrap(),
            16.0 / 32.0,
            max_relative = 1e-12
        );
        // 1 miss in 4 trials at P = 0.9: 1 − 0.9⁴.
        let c = BinomialCount::new(3, 4).unwrap();
        assert_relative_eq!(
            c.p_value_at_least(0.9).unwrap(),
            1.0 - 0.9_f64.powi(4),
            max_relative = 1e-12
        );
    }

    #[test]
    fn clopper_pearson_bounds_invert_the_tails() {
        // For k = 1 of N: P(Bin(N, p) ≥ 1) = 1 − (1 − p)^N, so the lower bound
        // at confidence c is 1 − c^{1/N}; for k = 0 the upper bound is
        // 1 − (1 − c)^{1/N} (closed forms).
        let c = BinomialCount::new(1, 50).unwrap();
        assert_relative_eq!(
            c.clopper_pearson_lower(0.95).unwrap(),
            1.0 - 0.95_f64.powf(1.0 / 50.0),
            max_relative = 1e-10
        );
        let c = BinomialCount::new(0, 50).unwrap();
        assert_relative_eq!(
            c.clopper_pearson_upper(0.95).unwrap(),
            1.0 - 0.05_f64.powf(1.0 / 50.0),
            max_relative = 1e-10
        );
        assert!(c.clopper_pearson_lower(0.95).unwrap().abs() < 1e-300);
    }

    #[test]
    fn bad_counts_and_levels_are_named_errors() {
        assert_eq!(
            BinomialCount::new(3, 2).unwrap_err().to_string(),
            "a binomial count has 3 hits out of 2 trials, expected hits ≤ trials"
        );
        let c = BinomialCount::default();
        assert_eq!(
            c.p_value_at_least(0.9).unwrap_err().to_string(),
            "a binomial test needs at least one sample, got 0"
        );
        let c = BinomialCount::new(1, 2).unwrap();
        assert_eq!(
            c.p_value_at_least(1.0).unwrap_err().to_string(),
            "P = 1 is outside (0, 1)"
        );
        assert!(ks_statistic(&[], |x| x).is_err());
        assert!(chi_squared_fit(&[1.0], 0, 0.01).is_err());
        assert!(dkw_critical_value(10, 0.0).is_err());
    }

    #[test]
    fn ks_statistic_of_a_uniform_grid() {
        // The points (i − ½)/N of [0, 1] have D = 1/(2N) against U(0, 1).
        let x: Vec<f64> = (0..100).map(|i| (i as f64 + 0.5) / 100.0).collect();
        assert_relative_eq!(
            ks_statistic(&x, |v| v).unwrap(),
            0.005,
            max_relative = 1e-12
        );
    }

    #[test]
    fn gaussian_tail_matches_the_mills_series() {
        // 1 − Φ(z) = φ(z)/z · (1 − 1/z² + 3/z⁴ − 15/z⁶ + …): at z = √α ≈ 9.98
        // the truncation after 3/z⁴ is below 15/z⁶ ≈ 1.5e-5 relative.
        let z = 99.607_233_069_849_38_f64.sqrt();
        let M = DMatrix::identity(1, 1);
        let b = DVector::from_vec(vec![-z]);
        let miss = row_miss_probabilities(&M, &M, &DVector::zeros(1), &b).unwrap();
        let phi = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let mills = phi / z * (1.0 - 1.0 / (z * z) + 3.0 / z.powi(4));
        assert_relative_eq!(miss[0], mills, max_relative = 2e-5);
    }
}
