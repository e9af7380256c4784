//! Stochastic gradient descent with momentum, dampening, Nesterov and weight decay (PyTorch's
//! `torch.optim.SGD` semantics).
//!
//! ```text
//! g   = grad + lambda theta
//! b   = g                          (first step)
//! b   = mu b + (1 - tau) g         (afterwards)
//! d   = g + mu b  (Nesterov)   or   b   (or g without momentum)
//! theta = theta - lr d
//! ```

use super::{Divergence, Optimizer, Real, StepInfo, check_len, checked_norm, heavy_ball, validated};
use crate::error::{Checks, FracError, open};

/// SGD hyperparameters (PyTorch defaults apart from the learning rate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SgdConfig {
    /// Learning rate, > 0.
    pub lr: f64,
    /// Momentum `mu`, in [0, 1).
    pub momentum: f64,
    /// Dampening `tau`, in [0, 1].
    pub dampening: f64,
    /// Nesterov momentum (needs momentum > 0 and zero dampening).
    pub nesterov: bool,
    /// Weight decay `lambda` (L2, added to the gradient), >= 0.
    pub weight_decay: f64,
}

impl Default for SgdConfig {
    fn default() -> Self {
        Self { lr: 1e-3, momentum: 0.0, dampening: 0.0, nesterov: false, weight_decay: 0.0 }
    }
}

/// Validates the momentum-related hyperparameters shared with the fractional optimizers.
pub(crate) fn check_momentum(
    c: &mut Checks,
    lr: f64,
    momentum: f64,
    dampening: f64,
    nesterov: bool,
    wd: f64,
) {
    c.check(lr.is_finite() && lr > 0.0, "lr", lr, "a finite learning rate > 0");
    c.check(
        momentum.is_finite() && (0.0..1.0).contains(&momentum),
        "momentum",
        momentum,
        "0 <= momentum < 1",
    );
    c.check(
        dampening.is_finite() && (0.0..=1.0).contains(&dampening),
        "dampening",
        dampening,
        "0 <= dampening <= 1",
    );
    c.check(wd.is_finite() && wd >= 0.0, "weight_decay", wd, "a finite number >= 0");
    if nesterov {
        c.check(open(momentum, 0.0, 1.0), "momentum", momentum, "0 < momentum < 1 with Nesterov");
        c.check(dampening == 0.0, "dampening", dampening, "0 with Nesterov");
    }
}

/// Validated SGD.
#[derive(Debug, Clone, PartialEq)]
pub struct Sgd {
    cfg: SgdConfig,
}

/// SGD's state: the momentum buffer and the step count.
#[derive(Debug, Clone, PartialEq)]
pub struct SgdState<F> {
    /// Momentum buffer `b`.
    pub buffer: Vec<F>,
    /// Steps taken.
    pub t: usize,
}

impl Sgd {
    /// Validates the hyperparameters, reporting every invalid one.
    pub fn new(cfg: SgdConfig) -> Result<Self, FracError> {
        let mut c = Checks::default();
        check_momentum(&mut c, cfg.lr, cfg.momentum, cfg.dampening, cfg.nesterov, cfg.weight_decay);
        validated(c, Self { cfg })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &SgdConfig {
        &self.cfg
    }
}

impl<F: Real> Optimizer<F> for Sgd {
    type State = SgdState<F>;

    fn init(&self, n: usize) -> SgdState<F> {
        SgdState { buffer: vec![F::zero(); n], t: 0 }
    }

    fn learning_rate(&self) -> f64 {
        self.cfg.lr
    }

    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut SgdState<F>,
    ) -> Result<StepInfo, Divergence> {
        check_len(params.len(), grad.len(), state.buffer.len());
        let grad_norm = checked_norm(grad, state.t)?;
        let c = &self.cfg;
        let (lr, mu, omt, wd) =
            (F::of(lr), F::of(c.momentum), F::of(1.0 - c.dampening), F::of(c.weight_decay));
        let (first, has_m, nest, decay) =
            (state.t == 0, c.momentum != 0.0, c.nesterov, c.weight_decay != 0.0);
        for ((p, &g), b) in params.iter_mut().zip(grad).zip(state.buffer.iter_mut()) {
            let g = if decay { g + wd * *p } else { g };
            let d = heavy_ball(g, b, first, mu, omt, nest, has_m);
            *p = *p - lr * d;
        }
        state.t += 1;
        Ok(StepInfo { grad_norm })
    }
}
