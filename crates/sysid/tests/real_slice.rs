//! The fit on the NanoBench slice shipped with `flightlog` (take-off and start of a circle).

use sysid::{FitOptions, GRAVITY_M_S2, SignalOptions, Signals, ThrustForm, ThrustMap, identify};

const SLICE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../flightlog/tests/data/nanobench_B2_circle_medium_rep1_lines176-745.csv"
);

#[test]
fn hover_thrust_balances_gravity_on_the_airborne_rows() {
    let text = std::fs::read_to_string(SLICE).unwrap();
    let log = flightlog::read_str(&text, &flightlog::ReadOptions::default()).unwrap();
    let sig = Signals::from_log("slice", &log, &SignalOptions::default()).unwrap();
    assert!(sig.usable_rows() > 300, "{}", sig.usable_rows());
    // The onboard lag found on the slice is within the range the dataset notes (-13..45 ms).
    assert!((-0.02..=0.05).contains(&sig.imu_lag_s), "lag {}", sig.imu_lag_s);
    assert!((-0.02..=0.08).contains(&sig.motor_lag_s), "lag {}", sig.motor_lag_s);
    // Pre-take-off rows give an IMU bias of a few hundredths of g.
    assert!(sig.imu_bias_m_s2.norm() < 1.0, "{}", sig.imu_bias_m_s2);

    let opts = FitOptions { form: ThrustForm::Quadratic, motor_tau_grid_s: vec![0.0], ..Default::default() };
    let id = identify(std::slice::from_ref(&sig), &opts).unwrap();
    let ThrustMap::Quadratic { k_t } = id.model.thrust else { panic!("quadratic expected") };
    let k = &id.thrust_params[0];
    assert!(k.ci95.0 > 0.0 && k.ci95.1 - k.ci95.0 < 0.1 * k_t, "{k}");

    // Mean fitted collective thrust over the airborne rows against the weight.
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..sig.len() {
        if sig.usable[i] {
            sum += sig.pwm[i].iter().map(|u| k_t * (u / 65535.0 * sig.vbat_v[i]).powi(2)).sum::<f64>();
            n += 1;
        }
    }
    let ratio = sum / n as f64 / (0.027 * GRAVITY_M_S2);
    assert!((ratio - 1.0).abs() < 0.05, "mean thrust / weight = {ratio}");
    // The hover point of the fit lies at a plausible command (PWM x V near 0.86 x 3.5 V).
    let x_h = (0.027 * GRAVITY_M_S2 / (4.0 * k_t)).sqrt();
    assert!((2.5..3.6).contains(&x_h), "x_hover {x_h}");
}
