//! One training epoch of the paper-sized PINN: 6 x 128 tanh, N = 1000 collocation points, 10
//! outputs, value and two time derivatives, the quadcopter loss, backward pass and an Adam step;
//! f32 and f64, on one and two threads, with the points in 1 to 8 fixed blocks. The same network
//! and N as shared/refs/pinn_ref_jax.py.
//!
//! Run: `cargo bench -p pinn-core --bench epoch`

use criterion::{Criterion, criterion_group, criterion_main};
use fracgrad::{Adam, AdamConfig, Optimizer};
use pinn_core::{Activation, Head, LossKind, Mlp, MlpConfig, Pinn, QuadLoss, QuadModel, QuadWeights, Scalar};
use std::hint::black_box;
use std::time::Duration;

fn problem<F: Scalar>(n: usize, blocks: usize) -> (Pinn<F, QuadLoss>, Vec<F>) {
    let horizon = 25.2;
    let mlp = Mlp::new(MlpConfig {
        hidden: vec![128; 6],
        outputs: 10,
        activation: Activation::Tanh,
        fourier: 0,
        horizon_s: horizon,
    })
    .expect("valid");
    let times: Vec<f64> = (0..n).map(|j| horizon * j as f64 / (n - 1) as f64).collect();
    let (b, c, d) = (1.076e-5f64, 1.632e-7f64, 0.16f64);
    // Inverse of the X-layout allocation, written out: w^2 = T/(4b) +- tau_x/(4bd) +- tau_y/(4bd) +- tau_z/(4c).
    let s = [[1.0, 1.0, -1.0, 1.0], [1.0, -1.0, -1.0, -1.0], [1.0, -1.0, 1.0, 1.0], [1.0, 1.0, 1.0, -1.0]];
    let alloc_inv = std::array::from_fn(|i| {
        [s[i][0] / (4.0 * b), s[i][1] / (4.0 * b * d), s[i][2] / (4.0 * b * d), s[i][3] / (4.0 * c)]
    });
    let model = QuadModel {
        mass: 1.2,
        gravity: 9.81,
        inertia: [0.0123, 0.0123, 0.0224],
        rotor_inertia: 2.7e-5,
        drag: None,
        alloc_inv,
        omega_p_signs: [1.0, -1.0, 1.0, -1.0],
        speed_limits: (75.0, 925.0),
    };
    let weights = QuadWeights { physics: 1.0, tracking: 100.0, yaw: 100.0, initial: 100.0, rotor: 1.0 };
    let reference = times.iter().map(|t| [2.0 * (0.3 * t).cos(), 2.0 * (0.3 * t).sin(), 1.5, 0.0]).collect();
    let loss =
        QuadLoss::new(model, weights, LossKind::Mse, &times, reference, [2.0, 0.0, 1.5, 0.0, 0.0, 0.0]);
    let head = Head {
        scale: vec![2.0, 2.0, 2.0, 0.2, 0.2, 0.2, 1.1772, 0.02, 0.02, 0.02],
        offset: vec![0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 11.772, 0.0, 0.0, 0.0],
        hard_ic: None,
    };
    let params = mlp.init(0);
    (Pinn::with_blocks(mlp, head, loss, times, blocks), params)
}

fn bench_precision<F: Scalar>(c: &mut Criterion, label: &str, threads: usize, blocks: usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
    let (mut pinn, mut params) = problem::<F>(1000, blocks);
    let adam = Adam::new(AdamConfig::default()).expect("valid");
    let mut state = <Adam as Optimizer<F>>::init(&adam, params.len());
    let mut grad = vec![F::zero(); params.len()];
    let mut g = c.benchmark_group("epoch");
    g.measurement_time(Duration::from_secs(8)).sample_size(40);
    g.bench_function(format!("6x128_tanh_n1000_{label}_{threads}thread_{blocks}block"), |b| {
        b.iter(|| {
            let t = pool.install(|| pinn.loss_and_grad(&params, &mut grad));
            adam.step(1e-3, &mut params, &grad, &mut state).expect("finite");
            black_box(t.total)
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    // One thread: the points in 1 block (the default below 300 points) or in several blocks run
    // one after the other, so that a block's three streams stay in cache. Two threads: two
    // blocks (the default from 300 points on) or more, shared by the two.
    for (threads, blocks) in [(1, 1), (1, 4), (1, 8), (2, 2), (2, 4), (2, 8)] {
        bench_precision::<f32>(c, "f32", threads, blocks);
        bench_precision::<f64>(c, "f64", threads, blocks);
    }
}

criterion_group!(group, benches);
criterion_main!(group);
