//! `quadpinn run`: the main job (experiments::main_job) with a progress bar per training, its
//! tables printed and its results directory written.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use experiments::replay::save_trajectory_csv;
use experiments::store::{slug, write_bytes};
use quad_dynamics::Vehicle;
use quad_dynamics::params::PAPER_VEHICLE_TOML;

use super::{git_revision, read_or_default};

#[derive(clap::Args)]
pub struct RunArgs {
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

pub fn main(args: RunArgs) -> Result<()> {
    use experiments::bench::RunProgress;
    use experiments::main_job::{csv, markdown, run};
    use flight::config::prepare;
    use flight::config::{ExperimentConfig, STAR_TOML};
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
    use experiments::html::Block;
    let figures = write_figures(&dir, &cfg, &vehicle, &rows)?;
    // For those who read Markdown: the tables and the same figures.
    let links: String = figures
        .iter()
        .map(|b| match b {
            Block::Figure { file, caption, .. } => format!("![{caption}]({file})\n\n"),
            Block::Table { .. } => String::new(),
        })
        .collect();
    write_text(
        "summary.md",
        &format!(
            "# quadpinn run {started}\n\nconfig {cfg_name}, vehicle {vehicle_name}, seed {}, git {revision}; \
             the page: index.html\n\n{table}\n## Figures\n\n{links}",
            cfg.run.seed
        ),
    )?;
    // The report page, the figures inline: written last, when everything it shows exists. The
    // summary and the MAE first (which controller flies best where), then the figures, then the
    // other tables.
    let mut figures = figures.into_iter();
    let mut tables = experiments::html::sections(&table, "MAE").into_iter().map(|(h, markdown)| {
        Block::Table { caption: format!("{h} of every row (click a header to sort)"), markdown }
    });
    let mut blocks: Vec<Block> = figures.next().into_iter().chain(tables.next()).collect();
    blocks.extend(figures.chain(tables));
    let mut files: Vec<String> =
        ["summary.md", "metrics.csv", "metrics.json", "config.toml", "vehicle.toml"].map(String::from).into();
    files.extend(
        rows.iter().filter(|r| r.record.is_some()).map(|r| format!("trajectories/{}.csv", slug(&r.model))),
    );
    let title = format!("quadpinn run {started}");
    let provenance = [
        ("config", cfg_name.clone()),
        ("vehicle", vehicle_name.clone()),
        ("seed", cfg.run.seed.to_string()),
        ("git revision", revision.clone()),
        ("started (unix s)", started.to_string()),
        ("wall time", format!("{:.1} s", t0.elapsed().as_secs_f64())),
        ("conditions", "the ideal world, and the config's [conditions] (the condition column)".to_string()),
    ];
    let html = experiments::html::page(&experiments::html::Page {
        title: &title,
        provenance: &provenance,
        blocks: &blocks,
        files: &files,
    });
    write_text("index.html", &html)?;
    eprintln!(
        "wrote {} in {:.1} s (open {})",
        dir.display(),
        t0.elapsed().as_secs_f64(),
        dir.join("index.html").display()
    );
    Ok(())
}

/// Figures 4 (paths) and 6-9 (errors) per condition, each with the best flight of each
/// controller family (at most six series), 5 (states of the best PID-type and the best PINN
/// flight of the ideal world) and the summary of every row; returns each as the report page's
/// figure (file, caption, SVG), in the order the page shows them.
fn write_figures(
    dir: &Path,
    cfg: &flight::config::ExperimentConfig,
    vehicle: &Vehicle,
    rows: &[experiments::bench::RunRow],
) -> Result<Vec<experiments::html::Block>> {
    use experiments::figures::{
        Series, SummaryEntry, best_of_each_family, errors_figure, path_figure, states_figure, summary_figure,
    };
    let path = flight::trajectory::Path::new(&cfg.trajectory)?;
    let model = control_pid::FlatModel::of(vehicle);
    let xy_mae =
        |r: &experiments::bench::RunRow| r.metrics.map_or(f64::INFINITY, |m| m.axes[0].mae + m.axes[1].mae);
    // Best first, the crashed after every flight that did not crash.
    let mut flown: Vec<(&experiments::bench::RunRow, Series)> = rows
        .iter()
        .filter_map(|r| {
            r.record.as_ref().map(|rec| {
                (r, Series { name: r.model.as_str(), record: rec, crash_s: r.crash.map(|c| c.t_s) })
            })
        })
        .collect();
    flown.sort_by(|a, b| {
        (a.1.crash_s.is_some(), xy_mae(a.0))
            .partial_cmp(&(b.1.crash_s.is_some(), xy_mae(b.0)))
            .expect("not NaN: MAE or infinity")
    });
    let mut conditions: Vec<&str> = Vec::new();
    for r in rows {
        if !conditions.contains(&r.condition.as_str()) {
            conditions.push(&r.condition);
        }
    }
    let mut figures = Vec::new();
    let mut write = |file: String, caption: String, svg: String| -> Result<()> {
        write_bytes(&dir.join(&file), svg.as_bytes())?;
        figures.push(experiments::html::Block::Figure { file, caption, svg });
        Ok(())
    };
    let summary: Vec<SummaryEntry> = rows
        .iter()
        .filter_map(|r| {
            r.metrics.map(|m| SummaryEntry {
                name: &r.model,
                condition: &r.condition,
                position_mae_m: m.position_mae(),
                attitude_mae_rad: m.attitude_mae(),
                crash_s: r.crash.map(|c| c.t_s),
            })
        })
        .collect();
    if !summary.is_empty() {
        write(
            "summary.svg".into(),
            "Position and attitude MAE of every controller in every condition (log axes; a cross: crashed)"
                .into(),
            summary_figure(&summary)?,
        )?;
    }
    for (k, cond) in conditions.iter().enumerate() {
        let here: Vec<Series> = flown.iter().filter(|f| f.0.condition == *cond).map(|f| f.1).collect();
        let shown = best_of_each_family(&here, 6);
        if shown.is_empty() {
            continue;
        }
        let suffix = if k == 0 { String::new() } else { format!("-{}", slug(cond)) };
        let names: Vec<&str> = shown.iter().map(|s| s.name).collect();
        write(
            format!("fig4_path{suffix}.svg"),
            format!("Paths, {cond}: the best of each family ({})", names.join(", ")),
            path_figure(&path, &shown)?,
        )?;
        write(
            format!("fig6_errors{suffix}.svg"),
            format!("Errors against time, {cond}: the same flights"),
            errors_figure(&path, &model, &shown)?,
        )?;
    }
    let ideal: Vec<&(&experiments::bench::RunRow, Series)> =
        flown.iter().filter(|f| Some(f.0.condition.as_str()) == conditions.first().copied()).collect();
    let best = |pinn: bool| ideal.iter().find(|f| f.0.model.starts_with("PINN") == pinn).map(|f| f.1);
    let pair: Vec<Series> = [best(false), best(true)].into_iter().flatten().collect();
    if !pair.is_empty() {
        write(
            "fig5_states.svg".into(),
            format!("States, {}: the best PID-type and the best PINN flight", conditions[0]),
            states_figure(&path, &model, &pair)?,
        )?;
    }
    Ok(figures)
}
