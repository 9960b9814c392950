//! Validation of user input and positive-definiteness certificates.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::linalg::Num;
use crate::prec::{PD_MARGIN_FACTOR, SYMMETRY_REL};

/// A malformed numerical input, wrapped by every concern-specific error enum.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum InputError {
    /// An entry is NaN or infinite.
    #[error("{name}[{row},{col}] = {value} is not finite", value = Num(*value))]
    NonFinite {
        /// The symbol of the offending matrix, as in the paper.
        name: String,
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry (0 for a vector).
        col: usize,
        /// The entry itself.
        value: f64,
    },
    /// The dimensions do not match what the equation needs.
    #[error("{name} is {rows}×{cols}, expected {expected_rows}×{expected_cols}")]
    Shape {
        /// The symbol of the offending matrix.
        name: String,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
    },
    /// A matrix without rows where the computation needs some.
    #[error("{name} is {rows}×{cols}: expected {expected}")]
    Empty {
        /// The matrix's name.
        name: String,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
        /// What was expected.
        expected: String,
    },
    /// A matrix that must be square is not.
    #[error("{name} is {rows}×{cols}, expected a square matrix")]
    NotSquare {
        /// The symbol of the offending matrix.
        name: String,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
    },
    /// A matrix that must be symmetric is not.
    #[error(
        "{name} is not symmetric: max |S - Sᵀ| = {asymmetry} exceeds {tolerance} \
         (relative to max(1, max |S|))",
        asymmetry = Num(*asymmetry),
        tolerance = Num(*tolerance)
    )]
    NotSymmetric {
        /// The symbol of the offending matrix.
        name: String,
        /// Largest entry of `|S − Sᵀ|`.
        asymmetry: f64,
        /// The absolute tolerance that was applied.
        tolerance: f64,
    },
    /// A matrix that must be positive definite is not, to the certificate's
    /// margin (see [`cholesky_certificate`]).
    #[error(
        "{name} is not positive definite: smallest eigenvalue {min_eigenvalue}, \
         required > {margin} (= {factor} · dim · ε · ‖S‖₂)",
        min_eigenvalue = Num(*min_eigenvalue),
        margin = Num(*margin),
        factor = Num(PD_MARGIN_FACTOR)
    )]
    NotPositiveDefinite {
        /// The symbol of the offending matrix.
        name: String,
        /// Its smallest eigenvalue as computed.
        min_eigenvalue: f64,
        /// The margin it had to exceed.
        margin: f64,
    },
    /// A quantity computed from one row of finite entries overflowed `f64`.
    #[error(
        "{name} row {row}: {quantity} = {value} overflows f64; expected entries small enough \
         for it to be finite (scale the row and its right-hand side down together)",
        value = Num(*value)
    )]
    Overflow {
        /// The symbol of the matrix whose row it is.
        name: String,
        /// The offending row.
        row: usize,
        /// What overflowed, in the paper's notation.
        quantity: String,
        /// The value computed (infinite or NaN).
        value: f64,
    },
    /// A scalar parameter lies outside its admissible range.
    #[error("{name} = {value} is outside {expected}", value = Num(*value))]
    OutOfRange {
        /// The symbol of the parameter.
        name: String,
        /// The value given.
        value: f64,
        /// The admissible range, in words or interval notation.
        expected: String,
    },
}

/// Checks that a scalar parameter is finite and strictly positive.
///
/// # Errors
/// [`InputError::OutOfRange`] with the expected range `(0, ∞)`.
pub(crate) fn check_positive(name: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InputError::OutOfRange {
            name: name.to_owned(),
            value,
            expected: "(0, ∞)".to_owned(),
        })
    }
}

/// Checks that every entry of `m` is finite.
///
/// # Errors
/// [`InputError::NonFinite`] naming the first offending entry (column-major order).
pub(crate) fn check_finite(name: &str, m: &DMatrix<f64>) -> Result<(), InputError> {
    for c in 0..m.ncols() {
        for r in 0..m.nrows() {
            let v = m[(r, c)];
            if !v.is_finite() {
                return Err(InputError::NonFinite {
                    name: name.to_owned(),
                    row: r,
                    col: c,
                    value: v,
                });
            }
        }
    }
    Ok(())
}

/// Checks that every entry of `v` is finite.
///
/// # Errors
/// [`InputError::NonFinite`] naming the first offending entry.
pub(crate) fn check_finite_vec(name: &str, v: &DVector<f64>) -> Result<(), InputError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(InputError::NonFinite {
            name: name.to_owned(),
            row: i,
            col: 0,
            value: v[i],
        }),
        None => Ok(()),
    }
}

/// Checks that `m` is `rows × cols`.
///
/// # Errors
/// [`InputError::Shape`].
pub(crate) fn check_shape(
    name: &str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
) -> Result<(), InputError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(InputError::Shape {
            name: name.to_owned(),
            rows: m.nrows(),
            cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
        })
    }
}

/// Checks that `v` has `len` entries.
///
/// # Errors
/// [`InputError::Shape`] (a vector is a `len × 1` matrix).
pub(crate) fn check_vec_len(name: &str, v: &DVector<f64>, len: usize) -> Result<(), InputError> {
    if v.len() == len {
        Ok(())
    } else {
        Err(InputError::Shape {
            name: name.to_owned(),
            rows: v.len(),
            cols: 1,
            expected_rows: len,
            expected_cols: 1,
        })
    }
}

/// Checks that `m` is square.
///
/// # Errors
/// [`InputError::NotSquare`].
pub(crate) fn check_square(name: &str, m: &DMatrix<f64>) -> Result<(), InputError> {
    if m.is_square() {
        Ok(())
    } else {
        Err(InputError::NotSquare {
            name: name.to_owned(),
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

/// Checks that the square matrix `m` is symmetric to
/// [`SYMMETRY_REL`] relative to `max(1, max|m|)`.
///
/// # Errors
/// [`InputError::NotSymmetric`], or [`InputError::NotSquare`].
pub(crate) fn check_symmetric(name: &str, m: &DMatrix<f64>) -> Result<(), InputError> {
    check_square(name, m)?;
    let scale = m.amax().max(1.0);
    let tolerance = SYMMETRY_REL * scale;
    let mut asymmetry = 0.0_f64;
    for c in 0..m.ncols() {
        for r in 0..c {
            asymmetry = asymmetry.max((m[(r, c)] - m[(c, r)]).abs());
        }
    }
    if asymmetry <= tolerance {
        Ok(())
    } else {
        Err(InputError::NotSymmetric {
            name: name.to_owned(),
            asymmetry,
            tolerance,
        })
    }
}

/// Returns `(S + Sᵀ) / 2`.
#[must_use]
pub(crate) fn symmetrize(s: &DMatrix<f64>) -> DMatrix<f64> {
    (s + s.transpose()) * 0.5
}

/// Whether two matrices (or vectors) have the same shape and entries to the
/// bit (unlike `==`, `0.0` and `-0.0` differ).
#[must_use]
pub(crate) fn same_bits<R1, C1, S1, R2, C2, S2>(
    a: &nalgebra::Matrix<f64, R1, C1, S1>,
    b: &nalgebra::Matrix<f64, R2, C2, S2>,
) -> bool
where
    R1: nalgebra::Dim,
    C1: nalgebra::Dim,
    R2: nalgebra::Dim,
    C2: nalgebra::Dim,
    S1: nalgebra::RawStorage<f64, R1, C1>,
    S2: nalgebra::RawStorage<f64, R2, C2>,
{
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Proof that a symmetric matrix is positive definite beyond rounding.
#[derive(Debug, Clone)]
pub struct PdCertificate {
    /// Lower-triangular Cholesky factor `L` with `S = L Lᵀ`.
    pub cholesky_factor: DMatrix<f64>,
    /// Smallest eigenvalue of `S`, from the symmetric eigensolver.
    pub min_eigenvalue: f64,
    /// Largest eigenvalue of `S` (its spectral norm).
    pub max_eigenvalue: f64,
    /// The margin `c · dim · ε · ‖S‖₂` that `min_eigenvalue` exceeds.
    pub margin: f64,
}

impl PdCertificate {
    /// Spectral condition number `λ_max / λ_min`.
    #[must_use]
    pub fn condition_number(&self) -> f64 {
        self.max_eigenvalue / self.min_eigenvalue
    }
}

/// Certifies that the symmetric matrix `s` is positive definite.
///
/// The Cholesky factorisation must exist and the symmetric eigensolver's
/// smallest eigenvalue must exceed the rounding margin
///
/// $$ \lambda\_{\min}(S) > c \cdot \dim(S) \cdot \varepsilon \cdot \\|S\\|\_2, $$
///
/// with `c` = [`PD_MARGIN_FACTOR`] (whose docs give the reason) and `ε` the
/// machine epsilon: a matrix singular or indefinite in exact arithmetic fails
/// rather than passing by luck.
///
/// # Errors
/// [`InputError::NonFinite`], [`InputError::NotSquare`],
/// [`InputError::NotSymmetric`] or [`InputError::NotPositiveDefinite`],
/// naming `name`.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// let s = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
/// let cert = ccmpc::linalg::cholesky_certificate("S", &s).unwrap();
/// assert!((cert.min_eigenvalue - 1.0).abs() < 1e-12);
/// let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
/// assert!(ccmpc::linalg::cholesky_certificate("S", &singular).is_err());
/// ```
pub fn cholesky_certificate(name: &str, s: &DMatrix<f64>) -> Result<PdCertificate, InputError> {
    check_finite(name, s)?;
    check_symmetric(name, s)?;
    let s = symmetrize(s);
    let dim = s.nrows();
    let eig = s.clone().symmetric_eigenvalues();
    let min_eigenvalue = eig.min();
    let max_eigenvalue = eig.max();
    let norm = eig.amax();
    let margin = PD_MARGIN_FACTOR * dim as f64 * f64::EPSILON * norm;
    let not_pd = || InputError::NotPositiveDefinite {
        name: name.to_owned(),
        min_eigenvalue,
        margin,
    };
    if dim == 0 || min_eigenvalue <= margin {
        return Err(not_pd());
    }
    let chol = s.cholesky().ok_or_else(not_pd)?;
    Ok(PdCertificate {
        cholesky_factor: chol.l(),
        min_eigenvalue,
        max_eigenvalue,
        margin,
    })
}

/// Spectral radius `ρ(A) = max |λ_i(A)|` of a square matrix, from the real
/// Schur form.
///
/// # Errors
/// [`InputError::NotSquare`] or [`InputError::NonFinite`].
pub fn spectral_radius(name: &str, a: &DMatrix<f64>) -> Result<f64, InputError> {
    check_square(name, a)?;
    check_finite(name, a)?;
    if a.nrows() == 0 {
        return Ok(0.0);
    }
    let eig = a.complex_eigenvalues();
    Ok(eig.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn same_bits_tells_apart_signed_zeros_ulps_and_shapes() {
        // `same_bits` compares shapes first, then every entry's bits: a signed
        // zero or one ulp apart is a difference, a copy is not.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
        assert!(same_bits(&a, &a.clone()));
        let mut b = a.clone();
        b[(1, 0)] = -0.0;
        assert!(a == b, "== treats the zeros as equal");
        assert!(!same_bits(&a, &b));
        let mut c = a.clone();
        c[(1, 1)] = f64::from_bits(2.0_f64.to_bits() + 1);
        assert!(!same_bits(&a, &c));
        let v = DVector::from_vec(vec![1.0, 0.0, 0.0, 2.0]);
        assert!(!same_bits(
            &a,
            &DMatrix::from_column_slice(4, 1, v.as_slice())
        ));
        assert!(same_bits(&v, &v.clone()));
    }

    #[test]
    fn check_finite_names_the_first_non_finite_entry() {
        // `check_finite` names the first non-finite entry in column-major
        // order, and passes a finite matrix.
        let mut m = DMatrix::from_element(3, 2, 1.0);
        assert!(check_finite("M", &m).is_ok());
        m[(2, 1)] = f64::INFINITY;
        m[(1, 0)] = f64::NAN;
        match check_finite("M", &m) {
            Err(InputError::NonFinite {
                name,
                row: 1,
                col: 0,
                value,
            }) => assert!(name == "M" && value.is_nan()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn out_of_range_values_read_short() {
        let e = |value| {
            InputError::OutOfRange {
                name: "x".to_owned(),
                value,
                expected: "[0, 1]".to_owned(),
            }
            .to_string()
        };
        assert_eq!(e(1e300), "x = 1e300 is outside [0, 1]");
        assert_eq!(e(-2.5e-7), "x = -2.5e-7 is outside [0, 1]");
        assert_eq!(e(1.5), "x = 1.5 is outside [0, 1]");
        assert_eq!(e(0.0), "x = 0 is outside [0, 1]");
        assert_eq!(e(f64::NAN), "x = NaN is outside [0, 1]");
    }

    // Computed values read as a person writes them: `0.1 + 0.05` is `0.15`
    // (not `0.15000000000000002`), `√2 · 10⁻⁹` is `1.41421e-9`, a tolerance
    // `1e-10`, the factor `16`, in every linalg message.
    #[test]
    fn linalg_messages_write_computed_and_tiny_numbers_as_a_person_does() {
        let computed = 0.1 + 0.05;
        let tiny = 2f64.sqrt() * 1e-9;
        let out_of_range = InputError::OutOfRange {
            name: "P".to_owned(),
            value: computed,
            expected: "(0.2, 1)".to_owned(),
        };
        assert_eq!(out_of_range.to_string(), "P = 0.15 is outside (0.2, 1)");
        let asymmetric = DMatrix::from_row_slice(2, 2, &[1.0, tiny, 0.0, 1.0]);
        assert_eq!(
            check_symmetric("S", &asymmetric).unwrap_err().to_string(),
            "S is not symmetric: max |S - Sᵀ| = 1.41421e-9 exceeds 1e-10 \
             (relative to max(1, max |S|))"
        );
        // diag(−0.15, 1): ‖S‖₂ = 1, the margin 16 · 2 · ε.
        let indefinite = DMatrix::from_diagonal(&DVector::from_vec(vec![-computed, 1.0]));
        assert_eq!(
            cholesky_certificate("S", &indefinite)
                .unwrap_err()
                .to_string(),
            "S is not positive definite: smallest eigenvalue -0.15, \
             required > 7.10543e-15 (= 16 · dim · ε · ‖S‖₂)"
        );
        let overflow = InputError::Overflow {
            name: "H_W".to_owned(),
            row: 2,
            quantity: "‖h‖₂".to_owned(),
            value: f64::INFINITY,
        };
        assert!(
            overflow
                .to_string()
                .starts_with("H_W row 2: ‖h‖₂ = inf overflows f64;"),
            "{overflow}"
        );
        let residual = crate::linalg::dare::DareError::Residual {
            relative_residual: tiny,
            tolerance: crate::prec::DARE_RESIDUAL_REL,
        };
        assert_eq!(
            residual.to_string(),
            "DARE relative residual 1.41421e-9 exceeds 1e-10"
        );
        let not_stable = crate::linalg::stein::SteinError::NotStable {
            spectral_radius: 0.9 + computed,
            margin: crate::prec::STABILITY_MARGIN,
        };
        assert_eq!(
            not_stable.to_string(),
            "A has spectral radius 1.05, expected < 1 − 1e-9 for the Stein equation"
        );
        let not_converged = crate::linalg::stein::SteinError::NotConverged {
            iterations: 64,
            relative_change: tiny,
        };
        assert_eq!(
            not_converged.to_string(),
            "Smith doubling did not converge in 64 steps (last relative change 1.41421e-9)"
        );
    }

    #[test]
    fn certificate_rejects_indefinite_and_accepts_identity() {
        let s = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let err = cholesky_certificate("S", &s).unwrap_err();
        assert!(matches!(err, InputError::NotPositiveDefinite { .. }));
        assert!(err.to_string().contains("smallest eigenvalue -1"));
        let cert = cholesky_certificate("I", &DMatrix::identity(5, 5)).unwrap();
        assert!((cert.condition_number() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn condition_number_is_the_eigenvalue_ratio() {
        // `λ_max / λ_min` of `R diag(8, 1/2) Rᵀ` for a rotation `R` is 16 by
        // hand (the eigenvalues are those of the diagonal; their product is 4).
        let (c, s) = (0.7_f64.cos(), 0.7_f64.sin());
        let r = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        let d = DMatrix::from_diagonal(&DVector::from_vec(vec![8.0, 0.5]));
        let m = symmetrize(&(&r * d * r.transpose()));
        let cert = cholesky_certificate("S", &m).unwrap();
        assert_relative_eq!(cert.condition_number(), 16.0, max_relative = 1e-13);
    }

    #[test]
    fn the_symmetry_tolerance_scales_with_the_largest_entry() {
        // The asymmetry allowed is `SYMMETRY_REL · max(1, max|m|)`: at entries of
        // order `1e6` half of `1e6 · SYMMETRY_REL` passes and twice it fails; at
        // entries below 1 the floor `SYMMETRY_REL` applies.
        let with_asymmetry = |scale: f64, asymmetry: f64| {
            DMatrix::from_row_slice(
                2,
                2,
                &[scale, 0.25 * scale + asymmetry, 0.25 * scale, scale],
            )
        };
        for (scale, allowed) in [(1e6, 1e6 * SYMMETRY_REL), (1e-6, SYMMETRY_REL)] {
            assert!(check_symmetric("m", &with_asymmetry(scale, 0.5 * allowed)).is_ok());
            match check_symmetric("m", &with_asymmetry(scale, 2.0 * allowed)) {
                Err(InputError::NotSymmetric { tolerance, .. }) => {
                    assert_relative_eq!(tolerance, allowed, max_relative = 1e-15);
                }
                other => panic!("scale {scale}: {other:?}"),
            }
        }
    }

    #[test]
    fn certificate_rejects_rounding_level_eigenvalue() {
        // diag(1, 1e-17): Cholesky succeeds, but 1e-17 is below the margin
        // 16 · 2 · 2.2e-16 ≈ 7e-15, so positivity is not certified.
        let s = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1e-17]));
        assert!(s.clone().cholesky().is_some());
        assert!(cholesky_certificate("S", &s).is_err());
    }

    #[test]
    fn symmetry_and_shape_errors_name_the_matrix() {
        let s = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        let msg = check_symmetric("Sigma_d", &s).unwrap_err().to_string();
        assert!(msg.starts_with("Sigma_d is not symmetric"), "{msg}");
        let msg = check_shape("B", &s, 2, 3).unwrap_err().to_string();
        assert_eq!(msg, "B is 2×2, expected 2×3");
        let mut v = DVector::zeros(3);
        v[1] = f64::NAN;
        let msg = check_finite_vec("mu_d", &v).unwrap_err().to_string();
        assert_eq!(msg, "mu_d[1,0] = NaN is not finite");
    }

    #[test]
    fn spectral_radius_of_rotation_and_jordan_block() {
        let (c, s) = (0.3_f64.cos(), 0.3_f64.sin());
        let r = DMatrix::from_row_slice(2, 2, &[0.5 * c, -0.5 * s, 0.5 * s, 0.5 * c]);
        assert!((spectral_radius("R", &r).unwrap() - 0.5).abs() < 1e-14);
        let j = DMatrix::from_row_slice(2, 2, &[0.9, 1.0, 0.0, 0.9]);
        assert!((spectral_radius("J", &j).unwrap() - 0.9).abs() < 1e-7);
    }
}
