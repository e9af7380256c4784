//! Sensor faults in a flight (#25): a motion-capture occlusion lets the filter's position
//! uncertainty grow until the health bound trips and recover after it, the innovation gate
//! refuses glitched fixes (and almost nothing else: the chi-square tail), and faults without the
//! EKF are refused by name.

mod common;

use estimator::EkfConfig;
use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind};
use flight::trajectory::{Path, TrajectoryConfig};
use flight::{EstimationErrors, fly_in};
use quad_dynamics::sensors::{FaultWindow, SensorFaults, SensorsConfig};
use quad_dynamics::{SimOptions, Vehicle};

/// se3-realistic on the circle at 200 Hz, indoor sensors, the EKF matched and changed by `ekf`.
fn fly(faults: SensorFaults, ekf: impl Fn(&mut EkfConfig), seed: u64) -> EstimationErrors {
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let mut ekf_cfg = EkfConfig::matched(&SensorsConfig::indoor(), vehicle.gravity);
    ekf(&mut ekf_cfg);
    let cfg =
        ConditionsConfig { estimator: EstimatorKind::Ekf, ekf: Some(ekf_cfg), faults, ..Default::default() };
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let se3 = common::bundled("se3-realistic", &vehicle, opts.tick_hz);
    let flight =
        fly_in(&se3, &vehicle, &Path::new(&common::circle()).unwrap(), &opts, &conditions, seed).unwrap();
    assert!(flight.crash.is_none(), "{:?}", flight.crash);
    flight.estimation.unwrap()
}

#[test]
fn an_occlusion_grows_the_uncertainty_past_the_bound_and_the_filter_recovers() {
    let occlusion = SensorFaults {
        mocap_occlusions: vec![FaultWindow { start_s: 3.0, duration_s: 2.0 }],
        ..SensorFaults::default()
    };
    let clean = fly(SensorFaults::default(), |c| c.max_position_sigma_m = Some(0.01), 1);
    let e = fly(occlusion, |c| c.max_position_sigma_m = Some(0.01), 1);
    println!("clean: {clean:?}\noccluded: {e:?}");
    // Indoors with fixes the filter is sure to millimetres and always healthy.
    assert!(clean.position_sigma_max_m < 0.01 && clean.unhealthy_s == 0.0, "{clean:?}");
    assert_eq!(e.faults.mocap_occluded, 200, "2 s of 100 Hz fixes");
    // Dead reckoning on the IMU: the uncertainty passes 1 cm inside the window ...
    let first = e.first_unhealthy_s.expect("the bound trips");
    assert!(first > 3.0 && first < 5.0, "{e:?}");
    // ... and the first fix after it brings it back: unhealthy only inside the window.
    assert!(e.unhealthy_s > 0.0 && e.unhealthy_s <= 5.0 - first + 0.01, "{e:?}");
    assert!(e.position_max_m > clean.position_max_m, "{e:?}");
}

#[test]
fn the_gate_refuses_the_glitches_and_almost_nothing_else() {
    let glitches =
        SensorFaults { mocap_glitch_probability: 0.05, mocap_glitch_m: 0.05, ..SensorFaults::default() };
    let gated = fly(glitches.clone(), |c| c.innovation_gate_probability = Some(0.9999), 2);
    let open = fly(glitches, |_| {}, 2);
    println!("gated: {gated:?}\nopen: {open:?}");
    let g = gated.faults.mocap_glitched;
    assert!(g > 20, "{gated:?}");
    // Every 5 cm glitch is a normalised innovation far beyond the gate (sigma 3.5 mm); of the
    // other fixes the gate refuses 1e-4 on average (well under 5 of about 800 here).
    assert!(gated.fixes_refused >= g && gated.fixes_refused - g < 5, "{gated:?}");
    // Without the gate the glitches are applied and pull the estimate off.
    assert_eq!(open.fixes_refused, 0);
    assert!(open.position_rms_m > 1.5 * gated.position_rms_m, "{open:?} against {gated:?}");
}

#[test]
fn faults_without_the_filter_are_refused_by_name() {
    let cfg = ConditionsConfig {
        faults: SensorFaults { mocap_drop_probability: 0.1, ..SensorFaults::default() },
        ..Default::default()
    };
    let e = Conditions::new(cfg, &SimOptions::default(), &Vehicle::paper()).unwrap_err().to_string();
    assert!(e.contains("conditions.faults") && e.contains("ekf"), "{e}");
    // And a bad fault names its field.
    let cfg = ConditionsConfig {
        estimator: EstimatorKind::Ekf,
        faults: SensorFaults { mocap_glitch_probability: -0.1, ..SensorFaults::default() },
        ..Default::default()
    };
    let e = Conditions::new(cfg, &SimOptions::default(), &Vehicle::paper()).unwrap_err().to_string();
    assert!(e.contains("faults.mocap_glitch_probability") && e.contains("[0, 1]"), "{e}");
}

/// se3-realistic hovering 20 s at 1 m indoors, motion capture lost for good at 2 s, with or
/// without the failsafe.
fn lost_fix(failsafe: Option<flight::conditions::FailsafeConfig>, seed: u64) -> flight::Flight {
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let faults = SensorFaults {
        mocap_occlusions: vec![FaultWindow { start_s: 2.0, duration_s: 1e3 }],
        ..SensorFaults::default()
    };
    let cfg = ConditionsConfig { estimator: EstimatorKind::Ekf, faults, failsafe, ..Default::default() };
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let se3 = common::bundled("se3-realistic", &vehicle, opts.tick_hz);
    let hover = TrajectoryConfig::Hover { position_m: [0.0, 0.0, 1.0], duration_s: 20.0 };
    fly_in(&se3, &vehicle, &Path::new(&hover).unwrap(), &opts, &conditions, seed).unwrap()
}

#[test]
fn with_the_failsafe_a_lost_position_fix_is_a_landing() {
    let fs = flight::conditions::FailsafeConfig::default();
    for seed in [1, 2, 3] {
        let f = lost_fix(Some(fs.clone()), seed);
        let e = f.estimation.unwrap();
        let (t0, t1) = (f.failsafe_s.expect("the failsafe takes over"), f.landed_s.expect("and lands"));
        println!(
            "seed {seed}: failsafe at {t0:.2} s, landed at {t1:.2} s, sigma max {:.3} m",
            e.position_sigma_max_m
        );
        assert!(f.crash.is_none(), "{:?}", f.crash);
        // The bound (5 cm) trips some time after the fixes stop, never before.
        assert!(t0 > 2.0 && t0 < 10.0, "{t0}");
        // It descends 1 m at about 0.5 m/s (the vertical velocity is dead-reckoned too).
        assert!(t1 - t0 > 1.2 && t1 - t0 < 4.0, "{t0} -> {t1}");
        let s = f.record.samples.iter().find(|s| s.t == t1).unwrap();
        let (vz, roll, pitch) = (s.state[3 + 2], s.state[6], s.state[7]);
        assert!(
            vz.abs() < fs.max_touchdown_speed_m_s && roll.abs() < 0.1 && pitch.abs() < 0.1,
            "{:?}",
            s.state
        );
    }
    // The failsafe is off unless asked for: without it the same flight flies on on dead
    // reckoning until the estimate is metres off and the vehicle with it (14 s, 5 m off).
    let without = lost_fix(None, 1);
    assert!(without.failsafe_s.is_none() && without.landed_s.is_none());
    let e = without.estimation.unwrap();
    println!("without: crash {:?}, estimate position max {:.3} m", without.crash, e.position_max_m);
    assert!(without.crash.is_some(), "{:?}", without.crash);
}

#[test]
fn the_gate_refuses_clean_fixes_at_the_rate_of_its_chi_square_tail() {
    // Hovering 100 s indoors (10,001 motion-capture fixes a flight), the gate at p = 0.99: a
    // consistent filter refuses 1 % of the clean fixes, within the binomial spread.
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let mut ekf = EkfConfig::matched(&SensorsConfig::indoor(), vehicle.gravity);
    ekf.innovation_gate_probability = Some(0.99);
    let cfg = ConditionsConfig { estimator: EstimatorKind::Ekf, ekf: Some(ekf), ..Default::default() };
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let se3 = common::bundled("se3-realistic", &vehicle, opts.tick_hz);
    let hover =
        Path::new(&TrajectoryConfig::Hover { position_m: [0.0, 0.0, 1.0], duration_s: 100.0 }).unwrap();
    let (mut refused, mut total) = (0usize, 0usize);
    for seed in [1, 2, 3] {
        let e = fly_in(&se3, &vehicle, &hover, &opts, &conditions, seed).unwrap().estimation.unwrap();
        refused += e.fixes_refused;
        total += e.fixes_applied + e.fixes_refused;
    }
    let (n, p) = (total as f64, 0.01);
    println!("refused {refused} of {total}");
    assert!(
        (refused as f64 - n * p).abs() < 4.0 * (n * p * (1.0 - p)).sqrt(),
        "refused {refused} of {total}"
    );
}

#[test]
fn the_failsafe_arms_at_the_first_healthy_tick_and_owns_the_health_bound() {
    // No fix for the first 0.5 s: the filter's prior (1 m per axis) is above any bound, but that
    // is no lost fix: the failsafe arms with the first healthy tick and never takes over.
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let faults = SensorFaults {
        mocap_occlusions: vec![FaultWindow { start_s: 0.0, duration_s: 0.5 }],
        ..SensorFaults::default()
    };
    let failsafe = Some(flight::conditions::FailsafeConfig::default());
    let cfg = ConditionsConfig {
        estimator: EstimatorKind::Ekf,
        faults,
        failsafe: failsafe.clone(),
        ..Default::default()
    };
    let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
    let se3 = common::bundled("se3-realistic", &vehicle, opts.tick_hz);
    let f = fly_in(&se3, &vehicle, &Path::new(&common::circle()).unwrap(), &opts, &conditions, 1).unwrap();
    assert!(f.failsafe_s.is_none() && f.crash.is_none(), "{:?} {:?}", f.failsafe_s, f.crash);
    assert!(f.estimation.unwrap().first_unhealthy_s == Some(0.0));
    // A health bound of the filter's own that differs from the failsafe's is refused by name.
    let mut ekf = EkfConfig::matched(&SensorsConfig::indoor(), vehicle.gravity);
    ekf.max_position_sigma_m = Some(0.2);
    let cfg =
        ConditionsConfig { estimator: EstimatorKind::Ekf, ekf: Some(ekf), failsafe, ..Default::default() };
    let e = Conditions::new(cfg, &opts, &vehicle).unwrap_err().to_string();
    assert!(e.contains("conditions.ekf.max_position_sigma_m"), "{e}");
}

#[test]
fn a_bias_step_locks_the_gated_filter_out_and_the_gate_timeout_lets_it_back_in() {
    use quad_dynamics::sensors::ImuBiasStep;
    // An accelerometer bias step of 0.5 m/s^2 at 2 s: the predicted position runs off faster than
    // the filter's bias walk lets it follow, every fix after is beyond the gate, and without a
    // timeout the filter never fuses one again.
    let step = ImuBiasStep { start_s: 2.0, gyro_rad_s: [0.0; 3], accel_m_s2: [0.5, -0.5, 0.3] };
    let faults = SensorFaults { imu_bias_steps: vec![step], ..SensorFaults::default() };
    let vehicle = Vehicle::paper();
    let opts = common::sim(200.0);
    let run = |timeout: Option<f64>| {
        let mut ekf = EkfConfig::matched(&SensorsConfig::indoor(), vehicle.gravity);
        ekf.innovation_gate_probability = Some(0.9999);
        ekf.gate_timeout_s = timeout;
        let cfg = ConditionsConfig {
            estimator: EstimatorKind::Ekf,
            ekf: Some(ekf),
            faults: faults.clone(),
            ..Default::default()
        };
        let conditions = Conditions::new(cfg, &opts, &vehicle).unwrap();
        let se3 = common::bundled("se3-realistic", &vehicle, opts.tick_hz);
        fly_in(&se3, &vehicle, &Path::new(&common::circle()).unwrap(), &opts, &conditions, 3).unwrap()
    };
    let locked = run(None);
    let e = locked.estimation.as_ref().unwrap();
    assert!(e.position_max_m > 0.5 && e.fixes_refused > 100 && e.gate_reopened == 0, "{e:?}");
    let back = run(Some(0.2));
    let e = back.estimation.as_ref().unwrap();
    assert!(back.crash.is_none(), "{:?}", back.crash);
    assert!(e.gate_reopened >= 1 && e.position_max_m < 0.1 && e.position_rms_m < 0.02, "{e:?}");
    // A timeout without a gate is refused by name.
    let mut ekf = EkfConfig::matched(&SensorsConfig::indoor(), vehicle.gravity);
    ekf.gate_timeout_s = Some(0.2);
    let err = estimator::Ekf::new(ekf).unwrap_err().to_string();
    assert!(err.contains("gate_timeout_s") && err.contains("innovation_gate_probability"), "{err}");
}
