//! `quadpinn`: the command-line program of the quadpinn workspace.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use experiments::replay::{save_replay_csv, save_trajectory_csv};
use flight::replay::parse_rotor_csv;
use experiments::store::{slug, write_bytes};
use quad_dynamics::params::PAPER_VEHICLE_TOML;
use quad_dynamics::state::idx;
use quad_dynamics::{AnyIntegrator, DormandPrince, Euler, Rk4, SimOptions, Vehicle};

mod identify;
mod robust;

/// The bundled rotor command file that `quadpinn simulate` replays by default.
const DEMO_ROTOR_CSV: &str = include_str!("../configs/rotor-speeds/demo.csv");

#[derive(Parser)]
#[command(name = "quadpinn", version, about = "Quadcopter plant, PID/FOPID and physics-informed controllers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: fly the baselines and the PINN controllers on the config's trajectory, print the tables and write results/<run-id>/
    Run(RunArgs),
    /// Replay piecewise-constant rotor speed commands from a hover at the origin and write the trajectory
    Simulate(SimulateArgs),
    /// Fly a controller file along a trajectory and print the paper's error metrics
    Fly(FlyArgs),
    /// Tune a controller file's gains (and FOPID orders) by coordinate search under the robustness constraint
    Tune(TuneArgs),
    /// The robustness study: every controller under sensors + EKF, turbulence and model mismatch, over many seeds; tables and figures
    Robust(robust::RobustArgs),
    /// Fit a vehicle to flight logs (thrust map, drag; 95 % intervals; held-out errors) and write it as a vehicle file
    Identify(identify::IdentifyArgs),
    /// Minimize classical test functions with every optimizer from seeded random starts and print a Markdown table
    Optbench(OptbenchArgs),
}

#[derive(clap::Args)]
struct FlyArgs {
    /// Controller file (TOML); default: configs/controllers/pid-reference.toml (compiled in)
    #[arg(long)]
    controller: Option<PathBuf>,
    /// Experiment config with the trajectory and rates; default: configs/star.toml (compiled in)
    #[arg(long)]
    config: Option<PathBuf>,
    /// Vehicle parameters (TOML); default: the paper's vehicle (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Extra command latency, s (conditions.mismatch.latency_s)
    #[arg(long)]
    latency_s: Option<f64>,
    /// Factor on the motor time constant, 1.5: motors 1.5x slower (conditions.mismatch.motor_time_factor)
    #[arg(long)]
    motor_slowdown: Option<f64>,
    /// Write the flown trajectory as CSV here
    #[arg(long)]
    out: Option<PathBuf>,
    /// Fly the PINN controller of this weights file (written by `quadpinn run` in weights/ or by
    /// the grid): the --controller cascade (default: pid-tuned) closed around the network's plan
    #[arg(long)]
    pinn_weights: Option<PathBuf>,
    /// Start from the config's [conditions] section instead of the ideal world (the options below
    /// then change it)
    #[arg(long)]
    config_conditions: bool,
    /// What the controller flies on: the true state or the EKF's estimate
    #[arg(long, value_enum)]
    estimator: Option<EstimatorArg>,
    /// The sensors the EKF reads
    #[arg(long, value_enum)]
    sensors: Option<SensorsArg>,
    /// Dryden turbulence of this severity (MIL-F-8785C: light, moderate, severe)
    #[arg(long, value_enum)]
    turbulence: Option<TurbulenceArg>,
    /// Factor on the flown vehicle's mass (the controller keeps the nominal one)
    #[arg(long)]
    mass_factor: Option<f64>,
    /// Factor on the flown vehicle's thrust coefficient
    #[arg(long)]
    thrust_factor: Option<f64>,
    /// Seed of the sensor noise and turbulence
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Clone, Copy, ValueEnum)]
enum EstimatorArg {
    Truth,
    Ekf,
}

#[derive(Clone, Copy, ValueEnum)]
enum SensorsArg {
    Indoor,
    Outdoor,
}

#[derive(Clone, Copy, ValueEnum)]
enum TurbulenceArg {
    Light,
    Moderate,
    Severe,
}

#[derive(clap::Args)]
struct RunArgs {
    /// Experiment config (TOML); default: configs/star.toml (compiled in)
    config: Option<PathBuf>,
    /// Where the run folder is made
    #[arg(long, default_value = "results")]
    out_dir: PathBuf,
    /// Override the config's training epochs
    #[arg(long)]
    epochs: Option<usize>,
    /// Vehicle parameters (TOML) the controllers are built for and the plant flies; default: the
    /// paper's vehicle (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum KnobSet {
    /// Every gain of the cascade (of an SE(3) file: its gains; of an LQR file: its weights)
    Gains,
    /// Every gain and the fractional orders of the velocity and rate loops (FOPID files)
    GainsAndOrders,
    /// Only the fractional orders
    Orders,
    /// Every gain and the derivative filters of the velocity and rate loops
    GainsAndFilters,
    /// Every gain, the derivative filters and the fractional orders (FOPID files)
    All,
}

#[derive(clap::Args)]
struct TuneArgs {
    /// Starting controller file (TOML)
    #[arg(long)]
    from: PathBuf,
    /// Where to write the tuned controller file
    #[arg(long)]
    out: PathBuf,
    /// Experiment config with the trajectory and rates; default: configs/star.toml (compiled in)
    #[arg(long)]
    config: Option<PathBuf>,
    /// What to tune
    #[arg(long, value_enum, default_value_t = KnobSet::Gains)]
    knobs: KnobSet,
    /// Evaluation budget (each evaluation flies the trajectory twice)
    #[arg(long, default_value_t = 400)]
    max_evals: usize,
    /// Name written into the tuned file
    #[arg(long)]
    name: Option<String>,
    /// Rank candidates by their flights in the config's [conditions] (sensors, EKF, wind,
    /// mismatch; seeds 0 and 1) instead of the ideal flight; the ideal-world constraints stay
    #[arg(long)]
    realistic: bool,
    /// Vehicle parameters (TOML) to tune for; default: the paper's vehicle (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// The --from file's gains are for the paper's vehicle: rescale its force and torque gains to
    /// --vehicle's mass and inertia before tuning (control_pid::RawController::rescaled)
    #[arg(long)]
    rescale: bool,
}

#[derive(clap::Args)]
struct OptbenchArgs {
    /// Random starts per function
    #[arg(long, default_value_t = 20)]
    starts: usize,
    /// Step budget per run
    #[arg(long, default_value_t = 20_000)]
    max_steps: usize,
    /// Loss at which a run counts as solved
    #[arg(long, default_value_t = 1e-8)]
    tol: f64,
    /// Base seed of the random starts
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Clone, Copy, ValueEnum)]
enum IntegratorKind {
    /// Classical fourth-order Runge-Kutta with fixed substeps
    Rk4,
    /// Adaptive Dormand-Prince 5(4) within each substep
    Dopri5,
    /// Explicit Euler with fixed substeps
    Euler,
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// Vehicle parameters (TOML); default: the paper's vehicle, configs/vehicles/paper.toml (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Rotor commands: CSV with header t_start,w1,w2,w3,w4 (s, rad/s); default: configs/rotor-speeds/demo.csv (compiled in)
    #[arg(long)]
    rotor_speeds: Option<PathBuf>,
    /// Flight duration, s
    #[arg(long, default_value_t = 6.0)]
    duration: f64,
    /// Output trajectory CSV (t,x,y,z,roll,pitch,yaw,vx,vy,vz,p,q,r, one row per controller tick)
    #[arg(long, default_value = "results/simulate/traj.csv")]
    out: PathBuf,
    /// Integrator
    #[arg(long, value_enum, default_value_t = IntegratorKind::Rk4)]
    integrator: IntegratorKind,
    /// Largest plant substep, s
    #[arg(long, default_value_t = 1e-3)]
    substep_s: f64,
    /// Controller (command sampling) rate, Hz
    #[arg(long, default_value_t = 200.0)]
    tick_hz: f64,
    /// Extra command latency, s
    #[arg(long, default_value_t = 0.0)]
    latency_s: f64,
    /// Absolute and relative tolerance of dopri5
    #[arg(long, default_value_t = 1e-9)]
    tol: f64,
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate(args) => simulate(args),
        Command::Run(args) => run_main(args),
        Command::Optbench(args) => optbench(args),
        Command::Fly(args) => fly(args),
        Command::Tune(args) => tune(args),
        Command::Robust(args) => robust::robust(args),
        Command::Identify(args) => identify::identify_main(args),
    }
}

/// The text of `path`, or of the embedded default `(name, text)`, with the name to report.
/// The vehicle file at `path`, validated, or the paper's vehicle (compiled in).
pub(crate) fn load_vehicle(path: &Option<PathBuf>) -> Result<Vehicle> {
    let (text, name) = read_or_default(path, ("configs/vehicles/paper.toml", PAPER_VEHICLE_TOML))?;
    Vehicle::from_toml(&text).with_context(|| format!("vehicle file {name}"))
}

pub(crate) fn read_or_default(path: &Option<PathBuf>, default: (&str, &str)) -> Result<(String, String)> {
    match path {
        Some(p) => Ok((
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        )),
        None => Ok((default.1.to_string(), format!("{} (built-in)", default.0))),
    }
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let vehicle = load_vehicle(&args.vehicle)?;
    let (csv_text, csv_name) =
        read_or_default(&args.rotor_speeds, ("configs/rotor-speeds/demo.csv", DEMO_ROTOR_CSV))?;
    let schedule = parse_rotor_csv(&csv_text, &csv_name)?;
    if !(args.tol.is_finite() && args.tol > 0.0) {
        bail!("`--tol` = {} is invalid: expected a finite number > 0", args.tol);
    }
    let integrator = match args.integrator {
        IntegratorKind::Rk4 => AnyIntegrator::Rk4(Rk4),
        IntegratorKind::Euler => AnyIntegrator::Euler(Euler),
        IntegratorKind::Dopri5 => AnyIntegrator::DormandPrince(DormandPrince {
            atol: args.tol,
            rtol: args.tol,
            ..DormandPrince::default()
        }),
    };
    let opts = SimOptions {
        tick_hz: args.tick_hz,
        substep_s: args.substep_s,
        duration_s: args.duration,
        latency_s: args.latency_s,
    };
    opts.validate().context("simulation options (--tick-hz, --substep-s, --duration, --latency-s)")?;

    let start = Instant::now();
    // The CSV is written while the plant flies (a second thread formats finished rows).
    let traj = save_replay_csv(&args.out, &vehicle, &schedule, &integrator, &opts).map_err(|e| match e {
        flight::ReplayError::Dynamics(_) => anyhow::Error::new(e).context("simulation stopped"),
        e => e.into(),
    })?;
    let wall = start.elapsed().as_secs_f64();
    let last = traj.samples.last().expect("a flight has at least its initial sample");
    eprintln!(
        "simulated {:.3} s ({} ticks, {} plant evaluations) and wrote its CSV in {:.3} s; final position ({:.4}, {:.4}, {:.4}) m, attitude ({:.4}, {:.4}, {:.4}) rad",
        last.t,
        traj.samples.len() - 1,
        traj.stats.evaluations,
        wall,
        last.state[idx::POS],
        last.state[idx::POS + 1],
        last.state[idx::POS + 2],
        last.state[idx::EULER],
        last.state[idx::EULER + 1],
        last.state[idx::EULER + 2],
    );
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

fn fly(args: FlyArgs) -> Result<()> {
    use flight::config::{ExperimentConfig, STAR_TOML};
    use flight::AXES;
    use flight::trajectory::Path;
    let vehicle = load_vehicle(&args.vehicle)?;
    let (cfg_text, cfg_name) = read_or_default(&args.config, ("configs/star.toml", STAR_TOML))?;
    let cfg =
        ExperimentConfig::from_toml(&cfg_text).with_context(|| format!("experiment config {cfg_name}"))?;
    let path = Path::new(&cfg.trajectory).with_context(|| format!("experiment config {cfg_name}"))?;
    // The PINN controller closes the tuned PID cascade around its plan, as `quadpinn run` does.
    let default_controller = if args.pinn_weights.is_some() {
        (
            "configs/controllers/pid-tuned.toml",
            flight::controllers::bundled_controller("pid-tuned").expect("bundled"),
        )
    } else {
        ("configs/controllers/pid-reference.toml", control_pid::cascade::REFERENCE_PID_TOML)
    };
    let (ctl_text, ctl_name) = read_or_default(&args.controller, default_controller)?;
    let opts = cfg.sim.options();
    opts.validate().with_context(|| format!("experiment config {cfg_name}, [sim]"))?;
    let controller = control_pid::AnyController::from_toml(&ctl_text, &vehicle, 1.0 / opts.tick_hz)
        .with_context(|| format!("controller file {ctl_name}"))?;
    let conditions = fly_conditions(&args, &cfg, &opts, &vehicle)
        .with_context(|| format!("the flight's conditions (options and {cfg_name} [conditions])"))?;
    let start = Instant::now();
    let name = controller.name().to_string();
    let flight = match &args.pinn_weights {
        None => flight::fly_in(&controller, &vehicle, &path, &opts, &conditions, args.seed),
        Some(file) => {
            let Some(cascade) = controller.as_cascade().cloned() else {
                bail!("controller file {ctl_name}: the PINN controller closes a cascade (a PID, FOPID or PID+FF file)");
            };
            let text =
                std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
            let controller = flight::pinn::PinnController::from_weights(
                &text,
                &vehicle,
                &path,
                opts.tick_hz,
                cascade,
            )
            .with_context(|| format!("weights file {}", file.display()))?;
            flight::fly_controller_in(
                &controller,
                &vehicle,
                &path,
                &opts,
                &conditions,
                args.seed,
            )
        }
    }
    .context("flight stopped")?;
    let wall = start.elapsed().as_secs_f64();
    println!("| axis | MAE | MSE | ISE | max |");
    println!("| --- | --- | --- | --- | --- |");
    for (name, a) in AXES.iter().zip(&flight.metrics.axes) {
        println!("| {name} | {:.4e} | {:.4e} | {:.4e} | {:.4e} |", a.mae, a.mse, a.ise, a.max);
    }
    let u = &flight.metrics.rotors;
    eprintln!(
        "rotors: {:.1} J, largest speed {:.1} rad/s, {:.3} s saturated",
        u.energy_j, u.max_speed_rad_s, u.saturated_s
    );
    if let Some(e) = &flight.estimation {
        eprintln!(
            "estimate (what the controller flew on) against the truth: position RMS {:.3e} m (max {:.3e}), attitude RMS {:.3e} rad",
            e.position_rms_m, e.position_max_m, e.attitude_rms_rad
        );
    }
    if let Some(c) = &flight.crash {
        eprintln!(
            "CRASHED ({:?}) at {:.3} s; the metrics above include the flight after it",
            c.reason, c.t_s
        );
    }
    eprintln!(
        "{}{name}: {:.1} s flown in {:.3} s, {} of {} ticks with rotor clipping",
        if args.pinn_weights.is_some() { "PINN controller around " } else { "" },
        path.duration(),
        wall,
        flight.clipped_ticks,
        flight.record.samples.len()
    );
    if let Some(out) = &args.out {
        save_trajectory_csv(out, &flight.record)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// The conditions of `quadpinn fly`: the ideal world (or the config's `[conditions]`) changed by
/// the options.
fn fly_conditions(
    args: &FlyArgs,
    cfg: &flight::config::ExperimentConfig,
    opts: &SimOptions,
    vehicle: &Vehicle,
) -> Result<flight::conditions::Conditions> {
    use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind, SensorProfile};
    let mut c = if args.config_conditions { cfg.conditions.clone() } else { ConditionsConfig::default() };
    if let Some(e) = args.estimator {
        c.estimator = match e {
            EstimatorArg::Truth => EstimatorKind::Truth,
            EstimatorArg::Ekf => EstimatorKind::Ekf,
        };
    }
    if let Some(s) = args.sensors {
        c.sensors = match s {
            SensorsArg::Indoor => SensorProfile::Indoor,
            SensorsArg::Outdoor => SensorProfile::Outdoor,
        };
    }
    if let Some(t) = args.turbulence {
        use quad_dynamics::turbulence::Severity;
        let severity = match t {
            TurbulenceArg::Light => Severity::Light,
            TurbulenceArg::Moderate => Severity::Moderate,
            TurbulenceArg::Severe => Severity::Severe,
        };
        c.wind = flight::conditions::dryden_at(&c.wind, severity.wind_speed_6m_m_s());
    }
    if let Some(m) = args.mass_factor {
        c.mismatch.mass_factor = m;
    }
    if let Some(f) = args.thrust_factor {
        c.mismatch.thrust_coeff_factor = f;
    }
    if let Some(l) = args.latency_s {
        c.mismatch.latency_s = l;
    }
    if let Some(f) = args.motor_slowdown {
        c.mismatch.motor_time_factor = f;
    }
    Ok(Conditions::new(c, opts, vehicle)?)
}

fn run_main(args: RunArgs) -> Result<()> {
    use flight::config::{ExperimentConfig, STAR_TOML};
    use experiments::bench::RunProgress;
    use experiments::main_job::{csv, markdown, run};
    use flight::config::prepare;
    let (cfg_text, cfg_name) = read_or_default(&args.config, ("configs/star.toml", STAR_TOML))?;
    let mut cfg =
        ExperimentConfig::from_toml(&cfg_text).with_context(|| format!("experiment config {cfg_name}"))?;
    if let Some(e) = args.epochs {
        cfg.run.epochs = e;
    }
    let (vehicle_text, vehicle_name) =
        read_or_default(&args.vehicle, ("configs/vehicles/paper.toml", PAPER_VEHICLE_TOML))?;
    let vehicle =
        Vehicle::from_toml(&vehicle_text).with_context(|| format!("vehicle file {vehicle_name}"))?;
    let read = |name: &str| if name.ends_with(".toml") { std::fs::read_to_string(name).ok() } else { None };
    // Every check before any work starts.
    prepare(&cfg, &vehicle, &read).with_context(|| format!("experiment config {cfg_name}"))?;
    let revision = git_revision();
    let started =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    // run-<unix s>, or run-<unix s>-2, -3, ... when runs start in the same second.
    let dir = (1..)
        .map(|k| {
            args.out_dir.join(if k == 1 { format!("run-{started}") } else { format!("run-{started}-{k}") })
        })
        .find(|d| !d.exists())
        .expect("a free name");
    // One bar per training (they run side by side); without a terminal, plain lines instead.
    let multi = indicatif::MultiProgress::new();
    let style = indicatif::ProgressStyle::with_template(
        "{prefix:8} {bar:30} {pos}/{len} epochs {msg} ({elapsed}, eta {eta})",
    )
    .expect("valid template");
    let bars: std::sync::Mutex<Vec<(flight::config::RunOptimizer, indicatif::ProgressBar)>> =
        Default::default();
    let every = (cfg.run.epochs / 10).max(1);
    let t0 = Instant::now();
    let rows = run(&cfg, &vehicle, &read, &|p| match p {
        RunProgress::Phase(s) => {
            if multi.is_hidden() {
                eprintln!("{s}")
            } else {
                let _ = multi.println(&s);
            }
        }
        RunProgress::Epoch { optimizer, epoch, total, loss } => {
            if multi.is_hidden() {
                if epoch % every == 0 || epoch == total {
                    eprintln!(
                        "{}: epoch {epoch}/{total}, loss {loss:.4e} ({:.0} s)",
                        optimizer.label(),
                        t0.elapsed().as_secs_f64()
                    );
                }
                return;
            }
            if epoch % 50 != 0 && epoch != total {
                return;
            }
            let mut bars = bars.lock().expect("no panic while holding the bars");
            let bar = match bars.iter().find(|(o, _)| *o == optimizer) {
                Some((_, b)) => b.clone(),
                None => {
                    let b = multi.add(indicatif::ProgressBar::new(total as u64));
                    b.set_style(style.clone());
                    b.set_prefix(optimizer.label());
                    bars.push((optimizer, b.clone()));
                    b
                }
            };
            bar.set_position(epoch as u64);
            bar.set_message(format!("loss {loss:.3e}"));
        }
    })?;
    for (_, b) in bars.lock().expect("no panic while holding the bars").iter() {
        b.finish_and_clear();
    }
    let table = markdown(&rows);
    print!("{table}");
    let meta = serde_json::json!({
        "config": cfg_name,
        "vehicle": vehicle_name,
        "seed": cfg.run.seed,
        "git_revision": revision,
        "started_unix_s": started,
        "wall_s": t0.elapsed().as_secs_f64(),
        "rows": rows,
    });
    let write_text = |name: &str, text: &str| write_bytes(&dir.join(name), text.as_bytes());
    write_text(
        "summary.md",
        &format!(
            "# quadpinn run {started}

config {cfg_name}, vehicle {vehicle_name}, seed {}, git {revision}

{table}",
            cfg.run.seed
        ),
    )?;
    write_text("metrics.csv", &csv(&rows))?;
    write_text("metrics.json", &serde_json::to_string_pretty(&meta)?)?;
    write_text("config.toml", &toml::to_string(&cfg).context("serializing the resolved config")?)?;
    write_text("vehicle.toml", &vehicle_text)?;
    for r in &rows {
        if let Some(rec) = &r.record {
            save_trajectory_csv(&dir.join("trajectories").join(format!("{}.csv", slug(&r.model))), rec)?;
        }
        if let Some(w) = &r.weights {
            write_bytes(&dir.join("weights").join(format!("{}.txt", slug(&r.model))), w.as_bytes())?;
        }
    }
    write_figures(&dir, &cfg, &vehicle, &rows)?;
    eprintln!("wrote {} in {:.1} s", dir.display(), t0.elapsed().as_secs_f64());
    Ok(())
}

/// Figures 4 (paths), 5 (states of the best PID-type and the best PINN flight) and 6-9 (errors).
fn write_figures(
    dir: &Path,
    cfg: &flight::config::ExperimentConfig,
    vehicle: &Vehicle,
    rows: &[experiments::bench::RunRow],
) -> Result<()> {
    use experiments::figures::{Series, errors_figure, path_figure, states_figure};
    let path = flight::trajectory::Path::new(&cfg.trajectory)?;
    let model = control_pid::FlatModel::of(vehicle);
    let flown: Vec<(&experiments::bench::RunRow, Series)> = rows
        .iter()
        .filter_map(|r| r.record.as_ref().map(|rec| (r, Series { name: r.model.as_str(), record: rec })))
        .collect();
    let all: Vec<Series> = flown.iter().map(|f| f.1).collect();
    let xy_mae =
        |r: &experiments::bench::RunRow| r.metrics.map_or(f64::INFINITY, |m| m.axes[0].mae + m.axes[1].mae);
    let best = |pinn: bool| {
        flown
            .iter()
            .filter(|f| f.0.model.starts_with("PINN") == pinn)
            .min_by(|a, b| xy_mae(a.0).total_cmp(&xy_mae(b.0)))
            .map(|f| f.1)
    };
    let pair: Vec<Series> = [best(false), best(true)].into_iter().flatten().collect();
    for (name, svg) in [
        ("fig4_path.svg", path_figure(&path, &all)?),
        ("fig5_states.svg", states_figure(&path, &model, &pair)?),
        ("fig6_errors.svg", errors_figure(&path, &model, &all)?),
    ] {
        write_bytes(&dir.join(name), svg.as_bytes())?;
    }
    Ok(())
}

/// The git revision of the working tree, with `-dirty` when tracked files have changes.
pub(crate) fn git_revision() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short", "HEAD"]) {
        Some(rev) => {
            let dirty =
                git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        None => "unknown".to_string(),
    }
}

fn tune(args: TuneArgs) -> Result<()> {
    use control_pid::RawController;
    use flight::config::{ExperimentConfig, STAR_TOML};
    use flight::trajectory::Path;
    use experiments::tune::{filter_knobs, gain_knobs, lqr_knobs, order_knobs, se3_knobs, tune_in};
    if args.max_evals == 0 {
        bail!("`--max-evals` = 0 is invalid: expected at least 1");
    }
    let vehicle = load_vehicle(&args.vehicle)?;
    let (cfg_text, cfg_name) = read_or_default(&args.config, ("configs/star.toml", STAR_TOML))?;
    let cfg =
        ExperimentConfig::from_toml(&cfg_text).with_context(|| format!("experiment config {cfg_name}"))?;
    let path = Path::new(&cfg.trajectory).with_context(|| format!("experiment config {cfg_name}"))?;
    let opts = cfg.sim.options();
    let text =
        std::fs::read_to_string(&args.from).with_context(|| format!("reading {}", args.from.display()))?;
    let start = RawController::from_toml(&text)
        .with_context(|| format!("controller file {}", args.from.display()))?;
    let start = if args.rescale { start.rescaled(&Vehicle::paper(), &vehicle) } else { start };
    control_pid::AnyController::new(start.clone(), &vehicle, 1.0 / opts.tick_hz)
        .with_context(|| format!("controller file {}", args.from.display()))?;
    let cascade_knobs = match args.knobs {
        KnobSet::Gains => gain_knobs(),
        KnobSet::Orders => order_knobs(),
        KnobSet::GainsAndOrders => gain_knobs().into_iter().chain(order_knobs()).collect(),
        KnobSet::GainsAndFilters => gain_knobs().into_iter().chain(filter_knobs()).collect(),
        KnobSet::All => gain_knobs().into_iter().chain(filter_knobs()).chain(order_knobs()).collect(),
    };
    let knob_name = args.knobs.to_possible_value().expect("no skipped knob sets");
    let knob_name = knob_name.get_name();
    if !matches!(start, RawController::Cascade(_)) && !matches!(args.knobs, KnobSet::Gains) {
        bail!(
            "`--knobs {knob_name}`: a `{}` controller file has no loops, filters or orders; use `--knobs gains` (its gains or weights)",
            start.kind().as_str()
        );
    }
    let realistic = if args.realistic {
        if cfg.conditions.is_ideal() {
            bail!("`--realistic`: the experiment config {cfg_name} has no non-ideal [conditions] section");
        }
        Some(
            flight::conditions::Conditions::new(cfg.conditions.clone(), &opts, &vehicle)
                .with_context(|| format!("experiment config {cfg_name}, [conditions]"))?,
        )
    } else {
        None
    };
    let bar = indicatif::ProgressBar::new(args.max_evals as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} evaluations, best cost {msg} ({elapsed})",
        )
        .expect("valid template"),
    );
    let revision = git_revision(); // before anything is written
    let t0 = Instant::now();
    let mut progress = |n: usize, v: usize, c: f64| {
        bar.set_position(n as u64);
        bar.set_message(format!("{c:.4e} (margin violation and realistic clipping {v} ticks)"));
    };
    let (world, evals) = (realistic.as_ref(), args.max_evals);
    let result = match &start {
        RawController::Cascade(r) => {
            tune_in(r, &cascade_knobs, &vehicle, &path, &opts, world, evals, &mut progress)?
                .map(RawController::Cascade)
        }
        RawController::Se3(r) => {
            tune_in(r, &se3_knobs(), &vehicle, &path, &opts, world, evals, &mut progress)?
                .map(RawController::Se3)
        }
        RawController::Lqr(r) => {
            tune_in(r, &lqr_knobs(r), &vehicle, &path, &opts, world, evals, &mut progress)?
                .map(RawController::Lqr)
        }
    };
    bar.finish_and_clear();
    let mut best = result.best.clone();
    let (name, provenance) = best.label_mut();
    *name = args.name.clone().unwrap_or_else(|| format!("{}-tuned", start.name()));
    *provenance = format!(
        "tuned by `quadpinn tune --from {} --knobs {} --max-evals {}{}` on {} (git {}): cost {:.4e} -> {:.4e} in {} evaluations; every kept candidate flew cleanly with 2 ms extra latency and 1.5x slower motors; clipped ticks at 3 ms and 1.5x: {}{}",
        args.from.display(),
        knob_name,
        args.max_evals,
        if args.realistic { " --realistic" } else { "" },
        cfg_name,
        revision,
        result.start_cost,
        result.evaluation.cost,
        result.evaluations,
        result.evaluation.margin_violation,
        if args.realistic {
            format!(
                "; ranked by the flights in [conditions] `{}` (seeds 0, 1; clipped ticks {})",
                cfg.conditions.label(),
                result.evaluation.realistic_clipped
            )
        } else {
            String::new()
        }
    );
    write_bytes(&args.out, best.to_toml().as_bytes())?;
    let m = &result.evaluation.nominal.metrics.axes;
    eprintln!(
        "cost {:.4e} -> {:.4e} in {} evaluations ({:.1} s); MAE x {:.3e} y {:.3e} z {:.3e} m, roll {:.3e} pitch {:.3e} yaw {:.3e} rad; wrote {}",
        result.start_cost,
        result.evaluation.cost,
        result.evaluations,
        t0.elapsed().as_secs_f64(),
        m[0].mae,
        m[1].mae,
        m[2].mae,
        m[3].mae,
        m[4].mae,
        m[5].mae,
        args.out.display()
    );
    Ok(())
}

fn optbench(args: OptbenchArgs) -> Result<()> {
    if args.starts == 0 || args.max_steps == 0 {
        bail!("`--starts` and `--max-steps` must be at least 1 (got {} and {})", args.starts, args.max_steps);
    }
    if !(args.tol.is_finite() && args.tol > 0.0) {
        bail!("`--tol` = {} is invalid: expected a finite number > 0", args.tol);
    }
    let cfg = experiments::optbench::OptBenchConfig {
        starts: args.starts,
        max_steps: args.max_steps,
        tol: args.tol,
        seed: args.seed,
    };
    let start = Instant::now();
    let rows = experiments::optbench::run(&cfg);
    print!("{}", experiments::optbench::to_markdown(&rows));
    eprintln!(
        "{} runs in {:.1} s",
        rows.iter().map(|r| r.runs).sum::<usize>(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
