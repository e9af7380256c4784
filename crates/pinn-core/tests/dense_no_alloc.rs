//! After set-up a minibatch step of the regression network (forward, backward, optimizer step)
//! allocates nothing: a counting global allocator around a few steps. A file of its own, so that
//! no other test of the same binary allocates while the counter is read.
#![allow(unsafe_code)] // a global allocator is an unsafe trait; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use fracgrad::{Adam, AdamConfig, Optimizer};
use pinn_core::{Activation, Dense, DenseConfig};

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

#[test]
fn a_minibatch_step_allocates_nothing() {
    let net = Dense::new(DenseConfig {
        inputs: 13,
        hidden: vec![32, 32],
        outputs: 6,
        activation: Activation::Tanh,
    })
    .unwrap();
    let adam = Adam::new(AdamConfig::default()).unwrap();
    let mut params: Vec<f64> = net.init(0);
    let mut grad = vec![0.0; params.len()];
    let mut state = <Adam as Optimizer<f64>>::init(&adam, params.len());
    let mut ws = net.workspace::<f64>(256);
    let mut dy = vec![0.0; 6 * 256];
    let mut scratch = vec![0.0; 2 * net.max_width()];
    let mut one = [0.0; 6];
    let mut step = |rows: usize, ws: &mut pinn_core::DenseWorkspace<f64>| {
        ws.set_rows(rows);
        for (k, x) in ws.inputs_mut().iter_mut().enumerate() {
            *x = (k as f64 * 0.1).sin();
        }
        net.forward(&params, ws);
        for (d, y) in dy[..6 * rows].iter_mut().zip(ws.outputs()) {
            *d = 2.0 * y / (6 * rows) as f64;
        }
        net.backward(&params, ws, &dy[..6 * rows], &mut grad);
        adam.step(1e-3, &mut params, &grad, &mut state).unwrap();
        net.forward_one(&params, &[0.5; 13], &mut one, &mut scratch);
    };
    for rows in [256, 17, 1] {
        step(rows, &mut ws); // warm-up: one pass per batch size
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    assert!(before > 0, "the counter sees the set-up's allocations");
    for rows in [256, 17, 256, 1] {
        step(rows, &mut ws);
    }
    let n = ALLOCS.load(Ordering::Relaxed) - before;
    assert_eq!(n, 0, "{n} allocations in 4 minibatch steps");
}
