//! Eq. (1): the continuous-time LTI agent model and its state layout.
//!
//! $$ \dot x_i(t) = A_C x_i(t) + B_C u_i(t) + d_i(t), \qquad
//!    y_i(t) = C x_i(t) + \gamma_i(t) $$

/// Where the planar position sits in the state vector (§2.2):
/// `x = [x, x₁ᵀ, y, x₂ᵀ]ᵀ` with `x₁ ∈ ℝ^{n₁}`, `x₂ ∈ ℝ^{n₂}`, so
/// `n = n₁ + n₂ + 2`, the abscissa at index `0` and the ordinate at index
/// `1 + n₁`.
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
    /// `n₁`: additional states after the abscissa.
    pub n1: usize,
    /// `n₂`: additional states after the ordinate.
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

    /// Index of the abscissa `x` in the state vector (always `0`).
    #[must_use]
    pub const fn x_index(&self) -> usize {
        0
    }

    /// Index of the ordinate `y` in the state vector, `1 + n₁`.
    #[must_use]
    pub const fn y_index(&self) -> usize {
        1 + self.n1
    }
}
