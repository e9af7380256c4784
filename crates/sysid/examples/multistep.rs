//! Trains the learned rotational models on the protocol's multi-step loss
//! ([`sysid::train_multistep`]) and scores them by the protocol on the held-out flights.
//!
//! `cargo run --release -p sysid --example multistep -- [DATA_DIR] [--seeds N] [--variant NAME]
//! [--hidden 32,32] [--history H] [--lr LR] [--epochs N] [--stride S] [--rho RHO] [--mu MU]`
//! (default: the repository's data/nanobench, 1 seed, every variant): prints the training reports
//! and the protocol's table of naive, physics-zero-rate, output-error and each learned model;
//! the design's choices were made on the validation flights' loss (printed), not on the test
//! flights.

use std::time::Instant;

use fracgrad::{Adam, AdamConfig, AnyOptimizer};
use sysid::{
    MultiStepConfig, OutputErrorOptions, Predictor, Signals, TEST_FLIGHTS, TRAIN_FLIGHTS, Variant,
    evaluate_protocol, fit_output_error, identify,
};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

mod common;

fn load(dir: &str, names: &[&str]) -> Res<Vec<Signals>> {
    Ok(common::load_signals(std::path::Path::new(dir), names)?)
}

fn main() -> Res<()> {
    let mut dir = common::default_dir().display().to_string();
    let mut seeds = 1u64;
    let mut variants: Vec<Variant> = Variant::ALL.to_vec();
    let mut cfg = MultiStepConfig::default();
    let mut lr = 1e-3;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut val = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--seeds" => seeds = val()?.parse()?,
            "--variant" => {
                let v = val()?;
                variants = Variant::ALL.into_iter().filter(|x| x.name() == v).collect();
            }
            "--hidden" => cfg.hidden = val()?.split(',').map(|w| w.parse()).collect::<Result<_, _>>()?,
            "--history" => cfg.history_steps = val()?.parse()?,
            "--lr" => lr = val()?.parse()?,
            "--epochs" => cfg.max_epochs = val()?.parse()?,
            "--stride" => cfg.stride = val()?.parse()?,
            "--rho" => cfg.rotation_weight = val()?.parse()?,
            "--mu" => cfg.physics_weight = val()?.parse()?,
            "--batch" => cfg.batch = val()?.parse()?,
            "--patience" => cfg.patience = val()?.parse()?,
            _ if !a.starts_with("--") => dir = a,
            _ => return Err(format!("unknown option {a}").into()),
        }
    }
    cfg.optimizer = AnyOptimizer::Adam(Adam::new(AdamConfig { lr, ..AdamConfig::default() })?);
    let train = load(&dir, &TRAIN_FLIGHTS)?;
    let test = load(&dir, &TEST_FLIGHTS)?;
    let id = identify(&train, &sysid::FitOptions::default())?;
    let oe = fit_output_error(&id.model, &train, &OutputErrorOptions::default())
        .ok_or("no output-error windows")?;
    let mut models = Vec::new();
    for &variant in &variants {
        for seed in 0..seeds {
            let t = Instant::now();
            let (m, rep) =
                sysid::train_multistep(&oe, &train, &MultiStepConfig { variant, seed, ..cfg.clone() })?;
            println!(
                "{} seed {seed}: {} windows ({} validation), {} params, {} epochs (best {}, {:?}), validation loss {:.4} -> {:.4}, {:.1} s",
                variant.name(),
                rep.fit_windows,
                rep.validation_windows,
                rep.params,
                rep.epochs,
                rep.best_epoch,
                rep.stop,
                rep.validation_initial,
                rep.validation_best,
                t.elapsed().as_secs_f64()
            );
            let hist: Vec<String> =
                rep.history.iter().map(|e| format!("{:.3}/{:.3}", e.train, e.validation)).collect();
            println!("  train/validation per epoch: {}", hist.join(" "));
            models.push(m.with_name(&format!("{} s{seed}", variant.name())));
        }
    }
    let mut predictors = vec![Predictor::Naive, Predictor::ZeroRate(&id.model), Predictor::Model(&oe)];
    predictors.extend(models.iter().map(|m| Predictor::Model(m)));
    let t = Instant::now();
    let scores = evaluate_protocol(&predictors, &test);
    println!("protocol {:.2} s", t.elapsed().as_secs_f64());
    print!("{}", sysid::protocol::table(&scores));
    print!("{}", sysid::protocol::per_flight_table(&scores));
    Ok(())
}
