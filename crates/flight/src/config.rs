//! Experiment configs (configs/star.toml and the like): the trajectory, the simulation rates, the
//! `[run]` section (the controllers and the PINN recipe) and the `[conditions]`; [`prepare`]
//! validates one and resolves its controllers before any work.

use control_pid::{AnyController, Cascade};
use quad_dynamics::{SimOptions, Vehicle};
use serde::{Deserialize, Serialize};

use crate::RunError;
use crate::conditions::{Conditions, ConditionsConfig};
use crate::controllers::{resolve_cascade, resolve_controller};
use crate::training::{
    MAX_BACKOFFS, MAX_EPOCHS, MAX_LBFGS_MEMORY, MAX_SWEEP_RATES, check_lbfgs_size, check_training_size,
};
use crate::trajectory::{Path, TrajectoryConfig};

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
    /// The cascade tuned for `[conditions]` (e.g. `pid-realistic`): each trained PINN is flown in
    /// the conditions around it too, a row named `PINN (...) in NAME` beside the one around
    /// `pinn_cascade` (the robustness study does the same); empty (the default): none.
    pub pinn_realistic_cascade: String,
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
            pinn_realistic_cascade: String::new(),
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

/// A validated run: the trajectory, the named baseline cascades and the PINN's cascade.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The reference trajectory.
    pub path: Path,
    /// Baselines by name.
    pub baselines: Vec<(String, AnyController)>,
    /// The cascade the PINN controller closes.
    pub pinn_cascade: Cascade,
    /// `[run] pinn_realistic_cascade` by name, when given.
    pub pinn_realistic_cascade: Option<(String, Cascade)>,
    /// The config's `[conditions]`, validated (the ideal world when absent).
    pub conditions: Conditions,
}

/// Validates the `[run]` section and resolves the controllers before any work starts.
/// `read(name)` returns the text of a non-bundled controller (a path).
pub fn prepare(
    cfg: &ExperimentConfig,
    vehicle: &Vehicle,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<Prepared, RunError> {
    let r = &cfg.run;
    let bad = |name, value: String, expected: &str| {
        Err(RunError::InvalidRun { name, value, expected: expected.to_string() })
    };
    check_training_size(r.epochs, r.points, &r.hidden)?;
    if !(r.adam_lr.is_finite() && r.adam_lr > 0.0) {
        return bad("adam_lr", r.adam_lr.to_string(), "a finite learning rate > 0");
    }
    if !(r.frac_order > 0.0 && r.frac_order < 2.0) {
        return bad("frac_order", r.frac_order.to_string(), "an order alpha in (0, 2)");
    }
    if !(r.sweep_lr[0] > 0.0 && r.sweep_lr[0] < r.sweep_lr[1] && r.sweep_lr[1].is_finite()) {
        return bad("sweep_lr", format!("{:?}", r.sweep_lr), "[lo, hi] with 0 < lo < hi");
    }
    if r.sweep_per_decade == 0 {
        return bad("sweep_per_decade", "0".into(), "at least 1");
    }
    let sweep_points = (r.sweep_lr[1] / r.sweep_lr[0]).log10() * r.sweep_per_decade as f64;
    if sweep_points > MAX_SWEEP_RATES as f64 {
        return bad(
            "sweep_per_decade",
            r.sweep_per_decade.to_string(),
            &format!(
                "at most {MAX_SWEEP_RATES} learning rates in the sweep: <= {} per decade over [{:e}, {:e}]",
                (MAX_SWEEP_RATES as f64 / (r.sweep_lr[1] / r.sweep_lr[0]).log10()).floor(),
                r.sweep_lr[0],
                r.sweep_lr[1]
            ),
        );
    }
    if !(1..=MAX_EPOCHS).contains(&r.sweep_epochs) {
        return bad("sweep_epochs", r.sweep_epochs.to_string(), &format!("1 to {MAX_EPOCHS}"));
    }
    if r.backoffs > MAX_BACKOFFS {
        return bad("backoffs", r.backoffs.to_string(), &format!("0 to {MAX_BACKOFFS}"));
    }
    if r.lbfgs_iters > MAX_EPOCHS {
        return bad("lbfgs_iters", r.lbfgs_iters.to_string(), &format!("0 to {MAX_EPOCHS}"));
    }
    if !(1..=MAX_LBFGS_MEMORY).contains(&r.lbfgs_memory) {
        return bad("lbfgs_memory", r.lbfgs_memory.to_string(), &format!("1 to {MAX_LBFGS_MEMORY}"));
    }
    if r.lbfgs_iters > 0 {
        check_lbfgs_size(r.lbfgs_iters, r.lbfgs_memory, r.points, &r.hidden)?;
    }
    let path = Path::new(&cfg.trajectory)?;
    // The rates against the flight's real length, before any work.
    cfg.sim.options().validate()?;
    SimOptions { duration_s: path.duration(), ..cfg.sim.options() }
        .validate()
        .map_err(|source| RunError::FlightTooLong { duration_s: path.duration(), source })?;
    let dt = 1.0 / cfg.sim.tick_hz;
    let mut baselines = Vec::new();
    for name in &r.controllers {
        baselines.push((name.clone(), resolve_controller(name, vehicle, dt, read)?));
    }
    let pinn_cascade = resolve_cascade(&r.pinn_cascade, vehicle, dt, read)?;
    let pinn_realistic_cascade = match r.pinn_realistic_cascade.as_str() {
        "" => None,
        name => Some((name.to_string(), resolve_cascade(name, vehicle, dt, read)?)),
    };
    let conditions = Conditions::new(cfg.conditions.clone(), &cfg.sim.options(), vehicle)?;
    Ok(Prepared { path, baselines, pinn_cascade, pinn_realistic_cascade, conditions })
}
