//! The L-BFGS of src/lbfgs.rs against argmin 0.10's, which it reproduces with `argmin_dots`: the
//! same points evaluated in the same order, to the same bits, on the quadcopter loss and on a
//! loss that turns non-finite in the middle of a line search (the line search then gives up the
//! same way). With its own dot products (in lanes) it ends where argmin does, within rounding.

use std::cell::{Cell, RefCell};

use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use fracgrad::{Adam, AdamConfig};
use pinn_core::{
    Activation, Head, LbfgsConfig, LossKind, LossTerms, Mlp, MlpConfig, Pinn, PinnError, QuadLoss, QuadModel,
    QuadWeights, Residual, Streams, TrainConfig, refine, train,
};

/// What the argmin version returned.
#[derive(Debug)]
struct Old {
    params: Vec<f64>,
    loss: f64,
    best_evaluation: usize,
    iterations: Option<usize>,
    evaluations: usize,
    stop: String,
}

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

/// The refinement as it was, through argmin 0.10's LBFGS and MoreThuenteLineSearch.
fn argmin_refine<R: Residual>(
    pinn: &mut Pinn<f64, R>,
    init: Vec<f64>,
    cfg: &LbfgsConfig,
    progress: impl FnMut(usize, f64, &[f64]),
) -> Result<Old, PinnError> {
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
    Ok(Old { params, loss, best_evaluation, iterations, evaluations: evaluations.get(), stop })
}

/// The quadcopter loss on `n` points of a 1 s flight to (t, 0, 1 + t / 2) with yaw 0, whose loss
/// is NaN from evaluation `nan_from` on (counting every evaluation of this residual).
struct Quad {
    loss: QuadLoss,
    calls: Cell<usize>,
    nan_from: usize,
}

impl Residual for Quad {
    fn channels(&self) -> usize {
        self.loss.channels()
    }
    fn term_names(&self) -> &'static [&'static str] {
        self.loss.term_names()
    }
    fn evaluate(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms {
        let k = self.calls.get();
        self.calls.set(k + 1);
        let mut t = self.loss.evaluate(q, dq);
        if k >= self.nan_from {
            t.total = f64::NAN;
        }
        t
    }
}

fn quad(hidden: Vec<usize>, activation: Activation, n: usize, nan_from: usize) -> Pinn<f64, Quad> {
    let model = QuadModel {
        mass: 1.2,
        gravity: 9.81,
        inertia: [0.01, 0.01, 0.02],
        rotor_inertia: 1e-5,
        drag: Some([0.1, 0.1, 0.2]),
        alloc_inv: [
            [0.25, 0.0, 1.0, 2.0],
            [0.25, -1.0, 0.0, -2.0],
            [0.25, 0.0, -1.0, 2.0],
            [0.25, 1.0, 0.0, -2.0],
        ],
        omega_p_signs: [1.0, -1.0, 1.0, -1.0],
        speed_limits: (0.0, 1e4),
    };
    let times: Vec<f64> = (0..n).map(|j| j as f64 / (n - 1) as f64).collect();
    let reference = times.iter().map(|&t| [t, 0.0, 1.0 + 0.5 * t, 0.0]).collect();
    let w = QuadWeights { physics: 1.0, tracking: 100.0, yaw: 1.0, initial: 1.0, rotor: 1.0 };
    let loss = QuadLoss::new(model, w, LossKind::Mse, &times, reference, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let mlp = Mlp::new(MlpConfig { hidden, outputs: 10, activation, fourier: 2, horizon_s: 1.0 }).unwrap();
    Pinn::new(mlp, Head::identity(10), Quad { loss, calls: Cell::new(0), nan_from }, times)
}

/// Both refinements from the same start on fresh copies of the problem: everything equal.
fn same(make: impl Fn() -> Pinn<f64, Quad>, init: &[f64], cfg: &LbfgsConfig) -> (usize, String) {
    let (mut a, mut b) = (make(), make());
    let (mut la, mut lb) = (Vec::new(), Vec::new());
    let cfg = &LbfgsConfig { argmin_dots: true, ..*cfg };
    let new = refine(&mut a, init.to_vec(), cfg, |k, l, p| {
        la.push((k, l.to_bits(), p.iter().map(|v| v.to_bits()).sum::<u64>()))
    });
    let old = argmin_refine(&mut b, init.to_vec(), cfg, |k, l, p| {
        lb.push((k, l.to_bits(), p.iter().map(|v| v.to_bits()).sum::<u64>()))
    });
    let (new, old) = (new.unwrap(), old.unwrap());
    assert_eq!(la, lb, "the evaluations differ");
    assert_eq!(Some(new.iterations), old.iterations);
    assert_eq!(new.evaluations, old.evaluations);
    assert_eq!(new.stop, old.stop);
    assert_eq!(new.best_evaluation, old.best_evaluation);
    assert_eq!(new.loss.to_bits(), old.loss.to_bits());
    assert!(
        new.params.iter().zip(&old.params).all(|(a, b)| a.to_bits() == b.to_bits()),
        "the best points differ"
    );
    (new.evaluations, new.stop)
}

#[test]
fn the_same_evaluations_to_the_bit_as_argmin() {
    for (hidden, act) in [(vec![16, 16], Activation::Tanh), (vec![12], Activation::Sigmoid)] {
        let make = || quad(hidden.clone(), act, 24, usize::MAX);
        let mut pinn = make();
        let init = pinn.mlp().init::<f64>(7);
        // From the initialisation and from an Adam warm start; short and long memories; a run
        // that ends at its limit and one that may converge first.
        let adam = Adam::new(AdamConfig { lr: 1e-2, ..Default::default() }).unwrap();
        let warm = train(
            &mut pinn,
            &adam,
            init.clone(),
            &TrainConfig { epochs: 200, keep_best: true, ..Default::default() },
            |_, _, _| {},
        );
        for start in [&init, &warm.params] {
            for (memory, iterations) in [(1, 40), (3, 5), (10, 150)] {
                let (evals, stop) =
                    same(make, start, &LbfgsConfig { iterations, memory, ..LbfgsConfig::default() });
                assert!(evals > iterations.min(5), "{evals} evaluations, {stop}");
            }
        }
        // Tolerances that stop it: the gradient's before the first iteration, the loss's change
        // after one.
        let (evals, stop) =
            same(make, &warm.params, &LbfgsConfig { tol_grad: 1e9, ..LbfgsConfig::default() });
        assert_eq!((evals, stop.as_str()), (1, "Solver converged"));
        let (evals, stop) =
            same(make, &warm.params, &LbfgsConfig { tol_cost: 1e9, ..LbfgsConfig::default() });
        assert!(evals > 1 && stop == "Solver converged", "{evals} {stop}");
    }
}

#[test]
fn a_loss_that_turns_non_finite_ends_both_the_same_way() {
    for nan_from in [3, 9, 20] {
        let make = || quad(vec![16, 16], Activation::Tanh, 24, nan_from);
        let init = make().mlp().init::<f64>(1);
        let (evals, stop) = same(make, &init, &LbfgsConfig { iterations: 50, ..LbfgsConfig::default() });
        assert!(stop.starts_with("Line search terminated with:"), "{stop} after {evals} evaluations");
    }
}

#[test]
fn with_its_own_dot_products_it_ends_where_argmin_does() {
    let make = || quad(vec![16, 16], Activation::Tanh, 24, usize::MAX);
    let init = make().mlp().init::<f64>(7);
    let cfg = LbfgsConfig { iterations: 30, ..LbfgsConfig::default() };
    let lanes = refine(&mut make(), init.clone(), &cfg, |_, _, _| {}).unwrap();
    let exact = refine(&mut make(), init, &LbfgsConfig { argmin_dots: true, ..cfg }, |_, _, _| {}).unwrap();
    // The sums round differently, so the iterates drift apart, slowly: after 30 iterations the
    // losses agree to about 1e-11 here (not to the bit: the lanes are in use).
    let gap = (lanes.loss - exact.loss).abs();
    assert!(gap > 0.0 && gap <= 1e-6 * exact.loss, "{} against {}", lanes.loss, exact.loss);
    assert_eq!(lanes.iterations, exact.iterations);
}
