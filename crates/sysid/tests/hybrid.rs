//! The hybrid model on synthetic flights: it learns a term the physics lacks, its training is
//! deterministic, and its options are validated.

use fracgrad::{Adam, AdamConfig, AnyOptimizer};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sysid::{
    AccelModel, AttitudeMode, HybridConfig, Identified, RotationalCoefficients, Signals, State, SysIdError,
    ThrustMap, evaluate, train_hybrid,
};

/// A symmetric uniform sample in [-1, 1) from the project's seeded generator.
fn sym(rng: &mut ChaCha8Rng) -> f64 {
    rng.random_range(-1.0..1.0)
}

fn physics() -> Identified {
    Identified {
        mass_kg: 0.027,
        thrust: ThrustMap::Quadratic { k_t: 0.0075 },
        drag_h_kg_s: 0.01,
        drag_z_kg_s: 0.0,
        motor_tau_s: 0.0,
        motor_order: 1,
        arm_length_m: 0.046,
        rotational: RotationalCoefficients {
            gain: Vector3::new(5e3, 5e3, 100.0),
            gyro: Vector3::zeros(),
            bias_rad_s2: Vector3::zeros(),
        },
        pwm_full: 65535.0,
    }
}

/// The terms the physics lacks: a quadratic body-x drag, a thrust loss that grows with the
/// climb rate, and a roll damping (body frame).
fn missing(s: &State, total_thrust_n: f64) -> (Vector3<f64>, Vector3<f64>) {
    let vb = s.attitude.inverse_transform_vector(&s.velocity_m_s);
    let lin = Vector3::new(-1.5 * vb.x * vb.x.abs(), 0.0, -3.0 * total_thrust_n * vb.z);
    let ang = Vector3::new(-4.0 * s.body_rate_rad_s.x, 0.0, 0.0);
    (lin, ang)
}

/// A flight of `n` rows with random commands, attitudes, velocities and rates; the measured
/// accelerations are the physics plus [`missing`] plus a little noise.
fn flight(name: &str, n: usize, seed: u64) -> Signals {
    let model = physics();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = Signals::synthetic_empty(name, 0.01, n);
    for k in 0..n {
        let pwm: [f64; 4] = std::array::from_fn(|_| 50_000.0 + 6000.0 * sym(&mut rng));
        let v = 3.5 + 0.2 * sym(&mut rng);
        let q =
            UnitQuaternion::from_euler_angles(0.3 * sym(&mut rng), 0.3 * sym(&mut rng), 3.0 * sym(&mut rng));
        let st = State {
            position_m: Vector3::zeros(),
            velocity_m_s: Vector3::new(sym(&mut rng), sym(&mut rng), 0.5 * sym(&mut rng)),
            attitude: q,
            body_rate_rad_s: Vector3::new(sym(&mut rng), sym(&mut rng), sym(&mut rng)),
        };
        let a = model.predict(&st, &pwm, v);
        let total: f64 = model.rotor_thrusts_n(&pwm, v).iter().sum();
        let (ml, ma) = missing(&st, total);
        s.pwm[k] = pwm;
        s.vbat_v[k] = v;
        s.attitude[k] = q;
        s.velocity_m_s[k] = st.velocity_m_s;
        s.body_rate_rad_s[k] = st.body_rate_rad_s;
        s.accel_world_m_s2[k] =
            a.linear_world_m_s2 + q * ml + Vector3::new(sym(&mut rng), sym(&mut rng), sym(&mut rng)) * 0.02;
        s.ang_accel_rad_s2[k] =
            a.angular_body_rad_s2 + ma + Vector3::new(sym(&mut rng), sym(&mut rng), sym(&mut rng)) * 0.1;
    }
    s
}

fn train_set() -> Vec<Signals> {
    vec![flight("a", 1500, 1), flight("b", 1500, 2), flight("val", 500, 3)]
}

fn config() -> HybridConfig {
    let adam = AdamConfig { lr: 3e-3, weight_decay: 1e-5, decoupled: true, ..AdamConfig::default() };
    HybridConfig {
        hidden: vec![16, 16],
        optimizer: AnyOptimizer::Adam(Adam::new(adam).unwrap()),
        batch: 64,
        max_epochs: 400,
        patience: 40,
        validation_flights: vec!["val".into()],
        seed: 3,
        ..HybridConfig::default()
    }
}

#[test]
fn learns_the_missing_terms_on_a_held_out_flight() {
    let test = [flight("test", 600, 9)];
    let (h, rep) = train_hybrid(&physics(), &train_set(), &config()).unwrap();
    assert_eq!((rep.fit_rows, rep.validation_rows), (3000, 500));
    assert_eq!(rep.history.len(), rep.epochs);
    let p = evaluate(&physics(), &test, &[0.1], AttitudeMode::Measured);
    let m = evaluate(&h, &test, &[0.1], AttitudeMode::Measured);
    assert!(p.lin_rmse_m_s2 > 0.5 && p.ang_rmse_rad_s2 > 1.5, "{p:?}");
    assert!(
        m.lin_rmse_m_s2 < 0.2 * p.lin_rmse_m_s2,
        "lin {} vs physics {}",
        m.lin_rmse_m_s2,
        p.lin_rmse_m_s2
    );
    assert!(
        m.ang_rmse_rad_s2 < 0.2 * p.ang_rmse_rad_s2,
        "ang {} vs physics {}",
        m.ang_rmse_rad_s2,
        p.ang_rmse_rad_s2
    );
    // The validation report agrees: the hybrid is far below the physics there too.
    assert!(rep.validation_hybrid.lin_m_s2 < 0.2 * rep.validation_physics.lin_m_s2, "{rep:?}");
    // The hybrid's thrusts are the physics' thrusts.
    assert_eq!(h.rotor_thrusts_n(&[40_000.0; 4], 3.7), physics().rotor_thrusts_n(&[40_000.0; 4], 3.7));
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let data = train_set();
    let cfg = HybridConfig { max_epochs: 5, ..config() };
    let (a, ra) = train_hybrid(&physics(), &data, &cfg).unwrap();
    let (b, rb) = train_hybrid(&physics(), &data, &cfg).unwrap();
    let bits = |h: &sysid::Hybrid| h.params().iter().map(|p| p.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(ra, rb);
    let (c, _) = train_hybrid(&physics(), &data, &HybridConfig { seed: 4, ..cfg }).unwrap();
    assert_ne!(bits(&a), bits(&c));
}

#[test]
fn options_are_validated_before_any_work() {
    let data = train_set();
    let bad = HybridConfig { batch: 0, patience: 0, hidden: vec![8, 0], ..config() };
    match train_hybrid(&physics(), &data, &bad) {
        Err(SysIdError::InvalidOptions(list)) => {
            let text: Vec<String> = list.iter().map(|e| e.to_string()).collect();
            assert_eq!(list.len(), 3, "{text:?}");
            for field in ["`batch`", "`patience`", "`hidden`"] {
                assert!(text.iter().any(|t| t.contains(field)), "{field} not in {text:?}");
            }
        }
        other => panic!("{other:?}"),
    }
    let unknown = HybridConfig { validation_flights: vec!["nope".into()], ..config() };
    match train_hybrid(&physics(), &data, &unknown) {
        Err(SysIdError::InvalidOption { field: "validation_flights", value, .. }) => {
            assert_eq!(value, "nope")
        }
        other => panic!("{other:?}"),
    }
    let all = HybridConfig { validation_flights: vec!["a".into(), "b".into(), "val".into()], ..config() };
    assert!(matches!(train_hybrid(&physics(), &data, &all), Err(SysIdError::TooFewRows { rows: 0, .. })));
    let huge = HybridConfig { hidden: vec![256; 8], max_epochs: 100_000, ..config() };
    match train_hybrid(&physics(), &data, &huge) {
        Err(SysIdError::InvalidOption { field: "max_epochs", .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn without_validation_flights_the_last_weights_are_kept() {
    let cfg = HybridConfig { validation_flights: vec![], max_epochs: 3, ..config() };
    let (_, rep) = train_hybrid(&physics(), &train_set(), &cfg).unwrap();
    assert_eq!((rep.epochs, rep.best_epoch, rep.validation_rows), (3, 3, 0));
    assert_eq!(rep.stop, sysid::HybridStop::MaxEpochs);
    assert!(rep.history.iter().all(|e| e.validation.is_nan() && e.train.is_finite()));
}
