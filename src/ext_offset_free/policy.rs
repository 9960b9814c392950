//! The disturbance policy of [`crate::ext_offset_free`], one method per
//! question a layer asks of it.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::eq02_discretisation::DiscreteModel;
use crate::eq07_prediction::feedforward_matrix;
use crate::linalg::InputError;

/// How a constant disturbance's mean enters the controller (extension beyond
/// the paper); `Paper` by default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbancePolicy {
    /// The paper: `μ_δ` enters only (15), through `μ_Δ`; the objective
    /// point follows [`crate::TargetPolicy`].
    #[default]
    Paper,
    /// The known mean `μ_d` enters both observers, the prediction (7) and
    /// the objective point (a steady-state target).
    Feedforward,
    /// As `Feedforward`, the mean estimated by an augmented observer
    /// ([`super::augmented_setup`]).
    Estimated,
}

impl DisturbancePolicy {
    /// Whether the mean enters the observers and the prediction (not
    /// [`DisturbancePolicy::Paper`]).
    #[must_use]
    pub fn is_offset_free(self) -> bool {
        self != Self::Paper
    }

    /// Whether the estimator adds the known mean to its prediction
    /// (`feedforward`).
    #[must_use]
    pub fn observer_adds_mean(self) -> bool {
        self == Self::Feedforward
    }

    /// Whether an augmented observer estimates the mean (`estimated`).
    #[must_use]
    pub fn estimates_mean(self) -> bool {
        self == Self::Estimated
    }

    /// The mean the estimator adds: `mean` under `feedforward`, else none.
    #[must_use]
    pub fn observer_input(self, mean: &DVector<f64>) -> Option<&DVector<f64>> {
        self.observer_adds_mean().then_some(mean)
    }

    /// The mean of the estimation error's disturbance: `mean`, or 0 where
    /// the estimator adds it.
    #[must_use]
    pub fn error_mean(self, mean: DVector<f64>) -> DVector<f64> {
        if self.observer_adds_mean() {
            DVector::zeros(mean.len())
        } else {
            mean
        }
    }

    /// The number of trailing disturbance states of `model`: under
    /// `estimated`, those of [`super::augmented_setup`]'s plant, found by
    /// structure (possibly 0); `None` otherwise.
    #[must_use]
    pub fn disturbance_states(self, model: &DiscreteModel) -> Option<usize> {
        self.estimates_mean()
            .then(|| trailing_constant_states(model.A(), model.B()))
    }

    /// `G_δ` of (7) ([`feedforward_matrix`]) under `feedforward`, else none
    /// (under `estimated` the mean is a plant state).
    ///
    /// # Errors
    /// As [`feedforward_matrix`].
    pub fn prediction_matrix(
        self,
        A: &DMatrix<f64>,
        N_p: usize,
    ) -> Result<Option<DMatrix<f64>>, InputError> {
        self.observer_adds_mean()
            .then(|| feedforward_matrix(A, N_p))
            .transpose()
    }
}

impl std::fmt::Display for DisturbancePolicy {
    /// The scenario file's spelling: `paper`, `feedforward`, `estimated`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Paper => "paper",
            Self::Feedforward => "feedforward",
            Self::Estimated => "estimated",
        })
    }
}

/// Counts the trailing constant states: the largest `k < n − 1` with the
/// last `k` rows of `A` equal to `[0, I_k]` and those of `B` zero.
// Exact comparisons: the structure is exact, a disturbance state's rows
// are `[0, …, 1, …, 0]` and 0 as the matrix exponential of the augmented
// model gives them.
#[allow(clippy::float_cmp)]
fn trailing_constant_states(A: &DMatrix<f64>, B: &DMatrix<f64>) -> usize {
    let n = A.nrows();
    let constant = |r: usize| {
        B.row(r).iter().all(|v| *v == 0.0)
            && A.row(r)
                .iter()
                .enumerate()
                .all(|(c, v)| if c == r { *v == 1.0 } else { *v == 0.0 })
    };
    let mut k = 0;
    while k + 2 < n && constant(n - 1 - k) {
        k += 1;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::PositionSetup;

    // Each policy's answers, written out by hand from the module docs of
    // `ext_offset_free`: only `feedforward` adds the mean in the observer
    // and the prediction, only `estimated` carries it as plant states.
    #[test]
    fn each_policy_answers_as_its_docs_say() {
        let mean = DVector::from_vec(vec![0.0, 0.4, 0.0, 0.4]);
        let A = DMatrix::from_element(1, 1, 2.0);
        for (policy, adds, states) in [
            (DisturbancePolicy::Paper, false, false),
            (DisturbancePolicy::Feedforward, true, false),
            (DisturbancePolicy::Estimated, false, true),
        ] {
            assert_eq!(policy.observer_adds_mean(), adds, "{policy}");
            assert_eq!(policy.estimates_mean(), states, "{policy}");
            assert_eq!(policy.is_offset_free(), adds || states, "{policy}");
            assert_eq!(policy.observer_input(&mean).is_some(), adds, "{policy}");
            let expected = if adds {
                DVector::zeros(4)
            } else {
                mean.clone()
            };
            assert_eq!(policy.error_mean(mean.clone()), expected, "{policy}");
            // G_δ of a scalar A = 2 over 2 steps: [[1, 0], [2, 1]].
            let g = policy.prediction_matrix(&A, 2).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 2.0, 1.0]);
            assert_eq!(g, adds.then_some(want), "{policy}");
        }
    }

    // The §4 plant has no disturbance state; its augmented plant
    // (`augmented_setup`, `d ∈ ℝ²`) has two, and only `estimated` asks.
    #[test]
    fn the_disturbance_states_are_found_only_under_estimated() {
        let plain = PositionSetup::paper_prediction().unwrap();
        let model = plain.plant.model();
        assert_eq!(
            DisturbancePolicy::Estimated.disturbance_states(model),
            Some(0)
        );
        assert_eq!(DisturbancePolicy::Paper.disturbance_states(model), None);
        let weights = crate::eq03_observer::LqeWeights::paper_prediction();
        let (b_dc, c_d) = super::super::planar_acceleration();
        let (q_d, sigma_w) = (DMatrix::identity(2, 2), DMatrix::identity(2, 2) * 1e-2);
        let augmented =
            super::super::augmented_setup(&plain, &weights, (&b_dc, &c_d), &q_d, &sigma_w).unwrap();
        let model = augmented.plant.model();
        assert_eq!(
            DisturbancePolicy::Estimated.disturbance_states(model),
            Some(2)
        );
        assert_eq!(
            DisturbancePolicy::Feedforward.disturbance_states(model),
            None
        );
    }
}
