//! Sensor faults (#25): occlusions and outages remove exactly the fixes in their windows and
//! nothing else, dropped and glitched fixes come at the configured rates, a glitch moves a fix by
//! exactly its distance, a GNSS jump by its offset, and bad fault settings are named.

use nalgebra::Vector3;
use quad_dynamics::sensors::{
    FaultWindow, GnssConfig, GnssJump, Measurement, MocapConfig, SensorFaults, Sensors, SensorsConfig,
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
