//! `quadpinn learned-mpc`: the loop from flight logs to better flight (the logic is
//! experiments::learned).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use experiments::learned::report::build_report;
use experiments::learned::{
    LEARNED_MPC_TOML, LearnedConfig, LearnedEvent, LearnedOptions, LearnedStudy, load, run_study,
};
use experiments::store::write_bytes;
use quad_dynamics::params::RawVehicle;

use super::{git_revision, read_or_default};

#[derive(clap::Args)]
pub struct LearnedArgs {
    /// Study file (TOML); default: configs/learned-mpc.toml (compiled in)
    config: Option<PathBuf>,
    /// Results directory
    #[arg(long, default_value = "results/learned-mpc")]
    out: PathBuf,
    /// Flights in parallel (default: the available cores)
    #[arg(long)]
    jobs: Option<usize>,
    /// Override the held-out seeds of a condition with noise
    #[arg(long)]
    seeds: Option<usize>,
    /// Keep the logs and finished flights of the directory and run the rest
    #[arg(long)]
    resume: bool,
    /// Only write the report of an existing results directory
    #[arg(long)]
    report_only: bool,
    /// The nominal vehicle (TOML) every controller is designed for and the identification
    /// starts from; the true vehicle is it with the study's [truth]; default: the paper's
    /// vehicle (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

pub fn main(args: LearnedArgs) -> Result<()> {
    let (text, name) = read_or_default(&args.config, ("configs/learned-mpc.toml", LEARNED_MPC_TOML))?;
    let mut cfg = LearnedConfig::from_toml(&text).with_context(|| format!("study file {name}"))?;
    if let Some(s) = args.seeds {
        cfg.test.seeds = s;
    }
    if args.jobs == Some(0) {
        bail!("`--jobs` = 0 is invalid: expected at least 1");
    }
    let (vehicle_text, vehicle_name) = read_or_default(
        &args.vehicle,
        ("configs/vehicles/paper.toml", quad_dynamics::params::PAPER_VEHICLE_TOML),
    )?;
    let raw: RawVehicle =
        toml::from_str(&vehicle_text).with_context(|| format!("vehicle file {vehicle_name}"))?;
    let read = |n: &str| if n.ends_with(".toml") { std::fs::read_to_string(n).ok() } else { None };
    if args.report_only {
        let (cfg, _) =
            load(&args.out).with_context(|| format!("results directory {}", args.out.display()))?;
        let study = LearnedStudy::new(cfg, &raw, &read).context("the directory's study.toml")?;
        return write_report(&study, &args.out);
    }
    let study = LearnedStudy::new(cfg, &raw, &read).with_context(|| format!("study file {name}"))?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = LearnedOptions { jobs, resume: args.resume, out: args.out.clone() };
    let bar = super::study_bar();
    let say = |s: String| if bar.is_hidden() { eprintln!("{s}") } else { bar.println(s) };
    let t0 = Instant::now();
    let (_, flown) = run_study(&study, &opts, &|e| match e {
        LearnedEvent::Logs { todo, kept } => say(format!(
            "flying {todo} training trajectories on the true vehicle ({kept} logs kept in {})",
            args.out.join("logs").display()
        )),
        LearnedEvent::Fitted(s) => {
            say(format!(
                "identified from {} rows: motor lag {:.1} ms of order {}, thrust/weight {:.2}; hybrid {} epochs (best {}), validation one-step RMSE linear {:.3} -> {:.3} m/s^2, angular {:.2} -> {:.2} rad/s^2",
                s.rows,
                s.motor_tau_s * 1e3,
                s.motor_order,
                s.thrust_to_weight,
                s.hybrid_epochs.0,
                s.hybrid_epochs.1,
                s.validation_physics.0,
                s.validation_hybrid.0,
                s.validation_physics.1,
                s.validation_hybrid.1
            ));
            for p in &s.parameters {
                say(format!("  {p}"));
            }
        }
        LearnedEvent::Flights { todo, skipped } => {
            say(format!("{todo} held-out flights to fly ({skipped} kept)"));
            bar.set_length(todo as u64);
            bar.set_message("flights");
        }
        LearnedEvent::Flown => {
            bar.inc(1);
            if bar.is_hidden() && bar.position().is_multiple_of(100) {
                eprintln!("{} of {} flights", bar.position(), bar.length().unwrap_or(0));
            }
        }
        LearnedEvent::SetAside { file, message } => say(format!(
            "warning: a kept record does not parse ({message}); set aside as {}, flown again",
            file.display()
        )),
    })?;
    bar.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    eprintln!("flew {flown} held-out flights in {wall_s:.1} s with {jobs} jobs");
    super::write_invocation(&args.out, &name, &vehicle_name, jobs, flown, wall_s)?;
    write_report(&study, &args.out)
}

fn write_report(study: &LearnedStudy, dir: &Path) -> Result<()> {
    let (_, flights) = load(dir).with_context(|| format!("results directory {}", dir.display()))?;
    let rep = build_report(study, &flights);
    let out = dir.join("report");
    let md = rep.markdown();
    write_bytes(&out.join("learned-mpc.md"), md.as_bytes())?;
    write_bytes(&out.join("learned-mpc.csv"), rep.csv().as_bytes())?;
    write_bytes(&out.join("learned-mpc.json"), serde_json::to_string_pretty(&rep)?.as_bytes())?;
    use experiments::html::Block;
    let mut blocks = experiments::html::table_blocks(&md, "The loop from logs to better flight");
    let summary = rep.figure()?;
    write_bytes(&out.join("summary.svg"), summary.as_bytes())?;
    blocks.insert(
        0,
        Block::Figure {
            file: "summary.svg".into(),
            caption: "Every controller's position error on every held-out trajectory and condition".into(),
            svg: summary,
        },
    );
    let trajectories: Vec<String> = study.test_paths().iter().map(|p| p.name.clone()).collect();
    let conditions: Vec<String> = study.conditions().iter().map(|c| c.name.clone()).collect();
    let models = rep.models_figure(&trajectories, &conditions, &study.config().test.models)?;
    write_bytes(&out.join("models.svg"), models.as_bytes())?;
    blocks.insert(
        0,
        Block::Figure {
            file: "models.svg".into(),
            caption: "The MPC's position error against the model it predicts with, the other controllers as level lines".into(),
            svg: models,
        },
    );
    let provenance = [
        ("trajectories", study.test_paths().len().to_string()),
        ("conditions", study.conditions().len().to_string()),
        ("controllers", study.controllers().len().to_string()),
        ("flights", flights.len().to_string()),
        ("git revision (the report)", git_revision()),
    ];
    let files = ["learned-mpc.md", "learned-mpc.csv", "learned-mpc.json"].map(String::from);
    let page = experiments::html::page(&experiments::html::Page {
        title: "quadpinn: the loop from logs to better flight",
        provenance: &provenance,
        blocks: &blocks,
        files: &files,
    });
    write_bytes(&out.join("index.html"), page.as_bytes())?;
    print!("{md}");
    eprintln!("wrote {}", out.display());
    Ok(())
}
