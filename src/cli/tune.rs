//! `quadpinn tune`: the coordinate search of experiments::tune on a controller file, with a
//! progress bar; the tuned file written with its provenance.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use experiments::store::write_bytes;
use quad_dynamics::Vehicle;

use super::{git_revision, load_vehicle, read_or_default};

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
pub struct TuneArgs {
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

pub fn main(args: TuneArgs) -> Result<()> {
    use control_pid::RawController;
    use experiments::tune::{
        filter_knobs, gain_knobs, lqr_knobs, mpc_knobs, order_knobs, se3_knobs, tune_in,
    };
    use flight::config::{ExperimentConfig, STAR_TOML};
    use flight::trajectory::Path;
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
        RawController::Mpc(r) => {
            tune_in(r, &mpc_knobs(), &vehicle, &path, &opts, world, evals, &mut progress)?
                .map(RawController::Mpc)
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
