//! Sensor models: noise statistics, bias models, stream independence, determinism, the IMU
//! kinematics (gravity, lever arm) and the fix schedule.
//!
//! Statistical tolerances (N independent standard-normal-based samples):
//! - a sample standard deviation has relative standard error `1 / sqrt(2N)`;
//! - a mean of squares of zero-mean normals (a variance about a known zero mean) has relative
//!   standard error `sqrt(2 / N)`;
//! - a sample mean of `N(0, s^2)` has standard error `s / sqrt(N)`;
//! - a sample correlation of independent series has standard error `1 / sqrt(N)`.
//!
//! Bounds are 5 standard errors (a false failure has probability below 1e-6 per check; the seeds
//! are fixed anyway), and N is chosen so that the bound stays well below the errors the tests are
//! meant to catch: a factor sqrt(2) or 2 in a sigma, or sqrt(dt) instead of 1/sqrt(dt).

use approx::assert_relative_eq;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use quad_dynamics::plant::Plant;
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::sensors::{
    BaroConfig, GnssConfig, ImuConfig, MagConfig, MocapConfig, SensorState, Sensors, SensorsConfig, streams,
};
use quad_dynamics::state::{StateVector, idx};
use quad_dynamics::{ImuSample, Measurement, Quadcopter, Rk4, SimOptions, Vehicle, Wind, simulate_observed};

const G: f64 = 9.81;

/// White noise only: no turn-on bias, no bias walk.
fn white_imu() -> ImuConfig {
    ImuConfig {
        accel_bias_sigma_m_s2: 0.0,
        gyro_bias_sigma_rad_s: 0.0,
        accel_bias_random_walk_m_s3_per_sqrt_hz: 0.0,
        gyro_bias_random_walk_rad_s2_per_sqrt_hz: 0.0,
        ..ImuConfig::default()
    }
}

/// A state at rest at (1, 2, 3) with a generic attitude, and its derivative (zero: at rest, the
/// specific force is then `R^T g e_z`).
fn at_rest() -> (StateVector, StateVector) {
    let mut x = StateVector::zeros();
    x[0] = 1.0;
    x[1] = 2.0;
    x[2] = 3.0;
    x[idx::EULER] = 0.2;
    x[idx::EULER + 1] = -0.3;
    x[idx::EULER + 2] = 1.1;
    (x, StateVector::zeros())
}

fn std_dev(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// Checks a sample std of `n` samples against `sigma` within 5 relative standard errors.
fn assert_std(xs: &[f64], sigma: f64, what: &str) {
    let s = std_dev(xs);
    let tol = 5.0 / (2.0 * xs.len() as f64).sqrt();
    assert!((s / sigma - 1.0).abs() < tol, "{what}: std {s:e}, expected {sigma:e} (rel. tol {tol:.3})");
}

/// Flies the sensors over ticks `k / rate_hz`, `k = 0..n`, on a fixed true state.
fn run(
    sensors: &Sensors,
    seed: u64,
    n: usize,
    x: &StateVector,
    x_dot: &StateVector,
) -> (Vec<ImuSample>, Vec<Measurement>) {
    let mut st = sensors.start(seed);
    let mut imu = Vec::with_capacity(n);
    let mut fixes = Vec::new();
    for k in 0..n {
        let t = k as f64 / sensors.imu_rate_hz();
        imu.push(sensors.imu(&mut st, t, x, x_dot, G));
        sensors.measure(&mut st, t, x, &mut fixes);
    }
    (imu, fixes)
}

#[test]
fn imu_white_noise_is_density_over_sqrt_dt() {
    // N = 20000: 5 / sqrt(2N) = 2.5 %. Checked at two rates, so sigma ~ sqrt(rate) is tested
    // (a sqrt(dt) law would be off by a factor 100 to 400).
    let (x, x_dot) = at_rest();
    let f_true = rotation_matrix(&Vector3::new(0.2, -0.3, 1.1)).transpose() * Vector3::new(0.0, 0.0, G);
    for rate in [100.0, 400.0] {
        let cfg = SensorsConfig { imu: white_imu(), ..SensorsConfig::default() };
        let sensors = Sensors::new(&cfg, rate).unwrap();
        let sig = sensors.imu_sigmas();
        assert_relative_eq!(sig.accel_white_m_s2, 4e-3 * rate.sqrt(), max_relative = 1e-12);
        assert_relative_eq!(sig.gyro_white_rad_s, 3.394e-4 * rate.sqrt(), max_relative = 1e-12);
        let (imu, _) = run(&sensors, 11, 20_000, &x, &x_dot);
        for a in 0..3 {
            let acc: Vec<f64> = imu.iter().map(|s| s.specific_force[a] - f_true[a]).collect();
            let gyr: Vec<f64> = imu.iter().map(|s| s.angular_rate[a]).collect();
            assert_std(&acc, 4e-3 * rate.sqrt(), &format!("accel axis {a} at {rate} Hz"));
            assert_std(&gyr, 3.394e-4 * rate.sqrt(), &format!("gyro axis {a} at {rate} Hz"));
            // Zero mean: 5 standard errors of the mean.
            let m = acc.iter().sum::<f64>() / acc.len() as f64;
            assert!(m.abs() < 5.0 * 4e-3 * rate.sqrt() / (acc.len() as f64).sqrt(), "accel mean {m}");
        }
    }
}

#[test]
fn default_per_sample_sigmas_at_200_hz() {
    let s = Sensors::new(&SensorsConfig::default(), 200.0).unwrap();
    let sig = s.imu_sigmas();
    assert_relative_eq!(sig.dt_s, 5e-3);
    assert!((sig.accel_white_m_s2 - 0.0566).abs() < 1e-4, "{}", sig.accel_white_m_s2);
    assert!((sig.gyro_white_rad_s - 4.80e-3).abs() < 1e-5, "{}", sig.gyro_white_rad_s);
    assert_relative_eq!(sig.accel_bias_step_m_s2, 6e-3 * 5e-3f64.sqrt(), max_relative = 1e-12);
    assert_relative_eq!(sig.gyro_bias_step_rad_s, 3.8785e-5 * 5e-3f64.sqrt(), max_relative = 1e-12);
    assert_eq!(sig.accel_turn_on_bias_m_s2, 0.196);
    assert_eq!(sig.gyro_turn_on_bias_rad_s, 8.7e-3);
}

#[test]
fn fix_white_noise_matches_sigmas() {
    // All fixes at the IMU rate so that N = 20000 each: 5 / sqrt(2N) = 2.5 %.
    let (x, x_dot) = at_rest();
    let cfg = SensorsConfig {
        imu: white_imu(),
        mocap: Some(MocapConfig { rate_hz: 200.0, position_sigma_m: 2e-3, attitude_sigma_rad: 5e-3 }),
        gnss: Some(GnssConfig { rate_hz: 200.0, position_sigma_m: 0.5, velocity_sigma_m_s: 0.1 }),
        baro: Some(BaroConfig { rate_hz: 200.0, sigma_m: 0.1, bias_random_walk_m_per_sqrt_s: 0.0 }),
        mag: Some(MagConfig { rate_hz: 200.0, field_world: [0.0, 0.5, -0.866], sigma: 0.01 }),
    };
    let sensors = Sensors::new(&cfg, 200.0).unwrap();
    let n = 20_000;
    let (_, fixes) = run(&sensors, 5, n, &x, &x_dot);
    let q_true = UnitQuaternion::from_euler_angles(0.2, -0.3, 1.1);
    let (mut pos, mut att, mut gpos, mut gvel, mut baro, mut mag) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    // The field in the body frame of the true attitude: R^T m.
    let field = q_true.inverse() * Vector3::new(0.0, 0.5, -0.866);
    for m in &fixes {
        match m {
            Measurement::Pose(p) => {
                pos.push(p.position - Vector3::new(1.0, 2.0, 3.0));
                att.push((q_true.inverse() * p.attitude).scaled_axis());
            }
            Measurement::Gnss(g) => {
                gpos.push(g.position - Vector3::new(1.0, 2.0, 3.0));
                gvel.push(g.velocity);
            }
            Measurement::Baro(b) => baro.push(b.altitude - 3.0),
            Measurement::Mag(m) => mag.push(m.field_body - field),
        }
    }
    assert_eq!((pos.len(), gpos.len(), baro.len(), mag.len()), (n, n, n, n));
    for a in 0..3 {
        let col = |v: &[Vector3<f64>]| v.iter().map(|e| e[a]).collect::<Vec<_>>();
        assert_std(&col(&pos), 2e-3, &format!("mocap position axis {a}"));
        assert_std(&col(&att), 5e-3, &format!("mocap attitude axis {a}"));
        assert_std(&col(&gpos), 0.5, &format!("gnss position axis {a}"));
        assert_std(&col(&gvel), 0.1, &format!("gnss velocity axis {a}"));
        assert_std(&col(&mag), 0.01, &format!("magnetometer axis {a}"));
    }
    assert_std(&baro, 0.1, "baro");
}

#[test]
fn turn_on_bias_spread_across_seeds() {
    // M = 4000 flights: std within 5 / sqrt(2M) = 5.6 %, mean within 5 sigma / sqrt(M).
    let sensors = Sensors::new(&SensorsConfig::default(), 200.0).unwrap();
    let m = 4000;
    let states: Vec<SensorState> = (0..m).map(|s| sensors.start(s)).collect();
    for a in 0..3 {
        let ba: Vec<f64> = states.iter().map(|st| st.accel_bias()[a]).collect();
        let bg: Vec<f64> = states.iter().map(|st| st.gyro_bias()[a]).collect();
        assert_std(&ba, 0.196, &format!("accel turn-on bias axis {a}"));
        assert_std(&bg, 8.7e-3, &format!("gyro turn-on bias axis {a}"));
        let mean = ba.iter().sum::<f64>() / m as f64;
        assert!(mean.abs() < 5.0 * 0.196 / (m as f64).sqrt(), "accel bias mean {mean}");
    }
}

#[test]
fn bias_random_walk_variance_grows_linearly() {
    // M = 1500 flights, 3 axes pooled: n = 4500 squares, 5 sqrt(2/n) = 10.5 % on each variance,
    // checked at T = 1 s and T = 2 s against sigma_rw^2 T (a sqrt(T) or T^2 growth, or a step of
    // sigma_rw dt instead of sigma_rw sqrt(dt), would be off by a factor 2 or far more).
    let imu = ImuConfig { accel_bias_sigma_m_s2: 0.0, gyro_bias_sigma_rad_s: 0.0, ..ImuConfig::default() };
    let cfg = SensorsConfig { imu, ..SensorsConfig::default() };
    let sensors = Sensors::new(&cfg, 200.0).unwrap();
    let (x, x_dot) = at_rest();
    let m = 1500;
    let (mut a1, mut a2, mut g1, mut g2) = (0.0, 0.0, 0.0, 0.0);
    for seed in 0..m {
        let mut st = sensors.start(seed);
        for k in 0..=400 {
            sensors.imu(&mut st, k as f64 / 200.0, &x, &x_dot, G);
            if k == 200 {
                a1 += st.accel_bias().norm_squared();
                g1 += st.gyro_bias().norm_squared();
            }
        }
        a2 += st.accel_bias().norm_squared();
        g2 += st.gyro_bias().norm_squared();
    }
    let n = 3.0 * m as f64;
    let tol = 5.0 * (2.0 / n).sqrt();
    for (v, sigma, t, what) in [
        (a1 / n, 6e-3, 1.0, "accel at 1 s"),
        (a2 / n, 6e-3, 2.0, "accel at 2 s"),
        (g1 / n, 3.8785e-5, 1.0, "gyro at 1 s"),
        (g2 / n, 3.8785e-5, 2.0, "gyro at 2 s"),
    ] {
        let expected = sigma * sigma * t;
        assert!((v / expected - 1.0).abs() < tol, "{what}: variance {v:e}, expected {expected:e}");
    }
}

#[test]
fn streams_are_uncorrelated() {
    // N = 20000: independent series have |r| < 5 / sqrt(N) = 0.035.
    let (x, x_dot) = at_rest();
    let mocap = MocapConfig { rate_hz: 200.0, ..MocapConfig::default() };
    let cfg = SensorsConfig { imu: white_imu(), mocap: Some(mocap), ..SensorsConfig::default() };
    let sensors = Sensors::new(&cfg, 200.0).unwrap();
    let n = 20_000;
    let (imu, fixes) = run(&sensors, 3, n, &x, &x_dot);
    let acc = |a: usize| imu.iter().map(|s| s.specific_force[a]).collect::<Vec<_>>();
    let gyr = |a: usize| imu.iter().map(|s| s.angular_rate[a]).collect::<Vec<_>>();
    let pose = |a: usize| {
        fixes
            .iter()
            .map(|m| match m {
                Measurement::Pose(p) => p.position[a],
                _ => unreachable!(),
            })
            .collect::<Vec<_>>()
    };
    let bound = 5.0 / (n as f64).sqrt();
    let pairs = [
        ("accel x / gyro x", acc(0), gyr(0)),
        ("accel x / accel y", acc(0), acc(1)),
        ("gyro y / gyro z", gyr(1), gyr(2)),
        ("accel z / gyro z", acc(2), gyr(2)),
        ("accel x / mocap x", acc(0), pose(0)),
        ("gyro x / mocap x", gyr(0), pose(0)),
        ("mocap x / mocap y", pose(0), pose(1)),
    ];
    for (what, a, b) in pairs {
        let r = correlation(&a, &b);
        assert!(r.abs() < bound, "{what}: correlation {r}, bound {bound}");
    }
    // Successive samples too (white noise).
    let a = acc(0);
    let r = correlation(&a[1..], &a[..n - 1]);
    assert!(r.abs() < bound, "accel x lag 1: {r}");
}

#[test]
fn same_seed_same_samples_other_seed_other_samples() {
    let (x, x_dot) = at_rest();
    let all = SensorsConfig {
        gnss: Some(GnssConfig::default()),
        baro: Some(BaroConfig::default()),
        mag: Some(MagConfig::default()),
        ..SensorsConfig::indoor()
    };
    let sensors = Sensors::new(&all, 200.0).unwrap();
    let a = run(&sensors, 42, 200, &x, &x_dot);
    let b = run(&sensors, 42, 200, &x, &x_dot);
    let c = run(&sensors, 43, 200, &x, &x_dot);
    assert_eq!(a, b);
    assert_eq!(a.1.len(), c.1.len());
    assert!(a.0.iter().zip(&c.0).all(|(p, q)| p.specific_force != q.specific_force));
    assert!(a.1.iter().zip(&c.1).all(|(p, q)| p != q));
}

#[test]
fn adding_or_removing_sensors_leaves_the_others_bit_identical() {
    let (x, x_dot) = at_rest();
    let all = SensorsConfig {
        gnss: Some(GnssConfig::default()),
        baro: Some(BaroConfig::default()),
        mag: Some(MagConfig::default()),
        ..SensorsConfig::indoor()
    };
    let configs = [SensorsConfig::default(), SensorsConfig::indoor(), SensorsConfig::outdoor(), all];
    let runs: Vec<_> =
        configs.iter().map(|c| run(&Sensors::new(c, 200.0).unwrap(), 9, 300, &x, &x_dot)).collect();
    for r in &runs[1..] {
        assert_eq!(r.0, runs[0].0, "IMU samples changed with the aiding sensors");
    }
    let only = |fixes: &[Measurement], pick: fn(&Measurement) -> bool| {
        fixes.iter().copied().filter(pick).collect::<Vec<_>>()
    };
    let pose = |m: &Measurement| matches!(m, Measurement::Pose(_));
    let gnss = |m: &Measurement| matches!(m, Measurement::Gnss(_));
    let baro = |m: &Measurement| matches!(m, Measurement::Baro(_));
    assert_eq!(only(&runs[1].1, pose), only(&runs[3].1, pose));
    assert_eq!(only(&runs[2].1, gnss), only(&runs[3].1, gnss));
    assert_eq!(only(&runs[2].1, baro), only(&runs[3].1, baro));
    let mag = |m: &Measurement| matches!(m, Measurement::Mag(_));
    assert_eq!(only(&runs[2].1, mag), only(&runs[3].1, mag));
    assert!(!only(&runs[3].1, pose).is_empty() && !only(&runs[3].1, mag).is_empty());
}

#[test]
fn noiseless_imu_at_hover_reads_gravity_and_no_rate() {
    let plant = Quadcopter::new(Vehicle::paper());
    let g = plant.vehicle().gravity;
    let x = plant.hover_state(Vector3::new(0.0, 0.0, 1.5));
    let hover = plant.vehicle().hover_speed();
    let sensors = Sensors::new(&SensorsConfig::noiseless_imu_only(), 200.0).unwrap();
    let mut st = sensors.start(1);
    let x_dot = plant.deriv(0.0, &x, &[hover; 4], &Wind::None);
    let s = sensors.imu(&mut st, 0.0, &x, &x_dot, g);
    assert_relative_eq!(s.specific_force, Vector3::new(0.0, 0.0, g), epsilon = 1e-9);
    assert_eq!(s.angular_rate, Vector3::zeros());

    // Through the simulation loop, as the lead feeds it: every tick reads the same.
    let opts = SimOptions { duration_s: 0.1, ..SimOptions::default() };
    let mut st = sensors.start(1);
    let mut reads = Vec::new();
    simulate_observed(&plant, &Rk4, &Wind::None, &x, &opts, |tick| {
        reads.push(sensors.imu(&mut st, tick.t, tick.state, &tick.derivative(), g));
        [hover; 4]
    })
    .unwrap();
    assert_eq!(reads.len(), 21);
    for s in &reads {
        assert_relative_eq!(s.specific_force, Vector3::new(0.0, 0.0, g), epsilon = 1e-9);
        assert_relative_eq!(s.angular_rate, Vector3::zeros(), epsilon = 1e-12);
    }
}

#[test]
fn lever_arm_on_a_spinning_body_matches_the_closed_form() {
    // Level, CoM at rest, yaw rate w and yaw acceleration alpha, IMU at r = (rx, ry, 0):
    // f = g e_z + alpha e_z x r + w e_z x (w e_z x r) = (-w^2 rx - alpha ry, -w^2 ry + alpha rx, g).
    let (w, alpha, rx, ry) = (3.0, 2.0, 0.1, -0.05);
    let imu = ImuConfig { lever_arm_m: [rx, ry, 0.0], ..ImuConfig::noiseless() };
    let sensors = Sensors::new(&SensorsConfig { imu, ..SensorsConfig::default() }, 200.0).unwrap();
    let mut x = StateVector::zeros();
    x[idx::EULER + 2] = 0.7;
    x[idx::OMEGA + 2] = w;
    let mut x_dot = StateVector::zeros();
    x_dot[idx::OMEGA + 2] = alpha;
    let s = sensors.imu(&mut sensors.start(0), 0.0, &x, &x_dot, G);
    let expected = Vector3::new(-w * w * rx - alpha * ry, -w * w * ry + alpha * rx, G);
    assert_relative_eq!(s.specific_force, expected, epsilon = 1e-12);
    assert_eq!(s.angular_rate, Vector3::new(0.0, 0.0, w));
}

#[test]
fn lever_arm_on_a_generic_motion_matches_the_imu_point_acceleration() {
    // The IMU point p_imu(t) = p(t) + R(t) r reads f = R^T (p_imu'' + g e_z). Analytic p(t) and
    // Euler angles eta(t); omega = W(eta) eta_dot; omega_dot and p_imu'' by central differences
    // (errors ~1e-8 and ~1e-6 at these steps): tolerance 1e-5.
    let r = Vector3::new(0.08, -0.03, 0.02);
    let p = |t: f64| Vector3::new(t.sin(), 0.5 * t * t, (2.0 * t).cos());
    let v = |t: f64| Vector3::new(t.cos(), t, -2.0 * (2.0 * t).sin());
    let a = |t: f64| Vector3::new(-t.sin(), 1.0, -4.0 * (2.0 * t).cos());
    let eta = |t: f64| Vector3::new(0.3 * t.sin(), 0.2 * (1.3 * t).cos(), 0.5 * t);
    let eta_dot = |t: f64| Vector3::new(0.3 * t.cos(), -0.26 * (1.3 * t).sin(), 0.5);
    let omega = |t: f64| {
        let e = eta(t);
        let (sf, cf) = e.x.sin_cos();
        let (st, ct) = e.y.sin_cos();
        Matrix3::new(1.0, 0.0, -st, 0.0, cf, sf * ct, 0.0, -sf, cf * ct) * eta_dot(t)
    };
    let t0 = 0.7;
    let h1 = 1e-5;
    let omega_dot = (omega(t0 + h1) - omega(t0 - h1)) / (2.0 * h1);
    let p_imu = |t: f64| p(t) + rotation_matrix(&eta(t)) * r;
    let h2 = 1e-3;
    let acc_imu = (p_imu(t0 + h2) - 2.0 * p_imu(t0) + p_imu(t0 - h2)) / (h2 * h2);
    let expected = rotation_matrix(&eta(t0)).transpose() * (acc_imu + Vector3::new(0.0, 0.0, G));

    let mut x = StateVector::zeros();
    let mut x_dot = StateVector::zeros();
    x.fixed_rows_mut::<3>(idx::POS).copy_from(&p(t0));
    x.fixed_rows_mut::<3>(idx::VEL).copy_from(&v(t0));
    x.fixed_rows_mut::<3>(idx::EULER).copy_from(&eta(t0));
    x.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&omega(t0));
    x_dot.fixed_rows_mut::<3>(idx::VEL).copy_from(&a(t0));
    x_dot.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&omega_dot);
    let imu = ImuConfig { lever_arm_m: r.into(), ..ImuConfig::noiseless() };
    let sensors = Sensors::new(&SensorsConfig { imu, ..SensorsConfig::default() }, 200.0).unwrap();
    let s = sensors.imu(&mut sensors.start(0), t0, &x, &x_dot, G);
    assert_relative_eq!(s.specific_force, expected, epsilon = 1e-5);
}

#[test]
fn nalgebra_euler_quaternion_is_the_zyx_body_to_world_rotation() {
    for e in [Vector3::new(0.3, -0.4, 1.0), Vector3::new(-1.2, 0.7, -2.5), Vector3::new(0.0, 1.4, 3.0)] {
        let q = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
        assert_relative_eq!(*q.to_rotation_matrix().matrix(), rotation_matrix(&e), epsilon = 1e-14);
    }
    // A noiseless mocap fix reports exactly that attitude.
    let cfg = SensorsConfig {
        imu: ImuConfig::noiseless(),
        mocap: Some(MocapConfig { position_sigma_m: 0.0, attitude_sigma_rad: 0.0, ..MocapConfig::default() }),
        ..SensorsConfig::default()
    };
    let sensors = Sensors::new(&cfg, 200.0).unwrap();
    let (x, _) = at_rest();
    let mut out = Vec::new();
    sensors.measure(&mut sensors.start(0), 0.0, &x, &mut out);
    let Measurement::Pose(p) = out[0] else { panic!("{out:?}") };
    assert_relative_eq!(
        *p.attitude.to_rotation_matrix().matrix(),
        rotation_matrix(&Vector3::new(0.2, -0.3, 1.1)),
        epsilon = 1e-14
    );
    assert_eq!(p.position, Vector3::new(1.0, 2.0, 3.0));
}

#[test]
fn due_times_give_the_sensor_rates() {
    // A 200 Hz caller over [0, 2] s: mocap at 100 Hz on every other tick, GNSS at 10 Hz, baro at
    // 50 Hz, first fixes at t = 0 in the order mocap, GNSS, baro.
    let (x, x_dot) = at_rest();
    let all = SensorsConfig {
        gnss: Some(GnssConfig::default()),
        baro: Some(BaroConfig::default()),
        mag: Some(MagConfig::default()),
        ..SensorsConfig::indoor()
    };
    let sensors = Sensors::new(&all, 200.0).unwrap();
    let (_, fixes) = run(&sensors, 0, 401, &x, &x_dot);
    let times =
        |pick: fn(&Measurement) -> bool| fixes.iter().filter(|m| pick(m)).map(|m| m.t()).collect::<Vec<_>>();
    let pose = times(|m| matches!(m, Measurement::Pose(_)));
    let gnss = times(|m| matches!(m, Measurement::Gnss(_)));
    let baro = times(|m| matches!(m, Measurement::Baro(_)));
    assert_eq!((pose.len(), gnss.len(), baro.len()), (201, 21, 101));
    for (k, t) in pose.iter().enumerate() {
        assert_eq!(*t, (2 * k) as f64 / 200.0);
    }
    for (k, t) in gnss.iter().enumerate() {
        assert_eq!(*t, (20 * k) as f64 / 200.0);
    }
    for (k, t) in baro.iter().enumerate() {
        assert_eq!(*t, (4 * k) as f64 / 200.0);
    }
    assert!(matches!(fixes[0], Measurement::Pose(_)));
    assert!(matches!(fixes[1], Measurement::Gnss(_)));
    assert!(matches!(fixes[2], Measurement::Baro(_)));

    // A rate that does not divide the caller's: 30 Hz mocap over [0.3, 1.3] s gives the fixes due
    // at 0.3 + k / 30, k = 0..=30, each at the first tick at or after its due time.
    let cfg = SensorsConfig { mocap: Some(MocapConfig { rate_hz: 30.0, ..MocapConfig::default() }), ..all };
    let sensors = Sensors::new(&cfg, 200.0).unwrap();
    let mut st = sensors.start(0);
    let mut out = Vec::new();
    for k in 60..=260 {
        sensors.measure(&mut st, k as f64 / 200.0, &x, &mut out);
    }
    let pose: Vec<f64> = out.iter().filter(|m| matches!(m, Measurement::Pose(_))).map(|m| m.t()).collect();
    assert_eq!(pose.len(), 31);
    for (k, t) in pose.iter().enumerate() {
        let due = 0.3 + k as f64 / 30.0;
        assert!(*t >= due - 1e-9 && *t < due + 1.0 / 200.0 - 1e-9, "fix {k} at {t}, due {due}");
    }
}

#[test]
fn measure_does_not_reallocate_a_buffer_with_room() {
    let all = SensorsConfig {
        gnss: Some(GnssConfig::default()),
        baro: Some(BaroConfig::default()),
        mag: Some(MagConfig::default()),
        ..SensorsConfig::indoor()
    };
    let sensors = Sensors::new(&all, 200.0).unwrap();
    assert_eq!(sensors.max_fixes_per_call(), 4);
    let (x, _) = at_rest();
    let mut st = sensors.start(0);
    let mut out = Vec::with_capacity(sensors.max_fixes_per_call());
    let (ptr, cap) = (out.as_ptr(), out.capacity());
    for k in 0..1000 {
        out.clear();
        sensors.measure(&mut st, k as f64 / 200.0, &x, &mut out);
        assert_eq!((out.as_ptr(), out.capacity()), (ptr, cap));
    }
}

#[test]
fn validation_names_every_invalid_field() {
    let cfg = SensorsConfig {
        imu: ImuConfig {
            accel_noise_density_m_s2_per_sqrt_hz: -1.0,
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: f64::NAN,
            lever_arm_m: [0.0, f64::INFINITY, 0.0],
            ..ImuConfig::default()
        },
        mocap: Some(MocapConfig { rate_hz: 0.0, attitude_sigma_rad: -1e-3, ..MocapConfig::default() }),
        gnss: Some(GnssConfig { rate_hz: 500.0, ..GnssConfig::default() }),
        baro: Some(BaroConfig {
            sigma_m: -0.1,
            bias_random_walk_m_per_sqrt_s: -1.0,
            ..BaroConfig::default()
        }),
        mag: Some(MagConfig { field_world: [0.0; 3], sigma: -1.0, ..MagConfig::default() }),
    };
    let err = Sensors::new(&cfg, 200.0).unwrap_err().to_string();
    for f in [
        "sensors.imu.accel_noise_density_m_s2_per_sqrt_hz",
        "sensors.imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz",
        "sensors.imu.lever_arm_m[1]",
        "sensors.mocap.rate_hz",
        "sensors.mocap.attitude_sigma_rad",
        "sensors.gnss.rate_hz",
        "sensors.baro.sigma_m",
        "sensors.baro.bias_random_walk_m_per_sqrt_s",
        "sensors.mag.field_world",
        "sensors.mag.sigma",
    ] {
        assert!(err.contains(f), "{f} missing from:\n{err}");
    }
    for f in ["sensors.imu.gyro_noise_density", "sensors.gnss.position_sigma_m", "sensors.baro.rate_hz"] {
        assert!(!err.contains(f), "{f} wrongly reported:\n{err}");
    }
    let err = Sensors::new(&SensorsConfig::default(), 0.0).unwrap_err().to_string();
    assert!(err.contains("sensors.imu_rate_hz"), "{err}");
    let err = Sensors::new(&SensorsConfig::indoor(), 20_000.0).unwrap_err().to_string();
    assert!(err.contains("sensors.imu_rate_hz") && !err.contains("sensors.mocap.rate_hz"), "{err}");
}

#[test]
fn configs_take_partial_fields_and_refuse_unknown_keys() {
    let cfg: SensorsConfig = toml::from_str(
        "[imu]\naccel_noise_density_m_s2_per_sqrt_hz = 1e-3\nlever_arm_m = [0.1, 0.0, 0.0]\n\
         [mocap]\nrate_hz = 50.0\n",
    )
    .unwrap();
    assert_eq!(cfg.imu.accel_noise_density_m_s2_per_sqrt_hz, 1e-3);
    assert_eq!(cfg.imu.gyro_noise_density_rad_s_per_sqrt_hz, 3.394e-4);
    assert_eq!(cfg.imu.lever_arm_m, [0.1, 0.0, 0.0]);
    assert_eq!(cfg.mocap, Some(MocapConfig { rate_hz: 50.0, ..MocapConfig::default() }));
    assert_eq!((cfg.gnss, cfg.baro), (None, None));
    assert_eq!(toml::from_str::<SensorsConfig>("").unwrap(), SensorsConfig::default());
    assert_eq!(toml::from_str::<SensorsConfig>("[baro]\n").unwrap().baro, Some(BaroConfig::default()));
    for bad in ["[imu]\nnoise = 1.0\n", "[gnss]\nrate = 5.0\n", "[lidar]\n"] {
        assert!(toml::from_str::<SensorsConfig>(bad).is_err(), "{bad}");
    }
    let text = toml::to_string(&SensorsConfig::outdoor()).unwrap();
    assert_eq!(toml::from_str::<SensorsConfig>(&text).unwrap(), SensorsConfig::outdoor());
}

#[test]
fn stream_helper_matches_the_sensor_streams() {
    use rand::RngExt;
    // The turn-on accel bias x is the first normal of the IMU stream.
    let imu = ImuConfig { accel_bias_sigma_m_s2: 1.0, ..ImuConfig::noiseless() };
    let sensors = Sensors::new(&SensorsConfig { imu, ..SensorsConfig::default() }, 200.0).unwrap();
    let first: f64 = quad_dynamics::sensors::rng(77, streams::IMU).sample(rand_distr::StandardNormal);
    assert_eq!(sensors.start(77).accel_bias().x, first);
    let ids = [streams::IMU, streams::MOCAP, streams::GNSS, streams::BARO, streams::TURBULENCE];
    let draws: Vec<u64> = ids.iter().map(|&s| quad_dynamics::sensors::rng(77, s).random()).collect();
    for i in 0..ids.len() {
        for j in i + 1..ids.len() {
            assert_ne!(draws[i], draws[j]);
        }
    }
}
