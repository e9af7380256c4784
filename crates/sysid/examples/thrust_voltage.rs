//! Does the thrust follow `PWM x V` (the identification's `x`) or the PWM alone? Prints each
//! flight's battery voltage, then fits the identification twice on the training flights, once
//! with the logged voltage and once with it replaced by a constant 3.7 V (so `x` is proportional
//! to the PWM), and evaluates both on the held-out flights (docs/identification.md, "Hybrid
//! model").
//!
//! `cargo run --release -p sysid --example thrust_voltage -- [DATA_DIR]` (default
//! the repository's data/nanobench).

use sysid::{AttitudeMode, FitOptions, Signals, TEST_FLIGHTS, TRAIN_FLIGHTS, evaluate, identify, table};
mod common;

/// Every flight of `names` from `dir`; a file that does not read stops the example.
fn load(dir: &std::path::Path, names: &[&str]) -> Vec<Signals> {
    common::load_signals(dir, names).unwrap()
}

fn main() {
    let dir = std::env::args().nth(1).map_or_else(common::default_dir, std::path::PathBuf::from);
    let (train, test) = (load(&dir, &TRAIN_FLIGHTS), load(&dir, &TEST_FLIGHTS));
    for s in train.iter().chain(&test) {
        let v: Vec<f64> = s.vbat_v.iter().zip(&s.evaluable).filter(|(_, e)| **e).map(|(v, _)| *v).collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        println!(
            "{:<24} mean vbat {:.3} V (min {:.3}, max {:.3})",
            s.name,
            mean,
            v.iter().cloned().fold(9.0, f64::min),
            v.iter().cloned().fold(0.0, f64::max)
        );
    }
    let h = [0.01, 0.1, 0.5];
    let id = identify(&train, &FitOptions::default()).unwrap();
    let flat = |sigs: &[Signals], v: f64| -> Vec<Signals> {
        sigs.iter()
            .cloned()
            .map(|mut s| {
                s.vbat_v.iter_mut().for_each(|x| *x = v);
                s
            })
            .collect()
    };
    let (tr2, te2) = (flat(&train, 3.7), flat(&test, 3.7));
    let id2 = identify(&tr2, &FitOptions::default()).unwrap();
    let mut m1 = evaluate(&id.model, &test, &h, AttitudeMode::Measured);
    m1.model = "x = PWM V".into();
    let mut m2 = evaluate(&id2.model, &te2, &h, AttitudeMode::Measured);
    m2.model = "x = PWM 3.7 V (no V)".into();
    println!("CV thrust: PWM V {:?}\n           PWM   {:?}", id.form_cv_rmse_n, id2.form_cv_rmse_n);
    print!("{}", table(&[m1, m2]));
    for (a, b) in test.iter().zip(&te2) {
        let x = evaluate(&id.model, std::slice::from_ref(a), &h, AttitudeMode::Measured);
        let y = evaluate(&id2.model, std::slice::from_ref(b), &h, AttitudeMode::Measured);
        println!("{:<24} lin {:.3} (PWM V) {:.3} (PWM)", a.name, x.lin_rmse_m_s2, y.lin_rmse_m_s2);
    }
}
