//! Plant speed: one RK4 step of the quadcopter, and a whole 25.2 s flight at 200 Hz with 1 ms
//! substeps (5,040 ticks, 25,200 RK4 steps, 100,800 vector-field evaluations).
//!
//! Run: `cargo bench --bench plant` (criterion prints steps/s as "elem/s").

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use quad_dynamics::{Integrator, IntegratorMemory, Quadcopter, Rk4, SimOptions, Vehicle, Wind, simulate};
use std::hint::black_box;

fn plant(c: &mut Criterion) {
    let plant = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.5));
    let w = plant.vehicle().hover_speed();
    let cmd = [w + 8.0, w - 4.0, w + 2.0, w + 6.0];

    let mut g = c.benchmark_group("plant");
    g.throughput(Throughput::Elements(1));
    g.bench_function("rk4_step", |b| {
        let mut m = IntegratorMemory::default();
        b.iter(|| {
            Rk4.advance(&plant, 0.0, black_box(&x0), 1e-3, black_box(&cmd), &Wind::None, &mut m).unwrap()
        })
    });

    let opts = SimOptions::default();
    g.throughput(Throughput::Elements((opts.duration_s / opts.substep_s).round() as u64));
    g.bench_function("flight_25s_200hz_1ms_rk4", |b| {
        b.iter(|| {
            let traj =
                simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |t, _| if t < 2.0 { [w; 4] } else { cmd })
                    .unwrap();
            black_box(traj.samples.len())
        })
    });
    g.finish();
}

criterion_group!(benches, plant);
criterion_main!(benches);
