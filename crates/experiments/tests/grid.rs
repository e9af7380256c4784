//! The ablation grid on a tiny config: thread count does not change a byte (timing aside), an
//! interrupted grid resumes without recomputing, and a finished directory is never overwritten.

mod common;

use common::contents;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use experiments::bench::Outcome;
use experiments::grid::{
    ABLATION_TOML, AblateOptions, Grid, GridConfig, GridError, GridEvent, Shard, Unit, ablate, load,
};
use quad_dynamics::Vehicle;

/// The paper's grid shrunk: both activations, depths 6 and 4 of width 4, every optimizer and
/// both hyperparameter kinds, 2 seeds, 4 epochs on 12 points, a 3-rate sweep of 3 epochs.
fn tiny() -> Grid {
    let text = ABLATION_TOML
        .replace("depths = [6, 5, 4]", "depths = [6, 4]")
        .replace("width = 128", "width = 4")
        .replace("seeds = 3", "seeds = 2")
        .replace("epochs = 10000", "epochs = 4")
        .replace("points = 256", "points = 12")
        .replace("sweep_lr = [1e-7, 1e-3]", "sweep_lr = [1e-5, 1e-3]")
        .replace("sweep_per_decade = 2", "sweep_per_decade = 1")
        .replace("sweep_epochs = 200", "sweep_epochs = 3");
    Grid::new(GridConfig::from_toml(&text).unwrap(), Vehicle::paper(), &|_| None).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("grid", name)
}

fn opts(out: &Path, jobs: usize) -> AblateOptions {
    AblateOptions { jobs, shard: Shard::ALL, resume: false, out: out.to_path_buf() }
}

#[test]
fn one_or_two_threads_give_the_same_files_and_a_killed_grid_resumes() {
    let grid = tiny();
    let units = grid.units().len();
    assert_eq!(units, 5 + 2 * 2 * 2 * 5 * 2);
    let (a, b) = (scratch("j1"), scratch("j2"));
    let one = ablate(&grid, &opts(&a, 1), &|_| {}).unwrap();
    let two = ablate(&grid, &opts(&b, 2), &|_| {}).unwrap();
    assert_eq!(one, two);
    assert_eq!(one.computed.len(), units);
    assert_eq!(one.sweeps.len(), 2 * 2 * 5, "one sweep per activation, depth and optimizer");
    let (ca, cb) = (contents(&a), contents(&b));
    assert_eq!(ca, cb, "--jobs 1 and --jobs 2 differ beyond timing");

    // Every run is recorded, diverged or not; the flown ones of the first seed and the baselines
    // keep their trajectory.
    let (_, runs, sweeps) = load(&a).unwrap();
    assert_eq!((runs.len(), sweeps.len()), (units, 20));
    let kept = runs
        .iter()
        .filter(|r| r.row.metrics.is_some() && !matches!(&r.unit, Unit::Pinn { seed, .. } if *seed != 0))
        .count();
    assert!(kept >= 5 + 20, "{kept}: the baselines and at least the tuned cells fly");
    let weights =
        runs.iter().filter(|r| matches!(&r.unit, Unit::Pinn { seed: 0, .. }) && r.row.plan.is_some()).count();
    assert!(weights >= 20, "{weights}: every first-seed PINN that trained keeps its weights");
    assert_eq!(ca.len(), units + 20 + 1 + kept + weights, "runs, sweeps, grid.toml, trajectories, weights");
    assert!(runs.iter().all(|r| r.row.outcome != Outcome::FlightFailed || r.row.metrics.is_none()));

    // Without --resume a finished directory is refused, untouched.
    let again = ablate(&grid, &opts(&a, 2), &|_| {}).unwrap_err();
    assert!(matches!(again, GridError::WouldOverwrite { count, .. } if count == units), "{again}");
    assert!(again.to_string().contains("--resume"));

    // A grid "killed" after some runs: two records gone, a stale temporary file left behind.
    for id in ["tanh-d6-adam-tuned-s1", "baseline-pidff-tuned"] {
        std::fs::remove_file(a.join("runs").join(format!("{id}.json"))).unwrap();
    }
    std::fs::write(a.join("runs").join(".tanh-d6-adam-tuned-s1.json.999.0.tmp"), "{\"trunc").unwrap();
    let events = Mutex::new(Vec::new());
    let resumed =
        ablate(&grid, &AblateOptions { resume: true, ..opts(&a, 2) }, &|e| events.lock().unwrap().push(e))
            .unwrap();
    assert_eq!(resumed.computed, ["baseline-pidff-tuned", "tanh-d6-adam-tuned-s1"]);
    assert_eq!(resumed.skipped, units - 2);
    assert!(resumed.sweeps.is_empty(), "recorded sweeps are reused");
    assert_eq!(events.lock().unwrap()[0], GridEvent::Start { sweeps: 0, runs: 2, skipped: units - 2 });
    let mut after = contents(&a);
    after.retain(|k, _| !k.ends_with(".tmp"));
    assert_eq!(after, cb, "the resumed grid has the same results");

    // A run record cut short on disk: set aside by name and only that run computed again.
    let cut = a.join("runs").join("baseline-pidff-tuned.json");
    let whole = std::fs::read(&cut).unwrap();
    std::fs::write(&cut, &whole[..whole.len() / 3]).unwrap();
    let events = Mutex::new(Vec::new());
    let resumed =
        ablate(&grid, &AblateOptions { resume: true, ..opts(&a, 1) }, &|e| events.lock().unwrap().push(e))
            .unwrap();
    assert_eq!(resumed.computed, ["baseline-pidff-tuned"]);
    let aside = a.join("runs").join("baseline-pidff-tuned.json.corrupt");
    assert!(
        matches!(&events.lock().unwrap()[0], GridEvent::SetAside { file, .. } if *file == aside),
        "{:?}",
        events.lock().unwrap()
    );
    std::fs::remove_file(&aside).unwrap();
    let mut after = contents(&a);
    after.retain(|k, _| !k.ends_with(".tmp"));
    assert_eq!(after, cb, "the record computed again is the same");

    // Another grid into the same directory is refused.
    let other = Grid::new(
        GridConfig::from_toml(&tiny().config().to_toml().replace("seeds = 2", "seeds = 1")).unwrap(),
        Vehicle::paper(),
        &|_| None,
    )
    .unwrap();
    let e = ablate(&other, &AblateOptions { resume: true, ..opts(&a, 1) }, &|_| {}).unwrap_err();
    assert!(matches!(e, GridError::DifferentGrid { .. }), "{e}");

    for d in [a, b] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn shards_cover_the_grid_once_and_merge_to_the_whole() {
    let grid = tiny();
    let whole = scratch("whole");
    ablate(&grid, &opts(&whole, 2), &|_| {}).unwrap();
    let parts: Vec<PathBuf> = (1..=3).map(|i| scratch(&format!("shard{i}"))).collect();
    let mut ids = Vec::new();
    for (i, dir) in parts.iter().enumerate() {
        // --resume on a fresh directory simply starts (the Slurm script of docs/cluster.md always
        // passes it).
        let shard = Shard { index: i + 1, count: 3 };
        let o = AblateOptions { shard, resume: true, ..opts(dir, 1) };
        ids.extend(ablate(&grid, &o, &|_| {}).unwrap().computed);
    }
    ids.sort();
    let all: Vec<String> = {
        let mut v: Vec<String> = grid.units().iter().map(|u| u.id()).collect();
        v.sort();
        v
    };
    assert_eq!(ids, all, "every unit in exactly one shard");
    let whole_runs = contents(&whole.join("runs"));
    for dir in &parts {
        for (file, text) in contents(&dir.join("runs")) {
            assert_eq!(whole_runs[&file], text, "{file}: a shard's run equals the whole grid's");
        }
    }

    // The report merges the shards into the whole grid's tables.
    let report = experiments::grid::report::build(&parts).unwrap();
    let md = &report.markdown;
    assert!(md.contains(&format!("{} of {} runs found.", grid.units().len(), grid.units().len())), "{md}");
    for t in [1, 2, 3, 4, 7, 8] {
        for h in ["paper", "tuned"] {
            assert!(md.contains(&format!("## Table {t} ({h} cells)")), "table {t} {h}");
        }
    }
    assert!(!md.contains("## Table 5"), "no sigmoid 5-layer cell in this grid");
    assert!(
        md.contains("| *paper: PINN (GLFGD)* | 3.205 | 3.796 | 2.411 |"),
        "the paper's Table 1 beside ours"
    );
    assert!(md.contains("| *paper: PID* | 4.841 |"));
    let whole_report = experiments::grid::report::build(std::slice::from_ref(&whole)).unwrap();
    assert_eq!(whole_report.csv.lines().count(), report.csv.lines().count());
    assert!(report.figures.iter().any(|f| f.0 == "fig6_errors_tanh_d6_tuned.svg"));
    assert!(report.figures.iter().any(|f| f.0 == "fig4_path.svg"));
    // The summary first: a panel per network and hyperparameter kind and quantity.
    let (name, summary) = &report.figures[0];
    assert_eq!(name, "summary.svg");
    for caption in [
        "tanh x6, paper hyperparameters: position MAE (m)",
        "sigmoid x4, tuned hyperparameters: attitude MAE (rad)",
    ] {
        assert!(summary.contains(caption), "{caption}");
    }
    assert!(!summary.contains("x5,"), "no 5-layer cell in this grid");
    // A shard missing is reported, not hidden.
    let partial = experiments::grid::report::build(&parts[..2]).unwrap();
    assert!(partial.markdown.contains("missing: run the grid again with --resume"));
    // Directories of two different grids do not merge.
    let other = scratch("other");
    let one_seed = GridConfig::from_toml(&grid.config().to_toml().replace("seeds = 2", "seeds = 1")).unwrap();
    let small = Grid::new(one_seed, Vehicle::paper(), &|_| None).unwrap();
    ablate(&small, &AblateOptions { shard: Shard { index: 1, count: 40 }, ..opts(&other, 1) }, &|_| {})
        .unwrap();
    let mixed = experiments::grid::report::build(&[whole.clone(), other.clone()]).unwrap_err();
    assert!(matches!(mixed, GridError::DifferentGrid { .. }), "{mixed}");
    std::fs::remove_dir_all(other).unwrap();
    for d in parts.into_iter().chain([whole]) {
        std::fs::remove_dir_all(d).unwrap();
    }
}
