//! Quasi-Newton refinement: L-BFGS with a More-Thuente line search on the full-batch loss of a
//! [`Pinn`], in f64 (argmin 0.10's algorithm, evaluated to the same bits on buffers made once:
//! `lbfgs`).
//!
//! The PINN literature's usual recipe is a first-order warm start (Adam) followed by L-BFGS: Adam
//! finds the basin, L-BFGS, using curvature from the last `memory` gradient differences, then
//! converges within it far faster than a first-order method at a decayed rate. Every iteration
//! needs one or more loss-and-gradient evaluations (the line search's trial points). What is
//! returned is the lowest-loss point evaluated, whatever happened after it: the line search may
//! accept a step without the strong Wolfe conditions at its unusual exits, and it gives up at a
//! trial point whose loss is not finite; both end the refinement with the best point so far and
//! say why.
//!
//! ```
//! use pinn_core::{refine, Activation, Head, LbfgsConfig, Mlp, MlpConfig, Pinn, QuadLoss, QuadModel, QuadWeights, LossKind};
//! # let mass = 1.2;
//! # let model = QuadModel {
//! #     mass, gravity: 9.81, inertia: [0.01, 0.01, 0.02], rotor_inertia: 0.0, drag: None,
//! #     alloc_inv: [[0.25; 4]; 4], omega_p_signs: [1.0, -1.0, 1.0, -1.0], speed_limits: (0.0, 1e4),
//! # };
//! let times: Vec<f64> = (0..32).map(|j| j as f64 / 31.0).collect();
//! let reference = times.iter().map(|&t| [t, 0.0, 1.0, 0.0]).collect();
//! let w = QuadWeights { physics: 1.0, tracking: 100.0, yaw: 1.0, initial: 1.0, rotor: 1.0 };
//! let loss = QuadLoss::new(model, w, LossKind::Mse, &times, reference, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
//! let mlp = Mlp::new(MlpConfig { hidden: vec![16, 16], outputs: 10, activation: Activation::Tanh, fourier: 0, horizon_s: 1.0 })?;
//! let mut pinn = Pinn::<f64, _>::new(mlp, Head::identity(10), loss, times);
//! let init = pinn.mlp().init::<f64>(0);
//! let l0 = pinn.loss(&init).total;
//! let out = refine(&mut pinn, init, &LbfgsConfig { iterations: 50, ..LbfgsConfig::default() }, |_, _, _| {})?;
//! assert!(out.loss < 0.1 * l0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::PinnError;
use crate::lbfgs::{Evaluate, Settings, Stop, minimize};
use crate::loss::Residual;
use crate::train::Pinn;

/// L-BFGS settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LbfgsConfig {
    /// Largest number of iterations.
    pub iterations: usize,
    /// Gradient differences kept (the `m` of L-BFGS).
    pub memory: usize,
    /// Stop when the gradient's 2-norm falls below this.
    pub tol_grad: f64,
    /// Stop when an iteration lowers the loss by less than this (absolute).
    pub tol_cost: f64,
    /// Sum the dot products in index order, as argmin 0.10 does, instead of in eight lanes: every
    /// evaluated point is then argmin's to the bit (about 15 % slower on the 3 x 64 network).
    pub argmin_dots: bool,
}

impl Default for LbfgsConfig {
    fn default() -> Self {
        Self { iterations: 1000, memory: 10, tol_grad: 1e-10, tol_cost: 0.0, argmin_dots: false }
    }
}

/// What [`refine`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOutcome {
    /// The lowest-loss parameters evaluated.
    pub params: Vec<f64>,
    /// Their loss.
    pub loss: f64,
    /// The evaluation that found them (0: the initial point).
    pub best_evaluation: usize,
    /// Iterations run.
    pub iterations: usize,
    /// Loss-and-gradient evaluations (each costs about one epoch), the initial point's included.
    pub evaluations: usize,
    /// Why it stopped: `iteration limit`, or the solver's words (argmin's).
    pub stop: String,
}

/// The loss as the minimizer sees it: the gradient of the last evaluated point is kept, since
/// the line search asks for the cost and then the gradient of the same point.
struct Objective<'a, R, P> {
    pinn: &'a mut Pinn<f64, R>,
    last: (Vec<f64>, Vec<f64>, f64),
    /// The lowest loss evaluated, its evaluation and parameters.
    best: (f64, usize, Vec<f64>),
    evaluations: usize,
    progress: P,
}

impl<R: Residual, P: FnMut(usize, f64, &[f64])> Objective<'_, R, P> {
    fn evaluate(&mut self, params: &[f64]) -> f64 {
        let (p, g, l) = &mut self.last;
        if p.as_slice() != params {
            p.clear();
            p.extend_from_slice(params);
            g.resize(params.len(), 0.0);
            *l = self.pinn.loss_and_grad(params, g).total;
            let k = self.evaluations;
            if *l < self.best.0 {
                let best = &mut self.best;
                best.0 = *l;
                best.1 = k;
                best.2.clear();
                best.2.extend_from_slice(p);
            }
            self.evaluations = k + 1;
            (self.progress)(k + 1, *l, p);
        }
        // A non-finite loss is reported as infinite: the line search then gives up, and the
        // refinement ends with the best point so far.
        if l.is_finite() { *l } else { f64::INFINITY }
    }
}

impl<R: Residual, P: FnMut(usize, f64, &[f64])> Evaluate for Objective<'_, R, P> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        self.evaluate(x)
    }

    fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
        self.evaluate(x);
        g.copy_from_slice(&self.last.1);
    }
}

/// Refines `init` with L-BFGS on `pinn`'s loss. `progress(evaluation, loss, params)` is called
/// after every loss-and-gradient evaluation (the initial point is evaluation 1; line-search trials
/// included).
///
/// Errors: an initial point whose loss is not finite, or negative tolerances. A line search that
/// gives up is not an error: the best point so far is returned with the reason in `stop`.
pub fn refine<R: Residual>(
    pinn: &mut Pinn<f64, R>,
    init: Vec<f64>,
    cfg: &LbfgsConfig,
    progress: impl FnMut(usize, f64, &[f64]),
) -> Result<RefineOutcome, PinnError> {
    let n = init.len();
    if !(cfg.tol_grad >= 0.0 && cfg.tol_cost >= 0.0) {
        return Err(PinnError::Refine(format!(
            "the tolerances must be >= 0 (gradient {}, cost {})",
            cfg.tol_grad, cfg.tol_cost
        )));
    }
    let mut objective = Objective {
        pinn,
        last: (Vec::with_capacity(n), vec![0.0; n], f64::NAN),
        best: (f64::INFINITY, 0, Vec::with_capacity(n)),
        evaluations: 0,
        progress,
    };
    let l0 = objective.evaluate(&init);
    if !l0.is_finite() {
        return Err(PinnError::Refine(format!("the initial loss is {l0}")));
    }
    let settings = Settings {
        iterations: cfg.iterations,
        memory: cfg.memory,
        tol_grad: cfg.tol_grad,
        tol_cost: cfg.tol_cost,
        in_order: cfg.argmin_dots,
    };
    let mut x = init;
    let (iterations, stop) = minimize(&mut objective, &mut x, &settings);
    let stop = match stop {
        Stop::MaxIters => "iteration limit".to_string(),
        other => other.text().to_string(),
    };
    let (loss, best_evaluation, params) = objective.best;
    Ok(RefineOutcome { params, loss, best_evaluation, iterations, evaluations: objective.evaluations, stop })
}
