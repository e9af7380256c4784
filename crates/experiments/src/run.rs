//! The rows of the tables and the main job (`quadpinn run`). [`Bench`] makes a row: a baseline
//! cascade's flight, a stability sweep, or a PINN's training and its flight as a controller; the
//! main job and the ablation grid ([`crate::grid`]) are both made of it. [`run`] flies the
//! baselines and one PINN per optimizer on the trajectory of an experiment config; tables in
//! Markdown and CSV.

use std::time::Instant;

use rayon::prelude::*;

use control_pid::{AnyController, Cascade, ControlError, ControllerKind};
use fracgrad::{Adam, AdamConfig, AnyOptimizer, FracConfig, FracGd, FracKind, Sgd, SgdConfig};
use pinn_core::{
    Backoff, LbfgsConfig, Schedule, Sweep, TrainConfig, TrainStop, log_grid, refine, stability_sweep, train,
};
use quad_dynamics::{SimOptions, Trajectory, Vehicle};
use serde::{Deserialize, Serialize};

use crate::conditions::{Conditions, ConditionsError};
use crate::config::{ExperimentConfig, RunConfig, RunOptimizer};
use crate::flight::{AXES, Crash, EstimationErrors, Metrics, fly_controller_in, fly_in};
use crate::pinn::{PinnController, PinnOptions, Plan, PlanErrors, build, plan_errors};
use crate::trajectory::{Path, TrajectoryError};

/// The controller files bundled with the program, by name.
pub const BUNDLED_CONTROLLERS: [(&str, &str); 14] = [
    ("pid-reference", include_str!("../../../configs/controllers/pid-reference.toml")),
    ("pid-tuned", include_str!("../../../configs/controllers/pid-tuned.toml")),
    ("fopid-start", include_str!("../../../configs/controllers/fopid-start.toml")),
    ("fopid-tuned", include_str!("../../../configs/controllers/fopid-tuned.toml")),
    ("pidff-reference", include_str!("../../../configs/controllers/pidff-reference.toml")),
    ("pidff-tuned", include_str!("../../../configs/controllers/pidff-tuned.toml")),
    ("pid-realistic", include_str!("../../../configs/controllers/pid-realistic.toml")),
    ("pidff-realistic", include_str!("../../../configs/controllers/pidff-realistic.toml")),
    ("se3-start", include_str!("../../../configs/controllers/se3-start.toml")),
    ("se3-tuned", include_str!("../../../configs/controllers/se3-tuned.toml")),
    ("se3-realistic", include_str!("../../../configs/controllers/se3-realistic.toml")),
    ("lqr-start", include_str!("../../../configs/controllers/lqr-start.toml")),
    ("lqr-tuned", include_str!("../../../configs/controllers/lqr-tuned.toml")),
    ("lqr-realistic", include_str!("../../../configs/controllers/lqr-realistic.toml")),
];

/// Errors before or during a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A controller name that is neither bundled nor a readable `.toml` file.
    #[error("controller `{name}` is not a bundled file ({known}) nor a readable .toml path")]
    UnknownController {
        /// The name given.
        name: String,
        /// The bundled names.
        known: String,
    },
    /// A controller file is invalid.
    #[error("controller `{name}`: {source}")]
    Controller {
        /// Its name.
        name: String,
        /// Why.
        source: ControlError,
    },
    /// The PINN controller's cascade file is of another kind.
    #[error(
        "controller `{name}` is a `{}` controller: the PINN controller closes a cascade (a PID, FOPID or PID+FF file)", kind.as_str()
    )]
    NotACascade {
        /// Its name.
        name: String,
        /// Its kind.
        kind: ControllerKind,
    },
    /// The trajectory is invalid.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// The `[sim]` rates are valid but too fine for a flight as long as the trajectory.
    #[error(
        "the trajectory lasts {duration_s} s (set by its [trajectory] fields), too long a flight for [sim]: {source}"
    )]
    FlightTooLong {
        /// The trajectory's length, s.
        duration_s: f64,
        /// The limit it breaks.
        source: quad_dynamics::DynamicsError,
    },
    /// A `[run]` value is out of range.
    #[error("`run.{name}` = {value} is invalid: expected {expected}")]
    InvalidRun {
        /// Field.
        name: &'static str,
        /// Value.
        value: String,
        /// Allowed.
        expected: String,
    },
    /// The network could not be built.
    #[error(transparent)]
    Pinn(#[from] pinn_core::PinnError),
    /// A baseline flight failed.
    #[error(transparent)]
    Dynamics(#[from] quad_dynamics::DynamicsError),
    /// An optimizer's settings are out of range.
    #[error(transparent)]
    Optimizer(#[from] fracgrad::FracError),
    /// A trained network's weights do not load.
    #[error("weights: {0}")]
    Weights(#[from] pinn_core::weights::WeightsError),
    /// The `[conditions]` section is invalid.
    #[error("[conditions]: {0}")]
    Conditions(#[from] ConditionsError),
}

/// The text of a controller by bundled name, or read from a path (the caller does the IO).
pub fn bundled_controller(name: &str) -> Option<&'static str> {
    BUNDLED_CONTROLLERS.iter().find(|b| b.0 == name).map(|b| b.1)
}

/// How a row ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Trained (PINN rows) and flown to the end.
    Ok,
    /// Training diverged (see the status for the epoch and the reason); nothing was flown.
    Diverged,
    /// The stability sweep found no stable learning rate; nothing was trained.
    NoStableRate,
    /// The flight stopped (a non-finite state).
    FlightFailed,
    /// Trained without diverging but stuck: its plan travels less than [`PLATEAU_MOTION_RATIO`]
    /// of the reference's path (it stands still or parks at a fixed point). Flown and recorded,
    /// but kept out of the means and counted like a divergence.
    Plateau,
}

/// Below this [`PlanErrors::motion_ratio`] a trained plan is a [`Outcome::Plateau`].
pub const PLATEAU_MOTION_RATIO: f64 = 0.1;

/// Wall times of a row, s. The only fields of a row that differ between two runs of the same
/// config.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Training (and, in `quadpinn run`, its stability sweep).
    pub train_s: f64,
    /// The flight.
    pub flight_s: f64,
}

/// One row of the tables.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRow {
    /// `PID (pid-tuned)`, `PINN (Adam)`, ...
    pub model: String,
    /// The conditions of the flight (`ideal`, or the name of the config's `[conditions]`).
    #[serde(default = "ideal")]
    pub condition: String,
    /// How it ended.
    pub outcome: Outcome,
    /// `ok`, or what went wrong (`diverged at epoch 2 (...)`).
    pub status: String,
    /// Learning rate used (PINN rows).
    pub lr: Option<f64>,
    /// Epochs trained (PINN rows).
    pub epochs_run: usize,
    /// The lowest training loss and its epoch (PINN rows).
    pub best_loss: Option<(f64, usize)>,
    /// Flight metrics (absent when nothing was flown).
    pub metrics: Option<Metrics>,
    /// Plan errors against the reference (PINN rows).
    pub plan: Option<PlanErrors>,
    /// The first crash-limit violation of the flight, if any.
    #[serde(default)]
    pub crash: Option<Crash>,
    /// How far the estimate the controller flew on was from the truth (EKF in the loop).
    #[serde(default)]
    pub estimation: Option<EstimationErrors>,
    /// Wall times.
    pub timing: Timing,
    /// Back-offs of a tuned training: the epoch of each divergence and the rate from then on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub backoffs: Vec<(usize, f64)>,
    /// The L-BFGS stage after the optimizer, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lbfgs: Option<LbfgsRecord>,
    /// The flown trajectory.
    #[serde(skip)]
    pub record: Option<Trajectory>,
    /// The trained network as a weights file (`pinn_core::weights`), for PINN rows that trained.
    #[serde(skip)]
    pub weights: Option<String>,
}

fn ideal() -> String {
    "ideal".into()
}

/// What an L-BFGS stage did (`pinn_core::RefineOutcome` without the weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LbfgsRecord {
    /// Iterations (absent when the line search gave up: argmin returns no count then).
    pub iterations: Option<usize>,
    /// Loss-and-gradient evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop: String,
}

impl RunRow {
    /// Whether a PINN row trained to the end, plateau included (its flight may still have failed).
    pub fn trained(&self) -> bool {
        matches!(self.outcome, Outcome::Ok | Outcome::FlightFailed | Outcome::Plateau)
    }

    pub(crate) fn unflown(
        model: String,
        outcome: Outcome,
        status: String,
        lr: Option<f64>,
        train_s: f64,
    ) -> Self {
        Self {
            model,
            condition: ideal(),
            outcome,
            status,
            lr,
            epochs_run: 0,
            best_loss: None,
            metrics: None,
            plan: None,
            crash: None,
            estimation: None,
            timing: Timing { train_s, flight_s: 0.0 },
            backoffs: Vec::new(),
            lbfgs: None,
            record: None,
            weights: None,
        }
    }
}

/// What a run reports as it goes.
#[derive(Debug, Clone)]
pub enum RunProgress {
    /// A phase starts.
    Phase(String),
    /// A training epoch finished.
    Epoch {
        /// The training's optimizer (the trainings of a run go side by side, one per optimizer).
        optimizer: RunOptimizer,
        /// Epoch.
        epoch: usize,
        /// Of.
        total: usize,
        /// Loss.
        loss: f64,
    },
}

/// The controller file `name` (bundled, or a path whose text `read` gives) for `vehicle` at the
/// controller period `dt`.
pub fn resolve_controller(
    name: &str,
    vehicle: &Vehicle,
    dt: f64,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<AnyController, RunError> {
    let text = bundled_controller(name).map(str::to_string).or_else(|| read(name)).ok_or_else(|| {
        RunError::UnknownController { name: name.into(), known: BUNDLED_CONTROLLERS.map(|b| b.0).join(", ") }
    })?;
    AnyController::from_toml(&text, vehicle, dt)
        .map_err(|source| RunError::Controller { name: name.into(), source })
}

/// As [`resolve_controller`], for the cascade a PINN controller closes (another kind is refused).
pub fn resolve_cascade(
    name: &str,
    vehicle: &Vehicle,
    dt: f64,
    read: &dyn Fn(&str) -> Option<String>,
) -> Result<Cascade, RunError> {
    match resolve_controller(name, vehicle, dt, read)? {
        AnyController::Cascade(c) => Ok(c),
        other => Err(RunError::NotACascade { name: name.into(), kind: other.kind() }),
    }
}

/// The optimizer of a run at `lr`: Adam with PyTorch's defaults, SGD with the paper's momentum
/// 0.99, the fractional ones with the spec's defaults (momentum 0.99) at order `frac_order`.
pub fn optimizer(kind: RunOptimizer, lr: f64, frac_order: f64) -> Result<AnyOptimizer, fracgrad::FracError> {
    let frac = |k| {
        Ok(AnyOptimizer::Frac(FracGd::new(FracConfig { lr, alpha: frac_order, ..FracConfig::of_kind(k) })?))
    };
    match kind {
        RunOptimizer::Adam => Ok(AnyOptimizer::Adam(Adam::new(AdamConfig { lr, ..AdamConfig::default() })?)),
        RunOptimizer::Sgd => {
            Ok(AnyOptimizer::Sgd(Sgd::new(SgdConfig { lr, momentum: 0.99, ..SgdConfig::default() })?))
        }
        RunOptimizer::Rlfgd => frac(FracKind::RiemannLiouville),
        RunOptimizer::Cfgd => frac(FracKind::Caputo),
        RunOptimizer::Glfgd => frac(FracKind::GrunwaldLetnikov),
    }
}

/// The learning-rate schedule of a run: Adam decays exponentially to a tenth of its rate; the
/// others keep the (swept) rate.
pub fn schedule(kind: RunOptimizer) -> Schedule {
    if kind == RunOptimizer::Adam { Schedule::Exponential { final_factor: 0.1 } } else { Schedule::Constant }
}

/// The most training epochs of one PINN.
pub const MAX_EPOCHS: usize = 10_000_000;
/// The most collocation points of one PINN.
pub const MAX_POINTS: usize = 1 << 20;
/// The widest hidden layer.
pub const MAX_WIDTH: usize = 8192;
/// The most hidden layers.
pub const MAX_DEPTH: usize = 64;
/// The most memory one training's network, buffers and optimizer state may take, bytes (a third of
/// the 24 GiB development machine: two trainings at their limit side by side, one per core, and the
/// rest of the process fit; more parallel trainings, as `--jobs` gives, must stay smaller).
pub const MAX_TRAINING_BYTES: f64 = 8.0 * (1u64 << 30) as f64;
/// The most work of one training, in `epochs x points x parameters`: about three days on one core
/// at the speed of `quadpinn run` here (256 points x 10,000 epochs x the 88,202 parameters bounded
/// for the default 6 x 128 network, 2.3e11, take 55 s).
pub const MAX_TRAINING_WORK: f64 = 1e15;
/// The most learning rates of a stability sweep.
pub const MAX_SWEEP_RATES: usize = 1000;
/// The most back-offs of one training (each lowers the rate by a step of the sweep's grid).
pub const MAX_BACKOFFS: usize = 100;
/// The most gradient differences L-BFGS may keep (each a copy of the parameters in f64).
pub const MAX_LBFGS_MEMORY: usize = 1000;

/// The parameters of the PINN's network for `hidden` (input: time and its Fourier features, at
/// most 33; output: the 10 planned quantities), an upper bound used by the size checks.
pub(crate) fn parameter_bound(hidden: &[usize]) -> f64 {
    let mut sizes = vec![33.0];
    sizes.extend(hidden.iter().map(|&w| w as f64));
    sizes.push(10.0);
    sizes.windows(2).map(|w| (w[0] + 1.0) * w[1]).sum()
}

/// The memory of one training at most, bytes, in f64: three streams (value, two time derivatives)
/// of activations and their adjoints per neuron and point, a scratch of the widest layer, and
/// `param_copies` copies of the parameters.
fn training_bytes(points: usize, hidden: &[usize], param_copies: f64) -> f64 {
    let widest = hidden.iter().copied().max().unwrap_or(0) as f64;
    let neurons: f64 = hidden.iter().map(|&w| w as f64).sum();
    8.0 * (6.0 * 3.0 * points as f64 * (neurons + widest) + param_copies * parameter_bound(hidden))
}

/// Checks the size of one training (`run.epochs`, `run.points`, `run.hidden`) against what the
/// machine can do, before any work: each field alone, then the memory and the work together.
pub fn check_training_size(epochs: usize, points: usize, hidden: &[usize]) -> Result<(), RunError> {
    let bad = |name, value: String, expected: String| Err(RunError::InvalidRun { name, value, expected });
    if !(1..=MAX_EPOCHS).contains(&epochs) {
        return bad("epochs", epochs.to_string(), format!("1 to {MAX_EPOCHS}"));
    }
    if !(2..=MAX_POINTS).contains(&points) {
        return bad("points", points.to_string(), format!("2 to {MAX_POINTS}"));
    }
    if hidden.is_empty() || hidden.len() > MAX_DEPTH || hidden.iter().any(|&w| w == 0 || w > MAX_WIDTH) {
        return bad(
            "hidden",
            format!("{hidden:?}"),
            format!("1 to {MAX_DEPTH} layers, each of 1 to {MAX_WIDTH} neurons"),
        );
    }
    let params = parameter_bound(hidden);
    // Eight copies of the parameters: gradient, moments, fractional memory, the best weights kept.
    let bytes = training_bytes(points, hidden, 8.0);
    if bytes > MAX_TRAINING_BYTES {
        return bad(
            "points",
            points.to_string(),
            format!(
                "a training of at most {:.0} GiB: {points} points on hidden {hidden:?} would take about {:.1} GiB; use fewer points or a smaller network",
                MAX_TRAINING_BYTES / (1u64 << 30) as f64,
                bytes / (1u64 << 30) as f64
            ),
        );
    }
    let work = epochs as f64 * points as f64 * params;
    if work > MAX_TRAINING_WORK {
        return bad(
            "epochs",
            epochs.to_string(),
            format!(
                "epochs x points x parameters at most {MAX_TRAINING_WORK:e} (about three days on one core): {epochs} x {points} x {params} = {work:.2e}; at most {} epochs at these points and network",
                (MAX_TRAINING_WORK / (points as f64 * params)).floor()
            ),
        );
    }
    Ok(())
}

/// Checks an L-BFGS stage (`run.lbfgs_iters`, `run.lbfgs_memory`) against the machine, as
/// [`check_training_size`] does the optimizer's epochs: its memory (the f64 network's buffers, two
/// f64 copies of the parameters per remembered pair and a few more for the iterate, its gradient
/// and the best point) and its work (an evaluation in f64 costs about 2.5 f32 epochs; the line
/// search evaluates about 1.05 times per iteration, bounded here by 2).
pub fn check_lbfgs_size(
    iters: usize,
    memory: usize,
    points: usize,
    hidden: &[usize],
) -> Result<(), RunError> {
    let bad = |name, value: String, expected: String| Err(RunError::InvalidRun { name, value, expected });
    let params = parameter_bound(hidden);
    let bytes = training_bytes(points, hidden, 2.0 * memory as f64 + 8.0);
    if bytes > MAX_TRAINING_BYTES {
        return bad(
            "lbfgs_memory",
            memory.to_string(),
            format!(
                "an L-BFGS stage of at most {:.0} GiB: {memory} pairs on hidden {hidden:?} at {points} points would take about {:.1} GiB",
                MAX_TRAINING_BYTES / (1u64 << 30) as f64,
                bytes / (1u64 << 30) as f64
            ),
        );
    }
    let work = 2.0 * 2.5 * iters as f64 * points as f64 * params;
    if work > MAX_TRAINING_WORK {
        return bad(
            "lbfgs_iters",
            iters.to_string(),
            format!(
                "L-BFGS work (2 evaluations of 2.5 epochs per iteration) x points x parameters at most {MAX_TRAINING_WORK:e}: {work:.2e} here"
            ),
        );
    }
    Ok(())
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
    let conditions = Conditions::new(cfg.conditions.clone(), &cfg.sim.options(), vehicle)?;
    Ok(Prepared { path, baselines, pinn_cascade, conditions })
}

/// How one PINN is trained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Training {
    /// The optimizer.
    pub optimizer: RunOptimizer,
    /// Its (initial) learning rate.
    pub lr: f64,
    /// The order of the fractional optimizers.
    pub frac_order: f64,
    /// The learning-rate schedule.
    pub schedule: Schedule,
    /// Keep the lowest-loss weights.
    pub keep_best: bool,
    /// Epochs.
    pub epochs: usize,
    /// Seed of the network's initialisation.
    pub seed: u64,
    /// Back off on divergence instead of stopping.
    pub backoff: Option<Backoff>,
    /// An L-BFGS stage in f64 after the optimizer's epochs.
    pub lbfgs: Option<LbfgsConfig>,
}

impl Training {
    /// A tuned run of `[run]`: the optimizer's schedule ([`schedule`]), the lowest-loss weights,
    /// `run.epochs` and `run.frac_order`; up to `run.backoffs` back-offs by one step of the sweep's
    /// grid (`10^(-1 / sweep_per_decade)`), and `run.lbfgs_iters` of L-BFGS after.
    pub fn tuned(optimizer: RunOptimizer, lr: f64, r: &RunConfig, seed: u64) -> Self {
        Self {
            optimizer,
            lr,
            frac_order: r.frac_order,
            schedule: schedule(optimizer),
            keep_best: true,
            epochs: r.epochs,
            seed,
            backoff: (r.backoffs > 0).then(|| Backoff {
                factor: 10f64.powf(-1.0 / r.sweep_per_decade.max(1) as f64),
                max: r.backoffs,
            }),
            lbfgs: (r.lbfgs_iters > 0).then(|| LbfgsConfig {
                iterations: r.lbfgs_iters,
                memory: r.lbfgs_memory,
                ..LbfgsConfig::default()
            }),
        }
    }

    /// The model's name in tables: `PINN (Adam)`, `PINN (Adam + L-BFGS)`.
    pub fn model(&self) -> String {
        let refine = if self.lbfgs.is_some() { " + L-BFGS" } else { "" };
        format!("PINN ({}{refine})", self.optimizer.label())
    }
}

/// The stability sweep's settings (the `sweep_*` fields of `[run]`).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    /// Learning rates tried.
    pub lrs: Vec<f64>,
    /// Epochs of each short run.
    pub epochs: usize,
}

impl SweepSettings {
    /// The sweep of a `[run]` section.
    pub fn of(r: &RunConfig) -> Self {
        Self { lrs: log_grid(r.sweep_lr[0], r.sweep_lr[1], r.sweep_per_decade), epochs: r.sweep_epochs }
    }
}

/// The flight of a trajectory by the baselines and the PINN controller: everything the rows of
/// `quadpinn run` and of the ablation grid are made of.
#[derive(Debug, Clone, Copy)]
pub struct Bench<'a> {
    /// The vehicle (plant and PINN model).
    pub vehicle: &'a Vehicle,
    /// The reference.
    pub path: &'a Path,
    /// Simulation options.
    pub sim: &'a SimOptions,
    /// The cascade the PINN controller closes.
    pub pinn_cascade: &'a Cascade,
    /// The conditions of the flights (seed 0 for the baselines, the training seed for a PINN).
    pub conditions: &'a Conditions,
}

impl Bench<'_> {
    /// Flies a baseline controller; the model name says PID, FOPID, PID+FF, SE(3) or LQR.
    pub fn baseline(&self, name: &str, controller: &AnyController) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let f = fly_in(controller, self.vehicle, self.path, self.sim, self.conditions, 0)?;
        Ok(RunRow {
            model: format!("{} ({name})", baseline_kind(name, controller)),
            condition: self.conditions.config.label(),
            outcome: Outcome::Ok,
            status: "ok".into(),
            lr: None,
            epochs_run: 0,
            best_loss: None,
            metrics: Some(f.metrics),
            plan: None,
            crash: f.crash,
            estimation: f.estimation,
            timing: Timing { train_s: 0.0, flight_s: t0.elapsed().as_secs_f64() },
            backoffs: Vec::new(),
            lbfgs: None,
            record: Some(f.record),
            weights: None,
        })
    }

    /// `row` (an ideal-world row that flew) flown again under `conditions` with `seed`: a baseline
    /// by its controller, a PINN by its trained network (never retrained). A failed flight is a row
    /// with its outcome.
    pub fn again_in(
        &self,
        row: &RunRow,
        controller: Option<&AnyController>,
        conditions: &Conditions,
        seed: u64,
    ) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let (v, p, o) = (self.vehicle, self.path, self.sim);
        let flight = match (controller, &row.weights) {
            (Some(c), _) => fly_in(c, v, p, o, conditions, seed),
            (None, Some(w)) => {
                let controller = PinnController::from_weights(w, v, p, o.tick_hz, self.pinn_cascade.clone())?;
                fly_controller_in(&controller, v, p, o, conditions, seed)
            }
            (None, None) => return Ok(RunRow { condition: conditions.config.label(), ..row.clone() }),
        };
        let mut again = RunRow {
            condition: conditions.config.label(),
            timing: Timing { train_s: 0.0, flight_s: 0.0 },
            weights: None,
            ..row.clone()
        };
        match flight {
            Ok(f) => {
                again.metrics = Some(f.metrics);
                again.crash = f.crash;
                again.estimation = f.estimation;
                again.record = Some(f.record);
            }
            Err(e) => {
                again.outcome = Outcome::FlightFailed;
                again.status = format!("the flight stopped: {e}");
                again.metrics = None;
                again.crash = None;
                again.estimation = None;
                again.record = None;
            }
        }
        again.timing.flight_s = t0.elapsed().as_secs_f64();
        Ok(again)
    }

    /// The stability sweep of the optimizer `kind` for the PINN of `opts`, from the initialisation of
    /// `seed`.
    pub fn sweep(
        &self,
        opts: &PinnOptions,
        kind: RunOptimizer,
        frac_order: f64,
        seed: u64,
        settings: &SweepSettings,
    ) -> Result<Sweep, RunError> {
        let mut pinn = build::<f32>(self.vehicle, self.path, opts)?;
        let init = pinn.mlp().init::<f32>(seed);
        let make = |lr| optimizer(kind, lr, frac_order);
        // Every rate of the grid is validated before the sweep starts.
        for &lr in &settings.lrs {
            make(lr)?;
        }
        Ok(stability_sweep(&mut pinn, |lr| make(lr).expect("checked"), &init, &settings.lrs, settings.epochs))
    }

    /// Trains the PINN of `opts` as `training` says (then refines it with L-BFGS in f64 if asked)
    /// and flies it as a controller. A diverged training or a failed flight is a row with its
    /// outcome, not an error.
    pub fn pinn(
        &self,
        opts: &PinnOptions,
        training: &Training,
        progress: &mut dyn FnMut(usize, f64),
    ) -> Result<RunRow, RunError> {
        let model = training.model();
        let t0 = Instant::now();
        let mut pinn = build::<f32>(self.vehicle, self.path, opts)?;
        let init = pinn.mlp().init::<f32>(training.seed);
        let opt = optimizer(training.optimizer, training.lr, training.frac_order)?;
        let cfg = TrainConfig {
            epochs: training.epochs,
            schedule: training.schedule,
            keep_best: training.keep_best,
            backoff: training.backoff,
            ..TrainConfig::default()
        };
        let out = train(&mut pinn, &opt, init, &cfg, |e, t, _| progress(e + 1, t.total));
        let lr = Some(training.lr);
        let backoffs = out.backoffs.iter().map(|b| (b.epoch, b.scale * training.lr)).collect();
        // The back-offs' reasons go into the status (the records keep epoch and rate).
        let backed_off: String = out
            .backoffs
            .iter()
            .map(|b| {
                format!(
                    "; backed off at epoch {} ({}) to lr {:.2e}",
                    b.epoch,
                    b.reason,
                    b.scale * training.lr
                )
            })
            .collect();
        if let TrainStop::Diverged { epoch, .. } = &out.stop {
            // Recorded as diverged: no plan is flown from a run that diverged.
            let train_s = t0.elapsed().as_secs_f64();
            let status = format!("{}{backed_off}", out.stop);
            let mut row = RunRow::unflown(model, Outcome::Diverged, status, lr, train_s);
            row.epochs_run = *epoch;
            row.best_loss = out.best.0.is_finite().then_some(out.best);
            row.backoffs = backoffs;
            return Ok(row);
        }
        let trained = Trained {
            model,
            lr,
            epochs_run: out.history.len(),
            best: out.best,
            backoffs,
            t0,
            seed: training.seed,
        };
        let mut row = match training.lbfgs {
            None => self.fly_trained(trained, &pinn, &out.params, None)?,
            Some(l) => {
                let mut pinn64 = build::<f64>(self.vehicle, self.path, opts)?;
                let init = out.params.iter().map(|&p| f64::from(p)).collect();
                let e = training.epochs;
                // Progress counts evaluations on from the epochs, up to the bar's end (a line
                // search may evaluate more often than it iterates).
                let refined = refine(&mut pinn64, init, &l, |n, loss, _| {
                    if n <= l.iterations {
                        progress(e + n, loss)
                    }
                });
                match refined {
                    Ok(r) => {
                        // The best loss's "epoch" in the L-BFGS stage: the epochs, then the evaluation.
                        let best =
                            if r.loss < out.best.0 { (r.loss, e + r.best_evaluation) } else { out.best };
                        let record = LbfgsRecord {
                            iterations: r.iterations,
                            evaluations: r.evaluations,
                            stop: r.stop,
                        };
                        self.fly_trained(Trained { best, ..trained }, &pinn64, &r.params, Some(record))?
                    }
                    // A refinement that cannot start loses nothing: the optimizer's weights fly.
                    Err(err) => {
                        let mut row = self.fly_trained(trained, &pinn, &out.params, None)?;
                        row.status =
                            format!("{}; L-BFGS not run ({err}): the optimizer's weights flew", row.status);
                        row
                    }
                }
            }
        };
        row.status += &backed_off;
        Ok(row)
    }

    /// Flies trained weights as the PINN controller: the row of [`Bench::pinn`].
    fn fly_trained<F: pinn_core::weights::Bits>(
        &self,
        t: Trained,
        pinn: &pinn_core::Pinn<F, pinn_core::QuadLoss>,
        params: &[F],
        lbfgs: Option<LbfgsRecord>,
    ) -> Result<RunRow, RunError> {
        let train_s = t.t0.elapsed().as_secs_f64();
        let plan_err = plan_errors(pinn, params, self.vehicle, self.path, 1.0 / self.sim.tick_hz);
        let t1 = Instant::now();
        let controller = PinnController {
            plan: Plan::sample(pinn, params, self.vehicle, self.path, self.sim.tick_hz),
            cascade: self.pinn_cascade.clone(),
        };
        let flight =
            fly_controller_in(&controller, self.vehicle, self.path, self.sim, self.conditions, t.seed);
        let weights = Some(pinn_core::weights::to_text(pinn.mlp(), pinn.head(), params));
        let (outcome, status, metrics, crash, estimation, record) = match flight {
            Ok(f) if plan_err.motion_ratio < PLATEAU_MOTION_RATIO => {
                let status = format!(
                    "plateau: the plan travels {:.1} % of the reference's path (best loss {:.4e} at epoch {})",
                    100.0 * plan_err.motion_ratio,
                    t.best.0,
                    t.best.1
                );
                (Outcome::Plateau, status, Some(f.metrics), f.crash, f.estimation, Some(f.record))
            }
            Ok(f) => (Outcome::Ok, "ok".to_string(), Some(f.metrics), f.crash, f.estimation, Some(f.record)),
            Err(e) => (Outcome::FlightFailed, format!("the flight stopped: {e}"), None, None, None, None),
        };
        Ok(RunRow {
            model: t.model,
            condition: self.conditions.config.label(),
            outcome,
            status,
            lr: t.lr,
            epochs_run: t.epochs_run,
            best_loss: Some(t.best),
            metrics,
            plan: Some(plan_err),
            crash,
            estimation,
            timing: Timing { train_s, flight_s: t1.elapsed().as_secs_f64() },
            backoffs: t.backoffs,
            lbfgs,
            record,
            weights,
        })
    }
}

/// A finished training, before its flight.
struct Trained {
    model: String,
    lr: Option<f64>,
    epochs_run: usize,
    best: (f64, usize),
    backoffs: Vec<(usize, f64)>,
    t0: Instant,
    seed: u64,
}

/// `SE(3)` and `LQR` by kind; for a cascade `PID+FF` with feedforward, `FOPID` for a file named
/// fopid*, else `PID`.
fn baseline_kind(name: &str, controller: &AnyController) -> &'static str {
    if controller.kind() == ControllerKind::Se3 {
        "SE(3)"
    } else if controller.kind() == ControllerKind::Lqr {
        "LQR"
    } else if controller.feedforward() {
        "PID+FF"
    } else if name.contains("fopid") {
        "FOPID"
    } else {
        "PID"
    }
}

/// A row for an optimizer whose sweep found no stable rate.
pub fn no_stable_rate(optimizer: RunOptimizer, r: &RunConfig, train_s: f64) -> RunRow {
    let refine = if r.lbfgs_iters > 0 { " + L-BFGS" } else { "" };
    RunRow::unflown(
        format!("PINN ({}{refine})", optimizer.label()),
        Outcome::NoStableRate,
        format!(
            "no stable learning rate in [{:e}, {:e}] over {} epochs",
            r.sweep_lr[0], r.sweep_lr[1], r.sweep_epochs
        ),
        None,
        train_s,
    )
}

/// Runs everything (see the module docs). A diverged PINN is a row with its status, never an error.
/// The PINNs train side by side, one task per optimizer on rayon's pool (each training's blocks on
/// the same pool); every training's numbers depend only on its own settings, so the rows are the
/// same for any thread count. `progress` is called from the training threads.
pub fn run(
    cfg: &ExperimentConfig,
    vehicle: &Vehicle,
    read: &dyn Fn(&str) -> Option<String>,
    progress: &(dyn Fn(RunProgress) + Sync),
) -> Result<Vec<RunRow>, RunError> {
    let Prepared { path, baselines, pinn_cascade, conditions } = prepare(cfg, vehicle, read)?;
    let sim = cfg.sim.options(); // validated by `prepare`, with the trajectory's length
    let ideal_world = Conditions::default();
    let bench =
        Bench { vehicle, path: &path, sim: &sim, pinn_cascade: &pinn_cascade, conditions: &ideal_world };
    let r = &cfg.run;
    let mut rows = Vec::new();
    for (name, controller) in &baselines {
        progress(RunProgress::Phase(format!("flying {name}")));
        rows.push(bench.baseline(name, controller)?);
    }
    let popts = PinnOptions::of_run(r);
    let trained: Vec<Result<RunRow, RunError>> = r
        .optimizers
        .par_iter()
        .map(|&kind| bench.tuned_pinn(&popts, kind, r, &mut |p| progress(p)))
        .collect();
    for row in trained {
        rows.push(row?);
    }
    if !conditions.config.is_ideal() {
        progress(RunProgress::Phase(format!("flying every controller in `{}`", conditions.config.label())));
        let ideal_rows = rows.len();
        for i in 0..ideal_rows {
            let controller = baselines.get(i).map(|b| &b.1);
            let again = bench.again_in(&rows[i], controller, &conditions, r.seed)?;
            rows.push(again);
        }
    }
    Ok(rows)
}

impl Bench<'_> {
    /// The PINN of `popts` trained with `kind` as `[run]` says (Adam at `run.adam_lr`, the others
    /// at the largest stable rate of their sweep) and flown: a row, also when the sweep found no
    /// stable rate or the training diverged.
    pub fn tuned_pinn(
        &self,
        popts: &PinnOptions,
        kind: RunOptimizer,
        r: &RunConfig,
        progress: &mut dyn FnMut(RunProgress),
    ) -> Result<RunRow, RunError> {
        let t0 = Instant::now();
        let lr = if kind == RunOptimizer::Adam {
            Some(r.adam_lr)
        } else {
            progress(RunProgress::Phase(format!("stability sweep for {}", kind.label())));
            self.sweep(popts, kind, r.frac_order, r.seed, &SweepSettings::of(r))?.largest_stable
        };
        let sweep_s = t0.elapsed().as_secs_f64();
        let Some(lr) = lr else {
            return Ok(no_stable_rate(kind, r, sweep_s));
        };
        progress(RunProgress::Phase(format!("training the PINN with {} at lr {lr:e}", kind.label())));
        let training = Training::tuned(kind, lr, r, r.seed);
        let mut row = self.pinn(popts, &training, &mut |epoch, loss| {
            progress(RunProgress::Epoch { optimizer: kind, epoch, total: r.epochs + r.lbfgs_iters, loss })
        })?;
        row.timing.train_s += sweep_s;
        Ok(row)
    }
}

/// The paper-style table (Tables 1 and 2: MAE in units of 1e-2), the MSE and ISE tables, and the
/// rotors' use (with the estimator's error for flights on an estimate).
pub fn markdown(rows: &[RunRow]) -> String {
    let mut s = String::new();
    let head = |title: &str, unit: &str| {
        format!(
            "### {title}\n\n| model | condition | {} | train s | flight s | status |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
            AXES.map(|a| format!("{a} ({unit})")).join(" | ")
        )
    };
    let status = |r: &RunRow| match &r.crash {
        Some(c) if r.outcome == Outcome::Ok => format!("crashed ({:?}) at {:.2} s", c.reason, c.t_s),
        Some(c) => format!("{}; crashed ({:?}) at {:.2} s", r.status, c.reason, c.t_s),
        None => r.status.clone(),
    };
    for (title, unit, scale, pick) in
        [("MAE", "x1e-2", 1e2, 0usize), ("MSE", "", 1.0, 1), ("ISE", "", 1.0, 2)]
    {
        s += &head(title, if unit.is_empty() { "m^2 or rad^2" } else { unit });
        for r in rows {
            let cells: Vec<String> = match &r.metrics {
                Some(m) => m
                    .axes
                    .iter()
                    .map(|a| {
                        let v = [a.mae, a.mse, a.ise][pick] * scale;
                        if pick == 0 { format!("{v:.4}") } else { format!("{v:.3e}") }
                    })
                    .collect(),
                None => vec!["-".into(); 6],
            };
            s += &format!(
                "| {} | {} | {} | {:.1} | {:.2} | {} |\n",
                r.model,
                r.condition,
                cells.join(" | "),
                r.timing.train_s,
                r.timing.flight_s,
                status(r)
            );
        }
        s.push('\n');
    }
    s += "### Rotors and estimate\n\n| model | condition | energy (J) | largest rotor speed (rad/s) | saturated (s) | estimate position RMS (m) | estimate attitude RMS (rad) |\n| --- | --- | --- | --- | --- | --- | --- |\n";
    for r in rows {
        let Some(m) = &r.metrics else { continue };
        let (ep, ea) = r.estimation.map_or(("-".into(), "-".into()), |e| {
            (format!("{:.3e}", e.position_rms_m), format!("{:.3e}", e.attitude_rms_rad))
        });
        s += &format!(
            "| {} | {} | {:.1} | {:.1} | {:.3} | {ep} | {ea} |\n",
            r.model, r.condition, m.rotors.energy_j, m.rotors.max_speed_rad_s, m.rotors.saturated_s
        );
    }
    s.push('\n');
    s
}

/// The metrics as CSV: `model,condition,status,lr,axis,mae,mse,ise,max,energy_j,max_rotor_speed_rad_s,saturated_s`.
pub fn csv(rows: &[RunRow]) -> String {
    let mut s = String::from(
        "model,condition,status,lr,axis,mae,mse,ise,max,energy_j,max_rotor_speed_rad_s,saturated_s\n",
    );
    for r in rows {
        let lr = r.lr.map_or(String::new(), |v| format!("{v:?}"));
        let head = format!("\"{}\",\"{}\",\"{}\",{lr}", r.model, r.condition, r.status);
        match &r.metrics {
            Some(m) => {
                let u = &m.rotors;
                for (a, e) in AXES.iter().zip(&m.axes) {
                    s += &format!(
                        "{head},{a},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
                        e.mae, e.mse, e.ise, e.max, u.energy_j, u.max_speed_rad_s, u.saturated_s
                    );
                }
            }
            None => s += &format!("{head},,,,,,,,\n"),
        }
    }
    s
}
