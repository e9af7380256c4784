//! Training: the PINN problem (network, head, residual, collocation points, buffers) and a trainer
//! generic over any fracgrad [`Optimizer`].
//!
//! One epoch is one full-batch step over all collocation points: forward, head, residual, head
//! backward, network backward, optimizer step. After set-up an epoch allocates nothing (the loss
//! history is reserved up front) and spawns no threads (blocks run on rayon's existing pool).

use fracgrad::{Divergence, Optimizer};

use crate::Scalar;
use crate::loss::{Head, LossTerms, Residual, Streams};
use crate::mlp::{Mlp, Workspace};

/// One fixed block of collocation points with its own network buffers and gradient.
#[derive(Debug, Clone)]
struct Block<F> {
    /// First point of the block.
    start: usize,
    ws: Workspace<F>,
    dy: Vec<F>,
    grad: Vec<F>,
}

/// A network, its head and loss at fixed collocation times, with every buffer an epoch needs.
///
/// The points are split into fixed blocks. The network's forward and backward passes run per
/// block, in parallel on rayon's pool when there are several; the head and the loss run over
/// all points; the blocks' gradients are added in block order. The result depends on the number
/// of blocks (a choice of the problem), never on the number of threads.
#[derive(Debug, Clone)]
pub struct Pinn<F, R> {
    mlp: Mlp,
    head: Head,
    residual: R,
    times: Vec<f64>,
    blocks: Vec<Block<F>>,
    y: Vec<F>,
    q: Vec<f64>,
    dq: Vec<f64>,
    dy: Vec<F>,
}

/// The default number of blocks for `n` points: 2 from 300 points on (one core is faster below,
/// see shared/refs/speed-notes.md), else 1.
pub fn default_blocks(n: usize) -> usize {
    if n >= 300 { 2 } else { 1 }
}

impl<F: Scalar, R: Residual> Pinn<F, R> {
    /// Sets up the buffers for `times` with [`default_blocks`] blocks.
    pub fn new(mlp: Mlp, head: Head, residual: R, times: Vec<f64>) -> Self {
        let blocks = default_blocks(times.len());
        Self::with_blocks(mlp, head, residual, times, blocks)
    }

    /// Sets up the buffers for `times` split into `blocks` contiguous blocks (at least 1, at most
    /// one per point).
    pub fn with_blocks(mlp: Mlp, head: Head, residual: R, times: Vec<f64>, blocks: usize) -> Self {
        let c = mlp.config().outputs;
        assert_eq!(head.scale.len(), c, "head channels differ from the network's outputs");
        assert_eq!(residual.channels(), c, "residual channels differ from the network's outputs");
        let n = times.len();
        let nb = blocks.clamp(1, n.max(1));
        let blocks = (0..nb)
            .map(|b| {
                let (start, end) = (b * n / nb, (b + 1) * n / nb);
                let ws = mlp.workspace(&times[start..end]);
                Block {
                    start,
                    ws,
                    dy: vec![F::zero(); c * 3 * (end - start)],
                    grad: vec![F::zero(); mlp.n_params()],
                }
            })
            .collect();
        let len = c * 3 * n;
        Self {
            mlp,
            head,
            residual,
            times,
            blocks,
            y: vec![F::zero(); len],
            q: vec![0.0; len],
            dq: vec![0.0; len],
            dy: vec![F::zero(); len],
        }
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// The collocation times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The residual.
    pub fn residual(&self) -> &R {
        &self.residual
    }

    /// Number of point blocks.
    pub fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// The headed outputs at the collocation points (after the last forward pass).
    pub fn outputs(&self) -> Streams<'_> {
        Streams { q: &self.q, channels: self.mlp.config().outputs, n: self.times.len() }
    }

    /// Forward pass and loss, without the gradient.
    pub fn loss(&mut self, params: &[F]) -> LossTerms {
        let mlp = &self.mlp;
        if self.blocks.len() == 1 {
            mlp.forward(params, &mut self.blocks[0].ws);
        } else {
            use rayon::prelude::*;
            self.blocks.par_iter_mut().for_each(|b| mlp.forward(params, &mut b.ws));
        }
        let (c, n) = (mlp.config().outputs, self.times.len());
        for b in &self.blocks {
            let nb = b.ws.points();
            for s in 0..3 {
                let dst = (s * n + b.start) * c;
                self.y[dst..dst + nb * c].copy_from_slice(&b.ws.outputs()[s * nb * c..(s + 1) * nb * c]);
            }
        }
        self.head.forward(&self.times, &self.y, &mut self.q);
        let q = Streams { q: &self.q, channels: c, n };
        self.dq.iter_mut().for_each(|v| *v = 0.0);
        self.residual.evaluate(&q, &mut self.dq)
    }

    /// Loss and its gradient with respect to every parameter.
    pub fn loss_and_grad(&mut self, params: &[F], grad: &mut [F]) -> LossTerms {
        let terms = self.loss(params);
        self.head.backward(&self.times, &mut self.dq, &mut self.dy);
        let (c, n) = (self.mlp.config().outputs, self.times.len());
        for b in &mut self.blocks {
            let nb = b.ws.points();
            for s in 0..3 {
                let src = (s * n + b.start) * c;
                b.dy[s * nb * c..(s + 1) * nb * c].copy_from_slice(&self.dy[src..src + nb * c]);
            }
        }
        let mlp = &self.mlp;
        if self.blocks.len() == 1 {
            let b = &mut self.blocks[0];
            mlp.backward(params, &mut b.ws, &b.dy, grad);
            return terms;
        }
        {
            use rayon::prelude::*;
            self.blocks.par_iter_mut().for_each(|b| mlp.backward(params, &mut b.ws, &b.dy, &mut b.grad));
        }
        grad.copy_from_slice(&self.blocks[0].grad);
        for b in &self.blocks[1..] {
            for (g, x) in grad.iter_mut().zip(&b.grad) {
                *g += *x;
            }
        }
        terms
    }

    /// Whether the raw outputs still depend on time: the largest first-derivative output relative
    /// to the largest value (after the last forward pass).
    pub fn time_dependence(&self) -> f64 {
        let m = self.y.len() / 3;
        let big = |s: &[F]| s.iter().map(|v| v.f64().abs()).fold(0.0, f64::max);
        big(&self.y[m..2 * m]) / (1.0 + big(&self.y[..m]))
    }

    /// The output head.
    pub fn head(&self) -> &Head {
        &self.head
    }

    /// The headed outputs at other times (allocates; for evaluation, not training).
    pub fn predict(&self, params: &[F], times: &[f64]) -> Vec<f64> {
        predict(&self.mlp, &self.head, params, times)
    }
}

/// The headed outputs of a network (for example one read with [`crate::weights::from_text`]) at
/// `times`: value, first and second time derivative of every channel, in the layout of
/// [`crate::loss::at`] (allocates; for evaluation, not training).
pub fn predict<F: Scalar>(mlp: &Mlp, head: &Head, params: &[F], times: &[f64]) -> Vec<f64> {
    let mut ws = mlp.workspace::<F>(times);
    mlp.forward(params, &mut ws);
    let mut q = vec![0.0; ws.outputs().len()];
    head.forward(times, ws.outputs(), &mut q);
    q
}

/// The learning rate over the epochs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// The optimizer's rate throughout.
    Constant,
    /// From the optimizer's rate to `final_factor` times it, exponentially over the epochs.
    Exponential {
        /// Ratio of the last epoch's rate to the first's, in (0, 1].
        final_factor: f64,
    },
}

impl Schedule {
    /// The rate of `epoch` out of `epochs`.
    pub fn lr(&self, base: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            Self::Constant => base,
            Self::Exponential { final_factor } => {
                base * final_factor.powf(epoch as f64 / (epochs.max(2) - 1) as f64)
            }
        }
    }
}

/// Training settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// Epochs (full-batch steps).
    pub epochs: usize,
    /// Learning-rate schedule.
    pub schedule: Schedule,
    /// Return the lowest-loss parameters instead of the last ones.
    pub keep_best: bool,
    /// Stop early once the loss is at or below this.
    pub target_loss: Option<f64>,
    /// Divergence when the loss exceeds this multiple of the initial loss (the spec: 1e3).
    pub explode_factor: f64,
    /// Divergence when [`Pinn::time_dependence`] falls below this (the output froze).
    pub frozen_below: f64,
    /// Back off instead of stopping at a divergence (`None`: stop).
    pub backoff: Option<Backoff>,
}

/// Backing off on divergence: the lowest-loss weights are restored, the optimizer's state is
/// reset and its rate multiplied by `factor`, and training goes on (the epochs count on), at most
/// `max` times; the next divergence stops the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// Rate multiplier per back-off, in (0, 1).
    pub factor: f64,
    /// Most back-offs in one run.
    pub max: usize,
}

/// One back-off of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct BackoffEvent {
    /// The epoch whose divergence caused it.
    pub epoch: usize,
    /// Why it diverged.
    pub reason: String,
    /// The rate multiplier from then on (the product of the factors so far).
    pub scale: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 10_000,
            schedule: Schedule::Constant,
            keep_best: false,
            target_loss: None,
            explode_factor: 1e3,
            frozen_below: 1e-9,
            backoff: None,
        }
    }
}

/// How training ended.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainStop {
    /// Every epoch ran.
    Completed,
    /// The loss reached the target at this epoch.
    Target(usize),
    /// Diverged at `epoch`; `last_finite` is the last finite loss.
    Diverged {
        /// Epoch at which it was detected.
        epoch: usize,
        /// Why: `non-finite loss`, `loss above 1e3 x initial`, `output no longer depends on time`,
        /// or the optimizer's divergence.
        reason: String,
        /// The last finite loss.
        last_finite: f64,
    },
}

impl std::fmt::Display for TrainStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Completed => write!(f, "completed"),
            Self::Target(e) => write!(f, "reached the target loss at epoch {e}"),
            Self::Diverged { epoch, reason, last_finite } => {
                write!(f, "diverged at epoch {epoch} ({reason}); last finite loss {last_finite:e}")
            }
        }
    }
}

/// What training returns.
#[derive(Debug, Clone)]
pub struct TrainOutcome<F> {
    /// The final parameters, or the lowest-loss ones with `keep_best`.
    pub params: Vec<F>,
    /// The lowest loss seen and its epoch.
    pub best: (f64, usize),
    /// Loss terms before every step, in order.
    pub history: Vec<LossTerms>,
    /// How it ended.
    pub stop: TrainStop,
    /// The back-offs on the way, in order (empty without [`TrainConfig::backoff`]).
    pub backoffs: Vec<BackoffEvent>,
}

/// Trains `params` on `pinn` with `opt`. `progress(epoch, terms, params)` is called after every
/// epoch with the loss terms before its step and the parameters after it.
pub fn train<F: Scalar, R: Residual, O: Optimizer<F>>(
    pinn: &mut Pinn<F, R>,
    opt: &O,
    mut params: Vec<F>,
    cfg: &TrainConfig,
    mut progress: impl FnMut(usize, &LossTerms, &[F]),
) -> TrainOutcome<F> {
    let mut grad = vec![F::zero(); params.len()];
    // The lowest-loss weights are needed to return them or to back off to them.
    let track_best = cfg.keep_best || cfg.backoff.is_some();
    let mut best_params = params.clone();
    let mut state = opt.init(params.len());
    let mut history = Vec::with_capacity(cfg.epochs);
    let mut backoffs = Vec::new();
    let (mut best, mut initial, mut last_finite) = ((f64::INFINITY, 0), None, f64::NAN);
    let (base, mut scale) = (opt.learning_rate(), 1.0);
    for epoch in 0..cfg.epochs {
        let terms = pinn.loss_and_grad(&params, &mut grad);
        let loss = terms.total;
        let mut diverged = None;
        if !loss.is_finite() {
            diverged = Some("non-finite loss".to_string());
        } else if loss > cfg.explode_factor * *initial.get_or_insert(loss) {
            diverged = Some(format!("loss above {:e} x initial", cfg.explode_factor));
        } else if pinn.time_dependence() < cfg.frozen_below {
            diverged = Some("output no longer depends on time".to_string());
        }
        if diverged.is_none() {
            last_finite = loss;
            history.push(terms);
            if loss < best.0 {
                best = (loss, epoch);
                if track_best {
                    best_params.copy_from_slice(&params);
                }
            }
            if cfg.target_loss.is_some_and(|t| loss <= t) {
                return finish(cfg, params, best_params, best, history, TrainStop::Target(epoch), backoffs);
            }
            let lr = scale * cfg.schedule.lr(base, epoch, cfg.epochs);
            match opt.step(lr, &mut params, &grad, &mut state) {
                Ok(_) => progress(epoch, &terms, &params),
                Err(Divergence { reason, .. }) => diverged = Some(reason.to_string()),
            }
        }
        if let Some(reason) = diverged {
            match cfg.backoff {
                // Only from weights that trained at least one epoch.
                Some(b) if backoffs.len() < b.max && best.0.is_finite() => {
                    scale *= b.factor;
                    backoffs.push(BackoffEvent { epoch, reason, scale });
                    params.copy_from_slice(&best_params);
                    state = opt.init(params.len());
                }
                _ => {
                    let stop = TrainStop::Diverged { epoch, reason, last_finite };
                    return finish(cfg, params, best_params, best, history, stop, backoffs);
                }
            }
        }
    }
    finish(cfg, params, best_params, best, history, TrainStop::Completed, backoffs)
}

fn finish<F>(
    cfg: &TrainConfig,
    params: Vec<F>,
    best_params: Vec<F>,
    best: (f64, usize),
    history: Vec<LossTerms>,
    stop: TrainStop,
    backoffs: Vec<BackoffEvent>,
) -> TrainOutcome<F> {
    TrainOutcome { params: if cfg.keep_best { best_params } else { params }, best, history, stop, backoffs }
}

/// One learning rate of a stability sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// The learning rate.
    pub lr: f64,
    /// How the short run ended.
    pub stop: TrainStop,
    /// Its first and last finite losses.
    pub losses: (f64, f64),
}

impl SweepPoint {
    /// Stable: the run completed and the loss went down.
    pub fn stable(&self) -> bool {
        self.stop == TrainStop::Completed && self.losses.1 < self.losses.0
    }
}

/// A stability sweep: the short runs and the largest stable learning rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Epochs of each short run.
    pub epochs: usize,
    /// One point per learning rate, in the order given.
    pub points: Vec<SweepPoint>,
    /// The largest learning rate whose run was stable.
    pub largest_stable: Option<f64>,
}

/// The log grid `10^(a + k/per_decade)` from `lo` to `hi` (inclusive within rounding).
pub fn log_grid(lo: f64, hi: f64, per_decade: usize) -> Vec<f64> {
    let (a, b) = (lo.log10(), hi.log10());
    let steps = ((b - a) * per_decade as f64).round() as usize;
    (0..=steps).map(|k| 10f64.powf(a + k as f64 / per_decade as f64)).collect()
}

/// Trains from `init` for `epochs` at each learning rate of `lrs` (constant schedule) with the
/// optimizer `make_opt(lr)`, and records which runs stayed stable.
pub fn stability_sweep<F: Scalar, R: Residual, O: Optimizer<F>>(
    pinn: &mut Pinn<F, R>,
    make_opt: impl Fn(f64) -> O,
    init: &[F],
    lrs: &[f64],
    epochs: usize,
) -> Sweep {
    let cfg = TrainConfig { epochs, ..TrainConfig::default() };
    let points: Vec<SweepPoint> = lrs
        .iter()
        .map(|&lr| {
            let out = train(pinn, &make_opt(lr), init.to_vec(), &cfg, |_, _, _| {});
            let first = out.history.first().map_or(f64::NAN, |t| t.total);
            let last = out.history.last().map_or(f64::NAN, |t| t.total);
            SweepPoint { lr, stop: out.stop, losses: (first, last) }
        })
        .collect();
    let largest_stable = points
        .iter()
        .filter(|p| p.stable())
        .map(|p| p.lr)
        .fold(None, |m: Option<f64>, lr| Some(m.map_or(lr, |m| m.max(lr))));
    Sweep { epochs, points, largest_stable }
}
