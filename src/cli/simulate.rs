//! `quadpinn simulate`: replay rotor commands from a hover and write the trajectory CSV (the
//! replay is flight::replay; the file, written while the plant flies, experiments::replay).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use experiments::replay::save_replay_csv;
use flight::replay::parse_rotor_csv;
use quad_dynamics::state::idx;
use quad_dynamics::{AnyIntegrator, DormandPrince, Euler, Rk4, SimOptions};

use super::{load_vehicle, read_or_default};

/// The bundled rotor command file that `quadpinn simulate` replays by default.
const DEMO_ROTOR_CSV: &str = include_str!("../../configs/rotor-speeds/demo.csv");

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
pub struct SimulateArgs {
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

pub fn main(args: SimulateArgs) -> Result<()> {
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
