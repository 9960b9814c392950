//! Eq. (13): the chi-squared level `α` of the disturbance ellipsoid.
//!
//! $$ Y\_i(k) = (\Xi\_i(k) - \mu\_\Xi(k))^\top \Sigma\_\Xi^{-1}(k)\\,(\Xi\_i(k) - \mu\_\Xi(k))
//!    \sim \chi^2((n+p)N\_p), \qquad \mathbb P\big(\chi^2((n+p)N\_p) \le \alpha\big) = P $$
//!
//! For the §4 data (60 degrees of freedom) and `P = 0.999`,
//! `α = 99.6072330…`; the paper prints `99.607`.

use statrs::distribution::{ChiSquared, Continuous, ContinuousCDF};
use thiserror::Error;

use crate::linalg::Num;

/// Invalid data for the chance level.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ChanceError {
    /// `P` is not strictly between 0 and 1.
    #[error(
        "P = {P} is outside (0, 1): the chance level must be a probability strictly between 0 and 1",
        P = Num(*P)
    )]
    ProbabilityOutOfRange {
        /// The value given.
        P: f64,
    },
    /// Zero degrees of freedom.
    #[error("the chi-squared law needs at least one degree of freedom, got 0")]
    ZeroDegreesOfFreedom,
}

/// Degrees of freedom of (13): the size `(n + p) N_p` of `Ξ`.
#[must_use]
pub const fn degrees_of_freedom(n: usize, p: usize, N_p: usize) -> usize {
    (n + p) * N_p
}

/// Whether Newton runs on the lower tail, the smaller one. At `P = ½` both
/// are exact, so `<` and `≤` agree (a mutant excluded in `.cargo/mutants.toml`).
fn lower_tail(P: f64) -> bool {
    P < 0.5
}

/// Computes the level `α` with `P(χ²(dof) ≤ α) = P`, the quantile of (13).
///
/// statrs' `inverse_cdf` (about `1e-11` relative), refined by Newton on the
/// smaller tail: `1e-15 … 1e-14` relative against mpmath, from `P = 10⁻¹⁵`
/// to `0.999`.
///
/// # Errors
/// [`ChanceError::ProbabilityOutOfRange`] unless `0 < P < 1` (NaN
/// included), [`ChanceError::ZeroDegreesOfFreedom`] for `dof = 0`.
///
/// # Example
/// ```
/// let alpha = ccmpc::eq13_chi_squared::alpha(60, 0.999).unwrap();
/// assert!((alpha - 99.607).abs() < 1e-3); // the value printed in §4.2
/// assert!(ccmpc::eq13_chi_squared::alpha(60, 1.0).is_err());
/// ```
pub fn alpha(dof: usize, P: f64) -> Result<f64, ChanceError> {
    if !(P > 0.0 && P < 1.0) {
        return Err(ChanceError::ProbabilityOutOfRange { P });
    }
    if dof == 0 {
        return Err(ChanceError::ZeroDegreesOfFreedom);
    }
    let law = ChiSquared::new(dof as f64).map_err(|_| ChanceError::ZeroDegreesOfFreedom)?;
    let mut x = law.inverse_cdf(P);
    // Newton on the smaller tail: g(x) = cdf(x) − P or (1 − P) − sf(x),
    // g'(x) = pdf(x). 1 − P is exact in f64 for P ≥ ½ (Sterbenz).
    for _ in 0..8 {
        let g = if lower_tail(P) {
            law.cdf(x) - P
        } else {
            (1.0 - P) - law.sf(x)
        };
        let step = g / law.pdf(x);
        if !step.is_finite() {
            break;
        }
        x -= step;
        if step.abs() <= 4.0 * f64::EPSILON * x.abs() {
            break;
        }
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn two_degrees_of_freedom_has_the_closed_form() {
        // χ²(2) is the exponential law of mean 2: P(Y ≤ α) = 1 − e^{−α/2},
        // hence α = −2 ln(1 − P).
        for &p in &[1e-6_f64, 0.1, 0.5, 0.9, 0.99, 0.999, 0.999_999] {
            let expected = -2.0 * (-p).ln_1p();
            assert_relative_eq!(alpha(2, p).unwrap(), expected, max_relative = 1e-12);
        }
    }

    #[test]
    fn quantiles_match_mpmath() {
        // Reference values: mpmath 1.3.0 at 50 digits,
        // findroot(gammainc(k/2, 0, a/2, regularized=True) − P), an
        // independent series/continued-fraction implementation.
        let cases = [
            (1, 0.95, 3.841_458_820_694_126),
            (10, 0.99, 23.209_251_158_954_36),
            (60, 0.999, 99.607_233_069_849_38),
            (120, 0.999, 173.617_436_456_160_15),
            (200, 0.9999, 283.060_253_824_241_5),
        ];
        for (k, p, expected) in cases {
            assert_relative_eq!(alpha(k, p).unwrap(), expected, max_relative = 1e-12);
        }
    }

    #[test]
    fn quantiles_are_exact_to_the_accuracy_of_the_cdf_on_both_tails() {
        // Reference values: mpmath 1.3.0 at 60 digits, bisection (400
        // halvings) on gammainc(k/2, 0, a/2, regularized=True) − P with P
        // the f64 given (not its decimal), rounded to f64. Asked to 5e-14
        // relative: the accuracy of statrs' cdf and sf (measured errors
        // 1e-15 … 1e-14 here), which statrs' own quantile (about 1e-11)
        // does not reach. Levels far in the lower tail tell the tail
        // switch apart (1 − P loses the digits of P: at P = 1e-12 the
        // upper tail is off by 4e-6), and χ²(3) at 1e-15, where statrs'
        // starting point needs several Newton steps, tells a stopping test
        // that stops after the first one.
        let cases = [
            (60, 1e-6, 21.421_717_301_517_69),
            (60, 1e-12, 11.545_987_640_581_318),
            (10, 1e-9, 0.083_152_274_485_530_96),
            (3, 1e-15, 2.417_987_931_141_638e-10),
            (60, 0.5, 59.334_666_276_442_46),
            (60, 0.999, 99.607_233_069_849_37),
        ];
        for (k, p, expected) in cases {
            let a = alpha(k, p).unwrap();
            assert_relative_eq!(a, expected, max_relative = 5e-14);
        }
    }

    #[test]
    fn invalid_levels_are_errors_that_name_the_value() {
        for p in [0.0, 1.0, -0.5, 1.5, f64::NAN] {
            assert!(matches!(
                alpha(60, p),
                Err(ChanceError::ProbabilityOutOfRange { .. })
            ));
        }
        assert_eq!(
            alpha(60, 1.0).unwrap_err().to_string(),
            "P = 1 is outside (0, 1): the chance level must be a probability strictly between 0 and 1"
        );
        assert_eq!(alpha(0, 0.5), Err(ChanceError::ZeroDegreesOfFreedom));
        assert_eq!(degrees_of_freedom(4, 2, 10), 60);
    }
}
