//! After set-up an epoch allocates nothing: a counting global allocator around a few epochs.
#![allow(unsafe_code)] // a global allocator is an unsafe trait; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use fracgrad::{Adam, AdamConfig, Optimizer};
use pinn_core::loss::{LossTerms, Streams, at};
use pinn_core::{Activation, Head, Mlp, MlpConfig, Pinn, Residual};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; the counter is an atomic.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` above with layout `l`.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// x'' + x = 0 with x(0) = 1.
struct Harmonic;
impl Residual for Harmonic {
    fn channels(&self) -> usize {
        1
    }
    fn term_names(&self) -> &'static [&'static str] {
        &["physics", "initial"]
    }
    fn evaluate(&self, q: &Streams<'_>, dq: &mut [f64]) -> LossTerms {
        let n = q.n;
        let mut t = LossTerms::default();
        let mut s = 0.0;
        for j in 0..n {
            let r = q.get(2, j, 0) + q.get(0, j, 0);
            s += r * r / n as f64;
            dq[at(1, n, 2, j, 0)] += 2.0 * r / n as f64;
            dq[at(1, n, 0, j, 0)] += 2.0 * r / n as f64;
        }
        t.push(s);
        let e = q.get(0, 0, 0) - 1.0;
        dq[at(1, n, 0, 0, 0)] += 2.0 * e;
        t.push(e * e);
        t
    }
}

/// A block's worth of collocation times (the block sizes of `Pinn::with_blocks` over 400 points).
fn times_for_warm_up(blocks: usize) -> Vec<f64> {
    (0..400_usize.div_ceil(blocks)).map(|j| 3.0 * j as f64 / 399.0).collect()
}

#[test]
fn an_epoch_allocates_nothing() {
    for blocks in [1, 2] {
        let mlp = Mlp::new(MlpConfig {
            hidden: vec![32, 32],
            outputs: 1,
            activation: Activation::Tanh,
            fourier: 2,
            horizon_s: 3.0,
        })
        .unwrap();
        let times: Vec<f64> = (0..400).map(|j| 3.0 * j as f64 / 399.0).collect();
        let mut pinn = Pinn::with_blocks(mlp.clone(), Head::identity(1), Harmonic, times, blocks);
        let adam = Adam::new(AdamConfig::default()).unwrap();
        let mut params: Vec<f32> = mlp.init(0);
        let mut grad = vec![0.0f32; params.len()];
        let mut state = <Adam as Optimizer<f32>>::init(&adam, params.len());
        for _ in 0..3 {
            pinn.loss_and_grad(&params, &mut grad); // warm-up: rayon's pool starts here
            adam.step(1e-3, &mut params, &grad, &mut state).unwrap();
        }
        // Every thread of the pool runs the products once, whoever stole a block in the warm-up:
        // the matrix-product kernels keep lazily made per-thread buffers, and a thread that first
        // multiplies inside the measured epochs would count their allocation (seen once on a loaded
        // machine: 2 allocations with 2 blocks).
        rayon::broadcast(|_| {
            let mut ws = mlp.workspace::<f32>(&times_for_warm_up(blocks));
            mlp.forward(&params, &mut ws);
            let dy = vec![0.0f32; ws.outputs().len()];
            let mut g = vec![0.0f32; params.len()];
            mlp.backward(&params, &mut ws, &dy, &mut g);
        });
        let before = ALLOCS.load(Ordering::Relaxed);
        assert!(before > 0, "the counter sees the set-up's allocations");
        for _ in 0..5 {
            pinn.loss_and_grad(&params, &mut grad);
            adam.step(1e-3, &mut params, &grad, &mut state).unwrap();
        }
        let n = ALLOCS.load(Ordering::Relaxed) - before;
        assert_eq!(n, 0, "{n} allocations in 5 epochs with {blocks} block(s)");
    }
}
