//! The PINN from Python: `train_pinn` (one PINN of a config's `[run]` section, as `quadpinn run`
//! trains it: flight::training::Training::tuned and flight::training::train_pinn, the optimizer
//! then L-BFGS), interruptible with Ctrl-C, and `PinnPlan` (a trained or saved network,
//! pinn_core::weights, sampled as arrays).

use std::sync::atomic::{AtomicBool, Ordering};

use flight::conditions::Conditions;
use flight::config::RunOptimizer;
use flight::config::prepare;
use flight::pinn::{PinnOptions, Plan, plan_errors};
use flight::training::{Refined, SweepSettings, Training, sweep, train_pinn as train};
use flight::trajectory::Path;
use numpy::{IntoPyArray, PyArrayMethods};
use pinn_core::{Head, Mlp};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quad_dynamics::Vehicle;

use crate::control::{PyConfig, config_or_star, flight_dict};
use crate::convert::{config_error, to_py};
use crate::plant::{PyVehicle, vehicle_or_paper};

/// The channels of a plan: planned position, attitude, thrust and torques.
pub const PLAN_CHANNELS: [&str; 10] =
    ["x", "y", "z", "roll", "pitch", "yaw", "thrust", "tau_x", "tau_y", "tau_z"];

/// Trained parameters in the precision they were trained in.
#[derive(Clone)]
enum Params {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// A trained network (from `train_pinn` or a weights file) for a config's trajectory and a
/// vehicle: `sample(times)` evaluates the planned states and their two time derivatives.
#[pyclass(module = "quadpinn._quadpinn", name = "PinnPlan", frozen, skip_from_py_object)]
pub struct PinnPlan {
    mlp: Mlp,
    head: Head,
    params: Params,
    text: String,
    path: Path,
    tick_hz: f64,
}

impl PinnPlan {
    fn of_text(py: Python<'_>, text: &str, cfg: &PyConfig) -> PyResult<Self> {
        let err = |e| config_error(py, "weights", e, &[]);
        let (mlp, head, params) = match pinn_core::weights::from_text::<f32>(text, None) {
            Ok((m, h, p)) => (m, h, Params::F32(p)),
            Err(pinn_core::weights::WeightsError::Mismatch { field: "precision", .. }) => {
                let (m, h, p) = pinn_core::weights::from_text::<f64>(text, None).map_err(err)?;
                (m, h, Params::F64(p))
            }
            Err(e) => return Err(err(e)),
        };
        Ok(Self {
            mlp,
            head,
            params,
            text: text.to_string(),
            path: cfg.path.clone(),
            tick_hz: cfg.inner.sim.tick_hz,
        })
    }

    /// The plan at the ticks of `path` at `tick_hz` (what the PINN controller flies).
    pub fn plan_for(&self, vehicle: &Vehicle, path: &Path, tick_hz: f64) -> Plan {
        match &self.params {
            Params::F32(p) => Plan::from_network(&self.mlp, &self.head, p, vehicle, path, tick_hz),
            Params::F64(p) => Plan::from_network(&self.mlp, &self.head, p, vehicle, path, tick_hz),
        }
    }
}

#[pymethods]
impl PinnPlan {
    /// A saved network: `text` (a pinn_core weights file's text) or `path` (the file), for the
    /// trajectory of `config` (default: configs/star.toml).
    #[staticmethod]
    #[pyo3(signature = (text=None, path=None, config=None))]
    fn from_weights(
        py: Python<'_>,
        text: Option<String>,
        path: Option<std::path::PathBuf>,
        config: Option<PyRef<'_, PyConfig>>,
    ) -> PyResult<Self> {
        let cfg = config_or_star(py, config)?;
        let text = match (text, path) {
            (Some(t), None) => t,
            (None, Some(p)) => std::fs::read_to_string(&p)
                .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("reading {}: {e}", p.display())))?,
            _ => return Err(PyValueError::new_err("give exactly one of `text` and `path`")),
        };
        Self::of_text(py, &text, &cfg)
    }

    /// The weights file's text (exact bits; what `from_weights` reads back).
    fn to_text(&self) -> String {
        self.text.clone()
    }

    /// Writes the weights file (through a temporary file beside it and a rename, so that it is
    /// never seen half-written).
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        let name = path.file_name().map_or_else(Default::default, |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        std::fs::write(&tmp, self.text.as_bytes()).and_then(|()| std::fs::rename(&tmp, &path)).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            pyo3::exceptions::PyOSError::new_err(format!("writing {}: {e}", path.display()))
        })
    }

    /// The names of the 10 channels of `sample`'s arrays.
    #[getter]
    fn channels(&self) -> Vec<&'static str> {
        PLAN_CHANNELS.to_vec()
    }

    /// Parameters of the network.
    #[getter]
    fn n_params(&self) -> usize {
        self.mlp.n_params()
    }

    /// `f32` or `f64`: the precision of the weights (f64 after an L-BFGS stage).
    #[getter]
    fn precision(&self) -> &'static str {
        match self.params {
            Params::F32(_) => "f32",
            Params::F64(_) => "f64",
        }
    }

    /// The plan at `times` (default: the controller's ticks of the trajectory): a dict of `t`
    /// (n,), `q`, `dq` and `ddq` (n, 10): the planned channels (see `channels`) and their first
    /// and second time derivatives.
    #[pyo3(signature = (times=None))]
    fn sample<'py>(&self, py: Python<'py>, times: Option<Vec<f64>>) -> PyResult<Bound<'py, PyDict>> {
        let times = times.unwrap_or_else(|| {
            let n = (self.path.duration() * self.tick_hz).round() as usize + 1;
            (0..n).map(|k| k as f64 / self.tick_hz).collect()
        });
        if let Some(t) = times.iter().find(|t| !t.is_finite()) {
            return Err(PyValueError::new_err(format!("`times` has a non-finite value {t}")));
        }
        let n = times.len();
        let q = match &self.params {
            Params::F32(p) => py.detach(|| pinn_core::predict(&self.mlp, &self.head, p, &times)),
            Params::F64(p) => py.detach(|| pinn_core::predict(&self.mlp, &self.head, p, &times)),
        };
        let d = PyDict::new(py);
        for (s, key) in ["q", "dq", "ddq"].iter().enumerate() {
            let v = q[s * n * 10..(s + 1) * n * 10].to_vec();
            d.set_item(*key, v.into_pyarray(py).reshape([n, 10])?)?;
        }
        d.set_item("t", times.into_pyarray(py))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("PinnPlan({} parameters, {})", self.mlp.n_params(), self.precision())
    }
}

/// Trains one PINN of `config`'s `[run]` section (default: configs/star.toml) with `optimizer`
/// (`adam`, `sgd`, `rlfgd`, `cfgd`, `glfgd`) as `quadpinn run` does, then flies it (`fly=True`) as
/// the PINN controller around the `[run] pinn_cascade` in the ideal world. `epochs`,
/// `lbfgs_iters`, `seed` override `[run]`; `lr` skips the stability sweep of the non-Adam
/// optimizers. `progress`: True prints a line every tenth of the epochs to stderr, a callable is
/// called as `progress(epoch, total, loss)` after every epoch, False is silent. Ctrl-C (or a
/// KeyboardInterrupt raised by the callback) stops the training and returns the lowest-loss
/// weights so far with `interrupted=True` (an L-BFGS stage is skipped; during one, the interrupt
/// is honoured when it ends).
#[pyfunction]
#[pyo3(signature = (config=None, vehicle=None, optimizer="adam", epochs=None, lbfgs_iters=None, lr=None, seed=None, progress=None, fly=true))]
#[allow(clippy::too_many_arguments)]
pub fn train_pinn<'py>(
    py: Python<'py>,
    config: Option<PyRef<'py, PyConfig>>,
    vehicle: Option<PyRef<'py, PyVehicle>>,
    optimizer: &str,
    epochs: Option<usize>,
    lbfgs_iters: Option<usize>,
    lr: Option<f64>,
    seed: Option<u64>,
    progress: Option<Bound<'py, PyAny>>,
    fly: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let pcfg = config_or_star(py, config)?;
    let vehicle = vehicle_or_paper(vehicle);
    let mut cfg = pcfg.inner.clone();
    let kind = RunOptimizer::from_name(optimizer).ok_or_else(|| {
        config_error(
            py,
            "",
            format!(
                "`optimizer` = {optimizer:?} is invalid: expected one of {}",
                RunOptimizer::ALL.map(|o| o.name()).join(", ")
            ),
            &[],
        )
    })?;
    if let Some(e) = epochs {
        cfg.run.epochs = e;
    }
    if let Some(l) = lbfgs_iters {
        cfg.run.lbfgs_iters = l;
    }
    if let Some(s) = seed {
        cfg.run.seed = s;
    }
    cfg.run.optimizers = vec![kind];
    let ctx = format!("experiment config {}", pcfg.name);
    let read = |name: &str| if name.ends_with(".toml") { std::fs::read_to_string(name).ok() } else { None };
    let prepared = prepare(&cfg, &vehicle, &read).map_err(|e| config_error(py, &ctx, e, &[]))?;
    if let Some(l) = lr
        && !(l.is_finite() && l > 0.0)
    {
        return Err(config_error(
            py,
            "",
            format!("`lr` = {l} is invalid: expected a finite number > 0"),
            &[],
        ));
    }
    let (print, callback): (bool, Option<Py<PyAny>>) = match &progress {
        None => (true, None),
        Some(p) if p.is_callable() => (false, Some(p.clone().unbind())),
        Some(p) => (p.is_truthy()?, None),
    };
    let sim = cfg.sim.options();
    let r = cfg.run.clone();
    let popts = PinnOptions::of_run(&r);
    let ideal = Conditions::default();
    let path = prepared.path.clone();
    let t0 = std::time::Instant::now();
    let lr = match lr {
        Some(l) => l,
        None if kind == RunOptimizer::Adam => r.adam_lr,
        None => {
            if print {
                eprintln!("stability sweep for {}", kind.label());
            }
            let sweep = py
                .detach(|| sweep(&vehicle, &path, &popts, kind, r.frac_order, r.seed, &SweepSettings::of(&r)))
                .map_err(|e| config_error(py, &ctx, e, &[]))?;
            sweep.largest_stable.ok_or_else(|| {
                config_error(
                    py,
                    "",
                    format!(
                        "no stable learning rate for {} in [{:e}, {:e}]: give `lr`",
                        kind.label(),
                        r.sweep_lr[0],
                        r.sweep_lr[1]
                    ),
                    &[],
                )
            })?
        }
    };
    let training = Training::tuned(kind, lr, &r, r.seed);
    let stop = AtomicBool::new(false);
    let total = training.epochs + training.lbfgs.map_or(0, |l| l.iterations);
    let every = (total / 10).max(1);
    let mut raised: Option<PyErr> = None;
    let mut interrupted_at: Option<usize> = None;
    // Called from the training (GIL released): takes the GIL to check for Ctrl-C and call back;
    // an interrupt or an exception sets `stop`, which ends the optimizer's stage at its next step.
    let mut report = |epoch: usize, loss: f64| {
        if print && (epoch.is_multiple_of(every) || epoch == total) {
            eprintln!(
                "{}: epoch {epoch}/{total}, loss {loss:.4e} ({:.1} s)",
                kind.label(),
                t0.elapsed().as_secs_f64()
            );
        }
        if interrupted_at.is_some() || raised.is_some() {
            return;
        }
        Python::attach(|py| {
            let r = py.check_signals().and_then(|()| match &callback {
                Some(cb) => cb.call1(py, (epoch, total, loss)).map(|_| ()),
                None => Ok(()),
            });
            if let Err(e) = r {
                stop.store(true, Ordering::Relaxed);
                if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                    interrupted_at = Some(epoch);
                } else {
                    raised = Some(e);
                }
            }
        });
    };
    let trained = py
        .detach(|| train(&vehicle, &path, &popts, &training, &stop, &mut report))
        .map_err(|e| config_error(py, &ctx, e, &[]))?;
    if let Some(e) = raised {
        return Err(e);
    }
    let out = &trained.first;
    // The back-offs the interrupt caused are not the training's.
    let cut = interrupted_at.unwrap_or(usize::MAX);
    let backoffs: Vec<(usize, f64, String)> = out
        .backoffs
        .iter()
        .filter(|b| b.epoch < cut)
        .map(|b| (b.epoch, b.scale * lr, b.reason.clone()))
        .collect();
    let stop_text = match interrupted_at {
        Some(e) => format!("interrupted after epoch {e} (KeyboardInterrupt): the lowest-loss weights so far"),
        None => out.stop.to_string(),
    };
    let diverged = interrupted_at.is_none() && trained.diverged();
    let best = trained.best();
    let lbfgs = match &trained.refined {
        None => None,
        Some(Ok(Refined { outcome: res, .. })) => {
            Some((Some(res.iterations), res.evaluations, res.stop.clone()))
        }
        Some(Err(e)) => Some((None, 0, format!("not run ({e}): the optimizer's weights"))),
    };
    let text = trained.weights_text();
    let train_s = t0.elapsed().as_secs_f64();
    let plan = PinnPlan::of_text(
        py,
        &text,
        &PyConfig { inner: cfg.clone(), path: path.clone(), name: pcfg.name.clone() },
    )?;
    let errors = match trained.refined() {
        None => plan_errors(&trained.pinn, &out.params, &vehicle, &path, 1.0 / sim.tick_hz),
        Some(Refined { pinn, outcome }) => {
            plan_errors(pinn, &outcome.params, &vehicle, &path, 1.0 / sim.tick_hz)
        }
    };
    let d = PyDict::new(py);
    d.set_item("model", training.model())?;
    d.set_item("optimizer", kind.name())?;
    d.set_item("lr", lr)?;
    // After an interrupt the trainer evaluates the last weights once more per back-off left.
    d.set_item("epochs_run", interrupted_at.unwrap_or(out.history.len()).min(out.history.len()))?;
    d.set_item("best_loss", best.0)?;
    d.set_item("best_epoch", best.1)?;
    d.set_item("stop", stop_text)?;
    d.set_item("interrupted", interrupted_at.is_some())?;
    d.set_item("diverged", diverged)?;
    d.set_item("backoffs", backoffs)?;
    d.set_item("lbfgs", lbfgs)?;
    d.set_item("precision", plan.precision())?;
    d.set_item("losses", out.history.iter().map(|t| t.total).collect::<Vec<f64>>().into_pyarray(py))?;
    d.set_item("plan_errors", to_py(py, &errors)?)?;
    d.set_item("train_s", train_s)?;
    d.set_item("weights", text)?;
    let flight = if fly && !diverged {
        let pc = flight::pinn::PinnController {
            plan: plan.plan_for(&vehicle, &path, sim.tick_hz),
            cascade: prepared.pinn_cascade.clone(),
        };
        let f = py
            .detach(|| flight::fly_controller_in(&pc, &vehicle, &path, &sim, &ideal, r.seed))
            .map_err(|e| crate::convert::dynamics_error(py, "flight stopped", e))?;
        Some(flight_dict(py, &f, &training.model())?)
    } else {
        None
    };
    d.set_item("flight", flight)?;
    d.set_item("plan", Bound::new(py, plan)?)?;
    Ok(d)
}
