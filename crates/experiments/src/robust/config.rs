//! The study file: an experiment config with `[study]`, `[[condition]]` and `[[sweep]]`.

use serde::{Deserialize, Serialize};

use flight::CrashLimits;
use flight::conditions::ConditionsConfig;
use flight::config::{ExperimentConfig, RunConfig, SimConfig};
use flight::trajectory::TrajectoryConfig;

use super::StudyError;

/// configs/robust.toml, compiled in: the default study.
pub const ROBUST_TOML: &str = include_str!("../../../../configs/robust.toml");

/// The `[study]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Seeds per condition and controller (at least 2, for a confidence interval).
    pub seeds: usize,
    /// The first flight seed.
    #[serde(default)]
    pub base_seed: u64,
    /// What counts as a crash.
    #[serde(default)]
    pub crash: CrashLimits,
    /// The cascades each trained PINN is flown inside, one PINN controller each (default: just
    /// `run.pinn_cascade`); the network is trained once whatever its cascade.
    #[serde(default)]
    pub pinn_cascades: Vec<String>,
}

/// The swept parameter of a `[[sweep]]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepParameter {
    /// The Dryden wind speed at 6 m, m/s (0: still air), on the base condition's air.
    #[serde(rename = "wind_speed_6m_m_s")]
    WindSpeed6mMS,
    /// `mismatch.mass_factor`.
    MassFactor,
}

impl SweepParameter {
    /// Axis label of the sweep's figure.
    pub fn label(self) -> &'static str {
        match self {
            Self::WindSpeed6mMS => "Dryden wind speed at 6 m (m/s)",
            Self::MassFactor => "flown mass / nominal mass",
        }
    }
}

/// A `[[sweep]]`: the base condition with one parameter set to each value in turn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepConfig {
    /// Name (the conditions are named `NAME=VALUE`).
    pub name: String,
    /// The name of the `[[condition]]` it starts from.
    pub base: String,
    /// What it varies.
    pub parameter: SweepParameter,
    /// The values.
    pub values: Vec<f64>,
}

/// A study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustConfig {
    /// The reference trajectory.
    pub trajectory: TrajectoryConfig,
    /// Simulation rates.
    pub sim: SimConfig,
    /// Baselines, the PINN cascade, the PINN optimizers and their training.
    #[serde(default)]
    pub run: RunConfig,
    /// Seeds and crash limits.
    pub study: StudyConfig,
    /// The conditions.
    #[serde(default)]
    pub condition: Vec<ConditionsConfig>,
    /// The sweeps.
    #[serde(default)]
    pub sweep: Vec<SweepConfig>,
}

impl RobustConfig {
    /// Parses a study file.
    pub fn from_toml(text: &str) -> Result<Self, StudyError> {
        toml::from_str(text).map_err(|e| StudyError::Toml(e.to_string()))
    }

    /// The default study (configs/robust.toml).
    pub fn default_study() -> Self {
        Self::from_toml(ROBUST_TOML).expect("the bundled study parses")
    }

    /// The resolved study as TOML, as written to `study.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a study serializes")
    }

    pub(super) fn experiment(&self) -> ExperimentConfig {
        ExperimentConfig {
            trajectory: self.trajectory.clone(),
            sim: self.sim,
            run: self.run.clone(),
            conditions: ConditionsConfig::default(),
        }
    }
}
