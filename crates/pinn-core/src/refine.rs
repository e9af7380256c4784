//! Quasi-Newton refinement: L-BFGS with a More-Thuente line search (the argmin crate) on the
//! full-batch loss of a [`Pinn`], in f64.
//!
//! The PINN literature's usual recipe is a first-order warm start (Adam) followed by L-BFGS: Adam
//! finds the basin, L-BFGS, using curvature from the last `memory` gradient differences, then
//! converges within it far faster than a first-order method at a decayed rate. Every iteration
//! needs one or more loss-and-gradient evaluations (the line search's trial points). What is
//! returned is the lowest-loss point evaluated, whatever happened after it: the line search may
//! accept a step without the strong Wolfe conditions at its unusual exits, and it gives up (an
//! error in argmin) at a trial point whose loss is not finite; both end the refinement with the
//! best point so far and say why.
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

use std::cell::{Cell, RefCell};

use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;

use crate::PinnError;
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
}

impl Default for LbfgsConfig {
    fn default() -> Self {
        Self { iterations: 1000, memory: 10, tol_grad: 1e-10, tol_cost: 0.0 }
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
    /// Iterations run (`None` when the line search gave up: argmin then returns no state).
    pub iterations: Option<usize>,
    /// Loss-and-gradient evaluations (each costs about one epoch), the initial point's included.
    pub evaluations: usize,
    /// Why it stopped, in argmin's words.
    pub stop: String,
}

/// The loss as argmin sees it: the gradient of the last evaluated point is kept, since the line
/// search asks for the cost and then the gradient of the same point.
struct Objective<'a, R, P> {
    pinn: RefCell<&'a mut Pinn<f64, R>>,
    last: RefCell<(Vec<f64>, Vec<f64>, f64)>,
    /// The lowest loss evaluated, its evaluation and parameters.
    best: &'a RefCell<(f64, usize, Vec<f64>)>,
    evaluations: &'a Cell<usize>,
    progress: RefCell<P>,
}

impl<R: Residual, P: FnMut(usize, f64, &[f64])> Objective<'_, R, P> {
    fn evaluate(&self, params: &[f64]) -> Result<f64, ArgminError> {
        let mut last = self.last.borrow_mut();
        if last.0 != params {
            let (p, g, l) = &mut *last;
            p.clear();
            p.extend_from_slice(params);
            g.resize(params.len(), 0.0);
            *l = self.pinn.borrow_mut().loss_and_grad(params, g).total;
            let k = self.evaluations.get();
            let mut best = self.best.borrow_mut();
            if *l < best.0 {
                *best = (*l, k, p.clone());
            }
            self.evaluations.set(k + 1);
            (self.progress.borrow_mut())(k + 1, *l, p);
        }
        // A non-finite loss is reported as infinite: argmin's line search then gives up, and the
        // refinement ends with the best point so far.
        Ok(if last.2.is_finite() { last.2 } else { f64::INFINITY })
    }
}

impl<R: Residual, P: FnMut(usize, f64, &[f64])> CostFunction for Objective<'_, R, P> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, ArgminError> {
        self.evaluate(p)
    }
}

impl<R: Residual, P: FnMut(usize, f64, &[f64])> Gradient for Objective<'_, R, P> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, p: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        self.evaluate(p)?;
        Ok(self.last.borrow().1.clone())
    }
}

/// Refines `init` with L-BFGS on `pinn`'s loss. `progress(evaluation, loss, params)` is called
/// after every loss-and-gradient evaluation (the initial point is evaluation 1; line-search trials
/// included).
///
/// Errors: an initial point whose loss is not finite, or settings argmin refuses. A line search
/// that gives up is not an error: the best point so far is returned with the reason in `stop`.
pub fn refine<R: Residual>(
    pinn: &mut Pinn<f64, R>,
    init: Vec<f64>,
    cfg: &LbfgsConfig,
    progress: impl FnMut(usize, f64, &[f64]),
) -> Result<RefineOutcome, PinnError> {
    let n = init.len();
    let evaluations = Cell::new(0);
    let best = RefCell::new((f64::INFINITY, 0, Vec::new()));
    let objective = Objective {
        pinn: RefCell::new(pinn),
        last: RefCell::new((Vec::with_capacity(n), vec![0.0; n], f64::NAN)),
        best: &best,
        evaluations: &evaluations,
        progress: RefCell::new(progress),
    };
    let l0 = objective.evaluate(&init).map_err(|e| PinnError::Refine(e.to_string()))?;
    if !l0.is_finite() {
        return Err(PinnError::Refine(format!("the initial loss is {l0}")));
    }
    let fail = |e: ArgminError| PinnError::Refine(e.to_string());
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), cfg.memory.max(1))
        .with_tolerance_grad(cfg.tol_grad)
        .map_err(fail)?
        .with_tolerance_cost(cfg.tol_cost)
        .map_err(fail)?;
    let run = Executor::new(objective, solver)
        .configure(|s| s.param(init).max_iters(cfg.iterations as u64))
        .timer(false)
        .run();
    let (iterations, stop) = match run {
        Ok(result) => {
            let state = result.state();
            let stop = match state.get_termination_reason() {
                Some(TerminationReason::MaxItersReached) => "iteration limit".to_string(),
                Some(r) => r.text().to_string(),
                None => "running".to_string(),
            };
            (Some(state.get_iter() as usize), stop)
        }
        Err(e) => (None, format!("the line search gave up: {e}")),
    };
    let (loss, best_evaluation, params) = best.into_inner();
    Ok(RefineOutcome { params, loss, best_evaluation, iterations, evaluations: evaluations.get(), stop })
}
