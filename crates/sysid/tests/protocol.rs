//! The identification benchmark's protocol (`sysid::protocol`): a model that is the truth scores
//! zero, naive scores what a closed form gives, and the start points are the windows the protocol
//! allows.

// The synthetic flights are parallel per-row vectors indexed together.
#![allow(clippy::needless_range_loop)]

use nalgebra::{UnitQuaternion, Vector3};
use sysid::models::{AccelModel, filtered_thrusts};
use sysid::protocol::{HORIZONS, STEPS, start_points, table};
use sysid::{
    AxisModel, Identified, OutputError, OutputErrorOptions, Predictor, Signals, evaluate_protocol,
    fit_output_error,
};

mod common;
use common::{flown_by_output_error, model};

/// A flight of `n` rows flown by `model` itself from hover, the commands wobbling around hover, by
/// the protocol's own step.
fn flown_by(model: &Identified, n: usize) -> Signals {
    let mut sig = Signals::synthetic_empty("flown-by-the-model", 0.01, n);
    let hover = (model.mass_kg * 9.80665 / 4.0 / 0.0075_f64).sqrt() / 3.9 * 65535.0;
    for k in 0..n {
        let s = k as f64;
        sig.pwm[k] = std::array::from_fn(|i| hover * (1.0 + 0.01 * (0.05 * s + 1.7 * i as f64).sin()));
        sig.vbat_v[k] = 3.9 - 2e-4 * s;
    }
    let thrusts = filtered_thrusts(model, &sig.pwm, &sig.vbat_v, sig.dt_s);
    let (mut p, mut v, mut q, mut w) = (
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.2, 0.0, 0.0),
        UnitQuaternion::identity(),
        Vector3::zeros(),
    );
    for k in 0..n {
        sig.position_m[k] = p;
        sig.velocity_m_s[k] = v;
        sig.attitude[k] = q;
        sig.body_rate_rad_s[k] = w;
        let state = sysid::State { position_m: p, velocity_m_s: v, attitude: q, body_rate_rad_s: w };
        let a = model.accel_from_thrusts(&state, &thrusts[k]);
        w += sig.dt_s * a.angular_body_rad_s2;
        q *= UnitQuaternion::from_scaled_axis(w * sig.dt_s);
        v += sig.dt_s * a.linear_world_m_s2;
        p += sig.dt_s * v;
    }
    sig
}

#[test]
fn a_model_that_is_the_truth_scores_zero() {
    let m = model();
    let sig = flown_by(&m, 300);
    let rows = evaluate_protocol(&[Predictor::Naive, Predictor::Model(&m)], std::slice::from_ref(&sig));
    assert_eq!(rows[1].name, "identified");
    assert_eq!(rows[1].pooled.starts, 300 - STEPS);
    for h in 1..=STEPS {
        // The same operations on the same numbers: exact, but for the geodesic angle of a
        // quaternion with itself, which rounds to 1e-17 rad.
        let e = rows[1].pooled.at(h);
        assert!(e[0] == 0.0 && e[1] == 0.0 && e[2] < 1e-15 && e[3] == 0.0, "h = {h}: {e:?}");
    }
    // The flight moves: naive does not score zero, so the zeros above are the model's.
    let naive = rows[0].pooled.at(50);
    assert!(naive.iter().all(|&e| e > 1e-4), "{naive:?}");
    // The table gives the ratios to naive: 0 for the truth.
    let t = table(&rows);
    assert!(t.contains("| identified | 50 | 0.0000 (0.000) |"), "{t}");
}

#[test]
fn naive_scores_what_the_closed_form_gives() {
    // Constant velocity and constant body rate, exactly: naive's position error at h is
    // |v| h dt, its rotation error |omega| h dt, its velocity and body-rate errors zero.
    let (n, dt) = (120, 0.01);
    let (v, w) = (Vector3::new(0.3, -0.4, 0.0), Vector3::new(0.2, 0.1, -0.2));
    let mut sig = Signals::synthetic_empty("constant", dt, n);
    let q0 = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.3);
    for k in 0..n {
        let t = k as f64 * dt;
        sig.position_m[k] = Vector3::new(0.0, 0.0, 1.0) + v * t;
        sig.velocity_m_s[k] = v;
        sig.attitude[k] = q0 * UnitQuaternion::from_scaled_axis(w * t);
        sig.body_rate_rad_s[k] = w;
    }
    let rows = evaluate_protocol(&[Predictor::Naive], &[sig]);
    for h in 1..=STEPS {
        let e = rows[0].pooled.at(h);
        let t = h as f64 * dt;
        assert!((e[0] - v.norm() * t).abs() < 1e-12, "h = {h}: {e:?}");
        assert!(e[1] == 0.0 && e[3] == 0.0, "h = {h}: {e:?}");
        assert!((e[2] - w.norm() * t).abs() < 1e-12, "h = {h}: {e:?}");
    }
    // The sum over the horizons: |v| dt (1 + ... + 50).
    let sum = rows[0].pooled.sum();
    assert!((sum[0] - v.norm() * dt * 1275.0).abs() < 1e-10, "{sum:?}");
}

#[test]
fn start_points_are_the_fully_usable_windows() {
    let mut sig = Signals::synthetic_empty("gaps", 0.01, 200);
    sig.usable[120] = false; // a frame drop
    let ks = start_points(&sig);
    // Windows k..=k+50 must avoid row 120: k <= 69 or k >= 121 (and k + 50 <= 199).
    let expected: Vec<usize> = (0..=69).chain(121..=149).collect();
    assert_eq!(ks, expected);
    // Physics with zero angular acceleration holds the body rate: its body-rate error equals
    // naive's at every horizon, whatever the thrust does.
    let m = model();
    let flown = flown_by(&m, 200);
    let rows = evaluate_protocol(&[Predictor::Naive, Predictor::ZeroRate(&m)], &[flown]);
    assert_eq!(rows[1].name, "physics-zero-rate");
    for &h in &HORIZONS {
        assert_eq!(rows[0].pooled.at(h)[3], rows[1].pooled.at(h)[3], "h = {h}");
    }
}

#[test]
fn the_output_error_fit_finds_the_model_that_flew() {
    let axis = |gain, damping_1_s, bias_rad_s2, delay_steps| AxisModel {
        gain,
        damping_1_s,
        bias_rad_s2,
        delay_steps,
        rms_rad_s: 0.0,
    };
    let truth = OutputError {
        base: model(),
        axes: [axis(900.0, 6.5, 0.2, 3), axis(700.0, 9.0, -0.1, 4), axis(5.0, 4.0, 0.05, 6)],
    };
    let sig = flown_by_output_error(&truth, 400);
    let fit =
        fit_output_error(&truth.base, std::slice::from_ref(&sig), &OutputErrorOptions::default()).unwrap();
    for (got, want) in fit.axes.iter().zip(&truth.axes) {
        assert_eq!((got.delay_steps, got.damping_1_s), (want.delay_steps, want.damping_1_s), "{got:?}");
        assert!((got.gain - want.gain).abs() < 1e-6 * want.gain, "{got:?}");
        assert!((got.bias_rad_s2 - want.bias_rad_s2).abs() < 1e-6, "{got:?}");
        assert!(got.rms_rad_s < 1e-6, "{got:?}");
    }
    // And the fitted model, rolled out by the protocol, predicts its own flight.
    let rows = evaluate_protocol(&[Predictor::Model(&fit)], &[sig]);
    let e = rows[0].pooled.at(STEPS);
    assert!(e.iter().all(|&x| x < 1e-8), "{e:?}");
}
