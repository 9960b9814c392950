//! Eq. (10): the chance-constrained MPC problem as QP data, and the input set (10c).
//!
//! $$ \min\_{U\_i(k)} J(k) \quad \text{s.t.} \quad
//!    \hat x\_i(k+l) \in \mathbb V\_{i,x}(k),\ l \in \overline{1, N\_p}, \quad
//!    U\_i(k) \in \mathbb U\_i $$
//!
//! with `J` the condensed cost (11), (10b) replaced by the tightened (12)
//! with the bound (17), and `𝕌_i = {U : |U| ≤ U_max}` element-wise (printed
//! `‖u‖`; §4.2's `±30°` per angle, `docs/errata.md#e12`).

use nalgebra::{DMatrix, DVector};

use crate::linalg::{check_finite_vec, check_shape, check_vec_len, InputError};
use crate::qp::DenseQp;

/// The input set (10c), `|U_j| ≤ (U_max)_j` for every entry of `U ∈ ℝ^{m N_p}`.
#[derive(Debug, Clone, PartialEq)]
pub struct InputSet {
    U_max: DVector<f64>,
}

impl InputSet {
    /// Creates the set with bound `U_max ∈ ℝ^{m N_p}`.
    ///
    /// # Errors
    /// [`InputError::OutOfRange`] naming the first entry that is not
    /// positive and finite.
    pub fn new(U_max: DVector<f64>) -> Result<Self, InputError> {
        if let Some(j) = U_max.iter().position(|v| !(*v > 0.0 && v.is_finite())) {
            return Err(InputError::OutOfRange {
                name: format!("U_max[{j}]"),
                value: U_max[j],
                expected: "(0, ∞): every input bound must be positive and finite".to_owned(),
            });
        }
        Ok(Self { U_max })
    }

    /// Creates the set `U_max = 1_{N_p} ⊗ u_max` (§4.2: `u_max = (π/6, π/6)`).
    ///
    /// # Errors
    /// As [`InputSet::new`], and [`InputError::OutOfRange`] if `N_p = 0`.
    pub fn uniform(u_max: &DVector<f64>, N_p: usize) -> Result<Self, InputError> {
        crate::eq09_block_toeplitz::check_horizon(N_p)?;
        let m = u_max.len();
        Self::new(DVector::from_fn(m * N_p, |j, _| u_max[j % m]))
    }

    /// The bound `U_max`.
    #[must_use]
    pub fn U_max(&self) -> &DVector<f64> {
        &self.U_max
    }

    /// `true` if `|U| ≤ U_max + tol` element-wise.
    #[must_use]
    pub fn contains(&self, U: &DVector<f64>, tol: f64) -> bool {
        U.len() == self.U_max.len()
            && U.iter()
                .zip(self.U_max.iter())
                .all(|(u, b)| u.abs() <= b + tol)
    }

    /// Clips `U` element-wise to the set.
    #[must_use]
    pub fn clip(&self, U: &DVector<f64>) -> DVector<f64> {
        U.zip_map(&self.U_max, |u, b| u.clamp(-b, b))
    }
}

/// The objective point `(x⁰, u⁰)` of §2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectivePoint {
    /// The objective state `x⁰ ∈ ℝ^n`.
    pub x0: DVector<f64>,
    /// The objective input `u⁰ ∈ ℝ^m` (zero in the paper).
    pub u0: DVector<f64>,
}

impl ObjectivePoint {
    /// `X⁰ = 1_{N_p} ⊗ x⁰`.
    #[must_use]
    pub fn X0(&self, N_p: usize) -> DVector<f64> {
        let n = self.x0.len();
        DVector::from_fn(n * N_p, |i, _| self.x0[i % n])
    }

    /// `U⁰ = 1_{N_p} ⊗ u⁰`, or `None` when `u⁰ = 0`.
    #[must_use]
    pub fn U0(&self, N_p: usize) -> Option<DVector<f64>> {
        if self.u0.iter().all(|v| *v == 0.0) {
            return None;
        }
        let m = self.u0.len();
        Some(DVector::from_fn(m * N_p, |i, _| self.u0[i % m]))
    }

    /// Computes `x⁰ − (A x⁰ + B u⁰ + μ_δ)`, zero at an equilibrium (§2.2:
    /// `x⁰ = A x⁰ + B u⁰`; `μ_δ`: `docs/errata.md#e10`).
    ///
    /// # Errors
    /// [`InputError::Shape`] on mismatched dimensions.
    pub fn equilibrium_residual(
        &self,
        A: &DMatrix<f64>,
        B: &DMatrix<f64>,
        mu_delta: &DVector<f64>,
    ) -> Result<DVector<f64>, InputError> {
        let n = self.x0.len();
        check_shape("A", A, n, n)?;
        check_shape("B", B, n, self.u0.len())?;
        check_vec_len("mu_delta", mu_delta, n)?;
        Ok(&self.x0 - (A * &self.x0 + B * &self.u0 + mu_delta))
    }
}

/// Assembles (10) as the QP `min ½ Uᵀ P U + qᵀ U` s.t. `G U ≤ h`: the rows
/// of (12) first, then the `2 m N_p` rows `U ≤ U_max`, `−U ≤ U_max` of (10c).
///
/// # Errors
/// [`InputError`] on mismatched dimensions or a non-finite `h_cell`.
pub fn assemble_qp(
    P: &DMatrix<f64>,
    q: &DVector<f64>,
    G_cell: &DMatrix<f64>,
    h_cell: &DVector<f64>,
    input: &InputSet,
) -> Result<DenseQp, InputError> {
    let mN = q.len();
    check_shape("P", P, mN, mN)?;
    check_shape("H_u G_u", G_cell, h_cell.len(), mN)?;
    check_vec_len("U_max", &input.U_max, mN)?;
    check_finite_vec("h", h_cell)?;
    let rows = G_cell.nrows();
    let mut qp = qp_with_input_rows(P, input, rows)?;
    qp.q.copy_from(q);
    qp.G.view_mut((0, 0), (rows, mN)).copy_from(G_cell);
    qp.h.rows_mut(0, rows).copy_from(h_cell);
    Ok(qp)
}

/// Builds the QP of [`assemble_qp`]'s layout with `q = 0` and `cell_rows`
/// zero rows for (12).
///
/// # Errors
/// [`InputError::Shape`] if `P` is not `m N_p × m N_p` for the input set.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::eq10_problem::{qp_with_input_rows, InputSet};
/// let set = InputSet::uniform(&DVector::from_vec(vec![0.5]), 2).unwrap();
/// let qp = qp_with_input_rows(&DMatrix::identity(2, 2), &set, 1).unwrap();
/// assert_eq!(qp.h.as_slice(), &[0.0, 0.5, 0.5, 0.5, 0.5]);
/// assert_eq!(qp.G.row(3)[0], -1.0);
/// ```
pub fn qp_with_input_rows(
    P: &DMatrix<f64>,
    input: &InputSet,
    cell_rows: usize,
) -> Result<DenseQp, InputError> {
    let mN = input.U_max.len();
    check_shape("P", P, mN, mN)?;
    let mut G = DMatrix::zeros(cell_rows + 2 * mN, mN);
    let mut h = DVector::zeros(cell_rows + 2 * mN);
    for j in 0..mN {
        G[(cell_rows + j, j)] = 1.0;
        G[(cell_rows + mN + j, j)] = -1.0;
        h[cell_rows + j] = input.U_max[j];
        h[cell_rows + mN + j] = input.U_max[j];
    }
    Ok(DenseQp {
        P: P.clone(),
        q: DVector::zeros(mN),
        G,
        h,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_set_is_element_wise_and_validated() {
        let set = InputSet::uniform(&DVector::from_vec(vec![0.5, 1.0]), 2).unwrap();
        assert_eq!(set.U_max().as_slice(), &[0.5, 1.0, 0.5, 1.0]);
        let u = DVector::from_vec(vec![0.6, -0.9, -0.7, 2.0]);
        assert!(!set.contains(&u, 0.0));
        assert_eq!(set.clip(&u).as_slice(), &[0.5, -0.9, -0.5, 1.0]);
        // contains(U, tol) ⟺ max |U − clip(U)| ≤ tol: U is 1.0 beyond the
        // bound at most (entry 4); the clipped U lies on the bound.
        for tol in [0.0, 0.5, 0.99, 1.0, 1.5] {
            let beyond = (&u - set.clip(&u)).amax();
            assert_eq!(set.contains(&u, tol), beyond <= tol, "tol {tol}");
            assert!(set.contains(&set.clip(&u), tol));
        }
        assert!(
            !set.contains(&DVector::zeros(3), 1.0),
            "a plan of another length"
        );
        let err = InputSet::new(DVector::from_vec(vec![1.0, 0.0])).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("U_max[1] = 0 is outside (0, ∞)"),
            "{err}"
        );
    }

    #[test]
    fn assembled_qp_has_cell_rows_then_input_rows() {
        let set = InputSet::uniform(&DVector::from_vec(vec![0.5]), 2).unwrap();
        let G_cell = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let qp = assemble_qp(
            &DMatrix::identity(2, 2),
            &DVector::zeros(2),
            &G_cell,
            &DVector::from_vec(vec![3.0]),
            &set,
        )
        .unwrap();
        let expected_G = DMatrix::from_row_slice(5, 2, &[1., 2., 1., 0., 0., 1., -1., 0., 0., -1.]);
        assert_eq!(qp.G, expected_G);
        assert_eq!(qp.h.as_slice(), &[3.0, 0.5, 0.5, 0.5, 0.5]);
    }

    #[test]
    fn the_objective_point_of_section_4_is_an_equilibrium() {
        // (18) with T_s = 0.2: x⁰ = (c_x, 0, c_y, 0), u⁰ = 0 is a fixed point.
        let t = 0.2;
        let g = 9.81;
        let A = DMatrix::from_row_slice(
            4,
            4,
            &[1., t, 0., 0., 0., 1., 0., 0., 0., 0., 1., t, 0., 0., 0., 1.],
        );
        let B = DMatrix::from_row_slice(
            4,
            2,
            &[
                0.,
                g * t * t / 2.,
                0.,
                g * t,
                -g * t * t / 2.,
                0.,
                -g * t,
                0.,
            ],
        );
        let obj = ObjectivePoint {
            x0: DVector::from_vec(vec![5.0, 0.0, -5.0, 0.0]),
            u0: DVector::zeros(2),
        };
        let r = obj
            .equilibrium_residual(&A, &B, &DVector::zeros(4))
            .unwrap();
        assert!(r.amax() < 1e-15);
        assert!(obj.U0(10).is_none());
        assert_eq!(
            obj.X0(2).as_slice(),
            &[5.0, 0.0, -5.0, 0.0, 5.0, 0.0, -5.0, 0.0]
        );
    }
}
