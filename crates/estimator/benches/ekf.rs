//! EKF speed: one predict (IMU mechanisation and covariance propagation) with the IMU's deltas
//! and one with a held sample (`predict_held`, a sample without deltas), one motion-capture
//! update (6-dimensional) and one GNSS update (6-dimensional), each from a settled filter (a
//! fresh clone per call), and `tick_pair`: two 200 Hz ticks of the indoor loop on a running
//! filter (two predicts, one motion-capture update, `state_vector` after each), without clones.
//!
//! Run: `cargo bench -p estimator --bench ekf` (criterion prints the time per call).

use criterion::{Criterion, criterion_group, criterion_main};
use estimator::{Ekf, EkfConfig, Estimator, InitialBelief};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::{GnssFix, ImuDelta, ImuSample, Measurement, PoseFix};
use std::hint::black_box;

/// A 200 Hz sample with the deltas of a constant body rate and specific force over its interval
/// (to first order: what the filter integrates is the same work whatever the numbers).
fn imu(t: f64) -> ImuSample {
    let (specific_force, angular_rate, dt) =
        (Vector3::new(0.3, -0.2, 9.9), Vector3::new(0.1, -0.05, 0.3), 0.005);
    let delta = Some(ImuDelta { dt, angle: angular_rate * dt, velocity: specific_force * dt });
    ImuSample { t, specific_force, angular_rate, delta }
}

/// The same sample without deltas: the filter holds it over the next interval.
fn imu_held(t: f64) -> ImuSample {
    ImuSample { delta: None, ..imu(t) }
}

fn ekf(c: &mut Criterion) {
    let ekf = Ekf::new(EkfConfig::default()).expect("default config is valid");
    let mut st = ekf.init(&InitialBelief::at_rest(0.0, Vector3::new(0.0, 0.0, 1.0), 0.2));
    // Settle: two seconds of IMU at 200 Hz with mocap at 100 Hz.
    for k in 0..400 {
        let t = k as f64 * 0.005;
        ekf.predict(&mut st, &imu(t));
        if k % 2 == 0 {
            let fix = PoseFix { t, position: st.nominal().position, attitude: st.nominal().attitude };
            ekf.correct(&mut st, &Measurement::Pose(fix));
        }
    }
    let t0 = st.t();
    let pose = Measurement::Pose(PoseFix {
        t: t0,
        position: st.nominal().position + Vector3::new(1e-3, -2e-3, 1e-3),
        attitude: st.nominal().attitude * UnitQuaternion::from_scaled_axis(Vector3::new(1e-3, 0.0, -1e-3)),
    });
    let gnss = Measurement::Gnss(GnssFix {
        t: t0,
        position: st.nominal().position + Vector3::new(0.2, -0.1, 0.3),
        velocity: st.nominal().velocity + Vector3::new(0.05, 0.0, -0.05),
    });

    let mut g = c.benchmark_group("ekf");
    g.bench_function("predict", |b| {
        b.iter_batched_ref(
            || st.clone(),
            |s| ekf.predict(s, black_box(&imu(t0 + 0.005))),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("predict_held", |b| {
        b.iter_batched_ref(
            || st.clone(),
            |s| ekf.predict(s, black_box(&imu_held(t0 + 0.005))),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("mocap_update", |b| {
        b.iter_batched_ref(
            || st.clone(),
            |s| ekf.correct(s, black_box(&pose)),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("gnss_update", |b| {
        b.iter_batched_ref(
            || st.clone(),
            |s| ekf.correct(s, black_box(&gnss)),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("tick_pair", |b| {
        let mut s = st.clone();
        let mut t = t0;
        b.iter(|| {
            t += 0.005;
            ekf.predict(&mut s, black_box(&imu(t)));
            black_box(s.state_vector());
            t += 0.005;
            ekf.predict(&mut s, black_box(&imu(t)));
            let n = s.nominal();
            let fix =
                PoseFix { t, position: n.position + Vector3::new(1e-3, -1e-3, 0.0), attitude: n.attitude };
            ekf.correct(&mut s, black_box(&Measurement::Pose(fix)));
            black_box(s.state_vector())
        })
    });
    g.finish();
}

criterion_group!(benches, ekf);
criterion_main!(benches);
