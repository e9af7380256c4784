//! `quadpinn identify`: fit a vehicle to flight logs and write it as a vehicle file (the logic is
//! the sysid crate; this module reads the files, prints and writes).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use experiments::store::write_bytes;
use quad_dynamics::Vehicle;
use quad_dynamics::params::RawVehicle;
use rayon::prelude::*;
use sysid::{
    AttitudeMode, ConstantVelocity, ModelScores, MultiStep, MultiStepConfig, MultiStepReport, Nominal,
    OutputError, OutputErrorOptions, Predictor, SignalOptions, Signals, TEST_FLIGHTS, TRAIN_FLIGHTS,
    ThrustForm, VALIDATION_FLIGHTS, Variant, VehicleOptions, evaluate, evaluate_protocol, fit_options_for,
    fit_output_error, identify, table, to_vehicle, train_multistep,
};

use super::{git_revision, read_or_default};

/// The literature Crazyflie 2.1 the identification starts from.
pub const CRAZYFLIE_TOML: &str = include_str!("../../configs/vehicles/crazyflie.toml");

#[derive(Clone, Copy, clap::ValueEnum)]
enum FormArg {
    /// The one with the lower leave-one-flight-out error
    Auto,
    /// T = k_T x^2, x = PWM / 65535 * V
    Quadratic,
    /// T = a + b x + c x^2
    Polynomial,
}

#[derive(clap::Args)]
pub struct IdentifyArgs {
    /// Flight logs to fit (NanoBench CSV or the plain CSV of docs/identification.md, either
    /// gzip-compressed or not)
    logs: Vec<PathBuf>,
    /// Fit and test on the fixed NanoBench split (sysid::TRAIN_FLIGHTS, TEST_FLIGHTS) found in
    /// this directory (NAME.csv or NAME.csv.gz; the repository ships them in data/nanobench),
    /// instead of LOGS / --test
    #[arg(long, conflicts_with_all = ["logs", "test"])]
    nanobench: Option<PathBuf>,
    /// Held-out logs: prediction errors of every model on them (never fitted)
    #[arg(long, num_args = 1..)]
    test: Vec<PathBuf>,
    /// The guessed vehicle: mass and geometry are given to the fit, and every parameter the logs
    /// cannot identify is kept from it; default: configs/vehicles/crazyflie.toml (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Write the identified vehicle file here
    #[arg(long)]
    out: Option<PathBuf>,
    /// Thrust map form
    #[arg(long, value_enum, default_value = "auto")]
    thrust_form: FormArg,
    /// Battery voltage of the maximum thrust, V (default: the median of the fitted rows)
    #[arg(long)]
    vbat_v: Option<f64>,
    /// The logs are a simulator's whose command is the rotor speed, PWM = 65535 w / RAD_S (as
    /// `quadpinn learned-mpc` writes them): the thrust coefficient and the motor lag (first or
    /// second order) are identified, every row is airborne, the streams share one clock
    #[arg(long, value_name = "RAD_S")]
    rotor_speed_command: Option<f64>,
    /// Write the identification benchmark's protocol scores on the held-out logs as JSON here
    /// ({"models": [{"name", "starts", "horizons": {"1": {...}, "10", "25", "50"}, "sum_1_50",
    /// "per_flight"}]}; docs/identification.md, "The protocol")
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the protocol's figure (mean error against horizon per model and quantity) as
    /// protocol_horizons.svg into this directory
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Training seeds of each learned model (hybrid-ms, network-ms, physics-loss-ms; trained on the
    /// protocol's multi-step loss, docs/identification.md); the protocol's row of each is the seed
    /// with the lowest validation loss, the spread over all seeds printed beside it; 0: no learned
    /// models
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(0..=32))]
    seeds: u64,
    /// Write the model file of the learned model with the lowest validation loss (any variant,
    /// any seed; the output-error model with --seeds 0) on the identified vehicle here: a plant
    /// that `quadpinn fly --model` flies (docs/identification.md, "The model as a plant")
    #[arg(long)]
    model_out: Option<PathBuf>,
}

fn load(path: &Path, opts: &SignalOptions) -> Result<Signals> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let name =
        path.file_name().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().into_owned());
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    let name = name.strip_suffix(".csv").unwrap_or(name).to_string();
    Signals::read(&name, std::io::BufReader::new(file), opts)
        .with_context(|| format!("flight log {}", path.display()))
}

pub fn main(args: IdentifyArgs) -> Result<()> {
    let (train_paths, test_paths): (Vec<PathBuf>, Vec<PathBuf>) = match &args.nanobench {
        Some(dir) => {
            // The dataset's `NAME.csv`, or the repository's `NAME.csv.gz` (data/nanobench).
            let at = |names: &[&str]| {
                names
                    .iter()
                    .map(|n| {
                        let csv = dir.join(format!("{n}.csv"));
                        if csv.exists() { csv } else { dir.join(format!("{n}.csv.gz")) }
                    })
                    .collect()
            };
            (at(&TRAIN_FLIGHTS), at(&TEST_FLIGHTS))
        }
        None => (args.logs.clone(), args.test.clone()),
    };
    if train_paths.is_empty() {
        bail!("no flight log to fit: give LOG files or --nanobench DIR");
    }
    if (args.json.is_some() || args.svg.is_some() || args.model_out.is_some()) && test_paths.is_empty() {
        bail!(
            "`--json`, `--svg` and `--model-out` score held-out logs: give --test LOG... or --nanobench DIR"
        );
    }
    if let Some(v) = args.vbat_v
        && !(v.is_finite() && v > 0.0)
    {
        bail!("`--vbat-v` = {v} is invalid: expected a finite voltage > 0");
    }
    let (guess_text, guess_name) =
        read_or_default(&args.vehicle, ("configs/vehicles/crazyflie.toml", CRAZYFLIE_TOML))?;
    let guess: RawVehicle =
        toml::from_str(&guess_text).with_context(|| format!("vehicle file {guess_name}"))?;
    Vehicle::try_from(guess.clone()).with_context(|| format!("vehicle file {guess_name}"))?;

    if let Some(w) = args.rotor_speed_command
        && !(w.is_finite() && w > 0.0)
    {
        bail!("`--rotor-speed-command` = {w} is invalid: expected a finite rotor speed > 0 rad/s");
    }
    let simulated = args.rotor_speed_command.is_some();
    let sopts = if simulated { SignalOptions::simulated() } else { SignalOptions::default() };
    let t_read = Instant::now();
    let train = train_paths.iter().map(|p| load(p, &sopts)).collect::<Result<Vec<_>>>()?;
    let test = test_paths.iter().map(|p| load(p, &sopts)).collect::<Result<Vec<_>>>()?;
    let read_s = t_read.elapsed().as_secs_f64();
    let minutes: f64 = train.iter().map(|s| s.len() as f64 * s.dt_s).sum::<f64>() / 60.0;

    let mut fopts = if simulated { sysid::FitOptions::simulated(&guess) } else { fit_options_for(&guess) };
    fopts.form = match args.thrust_form {
        FormArg::Auto => ThrustForm::Auto,
        FormArg::Quadratic => ThrustForm::Quadratic,
        FormArg::Polynomial => ThrustForm::Polynomial,
    };
    let t_fit = Instant::now();
    let id = identify(&train, &fopts).context("identification")?;
    let fit_s = t_fit.elapsed().as_secs_f64();
    let fit = to_vehicle(
        &id,
        &train,
        &guess,
        &VehicleOptions { vbat_v: args.vbat_v, name: None, speed_full_rad_s: args.rotor_speed_command },
    )
    .context("building the identified vehicle")?;

    println!(
        "fitted {} flights ({:.2} min, {} usable rows) with mass {} kg and arm {:.4} m from {guess_name}",
        train.len(),
        minutes,
        id.rows,
        fopts.mass_kg,
        fopts.arm_length_m
    );
    println!("thrust form: {:?} (leave-one-flight-out RMSE, N: {:?})", id.thrust_form, id.form_cv_rmse_n);
    println!("parameters with 95 % intervals:");
    for p in id.thrust_params.iter().chain(&id.drag_params).chain(&id.rotational_params).chain(&id.derived) {
        println!("  {p}");
    }
    println!("\nthe vehicle file:");
    for s in &fit.sources {
        let tag = s.source.label();
        println!("  {:<26} {tag:<10} {}", s.field, s.note);
    }
    if !test.is_empty() {
        let horizons = [0.01, 0.1, 0.5];
        let metrics = [
            evaluate(&ConstantVelocity, &test, &horizons, AttitudeMode::Measured),
            evaluate(&Nominal::forster_2015(), &test, &horizons, AttitudeMode::Measured),
            evaluate(&id.model, &test, &horizons, AttitudeMode::Measured),
        ];
        let names: Vec<_> = test.iter().map(|s| s.name.as_str()).collect();
        println!("\nheld-out flights {names:?} (k-step attitude and rates replayed from the measurements):");
        print!("{}", table(&metrics));

        let t_oe = Instant::now();
        let oe = fit_output_error(&id.model, &train, &OutputErrorOptions::default());
        let oe_s = t_oe.elapsed().as_secs_f64();
        match &oe {
            Some(oe) => {
                println!(
                    "\noutput-error rotation (fitted on 0.5 s windows of the training flights, {oe_s:.2} s):"
                );
                for (axis, a) in ["roll", "pitch", "yaw"].iter().zip(&oe.axes) {
                    println!(
                        "  {axis:<5} gain {:.4e}, damping {:.1} 1/s, bias {:+.3} rad/s^2, delay {} ms; body-rate RMS {:.4} rad/s",
                        a.gain,
                        a.damping_1_s,
                        a.bias_rad_s2,
                        a.delay_steps as f64 * train[0].dt_s * 1e3,
                        a.rms_rad_s
                    );
                }
            }
            None => println!("\nno output-error row: the training flights have no usable 0.5 s window"),
        }
        let learned = match &oe {
            Some(oe) if args.seeds > 0 => train_learned(oe, &train, args.seeds)?,
            _ => Vec::new(),
        };
        let mut predictors =
            vec![Predictor::Naive, Predictor::ZeroRate(&id.model), Predictor::Model(&id.model)];
        predictors.extend(oe.as_ref().map(|m| Predictor::Model(m)));
        let t_protocol = Instant::now();
        let mut scores = evaluate_protocol(&predictors, &test);
        let protocol_s = t_protocol.elapsed().as_secs_f64();
        // Every seed of every learned model (for the spread), in parallel: one model each.
        let t_learned = Instant::now();
        let seed_scores: Vec<ModelScores> = learned
            .par_iter()
            .map(|l| evaluate_protocol(&[Predictor::Model(&l.model)], &test).remove(0))
            .collect();
        let learned_protocol_s = t_learned.elapsed().as_secs_f64();
        for i in chosen(&learned) {
            scores
                .push(ModelScores { name: learned[i].variant.name().to_string(), ..seed_scores[i].clone() });
        }
        println!(
            "\nthe identification benchmark's protocol (open loop from every valid start, 50 steps of \
             {:.0} ms, only the logged commands; mean error norms, in brackets the ratio to naive; \
             {} start points, {protocol_s:.2} s for the first four rows, {learned_protocol_s:.2} s for \
             the {} learned models on {} threads):",
            test[0].dt_s * 1e3,
            scores[0].pooled.starts,
            learned.len(),
            rayon::current_num_threads()
        );
        print!("{}", sysid::protocol::table(&scores));
        println!("\nper held-out flight, the ratios to naive at h = 50:");
        print!("{}", sysid::protocol::per_flight_table(&scores));
        if !learned.is_empty() {
            println!(
                "\nthe learned models over their {} seeds: ratios to naive at h = 50, mean (min-max); the \
                 row above is the seed with the lowest validation loss",
                args.seeds
            );
            print!("{}", spread_table(&learned, &seed_scores, &scores[0]));
        }
        if let Some(path) = &args.json {
            let mut json = protocol_json(&scores);
            add_seeds_json(&mut json, &learned, &seed_scores);
            let text = serde_json::to_string_pretty(&json).context("writing the scores")?;
            write_bytes(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
        }
        if let Some(dir) = &args.svg {
            let names: Vec<&str> = scores.iter().map(|m| m.name.as_str()).collect();
            let curves: Vec<Vec<[f64; 4]>> = scores.iter().map(|m| m.pooled.mean.clone()).collect();
            let titles = [
                "position error (m)",
                "velocity error (m/s)",
                "rotation error (rad)",
                "body-rate error (rad/s)",
            ];
            let svg = experiments::figures::horizon_figure(&titles, &names, &curves, test[0].dt_s)?;
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            let path = dir.join("protocol_horizons.svg");
            write_bytes(&path, svg.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
            let mut shown: Vec<Predictor<'_>> = vec![Predictor::ZeroRate(&id.model)];
            shown.extend(oe.as_ref().map(|m| Predictor::Model(m)));
            shown.extend(
                chosen(&learned)
                    .into_iter()
                    .filter(|&i| learned[i].variant == Variant::Hybrid)
                    .map(|i| Predictor::Model(&learned[i].model)),
            );
            let flight_svg = prediction_figure(&test[0], &shown)?;
            let path = dir.join("protocol_flight.svg");
            write_bytes(&path, flight_svg.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
            // The page of the figures and the tables, self-contained.
            use experiments::html::Block;
            let mut blocks = vec![
                Block::Table {
                    caption: "The protocol: mean error norms, in brackets the ratio to naive".into(),
                    markdown: sysid::protocol::table(&scores),
                },
                Block::Figure {
                    file: "protocol_horizons.svg".into(),
                    caption: "Mean error against horizon, per model and quantity".into(),
                    svg,
                },
                Block::Figure {
                    file: "protocol_flight.svg".into(),
                    caption: format!(
                        "{}: measured, and the models' 0.5 s open-loop predictions",
                        test[0].name
                    ),
                    svg: flight_svg,
                },
                Block::Table {
                    caption: "Per held-out flight, the ratios to naive at h = 50".into(),
                    markdown: sysid::protocol::per_flight_table(&scores),
                },
            ];
            if !learned.is_empty() {
                blocks.push(Block::Table {
                    caption: format!(
                        "The learned models over their {} seeds: ratios to naive at h = 50",
                        args.seeds
                    ),
                    markdown: spread_table(&learned, &seed_scores, &scores[0]),
                });
            }
            let names = |s: &[Signals]| s.iter().map(|f| f.name.clone()).collect::<Vec<_>>().join(", ");
            let provenance = [
                ("training flights", names(&train)),
                ("held-out flights", names(&test)),
                ("guessed vehicle", guess_name.clone()),
                (
                    "learned models",
                    format!("hybrid-ms, network-ms, physics-loss-ms; training seeds: {}", args.seeds),
                ),
                ("git revision", git_revision()),
                ("start points", scores[0].pooled.starts.to_string()),
            ];
            let page = experiments::html::page(&experiments::html::Page {
                title: "quadpinn identify: the identification protocol",
                provenance: &provenance,
                blocks: &blocks,
                files: &[],
            });
            let path = dir.join("index.html");
            write_bytes(&path, page.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {}", path.display());
        }
        if let Some(path) = &args.model_out {
            let Some(oe) = &oe else {
                bail!("`--model-out`: no model to write (the training flights have no usable 0.5 s window)");
            };
            let best = (0..learned.len())
                .min_by(|&a, &b| learned[a].selection_loss().total_cmp(&learned[b].selection_loss()));
            let flights: Vec<&str> = train.iter().map(|s| s.name.as_str()).collect();
            let (rotation, what) = match best {
                Some(i) => (
                    sysid::Rotation::MultiStep(learned[i].model.clone()),
                    format!(
                        "{} seed {} (validation loss {:.4}, the lowest of {} learned models)",
                        learned[i].variant.name(),
                        learned[i].seed,
                        learned[i].selection_loss(),
                        learned.len()
                    ),
                ),
                None => (
                    sysid::Rotation::OutputError(oe.clone()),
                    "output-error (no learned model: --seeds 0)".into(),
                ),
            };
            let provenance = format!(
                "`quadpinn identify` at git {} from {} flights {flights:?}: {what}, on the identified vehicle",
                git_revision(),
                train.len()
            );
            let model = sysid::FlightModel::new(rotation, fit.vehicle.clone(), train[0].dt_s, &provenance)
                .context("building the model file")?;
            let text = model.to_json();
            // What is written must read back to the same model.
            if sysid::FlightModel::from_json(&text).context("the model file does not read back")? != model {
                bail!("the model file does not read back to the same model");
            }
            write_bytes(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {} ({})", path.display(), model.name());
        }
    }
    println!(
        "\nread {read_s:.2} s, fit {fit_s:.3} s ({:.3} s per minute of flight)",
        fit_s / minutes.max(1e-9)
    );

    if let Some(out) = &args.out {
        let text = vehicle_file(&fit, &train_paths, &guess_name)?;
        // What is written must be a valid vehicle file for every other command.
        Vehicle::from_toml(&text).context("the identified vehicle does not validate")?;
        write_bytes(out, text.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// One trained learned model.
struct Learned {
    variant: Variant,
    seed: u64,
    model: MultiStep,
    report: MultiStepReport,
    seconds: f64,
}

impl Learned {
    /// What chooses the seed: the validation loss, or the last training loss without validation.
    fn selection_loss(&self) -> f64 {
        if self.report.validation_windows > 0 {
            self.report.validation_best
        } else {
            self.report.history.last().map_or(f64::INFINITY, |e| e.train)
        }
    }
}

/// Per variant that was trained, the index of its seed with the lowest selection loss: the
/// protocol's row of that model.
fn chosen(learned: &[Learned]) -> Vec<usize> {
    Variant::ALL
        .iter()
        .filter_map(|v| {
            (0..learned.len())
                .filter(|&i| learned[i].variant == *v)
                .min_by(|&a, &b| learned[a].selection_loss().total_cmp(&learned[b].selection_loss()))
        })
        .collect()
}

/// Trains every learned model with `seeds` seeds each, in parallel (each training on one thread,
/// so the numbers do not depend on the thread count). The validation flights: those of
/// [`VALIDATION_FLIGHTS`] among the training flights, else the last training flight when there
/// are several, else none (the last epoch is kept).
fn train_learned(oe: &OutputError, train: &[Signals], seeds: u64) -> Result<Vec<Learned>> {
    let names: Vec<&str> = train.iter().map(|s| s.name.as_str()).collect();
    let mut validation: Vec<String> =
        VALIDATION_FLIGHTS.iter().filter(|v| names.contains(v)).map(|v| v.to_string()).collect();
    if validation.is_empty() && train.len() > 1 {
        validation.push(train[train.len() - 1].name.clone());
    }
    let jobs: Vec<(Variant, u64)> =
        Variant::ALL.iter().flat_map(|&v| (0..seeds).map(move |s| (v, s))).collect();
    let t = Instant::now();
    let learned = jobs
        .par_iter()
        .map(|&(variant, seed)| {
            let cfg = MultiStepConfig {
                variant,
                seed,
                validation_flights: validation.clone(),
                ..Default::default()
            };
            let t = Instant::now();
            let (model, report) = train_multistep(oe, train, &cfg)
                .with_context(|| format!("training {} (seed {seed})", variant.name()))?;
            Ok(Learned { variant, seed, model, report, seconds: t.elapsed().as_secs_f64() })
        })
        .collect::<Result<Vec<_>>>()?;
    println!(
        "\nlearned rotation on the multi-step loss ({} models, {:.1} s on {} threads; validation flights {:?}):",
        learned.len(),
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        validation
    );
    for l in &learned {
        let r = &l.report;
        println!(
            "  {:<16} seed {}: {} windows, {} parameters, {} epochs (kept {}, {:?}), validation loss {:.4} -> {:.4} (naive on the fitted windows: 1), {:.1} s",
            l.variant.name(),
            l.seed,
            r.fit_windows,
            r.params,
            r.epochs,
            r.best_epoch,
            r.stop,
            r.validation_initial,
            r.validation_best,
            l.seconds
        );
    }
    Ok(learned)
}

/// Per learned model, the mean and range over its seeds of the ratios to naive at h = 50.
fn spread_table(learned: &[Learned], scores: &[ModelScores], naive: &ModelScores) -> String {
    let mut s = String::from(
        "| model | seeds | position | velocity | rotation | body rate |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    let base = naive.pooled.at(sysid::protocol::STEPS);
    for v in Variant::ALL {
        let ratios: Vec<[f64; 4]> = learned
            .iter()
            .zip(scores)
            .filter(|(l, _)| l.variant == v)
            .map(|(_, sc)| {
                let e = sc.pooled.at(sysid::protocol::STEPS);
                std::array::from_fn(|q| e[q] / base[q])
            })
            .collect();
        if ratios.is_empty() {
            continue;
        }
        let cells: Vec<String> = (0..4)
            .map(|q| {
                let xs: Vec<f64> = ratios.iter().map(|r| r[q]).collect();
                let mean = xs.iter().sum::<f64>() / xs.len() as f64;
                let (lo, hi) =
                    xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
                format!("{mean:.3} ({lo:.3}-{hi:.3})")
            })
            .collect();
        s += &format!("| {} | {} | {} |\n", v.name(), ratios.len(), cells.join(" | "));
    }
    s
}

/// Adds to each learned model's entry of the protocol's JSON every seed's validation loss and
/// scores at h = 50, and the seed its row is.
fn add_seeds_json(json: &mut serde_json::Value, learned: &[Learned], scores: &[ModelScores]) {
    use serde_json::json;
    let Some(models) = json["models"].as_array_mut() else { return };
    for m in models {
        let Some(v) = Variant::ALL.iter().find(|v| m["name"] == v.name()) else { continue };
        let seeds: Vec<serde_json::Value> = learned
            .iter()
            .zip(scores)
            .filter(|(l, _)| l.variant == *v)
            .map(|(l, sc)| {
                let e = sc.pooled.at(sysid::protocol::STEPS);
                let h50: serde_json::Map<String, serde_json::Value> = sysid::protocol::QUANTITIES
                    .iter()
                    .zip(e)
                    .map(|(q, x)| (q.to_string(), json!(x)))
                    .collect();
                json!({"seed": l.seed, "selection_loss": l.selection_loss(), "epochs": l.report.epochs,
                       "best_epoch": l.report.best_epoch, "h50": h50})
            })
            .collect();
        m["seeds"] = json!(seeds);
        m["chosen_seed"] =
            json!(chosen(learned).into_iter().find(|&i| learned[i].variant == *v).map(|i| learned[i].seed));
    }
}

/// The protocol's scores as JSON: per model its start points, the mean errors at the protocol's
/// horizons, their sums over h = 1..=50, and the same per flight.
fn protocol_json(scores: &[sysid::ModelScores]) -> serde_json::Value {
    use serde_json::{Map, Value, json};
    let quantities = |e: [f64; 4]| -> Value {
        Value::Object(
            sysid::protocol::QUANTITIES
                .iter()
                .zip(e)
                .map(|(q, x)| (q.to_string(), json!(x)))
                .collect::<Map<_, _>>(),
        )
    };
    let scores_json = |s: &sysid::Scores| -> Value {
        let horizons: Map<String, Value> =
            sysid::protocol::HORIZONS.iter().map(|&h| (h.to_string(), quantities(s.at(h)))).collect();
        json!({"starts": s.starts, "horizons": horizons, "sum_1_50": quantities(s.sum())})
    };
    let models: Vec<Value> = scores
        .iter()
        .map(|m| {
            let mut v = scores_json(&m.pooled);
            v["name"] = json!(m.name);
            v["per_flight"] =
                m.per_flight.iter().map(|(f, s)| json!({"flight": f, "scores": scores_json(s)})).collect();
            v
        })
        .collect();
    json!({ "protocol": "Busetto et al. 2026 (arXiv 2512.14450): 50-step open-loop rollouts", "models": models })
}

/// Seconds of the test flight [`prediction_figure`] shows.
const FIGURE_WINDOW_S: f64 = 8.0;

/// One held-out flight's measured position and attitude against the models' open-loop 0.5 s
/// predictions (the protocol's rollouts) from its first valid start point and then from the
/// first valid one at least 0.5 s after the previous, over [`FIGURE_WINDOW_S`] from the first.
fn prediction_figure(sig: &Signals, models: &[Predictor<'_>]) -> Result<String> {
    use experiments::figures::{Segments, segments_figure};
    let starts = sysid::protocol::start_points(sig);
    let Some(&first) = starts.first() else { bail!("flight {}: no valid start point to draw", sig.name) };
    let dt = sig.dt_s;
    let last = (first + (FIGURE_WINDOW_S / dt) as usize).min(sig.len() - 1);
    let quantity = |s: &sysid::State| -> [f64; 6] {
        let (r, p, y) = s.attitude.euler_angles();
        [s.position_m.x, s.position_m.y, s.position_m.z, r, p, y]
    };
    let measured: Vec<(f64, [f64; 6])> =
        (first..=last).map(|k| (k as f64 * dt, quantity(&sig.state(k)))).collect();
    let mut series = Vec::new();
    for p in models {
        let thrusts = match p {
            Predictor::Naive => Vec::new(),
            Predictor::ZeroRate(m) | Predictor::Model(m) => {
                sysid::filtered_thrusts(*m, &sig.pwm, &sig.vbat_v, dt)
            }
        };
        let mut segs = Vec::new();
        // From the first valid start, the next valid start 0.5 s after each one.
        let mut next = starts.iter().copied().peekable();
        while let Some(k) = next.next().filter(|k| k + sysid::protocol::STEPS <= last) {
            let mut seg = vec![(k as f64 * dt, quantity(&sig.state(k)))];
            let pred = sysid::protocol::rollout(p, sig, &thrusts, k);
            seg.extend(pred.iter().enumerate().map(|(j, s)| ((k + j + 1) as f64 * dt, quantity(s))));
            segs.push(seg);
            while next.next_if(|&s| s < k + sysid::protocol::STEPS).is_some() {}
        }
        series.push(Segments { name: p.name(), segments: segs });
    }
    let titles = ["x (m)", "y (m)", "z (m)", "roll (rad)", "pitch (rad)", "yaw (rad)"];
    Ok(segments_figure(
        &format!("{}, measured (black), 0.5 s predictions", sig.name),
        &titles,
        &measured,
        &series,
    )?)
}

/// The vehicle as TOML, headed by its provenance (logs, revision, where each field came from).
fn vehicle_file(fit: &sysid::VehicleFit, logs: &[PathBuf], guess_name: &str) -> Result<String> {
    let mut head = String::new();
    head.push_str("# Identified by `quadpinn identify` (docs/identification.md) at git ");
    head.push_str(&git_revision());
    head.push_str(&format!("\n# from {} flight logs:\n", logs.len()));
    for l in logs {
        let name =
            l.file_name().map_or_else(|| l.display().to_string(), |n| n.to_string_lossy().into_owned());
        head.push_str(&format!("#   {name}\n"));
    }
    head.push_str(&format!(
        "# starting from {guess_name}; maximum thrust at {:.3} V: {:.5} N per rotor, thrust / weight {:.3}.\n",
        fit.vbat_ref_v, fit.thrust_max_n, fit.thrust_to_weight
    ));
    head.push_str("# Where each field comes from:\n");
    for s in &fit.sources {
        let tag = s.source.label();
        head.push_str(&format!("#   {} ({tag}): {}\n", s.field, s.note));
    }
    let body = toml::to_string(&fit.vehicle).context("writing the vehicle as TOML")?;
    Ok(format!("{head}\n{body}"))
}
