//! What the protocol's and the learned models' tests share: a known model and a flight flown by it.

// Each test binary uses its own part.
#![allow(dead_code)]

use nalgebra::{UnitQuaternion, Vector3};
use sysid::models::{AccelModel, RotationalCoefficients, ThrustMap, filtered_thrusts};
use sysid::{Identified, OutputError, Signals};

/// An identified model with every term non-zero.
pub fn model() -> Identified {
    Identified {
        mass_kg: 0.027,
        thrust: ThrustMap::Quadratic { k_t: 0.0075 },
        drag_h_kg_s: 0.011,
        drag_z_kg_s: 0.004,
        motor_tau_s: 0.03,
        motor_order: 1,
        arm_length_m: 0.046,
        rotational: RotationalCoefficients {
            gain: Vector3::new(900.0, 850.0, 300.0),
            gyro: Vector3::new(0.1, -0.1, 0.0),
            bias_rad_s2: Vector3::new(0.2, -0.1, 0.05),
        },
        pwm_full: 65535.0,
    }
}

/// A flight flown by the output-error model `truth` (its delay read from the thrust history).
pub fn flown_by_output_error(truth: &OutputError, n: usize) -> Signals {
    flown_by(truth, n, 1.0, 0.0)
}

/// A flight of `n` rows flown by `truth` through [`AccelModel::accel_at`] (so with its delays),
/// the differential commands `scale` times those of [`flown_by_output_error`], their phases
/// shifted by `phase`.
pub fn flown_by(truth: &dyn AccelModel, n: usize, scale: f64, phase: f64) -> Signals {
    let hover = (0.027 * 9.80665 / 4.0 / 0.0075_f64).sqrt() / 3.9 * 65535.0;
    let pwm = (0..n)
        .map(|k| {
            let s = k as f64;
            // Differential commands rich enough to tell the delays apart.
            std::array::from_fn(|i| {
                hover
                    * (1.0
                        + scale * 0.01 * (0.05 * s + 1.7 * i as f64 + phase).sin()
                        + scale * 0.004 * (0.31 * s * (1.0 + i as f64) + phase).sin())
            })
        })
        .collect();
    fly(truth, pwm)
}

/// The flight `truth` flies with the rotor commands `pwm` (one row per 10 ms, 3.9 V), from a
/// level hover at 1 m with a small body rate, by the protocol's own step.
pub fn fly(truth: &dyn AccelModel, pwm: Vec<[f64; 4]>) -> Signals {
    let n = pwm.len();
    let mut sig = Signals::synthetic_empty("flown-by-output-error", 0.01, n);
    sig.pwm = pwm;
    sig.vbat_v = vec![3.9; n];
    let thrusts = filtered_thrusts(truth, &sig.pwm, &sig.vbat_v, sig.dt_s);
    let mut st = sysid::State {
        position_m: Vector3::new(0.0, 0.0, 1.0),
        velocity_m_s: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rate_rad_s: Vector3::new(0.3, -0.2, 0.1),
    };
    for k in 0..n {
        sig.position_m[k] = st.position_m;
        sig.velocity_m_s[k] = st.velocity_m_s;
        sig.attitude[k] = st.attitude;
        sig.body_rate_rad_s[k] = st.body_rate_rad_s;
        let a = truth.accel_at(&st, &thrusts, k);
        st.body_rate_rad_s += sig.dt_s * a.angular_body_rad_s2;
        st.attitude *= UnitQuaternion::from_scaled_axis(st.body_rate_rad_s * sig.dt_s);
        st.velocity_m_s += sig.dt_s * a.linear_world_m_s2;
        st.position_m += sig.dt_s * st.velocity_m_s;
    }
    sig
}
