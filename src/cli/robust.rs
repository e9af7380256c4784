//! `quadpinn robust`: the robustness study's command line (the logic is experiments::robust).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use experiments::robust::report::{self, Report};
use experiments::robust::{ROBUST_TOML, RobustConfig, RobustOptions, Study, StudyEvent, load, run_study};
use experiments::store::write_bytes;
use quad_dynamics::Vehicle;

use super::read_or_default;

#[derive(clap::Args)]
pub struct RobustArgs {
    /// Study file (TOML); default: configs/robust.toml (compiled in)
    config: Option<PathBuf>,
    /// Results directory
    #[arg(long, default_value = "results/robust")]
    out: PathBuf,
    /// Flights in parallel (default: the available cores)
    #[arg(long)]
    jobs: Option<usize>,
    /// Override the study's seeds per condition and controller
    #[arg(long)]
    seeds: Option<usize>,
    /// Override the PINN training epochs
    #[arg(long)]
    epochs: Option<usize>,
    /// Keep the finished flights (and trained PINNs) of the directory and run the rest
    #[arg(long)]
    resume: bool,
    /// Only write the report of an existing results directory
    #[arg(long)]
    report_only: bool,
    /// Vehicle parameters (TOML) every controller is built for and the plant flies (before the
    /// conditions' mismatch); default: the paper's vehicle (compiled in)
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

pub fn main(args: RobustArgs) -> Result<()> {
    let (text, name) = read_or_default(&args.config, ("configs/robust.toml", ROBUST_TOML))?;
    let mut cfg = RobustConfig::from_toml(&text).with_context(|| format!("study file {name}"))?;
    if let Some(s) = args.seeds {
        cfg.study.seeds = s;
    }
    if let Some(e) = args.epochs {
        if e == 0 {
            bail!("`--epochs` = 0 is invalid: expected at least 1");
        }
        cfg.run.epochs = e;
    }
    if args.jobs == Some(0) {
        bail!("`--jobs` = 0 is invalid: expected at least 1");
    }
    let (vehicle_text, vehicle_name) = read_or_default(
        &args.vehicle,
        ("configs/vehicles/paper.toml", quad_dynamics::params::PAPER_VEHICLE_TOML),
    )?;
    let vehicle =
        Vehicle::from_toml(&vehicle_text).with_context(|| format!("vehicle file {vehicle_name}"))?;
    let read = |n: &str| if n.ends_with(".toml") { std::fs::read_to_string(n).ok() } else { None };
    if args.report_only {
        let (cfg, _, _) =
            load(&args.out).with_context(|| format!("results directory {}", args.out.display()))?;
        let study = Study::new(cfg, &vehicle, &read).context("the directory's study.toml")?;
        return write_report(&study, &args.out);
    }
    let study = Study::new(cfg, &vehicle, &read).with_context(|| format!("study file {name}"))?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = RobustOptions { jobs, resume: args.resume, out: args.out.clone() };
    // The vehicle is part of the study: a directory holds the flights of one vehicle.
    let vehicle_file = args.out.join("vehicle.toml");
    match std::fs::read_to_string(&vehicle_file) {
        Ok(old) if old != vehicle_text => {
            bail!(
                "{} holds a study of another vehicle (vehicle.toml differs from {vehicle_name}); use another --out",
                args.out.display()
            )
        }
        Ok(_) => {}
        Err(_) => write_bytes(&vehicle_file, vehicle_text.as_bytes())?,
    }
    let bar = super::study_bar();
    let say = |s: String| if bar.is_hidden() { eprintln!("{s}") } else { bar.println(s) };
    let t0 = Instant::now();
    let flown = run_study(&study, &opts, &|e| match e {
        StudyEvent::Training { train, loaded } => {
            say(format!(
                "training {train} PINN controller(s) on the nominal vehicle ({loaded} loaded from {})",
                args.out.display()
            ));
            bar.set_message("training");
        }
        StudyEvent::Trained(s) => say(s),
        StudyEvent::Flights { todo, skipped } => {
            say(format!("{todo} flights to fly ({skipped} kept)"));
            bar.set_length(todo as u64);
            bar.set_message("flights");
        }
        StudyEvent::Flown => {
            bar.inc(1);
            if bar.is_hidden() && bar.position().is_multiple_of(500) {
                eprintln!("{} of {} flights", bar.position(), bar.length().unwrap_or(0));
            }
        }
        StudyEvent::SetAside { file, message } => {
            say(format!(
                "warning: a kept record does not parse ({message}); set aside as {}, computed again",
                file.display()
            ));
        }
    })?;
    bar.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    eprintln!("flew {flown} flights in {wall_s:.1} s with {jobs} jobs");
    super::write_invocation(&args.out, &name, &vehicle_name, jobs, flown, wall_s)?;
    write_report(&study, &args.out)
}

fn write_report(study: &Study, dir: &std::path::Path) -> Result<()> {
    let (cfg, pinns, flights) = load(dir).with_context(|| format!("results directory {}", dir.display()))?;
    let conditions: Vec<String> = study.conditions().iter().map(|c| c.name.clone()).collect();
    let rep: Report = report::build(&conditions, &study.controllers(), cfg.study.seeds, &pinns, &flights);
    let out = dir.join("report");
    let md = rep.markdown();
    write_bytes(&out.join("robustness.md"), md.as_bytes())?;
    write_bytes(&out.join("robustness.csv"), rep.csv().as_bytes())?;
    write_bytes(&out.join("robustness.json"), serde_json::to_string_pretty(&rep)?.as_bytes())?;
    use experiments::html::Block;
    let mut blocks = experiments::html::table_blocks(&md, "Robustness");
    let summary = rep.summary_figure()?;
    write_bytes(&out.join("summary.svg"), summary.as_bytes())?;
    blocks.insert(
        0,
        Block::Figure {
            file: "summary.svg".into(),
            caption: "Every controller's position error in every condition".into(),
            svg: summary,
        },
    );
    for sw in report::sweeps(study) {
        let svg = rep.sweep_figure(&format!("sweep: {}", sw.name), sw.label, &sw.points)?;
        let file = format!("sweep_{}.svg", experiments::store::slug(&sw.name));
        write_bytes(&out.join(&file), svg.as_bytes())?;
        blocks.push(Block::Figure { file, caption: format!("Sweep: {}", sw.name), svg });
    }
    let provenance = [
        ("conditions", conditions.len().to_string()),
        ("controllers", study.controllers().len().to_string()),
        ("seeds", cfg.study.seeds.to_string()),
        ("flights", flights.len().to_string()),
        ("git revision (the report)", super::git_revision()),
    ];
    let files = ["robustness.md", "robustness.csv", "robustness.json"].map(String::from);
    let page = experiments::html::page(&experiments::html::Page {
        title: "quadpinn robustness study",
        provenance: &provenance,
        blocks: &blocks,
        files: &files,
    });
    write_bytes(&out.join("index.html"), page.as_bytes())?;
    print!("{md}");
    eprintln!("wrote {}", out.display());
    Ok(())
}
