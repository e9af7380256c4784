//! Experiment configs (configs/star.toml and the like): the trajectory and the simulation rates.

use quad_dynamics::SimOptions;
use serde::{Deserialize, Serialize};

use crate::trajectory::TrajectoryConfig;

/// The `[sim]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Controller rate, Hz.
    pub tick_hz: f64,
    /// Largest plant substep, s.
    pub substep_s: f64,
}

impl SimConfig {
    /// Simulation options with these rates (the duration comes from the trajectory).
    pub fn options(&self) -> SimOptions {
        SimOptions { tick_hz: self.tick_hz, substep_s: self.substep_s, ..SimOptions::default() }
    }
}

/// An experiment config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// The reference trajectory.
    pub trajectory: TrajectoryConfig,
    /// Simulation rates.
    pub sim: SimConfig,
}

/// configs/star.toml, compiled in.
pub const STAR_TOML: &str = include_str!("../../../configs/star.toml");

impl ExperimentConfig {
    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// The embedded default (configs/star.toml).
    pub fn star() -> Self {
        Self::from_toml(STAR_TOML).expect("the bundled star config parses")
    }
}
