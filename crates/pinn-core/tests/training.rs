//! The losses' gradients, the head, the trainer on a known ODE, divergence detection.

use fracgrad::{Adam, AdamConfig, Sgd, SgdConfig};
use pinn_core::loss::{LossTerms, Streams, at};
use pinn_core::{
    Activation, Backoff, Head, LbfgsConfig, LossKind, Mlp, MlpConfig, Pinn, QuadLoss, QuadModel, QuadWeights,
    Residual, Schedule, TrainConfig, TrainStop, refine, train,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// x'' + 2 zeta w x' + w^2 x = 0, x(0) = 1, x'(0) = 0, as an MSE residual plus the initial condition.
struct Oscillator {
    zeta: f64,
    w: f64,
}

impl Residual for Oscillator {
    fn channels(&self) -> usize {
        1
    }
    fn term_names(&self) -> &'static [&'static str] {
        &["physics", "initial"]
    }
    fn evaluate(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms {
        let n = q.n;
        let (a, b) = (2.0 * self.zeta * self.w, self.w * self.w);
        let mut phys = 0.0;
        for j in 0..n {
            let r = q.get(2, j, 0) + a * q.get(1, j, 0) + b * q.get(0, j, 0);
            phys += r * r / n as f64;
            let g = 2.0 * r / n as f64;
            dq[at(1, n, 2, j, 0)] += g;
            dq[at(1, n, 1, j, 0)] += a * g;
            dq[at(1, n, 0, j, 0)] += b * g;
        }
        let (e, v) = (q.get(0, 0, 0) - 1.0, q.get(1, 0, 0));
        dq[at(1, n, 0, 0, 0)] += 20.0 * e;
        dq[at(1, n, 1, 0, 0)] += 20.0 * v;
        let mut t = LossTerms::default();
        t.push(phys);
        t.push(10.0 * (e * e + v * v));
        t
    }
}

fn times(n: usize, t_end: f64) -> Vec<f64> {
    (0..n).map(|j| t_end * j as f64 / (n - 1) as f64).collect()
}

#[test]
fn learns_a_damped_oscillator() {
    let (zeta, w, t_end) = (0.2, 2.0, 3.0);
    let mlp = Mlp::new(MlpConfig {
        hidden: vec![32, 32],
        outputs: 1,
        activation: Activation::Tanh,
        fourier: 0,
        horizon_s: t_end,
    })
    .unwrap();
    let ts = times(64, t_end);
    let mut pinn = Pinn::new(mlp.clone(), Head::identity(1), Oscillator { zeta, w }, ts);
    let adam = Adam::new(AdamConfig { lr: 1e-2, ..AdamConfig::default() }).unwrap();
    let cfg = TrainConfig {
        epochs: 4000,
        schedule: Schedule::Exponential { final_factor: 0.05 },
        keep_best: true,
        ..TrainConfig::default()
    };
    let out = train(&mut pinn, &adam, mlp.init::<f64>(1), &cfg, |_, _, _| {});
    assert_eq!(out.stop, TrainStop::Completed);
    // The exact solution, checked between the collocation points too.
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let exact = |t: f64| (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
    let fine = times(301, t_end);
    let q = pinn.predict(&out.params, &fine);
    let err = fine.iter().enumerate().map(|(j, &t)| (q[j] - exact(t)).abs()).fold(0.0, f64::max);
    assert!(err < 1e-2, "max error {err} (best loss {:e})", out.best.0);
}

fn quad_loss(ts: &[f64], kind: LossKind) -> QuadLoss {
    let (b, c, d) = (1.076e-5, 1.632e-7, 0.16);
    // Allocation of the X layout (rows T, tau_x, tau_y, tau_z) and its inverse.
    let a = [[b, b, b, b], [b * d, -b * d, -b * d, b * d], [-b * d, -b * d, b * d, b * d], [c, -c, c, -c]];
    let inv = invert4(a);
    let model = QuadModel {
        mass: 1.2,
        gravity: 9.81,
        inertia: [0.0123, 0.0123, 0.0224],
        rotor_inertia: 2.7e-5,
        drag: Some([0.1, 0.1, 0.1]),
        alloc_inv: inv,
        omega_p_signs: [1.0, -1.0, 1.0, -1.0],
        speed_limits: (75.0, 925.0),
    };
    let weights = QuadWeights { physics: 1.0, tracking: 100.0, yaw: 100.0, initial: 100.0, rotor: 10.0 };
    let reference = ts.iter().map(|t| [t.sin(), 0.5 * t, 1.5, 0.0]).collect();
    QuadLoss::new(model, weights, kind, ts, reference, [0.0, 0.0, 1.5, 0.0, 0.0, 0.0])
}

fn invert4(a: [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    // Gauss-Jordan on a 4 x 4.
    let mut m = [[0.0; 8]; 4];
    for i in 0..4 {
        m[i][..4].copy_from_slice(&a[i]);
        m[i][4 + i] = 1.0;
    }
    for col in 0..4 {
        let p = (col..4).max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs())).unwrap();
        m.swap(col, p);
        let d = m[col][col];
        m[col].iter_mut().for_each(|v| *v /= d);
        for r in 0..4 {
            if r != col {
                let f = m[r][col];
                let row = m[col];
                m[r].iter_mut().zip(row).for_each(|(v, c)| *v -= f * c);
            }
        }
    }
    std::array::from_fn(|i| std::array::from_fn(|j| m[i][4 + j]))
}

#[test]
fn quad_loss_gradient_matches_finite_differences() {
    let ts = times(6, 2.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for kind in [LossKind::Mse, LossKind::Mae, LossKind::Ise] {
        let loss = quad_loss(&ts, kind);
        let n = ts.len();
        let mut q: Vec<f64> = (0..10 * 3 * n).map(|_| rng.random_range(-0.3..0.3)).collect();
        for j in 0..n {
            q[at(10, n, 0, j, 6)] = 11.772 * rng.random_range(0.5..1.5); // thrust around m g
            q[at(10, n, 0, j, 7)] = rng.random_range(-0.05..0.05);
        }
        q[at(10, n, 0, 2, 6)] = 60.0; // one point beyond the rotor limits
        let eval = |q: &[f64], dq: &mut [f64]| loss.evaluate(&Streams { q, channels: 10, n }, dq).total;
        let mut dq = vec![0.0; q.len()];
        eval(&q, &mut dq);
        let mut scratch = vec![0.0; q.len()];
        for i in 0..q.len() {
            let h = 1e-6 * (1.0 + q[i].abs());
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += h;
            qm[i] -= h;
            let fd = (eval(&qp, &mut scratch) - eval(&qm, &mut scratch)) / (2.0 * h);
            assert!((fd - dq[i]).abs() < 1e-5 * (1.0 + fd.abs()), "{kind:?} q[{i}]: fd {fd} vs {}", dq[i]);
        }
    }
}

#[test]
fn rotor_penalty_is_zero_at_hover_and_active_beyond_the_limits() {
    let ts = times(3, 1.0);
    let loss = quad_loss(&ts, LossKind::Mse);
    let n = 3;
    let mut q = vec![0.0; 10 * 3 * n];
    for j in 0..n {
        q[at(10, n, 0, j, 6)] = 1.2 * 9.81;
    }
    let mut dq = vec![0.0; q.len()];
    let t = loss.evaluate(&Streams { q: &q, channels: 10, n }, &mut dq);
    assert_eq!(t.values[4], 0.0, "hover is within the limits");
    q[at(10, n, 0, 1, 6)] = 4.0 * 1.076e-5 * 1000.0f64.powi(2); // every rotor at 1000 rad/s > 925
    let t = loss.evaluate(&Streams { q: &q, channels: 10, n }, &mut dq);
    assert!(t.values[4] > 0.0);
}

#[test]
fn full_gradient_through_head_and_hard_initial_conditions() {
    let ts = times(5, 2.0);
    let mlp = Mlp::new(MlpConfig {
        hidden: vec![6, 6],
        outputs: 10,
        activation: Activation::Sigmoid,
        fourier: 2,
        horizon_s: 2.0,
    })
    .unwrap();
    let head = Head {
        scale: vec![2.0, 2.0, 2.0, 0.2, 0.2, 0.2, 1.1772, 0.02, 0.02, 0.02],
        offset: vec![0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 11.772, 0.0, 0.0, 0.0],
        hard_ic: Some((1.0, vec![0.0, 0.0, 1.5, 0.0, 0.0, 0.0])),
    };
    let mut pinn = Pinn::new(mlp.clone(), head, quad_loss(&ts, LossKind::Mse), ts.clone());
    let p: Vec<f64> = mlp.init(9);
    let mut grad = vec![0.0; p.len()];
    pinn.loss_and_grad(&p, &mut grad);
    // Hard initial conditions: q(0) = q0 and q'(0) = 0 exactly.
    let q = pinn.outputs();
    assert!((q.get(0, 0, 2) - 1.5).abs() < 1e-15 && q.get(1, 0, 0).abs() < 1e-15);
    for i in (0..p.len()).step_by(7) {
        let h = 1e-6;
        let (mut pp, mut pm) = (p.clone(), p.clone());
        pp[i] += h;
        pm[i] -= h;
        let fd = (pinn.loss(&pp).total - pinn.loss(&pm).total) / (2.0 * h);
        assert!((fd - grad[i]).abs() < 1e-6 * (1.0 + fd.abs()), "param {i}: fd {fd} vs {}", grad[i]);
    }
}

/// A 16-neuron network on a lightly damped oscillator at 32 points.
fn small_oscillator() -> (Mlp, Pinn<f64, Oscillator>) {
    let cfg =
        MlpConfig { hidden: vec![16], outputs: 1, activation: Activation::Tanh, fourier: 0, horizon_s: 3.0 };
    let mlp = Mlp::new(cfg).unwrap();
    let pinn = Pinn::new(mlp.clone(), Head::identity(1), Oscillator { zeta: 0.1, w: 3.0 }, times(32, 3.0));
    (mlp, pinn)
}

#[test]
fn divergence_is_reported_not_raised() {
    let (mlp, mut pinn) = small_oscillator();
    let sgd = Sgd::new(SgdConfig { lr: 10.0, momentum: 0.99, ..SgdConfig::default() }).unwrap();
    let out = train(
        &mut pinn,
        &sgd,
        mlp.init::<f64>(2),
        &TrainConfig { epochs: 500, ..TrainConfig::default() },
        |_, _, _| {},
    );
    match &out.stop {
        TrainStop::Diverged { epoch, reason, last_finite } => {
            assert!(*epoch < 500 && last_finite.is_finite(), "{}", out.stop);
            assert!(
                reason.contains("initial") || reason.contains("non-finite") || reason.contains("time"),
                "{reason}"
            );
        }
        s => panic!("expected divergence, got {s}"),
    }
}

#[test]
fn backing_off_turns_a_divergence_into_a_finished_run_at_a_lower_rate() {
    let (mlp, mut pinn) = small_oscillator();
    let sgd = Sgd::new(SgdConfig { lr: 10.0, momentum: 0.99, ..SgdConfig::default() }).unwrap();
    let backoff = Backoff { factor: 0.1, max: 8 };
    let cfg = TrainConfig { epochs: 500, keep_best: true, backoff: Some(backoff), ..TrainConfig::default() };
    let out = train(&mut pinn, &sgd, mlp.init::<f64>(2), &cfg, |_, _, _| {});
    // The same run stops at its first divergence without back-off (the test above).
    assert_eq!(out.stop, TrainStop::Completed, "{:?}", out.backoffs);
    assert!(!out.backoffs.is_empty() && out.backoffs.len() <= 8, "{:?}", out.backoffs);
    for (k, b) in out.backoffs.iter().enumerate() {
        assert!((b.scale - 0.1f64.powi(k as i32 + 1)).abs() < 1e-15 * b.scale, "{b:?}");
    }
    let first = out.history[0].total;
    assert!(out.best.0 < first, "best {} against the initial {first}", out.best.0);
    // The returned weights are the best ones.
    assert!((pinn.loss(&out.params).total - out.best.0).abs() <= 1e-12 * out.best.0);

    // At most `max` back-offs: with none left the divergence stops the run as before.
    let cfg = TrainConfig { backoff: Some(Backoff { factor: 0.999, max: 2 }), ..cfg };
    let out = train(&mut pinn, &sgd, mlp.init::<f64>(2), &cfg, |_, _, _| {});
    assert!(matches!(out.stop, TrainStop::Diverged { .. }), "{}", out.stop);
    assert_eq!(out.backoffs.len(), 2);
}

#[test]
fn lbfgs_after_adam_goes_far_below_more_adam_and_returns_its_best_point() {
    let (mlp, mut pinn) = small_oscillator();
    let adam = Adam::new(AdamConfig { lr: 1e-2, ..AdamConfig::default() }).unwrap();
    let warm = TrainConfig { epochs: 300, keep_best: true, ..TrainConfig::default() };
    let start = train(&mut pinn, &adam, mlp.init::<f64>(3), &warm, |_, _, _| {});
    let l0 = start.best.0;
    let mut losses = Vec::new();
    let cfg = LbfgsConfig { iterations: 200, ..LbfgsConfig::default() };
    let out = refine(&mut pinn, start.params.clone(), &cfg, |_, l, _| losses.push(l)).unwrap();
    let iterations = out.iterations;
    assert!(iterations <= 200 && out.evaluations > iterations, "{out:?}");
    // The returned point is the lowest-loss one evaluated, and its loss is what it says.
    assert_eq!(losses[out.best_evaluation], out.loss);
    assert!(losses.iter().all(|&l| l >= out.loss));
    assert!((pinn.loss(&out.params).total - out.loss).abs() <= 1e-12 * out.loss.max(1e-300));
    // As many more Adam epochs as L-BFGS evaluated losses.
    let more = TrainConfig { epochs: out.evaluations, keep_best: true, ..TrainConfig::default() };
    let adam_more = train(&mut pinn, &adam, start.params, &more, |_, _, _| {});
    assert!(
        out.loss < 0.1 * adam_more.best.0,
        "L-BFGS {} against Adam {} (from {l0})",
        out.loss,
        adam_more.best.0
    );
    // A start with a non-finite loss is refused with the reason.
    let mut bad = vec![f64::NAN; mlp.n_params()];
    bad[0] = 0.0;
    let e = refine(&mut pinn, bad, &cfg, |_, _, _| {}).unwrap_err();
    assert!(e.to_string().contains("initial loss"), "{e}");
}

#[test]
fn blocks_change_nothing_but_rounding_and_threads_change_nothing_at_all() {
    let ts = times(40, 2.0);
    let mlp = Mlp::new(MlpConfig {
        hidden: vec![12, 12],
        outputs: 10,
        activation: Activation::Tanh,
        fourier: 1,
        horizon_s: 2.0,
    })
    .unwrap();
    let p: Vec<f64> = mlp.init(4);
    let grad_with = |blocks: usize| {
        let mut pinn = Pinn::with_blocks(
            mlp.clone(),
            Head::identity(10),
            quad_loss(&ts, LossKind::Mse),
            ts.clone(),
            blocks,
        );
        let mut g = vec![0.0; p.len()];
        let t = pinn.loss_and_grad(&p, &mut g);
        (t.total, g)
    };
    let (l1, g1) = grad_with(1);
    let (l3, g3) = grad_with(3);
    assert_eq!(l1, l3, "the loss is computed over all points at once");
    let scale = g1.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(g1.iter().zip(&g3).all(|(a, b)| (a - b).abs() <= 1e-12 * scale));

    // The same blocks on one thread and on two: the same bits after training.
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut pinn = Pinn::with_blocks(
                mlp.clone(),
                Head::identity(10),
                quad_loss(&ts, LossKind::Mse),
                ts.clone(),
                2,
            );
            let adam = Adam::new(AdamConfig::default()).unwrap();
            train(
                &mut pinn,
                &adam,
                p.clone(),
                &TrainConfig { epochs: 30, ..TrainConfig::default() },
                |_, _, _| {},
            )
            .params
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn stability_sweep_finds_the_edge() {
    use pinn_core::{log_grid, stability_sweep};
    let (mlp, mut pinn) = small_oscillator();
    let init: Vec<f64> = mlp.init(2);
    let lrs = log_grid(1e-5, 10.0, 2);
    assert_eq!(lrs.len(), 13);
    let sweep = stability_sweep(
        &mut pinn,
        |lr| Sgd::new(SgdConfig { lr, momentum: 0.99, ..SgdConfig::default() }).unwrap(),
        &init,
        &lrs,
        100,
    );
    let edge = sweep.largest_stable.expect("small rates are stable");
    assert!(edge < 10.0, "the largest rate diverges");
    assert!(
        sweep.points.iter().any(|p| p.lr > edge && matches!(p.stop, TrainStop::Diverged { .. })),
        "{:?}",
        sweep.points
    );
    assert!(sweep.points.iter().filter(|p| p.lr <= 1e-4).all(|p| p.stable()), "{:?}", sweep.points);
}
