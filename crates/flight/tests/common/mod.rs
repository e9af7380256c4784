//! What the flight tests share: the 1 m circle, the simulation options and a bundled controller.

use control_pid::AnyController;
use flight::controllers::bundled_controller;
use flight::trajectory::TrajectoryConfig;
use quad_dynamics::{SimOptions, Vehicle};

/// 1 m radius at 1 m/s: a lap in 2 pi s, entered and left by 1 s ramps.
pub fn circle() -> TrajectoryConfig {
    TrajectoryConfig::Circle {
        radius_m: 1.0,
        altitude_m: 1.0,
        period_s: std::f64::consts::TAU,
        laps: 1.0,
        ramp_s: 1.0,
    }
}

/// The controller at `tick_hz` with 1 ms substeps.
pub fn sim(tick_hz: f64) -> SimOptions {
    SimOptions { tick_hz, substep_s: 1e-3, ..SimOptions::default() }
}

/// The bundled controller file `name` (configs/controllers/) for `vehicle` at `tick_hz`.
pub fn bundled(name: &str, vehicle: &Vehicle, tick_hz: f64) -> AnyController {
    AnyController::from_toml(bundled_controller(name).unwrap(), vehicle, 1.0 / tick_hz).unwrap()
}
