//! Configs: defaults, serde (unknown keys refused, every field optional), validation naming every
//! bad field with its range, the sensor-matched config, and the innovation gate.

use estimator::{Correction, Ekf, EkfConfig, Estimator, EstimatorError, InitialBelief};
use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::sensors::{BaroFix, ImuSample, Measurement, PoseFix, SensorsConfig};

#[test]
fn bad_configs_name_every_field_and_range() {
    let cfg = EkfConfig {
        accel_noise_density_m_s2_per_sqrt_hz: -1.0,
        gyro_bias_random_walk_rad_s2_per_sqrt_hz: f64::NAN,
        init_position_sigma_m: 0.0,
        init_gyro_bias_sigma_rad_s: -0.1,
        mocap_attitude_sigma_rad: f64::INFINITY,
        baro_sigma_m: 0.0,
        gravity_m_s2: -9.81,
        innovation_gate_probability: Some(1.0),
        ..EkfConfig::default()
    };
    let err = Ekf::new(cfg).unwrap_err();
    let EstimatorError::InvalidParams(fields) = &err;
    let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "accel_noise_density_m_s2_per_sqrt_hz",
            "gyro_bias_random_walk_rad_s2_per_sqrt_hz",
            "init_position_sigma_m",
            "init_gyro_bias_sigma_rad_s",
            "mocap_attitude_sigma_rad",
            "baro_sigma_m",
            "gravity_m_s2",
            "innovation_gate_probability",
        ]
    );
    let text = err.to_string();
    println!("{text}");
    assert!(
        text.contains(
            "`accel_noise_density_m_s2_per_sqrt_hz` = -1 is invalid: expected a finite number >= 0"
        )
    );
    assert!(text.contains("`init_position_sigma_m` = 0 is invalid: expected a finite number > 0"));
    assert!(text.contains("`innovation_gate_probability` = 1 is invalid: expected a probability in (0, 1)"));
    assert!(Ekf::try_from(EkfConfig::default()).is_ok());
}

#[test]
fn serde_defaults_and_unknown_keys() {
    let c: EkfConfig =
        toml::from_str("mocap_position_sigma_m = 0.001\ninnovation_gate_probability = 0.999").unwrap();
    assert_eq!(c.mocap_position_sigma_m, 0.001);
    assert_eq!(c.innovation_gate_probability, Some(0.999));
    assert_eq!(c.gnss_position_sigma_m, EkfConfig::default().gnss_position_sigma_m);
    let empty: EkfConfig = toml::from_str("").unwrap();
    assert_eq!(empty, EkfConfig::default());
    let e = toml::from_str::<EkfConfig>("mocap_sigma = 0.001").unwrap_err().to_string();
    assert!(e.contains("unknown field") && e.contains("mocap_sigma"), "{e}");
    let round: EkfConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(round, c);
}

#[test]
fn matched_config_takes_the_sensor_noises() {
    let mut s = SensorsConfig::outdoor();
    s.imu.gyro_noise_density_rad_s_per_sqrt_hz = 1e-3;
    s.gnss.as_mut().unwrap().position_sigma_m = 2.0;
    s.baro.as_mut().unwrap().sigma_m = 0.5;
    let c = EkfConfig::matched(&s, 9.8);
    assert_eq!(c.gyro_noise_density_rad_s_per_sqrt_hz, 1e-3);
    assert_eq!(c.gnss_position_sigma_m, 2.0);
    assert_eq!(c.baro_sigma_m, 0.5);
    assert_eq!(c.gravity_m_s2, 9.8);
    assert_eq!(c.init_gyro_bias_sigma_rad_s, s.imu.gyro_bias_sigma_rad_s);
    // The defaults are the indoor sensors' figures.
    let d = EkfConfig::default();
    assert_eq!(EkfConfig::matched(&SensorsConfig::indoor(), d.gravity_m_s2), d);
    assert!(Ekf::new(EkfConfig::matched(&SensorsConfig::noiseless_imu_only(), 9.81)).is_ok());
}

fn hover(t: f64) -> ImuSample {
    ImuSample { t, specific_force: Vector3::new(0.0, 0.0, 9.81), angular_rate: Vector3::zeros(), delta: None }
}

#[test]
fn gate_rejects_outliers_and_bad_fixes_are_unusable() {
    let ekf =
        Ekf::new(EkfConfig { innovation_gate_probability: Some(0.9999), ..EkfConfig::default() }).unwrap();
    // Exact chi2_0.9999(6) = 27.856; Wilson–Hilferty is within 2 % in this tail.
    assert!((ekf.gate_threshold(6) / 27.856 - 1.0).abs() < 0.02, "{}", ekf.gate_threshold(6));
    let mut st = ekf.init(&InitialBelief::at_rest(0.0, Vector3::new(0.0, 0.0, 1.0), 0.0));
    let fix = |t: f64, dz: f64| {
        Measurement::Pose(PoseFix {
            t,
            position: Vector3::new(0.0, 0.0, 1.0 + dz),
            attitude: UnitQuaternion::identity(),
        })
    };
    for k in 0..200 {
        let t = k as f64 * 0.005;
        ekf.predict(&mut st, &hover(t));
        assert!(ekf.correct(&mut st, &fix(t, 0.0)).is_accepted());
    }
    let before = st.clone();
    match ekf.correct(&mut st, &fix(1.0, 0.5)) {
        Correction::Rejected { nis, dim: 6, threshold } => assert!(nis > threshold),
        other => panic!("{other:?}"),
    }
    assert_eq!(st, before, "a rejected fix changes nothing");
    let nan = Measurement::Baro(BaroFix { t: 1.0, altitude: f64::NAN });
    assert_eq!(ekf.correct(&mut st, &nan), Correction::Unusable { dim: 1 });
    assert_eq!(st, before);
    // Without a gate the same outlier is applied.
    let open = Ekf::new(EkfConfig::default()).unwrap();
    let mut st2 = before.clone();
    assert!(matches!(open.correct(&mut st2, &fix(1.0, 0.5)), Correction::Accepted { dim: 6, .. }));
}

#[test]
fn predict_holds_the_previous_sample() {
    let ekf = Ekf::new(EkfConfig::default()).unwrap();
    let mut st = ekf.init(&InitialBelief::at_rest(0.0, Vector3::zeros(), 0.0));
    let up = |t: f64, a: f64| ImuSample {
        t,
        specific_force: Vector3::new(0.0, 0.0, 9.81 + a),
        angular_rate: Vector3::zeros(),
        delta: None,
    };
    ekf.predict(&mut st, &up(0.0, 1.0)); // first call: time only
    assert_eq!(ekf.estimate(&st).velocity, Vector3::zeros());
    ekf.predict(&mut st, &up(0.1, 5.0)); // integrates [0, 0.1) with the held 1 m/s^2
    assert!((ekf.estimate(&st).velocity.z - 0.1).abs() < 1e-12);
    ekf.predict(&mut st, &up(0.1, 7.0)); // same time: replaces the held sample only
    ekf.predict(&mut st, &up(0.2, 0.0)); // integrates [0.1, 0.2) with 7 m/s^2
    assert!((ekf.estimate(&st).velocity.z - 0.8).abs() < 1e-12);
    assert_eq!(ekf.estimate(&st).t, 0.2);
    let x = ekf.estimate(&st).to_state_vector();
    assert!((x[5] - 0.8).abs() < 1e-12 && x.rows(12, 8).iter().all(|v| *v == 0.0));
}
