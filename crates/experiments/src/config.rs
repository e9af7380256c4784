//! Experiment configs (configs/star.toml and the like): the trajectory and the simulation rates.

use quad_dynamics::SimOptions;
use serde::{Deserialize, Serialize};

use crate::conditions::ConditionsConfig;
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
    /// What `quadpinn run` flies (the defaults of [`RunConfig`] when absent).
    #[serde(default)]
    pub run: RunConfig,
    /// The realistic conditions `quadpinn run` flies every controller in beside the ideal world,
    /// and `quadpinn fly --config-conditions` and `quadpinn tune --realistic` fly in (ideal when
    /// absent).
    #[serde(default, skip_serializing_if = "ConditionsConfig::is_default")]
    pub conditions: ConditionsConfig,
}

/// Which optimizer trains a PINN in `quadpinn run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunOptimizer {
    /// Adam from `adam_lr` decaying exponentially to a tenth of it.
    Adam,
    /// SGD with the paper's momentum 0.99 at its stable rate (sweep).
    Sgd,
    /// RLFGD (spec defaults) at its stable rate.
    Rlfgd,
    /// CFGD at its stable rate.
    Cfgd,
    /// GLFGD at its stable rate.
    Glfgd,
}

impl RunOptimizer {
    /// The name in tables: `SGD`, `Adam`, `RLFGD`, `CFGD`, `GLFGD`.
    pub fn label(self) -> &'static str {
        match self {
            Self::Adam => "Adam",
            Self::Sgd => "SGD",
            Self::Rlfgd => "RLFGD",
            Self::Cfgd => "CFGD",
            Self::Glfgd => "GLFGD",
        }
    }

    /// Every optimizer.
    pub const ALL: [RunOptimizer; 5] =
        [RunOptimizer::Adam, RunOptimizer::Sgd, RunOptimizer::Rlfgd, RunOptimizer::Cfgd, RunOptimizer::Glfgd];

    /// The name used in configs: `adam`, `sgd`, `rlfgd`, `cfgd`, `glfgd`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Adam => "adam",
            Self::Sgd => "sgd",
            Self::Rlfgd => "rlfgd",
            Self::Cfgd => "cfgd",
            Self::Glfgd => "glfgd",
        }
    }

    /// Parses [`RunOptimizer::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.name() == name)
    }
}

/// The `[run]` section: the baselines, the PINN and its training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Base seed (network initialisation).
    pub seed: u64,
    /// Baseline controller files: names of the bundled files in configs/controllers (without
    /// `.toml`) or paths.
    pub controllers: Vec<String>,
    /// The cascade the PINN controller closes around its plan.
    pub pinn_cascade: String,
    /// Optimizers to train the PINN with, one PINN each.
    pub optimizers: Vec<RunOptimizer>,
    /// Training epochs.
    pub epochs: usize,
    /// Collocation points.
    pub points: usize,
    /// Hidden layers of the network.
    pub hidden: Vec<usize>,
    /// Adam's initial learning rate.
    pub adam_lr: f64,
    /// The order alpha of the fractional optimizers, in (0, 2).
    pub frac_order: f64,
    /// The log grid of the stability sweep for the other optimizers: `[lo, hi]` and points per decade.
    pub sweep_lr: [f64; 2],
    /// Points per decade of the sweep.
    pub sweep_per_decade: usize,
    /// Epochs of each sweep run.
    pub sweep_epochs: usize,
    /// Back-offs allowed in a tuned training: at a divergence the lowest-loss weights are
    /// restored and the rate lowered by one step of the sweep's grid (0: a divergence ends it).
    pub backoffs: usize,
    /// L-BFGS iterations in f64 after each tuned training (0: none).
    pub lbfgs_iters: usize,
    /// Gradient differences L-BFGS keeps.
    pub lbfgs_memory: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            controllers: vec!["pid-tuned".into(), "fopid-tuned".into(), "pidff-tuned".into()],
            pinn_cascade: "pid-tuned".into(),
            optimizers: vec![RunOptimizer::Adam, RunOptimizer::Glfgd],
            epochs: 10_000,
            points: 256,
            hidden: vec![128; 6],
            adam_lr: 1e-3,
            frac_order: 1.5,
            sweep_lr: [1e-7, 1e-3],
            sweep_per_decade: 2,
            sweep_epochs: 200,
            backoffs: 0,
            lbfgs_iters: 0,
            lbfgs_memory: 10,
        }
    }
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
