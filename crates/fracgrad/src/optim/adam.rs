//! Adam and AdamW with PyTorch's semantics (`torch.optim.Adam`, `torch.optim.AdamW`, single-tensor
//! path), step count `t` from 1:
//!
//! ```text
//! Adam:  g = grad + lambda theta          AdamW:  theta = theta (1 - lr lambda),  g = grad
//! m = m + (1 - beta1) (g - m)
//! v = beta2 v + (1 - beta2) g^2
//! theta = theta - (lr / (1 - beta1^t)) m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
//! ```

use super::{Divergence, Optimizer, Real, StepInfo, check_len, checked_norm, validated};
use crate::error::{Checks, FracError};

/// Adam hyperparameters (PyTorch defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate, > 0.
    pub lr: f64,
    /// First-moment decay, in [0, 1).
    pub beta1: f64,
    /// Second-moment decay, in [0, 1).
    pub beta2: f64,
    /// Denominator offset, > 0.
    pub eps: f64,
    /// Weight decay, >= 0: L2 for Adam, decoupled for AdamW.
    pub weight_decay: f64,
    /// AdamW (decoupled weight decay) instead of Adam.
    pub decoupled: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0, decoupled: false }
    }
}

/// Validated Adam or AdamW.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    cfg: AdamConfig,
}

/// Adam's state: both moments and the step count.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamState<F> {
    /// First moment.
    pub m: Vec<F>,
    /// Second moment.
    pub v: Vec<F>,
    /// Steps taken.
    pub t: usize,
}

impl Adam {
    /// Validates the hyperparameters, reporting every invalid one.
    pub fn new(cfg: AdamConfig) -> Result<Self, FracError> {
        let mut c = Checks::default();
        c.check(cfg.lr.is_finite() && cfg.lr > 0.0, "lr", cfg.lr, "a finite learning rate > 0");
        c.check(
            cfg.beta1.is_finite() && (0.0..1.0).contains(&cfg.beta1),
            "beta1",
            cfg.beta1,
            "0 <= beta1 < 1",
        );
        c.check(
            cfg.beta2.is_finite() && (0.0..1.0).contains(&cfg.beta2),
            "beta2",
            cfg.beta2,
            "0 <= beta2 < 1",
        );
        c.check(cfg.eps.is_finite() && cfg.eps > 0.0, "eps", cfg.eps, "a finite number > 0");
        c.check(
            cfg.weight_decay.is_finite() && cfg.weight_decay >= 0.0,
            "weight_decay",
            cfg.weight_decay,
            "a finite number >= 0",
        );
        validated(c, Self { cfg })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &AdamConfig {
        &self.cfg
    }
}

impl<F: Real> Optimizer<F> for Adam {
    type State = AdamState<F>;

    fn init(&self, n: usize) -> AdamState<F> {
        AdamState { m: vec![F::zero(); n], v: vec![F::zero(); n], t: 0 }
    }

    fn learning_rate(&self) -> f64 {
        self.cfg.lr
    }

    fn step(
        &self,
        lr: f64,
        params: &mut [F],
        grad: &[F],
        state: &mut AdamState<F>,
    ) -> Result<StepInfo, Divergence> {
        check_len(params.len(), grad.len(), state.m.len());
        let grad_norm = checked_norm(grad, state.t)?;
        state.t += 1;
        let c = &self.cfg;
        let t = state.t as i32;
        let bc1 = 1.0 - c.beta1.powi(t);
        let bc2_sqrt = F::of((1.0 - c.beta2.powi(t)).sqrt());
        let step_size = F::of(lr / bc1);
        let (b1c, b2, b2c, eps) = (F::of(1.0 - c.beta1), F::of(c.beta2), F::of(1.0 - c.beta2), F::of(c.eps));
        let wd = F::of(c.weight_decay);
        let (l2, decay_factor) = match (c.weight_decay != 0.0, c.decoupled) {
            (true, false) => (true, F::one()),
            (true, true) => (false, F::of(1.0 - lr * c.weight_decay)),
            _ => (false, F::one()),
        };
        for (((p, &g), m), v) in params.iter_mut().zip(grad).zip(state.m.iter_mut()).zip(state.v.iter_mut()) {
            if c.decoupled {
                *p = *p * decay_factor;
            }
            let g = if l2 { g + wd * *p } else { g };
            *m = *m + b1c * (g - *m);
            *v = b2 * *v + b2c * g * g;
            let denom = v.sqrt() / bc2_sqrt + eps;
            *p = *p - step_size * (*m / denom);
        }
        Ok(StepInfo { grad_norm })
    }
}
