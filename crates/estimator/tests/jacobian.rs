//! The filter's linearisation: the error-state transition `F` against central finite differences
//! of the nominal mechanisation (perturb the nominal state by a small error, propagate both,
//! compare the errors), and the process noise `Q` against the spread of the mechanisation under
//! sampled IMU white noise.

use estimator::nominal::{
    ERROR_DIM, ImuInput, Nominal, mechanise, mechanise_delta, transition, transition_delta,
};
use estimator::{Ekf, EkfConfig, ErrorMatrix, ErrorVector};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::ImuDelta;
use quad_dynamics::sensors::rng;
use rand::RngExt;
use rand_distr::StandardNormal;

const G: f64 = 9.81;

fn cases() -> Vec<(Nominal, ImuInput, f64)> {
    let x = |e: (f64, f64, f64), ba: f64, bg: f64| Nominal {
        position: Vector3::new(1.0, -2.0, 3.0),
        velocity: Vector3::new(0.5, -0.3, 0.2),
        attitude: UnitQuaternion::from_euler_angles(e.0, e.1, e.2),
        accel_bias: Vector3::new(0.1, -0.2, 0.05) * ba,
        gyro_bias: Vector3::new(0.01, 0.02, -0.03) * bg,
    };
    let u = |f: (f64, f64, f64), w: (f64, f64, f64)| ImuInput {
        specific_force: Vector3::new(f.0, f.1, f.2),
        angular_rate: Vector3::new(w.0, w.1, w.2),
    };
    vec![
        // hover-like, 200 Hz
        (x((0.0, 0.0, 0.3), 1.0, 1.0), u((0.0, 0.0, 9.81), (0.0, 0.0, 0.0)), 0.005),
        // tilted, turning, 200 Hz
        (x((0.4, -0.3, 1.2), 1.0, 1.0), u((1.5, -0.7, 10.5), (0.8, -0.5, 1.2)), 0.005),
        // upside down, fast rates, a long step (the Jacobian is exact in dt)
        (x((3.0, 0.2, -2.0), 2.0, 3.0), u((-2.0, 3.0, -8.0), (4.0, -3.0, 6.0)), 0.1),
    ]
}

/// `F e_j` by central differences: `(step(x (+) h e_j) (-) step(x) - step(x (+) -h e_j) (-) step(x)) / 2h`.
fn numeric_transition(x: &Nominal, u: &ImuInput, dt: f64) -> ErrorMatrix {
    let base = mechanise(x, u, dt, G);
    let h = 1e-6;
    let mut f = ErrorMatrix::zeros();
    for j in 0..ERROR_DIM {
        let mut d = ErrorVector::zeros();
        d[j] = h;
        let plus = mechanise(&x.boxplus(&d), u, dt, G).boxminus(&base);
        let minus = mechanise(&x.boxplus(&(-d)), u, dt, G).boxminus(&base);
        f.set_column(j, &((plus - minus) / (2.0 * h)));
    }
    f
}

#[test]
fn transition_matches_finite_differences() {
    for (i, (x, u, dt)) in cases().iter().enumerate() {
        let analytic = transition(x, u, *dt);
        let numeric = numeric_transition(x, u, *dt);
        let err = (analytic - numeric).abs().max();
        println!("case {i} (dt = {dt} s): max |F - F_fd| = {err:.2e}");
        assert!(err < 1e-8, "case {i}: max |F - F_fd| = {err:e}\nF = {analytic}\nF_fd = {numeric}");
    }
}

#[test]
fn linearisation_error_is_second_order() {
    // A finite error (cm, cm/s, mrad, bias) propagates as F dx up to a remainder that shrinks as
    // |dx|^2: a tenth of the error leaves about a hundredth of the remainder.
    for (i, (x, u, dt)) in cases().into_iter().enumerate() {
        let dx = ErrorVector::from_fn(|i, _| [1e-2, 1e-2, 1e-2, 1e-2, 1e-3][i / 3] * (1.0 + 0.3 * i as f64));
        let base = mechanise(&x, &u, dt, G);
        let f = transition(&x, &u, dt);
        let rem = |d: ErrorVector| (mechanise(&x.boxplus(&d), &u, dt, G).boxminus(&base) - f * d).norm();
        let (r1, r2) = (rem(dx), rem(dx * 0.1));
        println!("case {i}: remainder {r1:.3e} at |dx| = {:.3e}, {r2:.3e} at a tenth", dx.norm());
        assert!(r2 < 0.012 * r1 && r1 < dx.norm_squared(), "case {i}: {r1:e} then {r2:e}");
    }
}

#[test]
fn process_noise_matches_sampled_imu_noise() {
    // The held sample with white noise of variance N^2 / dt spreads the step as Q says (p, v, att).
    let (na, ng) = (4e-3, 3.394e-4);
    let ekf = Ekf::new(EkfConfig {
        accel_noise_density_m_s2_per_sqrt_hz: na,
        gyro_noise_density_rad_s_per_sqrt_hz: ng,
        ..EkfConfig::default()
    })
    .unwrap();
    let (x, u, dt) = cases()[1];
    let base = mechanise(&x, &u, dt, G);
    let q = ekf.process_noise(&((u.angular_rate - x.gyro_bias) * dt), dt);
    let mut r = rng(7, 1);
    let n = 20_000;
    let mut cov = ErrorMatrix::zeros();
    for _ in 0..n {
        let mut v =
            || Vector3::new(r.sample(StandardNormal), r.sample(StandardNormal), r.sample(StandardNormal));
        let noisy = ImuInput {
            specific_force: u.specific_force + v() * (na / dt.sqrt()),
            angular_rate: u.angular_rate + v() * (ng / dt.sqrt()),
        };
        let e = mechanise(&x, &noisy, dt, G).boxminus(&base);
        cov += e * e.transpose() / n as f64;
    }
    for (block, name) in [(0, "pos"), (3, "vel"), (6, "att")] {
        for i in 0..3 {
            let (emp, model) = (cov[(block + i, block + i)], q[(block + i, block + i)]);
            // 20 000 samples: the variance is known to about 1 % (3 sigma 3 %).
            assert!((emp / model - 1.0).abs() < 0.04, "{name}[{i}]: sampled {emp:e}, Q {model:e}");
        }
    }
    let (emp, model) = (cov[(0, 3)], q[(0, 3)]);
    assert!((emp / model - 1.0).abs() < 0.04, "pos-vel: sampled {emp:e}, Q {model:e}");
}

/// The deltas of a constant body rate `w` and specific force `f` over `dt`, and the state they
/// lead to, by RK4 in many small steps (independent of the closed forms of `mechanise_delta`).
fn constant_motion(x: &Nominal, f: Vector3<f64>, w: Vector3<f64>, dt: f64) -> (ImuDelta, Nominal) {
    use nalgebra::Matrix3;
    let n = 20_000;
    let h = dt / n as f64;
    // State (p, v, R, dv_body): R' = R [w]x, v' = R f - g e_z, p' = v, dv_body' = R0^T R f.
    let r0 = x.attitude.to_rotation_matrix().into_inner();
    let g = Vector3::new(0.0, 0.0, G);
    let deriv =
        |r: &Matrix3<f64>, v: &Vector3<f64>| (r * w.cross_matrix(), r * f - g, *v, r0.transpose() * r * f);
    let (mut p, mut v, mut r, mut dv) = (x.position, x.velocity, r0, Vector3::zeros());
    for _ in 0..n {
        let k1 = deriv(&r, &v);
        let k2 = deriv(&(r + k1.0 * (h / 2.0)), &(v + k1.1 * (h / 2.0)));
        let k3 = deriv(&(r + k2.0 * (h / 2.0)), &(v + k2.1 * (h / 2.0)));
        let k4 = deriv(&(r + k3.0 * h), &(v + k3.1 * h));
        r += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0);
        p += (k1.2 + k2.2 * 2.0 + k3.2 * 2.0 + k4.2) * (h / 6.0);
        dv += (k1.3 + k2.3 * 2.0 + k3.3 * 2.0 + k4.3) * (h / 6.0);
        v += (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0);
    }
    let attitude = UnitQuaternion::from_matrix(&r);
    let delta = ImuDelta { dt, angle: w * dt, velocity: dv };
    (delta, Nominal { position: p, velocity: v, attitude, ..*x })
}

#[test]
fn the_delta_step_is_exact_for_a_constant_body_rate_and_specific_force() {
    for (i, (x, u, dt)) in cases().iter().enumerate() {
        // No biases: the IMU's deltas are the motion's own.
        let x = Nominal { accel_bias: Vector3::zeros(), gyro_bias: Vector3::zeros(), ..*x };
        let (delta, truth) = constant_motion(&x, u.specific_force, u.angular_rate, *dt);
        let got = mechanise_delta(&x, &delta, G);
        let e = got.boxminus(&truth);
        println!(
            "case {i} (dt = {dt} s): |dp| {:.2e} m, |dv| {:.2e} m/s, |dθ| {:.2e} rad",
            e.fixed_rows::<3>(0).norm(),
            e.fixed_rows::<3>(3).norm(),
            e.fixed_rows::<3>(6).norm()
        );
        // RK4's own error at 20,000 steps, far below what a held sample leaves (1e-4 and more).
        assert!(e.norm() < 1e-9 * (1.0 + dt * 100.0), "case {i}: {e:?}");
    }
}

/// `F e_j` of the delta step by central differences.
fn numeric_transition_delta(x: &Nominal, d: &ImuDelta) -> ErrorMatrix {
    let base = mechanise_delta(x, d, G);
    let h = 1e-6;
    let mut f = ErrorMatrix::zeros();
    for j in 0..ERROR_DIM {
        let mut e = ErrorVector::zeros();
        e[j] = h;
        let plus = mechanise_delta(&x.boxplus(&e), d, G).boxminus(&base);
        let minus = mechanise_delta(&x.boxplus(&(-e)), d, G).boxminus(&base);
        f.set_column(j, &((plus - minus) / (2.0 * h)));
    }
    f
}

#[test]
fn the_delta_transition_matches_finite_differences() {
    for (i, (x, u, dt)) in cases().iter().enumerate() {
        let d = ImuDelta { dt: *dt, angle: u.angular_rate * *dt, velocity: u.specific_force * *dt };
        let analytic = transition_delta(x, &d, G);
        let numeric = numeric_transition_delta(x, &d);
        let err = (analytic - numeric).abs().max();
        // Exact but for F_p,bg (left out: R [dv]x dt^2 / 12 to first order), which the long,
        // fast case 2 shows.
        let bound = 1e-8 + (u.specific_force * *dt).norm() * dt * dt / 12.0 * 1.5;
        println!("case {i} (dt = {dt} s): max |F - F_fd| = {err:.2e} (bound {bound:.1e})");
        assert!(err < bound, "case {i}: max |F - F_fd| = {err:e}\nF = {analytic}\nF_fd = {numeric}");
    }
}
