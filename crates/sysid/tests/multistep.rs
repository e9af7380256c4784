//! The learned rotational models on the multi-step loss (`sysid::multistep`): the gradient through
//! the rollout against central differences, learning what the output-error physics cannot, the
//! same bits for the same seed, and options checked together.

use nalgebra::Vector3;
use sysid::models::{Accel, AccelModel, State};
use sysid::multistep::loss_and_gradient;
use sysid::protocol::STEPS;
use sysid::{
    AxisModel, MultiStepConfig, OutputError, OutputErrorOptions, Predictor, Signals, SysIdError, Variant,
    evaluate_protocol, fit_output_error, train_multistep,
};

mod common;
use common::{flown_by, fly, model};

/// A flight of `n` rows with random rotor commands: each motor's differential command a random
/// level of up to `scale` % held for 3-12 rows (seeded), around hover.
fn random_flight(truth: &dyn AccelModel, n: usize, scale: f64, seed: u64, name: &str) -> Signals {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let hover = (0.027 * 9.80665 / 4.0 / 0.0075_f64).sqrt() / 3.9 * 65535.0;
    let (mut level, mut left) = ([0.0; 4], [0usize; 4]);
    let pwm = (0..n)
        .map(|_| {
            std::array::from_fn(|i| {
                if left[i] == 0 {
                    level[i] = rng.random_range(-1.0..1.0) * scale * 0.01;
                    left[i] = rng.random_range(3..=12);
                }
                left[i] -= 1;
                hover * (1.0 + level[i])
            })
        })
        .collect();
    let mut s = fly(truth, pwm);
    s.name = name.to_string();
    s
}

fn axis(gain: f64, damping_1_s: f64, bias_rad_s2: f64, delay_steps: usize) -> AxisModel {
    AxisModel { gain, damping_1_s, bias_rad_s2, delay_steps, rms_rad_s: 0.0 }
}

fn oe() -> OutputError {
    OutputError {
        base: model(),
        axes: [axis(3.0e4, 6.0, 0.2, 3), axis(2.5e4, 8.0, -0.1, 2), axis(400.0, 4.0, 0.05, 4)],
    }
}

/// The output-error model with a torque that saturates, `u0 tanh(u / u0)`: what no per-axis linear
/// model represents.
struct Saturating(OutputError);

impl AccelModel for Saturating {
    fn name(&self) -> &str {
        "saturating"
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        self.0.rotor_thrusts_n(pwm, vbat_v)
    }
    fn motor_time_constant_s(&self) -> f64 {
        self.0.motor_time_constant_s()
    }
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        self.accel_at(state, std::slice::from_ref(thrusts_n), 0)
    }
    fn accel_at(&self, state: &State, thrusts: &[[f64; 4]], row: usize) -> Accel {
        let a = self.0.accel_at(state, thrusts, row);
        let w = state.body_rate_rad_s;
        // The linear part's angular acceleration, squashed, and a quadratic rate damping.
        let sat = a.angular_body_rad_s2.map(|x| 1.5 * (x / 1.5).tanh()) - 5.0 * w.component_mul(&w.abs());
        Accel { linear_world_m_s2: a.linear_world_m_s2, angular_body_rad_s2: sat }
    }
}

fn small(variant: Variant, seed: u64) -> MultiStepConfig {
    MultiStepConfig {
        variant,
        hidden: vec![6],
        history_steps: 4,
        stride: 7,
        max_epochs: 2,
        validation_flights: vec![],
        seed,
        ..MultiStepConfig::default()
    }
}

#[test]
fn the_gradient_through_the_rollout_matches_central_differences() {
    let truth = Saturating(oe());
    let flight = flown_by(&truth, 260, 3.0, 0.0);
    for variant in Variant::ALL {
        let (m, _) = train_multistep(&oe(), std::slice::from_ref(&flight), &small(variant, 1)).unwrap();
        // Weights away from the trained ones, with a non-zero last layer: every path is exercised.
        let p: Vec<f64> =
            m.params().iter().enumerate().map(|(i, v)| v + 0.3 * (1.3 * i as f64).sin()).collect();
        let m = m.with_params(p.clone());
        let (rho, mu) = (0.7, 0.4);
        let (loss, grad) = loss_and_gradient(&m, std::slice::from_ref(&flight), 7, rho, mu);
        assert!(loss.is_finite() && loss > 0.0);
        let scale = grad.iter().map(|g| g.abs()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        for i in 0..p.len() {
            let h = 1e-6 * (1.0 + p[i].abs());
            let at = |d: f64| {
                let mut q = p.clone();
                q[i] += d;
                loss_and_gradient(&m.clone().with_params(q), std::slice::from_ref(&flight), 7, rho, mu).0
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            assert!(
                (fd - grad[i]).abs() <= 1e-6 * scale.max(fd.abs()),
                "{} param {i}: fd {fd} vs {}",
                variant.name(),
                grad[i]
            );
        }
    }
}

#[test]
fn the_hybrid_learns_what_the_output_error_model_cannot() {
    let truth = Saturating(oe());
    let train: Vec<Signals> = [(1, "a"), (2, "b"), (3, "val")]
        .map(|(seed, name)| random_flight(&truth, 800, 2.0, seed, name))
        .into();
    let test = random_flight(&truth, 600, 2.0, 4, "test");
    let fitted = fit_output_error(&model(), &train[..2], &OutputErrorOptions::default()).unwrap();
    let cfg = MultiStepConfig {
        hidden: vec![16],
        history_steps: 4,
        stride: 2,
        max_epochs: 40,
        patience: 10,
        validation_flights: vec!["val".into()],
        optimizer: fracgrad::AnyOptimizer::Adam(
            fracgrad::Adam::new(fracgrad::AdamConfig { lr: 1e-2, ..Default::default() }).unwrap(),
        ),
        ..MultiStepConfig::default()
    };
    let (hybrid, rep) = train_multistep(&fitted, &train, &cfg).unwrap();
    assert!(rep.validation_best < 0.5 * rep.validation_initial, "{rep:?}");
    let rows = evaluate_protocol(&[Predictor::Model(&fitted), Predictor::Model(&hybrid)], &[test]);
    let (oe_err, ms_err) = (rows[0].pooled.at(STEPS), rows[1].pooled.at(STEPS));
    // Body rate and rotation at h = 50, on a flight it was not trained on.
    assert!(ms_err[3] < 0.5 * oe_err[3], "body rate: output-error {oe_err:?}, hybrid-ms {ms_err:?}");
    assert!(ms_err[2] < 0.5 * oe_err[2], "rotation: output-error {oe_err:?}, hybrid-ms {ms_err:?}");
}

#[test]
fn the_same_seed_gives_the_same_bits() {
    let flight = flown_by(&Saturating(oe()), 300, 3.0, 0.0);
    let run =
        |seed| train_multistep(&oe(), std::slice::from_ref(&flight), &small(Variant::Hybrid, seed)).unwrap();
    let ((a, ra), (b, rb), (c, _)) = (run(3), run(3), run(4));
    assert_eq!(a, b);
    // The reports too (NaN validation losses without validation flights: compared as text).
    assert_eq!(format!("{ra:?}"), format!("{rb:?}"));
    assert_ne!(a.params(), c.params());
    let s = State {
        position_m: Vector3::zeros(),
        velocity_m_s: Vector3::zeros(),
        attitude: nalgebra::UnitQuaternion::identity(),
        body_rate_rad_s: Vector3::new(0.1, 0.2, 0.3),
    };
    assert!(a.predict(&s, &[40_000.0; 4], 3.9).angular_body_rad_s2.iter().all(|x| x.is_finite()));
}

#[test]
fn invalid_options_are_reported_together() {
    let flight = flown_by(&Saturating(oe()), 200, 3.0, 0.0);
    let bad = MultiStepConfig {
        history_steps: 0,
        stride: 0,
        rotation_weight: f64::NAN,
        validation_flights: vec!["nowhere".into()],
        ..MultiStepConfig::default()
    };
    match train_multistep(&oe(), std::slice::from_ref(&flight), &bad) {
        Err(SysIdError::InvalidOptions(list)) => {
            let text: Vec<String> = list.iter().map(|e| e.to_string()).collect();
            assert_eq!(list.len(), 4, "{text:?}");
            assert!(text.iter().any(|t| t.contains("history_steps") && t.contains("1..=32")), "{text:?}");
            assert!(text.iter().any(|t| t.contains("nowhere")), "{text:?}");
        }
        other => panic!("expected every invalid option, got {other:?}"),
    }
    let huge = MultiStepConfig {
        max_epochs: 100_000,
        stride: 1,
        validation_flights: vec![],
        ..MultiStepConfig::default()
    };
    assert!(matches!(
        train_multistep(&oe(), std::slice::from_ref(&flight), &huge),
        Err(SysIdError::InvalidOption { field: "max_epochs", .. })
    ));
}
