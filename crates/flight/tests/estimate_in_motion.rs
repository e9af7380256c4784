//! The estimator's own error in motion (#25): with near-noiseless sensors the EKF in the loop is
//! at the noise level on a moving trajectory at every controller rate, not off by an amount that
//! grows with the tick period. The case of the issue: se3-tuned on a 1 m circle at 1 m/s, the IMU
//! at the controller rate (noise densities 1e-6 and 1e-7, no biases or walks), motion capture at
//! 100 Hz with 1e-5 m and 1e-5 rad, the filter matched to them. Before the IMU gave integrated
//! deltas, the attitude error was 1.6e-3 rad at 100 Hz and 1.7e-4 at 1000 Hz.

mod common;

use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind};
use flight::trajectory::{Path, TrajectoryConfig};
use flight::{EstimationErrors, fly_in};
use quad_dynamics::Vehicle;
use quad_dynamics::sensors::{ImuConfig, MocapConfig, SensorsConfig};

/// The near-noiseless sensors of the issue, motion capture at `mocap_hz`.
fn sensors(mocap_hz: f64) -> SensorsConfig {
    SensorsConfig {
        imu: ImuConfig {
            accel_noise_density_m_s2_per_sqrt_hz: 1e-6,
            gyro_noise_density_rad_s_per_sqrt_hz: 1e-7,
            accel_bias_sigma_m_s2: 0.0,
            gyro_bias_sigma_rad_s: 0.0,
            accel_bias_random_walk_m_s3_per_sqrt_hz: 0.0,
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: 0.0,
            lever_arm_m: [0.0; 3],
        },
        mocap: Some(MocapConfig { rate_hz: mocap_hz, position_sigma_m: 1e-5, attitude_sigma_rad: 1e-5 }),
        ..SensorsConfig::default()
    }
}

/// The flight's estimation errors: se3-tuned along `trajectory` at `tick_hz` with the EKF on
/// `sensors` (matched to them).
fn estimate_errors(trajectory: &TrajectoryConfig, tick_hz: f64, sensors: SensorsConfig) -> EstimationErrors {
    let vehicle = Vehicle::paper();
    let path = Path::new(trajectory).unwrap();
    let opts = common::sim(tick_hz);
    let cfg = ConditionsConfig {
        estimator: EstimatorKind::Ekf,
        sensor_models: Some(sensors),
        ..Default::default()
    };
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let se3 = common::bundled("se3-tuned", &vehicle, tick_hz);
    let flight = fly_in(&se3, &vehicle, &path, &opts, &conditions, 7).unwrap();
    assert!(flight.crash.is_none(), "{:?}", flight.crash);
    flight.estimation.expect("an EKF flight")
}

#[test]
fn the_estimate_is_at_the_noise_level_on_a_circle_at_every_tick_rate() {
    for tick_hz in [100.0, 200.0, 400.0, 1000.0] {
        let e = estimate_errors(&common::circle(), tick_hz, sensors(100.0));
        assert!(
            e.position_rms_m < 5e-5 && e.attitude_rms_rad < 5e-5,
            "{tick_hz} Hz: position RMS {:.2e} m, attitude RMS {:.2e} rad",
            e.position_rms_m,
            e.attitude_rms_rad
        );
    }
    // A fix at every tick changes nothing of the prediction: still at the noise level.
    let e = estimate_errors(&common::circle(), 200.0, sensors(200.0));
    assert!(e.position_rms_m < 5e-5 && e.attitude_rms_rad < 5e-5, "{e:?}");
}

#[test]
fn hover_is_at_the_noise_level_too() {
    let hover = TrajectoryConfig::Hover { position_m: [0.0, 0.0, 1.0], duration_s: 10.0 };
    let e = estimate_errors(&hover, 200.0, sensors(100.0));
    assert!(e.position_rms_m < 1e-5 && e.attitude_rms_rad < 1e-5, "{e:?}");
}
