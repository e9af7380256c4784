//! The grid file: an experiment config (configs/ablation.toml's `[trajectory]`, `[sim]`, `[run]`,
//! `[conditions]`) with the `[grid]` axes.

use serde::{Deserialize, Serialize};

use flight::conditions::ConditionsConfig;
use flight::config::{ExperimentConfig, RunConfig, RunOptimizer, SimConfig};
use flight::trajectory::TrajectoryConfig;

use super::GridError;

/// configs/ablation.toml, compiled in: the paper's grid.
pub const ABLATION_TOML: &str = include_str!("../../../../configs/ablation.toml");

/// The two kinds of PINN cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hyper {
    /// The plain network of the paper (no named options, unit weights) at the paper's optimizer
    /// settings (`grid.paper_lr`, momentum 0.99, constant rate, the last epoch's weights).
    Paper,
    /// The named options of the spec; every optimizer at the largest stable rate of its sweep,
    /// constant, with up to `run.backoffs` back-offs; the lowest-loss weights.
    Tuned,
}

impl Hyper {
    /// `paper` or `tuned`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Tuned => "tuned",
        }
    }
}

/// The `[grid]` section: the axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridAxes {
    /// Activations (`tanh`, `sigmoid`, `sin`, `softplus`).
    pub activations: Vec<String>,
    /// Numbers of hidden layers.
    pub depths: Vec<usize>,
    /// Neurons per hidden layer.
    pub width: usize,
    /// Optimizers.
    pub optimizers: Vec<RunOptimizer>,
    /// Hyperparameter kinds.
    pub hyper: Vec<Hyper>,
    /// Seeds per cell.
    pub seeds: usize,
    /// The paper's learning rate, for every optimizer of the paper cells.
    pub paper_lr: f64,
}

/// A grid file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// The reference trajectory.
    pub trajectory: TrajectoryConfig,
    /// Simulation rates.
    pub sim: SimConfig,
    /// Baselines, the PINN cascade and the training settings shared by every cell
    /// (`run.hidden` and `run.optimizers` are the grid's axes instead).
    #[serde(default)]
    pub run: RunConfig,
    /// The axes.
    pub grid: GridAxes,
    /// The conditions every flight of the grid flies in (ideal when absent; the PINNs are trained
    /// on the nominal model whatever the conditions).
    #[serde(default, skip_serializing_if = "ConditionsConfig::is_default")]
    pub conditions: ConditionsConfig,
}

/// Keys of `[run]` that a grid file may not set: the axes replace them.
const AXIS_KEYS: [(&str, &str); 2] =
    [("hidden", "grid.depths and grid.width"), ("optimizers", "grid.optimizers")];

impl GridConfig {
    /// Parses a grid file.
    pub fn from_toml(text: &str) -> Result<Self, GridError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| GridError::Toml(e.to_string()))?;
        if let Some(run) = table.get("run").and_then(toml::Value::as_table) {
            for (key, instead) in AXIS_KEYS {
                if run.contains_key(key) {
                    return Err(GridError::invalid(
                        format!("run.{key}"),
                        "set".into(),
                        format!("absent in a grid file: {instead} set it per cell"),
                    ));
                }
            }
        }
        toml::from_str(text).map_err(|e| GridError::Toml(e.to_string()))
    }

    /// The paper's grid (configs/ablation.toml).
    pub fn paper() -> Self {
        Self::from_toml(ABLATION_TOML).expect("the bundled grid parses")
    }

    /// The resolved grid as TOML, as written to `grid.toml` (without the unused axis keys of
    /// `[run]`, so that it parses back with [`GridConfig::from_toml`]).
    pub fn to_toml(&self) -> String {
        let mut table = toml::Table::try_from(self).expect("a grid serializes");
        if let Some(run) = table.get_mut("run").and_then(toml::Value::as_table_mut) {
            for (key, _) in AXIS_KEYS {
                run.remove(key);
            }
        }
        toml::to_string(&table).expect("a table serializes")
    }

    pub(super) fn experiment(&self) -> ExperimentConfig {
        ExperimentConfig {
            trajectory: self.trajectory.clone(),
            sim: self.sim,
            run: self.run.clone(),
            conditions: self.conditions.clone(),
        }
    }
}
