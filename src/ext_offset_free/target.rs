//! The steady-state target of the offset-free policies.

use nalgebra::{DMatrix, DVector};

use super::OffsetFreeError;
use crate::eq01_continuous_model::numerical_rank;
use crate::eq02_discretisation::DiscreteModel;
use crate::linalg::{check_finite_vec, check_vec_len, InputError};

/// The linear map from `(μ_δ, c)` to the steady state `(x_s, u_s)`:
///
/// $$ \begin{bmatrix} x\_s \\\\ u\_s \end{bmatrix} = T^{+}
///    \begin{bmatrix} -\mu\_\delta \\\\ c \end{bmatrix}, \qquad
///    T = \begin{bmatrix} A - I & B \\\\ S & 0 \end{bmatrix}, $$
///
/// `S` the position rows, `T⁺` the Moore–Penrose pseudo-inverse. `T`
/// (`(n + 2) × (n + m)`) must have full row rank `n + 2`, so `T T⁺ = I` and
/// every `(μ_δ, c)` has a steady state: unique for `m = 2` (§4), least-norm
/// for `m > 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetMap {
    /// `T⁺` (`(n + m) × (n + 2)`).
    pub T_pinv: DMatrix<f64>,
    n: usize,
    m: usize,
    /// `B_d` of an augmented model ([`TargetMap::augmented`]).
    B_d: Option<DMatrix<f64>>,
}

/// What [`TargetMap::augmented_mean`] reads from an augmented estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedMean {
    /// `μ_δ = B_d d̂` (`n`).
    pub mean: DVector<f64>,
    /// `d̂` (`n_d`).
    pub d_hat: DVector<f64>,
}

/// A steady state `(x_s, u_s)` that holds a centre against a disturbance.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyStateTarget {
    /// `x_s` (`n`).
    pub x_s: DVector<f64>,
    /// `u_s` (`m`), clipped to the input bound when `saturated`.
    pub u_s: DVector<f64>,
    /// `u_s` had an entry outside (10c): no admissible input holds the
    /// centre still (for `m = 2`; else the least-norm one does not); `u_s`
    /// is clipped entry-wise and the agent drifts. Counted in
    /// `AgentSummary::outer_steps_target_saturated`.
    pub saturated: bool,
}

impl TargetMap {
    /// Builds the target map of `model`.
    ///
    /// # Errors
    /// [`OffsetFreeError::TargetRank`] if `T` has not full row rank `n + 2`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::DVector;
    /// use ccmpc::eq02_discretisation::DiscreteModel;
    /// use ccmpc::ext_offset_free::TargetMap;
    /// let model = DiscreteModel::paper_model_18(0.2).unwrap();
    /// let map = TargetMap::new(&model).unwrap();
    /// // The §4.4 gust, 2 m/s² along x and y: hold (5, −5) at rest with
    /// // pitch −2/g and roll 2/g (ẍ = g θ + 2, ÿ = −g φ + 2).
    /// let mu_delta = model.mu_delta(&DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0])).unwrap();
    /// let u_max = DVector::from_element(2, 0.5);
    /// let t = map.target(&mu_delta, [5.0, -5.0], &u_max).unwrap();
    /// assert!((&t.x_s - DVector::from_vec(vec![5.0, 0.0, -5.0, 0.0])).amax() < 1e-9);
    /// assert!((t.u_s[0] - 2.0 / 9.81).abs() < 1e-9 && (t.u_s[1] + 2.0 / 9.81).abs() < 1e-9);
    /// assert!(!t.saturated);
    /// ```
    pub fn new(model: &DiscreteModel) -> Result<Self, OffsetFreeError> {
        let layout = model.layout();
        Self::from_blocks(
            model.A(),
            model.B(),
            [layout.x_index(), layout.y_index()],
            None,
        )
    }

    /// Builds the target map of the model inside `estimated`'s augmented
    /// `model_a` ([`super::augmented_model`], last `n_d` states the
    /// disturbance), keeping `B_d = A_a[0..n, n..n+n_d]` for
    /// [`TargetMap::augmented_mean`].
    ///
    /// # Errors
    /// [`OffsetFreeError::TargetRank`] as [`TargetMap::new`];
    /// [`OffsetFreeError::Input`] if `n_d` is not below the state size.
    pub fn augmented(model_a: &DiscreteModel, n_d: usize) -> Result<Self, OffsetFreeError> {
        let na = model_a.n();
        if n_d == 0 || n_d + 2 > na {
            return Err(InputError::OutOfRange {
                name: "n_d".to_owned(),
                value: n_d as f64,
                expected: format!("1 ..= n_a - 2 = {}", na.saturating_sub(2)),
            }
            .into());
        }
        let n = na - n_d;
        let layout = model_a.layout();
        let A = model_a.A().view((0, 0), (n, n)).into_owned();
        let B = model_a.B().rows(0, n).into_owned();
        let B_d = model_a.A().view((0, n), (n, n_d)).into_owned();
        Self::from_blocks(&A, &B, [layout.x_index(), layout.y_index()], Some(B_d))
    }

    fn from_blocks(
        A: &DMatrix<f64>,
        B: &DMatrix<f64>,
        position: [usize; 2],
        B_d: Option<DMatrix<f64>>,
    ) -> Result<Self, OffsetFreeError> {
        let (n, m) = (A.nrows(), B.ncols());
        let mut T = DMatrix::zeros(n + 2, n + m);
        T.view_mut((0, 0), (n, n))
            .copy_from(&(A - DMatrix::identity(n, n)));
        T.view_mut((0, n), (n, m)).copy_from(B);
        T[(n, position[0])] = 1.0;
        T[(n + 1, position[1])] = 1.0;
        let (rank, _, _) = numerical_rank(&T);
        if rank < n + 2 {
            return Err(OffsetFreeError::TargetRank {
                rank,
                expected: n + 2,
            });
        }
        // Full row rank: T⁺ = Tᵀ (T Tᵀ)⁻¹, T Tᵀ positive definite.
        let inv = (&T * T.transpose())
            .cholesky()
            .ok_or(OffsetFreeError::TargetRank {
                rank,
                expected: n + 2,
            })?
            .inverse();
        Ok(Self {
            T_pinv: T.transpose() * inv,
            n,
            m,
            B_d,
        })
    }

    /// Returns `μ_δ = B_d d̂` and `d̂` of `x̂_a = [x̂; d̂]` for a map from
    /// [`TargetMap::augmented`]; `None` for one from [`TargetMap::new`].
    ///
    /// # Errors
    /// [`InputError::Shape`] if `x_hat_a` has not `n + n_d` entries.
    pub fn augmented_mean(
        &self,
        x_hat_a: &DVector<f64>,
    ) -> Result<Option<AugmentedMean>, InputError> {
        let Some(B_d) = &self.B_d else {
            return Ok(None);
        };
        let n_d = B_d.ncols();
        check_vec_len("x_hat", x_hat_a, self.n + n_d)?;
        let d_hat = x_hat_a.rows(self.n, n_d).into_owned();
        Ok(Some(AugmentedMean {
            mean: B_d * &d_hat,
            d_hat,
        }))
    }

    /// Computes the steady state for `μ_δ` and `c`, `u_s` checked against
    /// `u_max` ([`SteadyStateTarget::saturated`]).
    ///
    /// # Errors
    /// [`InputError`] if `μ_δ` has not `n` finite entries, `c` is not
    /// finite, or `u_max` has not `m` entries.
    pub fn target(
        &self,
        mu_delta: &DVector<f64>,
        centre: [f64; 2],
        u_max: &DVector<f64>,
    ) -> Result<SteadyStateTarget, InputError> {
        let (n, m) = (self.n, self.m);
        check_vec_len("mu_delta", mu_delta, n)?;
        check_finite_vec("mu_delta", mu_delta)?;
        check_vec_len("u_max", u_max, m)?;
        let c = DVector::from_column_slice(&centre);
        check_finite_vec("centre", &c)?;
        let mut rhs = DVector::zeros(n + 2);
        rhs.rows_mut(0, n).copy_from(&(-mu_delta));
        rhs.rows_mut(n, 2).copy_from(&c);
        let z = &self.T_pinv * rhs;
        let x_s = z.rows(0, n).into_owned();
        let u = z.rows(n, m).into_owned();
        let saturated = u.iter().zip(u_max.iter()).any(|(v, b)| v.abs() > *b);
        let u_s = u.zip_map(u_max, |v, b| v.clamp(-b, b));
        Ok(SteadyStateTarget {
            x_s,
            u_s,
            saturated,
        })
    }
}
