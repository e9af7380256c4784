//! `quadpinn`: the command-line program of the quadpinn workspace.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use experiments::replay::{parse_rotor_csv, replay, write_trajectory_csv};
use quad_dynamics::params::PAPER_VEHICLE_TOML;
use quad_dynamics::state::idx;
use quad_dynamics::{AnyIntegrator, DormandPrince, Euler, Rk4, SimOptions, Vehicle};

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
    /// Replay piecewise-constant rotor speed commands from a hover at the origin and write the trajectory
    Simulate(SimulateArgs),
    /// Minimize classical test functions with every optimizer from seeded random starts and print a Markdown table
    Optbench(OptbenchArgs),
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
        Command::Optbench(args) => optbench(args),
    }
}

fn read_or_default(path: &Option<PathBuf>, default: &'static str) -> Result<(String, String)> {
    match path {
        Some(p) => Ok((
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        )),
        None => Ok((default.to_string(), String::from("(built-in)"))),
    }
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let (vehicle_text, vehicle_name) = read_or_default(&args.vehicle, PAPER_VEHICLE_TOML)?;
    let vehicle =
        Vehicle::from_toml(&vehicle_text).with_context(|| format!("vehicle file {vehicle_name}"))?;
    let (csv_text, csv_name) = read_or_default(&args.rotor_speeds, DEMO_ROTOR_CSV)?;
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
    let traj = replay(&vehicle, &schedule, &integrator, &opts).context("simulation stopped")?;
    let wall = start.elapsed().as_secs_f64();

    write_atomically(&args.out, |f| Ok(write_trajectory_csv(f, &traj)?))?;
    let last = traj.samples.last().expect("a flight has at least its initial sample");
    eprintln!(
        "simulated {:.3} s ({} ticks, {} plant evaluations) in {:.3} s; final position ({:.4}, {:.4}, {:.4}) m, attitude ({:.4}, {:.4}, {:.4}) rad",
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

/// Writes through a temporary file in the same folder, then renames: no half-written outputs.
fn write_atomically(path: &Path, write: impl FnOnce(&mut std::fs::File) -> Result<()>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    write(&mut f).with_context(|| format!("writing {}", tmp.display()))?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
