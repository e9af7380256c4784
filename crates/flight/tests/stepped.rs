//! Flying a stepped plant (`flight::fly_stepped`): the continuous quadcopter wrapped as a stepped
//! plant flies the same bits as `fly_in`, and conditions a model cannot fly are refused by name.

mod common;

use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind};
use flight::trajectory::Path;
use flight::{fly_in, fly_stepped};
use quad_dynamics::sim::integrate_held;
use quad_dynamics::{
    DynamicsError, IntegratorMemory, PlantRun, Quadcopter, Rk4, RotorCommand, StateVector, SteppedPlant,
    Vehicle, Wind,
};

/// The continuous plant advanced one tick at a time, as `simulate` does between two ticks.
struct Stepped {
    plant: Quadcopter,
    tick_s: f64,
    substep_s: f64,
}

struct Run<'a> {
    p: &'a Stepped,
    x: StateVector,
    t: f64,
    k: usize,
    memory: IntegratorMemory,
}

impl SteppedPlant for Stepped {
    fn vehicle(&self) -> &Vehicle {
        self.plant.vehicle()
    }
    fn step_s(&self) -> f64 {
        self.tick_s
    }
    fn start(&self, x0: &StateVector) -> Result<Box<dyn PlantRun + '_>, DynamicsError> {
        Ok(Box::new(Run { p: self, x: *x0, t: 0.0, k: 0, memory: IntegratorMemory::default() }))
    }
}

impl PlantRun for Run<'_> {
    fn step(&mut self, u: &RotorCommand) -> Result<StateVector, DynamicsError> {
        // The tick times of `simulate`: k / tick_hz.
        let t1 = (self.k + 1) as f64 / (1.0 / self.p.tick_s);
        let wind = Wind::default();
        integrate_held(
            &self.p.plant,
            &Rk4,
            &wind,
            &mut self.x,
            self.t,
            t1,
            self.p.substep_s,
            u,
            &mut self.memory,
        )?;
        self.t = t1;
        self.k += 1;
        Ok(self.x)
    }
}

#[test]
fn the_quadcopter_as_a_stepped_plant_flies_the_same_bits() {
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let path = Path::new(&common::circle()).unwrap();
    let stepped = Stepped { plant: Quadcopter::new(vehicle.clone()), tick_s: 1.0 / 200.0, substep_s: 1e-3 };
    for name in ["pid-tuned", "se3-tuned", "lqr-tuned"] {
        let c = common::bundled(name, &vehicle, opts.tick_hz);
        let ideal = Conditions::default();
        let a = fly_in(&c, &vehicle, &path, &opts, &ideal, 0).unwrap();
        let b = fly_stepped(&c, &stepped, &path, &opts, &ideal).unwrap();
        assert_eq!(a.record.samples, b.record.samples, "{name}");
        assert_eq!(a.metrics, b.metrics, "{name}");
        assert!(a.metrics.axes[0].mae > 0.0);
    }
}

#[test]
fn conditions_a_model_cannot_fly_are_refused_by_name() {
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let path = Path::new(&common::circle()).unwrap();
    let stepped = Stepped { plant: Quadcopter::new(vehicle.clone()), tick_s: 1.0 / 200.0, substep_s: 1e-3 };
    let c = common::bundled("pid-tuned", &vehicle, opts.tick_hz);
    let mut cfg = ConditionsConfig { estimator: EstimatorKind::Ekf, ..Default::default() };
    cfg.mismatch.mass_factor = 1.2;
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let e = fly_stepped(&c, &stepped, &path, &opts, &conditions).unwrap_err().to_string();
    assert!(e.contains("conditions.estimator") && e.contains("conditions.mismatch"), "{e}");
    // Another tick rate than the model's step: named with the one it allows.
    let e = fly_stepped(&c, &stepped, &path, &common::sim(100.0), &Conditions::default()).unwrap_err();
    assert!(e.to_string().contains("tick_hz") && e.to_string().contains("200 Hz"), "{e}");
}
