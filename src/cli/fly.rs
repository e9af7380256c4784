//! `quadpinn fly`: fly a controller file (or a PINN's weights around a cascade) along a
//! trajectory under the options' conditions and print the paper's metrics.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use experiments::replay::save_trajectory_csv;
use quad_dynamics::{SimOptions, Vehicle};

use super::{load_vehicle, read_or_default};

#[derive(clap::Args)]
pub struct FlyArgs {
    /// Controller file (TOML); default: configs/controllers/pid-reference.toml (compiled in)
    #[arg(long)]
    controller: Option<PathBuf>,
    /// Experiment config with the trajectory and rates; default: configs/star.toml (compiled in)
    #[arg(long)]
    config: Option<PathBuf>,
    /// Vehicle parameters (TOML); default: the paper's vehicle (compiled in)
    #[arg(long, conflicts_with = "model")]
    vehicle: Option<PathBuf>,
    /// Fly an identified or learned model instead of a vehicle: a model file written by
    /// `quadpinn identify --model-out` (the controller is built for the model's vehicle; the
    /// flight ticks at the model's rate, in the ideal world with --latency-s at most)
    #[arg(long, conflicts_with_all = ["pinn_weights", "config_conditions", "estimator", "sensors", "turbulence", "mass_factor", "thrust_factor", "motor_slowdown"])]
    model: Option<PathBuf>,
    /// An MPC controller file is built for this vehicle (TOML: its prediction model, flatness
    /// reference, mixer and limits) while the plant flies --vehicle: the MPC on an identified or
    /// otherwise different model of the vehicle
    #[arg(long, conflicts_with_all = ["model", "pinn_weights"])]
    mpc_model: Option<PathBuf>,
    /// Controller rate, Hz (default: the config's [sim] tick_hz)
    #[arg(long)]
    tick_hz: Option<f64>,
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
    /// Fly a trained RL policy (a policy file, flight::rl::policy; python/examples/export_policy.py
    /// writes one from Stable-Baselines3's PPO) instead of --controller: it acts at its own tick
    /// (a multiple of the flight's) and holds its commands in between
    #[arg(long, conflicts_with_all = ["model", "pinn_weights", "mpc_model"])]
    policy: Option<PathBuf>,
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

pub fn main(args: FlyArgs) -> Result<()> {
    use flight::AXES;
    use flight::config::{ExperimentConfig, STAR_TOML};
    use flight::trajectory::Path;
    use quad_dynamics::SteppedPlant;
    let model = match &args.model {
        None => None,
        Some(file) => {
            let text =
                std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
            let m = sysid::FlightModel::from_json(&text)
                .with_context(|| format!("model file {}", file.display()))?;
            eprintln!("flying the model {} ({}) at its {} Hz", m.name(), m.provenance(), 1.0 / m.step_s());
            Some(m)
        }
    };
    let vehicle = match &model {
        Some(m) => m.vehicle().clone(),
        None => load_vehicle(&args.vehicle)?,
    };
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
    let mut opts = cfg.sim.options();
    if let Some(hz) = args.tick_hz {
        opts.tick_hz = hz;
    } else if let Some(m) = &model {
        opts.tick_hz = 1.0 / m.step_s();
    }
    opts.validate().with_context(|| format!("experiment config {cfg_name}, [sim] (and --tick-hz)"))?;
    let design = match &args.mpc_model {
        None => vehicle.clone(),
        Some(_) => load_vehicle(&args.mpc_model)?,
    };
    let controller = control_pid::AnyController::from_toml(&ctl_text, &design, 1.0 / opts.tick_hz)
        .with_context(|| format!("controller file {ctl_name}"))?;
    if let Some(file) = &args.mpc_model {
        if controller.kind() != control_pid::ControllerKind::Mpc {
            bail!(
                "`--mpc-model {}`: the controller file {ctl_name} is a `{}` controller, not `mpc`",
                file.display(),
                controller.kind().as_str()
            );
        }
        eprintln!(
            "the MPC predicts with the vehicle {:?} of {}; the plant flies {:?}",
            design.name,
            file.display(),
            vehicle.name
        );
    }
    let conditions = fly_conditions(&args, &cfg, &opts, &vehicle)
        .with_context(|| format!("the flight's conditions (options and {cfg_name} [conditions])"))?;
    let start = Instant::now();
    let mut name = controller.name().to_string();
    let flight = match (&args.policy, &args.pinn_weights, &model) {
        (Some(file), _, _) => {
            let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
            let policy = flight::rl::policy::Policy::from_toml(&text)
                .with_context(|| format!("policy file {}", file.display()))?;
            let ratio = policy.dt_s * opts.tick_hz;
            if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
                bail!(
                    "policy file {}: its tick ({} s) is not a whole number of the flight's ({} s): pass --tick-hz",
                    file.display(),
                    policy.dt_s,
                    1.0 / opts.tick_hz
                );
            }
            name = format!("policy ({})", file.display());
            let controller = flight::rl::policy::PolicyController::new(policy, &vehicle, path.clone());
            flight::fly_controller_in(&controller, &vehicle, &path, &opts, &conditions, args.seed)
        }
        (None, _, Some(m)) => flight::fly_stepped(&controller, m, &path, &opts, &conditions),
        (None, None, None) => flight::fly_in(&controller, &vehicle, &path, &opts, &conditions, args.seed),
        (None, Some(file), None) => {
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
            "estimate (what the controller flew on) against the truth: position RMS {:.3e} m (max {:.3e}), attitude RMS {:.3e} rad; fixes applied {}, refused {}{}",
            e.position_rms_m,
            e.position_max_m,
            e.attitude_rms_rad,
            e.fixes_applied,
            e.fixes_refused,
            if e.gate_reopened > 0 {
                format!(" (the gate timed out {} times)", e.gate_reopened)
            } else {
                String::new()
            }
        );
    }
    if let Some(e) = &flight.estimation {
        let f = &e.faults;
        if f.mocap_occluded
            + f.mocap_dropped
            + f.mocap_glitched
            + f.gnss_lost
            + f.gnss_jumped
            + f.imu_saturated
            > 0
        {
            eprintln!(
                "sensor faults: motion capture {} occluded, {} dropped, {} glitched; GNSS {} lost, {} jumped; \
                 IMU {} samples saturated; the filter was unhealthy {:.2} s (largest position sigma {:.3} m)",
                f.mocap_occluded,
                f.mocap_dropped,
                f.mocap_glitched,
                f.gnss_lost,
                f.gnss_jumped,
                f.imu_saturated,
                e.unhealthy_s,
                e.position_sigma_max_m
            );
        }
    }
    if let Some(t) = flight.failsafe_s {
        match flight.landed_s {
            Some(l) => eprintln!("FAILSAFE at {t:.3} s (the estimate unhealthy): landed at {l:.3} s"),
            None => eprintln!(
                "FAILSAFE at {t:.3} s (the estimate unhealthy): the landing did not touch down softly"
            ),
        }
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
