//! The experiment of §4.4 as data: a [`Scenario`] read from TOML, whose
//! `Default` is the paper's experiment exactly.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use nalgebra::{DMatrix, DVector};

use crate::controller::CcmpcSettings;
use crate::deployment::AgentPolicies;
#[doc(no_inline)]
pub use crate::deployment::{CentreRoute, InfeasiblePolicy, MuEpsPolicy, TargetPolicy};
use crate::eq03_observer::LqeWeights;
use crate::ext_input_map::InputMap;
use crate::ext_offset_free::{self, DisturbancePolicy};
use crate::ext_safeguard::Safeguard;
use crate::ext_soft_constraints::SoftWeights;
use crate::ext_tightening::{RiskAllocationSettings, Tightening};
use crate::paper;
use crate::qp::active_set::ActiveSetBackend;
use crate::qp::{ClarabelBackend, QpError, SelectedBackend};
use crate::setup::{PositionSetup, SetupError};
use crate::sim::AgentParams;

/// A scenario that cannot be run.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The TOML text does not parse into a scenario (toml's message, with
    /// the line and column).
    #[error("cannot read the scenario: {0}")]
    Parse(String),
    /// The text sets no field (empty, or only comments): refused rather
    /// than run as §4.4.
    #[error(
        "the scenario sets no field (the file is empty or only comments); \
         to run §4.4 as it is, use scenarios/paper.toml"
    )]
    Empty,
    /// A field has a value the experiment cannot use: reads
    /// `field = value: expected …`.
    #[error("{field} = {value}: expected {expected}")]
    Invalid {
        /// The field, as a TOML path.
        field: String,
        /// The value found, printed.
        value: String,
        /// What was expected.
        expected: String,
    },
}

/// Where an agent starts: hovering at `(x, y, altitude)` with planar
/// velocity `(v_x, v_y)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentStart {
    /// Planar position `[x, y]`, m.
    #[serde(deserialize_with = "pair::one")]
    pub position: [f64; 2],
    /// Planar velocity `[v_x, v_y]`, m/s.
    #[serde(default, deserialize_with = "pair::one")]
    pub velocity: [f64; 2],
    /// Altitude `z(0)`, m (§4.4: 5 m).
    #[serde(default = "default_altitude")]
    pub altitude: f64,
}

/// toml's error on one line: `line L, column C: message`.
fn parse_error(text: &str, e: &toml::de::Error) -> ScenarioError {
    let message = e.message().trim_end();
    ScenarioError::Parse(match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message.to_owned(),
    })
}

/// Planar points `[x, y]` read with exactly two values (serde's `[f64; 2]`
/// would drop a third silently).
mod pair {
    use serde::de::{Deserializer, Error};
    use serde::Deserialize;

    fn exact<E: Error>(v: Vec<f64>) -> Result<[f64; 2], E> {
        <[f64; 2]>::try_from(v.as_slice())
            .map_err(|_| E::invalid_length(v.len(), &"2 values [x, y]"))
    }

    pub(super) fn one<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
        exact(Vec::<f64>::deserialize(d)?)
    }

    pub(super) fn many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
        Vec::<Vec<f64>>::deserialize(d)?
            .into_iter()
            .map(exact)
            .collect()
    }
}

fn default_altitude() -> f64 {
    paper::ALTITUDE
}

/// Which QP back end solves (10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpBackendChoice {
    /// clarabel's interior-point method, the reference.
    Clarabel,
    /// The dual active-set method of `qp::active_set`, warm-started.
    ActiveSet,
}

/// The deployment region `W` as the vertices of a convex polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Vertices `[x, y]` in order, m.
    #[serde(deserialize_with = "pair::many")]
    pub vertices: Vec<[f64; 2]>,
}

/// Simulation timing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Simulated time, s (§4.4: 30 s, the span of Fig. 3); a whole number
    /// (at least one) of `T_out`.
    pub duration: f64,
    /// Outer (CCMPC) period `T_s^out`, s (§4.2: 0.2 s).
    pub T_out: f64,
    /// Inner period `T_s^in`, s (§4.2: 1 ms); must divide `T_out`.
    pub T_in: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            duration: paper::DURATION,
            T_out: paper::T_OUT,
            T_in: paper::T_IN,
        }
    }
}

/// Noise levels and the seed of every draw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Diagonal of `Σ_d` (§4.1: `(0.001, 0.025, 0.001, 0.025)`).
    pub Sigma_d: Vec<f64>,
    /// Diagonal of `Σ_γ` (§4.1: `(0.0011, 0.0011)`).
    pub Sigma_gamma: Vec<f64>,
    /// `false` simulates without noise (the controller still assumes it).
    pub enabled: bool,
    /// Seed of the noise generator (ChaCha8).
    pub seed: u64,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            Sigma_d: paper::SIGMA_D_DIAG.to_vec(),
            Sigma_gamma: vec![paper::SIGMA_GAMMA; 2],
            enabled: true,
            seed: 2020,
        }
    }
}

/// The known perturbation: `μ_d = mu_d` for `start ≤ t < end`, zero
/// otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gust {
    /// Start time, s (§4.4: 12 s).
    pub start: f64,
    /// End time, s (§4.4: 20 s).
    pub end: f64,
    /// `μ_d` during the gust (§4.4: `(0, 2, 0, 2)`).
    pub mu_d: Vec<f64>,
}

impl Default for Gust {
    fn default() -> Self {
        Self {
            start: paper::GUST_START,
            end: paper::GUST_END,
            mu_d: paper::GUST_MU_D.to_vec(),
        }
    }
}

impl Gust {
    /// `μ_d(t)`.
    #[must_use]
    pub fn mu_d(&self, t: f64) -> Vec<f64> {
        if t >= self.start && t < self.end {
            self.mu_d.clone()
        } else {
            vec![0.0; self.mu_d.len()]
        }
    }
}

/// The controller and the two observers of §4.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Horizon `N_p` (10).
    pub N_p: usize,
    /// Chance level `P` (0.999).
    pub P: f64,
    /// Diagonal of the per-step state weight (`(10, 1, 10, 1)`).
    pub Q_step: Vec<f64>,
    /// Diagonal of the per-step input weight (`(100, 100)`).
    pub R_step: Vec<f64>,
    /// Bound on each angle command, degrees (30).
    pub u_max_deg: f64,
    /// How the input becomes the angle references (`"linear"` by default,
    /// the paper's; `"exact_tilt"`; [`crate::ext_input_map`]) (extension
    /// beyond the paper).
    pub input_map: InputMap,
    /// Diagonal of the LQE weight `Q` of the prediction observer `L`
    /// (`100 I₄`).
    pub prediction_lqe_Q: Vec<f64>,
    /// Diagonal of its `R` (`I₂`).
    pub prediction_lqe_R: Vec<f64>,
    /// Diagonal of the LQE weight `Q` of the 1 ms observer (`10 I₄`).
    pub fast_lqe_Q: Vec<f64>,
    /// Diagonal of its `R` (`I₂`).
    pub fast_lqe_R: Vec<f64>,
    /// How `μ_ε` is obtained.
    pub mu_eps: MuEpsPolicy,
    /// The objective point.
    pub target: TargetPolicy,
    /// What to apply when a QP has no optimum.
    pub infeasible: InfeasiblePolicy,
    /// The QP back end.
    pub qp_backend: QpBackendChoice,
    /// How each agent computes its Chebyshev centre (`"clarabel"` by
    /// default; `"enumeration"`, an extension for speed;
    /// [`crate::CentreRoute`]).
    pub centre_lp: CentreRoute,
    /// The tightening policy (`"paper"` by default; [`crate::ext_tightening`])
    /// (extension beyond the paper).
    pub tightening: Tightening,
    /// The settings of `tightening = "risk_allocation"` (a table
    /// `[controller.risk_allocation]`).
    pub risk_allocation: RiskAllocationSettings,
    /// The L1 weight `ρ` ([`SoftWeights::rho`]) of `infeasible = "soften"`
    /// (default [`crate::ext_soft_constraints::DEFAULT_RHO`]; ignored
    /// otherwise) (extension beyond the paper).
    pub soften_weight: f64,
    /// How the gust's mean enters the controller and the observers (`"paper"`
    /// by default, `"feedforward"`, `"estimated"`; [`crate::ext_offset_free`])
    /// (extension beyond the paper).
    pub disturbance: DisturbancePolicy,
    /// Diagonal of the disturbance's LQE weight `Q_d` in the augmented
    /// prediction observer ([`crate::ext_offset_free::augmented_setup`];
    /// default [`ext_offset_free::DEFAULT_PREDICTION_Q_D`] per axis) (extension
    /// beyond the paper, `disturbance = "estimated"`).
    pub prediction_disturbance_lqe_Q: Vec<f64>,
    /// The same for the augmented 1 ms observer (default
    /// [`ext_offset_free::DEFAULT_FAST_Q_D`]).
    pub fast_disturbance_lqe_Q: Vec<f64>,
    /// Diagonal of `Σ_w`, the intensity of the disturbance's random walk in
    /// the augmented model, (m/s²)²/s; it enters `Σ_δ`, hence Proposition 1
    /// and (15)–(16) (default [`ext_offset_free::DEFAULT_DISTURBANCE_WALK`]).
    pub disturbance_walk: Vec<f64>,
    /// Whether the closed loop is made safe by construction (`"none"` by
    /// default, `"recursive"`; [`crate::ext_safeguard`], `docs/safety.md`)
    /// (extension beyond the paper).
    pub safeguard: Safeguard,
    /// The safety radius `r`, m (default 0; [`CcmpcSettings::safety_radius`])
    /// (extension beyond the paper, `safeguard = "recursive"`).
    pub safety_radius: f64,
}

impl ControllerConfig {
    /// The CCMPC settings (the angle bound in radians; with
    /// `infeasible = "soften"`, [`SoftWeights::default`] with
    /// `ρ = soften_weight`).
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::Scenario;
    /// use ccmpc::ext_tightening::Tightening;
    /// let s = Scenario::from_toml("[controller]\ntightening = \"bonferroni\"\n").unwrap();
    /// assert_eq!(s.controller.settings().tightening, Tightening::Bonferroni);
    /// assert_eq!(Scenario::default().controller.settings().tightening, Tightening::Paper);
    /// let s = Scenario::from_toml("[controller]\ninfeasible = \"soften\"\nsoften_weight = 500.0\n").unwrap();
    /// assert_eq!(s.controller.settings().soften.map(|w| w.rho), Some(500.0));
    /// assert_eq!(Scenario::default().controller.settings().soften, None);
    /// ```
    #[must_use]
    pub fn settings(&self) -> CcmpcSettings {
        let m = self.R_step.len();
        CcmpcSettings {
            N_p: self.N_p,
            P: self.P,
            Q_step: diag(&self.Q_step),
            R_step: diag(&self.R_step),
            u_max: DVector::from_element(
                m,
                self.input_map.input_bound(self.u_max_deg.to_radians()),
            ),
            tightening: self.tightening,
            risk_allocation: self.risk_allocation,
            soften: (self.infeasible == InfeasiblePolicy::Soften)
                .then(|| SoftWeights::default().with_rho(self.soften_weight)),
            disturbance: self.disturbance,
            safeguard: self.safeguard,
            safety_radius: self.safety_radius,
        }
    }

    /// The LQE weights of the prediction observer `L`.
    #[must_use]
    pub fn prediction_weights(&self) -> LqeWeights {
        LqeWeights {
            Q: diag(&self.prediction_lqe_Q),
            R: diag(&self.prediction_lqe_R),
        }
    }

    /// The LQE weights of the 1 ms observer.
    #[must_use]
    pub fn fast_weights(&self) -> LqeWeights {
        LqeWeights {
            Q: diag(&self.fast_lqe_Q),
            R: diag(&self.fast_lqe_R),
        }
    }

    /// The agents' policies.
    #[must_use]
    pub fn policies(&self) -> AgentPolicies {
        AgentPolicies {
            mu_eps: self.mu_eps,
            target: self.target,
            infeasible: self.infeasible,
            centre: self.centre_lp,
        }
    }
}

/// The diagonal matrix of `v`.
pub(crate) fn diag(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_column_slice(v))
}

impl QpBackendChoice {
    /// A fresh back end of this kind, with default settings.
    ///
    /// # Errors
    /// [`QpError`] if its settings are refused (not with the defaults).
    pub fn backend(self) -> Result<SelectedBackend, QpError> {
        Ok(match self {
            QpBackendChoice::Clarabel => SelectedBackend::Clarabel(ClarabelBackend::default()),
            QpBackendChoice::ActiveSet => {
                SelectedBackend::ActiveSet(Box::new(ActiveSetBackend::new(Default::default())?))
            }
        })
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            N_p: paper::N_P,
            P: paper::P,
            Q_step: paper::Q_STEP_DIAG.to_vec(),
            R_step: paper::R_STEP_DIAG.to_vec(),
            u_max_deg: paper::U_MAX_DEG,
            input_map: InputMap::default(),
            prediction_lqe_Q: vec![paper::PREDICTION_LQE_Q; 4],
            prediction_lqe_R: vec![paper::PREDICTION_LQE_R; 2],
            fast_lqe_Q: vec![paper::FAST_LQE_Q; 4],
            fast_lqe_R: vec![paper::FAST_LQE_R; 2],
            mu_eps: MuEpsPolicy::Propagated,
            target: TargetPolicy::Paper,
            infeasible: InfeasiblePolicy::ShiftPreviousPlan,
            qp_backend: QpBackendChoice::Clarabel,
            centre_lp: CentreRoute::Clarabel,
            tightening: Tightening::Paper,
            risk_allocation: RiskAllocationSettings::default(),
            soften_weight: SoftWeights::default().rho,
            disturbance: DisturbancePolicy::default(),
            prediction_disturbance_lqe_Q: vec![ext_offset_free::DEFAULT_PREDICTION_Q_D; 2],
            fast_disturbance_lqe_Q: vec![ext_offset_free::DEFAULT_FAST_Q_D; 2],
            disturbance_walk: vec![ext_offset_free::DEFAULT_DISTURBANCE_WALK; 2],
            safeguard: Safeguard::None,
            safety_radius: 0.0,
        }
    }
}

/// A complete experiment. `Scenario::default()` is §4.4 of the paper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A name for reports.
    #[serde(default = "default_name")]
    pub name: String,
    /// The region `W`.
    #[serde(default = "default_region")]
    pub region: Region,
    /// The agents' starts, one entry per agent.
    #[serde(default = "default_agents")]
    pub agents: Vec<AgentStart>,
    /// Timing.
    #[serde(default)]
    pub timing: Timing,
    /// Noise.
    #[serde(default)]
    pub noise: Noise,
    /// The gust.
    #[serde(default)]
    pub gust: Gust,
    /// Controller and observers.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// The quadrotor, its inner loops and the reference limits
    /// (`T_s_in` there is overridden by `timing.T_in`).
    #[serde(default)]
    pub quadrotor: AgentParams,
}

fn default_name() -> String {
    "paper-4.4".to_owned()
}

fn default_region() -> Region {
    let h = paper::REGION_HALF_WIDTH;
    Region {
        vertices: vec![[-h, -h], [h, -h], [h, h], [-h, h]],
    }
}

fn default_agents() -> Vec<AgentStart> {
    paper::STARTS
        .iter()
        .map(|&position| AgentStart {
            position,
            velocity: [0.0, 0.0],
            altitude: paper::ALTITUDE,
        })
        .collect()
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: default_name(),
            region: default_region(),
            agents: default_agents(),
            timing: Timing::default(),
            noise: Noise::default(),
            gust: Gust::default(),
            controller: ControllerConfig::default(),
            quadrotor: AgentParams::default(),
        }
    }
}

impl Scenario {
    /// The position subsystem of the scenario's quadrotor at `T_s`, with
    /// observer weights `weights` and the scenario's noise.
    ///
    /// # Errors
    /// [`SetupError`] if the data are invalid.
    pub fn position_setup(
        &self,
        T_s: f64,
        weights: &LqeWeights,
    ) -> Result<PositionSetup, SetupError> {
        PositionSetup::new(
            T_s,
            self.quadrotor.quadrotor.g,
            weights,
            &DVector::from_column_slice(&self.noise.Sigma_d),
            &DVector::from_column_slice(&self.noise.Sigma_gamma),
        )
    }

    /// Reads and validates a scenario from TOML; absent fields take their
    /// §4.4 values, unknown fields are an error.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for text that is not a scenario (an unknown
    /// field, a position without exactly two values, …);
    /// [`ScenarioError::Empty`] if it sets no field;
    /// [`ScenarioError::Invalid`] if [`Scenario::validate`] fails.
    ///
    /// # Example
    /// ```
    /// use ccmpc::experiment::Scenario;
    /// let s = Scenario::from_toml("name = \"short\"\n[timing]\nduration = 1.0\n").unwrap();
    /// assert_eq!(s.agents.len(), 4);
    /// assert!(Scenario::from_toml("[timing]\nduraton = 1.0\n").is_err()); // typo
    /// ```
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| parse_error(text, &e))?;
        if toml::from_str::<toml::Table>(text).is_ok_and(|t| t.is_empty()) {
            return Err(ScenarioError::Empty);
        }
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_section_4_4() {
        let s = Scenario::default();
        assert!(s.validate().is_ok());
        assert_eq!(s.agents.len(), 4);
        assert_eq!(s.agents[1].position.map(|v| v.to_string()), ["1", "-1"]);
        assert_eq!(s.gust.mu_d(11.9), vec![0.0; 4]);
        assert_eq!(s.gust.mu_d(12.0), vec![0.0, 2.0, 0.0, 2.0]);
        assert_eq!(s.gust.mu_d(20.0), vec![0.0; 4]);
        // A TOML round trip keeps every field.
        let text = toml::to_string(&s).unwrap();
        assert_eq!(Scenario::from_toml(&text).unwrap(), s);
        assert_eq!(s.controller.tightening, Tightening::Paper);
        let s = Scenario::from_toml(
            "[controller]\ntightening = \"risk_allocation\"\n[controller.risk_allocation]\nmax_iterations = 3\n",
        )
        .unwrap();
        let settings = s.controller.settings();
        assert_eq!(settings.tightening, Tightening::RiskAllocation);
        assert_eq!(settings.risk_allocation.max_iterations, 3);
    }

    #[test]
    fn bad_values_name_their_field() {
        let err = Scenario::from_toml("[timing]\nT_in = 0.003\n").unwrap_err();
        assert_eq!(
            err.to_string(),
            "timing.T_out = 0.2: expected a whole number of timing.T_in = 0.003 s"
        );
        let err = Scenario::from_toml("[noise]\nSigma_gamma = [0.1]\n").unwrap_err();
        assert!(err.to_string().contains("noise.Sigma_gamma"), "{err}");
        let err = Scenario::from_toml("[controller]\nmu_eps = \"guess\"\n").unwrap_err();
        assert!(matches!(err, ScenarioError::Parse(_)));
        let err = Scenario::from_toml("[controller]\ntightening = \"chebyshev\"\n").unwrap_err();
        assert!(err.to_string().contains("chebyshev"), "{err}");
        let err = Scenario::from_toml("[controller.risk_allocation]\nlambda = 2.0\n").unwrap_err();
        assert!(
            err.to_string().contains("controller.risk_allocation"),
            "{err}"
        );
    }
}
