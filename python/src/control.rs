//! The controllers from Python: `ExperimentConfig` (flight::config with its reference
//! path), `Controller` (control_pid::AnyController, stepped with `update`) and `fly`
//! (experiments::flight, as `quadpinn fly` does).

use control_pid::{AnyController, AnyControllerState, Controller as _, FlatModel, FlatOutput};
use flight::conditions::{Conditions, ConditionsConfig};
use flight::config::{ExperimentConfig, STAR_TOML};
use flight::trajectory::Path;
use nalgebra::Vector3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::convert::{config_error, dict_to_table, fixed, merge_toml, to_py, to_toml};
use crate::plant::{PyVehicle, measured_state, trajectory_dict, vehicle_or_paper};

/// The fields of a reference (control_pid::FlatOutput) in the order of `reference_array`.
pub const REFERENCE_FIELDS: [&str; 18] = [
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "ax",
    "ay",
    "az",
    "jx",
    "jy",
    "jz",
    "sx",
    "sy",
    "sz",
    "yaw",
    "yaw_rate",
    "yaw_accel",
];

fn flat_to_array(r: &FlatOutput) -> [f64; 18] {
    let mut a = [0.0; 18];
    for (k, v) in [r.position, r.velocity, r.acceleration, r.jerk, r.snap].iter().enumerate() {
        a[3 * k..3 * k + 3].copy_from_slice(v.as_slice());
    }
    a[15] = r.yaw;
    a[16] = r.yaw_rate;
    a[17] = r.yaw_accel;
    a
}

fn flat_from_array(a: &[f64; 18]) -> FlatOutput {
    let v = |k: usize| Vector3::new(a[3 * k], a[3 * k + 1], a[3 * k + 2]);
    FlatOutput {
        position: v(0),
        velocity: v(1),
        acceleration: v(2),
        jerk: v(3),
        snap: v(4),
        yaw: a[15],
        yaw_rate: a[16],
        yaw_accel: a[17],
    }
}

/// A reference from Python: a dict (`position`, `velocity`, `acceleration`, `jerk`, `snap` as
/// 3 floats, `yaw`, `yaw_rate`, `yaw_accel`; missing keys are zero) or 18 floats in the order of
/// `REFERENCE_FIELDS`.
fn flat_from_py(obj: &Bound<'_, PyAny>) -> PyResult<FlatOutput> {
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut r = FlatOutput::default();
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            let vec = |v: &Bound<'_, PyAny>| -> PyResult<Vector3<f64>> {
                Ok(Vector3::from(fixed::<3>(v, &format!("reference[{key:?}]"))?))
            };
            let scalar = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
                let x: f64 = v
                    .extract()
                    .map_err(|_| PyTypeError::new_err(format!("reference[{key:?}] must be a float")))?;
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(PyValueError::new_err(format!("reference[{key:?}] = {x} is not finite")))
                }
            };
            match key.as_str() {
                "position" => r.position = vec(&v)?,
                "velocity" => r.velocity = vec(&v)?,
                "acceleration" => r.acceleration = vec(&v)?,
                "jerk" => r.jerk = vec(&v)?,
                "snap" => r.snap = vec(&v)?,
                "yaw" => r.yaw = scalar(&v)?,
                "yaw_rate" => r.yaw_rate = scalar(&v)?,
                "yaw_accel" => r.yaw_accel = scalar(&v)?,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "reference: unknown key `{other}`, expected one of position, velocity, acceleration, jerk, snap, yaw, yaw_rate, yaw_accel"
                    )));
                }
            }
        }
        return Ok(r);
    }
    Ok(flat_from_array(&fixed::<18>(obj, "reference")?))
}

fn flat_to_dict<'py>(py: Python<'py>, r: &FlatOutput) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let v = |x: &Vector3<f64>| (x.x, x.y, x.z);
    d.set_item("position", v(&r.position))?;
    d.set_item("velocity", v(&r.velocity))?;
    d.set_item("acceleration", v(&r.acceleration))?;
    d.set_item("jerk", v(&r.jerk))?;
    d.set_item("snap", v(&r.snap))?;
    d.set_item("yaw", r.yaw)?;
    d.set_item("yaw_rate", r.yaw_rate)?;
    d.set_item("yaw_accel", r.yaw_accel)?;
    Ok(d)
}

fn read_file(path: &std::path::Path) -> PyResult<String> {
    std::fs::read_to_string(path)
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("reading {}: {e}", path.display())))
}

/// An experiment config (configs/star.toml and the like): the reference trajectory, the rates, the
/// `[run]` section of the PINN training and the `[conditions]` of a realistic flight.
#[pyclass(module = "quadpinn._quadpinn", name = "ExperimentConfig", frozen, skip_from_py_object)]
pub struct PyConfig {
    pub inner: ExperimentConfig,
    pub path: Path,
    pub name: String,
}

impl PyConfig {
    /// Parses and validates an experiment config (TOML, trajectory and rates).
    pub fn parse(py: Python<'_>, text: &str, name: &str) -> PyResult<Self> {
        let ctx = format!("experiment config {name}");
        let inner = ExperimentConfig::from_toml(text).map_err(|e| config_error(py, &ctx, e, &[]))?;
        let path = Path::new(&inner.trajectory).map_err(|e| config_error(py, &ctx, e, &[]))?;
        let opts = inner.sim.options();
        opts.validate().map_err(|e| crate::convert::dynamics_error(py, &format!("{ctx}, [sim]"), e))?;
        Ok(Self { inner, path, name: name.to_string() })
    }

    /// configs/star.toml, compiled in.
    pub fn star(py: Python<'_>) -> PyResult<Self> {
        Self::parse(py, STAR_TOML, "configs/star.toml (built-in)")
    }

    /// The controller period, s.
    pub fn dt(&self) -> f64 {
        1.0 / self.inner.sim.tick_hz
    }
}

/// The config of an optional argument: the given one or configs/star.toml.
pub fn config_or_star(py: Python<'_>, c: Option<PyRef<'_, PyConfig>>) -> PyResult<PyConfig> {
    match c {
        Some(c) => Ok(PyConfig { inner: c.inner.clone(), path: c.path.clone(), name: c.name.clone() }),
        None => PyConfig::star(py),
    }
}

#[pymethods]
impl PyConfig {
    /// configs/star.toml (compiled in), the default of every function that takes a config.
    #[staticmethod]
    #[pyo3(name = "star")]
    fn py_star(py: Python<'_>) -> PyResult<Self> {
        Self::star(py)
    }

    /// A config from TOML text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        Self::parse(py, text, "(text)")
    }

    /// A config from a TOML file.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        Self::parse(py, &read_file(&path)?, &path.display().to_string())
    }

    /// A copy with sections merged in, named as in the TOML (`run={"epochs": 50}`,
    /// `sim={"tick_hz": 100.0}`, `conditions={...}`, `trajectory={...}`), validated again.
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut table: toml::Table =
            toml::Table::try_from(&self.inner).map_err(|e| config_error(py, "config", e, &[]))?;
        if let Some(k) = kwargs {
            merge_toml(&mut table, dict_to_table(k, "")?);
        }
        let text = toml::to_string(&table).map_err(|e| config_error(py, "config", e, &[]))?;
        Self::parse(py, &text, &self.name)
    }

    /// The config as TOML text.
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        toml::to_string(&self.inner).map_err(|e| config_error(py, "config", e, &[]))
    }

    /// Where it came from.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }
    /// The trajectory's duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.path.duration()
    }
    /// Controller rate, Hz.
    #[getter]
    fn tick_hz(&self) -> f64 {
        self.inner.sim.tick_hz
    }
    /// Largest plant sub-step, s.
    #[getter]
    fn substep_s(&self) -> f64 {
        self.inner.sim.substep_s
    }
    /// The `[run]` section as a dict.
    #[getter]
    fn run<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.run)
    }
    /// The `[conditions]` section as a dict.
    #[getter]
    fn conditions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.conditions)
    }

    /// The reference (position, velocity, acceleration, jerk, snap, yaw and its rates) at `t`.
    fn reference<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyDict>> {
        flat_to_dict(py, &self.path.at(t))
    }

    /// The reference at every time of `times` as an (n, 18) array, columns REFERENCE_FIELDS.
    fn reference_array<'py>(&self, py: Python<'py>, times: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = times.iter().flat_map(|&t| flat_to_array(&self.path.at(t))).collect();
        v.into_pyarray(py).reshape([times.len(), 18])
    }

    /// The desired x, y, z, roll, pitch, yaw (flatness attitude of `vehicle`) at `times`, (n, 6):
    /// what the metrics of a flight compare against.
    #[pyo3(signature = (times, vehicle=None))]
    fn desired<'py>(
        &self,
        py: Python<'py>,
        times: Vec<f64>,
        vehicle: Option<PyRef<'py, PyVehicle>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = FlatModel::of(&vehicle_or_paper(vehicle));
        let v: Vec<f64> = times.iter().flat_map(|&t| flight::desired_at(&model, &self.path, t)).collect();
        v.into_pyarray(py).reshape([times.len(), 6])
    }

    /// The controller's tick times from 0 to the end of the trajectory.
    fn ticks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let opts = quad_dynamics::SimOptions { duration_s: self.path.duration(), ..self.inner.sim.options() };
        (0..=opts.ticks()).map(|k| opts.tick_time(k)).collect::<Vec<f64>>().into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "ExperimentConfig({}, duration={} s, tick_hz={})",
            self.name,
            self.path.duration(),
            self.inner.sim.tick_hz
        )
    }
}

/// A controller file (control_pid::AnyController: a PID / FOPID / PID+FF cascade, SE(3) or LQR)
/// validated for a vehicle at a config's tick rate, stepped with `update`.
#[pyclass(module = "quadpinn._quadpinn", name = "Controller")]
pub struct PyController {
    pub inner: AnyController,
    state: Option<AnyControllerState>,
    path: Path,
    dt: f64,
    last: Option<control_pid::CascadeCommand>,
}

impl PyController {
    fn build(
        py: Python<'_>,
        text: &str,
        name: &str,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        config: Option<PyRef<'_, PyConfig>>,
    ) -> PyResult<Self> {
        let cfg = config_or_star(py, config)?;
        let vehicle = vehicle_or_paper(vehicle);
        let inner =
            AnyController::from_toml(text, &vehicle, cfg.dt()).map_err(|e| control_error(py, name, e))?;
        let dt = cfg.dt();
        Ok(Self { inner, state: None, path: cfg.path, dt, last: None })
    }
}

/// A controller error as a ConfigError naming the file and every invalid field.
pub fn control_error(py: Python<'_>, name: &str, e: control_pid::ControlError) -> PyErr {
    let fields = match &e {
        control_pid::ControlError::InvalidParams(f) => f.clone(),
        _ => Vec::new(),
    };
    config_error(py, &format!("controller file {name}"), e, &fields)
}

#[pymethods]
impl PyController {
    /// A controller from a TOML file, validated for `vehicle` (default: the paper's) at the tick
    /// rate of `config` (default: configs/star.toml), whose trajectory is the default reference.
    #[staticmethod]
    #[pyo3(signature = (path, vehicle=None, config=None))]
    fn from_file(
        py: Python<'_>,
        path: std::path::PathBuf,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        config: Option<PyRef<'_, PyConfig>>,
    ) -> PyResult<Self> {
        Self::build(py, &read_file(&path)?, &path.display().to_string(), vehicle, config)
    }

    /// A controller from TOML text (see `from_file`).
    #[staticmethod]
    #[pyo3(signature = (text, vehicle=None, config=None))]
    fn from_toml(
        py: Python<'_>,
        text: &str,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        config: Option<PyRef<'_, PyConfig>>,
    ) -> PyResult<Self> {
        Self::build(py, text, "(text)", vehicle, config)
    }

    /// A bundled controller file of configs/controllers by name (`pid-tuned`, `pidff-tuned`, ...).
    #[staticmethod]
    #[pyo3(signature = (name, vehicle=None, config=None))]
    fn bundled(
        py: Python<'_>,
        name: &str,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        config: Option<PyRef<'_, PyConfig>>,
    ) -> PyResult<Self> {
        let text = flight::controllers::bundled_controller(name).ok_or_else(|| {
            config_error(
                py,
                "",
                format!(
                    "no bundled controller `{name}`: expected one of {}",
                    flight::controllers::BUNDLED_CONTROLLERS.map(|b| b.0).join(", ")
                ),
                &[],
            )
        })?;
        Self::build(py, text, &format!("configs/controllers/{name}.toml"), vehicle, config)
    }

    /// The names of the bundled controller files.
    #[staticmethod]
    fn bundled_names() -> Vec<&'static str> {
        flight::controllers::BUNDLED_CONTROLLERS.iter().map(|b| b.0).collect()
    }

    /// The `name` of its file.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }
    /// `cascade`, `se3` or `lqr`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind().as_str()
    }
    /// Whether it adds the flatness feedforward of the reference (PID+FF, SE(3), LQR files).
    #[getter]
    fn feedforward(&self) -> bool {
        self.inner.feedforward()
    }
    /// Its tick period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// The controller file as TOML text.
    fn to_toml(&self) -> String {
        self.inner.raw().to_toml()
    }

    /// Back to rest: the next `update` starts from its state (no derivative kick, zero integral).
    fn reset(&mut self) {
        self.state = None;
        self.last = None;
    }

    /// One tick at time `t`: the rotor speed commands (4 floats, rad/s) for `reference` (a dict
    /// or 18 floats, see `ExperimentConfig.reference`; None: the config's trajectory from `t` on,
    /// which an MPC file reads over its horizon) given
    /// the plant `state` (20 floats). The first call after construction or `reset` starts the
    /// controller at `state`, as a flight does.
    #[pyo3(signature = (t, reference, state))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        reference: Option<&Bound<'py, PyAny>>,
        state: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        if !t.is_finite() {
            return Err(PyValueError::new_err(format!("`t` = {t} is not finite")));
        }
        let x = measured_state(state)?;
        let r = reference.map(flat_from_py).transpose()?;
        let s = self.state.get_or_insert_with(|| self.inner.init(&x));
        // Without a reference the config's path is known ahead (the MPC reads its horizon there);
        // a given reference is only known now.
        let cmd = match r {
            None => self.inner.update_ahead(s, &|ahead| self.path.at(t + ahead), &x),
            Some(r) => self.inner.update(s, &r, &x),
        };
        self.last = Some(cmd);
        Ok(PyArray1::from_slice(py, &cmd.rotor_speeds))
    }

    /// The last command's details: `clipped`, `thrust` (N), `torque` (N m), `rate_sp` (rad/s);
    /// None before the first update.
    #[getter]
    fn last_command<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(c) = &self.last else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("rotor_speeds", c.rotor_speeds.to_vec())?;
        d.set_item("clipped", c.clipped)?;
        d.set_item("thrust", c.thrust)?;
        d.set_item("torque", (c.torque.x, c.torque.y, c.torque.z))?;
        d.set_item("rate_sp", (c.rate_sp.x, c.rate_sp.y, c.rate_sp.z))?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(name={:?}, kind={}, dt={})",
            self.inner.name(),
            self.inner.kind().as_str(),
            self.dt
        )
    }
}

/// The conditions of `fly`: None (the ideal world), "config" (the config's `[conditions]`) or a
/// dict in the `[conditions]` TOML form.
fn conditions_config(
    py: Python<'_>,
    c: Option<&Bound<'_, PyAny>>,
    cfg: &ExperimentConfig,
) -> PyResult<ConditionsConfig> {
    match c {
        None => Ok(ConditionsConfig::default()),
        Some(s) if s.is_instance_of::<PyString>() => {
            let s: String = s.extract()?;
            match s.as_str() {
                "config" => Ok(cfg.conditions.clone()),
                "ideal" => Ok(ConditionsConfig::default()),
                other => Err(config_error(
                    py,
                    "",
                    format!(
                        "`conditions` = {other:?} is invalid: expected \"config\", \"ideal\", a dict in the [conditions] form, or None"
                    ),
                    &[],
                )),
            }
        }
        Some(d) => to_toml(d, "conditions")?.try_into().map_err(|e| config_error(py, "conditions", e, &[])),
    }
}

/// Flies `controller` along the trajectory of `config` (default: configs/star.toml) on `vehicle`
/// (default: the paper's) from a hover at its start, as `quadpinn fly` does: the same flight bit
/// for bit. `conditions`: None (ideal), "config" or a `[conditions]` dict; `seed`: the sensor
/// noise and turbulence. With `pinn` (a PinnPlan), the PINN controller closes the controller (a
/// cascade) around the plan. Returns a dict: `name`, `metrics` (per axis MAE, MSE, ISE, max),
/// `rotors`, `crash`, `estimation`, `clipped_ticks`, `trajectory` (arrays).
#[pyfunction]
#[pyo3(signature = (controller, config=None, vehicle=None, seed=0, conditions=None, pinn=None))]
pub fn fly<'py>(
    py: Python<'py>,
    controller: PyRef<'py, PyController>,
    config: Option<PyRef<'py, PyConfig>>,
    vehicle: Option<PyRef<'py, PyVehicle>>,
    seed: u64,
    conditions: Option<&Bound<'py, PyAny>>,
    pinn: Option<PyRef<'py, crate::pinn::PinnPlan>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = config_or_star(py, config)?;
    let vehicle = vehicle_or_paper(vehicle);
    let opts = cfg.inner.sim.options();
    // Validated again for this vehicle and rate, as the CLI builds it.
    let ctl = AnyController::new(controller.inner.raw(), &vehicle, 1.0 / opts.tick_hz)
        .map_err(|e| control_error(py, controller.inner.name(), e))?;
    let cond = Conditions::new(conditions_config(py, conditions, &cfg.inner)?, &opts, &vehicle)
        .map_err(|e| config_error(py, "the flight's conditions", e, &[]))?;
    let path = &cfg.path;
    let flight = match &pinn {
        None => py.detach(|| flight::fly_in(&ctl, &vehicle, path, &opts, &cond, seed)),
        Some(plan) => {
            let Some(cascade) = ctl.as_cascade().cloned() else {
                return Err(config_error(
                    py,
                    "",
                    "the PINN controller closes a cascade (a PID, FOPID or PID+FF file)",
                    &[],
                ));
            };
            let pc =
                flight::pinn::PinnController { plan: plan.plan_for(&vehicle, path, opts.tick_hz), cascade };
            py.detach(|| flight::fly_controller_in(&pc, &vehicle, path, &opts, &cond, seed))
        }
    }
    .map_err(|e| crate::convert::dynamics_error(py, "flight stopped", e))?;
    flight_dict(py, &flight, ctl.name())
}

/// The dict of a flight: `name`, `metrics` (per axis: `mae`, `mse`, `ise`, `max`), `rotors`,
/// `crash`, `estimation`, `clipped_ticks` and `trajectory` (the arrays of `simulate` with
/// `desired` and `errors`, (n, 6): x, y, z, roll, pitch, yaw).
pub fn flight_dict<'py>(
    py: Python<'py>,
    flight: &flight::Flight,
    name: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", name)?;
    let m = PyDict::new(py);
    for (axis, a) in flight::AXES.iter().zip(&flight.metrics.axes) {
        m.set_item(axis, to_py(py, a)?)?;
    }
    d.set_item("metrics", m)?;
    d.set_item("rotors", to_py(py, &flight.metrics.rotors)?)?;
    d.set_item("crash", to_py(py, &flight.crash)?)?;
    d.set_item("estimation", to_py(py, &flight.estimation)?)?;
    d.set_item("clipped_ticks", flight.clipped_ticks)?;
    let traj = trajectory_dict(py, &flight.record)?;
    let n = flight.desired.len();
    let flat = |v: &[[f64; 6]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    traj.set_item("desired", flat(&flight.desired).into_pyarray(py).reshape([n, 6])?)?;
    traj.set_item("errors", flat(&flight.errors).into_pyarray(py).reshape([n, 6])?)?;
    d.set_item("trajectory", traj)?;
    Ok(d)
}
