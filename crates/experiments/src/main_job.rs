//! The main job (`quadpinn run`): [`run`] flies the baselines and one PINN per optimizer on the
//! trajectory of an experiment config, in the ideal world and again in the config's
//! `[conditions]`; its tables in Markdown and CSV.

use rayon::prelude::*;

use flight::conditions::Conditions;
use flight::config::{ExperimentConfig, Prepared, prepare};
use flight::pinn::PinnOptions;
use flight::{AXES, RunError};
use quad_dynamics::Vehicle;

use crate::bench::{Bench, Outcome, RunProgress, RunRow};

/// Runs everything (see the module docs). A diverged PINN is a row with its status, never an error.
/// The PINNs train side by side, one task per optimizer on rayon's pool (each training's blocks on
/// the same pool); every training's numbers depend only on its own settings, so the rows are the
/// same for any thread count. `progress` is called from the training threads.
pub fn run(
    cfg: &ExperimentConfig,
    vehicle: &Vehicle,
    read: &dyn Fn(&str) -> Option<String>,
    progress: &(dyn Fn(RunProgress) + Sync),
) -> Result<Vec<RunRow>, RunError> {
    let Prepared { path, baselines, pinn_cascade, pinn_realistic_cascade, conditions } =
        prepare(cfg, vehicle, read)?;
    let sim = cfg.sim.options(); // validated by `prepare`, with the trajectory's length
    let ideal_world = Conditions::default();
    let bench =
        Bench { vehicle, path: &path, sim: &sim, pinn_cascade: &pinn_cascade, conditions: &ideal_world };
    let r = &cfg.run;
    let mut rows = Vec::new();
    for (name, controller) in &baselines {
        progress(RunProgress::Phase(format!("flying {name}")));
        rows.push(bench.baseline(name, controller)?);
    }
    let popts = PinnOptions::of_run(r);
    let trained: Vec<Result<RunRow, RunError>> = r
        .optimizers
        .par_iter()
        .map(|&kind| bench.tuned_pinn(&popts, kind, r, &mut |p| progress(p)))
        .collect();
    for row in trained {
        rows.push(row?);
    }
    if !conditions.config.is_ideal() {
        progress(RunProgress::Phase(format!("flying every controller in `{}`", conditions.config.label())));
        let ideal_rows = rows.len();
        for i in 0..ideal_rows {
            let controller = baselines.get(i).map(|b| &b.1);
            let again = bench.again_in(&rows[i], controller, &conditions, r.seed)?;
            rows.push(again);
        }
        // Each PINN also around the cascade tuned for these conditions: its honest best there.
        if let Some((name, cascade)) = &pinn_realistic_cascade {
            let tuned = Bench { pinn_cascade: cascade, ..bench };
            // A path names the cascade by its file's stem (`cf-pid-realistic`).
            let short = std::path::Path::new(name)
                .file_stem()
                .map_or(name.clone(), |s| s.to_string_lossy().into_owned());
            for i in baselines.len()..ideal_rows {
                if rows[i].weights.is_some() {
                    let mut again = tuned.again_in(&rows[i], None, &conditions, r.seed)?;
                    again.model = format!("{} in {short}", rows[i].model);
                    rows.push(again);
                }
            }
        }
    }
    Ok(rows)
}

/// The paper-style table (Tables 1 and 2: MAE in units of 1e-2), the MSE and ISE tables, and the
/// rotors' use (with the estimator's error for flights on an estimate).
pub fn markdown(rows: &[RunRow]) -> String {
    let mut s = String::new();
    let head = |title: &str, unit: &str| {
        format!(
            "### {title}\n\n| model | condition | {} | train s | flight s | status |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
            AXES.map(|a| format!("{a} ({unit})")).join(" | ")
        )
    };
    let status = |r: &RunRow| match &r.crash {
        Some(c) if r.outcome == Outcome::Ok => format!("crashed ({:?}) at {:.2} s", c.reason, c.t_s),
        Some(c) => format!("{}; crashed ({:?}) at {:.2} s", r.status, c.reason, c.t_s),
        None => r.status.clone(),
    };
    for (title, unit, scale, pick) in
        [("MAE", "x1e-2", 1e2, 0usize), ("MSE", "", 1.0, 1), ("ISE", "", 1.0, 2)]
    {
        s += &head(title, if unit.is_empty() { "m^2 or rad^2" } else { unit });
        for r in rows {
            let cells: Vec<String> = match &r.metrics {
                Some(m) => m
                    .axes
                    .iter()
                    .map(|a| {
                        let v = [a.mae, a.mse, a.ise][pick] * scale;
                        if pick == 0 { format!("{v:.4}") } else { format!("{v:.3e}") }
                    })
                    .collect(),
                None => vec!["-".into(); 6],
            };
            s += &format!(
                "| {} | {} | {} | {:.1} | {:.2} | {} |\n",
                r.model,
                r.condition,
                cells.join(" | "),
                r.timing.train_s,
                r.timing.flight_s,
                status(r)
            );
        }
        s.push('\n');
    }
    s += "### Rotors and estimate\n\n| model | condition | energy (J) | largest rotor speed (rad/s) | saturated (s) | estimate position RMS (m) | estimate attitude RMS (rad) |\n| --- | --- | --- | --- | --- | --- | --- |\n";
    for r in rows {
        let Some(m) = &r.metrics else { continue };
        let (ep, ea) = r.estimation.map_or(("-".into(), "-".into()), |e| {
            (format!("{:.3e}", e.position_rms_m), format!("{:.3e}", e.attitude_rms_rad))
        });
        s += &format!(
            "| {} | {} | {:.1} | {:.1} | {:.3} | {ep} | {ea} |\n",
            r.model, r.condition, m.rotors.energy_j, m.rotors.max_speed_rad_s, m.rotors.saturated_s
        );
    }
    s.push('\n');
    s
}

/// The metrics as CSV: `model,condition,status,lr,axis,mae,mse,ise,max,energy_j,max_rotor_speed_rad_s,saturated_s`.
pub fn csv(rows: &[RunRow]) -> String {
    let mut s = String::from(
        "model,condition,status,lr,axis,mae,mse,ise,max,energy_j,max_rotor_speed_rad_s,saturated_s\n",
    );
    for r in rows {
        let lr = r.lr.map_or(String::new(), |v| format!("{v:?}"));
        let head = format!("\"{}\",\"{}\",\"{}\",{lr}", r.model, r.condition, r.status);
        match &r.metrics {
            Some(m) => {
                let u = &m.rotors;
                for (a, e) in AXES.iter().zip(&m.axes) {
                    s += &format!(
                        "{head},{a},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
                        e.mae, e.mse, e.ise, e.max, u.energy_j, u.max_speed_rad_s, u.saturated_s
                    );
                }
            }
            None => s += &format!("{head},,,,,,,,\n"),
        }
    }
    s
}
