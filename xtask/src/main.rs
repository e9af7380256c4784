//! `cargo xtask`: project tasks. `ablate` runs the ablation grid of the paper's Tables 1-8 (or a
//! shard of it) and `report` turns one or several result directories into the tables and figures.
//! The work is done by `experiments::grid` and `experiments::report`; this is the command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use experiments::grid::{ABLATION_TOML, AblateOptions, Grid, GridConfig, GridEvent, Shard, ablate};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "quadpinn project tasks", arg_required_else_help = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the ablation grid (activation x depth x optimizer x {paper, tuned} x seeds, and the
    /// baselines); each run's result is written as it finishes
    Ablate(AblateArgs),
    /// Build the paper's eight tables (mean and spread over seeds, the paper's numbers beside) and
    /// the figures from one or several result directories (shards of one grid)
    Report(ReportArgs),
}

#[derive(clap::Args)]
struct AblateArgs {
    /// Grid file [default: configs/ablation.toml, compiled in]
    #[arg(long)]
    grid: Option<PathBuf>,
    /// Runs in parallel (each run uses one thread) [default: the number of cores]
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    jobs: Option<u64>,
    /// Seeds per cell (replaces grid.seeds)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: Option<u64>,
    /// Training epochs (replaces run.epochs)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    epochs: Option<u64>,
    /// Run only the i-th of n shards (1 <= i <= n), e.g. 2/8
    #[arg(long, value_name = "I/N", default_value = "1/1")]
    shard: Shard,
    /// Keep the finished runs in --out and run the rest
    #[arg(long)]
    resume: bool,
    /// Results directory
    #[arg(long, default_value = "results/ablation")]
    out: PathBuf,
    /// Vehicle file (TOML) every run is built for and flies; recorded in --out as vehicle.toml
    /// [default: the paper's vehicle, compiled in]
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ReportArgs {
    /// Result directories of `cargo xtask ablate` (several: the shards of one grid)
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Where the report goes [default: DIR/report of the first directory]
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Ablate(args) => run_ablate(args),
        Command::Report(args) => run_report(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run_ablate(args: AblateArgs) -> Result<()> {
    let (text, name) = match &args.grid {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (ABLATION_TOML.to_string(), "configs/ablation.toml".to_string()),
    };
    let mut cfg = GridConfig::from_toml(&text).with_context(|| format!("grid file {name}"))?;
    if let Some(s) = args.seeds {
        cfg.grid.seeds = s as usize;
    }
    if let Some(e) = args.epochs {
        cfg.run.epochs = e as usize;
    }
    let read = |c: &str| if c.ends_with(".toml") { std::fs::read_to_string(c).ok() } else { None };
    let (vehicle_text, vehicle_name) = match &args.vehicle {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        ),
        None => {
            (quad_dynamics::params::PAPER_VEHICLE_TOML.to_string(), "configs/vehicles/paper.toml".to_string())
        }
    };
    let vehicle = quad_dynamics::Vehicle::from_toml(&vehicle_text)
        .with_context(|| format!("vehicle file {vehicle_name}"))?;
    let grid = Grid::new(cfg, vehicle, &read).with_context(|| format!("grid file {name}"))?;
    experiments::grid::claim_vehicle(&args.out, &vehicle_text)?;
    let jobs =
        args.jobs.map_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()), |j| j as usize);
    let opts = AblateOptions { jobs, shard: args.shard, resume: args.resume, out: args.out.clone() };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ({elapsed}, eta {eta}) {msg}")
            .expect("valid template"),
    );
    // A log line above the bar, or on stderr when there is no terminal to draw the bar on.
    let log = |line: String| if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) };
    let t0 = std::time::Instant::now();
    let summary = ablate(&grid, &opts, &|e| match e {
        GridEvent::Start { sweeps, runs, skipped } => {
            bar.set_length((sweeps + runs) as u64);
            log(format!(
                "shard {} of {name}: {sweeps} sweeps and {runs} runs on {jobs} threads ({skipped} finished runs kept) -> {}",
                opts.shard,
                opts.out.display()
            ));
        }
        GridEvent::Done { id, summary } => {
            bar.inc(1);
            log(format!("{id}: {summary}"));
            bar.set_message(id);
        }
        GridEvent::SetAside { file, message } => {
            log(format!(
                "warning: a kept record does not parse ({message}); set aside as {}, computed again",
                file.display()
            ));
        }
    })?;
    bar.finish_and_clear();
    eprintln!(
        "{} runs and {} sweeps computed, {} kept, in {:.1} s; tables: cargo xtask report {}",
        summary.computed.len(),
        summary.sweeps.len(),
        summary.skipped,
        t0.elapsed().as_secs_f64(),
        opts.out.display()
    );
    Ok(())
}

fn run_report(args: ReportArgs) -> Result<()> {
    let report = experiments::grid::report::build(&args.dirs)?;
    let out = args.out.unwrap_or_else(|| args.dirs[0].join("report"));
    report.write(&out).with_context(|| format!("writing the report to {}", out.display()))?;
    print!("{}", report.markdown);
    eprintln!("wrote {}", out.display());
    Ok(())
}
