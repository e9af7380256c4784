//! Outdoor flights (IMU + GNSS at 10 Hz + barometer at 50 Hz, the sensor models' defaults):
//! bounded position error, better than the raw fixes, and consistent with the filter's sigmas.

mod common;

use common::{G, IMU_HZ, Motion, fly, truth_without_biases};
use estimator::{Correction, Ekf, EkfConfig, InitialBelief};
use nalgebra::UnitQuaternion;
use quad_dynamics::sensors::{Sensors, SensorsConfig};

#[test]
fn position_error_stays_bounded() {
    let scfg = SensorsConfig::outdoor();
    let sensors = Sensors::new(&scfg, IMU_HZ).unwrap();
    let ekf = Ekf::new(EkfConfig::matched(&scfg, G)).unwrap();
    for seed in [31, 32, 33] {
        let (mut sq_h, mut sq_z, mut n) = (0.0, 0.0, 0usize);
        let (mut max_h, mut max_z, mut max_ratio): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let (mut accepted, mut total) = (0usize, 0usize);
        fly(
            &ekf,
            &sensors,
            &Motion::brisk(),
            seed,
            30.0,
            |t| InitialBelief {
                attitude: t.attitude * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
                ..truth_without_biases(t)
            },
            |s| {
                total += s.corrections.len();
                accepted += s.corrections.iter().filter(|c| matches!(c, Correction::Accepted { .. })).count();
                if s.t < 5.0 {
                    return;
                }
                let e = s.state.nominal().position - s.truth.position;
                let h = e.xy().norm();
                sq_h += h * h;
                sq_z += e.z * e.z;
                n += 1;
                max_h = max_h.max(h);
                max_z = max_z.max(e.z.abs());
                let p = s.state.covariance();
                for i in 0..3 {
                    max_ratio = max_ratio.max(e[i].abs() / p[(i, i)].sqrt());
                }
            },
        );
        let (rms_h, rms_z) = ((sq_h / n as f64).sqrt(), (sq_z / n as f64).sqrt());
        println!(
            "seed {seed}: over [5, 30] s horizontal RMS {rms_h:.3} m (max {max_h:.3}), vertical RMS {rms_z:.3} m \
             (max {max_z:.3}); max |error| / sigma per axis {max_ratio:.2}; {accepted}/{total} fixes applied"
        );
        assert_eq!(accepted, total);
        // Raw GNSS: 0.5 m per axis (0.71 m horizontal RMS); barometer 0.1 m.
        assert!(rms_h < 0.25 && max_h < 0.5, "seed {seed}: horizontal {rms_h} {max_h}");
        assert!(rms_z < 0.04 && max_z < 0.1, "seed {seed}: vertical {rms_z} {max_z}");
        assert!(max_ratio < 4.5, "seed {seed}: error {max_ratio} sigmas");
    }
}

/// The heading error over [10, 30] s of a hover-like motion started 0.1 rad off in yaw: without a
/// magnetometer nothing outdoors sees the yaw (GNSS and the barometer do not), so the error stays
/// where it started plus the gyro bias drift; with one it converges to the compass's accuracy.
fn heading_rms(with_mag: bool, seed: u64) -> f64 {
    let scfg = SensorsConfig {
        mag: if with_mag { SensorsConfig::outdoor().mag } else { None },
        ..SensorsConfig::outdoor()
    };
    let sensors = Sensors::new(&scfg, IMU_HZ).unwrap();
    let ekf = Ekf::new(EkfConfig::matched(&scfg, G)).unwrap();
    let (mut sq, mut n) = (0.0, 0usize);
    fly(
        &ekf,
        &sensors,
        &Motion::smooth(),
        seed,
        30.0,
        |t| InitialBelief {
            attitude: t.attitude * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
            ..truth_without_biases(t)
        },
        |s| {
            if s.t >= 10.0 {
                let e = estimator::ekf::attitude_error(&s.state.nominal().attitude, &s.truth.attitude).norm();
                sq += e * e;
                n += 1;
            }
        },
    );
    (sq / n as f64).sqrt()
}

#[test]
fn the_magnetometer_makes_the_heading_observable() {
    for seed in [41, 42] {
        let (with, without) = (heading_rms(true, seed), heading_rms(false, seed));
        println!(
            "seed {seed}: attitude error RMS over [10, 30] s: {with:.4} rad with, {without:.4} without a magnetometer"
        );
        // The compass's 0.01 noise on a 0.5 horizontal field is ~0.02 rad per fix, averaged over
        // 50 fixes a second by the filter.
        assert!(with < 0.01, "seed {seed}: with a magnetometer {with}");
        assert!(without > 3.0 * with, "seed {seed}: {without} vs {with}");
    }
}
