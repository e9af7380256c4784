//! Trains the physics-aware hybrid model (identified physics + neural residual) on the NanoBench
//! training flights and evaluates it beside the physics on the held-out flights.
//!
//! `cargo run --release -p sysid --example hybrid -- [DATA_DIR] [--csv PATH] [--csv-flight NAME]
//! [--svg PATH] [--seed N] [--compare]` (default: the repository's data/nanobench): fits [`sysid::identify`] on
//! [`sysid::TRAIN_FLIGHTS`], trains [`sysid::train_hybrid`] on the same flights (early stopping on
//! [`sysid::VALIDATION_FLIGHTS`]), prints the training report and time and the table of
//! [`sysid::table`] on [`sysid::TEST_FLIGHTS`] for constant velocity, nominal, identified and
//! hybrid. `--csv PATH` writes the measured, identified and hybrid linear accelerations of one test
//! flight (`--csv-flight`, default the first test flight), `--svg PATH` their figure (time series
//! and predicted against measured, per axis). `--compare` also trains
//! the variants of the design (network sizes, inputs, optimizers) and prints their validation and
//! test errors; the default configuration was chosen on the validation flights only.

use std::io::Write;
use std::time::Instant;

use fracgrad::{Adam, AdamConfig, AnyOptimizer, FracConfig, FracGd, FracKind};
use pinn_core::Activation;
use sysid::{
    AccelModel, AttitudeMode, ConstantVelocity, FitOptions, HybridConfig, Nominal, Signals, TEST_FLIGHTS,
    TRAIN_FLIGHTS, evaluate, filtered_thrusts, identify, table, train_hybrid,
};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

mod common;

fn load(dir: &str, names: &[&str]) -> Res<Vec<Signals>> {
    Ok(common::load_signals(std::path::Path::new(dir), names)?)
}

struct Args {
    dir: String,
    csv: Option<String>,
    svg: Option<String>,
    csv_flight: String,
    seed: u64,
    compare: bool,
}

fn args() -> Res<Args> {
    let mut a = Args {
        dir: common::default_dir().display().to_string(),
        csv: None,
        svg: None,
        csv_flight: TEST_FLIGHTS[0].into(),
        seed: 0,
        compare: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut value = |opt: &str| it.next().ok_or_else(|| format!("{opt} needs a value"));
        match s.as_str() {
            "--csv" => a.csv = Some(value("--csv")?),
            "--svg" => a.svg = Some(value("--svg")?),
            "--csv-flight" => a.csv_flight = value("--csv-flight")?,
            "--seed" => a.seed = value("--seed")?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--compare" => a.compare = true,
            s if s.starts_with("--") => return Err(format!("unknown option {s}").into()),
            _ => a.dir = s,
        }
    }
    Ok(a)
}

fn adamw(lr: f64, weight_decay: f64) -> AnyOptimizer {
    let cfg = AdamConfig { lr, weight_decay, decoupled: true, ..AdamConfig::default() };
    AnyOptimizer::Adam(Adam::new(cfg).expect("valid AdamW"))
}

fn main() -> Res<()> {
    let a = args()?;
    let train = load(&a.dir, &TRAIN_FLIGHTS)?;
    let test = load(&a.dir, &TEST_FLIGHTS)?;
    let t0 = Instant::now();
    let id = identify(&train, &FitOptions::default())?;
    println!("identification: {:.2} s", t0.elapsed().as_secs_f64());

    let cfg = HybridConfig { seed: a.seed, ..HybridConfig::default() };
    let t0 = Instant::now();
    let (hybrid, rep) = train_hybrid(&id.model, &train, &cfg)?;
    let train_s = t0.elapsed().as_secs_f64();
    println!(
        "hybrid: inputs {:?}, hidden {:?} {}, {} parameters, {} (lr {}), batch {}, seed {}",
        sysid::hybrid::INPUT_NAMES,
        cfg.hidden,
        cfg.activation.name(),
        rep.params,
        cfg.optimizer.name(),
        <AnyOptimizer as fracgrad::Optimizer<f64>>::learning_rate(&cfg.optimizer),
        cfg.batch,
        cfg.seed
    );
    println!(
        "  fitted rows {} ({} flights), validation rows {} ({:?})",
        rep.fit_rows,
        TRAIN_FLIGHTS.len() - cfg.validation_flights.len(),
        rep.validation_rows,
        cfg.validation_flights
    );
    println!(
        "  {} epochs ({:?}), best epoch {}: validation lin {:.3} m/s^2 (physics {:.3}), ang {:.2} rad/s^2 (physics {:.2})",
        rep.epochs,
        rep.stop,
        rep.best_epoch,
        rep.validation_hybrid.lin_m_s2,
        rep.validation_physics.lin_m_s2,
        rep.validation_hybrid.ang_rad_s2,
        rep.validation_physics.ang_rad_s2
    );
    println!("  training time {train_s:.2} s (one thread)");

    let horizons = [0.01, 0.1, 0.5];
    let nominal = Nominal::forster_2015();
    for mode in [AttitudeMode::Measured, AttitudeMode::Predicted] {
        let m = [
            evaluate(&ConstantVelocity, &test, &horizons, mode),
            evaluate(&nominal, &test, &horizons, mode),
            evaluate(&id.model, &test, &horizons, mode),
            evaluate(&hybrid, &test, &horizons, mode),
        ];
        println!("\ntest flights {TEST_FLIGHTS:?}, k-step attitude {mode:?}:");
        print!("{}", table(&m));
    }
    println!("\nper test flight (one-step, identified -> hybrid):");
    for sig in &test {
        let one = std::slice::from_ref(sig);
        let (i, h) = (
            evaluate(&id.model, one, &[], AttitudeMode::Measured),
            evaluate(&hybrid, one, &[], AttitudeMode::Measured),
        );
        println!(
            "  {:<24} rows {:>5}: lin {:.3} -> {:.3} m/s^2, ang {:.2} -> {:.2} rad/s^2",
            sig.name, i.rows, i.lin_rmse_m_s2, h.lin_rmse_m_s2, i.ang_rmse_rad_s2, h.ang_rmse_rad_s2
        );
    }

    if a.csv.is_some() || a.svg.is_some() {
        let sig = test
            .iter()
            .find(|s| s.name == a.csv_flight)
            .ok_or_else(|| format!("--csv-flight {}: not a test flight ({TEST_FLIGHTS:?})", a.csv_flight))?;
        let rows = predictions(sig, &id.model, &hybrid);
        if let Some(path) = &a.csv {
            write_csv(path, &rows)?;
            println!("\nwrote {path} ({})", sig.name);
        }
        if let Some(path) = &a.svg {
            write_atomic(path, &figure(&sig.name, &rows)?)?;
            println!("wrote {path} ({})", sig.name);
        }
    }

    if a.compare {
        compare(&id.model, &train, &test, &horizons)?;
    }
    Ok(())
}

/// One evaluable row: time, measured, identified and hybrid world linear acceleration.
type Row = (f64, [nalgebra::Vector3<f64>; 3]);

/// Measured, identified and hybrid world linear accelerations at the evaluable rows of `sig`.
fn predictions(sig: &Signals, id: &dyn AccelModel, hybrid: &dyn AccelModel) -> Vec<Row> {
    let (ti, th) = (
        filtered_thrusts(id, &sig.pwm, &sig.vbat_v, sig.dt_s),
        filtered_thrusts(hybrid, &sig.pwm, &sig.vbat_v, sig.dt_s),
    );
    (0..sig.len())
        .filter(|&k| sig.evaluable[k])
        .map(|k| {
            let s = sysid::State {
                position_m: sig.position_m[k],
                velocity_m_s: sig.velocity_m_s[k],
                attitude: sig.attitude[k],
                body_rate_rad_s: sig.body_rate_rad_s[k],
            };
            (
                sig.t_s[k],
                [
                    sig.accel_world_m_s2[k],
                    id.accel_from_thrusts(&s, &ti[k]).linear_world_m_s2,
                    hybrid.accel_from_thrusts(&s, &th[k]).linear_world_m_s2,
                ],
            )
        })
        .collect()
}

fn write_atomic(path: &str, text: &str) -> Res<()> {
    let tmp = format!("{path}.tmp");
    std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .map_err(|e| format!("{tmp}: {e}"))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{path}: {e}"))?;
    Ok(())
}

fn write_csv(path: &str, rows: &[Row]) -> Res<()> {
    let mut out =
        String::from("t_s,meas_x,meas_y,meas_z,ident_x,ident_y,ident_z,hybrid_x,hybrid_y,hybrid_z\n");
    for (t, [m, i, h]) in rows {
        out += &format!(
            "{t:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
            m.x, m.y, m.z, i.x, i.y, i.z, h.x, h.y, h.z
        );
    }
    write_atomic(path, &out)
}

/// Predicted against measured acceleration: per world axis, the time series of the first 10 s
/// (top) and predicted against measured over the whole flight with the diagonal (bottom).
fn figure(flight: &str, rows: &[Row]) -> Res<String> {
    use plotters::prelude::*;
    let e = |e: DrawingAreaErrorKind<std::io::Error>| format!("drawing the figure: {e:?}");
    // Black for the measurement, the models in colours no controller has in the project's figures
    // (experiments::figures: gold and teal are among its colours of series that are no controller).
    let colors = [RGBColor(0, 0, 0), RGBColor(230, 171, 2), RGBColor(0, 128, 128)];
    let names = ["measured (Vicon)", "identified", "hybrid"];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1500, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let root = root
            .titled(
                &format!("{flight}: world linear acceleration, predicted one step ahead"),
                ("sans-serif", 22),
            )
            .map_err(e)?;
        let panels = root.split_evenly((2, 3));
        let t0 = rows.first().map_or(0.0, |r| r.0);
        let window: Vec<&Row> = rows.iter().filter(|r| r.0 < t0 + 10.0).collect();
        for axis in 0..3 {
            let label = ["x", "y", "z"][axis];
            let all = || rows.iter().flat_map(|r| r.1.iter().map(move |v| v[axis]));
            let (lo, hi) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            let pad = 0.05 * (hi - lo).max(1e-9);
            let (lo, hi) = (lo - pad, hi + pad);
            let t1 = window.last().map_or(t0 + 1.0, |r| r.0);
            // Room above the data for the key: it hides no line.
            let key_room = 0.3 * (hi - lo);
            let mut ts = ChartBuilder::on(&panels[axis])
                .caption(format!("a_{label} over the first 10 s"), ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(t0..t1, lo..hi + key_room)
                .map_err(e)?;
            ts.configure_mesh().x_desc("t (s)").y_desc("m/s^2").draw().map_err(e)?;
            for (m, (c, n)) in colors.iter().zip(names).enumerate() {
                ts.draw_series(LineSeries::new(
                    window.iter().map(|r| (r.0, r.1[m][axis])),
                    c.stroke_width(1),
                ))
                .map_err(e)?
                .label(n)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], *c));
            }
            ts.configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
            let mut sc = ChartBuilder::on(&panels[3 + axis])
                .caption(format!("predicted against measured a_{label}"), ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(lo..hi, lo..hi)
                .map_err(e)?;
            sc.configure_mesh().x_desc("measured (m/s^2)").y_desc("predicted (m/s^2)").draw().map_err(e)?;
            sc.draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.stroke_width(1))).map_err(e)?;
            for (m, c) in colors.iter().enumerate().skip(1) {
                let c = c.mix(0.35);
                let points =
                    rows.iter().step_by(5).map(|r| Circle::new((r.1[0][axis], r.1[m][axis]), 1, c.filled()));
                sc.draw_series(points).map_err(e)?;
            }
        }
        root.present().map_err(e)?;
    }
    Ok(svg)
}

/// The variants of the design: validation (used for the choice) and test errors (reported only).
fn compare(id: &sysid::Identified, train: &[Signals], test: &[Signals], horizons: &[f64]) -> Res<()> {
    let base = HybridConfig::default();
    let cfgd =
        FracGd::new(FracConfig { kind: FracKind::Caputo, lr: 1e-3, momentum: 0.9, ..FracConfig::default() })?;
    let variants: Vec<(&str, HybridConfig)> = vec![
        ("default", base.clone()),
        ("affine (no hidden)", HybridConfig { hidden: vec![], ..base.clone() }),
        ("16", HybridConfig { hidden: vec![16], ..base.clone() }),
        ("64x64", HybridConfig { hidden: vec![64, 64], ..base.clone() }),
        ("softplus", HybridConfig { activation: Activation::Softplus, ..base.clone() }),
        ("adam lr 3e-3", HybridConfig { optimizer: adamw(3e-3, 1e-4), ..base.clone() }),
        ("no weight decay", HybridConfig { optimizer: adamw(1e-3, 0.0), ..base.clone() }),
        ("linear only", HybridConfig { angular_weight: 0.0, ..base.clone() }),
        ("cfgd", HybridConfig { optimizer: AnyOptimizer::Frac(cfgd), ..base.clone() }),
    ];
    println!("\nvariants (validation: choice; test: report only):");
    println!(
        "{:<20} {:>6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "variant",
        "params",
        "epochs",
        "time s",
        "val lin",
        "val ang",
        "test lin",
        "test ang",
        "v@0.5s",
        "p@0.5s"
    );
    for (name, cfg) in variants {
        let t0 = Instant::now();
        let (h, r) = train_hybrid(id, train, &cfg)?;
        let s = t0.elapsed().as_secs_f64();
        let m = evaluate(&h, test, horizons, AttitudeMode::Measured);
        let last = m.k_step.last().expect("horizons");
        println!(
            "{:<20} {:>6} {:>6} {:>8.2} {:>9.3} {:>9.2} {:>9.3} {:>9.2} {:>9.4} {:>9.4}",
            name,
            r.params,
            r.epochs,
            s,
            r.validation_hybrid.lin_m_s2,
            r.validation_hybrid.ang_rad_s2,
            m.lin_rmse_m_s2,
            m.ang_rmse_rad_s2,
            last.1,
            last.2
        );
    }
    Ok(())
}
