//! The controller's design parameters, with the §4.2 values by default.

use nalgebra::{DMatrix, DVector};

use super::ControllerError;
use crate::eq10_problem::InputSet;
use crate::eq11_cost::CostWeights;
use crate::eq13_chi_squared::alpha;
use crate::ext_offset_free::DisturbancePolicy;
use crate::ext_safeguard::{Safeguard, SafeguardError};
use crate::ext_soft_constraints::SoftWeights;
use crate::ext_tightening::{RiskAllocationSettings, Tightening};
use crate::linalg::{check_shape, check_vec_len};
use crate::paper;

/// The controller's design parameters (§4.2 by default).
#[derive(Debug, Clone, PartialEq)]
pub struct CcmpcSettings {
    /// Prediction horizon `N_p` (§4.2: 10).
    pub N_p: usize,
    /// Chance level `P` of (13) (§4.2: 0.999).
    pub P: f64,
    /// Per-step state weight; `Q = I_{N_p} ⊗ Q_step` (§4.2: `diag(10, 1, 10, 1)`).
    pub Q_step: DMatrix<f64>,
    /// Per-step input weight; `R = I_{N_p} ⊗ R_step` (§4.2: `100 I₂`).
    pub R_step: DMatrix<f64>,
    /// Per-step input bound `u_max` of (10c) (§4.2: `π/6` rad per angle).
    pub u_max: DVector<f64>,
    /// How the cell rows are tightened ([`crate::ext_tightening`]; default
    /// [`Tightening::Paper`], (13)–(17)) (extension beyond the paper).
    pub tightening: Tightening,
    /// The settings of [`Tightening::RiskAllocation`] (else ignored).
    pub risk_allocation: RiskAllocationSettings,
    /// The weights softening the cell rows (12) of an infeasible QP (10)
    /// ([`crate::ext_soft_constraints`]) (extension beyond the paper); `None`
    /// (default) reports
    /// [`StepOutcome::Infeasible`](super::StepOutcome::Infeasible).
    pub soften: Option<SoftWeights>,
    /// The disturbance policy ([`crate::ext_offset_free`]; default
    /// [`DisturbancePolicy::Paper`], `μ_Δ` of (15) only) (extension beyond the
    /// paper).
    pub disturbance: DisturbancePolicy,
    /// The closed-loop safeguard ([`crate::ext_safeguard`]; default
    /// [`Safeguard::None`], the paper) (extension beyond the paper).
    pub safeguard: Safeguard,
    /// The safety radius `r ≥ 0` (m, default 0) of [`Safeguard::Recursive`]:
    /// bisectors retracted by `r`, so agents in their cells are `≥ 2 r` apart
    /// (extension beyond the paper).
    pub safety_radius: f64,
}

impl Default for CcmpcSettings {
    /// The values of §4.2.
    fn default() -> Self {
        Self {
            N_p: paper::N_P,
            P: paper::P,
            Q_step: DMatrix::from_diagonal(&DVector::from_column_slice(&paper::Q_STEP_DIAG)),
            R_step: DMatrix::from_diagonal(&DVector::from_column_slice(&paper::R_STEP_DIAG)),
            u_max: DVector::from_element(2, paper::U_MAX_RAD),
            tightening: Tightening::Paper,
            risk_allocation: RiskAllocationSettings::default(),
            soften: None,
            disturbance: DisturbancePolicy::default(),
            safeguard: Safeguard::None,
            safety_radius: 0.0,
        }
    }
}

impl CcmpcSettings {
    /// Sets the horizon `N_p`.
    #[must_use]
    pub fn with_horizon(mut self, N_p: usize) -> Self {
        self.N_p = N_p;
        self
    }

    /// Sets the chance level `P`.
    #[must_use]
    pub fn with_probability(mut self, P: f64) -> Self {
        self.P = P;
        self
    }

    /// Sets the per-step weights `Q_step`, `R_step`.
    #[must_use]
    pub fn with_weights(mut self, Q_step: DMatrix<f64>, R_step: DMatrix<f64>) -> Self {
        self.Q_step = Q_step;
        self.R_step = R_step;
        self
    }

    /// Sets the per-step input bound `u_max`.
    #[must_use]
    pub fn with_input_bound(mut self, u_max: DVector<f64>) -> Self {
        self.u_max = u_max;
        self
    }

    /// Sets the tightening policy ([`crate::ext_tightening`]) (extension beyond
    /// the paper).
    ///
    /// # Example
    /// ```
    /// use ccmpc::{ext_tightening::Tightening, CcmpcSettings};
    /// let s = CcmpcSettings::default().with_tightening(Tightening::Bonferroni);
    /// assert_eq!(s.tightening, Tightening::Bonferroni);
    /// assert_eq!(CcmpcSettings::default().tightening, Tightening::Paper);
    /// ```
    #[must_use]
    pub fn with_tightening(mut self, tightening: Tightening) -> Self {
        self.tightening = tightening;
        self
    }

    /// Sets the risk allocation's settings.
    #[must_use]
    pub fn with_risk_allocation(mut self, risk_allocation: RiskAllocationSettings) -> Self {
        self.risk_allocation = risk_allocation;
        self
    }

    /// Softens the cell rows (12) of an infeasible QP (10)
    /// ([`CcmpcSettings::soften`]) (extension beyond the paper).
    ///
    /// # Example
    /// ```
    /// use ccmpc::{ext_soft_constraints::SoftWeights, CcmpcSettings};
    /// let s = CcmpcSettings::default().with_softening(SoftWeights::default());
    /// assert_eq!(s.soften, Some(SoftWeights::default()));
    /// assert_eq!(CcmpcSettings::default().soften, None);
    /// ```
    #[must_use]
    pub fn with_softening(mut self, weights: SoftWeights) -> Self {
        self.soften = Some(weights);
        self
    }

    /// Sets the disturbance policy ([`crate::ext_offset_free`]) (extension
    /// beyond the paper).
    ///
    /// # Example
    /// ```
    /// use ccmpc::{ext_offset_free::DisturbancePolicy, CcmpcSettings};
    /// let s = CcmpcSettings::default().with_disturbance(DisturbancePolicy::Feedforward);
    /// assert!(s.disturbance.is_offset_free());
    /// assert_eq!(CcmpcSettings::default().disturbance, DisturbancePolicy::Paper);
    /// ```
    #[must_use]
    pub fn with_disturbance(mut self, disturbance: DisturbancePolicy) -> Self {
        self.disturbance = disturbance;
        self
    }

    /// Sets the safeguard ([`crate::ext_safeguard`]) and its safety radius `r`
    /// (m) (extension beyond the paper).
    ///
    /// # Example
    /// ```
    /// use ccmpc::{ext_safeguard::Safeguard, CcmpcSettings};
    /// let s = CcmpcSettings::default().with_safeguard(Safeguard::Recursive, 0.5);
    /// assert_eq!((s.safeguard, s.safety_radius), (Safeguard::Recursive, 0.5));
    /// assert_eq!(CcmpcSettings::default().safeguard, Safeguard::None);
    /// ```
    #[must_use]
    pub fn with_safeguard(mut self, safeguard: Safeguard, safety_radius: f64) -> Self {
        self.safeguard = safeguard;
        self.safety_radius = safety_radius;
        self
    }

    /// Checks the settings against a model with `n` states and `m` inputs.
    ///
    /// # Errors
    /// [`ControllerError`] naming the offending setting
    /// ([`ControllerError::Soft`] for the softening weights).
    pub fn validate(&self, n: usize, m: usize) -> Result<(), ControllerError> {
        crate::eq09_block_toeplitz::check_horizon(self.N_p)?;
        alpha(1, self.P)?;
        check_shape("Q_step", &self.Q_step, n, n)?;
        check_shape("R_step", &self.R_step, m, m)?;
        check_vec_len("u_max", &self.u_max, m)?;
        InputSet::uniform(&self.u_max, 1)?;
        CostWeights::new(self.Q_step.clone(), self.R_step.clone())?;
        self.risk_allocation.validate()?;
        if let Some(w) = &self.soften {
            w.validate()?;
        }
        if !(self.safety_radius.is_finite() && self.safety_radius >= 0.0) {
            return Err(SafeguardError::SafetyRadius {
                value: self.safety_radius,
            }
            .into());
        }
        Ok(())
    }
}
