//! Numbers in messages as a person writes them (`0`, `4`, `0.15`, `1e300`,
//! `1.41421e-9`), never a `Debug` dump or an exponent of a round number
//! (`0e0`, `4e0`) or the rounding noise of a computed value
//! (`0.15000000000000002`).

use std::fmt;

/// The most significant digits of a value echoed exactly: a typed value
/// (`1.234`, `86400`) has few, a computed one (`0.15000000000000002`) has
/// up to 17 and is rounded to [`ROUNDED_DIGITS`].
const EXACT_DIGITS: usize = 8;

/// The significant digits a computed value is rounded to.
const ROUNDED_DIGITS: usize = 6;

/// `x` as a person writes it: its shortest round-trip form when it has at
/// most 8 significant digits, else rounded to 6; positional between `1e-4`
/// and `1e6`, with an exponent (`1e300`, `2.5e-5`) outside.
///
/// # Example
/// ```
/// use ccmpc::linalg::Num;
/// let shown: Vec<String> = [0.0, 4.0, 0.15000000000000002, 1.4142135623730953e-9, 1e300, -86400.0]
///     .map(|x| Num(x).to_string())
///     .into();
/// assert_eq!(shown, ["0", "4", "0.15", "1.41421e-9", "1e300", "-86400"]);
/// assert_eq!(Num(f64::NAN).to_string(), "NaN");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if !x.is_finite() {
            return write!(f, "{x}");
        }
        if x == 0.0 {
            return f.write_str("0");
        }
        let exact = shortest(x);
        if significant_digits(&exact) <= EXACT_DIGITS {
            return f.write_str(&exact);
        }
        // Rounded to ROUNDED_DIGITS, then shown by the same rule (it has at
        // most ROUNDED_DIGITS significant digits now).
        let rounded: f64 = format!("{:.*e}", ROUNDED_DIGITS - 1, x)
            .parse()
            .unwrap_or(x);
        f.write_str(&shortest(rounded))
    }
}

/// The shortest round-trip text of `x`, positional for `1e-4 ≤ |x| < 1e6`.
fn shortest(x: f64) -> String {
    let a = x.abs();
    if (1e-4..1e6).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The significant digits of a number's text (its mantissa's digits less
/// the leading zeros).
fn significant_digits(text: &str) -> usize {
    let mantissa = text.split(['e', 'E']).next().unwrap_or(text);
    mantissa
        .chars()
        .filter(char::is_ascii_digit)
        .skip_while(|&c| c == '0')
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    // By hand: what a person writes for each, and that every output reads
    // back within the rounding it claims.
    #[test]
    fn numbers_read_as_a_person_writes_them() {
        for (x, shown) in [
            (0.0, "0"),
            (-0.0, "0"),
            (4.0, "4"),
            (0.15, "0.15"),
            (0.15000000000000002, "0.15"),
            (1.4142135623730953e-9, "1.41421e-9"),
            (1e300, "1e300"),
            (2.5e-5, "2.5e-5"),
            (123456.78, "123456.78"),
            (1234567.0, "1.234567e6"),
            (-3.6, "-3.6"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(Num(x).to_string(), shown, "{x:e}");
            let back: f64 = shown.parse().unwrap();
            assert!(
                back.to_bits() == x.to_bits() || (back - x).abs() <= 5e-6 * x.abs(),
                "{shown} for {x:e}"
            );
        }
    }
}
