//! The hot path allocates nothing: a counting global allocator around predict and the three
//! corrections.
#![allow(unsafe_code)] // a global allocator is an unsafe trait; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use estimator::{Ekf, EkfConfig, Estimator, InitialBelief};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::{BaroFix, GnssFix, ImuSample, Measurement, PoseFix};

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
fn predict_and_correct_allocate_nothing() {
    let ekf =
        Ekf::new(EkfConfig { innovation_gate_probability: Some(0.999), ..EkfConfig::default() }).unwrap();
    let mut st = ekf.init(&InitialBelief::at_rest(0.0, Vector3::new(0.0, 0.0, 1.0), 0.0));
    let fixes = [
        Measurement::Pose(PoseFix {
            t: 0.0,
            position: Vector3::new(0.0, 0.0, 1.0),
            attitude: UnitQuaternion::identity(),
        }),
        Measurement::Gnss(GnssFix {
            t: 0.0,
            position: Vector3::new(0.1, 0.0, 1.0),
            velocity: Vector3::zeros(),
        }),
        Measurement::Baro(BaroFix { t: 0.0, altitude: 1.05 }),
    ];
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut accepted = 0;
    for k in 0..1000 {
        let t = k as f64 * 0.005;
        let (specific_force, angular_rate) = (Vector3::new(0.1, -0.1, 9.81), Vector3::new(0.01, 0.02, 0.1));
        // Every other sample with the IMU's deltas (what simulated flights give), the others
        // held: both predictions.
        let delta = (k % 2 == 1).then(|| quad_dynamics::sensors::ImuDelta {
            dt: 0.005,
            angle: angular_rate * 0.005,
            velocity: specific_force * 0.005,
        });
        let imu = ImuSample { t, specific_force, angular_rate, delta };
        ekf.predict(&mut st, &imu);
        let c = ekf.correct(&mut st, &fixes[k % 3]);
        accepted += usize::from(c.is_accepted());
        std::hint::black_box(ekf.estimate(&st));
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert!(accepted > 0);
    assert_eq!(after - before, 0, "{} allocations in the loop", after - before);
}
