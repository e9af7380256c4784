//! The commands of `quadpinn`, one module each: the options (clap) and the glue that reads the
//! files, calls the crates, prints and writes. The logic lives in the crates.

use std::path::PathBuf;

use anyhow::{Context, Result};
use quad_dynamics::Vehicle;
use quad_dynamics::params::PAPER_VEHICLE_TOML;

pub mod fly;
pub mod identify;
pub mod learned;
pub mod optbench;
pub mod robust;
pub mod run;
pub mod simulate;
pub mod tune;

/// The progress bar of a study's flights (length set when they start).
pub(crate) fn study_bar() -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:28} {bar:40} {pos}/{len} ({elapsed}, eta {eta})")
            .expect("valid template"),
    );
    bar
}

/// The provenance of a study's invocation, `out/invocation-T.json` (outside the records, which
/// stay byte-identical): the study and vehicle files, the git revision, jobs, flights, wall time.
pub(crate) fn write_invocation(
    out: &std::path::Path,
    study: &str,
    vehicle: &str,
    jobs: usize,
    flown: usize,
    wall_s: f64,
) -> Result<()> {
    let finished =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let meta = serde_json::json!({
        "study": study,
        "vehicle": vehicle,
        "git_revision": git_revision(),
        "jobs": jobs,
        "flights_flown": flown,
        "wall_s": wall_s,
        "finished_unix_s": finished,
    });
    experiments::store::write_bytes(
        &out.join(format!("invocation-{finished}.json")),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )?;
    Ok(())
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
