//! Optimizers over a flat parameter vector, in the shape of argmin: the optimizer holds validated
//! hyperparameters (`&self`, never mutated); moments and history live in an explicit state value.
//!
//! One [`Optimizer::step`] takes the gradient at the current parameters, updates them in place and
//! reports the gradient norm; a non-finite gradient is reported as [`Divergence`] before anything
//! is changed. [`minimize`] drives a problem to a step budget, a target loss or divergence.

mod adam;
mod frac;
mod sgd;

pub use adam::{Adam, AdamConfig};
pub use frac::{FracConfig, FracGd, FracKind, FracState, GlForm};
pub use sgd::{Sgd, SgdConfig};

use crate::error::FracError;

/// Floating-point types the optimizers run on (`f32` and `f64`). Hyperparameters are kept in f64
/// and rounded once per step.
pub trait Real:
    num_traits::Float + std::iter::Sum + std::fmt::Debug + std::fmt::Display + Send + Sync + 'static
{
    /// Rounds an f64 to this type.
    fn of(x: f64) -> Self;
    /// Widens to f64.
    fn f64(self) -> f64;
}

impl Real for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
    fn f64(self) -> f64 {
        self as f64
    }
}

impl Real for f64 {
    fn of(x: f64) -> Self {
        x
    }
    fn f64(self) -> f64 {
        self
    }
}

/// What one step reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Euclidean norm of the gradient the step used (before weight decay), accumulated in f64 in
    /// index order.
    pub grad_norm: f64,
}

/// Why a run is declared diverged.
#[derive(Debug, Clone, PartialEq)]
pub enum DivergenceReason {
    /// The loss was NaN or infinite.
    NonFiniteLoss(f64),
    /// A gradient component was NaN or infinite.
    NonFiniteGradient {
        /// Index of the first such component.
        index: usize,
    },
    /// A parameter became NaN or infinite after the update.
    NonFiniteParameter {
        /// Index of the first such component.
        index: usize,
    },
    /// The loss rose above a set multiple of the initial loss.
    LossExploded {
        /// The loss.
        loss: f64,
        /// The threshold it crossed.
        limit: f64,
    },
}

impl std::fmt::Display for DivergenceReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFiniteLoss(l) => write!(f, "non-finite loss ({l})"),
            Self::NonFiniteGradient { index } => write!(f, "non-finite gradient (component {index})"),
            Self::NonFiniteParameter { index } => write!(f, "non-finite parameter (component {index})"),
            Self::LossExploded { loss, limit } => write!(f, "loss {loss:e} above {limit:e}"),
        }
    }
}

/// A run that diverged: the step at which it was detected and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("diverged at step {step} ({reason})")]
pub struct Divergence {
    /// Step (0-based) at which the divergence was detected.
    pub step: usize,
    /// Why.
    pub reason: DivergenceReason,
}

/// A first-order optimizer over a flat parameter vector.
pub trait Optimizer<F: Real> {
    /// Moments and history (per parameter), created by [`Optimizer::init`].
    type State: Clone + Send;

    /// The state for `n` parameters, before the first step.
    fn init(&self, n: usize) -> Self::State;

    /// The configured learning rate (a schedule scales it and passes the result to `step`).
    fn learning_rate(&self) -> f64;

    /// One step with learning rate `lr`: `params` are updated in place from `grad`, the gradient of
    /// the loss at `params`. A non-finite gradient returns [`Divergence`] and leaves everything as
    /// it was. `state` must come from `init` with `params.len()` parameters.
    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut Self::State,
    ) -> Result<StepInfo, Divergence>;
}

/// The f64 norm of the gradient, or the index of its first non-finite entry.
///
/// The sum of squares runs in eight interleaved f64 accumulators (a fixed order, so the result
/// does not depend on anything but the data) instead of one dependent chain, which vectorizes.
/// Only when the sum is not finite is the slice searched for the offending entry; a finite
/// gradient whose squares overflow f64 gets an infinite norm, not a divergence.
pub(crate) fn scan<F: Real>(grad: &[F]) -> Result<f64, usize> {
    let mut acc = [0.0f64; 8];
    let chunks = grad.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, g) in acc.iter_mut().zip(c) {
            let g = g.f64();
            *a += g * g;
        }
    }
    for (a, g) in acc.iter_mut().zip(rest) {
        let g = g.f64();
        *a += g * g;
    }
    let sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    if sum.is_finite() {
        return Ok(sum.sqrt());
    }
    match grad.iter().position(|g| !g.is_finite()) {
        Some(i) => Err(i),
        None => Ok(f64::INFINITY),
    }
}

/// The gradient norm, or the divergence (at step `t`) of a non-finite gradient.
pub(crate) fn checked_norm<F: Real>(grad: &[F], t: usize) -> Result<f64, Divergence> {
    scan(grad).map_err(|index| Divergence { step: t, reason: DivergenceReason::NonFiniteGradient { index } })
}

/// Panics with a clear message when the slices do not match the state.
pub(crate) fn check_len(params: usize, grad: usize, state: usize) {
    assert!(
        params == grad && grad == state,
        "params ({params}), grad ({grad}) and state ({state}) lengths differ"
    );
}

/// The heavy-ball part shared by SGD and the fractional optimizers, with PyTorch's semantics:
/// on the first step `b = d`, afterwards `b = mu b + (1 - tau) d`; the direction is `d + mu b`
/// with Nesterov, else `b`. Without momentum the direction is `d`.
#[inline(always)]
pub(crate) fn heavy_ball<F: Real>(
    d: F,
    b: &mut F,
    first: bool,
    mu: F,
    one_minus_tau: F,
    nesterov: bool,
    has_momentum: bool,
) -> F {
    if !has_momentum {
        return d;
    }
    *b = if first { d } else { mu * *b + one_minus_tau * d };
    if nesterov { d + mu * *b } else { *b }
}

/// A differentiable objective for [`minimize`].
pub trait Objective<F: Real> {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// The loss at `x`, writing its gradient into `grad`.
    fn eval(&self, x: &[F], grad: &mut [F]) -> F;
}

/// When [`minimize`] stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Termination {
    /// Largest number of steps.
    pub max_steps: usize,
    /// Stop as soon as the loss is at or below this.
    pub target_loss: Option<f64>,
    /// Declare divergence when the loss exceeds this multiple of the initial loss (`None`: never).
    pub explode_factor: Option<f64>,
}

/// Why [`minimize`] stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// The step budget ran out.
    Budget,
    /// The loss reached the target.
    Target,
    /// The run diverged.
    Diverged(Divergence),
}

/// What [`minimize`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome<F> {
    /// Final parameters (the last finite ones when the run diverged).
    pub params: Vec<F>,
    /// Loss at `params` (the last finite loss when the run diverged).
    pub loss: f64,
    /// Steps taken.
    pub steps: usize,
    /// Why it stopped.
    pub stop: Stop,
    /// Loss before every step, in order.
    pub losses: Vec<f64>,
}

/// Runs `opt` on `problem` from `x0` until the budget, the target loss or divergence.
pub fn minimize<F: Real, O: Optimizer<F>, P: Objective<F>>(
    problem: &P,
    opt: &O,
    x0: Vec<F>,
    term: &Termination,
) -> Outcome<F> {
    let mut x = x0;
    let mut grad = vec![F::zero(); problem.dim()];
    let mut state = opt.init(x.len());
    let mut losses = Vec::new();
    let mut initial = None;
    let mut last_good = (x.clone(), f64::NAN);
    let lr = opt.learning_rate();
    for step in 0..=term.max_steps {
        let loss = problem.eval(&x, &mut grad).f64();
        let diverged = |reason| Outcome {
            params: last_good.0.clone(),
            loss: last_good.1,
            steps: step,
            stop: Stop::Diverged(Divergence { step, reason }),
            losses: losses.clone(),
        };
        if !loss.is_finite() {
            return diverged(DivergenceReason::NonFiniteLoss(loss));
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return diverged(DivergenceReason::NonFiniteParameter { index });
        }
        let l0 = *initial.get_or_insert(loss);
        if let Some(f) = term.explode_factor {
            let limit = f * l0.abs().max(f64::MIN_POSITIVE);
            if loss > limit {
                return diverged(DivergenceReason::LossExploded { loss, limit });
            }
        }
        last_good = (x.clone(), loss);
        if term.target_loss.is_some_and(|t| loss <= t) {
            return Outcome { params: x, loss, steps: step, stop: Stop::Target, losses };
        }
        if step == term.max_steps {
            return Outcome { params: x, loss, steps: step, stop: Stop::Budget, losses };
        }
        losses.push(loss);
        if let Err(mut d) = opt.step(lr, &mut x, &grad, &mut state) {
            d.step = step;
            return Outcome { params: x, loss, steps: step, stop: Stop::Diverged(d), losses };
        }
    }
    unreachable!("the loop returns at step == max_steps")
}

/// Any of this crate's optimizers, chosen at run time (for configs and grids).
#[derive(Debug, Clone, PartialEq)]
pub enum AnyOptimizer {
    /// SGD with momentum.
    Sgd(Sgd),
    /// Adam or AdamW.
    Adam(Adam),
    /// RLFGD, CFGD or GLFGD.
    Frac(FracGd),
}

/// The state of an [`AnyOptimizer`].
#[derive(Debug, Clone)]
pub enum AnyState<F> {
    /// SGD's.
    Sgd(sgd::SgdState<F>),
    /// Adam's.
    Adam(adam::AdamState<F>),
    /// The fractional optimizers'.
    Frac(FracState<F>),
}

impl<F: Real> Optimizer<F> for AnyOptimizer {
    type State = AnyState<F>;

    fn init(&self, n: usize) -> AnyState<F> {
        match self {
            Self::Sgd(o) => AnyState::Sgd(o.init(n)),
            Self::Adam(o) => AnyState::Adam(o.init(n)),
            Self::Frac(o) => AnyState::Frac(o.init(n)),
        }
    }

    fn learning_rate(&self) -> f64 {
        match self {
            Self::Sgd(o) => <Sgd as Optimizer<F>>::learning_rate(o),
            Self::Adam(o) => <Adam as Optimizer<F>>::learning_rate(o),
            Self::Frac(o) => <FracGd as Optimizer<F>>::learning_rate(o),
        }
    }

    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut AnyState<F>,
    ) -> Result<StepInfo, Divergence> {
        match (self, state) {
            (Self::Sgd(o), AnyState::Sgd(s)) => o.step(lr, params, grad, s),
            (Self::Adam(o), AnyState::Adam(s)) => o.step(lr, params, grad, s),
            (Self::Frac(o), AnyState::Frac(s)) => o.step(lr, params, grad, s),
            _ => {
                panic!("optimizer and state variants differ: the state must come from this optimizer's init")
            }
        }
    }
}

impl AnyOptimizer {
    /// A short name: `sgd`, `adam`, `adamw`, `rlfgd`, `cfgd` or `glfgd`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Sgd(_) => "sgd",
            Self::Adam(a) if a.config().decoupled => "adamw",
            Self::Adam(_) => "adam",
            Self::Frac(f) => f.config().kind.name(),
        }
    }
}

pub(crate) fn validated<T>(checks: crate::error::Checks, value: T) -> Result<T, FracError> {
    checks.finish().map(|()| value)
}
