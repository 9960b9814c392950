//! Eq. (9): the block lower-triangular Toeplitz matrices of the predictions.
//!
//! $$ G\_u = \begin{bmatrix} B & 0 & \cdots & 0 \\\\ AB & B & \ddots & \vdots \\\\
//!    \vdots & & \ddots & 0 \\\\ A^{N\_p-1} B & \cdots & AB & B \end{bmatrix}, \qquad
//!    F = \begin{bmatrix} A \\\\ A^2 \\\\ \vdots \\\\ A^{N\_p} \end{bmatrix} $$
//!
//! Block `(l, j)` (counted from 1) is `A^{l−j} B` for `j ≤ l`, zero above
//! the diagonal: `u(k+j−1)` reaches `x(k+l)` through `l − j` transitions.

use nalgebra::DMatrix;

use crate::linalg::{check_finite, check_shape, check_square, InputError};

/// The longest prediction horizon the crate builds, steps. It protects the
/// memory: the predictions' matrices grow as `N_p²` (for the §4 model
/// `Σ_Ξ` alone is `6 N_p × 6 N_p`, 288 MB at 1000 steps, and its
/// factorisation needs as much again), and a typed exponent would
/// otherwise abort the process in the allocator. The paper's horizon is
/// 10; the longest one a test builds is 100.
pub const MAX_HORIZON: usize = 1000;

/// Checks `1 ≤ N_p ≤ MAX_HORIZON`, before anything is sized by it.
pub(crate) fn check_horizon(N_p: usize) -> Result<(), InputError> {
    if (1..=MAX_HORIZON).contains(&N_p) {
        Ok(())
    } else {
        Err(InputError::OutOfRange {
            name: "N_p".to_owned(),
            value: N_p as f64,
            expected: format!("a prediction horizon of at least 1 and at most {MAX_HORIZON} steps"),
        })
    }
}

/// Builds the stacked powers `[A; A²; …; A^{N_p}]` (`n N_p × n`): `F` of (7),
/// or `F_ε` of (8) with `A → A_L`.
///
/// # Errors
/// [`InputError`] if `A` is not square or not finite, or `N_p = 0`.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// let a = DMatrix::from_row_slice(1, 1, &[2.0]);
/// let f = ccmpc::eq09_block_toeplitz::stacked_powers(&a, 3).unwrap();
/// assert_eq!(f.as_slice(), &[2.0, 4.0, 8.0]);
/// ```
pub fn stacked_powers(A: &DMatrix<f64>, N_p: usize) -> Result<DMatrix<f64>, InputError> {
    check_square("A", A)?;
    check_finite("A", A)?;
    check_horizon(N_p)?;
    let n = A.nrows();
    let mut F = DMatrix::zeros(n * N_p, n);
    let mut power = A.clone();
    for l in 0..N_p {
        if l > 0 {
            power = A * &power;
        }
        F.view_mut((l * n, 0), (n, n)).copy_from(&power);
    }
    Ok(F)
}

/// Builds the block lower-triangular Toeplitz matrix (9) (`n N_p × m N_p`),
/// and by the substitutions of §3.1 `G_ε` (`B → L C`), `G_γ` (`B → L`),
/// `G_δ^ε` (`A → A_L`, `B → I_n`) and `G_γ^ε` (`A → A_L`, `B → L`).
///
/// # Errors
/// [`InputError`] if `A` is not square, `B` has not `n` rows, an entry is
/// not finite, or `N_p = 0`.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// let a = DMatrix::from_row_slice(1, 1, &[2.0]);
/// let b = DMatrix::from_row_slice(1, 1, &[1.0]);
/// let g = ccmpc::eq09_block_toeplitz::block_toeplitz(&a, &b, 3).unwrap();
/// // [[1,0,0],[2,1,0],[4,2,1]]
/// assert_eq!(g, DMatrix::from_row_slice(3, 3, &[1., 0., 0., 2., 1., 0., 4., 2., 1.]));
/// ```
pub fn block_toeplitz(
    A: &DMatrix<f64>,
    B: &DMatrix<f64>,
    N_p: usize,
) -> Result<DMatrix<f64>, InputError> {
    check_square("A", A)?;
    check_finite("A", A)?;
    check_shape("B", B, A.nrows(), B.ncols())?;
    check_finite("B", B)?;
    check_horizon(N_p)?;
    let (n, m) = (A.nrows(), B.ncols());
    // Column of blocks [B; AB; …; A^{N_p−1} B], then shifted copies.
    let mut first = DMatrix::zeros(n * N_p, m);
    let mut block = B.clone();
    for l in 0..N_p {
        if l > 0 {
            block = A * &block;
        }
        first.view_mut((l * n, 0), (n, m)).copy_from(&block);
    }
    let mut G = DMatrix::zeros(n * N_p, m * N_p);
    for j in 0..N_p {
        let rows = n * (N_p - j);
        G.view_mut((j * n, j * m), (rows, m))
            .copy_from(&first.view((0, 0), (rows, m)));
    }
    Ok(G)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    // Block (l, j), 1-indexed, of a block matrix with `r × c` blocks.
    fn block(g: &DMatrix<f64>, l: usize, j: usize, r: usize, c: usize) -> DMatrix<f64> {
        g.view(((l - 1) * r, (j - 1) * c), (r, c)).into_owned()
    }

    #[test]
    fn every_block_is_the_right_power_and_the_upper_part_is_zero() {
        // A non-commuting, non-symmetric pair catches transposed blocks and
        // AB versus BA mistakes; N_p = 4 catches an off-by-one in the power.
        let a = DMatrix::from_row_slice(2, 2, &[0.9, 0.3, -0.2, 1.1]);
        let b = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 2.0, -1.0, 0.5, 0.0]);
        let n_p = 4;
        let g = block_toeplitz(&a, &b, n_p).unwrap();
        assert_eq!(g.shape(), (8, 12));
        for l in 1..=n_p {
            for j in 1..=n_p {
                let expected = if j <= l {
                    a.pow((l - j) as u32) * &b
                } else {
                    DMatrix::zeros(2, 3)
                };
                assert_relative_eq!(block(&g, l, j, 2, 3), expected, epsilon = 1e-14);
            }
        }
        let f = stacked_powers(&a, n_p).unwrap();
        for l in 1..=n_p {
            assert_relative_eq!(block(&f, l, 1, 2, 2), a.pow(l as u32), epsilon = 1e-14);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = DMatrix::<f64>::identity(2, 2);
        let b = DMatrix::<f64>::zeros(3, 1);
        assert_eq!(
            block_toeplitz(&a, &b, 2).unwrap_err().to_string(),
            "B is 3×1, expected 2×1"
        );
        assert!(stacked_powers(&a, 0)
            .unwrap_err()
            .to_string()
            .contains("N_p = 0 is outside"));
        let mut a_nan = a.clone();
        a_nan[(1, 0)] = f64::INFINITY;
        assert!(stacked_powers(&a_nan, 2).is_err());
    }
}
