//! The invariants of shared/spec/fracgrad.md and the PyTorch semantics of SGD and Adam.

use fracgrad::grid::rl_derivative;
use fracgrad::special::gamma;
use fracgrad::testfns::{Problem, TestFn};
use fracgrad::{
    Adam, AdamConfig, DivergenceReason, FracConfig, FracError, FracGd, FracKind, GlForm, Objective,
    Optimizer, Real, Sgd, SgdConfig, Stop, Termination, minimize,
};
use proptest::prelude::*;

const KINDS: [FracKind; 3] = [FracKind::RiemannLiouville, FracKind::Caputo, FracKind::GrunwaldLetnikov];

fn trajectory<F: Real, O: Optimizer<F>>(opt: &O, f: TestFn, x0: &[F], steps: usize) -> Vec<Vec<F>> {
    let p = Problem::new(f);
    let mut x = x0.to_vec();
    let mut g = vec![F::zero(); x.len()];
    let mut s = opt.init(x.len());
    let mut out = vec![x.clone()];
    for _ in 0..steps {
        p.eval(&x, &mut g);
        opt.step(opt.learning_rate(), &mut x, &g, &mut s).unwrap();
        out.push(x.clone());
    }
    out
}

fn unit_order_equals_sgd<F: Real + BitsEq>() {
    let settings =
        [(0.9, 0.0, false, 0.0), (0.99, 0.3, false, 1e-2), (0.9, 0.0, true, 1e-3), (0.0, 0.0, false, 0.0)];
    let x0: Vec<F> = (0..10).map(|i| F::of(-1.2 + 0.25 * i as f64)).collect();
    for (momentum, dampening, nesterov, weight_decay) in settings {
        let sgd = Sgd::new(SgdConfig { lr: 1e-4, momentum, dampening, nesterov, weight_decay }).unwrap();
        let want = trajectory(&sgd, TestFn::Rosenbrock(10), &x0, 300);
        for kind in KINDS {
            for gl_form in [GlForm::Sum, GlForm::History { len: 5 }] {
                let cfg = FracConfig {
                    kind,
                    lr: 1e-4,
                    alpha: 1.0,
                    momentum,
                    dampening,
                    nesterov,
                    weight_decay,
                    gl_form,
                    ..FracConfig::default()
                };
                let got = trajectory(&FracGd::new(cfg).unwrap(), TestFn::Rosenbrock(10), &x0, 300);
                for (a, b) in got.iter().zip(&want) {
                    assert!(
                        a.iter().zip(b).all(|(p, q)| (*p).to_bits_eq(*q)),
                        "{kind:?} {gl_form:?} differs from SGD"
                    );
                }
            }
        }
    }
}

trait BitsEq {
    fn to_bits_eq(self, other: Self) -> bool;
}
impl BitsEq for f32 {
    fn to_bits_eq(self, o: f32) -> bool {
        self.to_bits() == o.to_bits()
    }
}
impl BitsEq for f64 {
    fn to_bits_eq(self, o: f64) -> bool {
        self.to_bits() == o.to_bits()
    }
}

#[test]
fn alpha_one_is_bitwise_sgd_f64() {
    unit_order_equals_sgd::<f64>();
}

#[test]
fn alpha_one_is_bitwise_sgd_f32() {
    unit_order_equals_sgd::<f32>();
}

#[test]
fn multiplier_and_constants_match_the_spec() {
    let o = FracGd::new(FracConfig::default()).unwrap();
    let (c, c_n, kappa) = o.constants();
    assert!((1.0 / c - 1.7724538509055159).abs() < 1e-15);
    assert!((c_n - 1.0396).abs() < 5e-5, "{c_n}");
    assert_eq!(kappa, 0.0, "kappa is Caputo's only");
    for (n, want) in [(1, 1.7725), (2, 1.2533), (5, 1.0837), (10, 1.0396), (100, 1.0038)] {
        assert!((FracGd::c_n(1.5, n) - want).abs() < 5e-5, "c_{n} = {}", FracGd::c_n(1.5, n));
    }
    for (r, want) in [(1.0, 0.5642), (0.1, 1.7841), (0.01, 5.6419), (0.001, 5.6419)] {
        assert!((o.multiplier(r) - want).abs() < 5e-5, "m({r}) = {}", o.multiplier(r));
    }
    let cfgd = FracGd::new(FracConfig::of_kind(FracKind::Caputo)).unwrap();
    assert_eq!(cfgd.constants().2, 1.0);
    // At alpha = 1.5, CFGD's direction is m (2 g - g_prev) while the clip is inactive.
    let (theta, g, gp) = (0.3f64, 0.8, 0.5);
    assert!((cfgd.phi(theta, g, gp) - cfgd.multiplier(theta) * (2.0 * g - gp)).abs() < 1e-12);
    let near_two =
        FracGd::new(FracConfig { alpha: 2.0 - 1e-9, ..FracConfig::of_kind(FracKind::Caputo) }).unwrap();
    assert_eq!(near_two.constants().2, 10.0, "kappa capped at kappa_max");
}

fn check_finite<F: Real>(o: &FracGd, theta: F, g: F, gp: F) -> Result<(), TestCaseError> {
    let phi = o.phi(theta, g, gp);
    prop_assert!(phi.is_finite(), "phi({theta}, {g}, {gp}) = {phi}");
    Ok(())
}

proptest! {
    #[test]
    fn rl_and_gl_are_descent_directions(alpha in 0.05..1.99f64, theta in -50.0..50.0f64, g in -1e3..1e3f64, nodes in 1usize..40) {
        let rl = FracGd::new(FracConfig { alpha, ..FracConfig::of_kind(FracKind::RiemannLiouville) }).unwrap();
        let gl = FracGd::new(FracConfig { alpha, gl_nodes: nodes, ..FracConfig::of_kind(FracKind::GrunwaldLetnikov) }).unwrap();
        let (p_rl, p_gl) = (rl.phi(theta, g, 0.0), gl.phi(theta, g, 0.0));
        prop_assert!(p_rl * g >= 0.0 && p_gl * g >= 0.0);
        prop_assert_eq!(rl.phi(theta, 0.0, 0.0), 0.0);
        prop_assert_eq!(gl.phi(theta, 0.0, 0.0), 0.0);
        if g != 0.0 {
            prop_assert!((p_gl / p_rl - FracGd::c_n(alpha, nodes)).abs() < 1e-12 * FracGd::c_n(alpha, nodes));
        }
    }

    #[test]
    fn finite_inputs_give_finite_directions(alpha in prop_oneof![0.01..1.99f64, Just(2.0 - 1e-12), Just(1e-9)],
                                            g in -1e6..1e6f64, gp in -1e6..1e6f64) {
        for kind in KINDS {
            let o = FracGd::new(FracConfig { alpha, ..FracConfig::of_kind(kind) }).unwrap();
            for theta in [0.0, 1e30, -1e30, 1e-300, 3.0] {
                check_finite(&o, theta, g, gp)?;
                check_finite(&o, theta as f32, g as f32, gp as f32)?;
            }
        }
    }
}

/// Minimizes c/2 (theta - theta*)^2 with the spec's settings and returns the final theta.
fn quadratic_run(step: impl Fn(f64, f64, &mut f64) -> f64) -> f64 {
    let (c, target, eta, mu) = (3.0, 0.7, 1e-3, 0.99);
    let mut theta = 0.05;
    let mut b = 0.0;
    let mut g_prev = f64::NAN;
    for t in 0..10_000 {
        let g = c * (theta - target);
        let phi = step(theta, g, &mut g_prev);
        b = if t == 0 { phi } else { mu * b + phi };
        theta -= eta * b;
    }
    theta
}

#[test]
fn every_variant_reaches_the_minimum_of_a_quadratic() {
    for kind in KINDS {
        let o = FracGd::new(FracConfig::of_kind(kind)).unwrap();
        let problem = Quadratic { c: 3.0, target: 0.7 };
        let term = Termination { max_steps: 10_000, target_loss: None, explode_factor: None };
        let out = minimize(&problem, &o, vec![0.05f64], &term);
        assert_eq!(out.stop, Stop::Budget);
        assert!((out.params[0] - 0.7).abs() < 1e-6, "{kind:?} ended at {}", out.params[0]);
    }
    // Regression: the literal fixed-terminal RL direction T1(|delta|) (g + kappa h delta), a = 0,
    // converges to theta*/2, not theta*. The optimizers above must never do that.
    let t1 = |d: f64| d.abs().max(1e-2).powf(-0.5) / gamma(0.5);
    let literal = quadratic_run(|theta, g, _| t1(theta) * (g + 1.0 * 3.0 * theta));
    assert!((literal - 0.35).abs() < 1e-6, "the literal reading converges to {literal}");
}

struct Quadratic {
    c: f64,
    target: f64,
}
impl Objective<f64> for Quadratic {
    fn dim(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g[0] = self.c * (x[0] - self.target);
        0.5 * self.c * (x[0] - self.target).powi(2)
    }
}

proptest! {
    #[test]
    fn closed_forms_match_the_fractional_derivative_of_quadratics(
        alpha in 1.05..1.95f64, q0 in -2.0..2.0f64, q1 in -2.0..2.0f64, h in 0.1..3.0f64, delta in 0.2..2.0f64)
    {
        // q(theta) = q0 + q1 (theta - a) + h/2 (theta - a)^2 with a = 0; RL and Caputo derivatives of
        // order alpha at theta = delta, computed on a grid (exact for quadratics up to rounding).
        let q = |s: f64| q0 + q1 * s + 0.5 * h * s * s;
        let n = 400;
        let step = delta / n as f64;
        let samples: Vec<f64> = (0..=n).map(|j| q(j as f64 * step)).collect();
        let rl = rl_derivative(alpha, step, &samples, q1).unwrap()[n];
        let g = q1 + h * delta; // q'(theta)
        let t1 = delta.powf(1.0 - alpha) / gamma(2.0 - alpha);
        let kappa = (alpha - 1.0) / (2.0 - alpha);
        let t0 = q0 * delta.powf(-alpha) / gamma(1.0 - alpha);
        // RL with the constant term dropped: T1 (g + kappa h delta).
        prop_assert!((rl - t0 - t1 * (g + kappa * h * delta)).abs() < 1e-8 * (1.0 + rl.abs()));
        // Caputo keeps j >= 2 only: T1 h delta / (2 - alpha), curvature only.
        let caputo = rl - t0 - q1 * t1;
        prop_assert!((caputo - t1 * h * delta / (2.0 - alpha)).abs() < 1e-8 * (1.0 + caputo.abs()));
    }
}

/// An objective whose gradient becomes NaN at a set evaluation.
struct Poisoned {
    at: std::cell::Cell<usize>,
}
impl Objective<f64> for Poisoned {
    fn dim(&self) -> usize {
        2
    }
    fn eval(&self, x: &[f64], g: &mut [f64]) -> f64 {
        let k = self.at.get();
        self.at.set(k + 1);
        g[0] = if k == 5 { f64::NAN } else { x[0] };
        g[1] = x[1];
        0.5 * (x[0] * x[0] + x[1] * x[1])
    }
}

#[test]
fn non_finite_gradient_is_reported_with_its_step() {
    for opt in [
        fracgrad::AnyOptimizer::Sgd(Sgd::new(SgdConfig::default()).unwrap()),
        fracgrad::AnyOptimizer::Adam(Adam::new(AdamConfig::default()).unwrap()),
        fracgrad::AnyOptimizer::Frac(FracGd::new(FracConfig::default()).unwrap()),
    ] {
        let p = Poisoned { at: 0.into() };
        let term = Termination { max_steps: 100, target_loss: None, explode_factor: None };
        let out = minimize(&p, &opt, vec![1.0, 2.0], &term);
        match out.stop {
            Stop::Diverged(d) => {
                assert_eq!(d.step, 5, "{}", opt.name());
                assert_eq!(d.reason, DivergenceReason::NonFiniteGradient { index: 0 });
            }
            s => panic!("{}: {s:?}", opt.name()),
        }
        assert!(out.params.iter().all(|v| v.is_finite()), "nothing masked, nothing corrupted");
    }
}

#[test]
fn exploding_loss_is_divergence() {
    let sgd = Sgd::new(SgdConfig { lr: 2.0, ..SgdConfig::default() }).unwrap();
    let term = Termination { max_steps: 1000, target_loss: None, explode_factor: Some(1e3) };
    let out = minimize(&Quadratic { c: 3.0, target: 0.0 }, &sgd, vec![1.0f64], &term);
    assert!(
        matches!(out.stop, Stop::Diverged(ref d) if matches!(d.reason, DivergenceReason::LossExploded { .. }))
    );
    assert!(out.loss.is_finite() && out.loss <= 1.5e3);
}

#[test]
fn bad_hyperparameters_name_the_field_and_range() {
    let cases: [(FracConfig, &str, &str); 5] = [
        (FracConfig { alpha: 2.0, ..FracConfig::default() }, "alpha", "0 < alpha < 2"),
        (FracConfig { alpha: 0.0, ..FracConfig::default() }, "alpha", "0 < alpha < 2"),
        (FracConfig { lr: -1e-3, ..FracConfig::default() }, "lr", "> 0"),
        (FracConfig { momentum: 1.0, ..FracConfig::default() }, "momentum", "0 <= momentum < 1"),
        (FracConfig { rho: f64::NAN, ..FracConfig::default() }, "rho", "finite"),
    ];
    for (cfg, name, range) in cases {
        let e = FracGd::new(cfg).unwrap_err().to_string();
        assert!(e.contains(&format!("`{name}`")) && e.contains(range), "{e}");
    }
    let e = Sgd::new(SgdConfig { lr: f64::INFINITY, momentum: -0.1, ..SgdConfig::default() }).unwrap_err();
    assert!(matches!(e, FracError::InvalidParams(ref v) if v.len() == 2), "{e}");
    let e = Adam::new(AdamConfig { beta2: 1.0, ..AdamConfig::default() }).unwrap_err().to_string();
    assert!(e.contains("`beta2`") && e.contains("0 <= beta2 < 1"), "{e}");
}

#[test]
fn adam_and_adamw_follow_the_textbook_equations() {
    // Kingma and Ba's Adam (with PyTorch's placement of eps) and Loshchilov and Hutter's AdamW.
    for decoupled in [false, true] {
        let cfg = AdamConfig { lr: 0.05, weight_decay: 0.1, decoupled, ..AdamConfig::default() };
        let adam = Adam::new(cfg).unwrap();
        let f = TestFn::Rosenbrock(2);
        let got = trajectory(&adam, f, &[-1.0f64, 1.5], 50);
        let (mut x, mut m, mut v) = ([-1.0f64, 1.5], [0.0; 2], [0.0; 2]);
        for t in 1..=50 {
            let mut g = [0.0; 2];
            f.eval(&x, &mut g);
            for i in 0..2 {
                let gi = if decoupled { g[i] } else { g[i] + cfg.weight_decay * x[i] };
                if decoupled {
                    x[i] *= 1.0 - cfg.lr * cfg.weight_decay;
                }
                m[i] = cfg.beta1 * m[i] + (1.0 - cfg.beta1) * gi;
                v[i] = cfg.beta2 * v[i] + (1.0 - cfg.beta2) * gi * gi;
                let mh = m[i] / (1.0 - cfg.beta1.powi(t));
                let vh = v[i] / (1.0 - cfg.beta2.powi(t));
                x[i] -= cfg.lr * mh / (vh.sqrt() + cfg.eps);
            }
            for i in 0..2 {
                assert!(
                    (got[t as usize][i] - x[i]).abs() < 1e-10,
                    "step {t}: {} vs {}",
                    got[t as usize][i],
                    x[i]
                );
            }
        }
        assert!(got[1].iter().zip([-1.0, 1.5]).all(|(a, b)| (a - b).abs() > 0.04), "first step is about lr");
    }
}

#[test]
fn sgd_nesterov_matches_the_pytorch_recurrence() {
    let sgd =
        Sgd::new(SgdConfig { lr: 1e-3, momentum: 0.9, nesterov: true, ..SgdConfig::default() }).unwrap();
    let got = trajectory(&sgd, TestFn::Booth, &[0.0f64, 0.0], 20);
    let (mut x, mut b) = ([0.0f64, 0.0], [0.0; 2]);
    for t in 0..20 {
        let mut g = [0.0; 2];
        TestFn::Booth.eval(&x, &mut g);
        for i in 0..2 {
            b[i] = if t == 0 { g[i] } else { 0.9 * b[i] + g[i] };
            x[i] -= 1e-3 * (g[i] + 0.9 * b[i]);
        }
        assert!((got[t + 1][0] - x[0]).abs() < 1e-14 && (got[t + 1][1] - x[1]).abs() < 1e-14);
    }
}

#[test]
fn f32_and_f64_reach_the_same_minimum() {
    for kind in KINDS {
        let o = FracGd::new(FracConfig { lr: 1e-3, momentum: 0.9, ..FracConfig::of_kind(kind) }).unwrap();
        let term = Termination { max_steps: 5000, target_loss: None, explode_factor: None };
        let p = Problem::new(TestFn::Booth);
        let a = minimize(&p, &o, vec![0.0f64, 0.0], &term);
        let b = minimize(&p, &o, vec![0.0f32, 0.0], &term);
        assert!((a.params[0] - 1.0).abs() < 1e-5 && (b.params[0] as f64 - 1.0).abs() < 1e-3, "{kind:?}");
    }
}

#[test]
fn vectorized_loops_match_the_per_parameter_direction() {
    // The step's specialised loops against `phi` and the momentum recurrence written out.
    for alpha in [1.5, 0.7] {
        for kind in KINDS {
            let o = FracGd::new(FracConfig { alpha, lr: 1e-3, momentum: 0.9, ..FracConfig::of_kind(kind) })
                .unwrap();
            let mut x: Vec<f32> = (0..37).map(|i| (i as f32 - 18.0) * 0.07).collect();
            let mut y = x.clone();
            let (mut s, mut b, mut gp) = (o.init(x.len()), vec![0.0f32; 37], vec![0.0f32; 37]);
            let grad = |x: &[f32]| x.iter().map(|v| 2.0 * v - 0.3).collect::<Vec<f32>>();
            for t in 0..50 {
                let g = grad(&x);
                o.step(1e-3, &mut x, &g, &mut s).unwrap();
                let g = grad(&y);
                for i in 0..37 {
                    let prev = if t == 0 { g[i] } else { gp[i] };
                    let phi = o.phi(y[i], g[i], prev);
                    gp[i] = g[i];
                    b[i] = if t == 0 { phi } else { 0.9 * b[i] + 1.0 * phi };
                    y[i] -= 1e-3 * b[i];
                }
                assert!(
                    x.iter().zip(&y).all(|(a, c)| a.to_bits() == c.to_bits()),
                    "{kind:?} alpha {alpha} step {t}"
                );
            }
        }
    }
}
