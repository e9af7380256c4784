//! Indoor flights (IMU + motion capture at 100 Hz, the sensor models' defaults): convergence from
//! a wrong initial state, bias estimation, and attitude through a roll past 180 degrees.

mod common;

use common::{Attitude, G, IMU_HZ, Motion, fly, truth_without_biases};
use estimator::ekf::attitude_error;
use estimator::{Ekf, EkfConfig, Estimator, InitialBelief};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::{Sensors, SensorsConfig};

fn indoor() -> (SensorsConfig, Sensors) {
    let cfg = SensorsConfig::indoor();
    let sensors = Sensors::new(&cfg, IMU_HZ).unwrap();
    (cfg, sensors)
}

/// Errors of position (m), velocity (m/s), attitude (rad) between `from` and the end of a flight.
#[derive(Debug, Default)]
struct MaxErr {
    pos: f64,
    vel: f64,
    att: f64,
}

#[test]
fn converges_from_a_wrong_initial_state() {
    let (scfg, sensors) = indoor();
    // The prior covers the errors: 0.5 m, 0.5 m/s, 0.3 rad, and the biases' turn-on spread.
    let cfg = EkfConfig {
        init_position_sigma_m: 0.5,
        init_velocity_sigma_m_s: 0.5,
        init_attitude_sigma_rad: 0.3,
        ..EkfConfig::matched(&scfg, G)
    };
    let ekf = Ekf::new(cfg).unwrap();
    let (pos_tol, vel_tol, att_tol) = (0.01, 0.05, 0.005);
    for seed in [1, 2, 3] {
        let mut late = MaxErr::default();
        let mut settled_after = 0.0;
        fly(
            &ekf,
            &sensors,
            &Motion::brisk(),
            seed,
            5.0,
            |t| InitialBelief {
                t: 0.0,
                position: t.position + Vector3::new(0.5, 0.0, 0.0),
                velocity: t.velocity + Vector3::new(0.0, 0.3, -0.3),
                attitude: t.attitude * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
                // wrong biases: the true ones are drawn per flight, these are fixed guesses
                accel_bias: Vector3::new(0.2, -0.2, 0.2),
                gyro_bias: Vector3::new(0.01, -0.01, 0.01),
            },
            |s| {
                let e = s.truth.boxminus(s.state.nominal());
                let (pos, vel, att) =
                    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm(), e.fixed_rows::<3>(6).norm());
                if pos >= pos_tol || vel >= vel_tol || att >= att_tol {
                    settled_after = s.t;
                }
                if s.t >= 3.0 {
                    late.pos = late.pos.max(pos);
                    late.vel = late.vel.max(vel);
                    late.att = late.att.max(att);
                }
            },
        );
        println!(
            "seed {seed}: inside (1 cm, 5 cm/s, 5 mrad) for good from {settled_after:.3} s; \
             max over [3, 5] s: {:.2} mm, {:.2} mm/s, {:.2} mrad",
            late.pos * 1e3,
            late.vel * 1e3,
            late.att * 1e3,
        );
        assert!(settled_after < 2.0, "seed {seed}: settled after {settled_after} s");
        assert!(late.pos < 0.006 && late.vel < 0.03 && late.att < 0.003, "seed {seed}: {late:?}");
    }
}

#[test]
fn estimates_the_turn_on_biases() {
    let (scfg, sensors) = indoor();
    let ekf = Ekf::new(EkfConfig::matched(&scfg, G)).unwrap();
    for seed in [11, 12, 13] {
        let mut ss_bias = (Vector3::zeros(), Vector3::zeros());
        let mut sigma = (0.0, 0.0);
        let end = fly(&ekf, &sensors, &Motion::brisk(), seed, 20.0, truth_without_biases, |s| {
            ss_bias = (s.truth.accel_bias, s.truth.gyro_bias);
            let p = s.state.covariance();
            sigma = (
                (p[(9, 9)] + p[(10, 10)] + p[(11, 11)]).sqrt(),
                (p[(12, 12)] + p[(13, 13)] + p[(14, 14)]).sqrt(),
            );
        });
        let est = ekf.estimate(&end);
        let (ea, eg) = ((est.accel_bias - ss_bias.0).norm(), (est.gyro_bias - ss_bias.1).norm());
        println!(
            "seed {seed}: true b_a {:.4?} (|b_a| {:.4}), error {ea:.2e} m/s^2 (filter sigma {:.2e}); \
             true b_g {:.5?} (|b_g| {:.5}), error {eg:.2e} rad/s (filter sigma {:.2e})",
            ss_bias.0.as_slice(),
            ss_bias.0.norm(),
            sigma.0,
            ss_bias.1.as_slice(),
            ss_bias.1.norm(),
            sigma.1
        );
        // From zero, the estimates close in on the truth: to a tenth of the turn-on spread
        // (0.196 m/s^2 and 8.7e-3 rad/s per axis) and within four of the filter's own sigmas.
        assert!(ea < 0.02 && ea < 4.0 * sigma.0, "seed {seed}: accel bias error {ea}");
        assert!(eg < 8.7e-4 && eg < 4.0 * sigma.1, "seed {seed}: gyro bias error {eg}");
    }
}

#[test]
fn attitude_stays_valid_through_a_roll_past_180_degrees() {
    let (scfg, sensors) = indoor();
    let ekf = Ekf::new(EkfConfig::matched(&scfg, G)).unwrap();
    let mut max_att: f64 = 0.0;
    let mut max_pos: f64 = 0.0;
    let mut max_roll: f64 = 0.0;
    let mut max_norm_err: f64 = 0.0;
    let mut max_euler_err: f64 = 0.0;
    let end = fly(&ekf, &sensors, &Motion::barrel_roll(), 21, 7.0, truth_without_biases, |s| {
        let n = s.state.nominal();
        max_att = max_att.max(attitude_error(&n.attitude, &s.truth.attitude).norm());
        max_pos = max_pos.max((n.position - s.truth.position).norm());
        max_norm_err = max_norm_err.max((n.attitude.quaternion().norm() - 1.0).abs());
        if let Attitude::Euler(w) = Motion::barrel_roll().attitude {
            max_roll = max_roll.max(w[0].eval(s.t).0);
        }
        // Euler angles of the estimate rebuild its attitude, even upside down.
        let e = ekf.estimate(s.state).euler;
        let back = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
        max_euler_err = max_euler_err.max(back.angle_to(&n.attitude));
    });
    println!(
        "max |roll| {:.1} deg; max attitude error {:.3} mrad, position error {:.3} mm; |1 - |q|| {:.1e}; \
         Euler round trip {:.1e} rad",
        max_roll.to_degrees(),
        max_att * 1e3,
        max_pos * 1e3,
        max_norm_err,
        max_euler_err
    );
    assert!(max_roll.to_degrees() > 170.0);
    assert!(max_att < 0.01 && max_pos < 0.01, "{max_att} {max_pos}");
    assert!(max_norm_err < 1e-12 && max_euler_err < 1e-9);
    assert!(ekf.estimate(&end).covariance.iter().all(|c| c.is_finite()));
}
