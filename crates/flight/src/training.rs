//! How a PINN is trained for a path: the optimizers of a run and their schedules, the stability
//! sweep, the recipe of one training ([`Training`]) and the training itself ([`train_pinn`]: the
//! optimizer, then L-BFGS), and the bounds that every training's size is checked against before
//! any work.

use std::sync::atomic::{AtomicBool, Ordering};

use fracgrad::{
    Adam, AdamConfig, AnyOptimizer, Divergence, DivergenceReason, FracConfig, FracGd, FracKind, Optimizer,
    Sgd, SgdConfig, StepInfo,
};
use pinn_core::{
    Backoff, LbfgsConfig, Pinn, QuadLoss, RefineOutcome, Schedule, Sweep, TrainConfig, TrainOutcome,
    TrainStop, log_grid, refine, stability_sweep, train,
};
use quad_dynamics::Vehicle;

use crate::RunError;
use crate::config::{RunConfig, RunOptimizer};
use crate::pinn::{PinnOptions, build};
use crate::trajectory::Path;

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
pub fn parameter_bound(hidden: &[usize]) -> f64 {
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

/// The stability sweep of the optimizer `kind` for the PINN of `opts` on `path` and `vehicle`,
/// from the initialisation of `seed`.
pub fn sweep(
    vehicle: &Vehicle,
    path: &Path,
    opts: &PinnOptions,
    kind: RunOptimizer,
    frac_order: f64,
    seed: u64,
    settings: &SweepSettings,
) -> Result<Sweep, RunError> {
    let mut pinn = build::<f32>(vehicle, path, opts)?;
    let init = pinn.mlp().init::<f32>(seed);
    let make = |lr| optimizer(kind, lr, frac_order);
    // Every rate of the grid is validated before the sweep starts.
    for &lr in &settings.lrs {
        make(lr)?;
    }
    Ok(stability_sweep(&mut pinn, |lr| make(lr).expect("checked"), &init, &settings.lrs, settings.epochs))
}

/// A PINN trained as a [`Training`] says: the f32 network and the optimizer's outcome (its
/// `params` are the lowest-loss weights with `keep_best`), then the L-BFGS stage in f64 when one
/// was asked and the first stage neither diverged nor was stopped.
pub struct Trained {
    /// The network of the optimizer's stage.
    pub pinn: Pinn<f32, QuadLoss>,
    /// The optimizer's stage.
    pub first: TrainOutcome<f32>,
    /// The L-BFGS stage: `None` when none ran; an error when it could not start (the optimizer's
    /// weights are then the result).
    pub refined: Option<Result<Refined, pinn_core::PinnError>>,
    /// The optimizer's epochs (where the L-BFGS stage's count begins).
    pub epochs: usize,
}

/// The L-BFGS stage of a [`Trained`]: the f64 network and what `pinn_core::refine` returned.
pub struct Refined {
    /// The network in f64.
    pub pinn: Pinn<f64, QuadLoss>,
    /// The stage's outcome (its `params` are the lowest-loss point evaluated).
    pub outcome: RefineOutcome,
}

impl Trained {
    /// Whether the optimizer's stage diverged (or was stopped, which ends it the same way).
    pub fn diverged(&self) -> bool {
        matches!(self.first.stop, TrainStop::Diverged { .. })
    }

    /// The refined stage, when it ran.
    pub fn refined(&self) -> Option<&Refined> {
        self.refined.as_ref().and_then(|r| r.as_ref().ok())
    }

    /// The lowest loss and its "epoch" over both stages (an L-BFGS evaluation counts on from the
    /// optimizer's epochs).
    pub fn best(&self) -> (f64, usize) {
        match self.refined() {
            Some(Refined { outcome: r, .. }) if r.loss < self.first.best.0 => {
                (r.loss, self.epochs + r.best_evaluation)
            }
            _ => self.first.best,
        }
    }

    /// The trained network as a weights file (`pinn_core::weights`: f64 after an L-BFGS stage).
    pub fn weights_text(&self) -> String {
        match self.refined() {
            Some(Refined { pinn, outcome }) => {
                pinn_core::weights::to_text(pinn.mlp(), pinn.head(), &outcome.params)
            }
            None => pinn_core::weights::to_text(self.pinn.mlp(), self.pinn.head(), &self.first.params),
        }
    }
}

/// An optimizer that refuses to step once `stop` is set: `pinn_core::train` then ends as at a
/// divergence (after the configured back-offs, which restore the best weights), keeping the
/// lowest-loss weights. Until then it is `inner`, step for step.
struct Stoppable<'a, O> {
    inner: O,
    stop: &'a AtomicBool,
}

impl<F: fracgrad::Real, O: Optimizer<F>> Optimizer<F> for Stoppable<'_, O> {
    type State = O::State;

    fn init(&self, n: usize) -> Self::State {
        self.inner.init(n)
    }

    fn learning_rate(&self) -> f64 {
        self.inner.learning_rate()
    }

    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut Self::State,
    ) -> Result<StepInfo, Divergence> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(Divergence { step: 0, reason: DivergenceReason::NonFiniteLoss(f64::NAN) });
        }
        self.inner.step(lr, params, grad, state)
    }
}

/// Trains the PINN of `opts` on `path` and `vehicle` as `training` says: the optimizer's epochs
/// in f32, then (when asked, and unless the first stage diverged or `stop` was set) L-BFGS in
/// f64 from its weights. `progress(count, loss)` is called after every epoch (count 1, 2, ...)
/// and after every L-BFGS evaluation up to its iteration budget (counting on from the epochs).
/// Setting `stop` (from `progress`, say) ends the optimizer's stage at the next step with the
/// lowest-loss weights so far, as a divergence; an L-BFGS stage runs to its end.
pub fn train_pinn(
    vehicle: &Vehicle,
    path: &Path,
    opts: &PinnOptions,
    training: &Training,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Trained, RunError> {
    let mut pinn = build::<f32>(vehicle, path, opts)?;
    let init = pinn.mlp().init::<f32>(training.seed);
    let opt = Stoppable { inner: optimizer(training.optimizer, training.lr, training.frac_order)?, stop };
    let cfg = TrainConfig {
        epochs: training.epochs,
        schedule: training.schedule,
        keep_best: training.keep_best,
        backoff: training.backoff,
        ..TrainConfig::default()
    };
    let first = train(&mut pinn, &opt, init, &cfg, |e, t, _| progress(e + 1, t.total));
    let mut trained = Trained { pinn, first, refined: None, epochs: training.epochs };
    let Some(l) = training.lbfgs else { return Ok(trained) };
    if trained.diverged() || stop.load(Ordering::Relaxed) {
        return Ok(trained);
    }
    let mut pinn64 = build::<f64>(vehicle, path, opts)?;
    let init = trained.first.params.iter().map(|&p| f64::from(p)).collect();
    let e = training.epochs;
    // Progress counts evaluations on from the epochs, up to the bar's end (a line search may
    // evaluate more often than it iterates).
    let refined = refine(&mut pinn64, init, &l, |n, loss, _| {
        if n <= l.iterations {
            progress(e + n, loss)
        }
    });
    trained.refined = Some(refined.map(|outcome| Refined { pinn: pinn64, outcome }));
    Ok(trained)
}
