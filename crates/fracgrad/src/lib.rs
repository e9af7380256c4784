//! # fracgrad
//!
//! Fractional calculus on uniform grids and the fractional gradient descent optimizers of
//! *Physics-Aware Machine Learning Approach for High-Precision Quadcopter Dynamics Modeling*
//! (Drones 2025, 9(3), 187), section 3.1, as made precise by the project's spec
//! (shared/spec/fracgrad.md), next to SGD and Adam with PyTorch's semantics.
//!
//! - [`special`]: Gamma and ln Gamma (libm) and the Mittag-Leffler function `E_(alpha,beta)`.
//! - [`grid`]: Grunwald-Letnikov derivative, Riemann-Liouville integral (product trapezoid),
//!   Caputo derivative (L1 for `0 < alpha < 1`, L2-type for `1 < alpha < 2`), Riemann-Liouville
//!   derivative, Grunwald-Letnikov weights.
//! - [`optim`]: the [`Optimizer`] trait over a flat parameter vector (f32 or f64), [`Sgd`],
//!   [`Adam`] (and AdamW), [`FracGd`] (RLFGD, CFGD, GLFGD), [`minimize`] with termination on a
//!   budget, a target loss or divergence.
//! - [`testfns`]: Rosenbrock, Beale, Booth, Himmelblau, Rastrigin and Ackley with gradients.
//!
//! ```
//! use fracgrad::{FracConfig, FracGd, FracKind, Optimizer, minimize, Termination, Stop};
//! use fracgrad::testfns::{TestFn, Problem};
//!
//! // CFGD at the paper's order 1.5 with momentum 0.9 on the Booth function.
//! let opt = FracGd::new(FracConfig { kind: FracKind::Caputo, lr: 1e-3, momentum: 0.9, ..FracConfig::default() })?;
//! let problem = Problem::new(TestFn::Booth);
//! let term = Termination { max_steps: 20_000, target_loss: Some(1e-10), explode_factor: Some(1e6) };
//! let out = minimize(&problem, &opt, vec![0.0f64, 0.0], &term);
//! assert_eq!(out.stop, Stop::Target);
//! assert!((out.params[0] - 1.0).abs() < 1e-4 && (out.params[1] - 3.0).abs() < 1e-4);
//! # Ok::<(), fracgrad::FracError>(())
//! ```
//!
//! ## The fractional optimizers: interpretation register
//! The paper's formulas are partly garbled and, read literally, give no descent method at
//! `alpha = 1.5` (a fixed-terminal curvature term moves the fixed point to `theta*/2`; a literal
//! Caputo derivative of order in (1, 2) keeps only curvature). The spec keeps a positive multiplier
//! on the gradient and moves curvature to a short-memory terminal. Choices where the paper is
//! silent or garbled:
//! - I1: the derivatives at the terminal `a` are replaced by derivatives at the current point.
//! - I2: the series is truncated after its first kept term.
//! - I3: Caputo is reinterpreted with the previous iterate as terminal and the secant
//!   `g - g_prev` for `h * dtheta` (clipped to `zeta |g|`); the literal form is curvature only.
//! - I4: Grunwald-Letnikov is an N-node sum, N = 10 (the "short memory of 10" of GL optimizers);
//!   on the local first-order model it equals `c_N` times RLFGD. A history form over past
//!   gradients is an option.
//! - I5: the distance to the terminal is clamped to `[rho, R] = [1e-2, 1e2]` (the literature uses
//!   an epsilon of 1e-6 to 1e-8).
//! - I6: no second moment by default (the paper's "(v_t + eps)" is offered as an option, read as
//!   `sqrt(v_t) + eps`).
//! - I7: weight decay is applied before the fractional map.
//! - I8: `a` is one scalar for all parameters, biases included.
//! - I9: for `theta < a` the sign comes from `g` (mirror convention), never from `delta`.
//! - I10: dampening 0 and Nesterov off, the PyTorch defaults (Algorithm 1 names them without values).
//! - I11: one epoch is one full-batch step over all collocation points.
//!
//! At `alpha = 1` all three are bitwise SGD with the same momentum, dampening, Nesterov and weight
//! decay (tested).

pub mod error;
pub mod grid;
pub mod optim;
pub mod special;
pub mod testfns;

pub use error::FracError;
pub use optim::{
    Adam, AdamConfig, AnyOptimizer, Divergence, DivergenceReason, FracConfig, FracGd, FracKind, GlForm,
    Objective, Optimizer, Outcome, Real, Sgd, SgdConfig, StepInfo, Stop, Termination, minimize,
};
