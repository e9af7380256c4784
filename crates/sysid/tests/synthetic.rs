//! The least-squares fit recovers known parameters from synthetic data.

use nalgebra::{UnitQuaternion, Vector3};
use sysid::{
    AccelModel, AttitudeMode, ConstantVelocity, FitOptions, Identified, RotationalCoefficients, Signals,
    State, ThrustForm, ThrustMap, evaluate, identify,
};

/// A small deterministic generator (xorshift64*), with Box-Muller normals.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

const K_T: f64 = 0.0075;
const D_H: f64 = 0.012;
const D_Z: f64 = 0.02;
const J: [f64; 3] = [1.7e-5, 1.8e-5, 3.0e-5];
const KAPPA: f64 = 0.006;
const ARM: f64 = 0.046;

fn truth() -> Identified {
    let g = Vector3::new((J[1] - J[2]) / J[0], (J[2] - J[0]) / J[1], (J[0] - J[1]) / J[2]);
    Identified {
        mass_kg: 0.027,
        thrust: ThrustMap::Quadratic { k_t: K_T },
        drag_h_kg_s: D_H,
        drag_z_kg_s: D_Z,
        motor_tau_s: 0.0,
        motor_order: 1,
        arm_length_m: ARM,
        rotational: RotationalCoefficients {
            gain: Vector3::new(1.0 / J[0], 1.0 / J[1], KAPPA / J[2]),
            gyro: g,
            bias_rad_s2: Vector3::zeros(),
        },
        pwm_full: 65535.0,
    }
}

/// `flights` synthetic flights of `n` rows with independent random commands, attitudes,
/// velocities and rates, accelerations from the true model plus white noise (0.3 m/s^2 and
/// 5 rad/s^2 per axis).
fn synthetic(flights: usize, n: usize, seed: u64) -> Vec<Signals> {
    let model = truth();
    let mut rng = Rng(seed);
    (0..flights)
        .map(|f| {
            let mut s = Signals::synthetic_empty(&format!("synthetic{f}"), 0.01, n);
            for k in 0..n {
                let pwm: [f64; 4] = std::array::from_fn(|_| 50_000.0 + 5000.0 * rng.normal());
                let v = 3.4 + 0.3 * rng.uniform();
                let q = UnitQuaternion::from_euler_angles(
                    0.2 * rng.normal(),
                    0.2 * rng.normal(),
                    3.0 * rng.normal(),
                );
                let st = State {
                    position_m: Vector3::zeros(),
                    velocity_m_s: Vector3::new(rng.normal(), rng.normal(), 0.5 * rng.normal()),
                    attitude: q,
                    body_rate_rad_s: Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 2.0,
                };
                let a = model.predict(&st, &pwm, v);
                let noise_l = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.3;
                let noise_a = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 5.0;
                s.pwm[k] = pwm;
                s.vbat_v[k] = v;
                s.attitude[k] = q;
                s.velocity_m_s[k] = st.velocity_m_s;
                s.body_rate_rad_s[k] = st.body_rate_rad_s;
                s.accel_world_m_s2[k] = a.linear_world_m_s2 + noise_l;
                s.ang_accel_rad_s2[k] = a.angular_body_rad_s2 + noise_a;
            }
            s
        })
        .collect()
}

fn opts() -> FitOptions {
    FitOptions { form: ThrustForm::Quadratic, motor_tau_grid_s: vec![0.0], ..Default::default() }
}

fn find<'a>(id: &'a sysid::Identification, name: &str) -> &'a sysid::Param {
    id.thrust_params
        .iter()
        .chain(&id.drag_params)
        .chain(&id.rotational_params)
        .chain(&id.derived)
        .find(|p| p.name == name)
        .unwrap_or_else(|| panic!("no parameter {name}"))
}

#[test]
fn recovers_known_parameters_within_their_intervals() {
    let data = synthetic(3, 3000, 42);
    let id = identify(&data, &FitOptions { kappa_assumed_m: KAPPA, ..opts() }).unwrap();
    let checks = [
        ("k_T", K_T),
        ("d_z", D_Z),
        ("d_h", D_H),
        ("1/Jxx", 1.0 / J[0]),
        ("1/Jyy", 1.0 / J[1]),
        ("kappa/Jzz", KAPPA / J[2]),
        ("g_x", (J[1] - J[2]) / J[0]),
        ("Jxx", J[0]),
        ("Jyy", J[1]),
        ("Jzz(kappa fix)", J[2]),
    ];
    for (name, truth) in checks {
        let p = find(&id, name);
        assert!(p.covers(truth), "{name}: truth {truth:e} outside {p}");
        assert!(p.se > 0.0 && p.se < 0.05 * truth.abs().max(1e-3), "{name}: se {:e} too large", p.se);
    }
}

#[test]
fn intervals_shrink_with_more_data() {
    let small = identify(&synthetic(2, 500, 7), &opts()).unwrap();
    let large = identify(&synthetic(2, 8000, 7), &opts()).unwrap();
    for name in ["k_T", "d_z", "d_h", "1/Jxx", "kappa/Jzz"] {
        let (a, b) = (find(&small, name), find(&large, name));
        let (wa, wb) = (a.ci95.1 - a.ci95.0, b.ci95.1 - b.ci95.0);
        // 16 times the rows: about 4 times narrower.
        assert!(wb < 0.4 * wa, "{name}: width {wa:e} -> {wb:e}");
    }
}

#[test]
fn polynomial_form_is_recovered_and_auto_prefers_the_true_form() {
    // Data from T = a + b x + c x^2 with a clearly non-zero a and b.
    let (a, b, c) = (-0.02, 0.01, 0.006);
    let mut rng = Rng(3);
    let mut flights = vec![];
    for f in 0..3 {
        let n = 3000;
        let mut s = Signals::synthetic_empty(&format!("p{f}"), 0.01, n);
        for k in 0..n {
            let pwm: [f64; 4] = std::array::from_fn(|_| 30_000.0 + 25_000.0 * rng.uniform());
            let v = 3.0 + rng.uniform();
            let total: f64 = pwm
                .iter()
                .map(|u| {
                    let x = u / 65535.0 * v;
                    a + b * x + c * x * x
                })
                .sum();
            s.pwm[k] = pwm;
            s.vbat_v[k] = v;
            s.body_rate_rad_s[k] = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            // Velocity varies (so the drag columns are excited) but the true drag is zero.
            s.velocity_m_s[k] = Vector3::new(rng.normal(), rng.normal(), rng.normal());
            s.accel_world_m_s2[k] =
                Vector3::new(0.0, 0.0, total / 0.027 - 9.80665) + Vector3::new(0.0, 0.0, 0.2 * rng.normal());
        }
        flights.push(s);
    }
    let id = identify(
        &flights,
        &FitOptions { form: ThrustForm::Auto, motor_tau_grid_s: vec![0.0], ..Default::default() },
    )
    .unwrap();
    assert_eq!(id.thrust_form, ThrustForm::Polynomial, "{:?}", id.form_cv_rmse_n);
    for (name, truth) in [("a", a), ("b", b), ("c", c)] {
        let p = find(&id, name);
        assert!(p.covers(truth), "{name}: {truth} outside {p}");
    }
}

#[test]
fn constant_velocity_predicts_zero() {
    let st = State {
        position_m: Vector3::new(1.0, 2.0, 3.0),
        velocity_m_s: Vector3::new(0.5, -0.2, 0.1),
        attitude: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        body_rate_rad_s: Vector3::new(1.0, 2.0, 3.0),
    };
    let a = ConstantVelocity.predict(&st, &[60_000.0; 4], 3.7);
    assert_eq!(a.linear_world_m_s2, Vector3::zeros());
    assert_eq!(a.angular_body_rad_s2, Vector3::zeros());
}

#[test]
fn the_true_model_beats_constant_velocity_on_its_own_data() {
    let data = synthetic(1, 400, 11);
    let t = evaluate(&truth(), &data, &[0.1], AttitudeMode::Measured);
    let c = evaluate(&ConstantVelocity, &data, &[0.1], AttitudeMode::Measured);
    // One-step error of the true model is the added noise: 0.3 * sqrt(3) m/s^2.
    assert!((t.lin_rmse_m_s2 - 0.3 * 3f64.sqrt()).abs() < 0.05, "{}", t.lin_rmse_m_s2);
    assert!(t.lin_rmse_m_s2 < c.lin_rmse_m_s2);
}

#[test]
fn errors_name_the_problem() {
    let data = synthetic(1, 20, 1);
    let e = identify(&data, &opts()).unwrap_err().to_string();
    assert!(e.contains("too few usable rows"), "{e}");
    let e = identify(&synthetic(1, 200, 1), &FitOptions { mass_kg: -1.0, ..opts() }).unwrap_err().to_string();
    assert!(e.contains("mass_kg"), "{e}");
    // All commands equal: the torque regressors vanish and the roll fit is singular.
    let mut s = synthetic(1, 200, 1);
    for u in &mut s[0].pwm {
        *u = [50_000.0; 4];
    }
    let e = identify(&s, &opts()).unwrap_err().to_string();
    assert!(e.contains("singular") && e.contains("roll"), "{e}");
}

#[test]
fn the_motor_lags_order_and_time_constant_are_recovered() {
    // Flights with smoothly varying commands through a critically damped second-order lag of the
    // command (the plant's `second_order` motor with damping 1), tau = 30 ms.
    let truth = Identified { motor_tau_s: 0.03, motor_order: 2, ..truth() };
    let mut rng = Rng(5);
    let flights: Vec<Signals> = (0..3)
        .map(|f| {
            let n = 3000;
            let mut s = Signals::synthetic_empty(&format!("lag{f}"), 0.01, n);
            let mut walk = [0.0f64; 4];
            for k in 0..n {
                for w in &mut walk {
                    *w = 0.9 * *w + 1500.0 * rng.normal();
                }
                s.pwm[k] = std::array::from_fn(|i| 45_000.0 + walk[i]);
                s.vbat_v[k] = 3.7;
                s.attitude[k] =
                    UnitQuaternion::from_euler_angles(0.1 * rng.normal(), 0.1 * rng.normal(), 0.0);
                s.body_rate_rad_s[k] = Vector3::new(rng.normal(), rng.normal(), rng.normal());
                s.velocity_m_s[k] = Vector3::new(rng.normal(), rng.normal(), 0.5 * rng.normal());
            }
            let thrusts = sysid::filtered_thrusts(&truth, &s.pwm, &s.vbat_v, s.dt_s);
            for (k, t) in thrusts.iter().enumerate() {
                let a = truth.accel_from_thrusts(&s.state(k), t);
                s.accel_world_m_s2[k] =
                    a.linear_world_m_s2 + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05;
                s.ang_accel_rad_s2[k] =
                    a.angular_body_rad_s2 + Vector3::new(rng.normal(), rng.normal(), rng.normal());
            }
            s
        })
        .collect();
    let grid = (0..=12).map(|i| i as f64 * 0.005).collect();
    let both = FitOptions { motor_tau_grid_s: grid, motor_orders: vec![1, 2], ..opts() };
    let id = identify(&flights, &both).unwrap();
    assert_eq!(id.model.motor_order, 2, "{:?}", id.order_cv_rmse);
    assert!((id.model.motor_tau_s - 0.03).abs() < 1e-9, "tau {}", id.model.motor_tau_s);
    let (first, second) = (id.order_cv_rmse[0], id.order_cv_rmse[1]);
    assert!(first.0 == 1 && second.0 == 2 && second.1 < 0.5 * first.1, "{:?}", id.order_cv_rmse);
    // The default tries the first order only, as before.
    let one = identify(&flights, &FitOptions { motor_orders: vec![1], ..both }).unwrap();
    assert_eq!(one.model.motor_order, 1);
}
