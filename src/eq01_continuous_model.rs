//! Eq. (1): the continuous-time LTI agent model and its state layout.
//!
//! $$ \dot x\_i(t) = A\_C x\_i(t) + B\_C u\_i(t) + d\_i(t), \qquad
//!    y\_i(t) = C x\_i(t) + \gamma\_i(t) $$

use nalgebra::DMatrix;
use thiserror::Error;

use crate::linalg::{check_finite, check_positive, check_shape, check_square, InputError, Num};
use crate::prec::RANK_REL;

/// Where the planar position sits in the state vector (§2.2):
/// `x = [x, x₁ᵀ, y, x₂ᵀ]ᵀ` with `x₁ ∈ ℝ^{n₁}`, `x₂ ∈ ℝ^{n₂}`.
///
/// # Example
/// ```
/// use ccmpc::eq01_continuous_model::StateLayout;
/// // §4: x = [x, v_x, y, v_y]
/// let layout = StateLayout::new(1, 1);
/// assert_eq!((layout.n(), layout.x_index(), layout.y_index()), (4, 0, 2));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct StateLayout {
    /// `n₁`: states after the abscissa.
    pub n1: usize,
    /// `n₂`: states after the ordinate.
    pub n2: usize,
}

impl StateLayout {
    /// The layout `(n₁, n₂)`.
    #[must_use]
    pub const fn new(n1: usize, n2: usize) -> Self {
        Self { n1, n2 }
    }

    /// State dimension `n = n₁ + n₂ + 2`.
    #[must_use]
    pub const fn n(&self) -> usize {
        self.n1 + self.n2 + 2
    }

    /// Index of the abscissa `x`, always `0`.
    #[must_use]
    pub const fn x_index(&self) -> usize {
        0
    }

    /// Index of the ordinate `y`, `1 + n₁`.
    #[must_use]
    pub const fn y_index(&self) -> usize {
        1 + self.n1
    }
}

pub use crate::paper::GRAVITY;

/// Why an agent model (1) or its discretisation (2) was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A malformed matrix or vector (shape, NaN, symmetry, definiteness).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The pair `(A_C, B_C)` is not controllable (§2.1 assumes it is).
    #[error(
        "(A_C, B_C) is not controllable: the controllability matrix has numerical rank {rank}, \
         expected n = {n} (smallest singular value {sigma_min} ≤ {threshold} = RANK_REL · σ_max)",
        sigma_min = Num(*sigma_min),
        threshold = Num(*threshold)
    )]
    NotControllable {
        /// Numerical rank of `[B, A B, …, A^{n−1} B]`.
        rank: usize,
        /// State dimension.
        n: usize,
        /// Its `n`-th largest singular value (`A` scaled to unit norm).
        sigma_min: f64,
        /// The rank threshold applied.
        threshold: f64,
    },
    /// `(A_C, C)` (§2.1) or, after discretisation, `(A, C)` is not observable
    /// (the paper assumes both).
    #[error(
        "{pair} is not observable: the observability matrix has numerical rank {rank}, \
         expected n = {n} (smallest singular value {sigma_min} ≤ {threshold} = RANK_REL · σ_max)",
        sigma_min = Num(*sigma_min),
        threshold = Num(*threshold)
    )]
    NotObservable {
        /// Which pair, e.g. `"(A_C, C)"` or `"(A, C) at T_s = 0.2"`.
        pair: String,
        /// Numerical rank of `[C; C A; …; C A^{n−1}]`.
        rank: usize,
        /// State dimension.
        n: usize,
        /// Its `n`-th largest singular value (`A` scaled to unit norm).
        sigma_min: f64,
        /// The rank threshold applied.
        threshold: f64,
    },
    /// The sampling period is not finite and positive.
    #[error("sampling period T_s = {T_s} is invalid, expected a finite T_s > 0", T_s = Num(*T_s))]
    BadSamplingPeriod {
        /// The value given.
        T_s: f64,
    },
    /// The state layout does not match the size of `A_C`.
    #[error(
        "state layout (n1 = {n1}, n2 = {n2}) has n = n1 + n2 + 2 = {layout_n}, but A_C is {n}×{n}"
    )]
    LayoutMismatch {
        /// `n₁` of the layout.
        n1: usize,
        /// `n₂` of the layout.
        n2: usize,
        /// `n₁ + n₂ + 2`.
        layout_n: usize,
        /// Size of `A_C`.
        n: usize,
    },
}

/// Checks that `T_s` is finite and positive.
pub(crate) fn check_sampling_period(T_s: f64) -> Result<(), ModelError> {
    if T_s.is_finite() && T_s > 0.0 {
        Ok(())
    } else {
        Err(ModelError::BadSamplingPeriod { T_s })
    }
}

/// Numerical rank of the Krylov matrix `[B, Ã B, …, Ã^{n−1} B]`,
/// `Ã = A / ‖A‖_F`, as `(rank, σ_n, threshold)`, `σ_n` the `n`-th largest
/// singular value or 0.
pub(crate) fn krylov_rank(A: &DMatrix<f64>, B: &DMatrix<f64>) -> (usize, f64, f64) {
    let n = A.nrows();
    let m = B.ncols();
    let norm = A.norm();
    let A_scaled = if norm > 0.0 { A / norm } else { A.clone() };
    let mut K = DMatrix::zeros(n, n * m);
    let mut block = B.clone();
    for j in 0..n {
        K.view_mut((0, j * m), (n, m)).copy_from(&block);
        block = &A_scaled * &block;
    }
    let (rank, sv, threshold) = numerical_rank(&K);
    let sigma_n = sv.get(n.saturating_sub(1)).copied().unwrap_or(0.0);
    (rank, sigma_n, threshold)
}

/// Numerical rank of `M`, the number of singular values above
/// `RANK_REL · σ_max` (a zero matrix has rank 0), as `(rank, singular
/// values largest first, threshold)`. `M` must be finite and non-empty
/// (nalgebra's SVD panics on an empty one; a NaN gives rank 0).
pub(crate) fn numerical_rank(M: &DMatrix<f64>) -> (usize, Vec<f64>, f64) {
    let mut sv: Vec<f64> = M.singular_values().iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    let sigma_max = sv.first().copied().unwrap_or(0.0);
    let threshold = RANK_REL * sigma_max;
    let rank = sv.iter().filter(|&&s| s > threshold).count();
    (rank, sv, threshold)
}

/// Checks that `(A, C)` is observable.
pub(crate) fn check_observable(
    pair: &str,
    A: &DMatrix<f64>,
    C: &DMatrix<f64>,
) -> Result<(), ModelError> {
    let n = A.nrows();
    let (rank, sigma_min, threshold) = krylov_rank(&A.transpose(), &C.transpose());
    if rank == n {
        Ok(())
    } else {
        Err(ModelError::NotObservable {
            pair: pair.to_owned(),
            rank,
            n,
            sigma_min,
            threshold,
        })
    }
}

/// A validated continuous-time LTI agent model (1): `A_C ∈ ℝ^{n×n}`,
/// `B_C ∈ ℝ^{n×m}`, `C ∈ ℝ^{p×n}`, `(A_C, B_C)` controllable and `(A_C, C)`
/// observable (§2.1), ordered by a [`StateLayout`].
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousModel {
    A_C: DMatrix<f64>,
    B_C: DMatrix<f64>,
    C: DMatrix<f64>,
    layout: StateLayout,
}

impl ContinuousModel {
    /// Validates and builds the model (1).
    ///
    /// # Errors
    /// [`ModelError::Input`] for a shape (at least one input and one output)
    /// or a non-finite entry, [`ModelError::LayoutMismatch`] unless
    /// `n = layout.n()`, [`ModelError::NotControllable`],
    /// [`ModelError::NotObservable`] (Krylov rank, threshold [`RANK_REL`]).
    ///
    /// # Example
    /// ```
    /// use nalgebra::DMatrix;
    /// use ccmpc::eq01_continuous_model::{ContinuousModel, ModelError, StateLayout};
    /// // The position subsystem of §4.1 with g = 1.
    /// let a = DMatrix::from_row_slice(4, 4, &[0., 1., 0., 0., 0., 0., 0., 0.,
    ///                                         0., 0., 0., 1., 0., 0., 0., 0.]);
    /// let b = DMatrix::from_row_slice(4, 2, &[0., 0., 0., 1., 0., 0., 1., 0.]);
    /// let c = DMatrix::from_row_slice(2, 4, &[1., 0., 0., 0., 0., 0., 1., 0.]);
    /// let model = ContinuousModel::new(a.clone(), b, c.clone(), StateLayout::new(1, 1)).unwrap();
    /// assert_eq!((model.n(), model.m(), model.p()), (4, 2, 2));
    /// // Actuating only the x axis loses controllability.
    /// let b_x = DMatrix::from_row_slice(4, 1, &[0., 1., 0., 0.]);
    /// let err = ContinuousModel::new(a, b_x, c, StateLayout::new(1, 1)).unwrap_err();
    /// assert!(matches!(err, ModelError::NotControllable { rank: 2, .. }));
    /// ```
    pub fn new(
        A_C: DMatrix<f64>,
        B_C: DMatrix<f64>,
        C: DMatrix<f64>,
        layout: StateLayout,
    ) -> Result<Self, ModelError> {
        check_square("A_C", &A_C)?;
        let n = A_C.nrows();
        if layout.n() != n {
            return Err(ModelError::LayoutMismatch {
                n1: layout.n1,
                n2: layout.n2,
                layout_n: layout.n(),
                n,
            });
        }
        check_shape("B_C", &B_C, n, B_C.ncols().max(1))?;
        check_shape("C", &C, C.nrows().max(1), n)?;
        check_finite("A_C", &A_C)?;
        check_finite("B_C", &B_C)?;
        check_finite("C", &C)?;
        let (rank, sigma_min, threshold) = krylov_rank(&A_C, &B_C);
        if rank != n {
            return Err(ModelError::NotControllable {
                rank,
                n,
                sigma_min,
                threshold,
            });
        }
        check_observable("(A_C, C)", &A_C, &C)?;
        Ok(Self {
            A_C,
            B_C,
            C,
            layout,
        })
    }

    /// A model whose `(A_C, B_C)` need not be controllable (the augmented
    /// model of [`crate::ext_offset_free`]); its caller validates it.
    pub(crate) fn uncontrollable(
        A_C: DMatrix<f64>,
        B_C: DMatrix<f64>,
        C: DMatrix<f64>,
        layout: StateLayout,
    ) -> Self {
        Self {
            A_C,
            B_C,
            C,
            layout,
        }
    }

    /// The continuous position subsystem of §4.1 whose zero-order hold is (18):
    /// per axis a double integrator driven by an attitude angle,
    ///
    /// $$ A\_C = I\_2 \otimes \begin{bmatrix} 0 & 1 \\\\ 0 & 0 \end{bmatrix}, \quad
    ///    B\_C = \begin{bmatrix} 0 & 0 \\\\ 0 & g \\\\ 0 & 0 \\\\ -g & 0 \end{bmatrix}, \quad
    ///    C = I\_2 \otimes \begin{bmatrix} 1 & 0 \end{bmatrix}, $$
    ///
    /// state `[x, v_x, y, v_y]`, input `[φ, θ]`, layout `(1, 1)`:
    /// `v̇_x = g θ`, `v̇_y = −g φ` (the paper's `g` is [`GRAVITY`]).
    ///
    /// # Errors
    /// [`ModelError::Input`] ([`InputError::OutOfRange`]) unless `g` is
    /// finite and positive.
    ///
    /// # Example
    /// ```
    /// use ccmpc::eq01_continuous_model::{ContinuousModel, GRAVITY};
    /// let model = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
    /// assert!((model.B_C()[(3, 0)] + 9.81).abs() < 1e-15);
    /// assert!(ContinuousModel::quadrotor_position(-1.0).is_err());
    /// ```
    pub fn quadrotor_position(g: f64) -> Result<Self, ModelError> {
        check_positive("g", g)?;
        #[rustfmt::skip]
        let A_C = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
            0.0, 0.0, 0.0, 0.0,
        ]);
        #[rustfmt::skip]
        let B_C = DMatrix::from_row_slice(4, 2, &[
            0.0, 0.0,
            0.0, g,
            0.0, 0.0,
            -g, 0.0,
        ]);
        #[rustfmt::skip]
        let C = DMatrix::from_row_slice(2, 4, &[
            1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
        ]);
        Self::new(A_C, B_C, C, StateLayout::new(1, 1))
    }

    /// State matrix `A_C` (n×n).
    #[must_use]
    pub fn A_C(&self) -> &DMatrix<f64> {
        &self.A_C
    }

    /// Input matrix `B_C` (n×m).
    #[must_use]
    pub fn B_C(&self) -> &DMatrix<f64> {
        &self.B_C
    }

    /// Output matrix `C` (p×n).
    #[must_use]
    pub fn C(&self) -> &DMatrix<f64> {
        &self.C
    }

    /// The state layout `(n₁, n₂)`.
    #[must_use]
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// State dimension `n`.
    #[must_use]
    pub fn n(&self) -> usize {
        self.A_C.nrows()
    }

    /// Input dimension `m`.
    #[must_use]
    pub fn m(&self) -> usize {
        self.B_C.ncols()
    }

    /// Output dimension `p`.
    #[must_use]
    pub fn p(&self) -> usize {
        self.C.nrows()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn double_integrator_pair() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let m = ContinuousModel::quadrotor_position(GRAVITY).unwrap();
        (m.A_C().clone(), m.B_C().clone(), m.C().clone())
    }

    #[test]
    fn quadrotor_model_has_the_documented_matrices() {
        // Reference: §4.1, v̇_x = g θ and v̇_y = −g φ (the continuous form of (18)).
        let m = ContinuousModel::quadrotor_position(2.0).unwrap();
        assert_eq!((m.n(), m.m(), m.p()), (4, 2, 2));
        assert_eq!(m.layout(), StateLayout::new(1, 1));
        let mut b = DMatrix::zeros(4, 2);
        b[(1, 1)] = 2.0;
        b[(3, 0)] = -2.0;
        assert_eq!(m.B_C(), &b);
        let mut a = DMatrix::zeros(4, 4);
        a[(0, 1)] = 1.0;
        a[(2, 3)] = 1.0;
        assert_eq!(m.A_C(), &a);
    }

    #[test]
    fn wrong_dimensions_are_rejected_with_the_shape_in_the_text() {
        let (a, b, c) = double_integrator_pair();
        let b_bad = DMatrix::zeros(3, 2);
        let err =
            ContinuousModel::new(a.clone(), b_bad, c.clone(), StateLayout::new(1, 1)).unwrap_err();
        assert_eq!(err.to_string(), "B_C is 3×2, expected 4×2");
        let c_bad = DMatrix::zeros(2, 5);
        let err =
            ContinuousModel::new(a.clone(), b.clone(), c_bad, StateLayout::new(1, 1)).unwrap_err();
        assert_eq!(err.to_string(), "C is 2×5, expected 2×4");
        let err = ContinuousModel::new(a.clone(), b.clone(), c.clone(), StateLayout::new(2, 1))
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "state layout (n1 = 2, n2 = 1) has n = n1 + n2 + 2 = 5, but A_C is 4×4"
        );
        let err =
            ContinuousModel::new(DMatrix::zeros(4, 3), b, c, StateLayout::new(1, 1)).unwrap_err();
        assert_eq!(err.to_string(), "A_C is 4×3, expected a square matrix");
    }

    #[test]
    fn nan_is_rejected_with_its_position() {
        let (mut a, b, c) = double_integrator_pair();
        a[(1, 2)] = f64::NAN;
        let err = ContinuousModel::new(a, b, c, StateLayout::new(1, 1)).unwrap_err();
        assert_eq!(err.to_string(), "A_C[1,2] = NaN is not finite");
    }

    #[test]
    fn uncontrollable_and_unobservable_pairs_are_rejected() {
        // Only the x axis actuated: the Krylov matrix [B, AB] spans 2 of 4 directions.
        let (a, _, c) = double_integrator_pair();
        let b_x = DMatrix::from_row_slice(4, 1, &[0.0, 1.0, 0.0, 0.0]);
        let err = ContinuousModel::new(a.clone(), b_x, c, StateLayout::new(1, 1)).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(
            err,
            ModelError::NotControllable { rank: 2, n: 4, .. }
        ));
        assert!(msg.starts_with("(A_C, B_C) is not controllable"), "{msg}");
        assert!(msg.contains("numerical rank 2, expected n = 4"), "{msg}");
        // Only x measured: y and v_y are invisible.
        let (_, b, _) = double_integrator_pair();
        let c_x = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
        let err = ContinuousModel::new(a, b, c_x, StateLayout::new(1, 1)).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, ModelError::NotObservable { rank: 2, .. }));
        assert!(msg.starts_with("(A_C, C) is not observable"), "{msg}");
    }

    #[test]
    fn bad_gravity_is_rejected() {
        let err = ContinuousModel::quadrotor_position(f64::NAN).unwrap_err();
        assert_eq!(err.to_string(), "g = NaN is outside (0, ∞)");
    }

    #[test]
    fn krylov_rank_is_invariant_under_scaling_of_a() {
        // A large ‖A‖ would make the unscaled Krylov blocks differ by ‖A‖^{n−1}.
        let (a, b, _) = double_integrator_pair();
        let (rank, _, _) = krylov_rank(&(a * 1e6), &b);
        assert_eq!(rank, 4);
        // Distinct eigenvalues 1e4 · (1, 2, 3, 4), every mode actuated:
        // controllable in any unit of time. Unscaled, the blocks A^j B span
        // twelve orders of magnitude and the last singular value falls below
        // RANK_REL · σ_max; scaled by ‖A‖_F they are a well-conditioned
        // Vandermonde matrix.
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e4, 2e4, 3e4, 4e4]));
        let b = DMatrix::from_element(4, 1, 1.0);
        assert_eq!(krylov_rank(&a, &b).0, 4);
        assert_eq!(krylov_rank(&(a * 1e-8), &b).0, 4);
        // A = 0 is not scaled (0 / 0): every direction actuated directly.
        let (rank, sigma_n, _) = krylov_rank(&DMatrix::zeros(4, 4), &DMatrix::identity(4, 4));
        assert_eq!((rank, sigma_n), (4, 1.0));
    }

    #[test]
    fn the_rank_threshold_is_relative_to_the_largest_singular_value() {
        // The x-axis-only pair (rank 2 of 4) in rotated coordinates, so that
        // the uncontrollable directions have rounding-level singular values
        // instead of exact zeros, and with B scaled by 1e6 and 1e-6: the
        // rank stays 2, whatever the units of the input.
        let (a, _, _) = double_integrator_pair();
        let b_x = DMatrix::from_row_slice(4, 1, &[0.0, 1.0, 0.0, 0.0]);
        let (c, s) = (0.6_f64, 0.8_f64);
        #[rustfmt::skip]
        let t = DMatrix::from_row_slice(4, 4, &[
            c, 0.0, -s, 0.0,
            0.0, c, 0.0, -s,
            s, 0.0, c, 0.0,
            0.0, s, 0.0, c,
        ]);
        let a_rot = &t * a * t.transpose();
        for scale in [1.0, 1e6, 1e-6] {
            let b_rot = &t * &b_x * scale;
            assert_eq!(krylov_rank(&a_rot, &b_rot).0, 2, "scale {scale}");
        }
        // No input at all: rank 0, not n (no zero singular value counts).
        let (rank, sigma_n, threshold) = krylov_rank(&a_rot, &DMatrix::zeros(4, 1));
        assert_eq!((rank, sigma_n, threshold), (0, 0.0, 0.0));
    }
}
