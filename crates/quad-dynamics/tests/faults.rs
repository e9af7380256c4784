//! Sensor faults (#25): occlusions and outages remove exactly the fixes in their windows and
//! nothing else, dropped and glitched fixes come at the configured rates, a glitch moves a fix by
//! exactly its distance, a GNSS jump by its offset, and bad fault settings are named.

use nalgebra::Vector3;
use quad_dynamics::sensors::{
    FaultWindow, GnssConfig, GnssJump, ImuBiasStep, Measurement, MocapConfig, SensorFaults, Sensors,
    SensorsConfig,
};
use quad_dynamics::state::StateVector;

const G: f64 = 9.80665;

fn hover() -> (StateVector, StateVector) {
    let mut x = StateVector::zeros();
    x[2] = 1.0;
    (x, StateVector::zeros())
}

/// Every fix of a `seconds`-long flight at 200 Hz, and the sensor state at the end.
fn fixes(
    sensors: &Sensors,
    seed: u64,
    seconds: f64,
) -> (Vec<Measurement>, quad_dynamics::sensors::SensorState) {
    let (x, x_dot) = hover();
    let mut st = sensors.start(seed);
    let mut out = Vec::new();
    for k in 0..(seconds * 200.0) as usize {
        let t = k as f64 / 200.0;
        sensors.imu(&mut st, t, &x, &x_dot, G);
        sensors.measure(&mut st, t, &x, &mut out);
    }
    (out, st)
}

fn both() -> SensorsConfig {
    SensorsConfig {
        mocap: Some(MocapConfig::default()),
        gnss: Some(GnssConfig::default()),
        ..SensorsConfig::indoor()
    }
}

fn times(ms: &[Measurement], pose: bool) -> Vec<f64> {
    ms.iter()
        .filter_map(|m| match m {
            Measurement::Pose(p) if pose => Some(p.t),
            Measurement::Gnss(g) if !pose => Some(g.t),
            _ => None,
        })
        .collect()
}

#[test]
fn windows_remove_exactly_their_fixes_and_leave_the_others_bit_identical() {
    let clean = Sensors::new(&both(), 200.0).unwrap();
    let faults = SensorFaults {
        mocap_occlusions: vec![FaultWindow { start_s: 2.0, duration_s: 1.0 }],
        gnss_outages: vec![FaultWindow { start_s: 1.0, duration_s: 2.5 }],
        ..SensorFaults::default()
    };
    let faulty = clean.clone().with_faults(&faults).unwrap();
    let (a, _) = fixes(&clean, 7, 5.0);
    let (b, st) = fixes(&faulty, 7, 5.0);
    let kept: Vec<&Measurement> = a
        .iter()
        .filter(|m| match m {
            Measurement::Pose(p) => !(2.0..3.0).contains(&p.t),
            Measurement::Gnss(g) => !(1.0..3.5).contains(&g.t),
            _ => true,
        })
        .collect();
    assert_eq!(b.iter().collect::<Vec<_>>(), kept, "the other fixes are the clean flight's, bit for bit");
    let counts = st.fault_counts();
    assert_eq!((counts.mocap_occluded, counts.gnss_lost), (100, 25), "{counts:?}");
    assert!(times(&b, true).iter().all(|t| !(2.0..3.0).contains(t)));
}

#[test]
fn drops_and_glitches_come_at_their_rates_and_sizes() {
    let sensors = Sensors::new(&SensorsConfig::indoor(), 200.0).unwrap();
    let clean = fixes(&sensors, 3, 60.0).0;
    let faults = SensorFaults {
        mocap_drop_probability: 0.05,
        mocap_glitch_probability: 0.02,
        mocap_glitch_m: 0.03,
        ..SensorFaults::default()
    };
    let (faulty, st) = fixes(&sensors.clone().with_faults(&faults).unwrap(), 3, 60.0);
    let counts = st.fault_counts();
    let n = clean.len() as f64; // 6,000 due fixes
    // Binomial: within 4 standard deviations of the configured rates.
    let within = |k: usize, p: f64| (k as f64 - n * p).abs() < 4.0 * (n * p * (1.0 - p)).sqrt();
    assert!(within(counts.mocap_dropped, 0.05), "{counts:?}");
    // A glitch is drawn for the fixes that were not dropped.
    let kept = n - counts.mocap_dropped as f64;
    assert!(
        (counts.mocap_glitched as f64 - kept * 0.02).abs() < 4.0 * (kept * 0.02 * 0.98).sqrt(),
        "{counts:?}"
    );
    assert_eq!(faulty.len(), clean.len() - counts.mocap_dropped);
    // Every kept fix is the clean one or the clean one moved by exactly 3 cm.
    let mut moved = 0;
    for f in &faulty {
        let Measurement::Pose(p) = f else { unreachable!() };
        let c = clean.iter().find_map(|m| match m {
            Measurement::Pose(q) if q.t == p.t => Some(q),
            _ => None,
        });
        let d = (p.position - c.unwrap().position).norm();
        assert!(d == 0.0 || (d - 0.03).abs() < 1e-12, "{d}");
        moved += usize::from(d > 0.0);
        assert_eq!(p.attitude, c.unwrap().attitude);
    }
    assert_eq!(moved, counts.mocap_glitched);
}

#[test]
fn a_gnss_jump_offsets_its_fixes_by_its_vector() {
    let sensors = Sensors::new(&SensorsConfig::outdoor(), 200.0).unwrap();
    let jump = GnssJump { start_s: 1.0, duration_s: 2.0, offset_m: [3.0, -2.0, 0.5] };
    let faults = SensorFaults { gnss_jumps: vec![jump], ..SensorFaults::default() };
    let (a, _) = fixes(&sensors, 5, 4.0);
    let (b, st) = fixes(&sensors.clone().with_faults(&faults).unwrap(), 5, 4.0);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        match (x, y) {
            (Measurement::Gnss(p), Measurement::Gnss(q)) => {
                let expect =
                    if (1.0..3.0).contains(&p.t) { Vector3::new(3.0, -2.0, 0.5) } else { Vector3::zeros() };
                assert!((q.position - p.position - expect).norm() < 1e-12, "t = {}", p.t);
                assert_eq!(q.velocity, p.velocity);
            }
            _ => assert_eq!(x, y),
        }
    }
    assert_eq!(st.fault_counts().gnss_jumped, 20);
}

#[test]
fn bad_faults_name_the_field_and_the_range() {
    let faults = SensorFaults {
        mocap_occlusions: vec![FaultWindow { start_s: -1.0, duration_s: 0.0 }],
        mocap_drop_probability: 1.5,
        mocap_glitch_m: f64::NAN,
        gnss_jumps: vec![GnssJump { start_s: 1.0, duration_s: 1.0, offset_m: [f64::INFINITY, 0.0, 0.0] }],
        ..SensorFaults::default()
    };
    let e =
        Sensors::new(&SensorsConfig::indoor(), 200.0).unwrap().with_faults(&faults).unwrap_err().to_string();
    for needle in [
        "faults.mocap_occlusions[0].start_s",
        "faults.mocap_occlusions[0].duration_s",
        "faults.mocap_drop_probability",
        "[0, 1]",
        "faults.mocap_glitch_m",
        "faults.gnss_jumps[0].offset_m[0]",
    ] {
        assert!(e.contains(needle), "{needle} not in {e}");
    }
    // TOML: every field optional, unknown keys refused.
    let f: SensorFaults = toml::from_str("mocap_drop_probability = 0.1\ngnss_jumps = [{ start_s = 1.0, duration_s = 2.0, offset_m = [1.0, 0.0, 0.0] }]").unwrap();
    assert_eq!(f.gnss_jumps[0].duration_s, 2.0);
    assert!(
        toml::from_str::<SensorFaults>(
            "gnss_jumps = [{ start_s = 1.0, duration_s = 2.0, offset = [1.0, 0.0, 0.0] }]"
        )
        .is_err()
    );
    assert!(toml::from_str::<SensorFaults>("mocap_drop = 0.1").is_err());
}

/// An IMU without noise or biases: only the faults change its readings.
fn ideal_imu() -> Sensors {
    let mut cfg = SensorsConfig::indoor();
    let imu = &mut cfg.imu;
    imu.accel_noise_density_m_s2_per_sqrt_hz = 0.0;
    imu.gyro_noise_density_rad_s_per_sqrt_hz = 0.0;
    imu.accel_bias_sigma_m_s2 = 0.0;
    imu.gyro_bias_sigma_rad_s = 0.0;
    imu.accel_bias_random_walk_m_s3_per_sqrt_hz = 0.0;
    imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz = 0.0;
    Sensors::new(&cfg, 200.0).unwrap()
}

#[test]
fn an_imu_bias_step_adds_its_bias_from_its_start_and_saturation_clips_at_the_range() {
    let step = ImuBiasStep { start_s: 1.0025, gyro_rad_s: [0.02, 0.0, -0.01], accel_m_s2: [0.0, 0.3, 0.0] };
    let sensors = ideal_imu()
        .with_faults(&SensorFaults { imu_bias_steps: vec![step], ..SensorFaults::default() })
        .unwrap();
    let (x, x_dot) = hover();
    let mut st = sensors.start(3);
    let mut reads = vec![];
    for k in 0..400 {
        reads.push(sensors.imu(&mut st, k as f64 / 200.0, &x, &x_dot, G));
    }
    let bias = Vector3::new(0.02, 0.0, -0.01);
    assert_eq!(reads[200].angular_rate, Vector3::zeros(), "t = 1.0: before the step");
    assert_eq!(reads[200].delta.unwrap().angle, Vector3::zeros());
    let after = &reads[201]; // t = 1.005
    assert!((after.angular_rate - bias).norm() < 1e-15);
    assert!((after.specific_force - Vector3::new(0.0, 0.3, G)).norm() < 1e-12);
    // The interval (1.0, 1.005] that straddles the start carries the bias over its half after it.
    assert!((after.delta.unwrap().angle - bias * 0.0025).norm() < 1e-15, "{:?}", after.delta);
    let d = reads[202].delta.unwrap();
    assert!((d.angle - bias * d.dt).norm() < 1e-15);
    assert!((d.velocity - (Vector3::new(0.0, 0.3, G)) * d.dt).norm() < 1e-12, "{d:?}");

    // Saturation: a body spinning at 10 rad/s about x reads the gyro's range, 8.7 rad/s.
    let sensors = ideal_imu()
        .with_faults(&SensorFaults {
            gyro_range_rad_s: 8.7,
            accel_range_m_s2: 5.0,
            ..SensorFaults::default()
        })
        .unwrap();
    let mut st = sensors.start(3);
    let mut spin = x;
    spin[9] = 10.0;
    let mut last = None;
    for k in 0..3 {
        let t = k as f64 / 200.0;
        spin[6] = 10.0 * t; // roll angle of the spin
        last = Some(sensors.imu(&mut st, t, &spin, &x_dot, G));
    }
    let s = last.unwrap();
    assert_eq!(s.angular_rate.x, 8.7);
    assert_eq!(s.specific_force.z, 5.0, "gravity's 9.8 m/s^2 clipped at 5");
    let d = s.delta.unwrap();
    assert!((d.angle.x - 8.7 * d.dt).abs() < 1e-12, "{d:?}");
    assert_eq!(st.fault_counts().imu_saturated, 3);
    // Bad settings are named.
    let bad = SensorFaults {
        gyro_range_rad_s: -1.0,
        imu_bias_steps: vec![ImuBiasStep { start_s: f64::NAN, ..step }],
        ..SensorFaults::default()
    };
    let e = ideal_imu().with_faults(&bad).unwrap_err().to_string();
    assert!(e.contains("faults.gyro_range_rad_s") && e.contains("faults.imu_bias_steps[0].start_s"), "{e}");
}

#[test]
fn a_motor_loss_the_battery_and_a_slow_motor_change_the_plant_as_their_closed_forms_say() {
    use quad_dynamics::vehicle_faults::{BatterySag, MotorLoss, SlowMotor};
    use quad_dynamics::{Plant, Quadcopter, Vehicle, VehicleFaults, Wind};
    let vehicle = Vehicle::paper();
    let g = vehicle.gravity;
    let x = Quadcopter::new(vehicle.clone()).hover_state(Vector3::new(0.0, 0.0, 1.0));
    let hover = [vehicle.hover_speed(); 4];
    let faults = VehicleFaults {
        motor_losses: vec![MotorLoss { motor: 1, start_s: 2.0, effectiveness: 0.6 }],
        slow_motors: vec![SlowMotor { motor: 2, start_s: 1.0, time_constant_factor: 3.0 }],
        battery: Some(BatterySag { start_v: 4.0, end_v: 3.6, duration_s: 10.0 }),
    };
    let plant = Quadcopter::new(vehicle.clone()).with_faults(faults).unwrap();
    let clean = Quadcopter::new(vehicle.clone());
    let d = |p: &Quadcopter, t: f64, u: &[f64; 4]| p.deriv(t, &x, u, &Wind::None);
    // At t = 0 the battery is full and nothing has failed: the plant is the clean one.
    assert_eq!(d(&plant, 0.0, &hover), d(&clean, 0.0, &hover));
    // At 1.5 s the battery reads 3.94 V: thrust (3.94 / 4)^2 of the weight.
    let v = 4.0 - 0.4 * 0.15;
    let az = d(&plant, 1.5, &hover)[5];
    assert!((az - g * ((v / 4.0_f64).powi(2) - 1.0)).abs() < 1e-9, "{az}");
    // From 2 s motor 1 gives 60 %: the thrust (3 + 0.6) / 4 of the battery's, and a torque.
    let v = 4.0 - 0.4 * 0.25;
    let dx = d(&plant, 2.5, &hover);
    let f = (v / 4.0_f64).powi(2);
    assert!((dx[5] - g * (f * 3.6 / 4.0 - 1.0)).abs() < 1e-9, "{}", dx[5]);
    assert!(dx[9].abs() > 1e-3 && dx[10].abs() > 1e-3, "an asymmetric thrust turns the body");
    // A step of the command: motor 2 answers three times slower from 1 s on (the paper's
    // second-order motors at rest: w'' = (w_cmd - w) / tau^2), the others as before.
    let quad_dynamics::MotorModel::SecondOrder { tau_s: tau, .. } = vehicle.motor else {
        panic!("the paper vehicle has second-order motors, not {:?}", vehicle.motor)
    };
    let step = hover.map(|w| w + 10.0);
    let (before, after) = (d(&plant, 0.5, &step), d(&plant, 1.5, &step));
    assert!((before[17] - 10.0 / (tau * tau)).abs() < 1e-6 * before[17]);
    assert!((after[17] - 10.0 / (9.0 * tau * tau)).abs() < 1e-6 * after[17], "{} {}", after[17], tau);
    assert!((after[16] - 10.0 / (tau * tau)).abs() < 1e-6 * after[16]);
    // Bad faults are named.
    let bad = VehicleFaults {
        motor_losses: vec![MotorLoss { motor: 5, start_s: 0.0, effectiveness: 1.5 }],
        battery: Some(BatterySag { start_v: 4.0, end_v: 4.2, duration_s: 10.0 }),
        ..VehicleFaults::default()
    };
    let e = Quadcopter::new(vehicle).with_faults(bad).unwrap_err().to_string();
    for f in ["motor_losses[0].motor", "motor_losses[0].effectiveness", "battery.end_v"] {
        assert!(e.contains(f), "{f}: {e}");
    }
}
