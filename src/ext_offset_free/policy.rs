//! The disturbance policy of [`crate::ext_offset_free`], one method per
//! question a layer asks of it.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::eq07_prediction::feedforward_matrix;
use crate::linalg::InputError;

/// Extension beyond the paper: how a constant disturbance's mean enters the
/// controller; `Paper` by default.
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
