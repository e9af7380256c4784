//! The plant from Python: `Vehicle` (quad_dynamics::Vehicle and its validation), `simulate` (the
//! CLI's `quadpinn simulate`: experiments::replay), and the step-by-step simulators `Sim` (one
//! vehicle) and `BatchSim` (B vehicles on a rayon pool with the GIL released), both stepping with
//! `quad_dynamics::integrate_held`, the tick-to-tick integration of `simulate`.

use flight::InLoopState;
use flight::conditions::{InLoop, SensorProfile};
use flight::rl::Randomization;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quad_dynamics::DynamicsError;
use quad_dynamics::state::idx;
use quad_dynamics::{
    AnyIntegrator, DormandPrince, Euler, IntegratorMemory, Quadcopter, Rk4, RotorSchedule, STATE_DIM,
    SimOptions, StateVector, Tick, Trajectory, Wind, WindConfig, integrate_held,
};
use rayon::prelude::*;

use crate::convert::{
    SimulationError, config_error, dict_to_table, dynamics_error, fixed, merge_toml, to_toml, with_f64_values,
};

/// The bundled rotor command file that `quadpinn simulate` replays by default.
const DEMO_ROTOR_CSV: &str = include_str!("../../configs/rotor-speeds/demo.csv");

/// A validated vehicle (quad_dynamics::Vehicle) with the TOML it came from.
#[pyclass(module = "quadpinn._quadpinn", name = "Vehicle", frozen, skip_from_py_object)]
pub struct PyVehicle {
    pub inner: quad_dynamics::Vehicle,
    /// The TOML text (the file's, or the paper's merged with keyword arguments).
    pub toml: String,
}

impl PyVehicle {
    /// Parses and validates `text`; errors start with `context`.
    pub fn parse(py: Python<'_>, text: &str, context: &str) -> PyResult<Self> {
        let inner = quad_dynamics::Vehicle::from_toml(text).map_err(|e| dynamics_error(py, context, e))?;
        Ok(Self { inner, toml: text.to_string() })
    }

    /// The paper's vehicle.
    pub fn paper() -> Self {
        Self {
            inner: quad_dynamics::Vehicle::paper(),
            toml: quad_dynamics::params::PAPER_VEHICLE_TOML.into(),
        }
    }

    /// This vehicle's TOML with `patch` merged in, validated.
    fn patched(&self, py: Python<'_>, patch: toml::Table) -> PyResult<Self> {
        let mut table: toml::Table = toml::from_str(&self.toml).expect("a validated vehicle's TOML parses");
        merge_toml(&mut table, patch);
        let text = toml::to_string(&table).map_err(|e| config_error(py, "vehicle", e, &[]))?;
        Self::parse(py, &text, "vehicle")
    }
}

/// The vehicle of an optional argument: the given one or the paper's.
pub fn vehicle_or_paper(v: Option<PyRef<'_, PyVehicle>>) -> quad_dynamics::Vehicle {
    v.map_or_else(quad_dynamics::Vehicle::paper, |v| v.inner.clone())
}

#[pymethods]
impl PyVehicle {
    /// The paper's vehicle changed by keyword arguments named as the TOML keys: top-level keys
    /// (`mass_kg=1.3`, `inertia_kg_m2=[...]`) and sections as dicts merged into the paper's
    /// (`rotors={"thrust_coeff": 1.2e-5}`, `motor={"model": "first_order"}`).
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        match kwargs {
            None => Ok(Self::paper()),
            Some(k) => Self::paper().patched(py, dict_to_table(k, "")?),
        }
    }

    /// The paper's vehicle (configs/vehicles/paper.toml, compiled in).
    #[staticmethod]
    #[pyo3(name = "paper")]
    fn py_paper() -> Self {
        Self::paper()
    }

    /// A vehicle from TOML text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        Self::parse(py, text, "vehicle")
    }

    /// A vehicle from a TOML file.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("reading {}: {e}", path.display())))?;
        Self::parse(py, &text, &format!("vehicle file {}", path.display()))
    }

    /// A copy with keyword arguments merged in, as the constructor does for the paper's vehicle.
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        match kwargs {
            None => Ok(Self { inner: self.inner.clone(), toml: self.toml.clone() }),
            Some(k) => self.patched(py, dict_to_table(k, "")?),
        }
    }

    /// The vehicle as TOML text (what `from_toml` reads back).
    fn to_toml(&self) -> String {
        self.toml.clone()
    }

    /// Name from the file.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    /// Mass, kg.
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.inner.mass_kg
    }
    /// Gravity, m/s^2.
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.gravity
    }
    /// Diagonal inertia, kg m^2.
    #[getter]
    fn inertia(&self) -> (f64, f64, f64) {
        (self.inner.inertia.x, self.inner.inertia.y, self.inner.inertia.z)
    }
    /// Thrust coefficient b, N/(rad/s)^2.
    #[getter]
    fn thrust_coeff(&self) -> f64 {
        self.inner.thrust_coeff
    }
    /// Lowest rotor speed, rad/s.
    #[getter]
    fn speed_min(&self) -> f64 {
        self.inner.speed_min
    }
    /// Highest rotor speed, rad/s.
    #[getter]
    fn speed_max(&self) -> f64 {
        self.inner.speed_max
    }
    /// The rotor speed that holds a hover, rad/s.
    #[getter]
    fn hover_speed(&self) -> f64 {
        self.inner.hover_speed()
    }

    /// The state (20 floats) of a hover at `position`: every rotor at hover speed, motors at rest.
    #[pyo3(signature = (position=None))]
    fn hover_state<'py>(
        &self,
        py: Python<'py>,
        position: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = match position {
            Some(p) => fixed::<3>(p, "position")?,
            None => [0.0; 3],
        };
        let x = Quadcopter::new(self.inner.clone()).hover_state(nalgebra::Vector3::from(p));
        Ok(x.as_slice().to_vec().into_pyarray(py))
    }

    /// Drag-torque coefficient c, N m/(rad/s)^2.
    #[getter]
    fn drag_torque_coeff(&self) -> f64 {
        self.inner.drag_torque_coeff
    }
    /// Motor offset from the file, m.
    #[getter]
    fn motor_offset_m(&self) -> f64 {
        self.inner.motor_offset_m
    }

    /// Rotor speeds (B, 4) that produce the wrenches `wrenches` (float64 (B, 4): collective thrust
    /// N, body torques N m), each squared speed clamped to the rotor range (quad_dynamics::Mixer).
    fn mix<'py>(&self, py: Python<'py>, wrenches: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let mixer = quad_dynamics::Mixer::new(&self.inner);
        let (v, n) = with_f64_values(wrenches, "wrenches", 2, Some(4), |v, shape| {
            let out: Vec<f64> = v
                .chunks_exact(4)
                .flat_map(|w| mixer.mix(&nalgebra::Vector4::new(w[0], w[1], w[2], w[3])).speeds)
                .collect();
            Ok((out, shape[0]))
        })?;
        v.into_pyarray(py).reshape([n, 4])
    }

    fn __repr__(&self) -> String {
        format!(
            "Vehicle(name={:?}, mass_kg={}, hover_speed={:.3})",
            self.inner.name,
            self.inner.mass_kg,
            self.inner.hover_speed()
        )
    }
}

/// An integrator by name: `rk4`, `euler` or `dopri5` (tolerance `tol`).
pub fn integrator(py: Python<'_>, name: &str, tol: f64) -> PyResult<AnyIntegrator> {
    if !(tol.is_finite() && tol > 0.0) {
        return Err(config_error(
            py,
            "",
            format!("`tol` = {tol} is invalid: expected a finite number > 0"),
            &[],
        ));
    }
    Ok(match name {
        "rk4" => AnyIntegrator::Rk4(Rk4),
        "euler" => AnyIntegrator::Euler(Euler),
        "dopri5" => {
            AnyIntegrator::DormandPrince(DormandPrince { atol: tol, rtol: tol, ..DormandPrince::default() })
        }
        other => {
            return Err(config_error(
                py,
                "",
                format!(
                    "`integrator` = {other:?} is invalid: expected one of \"rk4\", \"dopri5\", \"euler\""
                ),
                &[],
            ));
        }
    })
}

/// The arrays of a recorded trajectory: `t` (n,), `state` (n, 20), `command` and `rotor_speeds`
/// (n, 4), `table` (n, 13: the columns of the CLI's trajectory CSV) and `evaluations`.
pub fn trajectory_dict<'py>(py: Python<'py>, traj: &Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let n = traj.samples.len();
    let d = PyDict::new(py);
    let t: Vec<f64> = traj.samples.iter().map(|s| s.t).collect();
    let state: Vec<f64> = traj.samples.iter().flat_map(|s| s.state.iter().copied()).collect();
    let cmd: Vec<f64> = traj.samples.iter().flat_map(|s| s.command).collect();
    let w: Vec<f64> = traj.samples.iter().flat_map(|s| s.rotor_speeds).collect();
    let (p, e, v, o) = (idx::POS, idx::EULER, idx::VEL, idx::OMEGA);
    let cols = [p, p + 1, p + 2, e, e + 1, e + 2, v, v + 1, v + 2, o, o + 1, o + 2];
    let table: Vec<f64> = traj
        .samples
        .iter()
        .flat_map(|s| std::iter::once(s.t).chain(cols.iter().map(|&i| s.state[i])).collect::<Vec<_>>())
        .collect();
    d.set_item("t", t.into_pyarray(py))?;
    d.set_item("state", state.into_pyarray(py).reshape([n, STATE_DIM])?)?;
    d.set_item("command", cmd.into_pyarray(py).reshape([n, 4])?)?;
    d.set_item("rotor_speeds", w.into_pyarray(py).reshape([n, 4])?)?;
    d.set_item("table", table.into_pyarray(py).reshape([n, 13])?)?;
    d.set_item("evaluations", traj.stats.evaluations)?;
    Ok(d)
}

/// Replays piecewise-constant rotor speed commands from a hover at the origin, as
/// `quadpinn simulate` does (the same trajectory, bit for bit).
#[pyfunction]
#[pyo3(signature = (vehicle=None, rotor_speeds=None, duration=6.0, integrator="rk4", substep_s=1e-3, tick_hz=200.0, latency_s=0.0, tol=1e-9))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    vehicle: Option<PyRef<'py, PyVehicle>>,
    rotor_speeds: Option<&Bound<'py, PyAny>>,
    duration: f64,
    integrator: &str,
    substep_s: f64,
    tick_hz: f64,
    latency_s: f64,
    tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let vehicle = vehicle_or_paper(vehicle);
    let schedule = match rotor_speeds {
        None => flight::replay::parse_rotor_csv(DEMO_ROTOR_CSV, "configs/rotor-speeds/demo.csv (built-in)")
            .map_err(|e| config_error(py, "", e, &[]))?,
        Some(obj) if obj.is_instance_of::<pyo3::types::PyString>() || obj.hasattr("__fspath__")? => {
            let path: std::path::PathBuf = obj.extract()?;
            let text = std::fs::read_to_string(&path).map_err(|e| {
                pyo3::exceptions::PyOSError::new_err(format!("reading {}: {e}", path.display()))
            })?;
            flight::replay::parse_rotor_csv(&text, &path.display().to_string())
                .map_err(|e| config_error(py, "", e, &[]))?
        }
        Some(obj) => with_f64_values(obj, "rotor_speeds", 2, Some(5), |v, _| {
            let rows = v.chunks_exact(5).map(|r| (r[0], [r[1], r[2], r[3], r[4]])).collect();
            RotorSchedule::new(rows).map_err(|e| config_error(py, "rotor_speeds", e, &[]))
        })?,
    };
    let integrator = self::integrator(py, integrator, tol)?;
    let opts = SimOptions { tick_hz, substep_s, duration_s: duration, latency_s };
    opts.validate().map_err(|e| dynamics_error(py, "simulation options", e))?;
    let traj = py
        .detach(|| flight::replay::replay(&vehicle, &schedule, &integrator, &opts))
        .map_err(|e| dynamics_error(py, "simulation stopped", e))?;
    trajectory_dict(py, &traj)
}

/// What every vehicle of a step-by-step simulator shares: the plant, the integrator, the air,
/// the sensors and filter (`sensors`).
struct Core {
    plant: Quadcopter,
    integrator: AnyIntegrator,
    wind: Wind,
    substep_s: f64,
    in_loop: Option<InLoop>,
}

/// One vehicle of a step-by-step simulator. Its time after `j` steps of the current period is
/// `t0 + j / hz` (`simulate`'s tick times `k / tick_hz` when the period never changed).
#[derive(Clone)]
struct Env {
    x: StateVector,
    t0: f64,
    j: u64,
    memory: IntegratorMemory,
    /// Why it stopped (time and message) once its state stopped being finite.
    failed: Option<String>,
    /// Its own vehicle (`randomize`), else the simulator's.
    plant: Option<Box<Quadcopter>>,
    /// Its own wind realisation (`wind_per_vehicle`), else the simulator's.
    wind: Option<Wind>,
    /// The seed of its sensors' noise.
    seed: u64,
    /// Its sensors' and filter's state (`sensors`).
    sensing: Option<Box<InLoopState>>,
}

impl Env {
    fn new(x: StateVector, seed: u64) -> Self {
        Self {
            x,
            t0: 0.0,
            j: 0,
            memory: IntegratorMemory::default(),
            failed: None,
            plant: None,
            wind: None,
            seed,
            sensing: None,
        }
    }

    /// Back to `x` at t = 0, its own vehicle, wind and seed kept (the sensors start again from
    /// the seed: [`Core::start_sensing`]).
    fn restart(&mut self, x: StateVector) {
        *self = Self { plant: self.plant.take(), wind: self.wind.take(), ..Self::new(x, self.seed) };
    }

    fn time(&self, hz: f64) -> f64 {
        self.t0 + self.j as f64 / hz
    }
}

impl Core {
    /// Starts `env`'s sensors and filter at its state (their first sample at t = 0, under the
    /// state's rotor speeds), when the simulator has sensors.
    fn start_sensing(&self, env: &mut Env) {
        if let Some(il) = &self.in_loop {
            let plant = env.plant.as_deref().unwrap_or(&self.plant);
            let wind = env.wind.as_ref().unwrap_or(&self.wind);
            env.sensing = Some(Box::new(il.start_at(env.seed, env.t0, &env.x, plant, wind)));
        }
    }

    /// One tick with `cmd` held: what `simulate` does between two ticks without latency.
    fn step(&self, env: &mut Env, cmd: &[f64], hz: f64) {
        if env.failed.is_some() {
            return;
        }
        let (t0, t1) = (env.t0 + env.j as f64 / hz, env.t0 + (env.j + 1) as f64 / hz);
        let u = [cmd[0], cmd[1], cmd[2], cmd[3]];
        let plant = env.plant.as_deref().unwrap_or(&self.plant);
        let wind = env.wind.as_ref().unwrap_or(&self.wind);
        let r = integrate_held(
            plant,
            &self.integrator,
            wind,
            &mut env.x,
            t0,
            t1,
            self.substep_s,
            &u,
            &mut env.memory,
        );
        env.j += 1;
        match r {
            Err(e) => env.failed = Some(e.to_string()),
            Ok(()) => {
                if let (Some(il), Some(s)) = (&self.in_loop, env.sensing.as_deref_mut()) {
                    s.tick(il, &Tick::new(t1, &env.x, plant, wind, &u));
                }
            }
        }
    }
}

/// The wind of a simulator from a `WindConfig` dict (the `[conditions.wind]` TOML form) and seed.
fn wind_from(py: Python<'_>, wind: Option<&Bound<'_, PyAny>>, seed: u64, duration_s: f64) -> PyResult<Wind> {
    let cfg = wind_config(py, wind)?;
    flight::conditions::wind_of(&cfg, seed, duration_s).map_err(|e| dynamics_error(py, "wind", e))
}

/// The `randomize` dict: `mass`, `inertia`, `thrust`, `motor_time` (fractions, absent: 0; see
/// flight::rl::Randomization), checked.
pub(crate) fn randomization(py: Python<'_>, d: Option<&Bound<'_, PyDict>>) -> PyResult<Randomization> {
    let mut r = Randomization::default();
    let Some(d) = d else { return Ok(r) };
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let slot = match key.as_str() {
            "mass" => &mut r.mass,
            "inertia" => &mut r.inertia,
            "thrust" => &mut r.thrust,
            "motor_time" => &mut r.motor_time,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "`randomize.{key}` is not an option: expected mass, inertia, thrust or motor_time"
                )));
            }
        };
        *slot = v.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "`randomize.{key}` must be a float, got {}",
                crate::convert::type_name(&v)
            ))
        })?;
    }
    let bad = r.check();
    if !bad.is_empty() {
        return Err(dynamics_error(py, "randomize", DynamicsError::InvalidParams(bad)));
    }
    Ok(r)
}

/// A `WindConfig` from its dict (the `[conditions.wind]` TOML form); None: still air.
pub(crate) fn wind_config(py: Python<'_>, wind: Option<&Bound<'_, PyAny>>) -> PyResult<WindConfig> {
    let Some(w) = wind else { return Ok(WindConfig::None) };
    to_toml(w, "wind")?.try_into().map_err(|e| config_error(py, "wind", e, &[]))
}

/// The `sensors` option: None (the true state), "indoor" or "outdoor".
pub(crate) fn sensor_profile(sensors: Option<&str>) -> PyResult<Option<SensorProfile>> {
    match sensors {
        None => Ok(None),
        Some("indoor") => Ok(Some(SensorProfile::Indoor)),
        Some("outdoor") => Ok(Some(SensorProfile::Outdoor)),
        Some(other) => Err(PyValueError::new_err(format!(
            "`sensors` = {other:?} is invalid: expected None (the true state), 'indoor' or 'outdoor'"
        ))),
    }
}

/// Checks the tick period and sub-step of a step-by-step simulator.
fn check_rates(py: Python<'_>, dt: f64, substep_s: f64) -> PyResult<()> {
    let opts = SimOptions { tick_hz: 1.0 / dt, substep_s, duration_s: dt, latency_s: 0.0 };
    opts.validate().map_err(|e| dynamics_error(py, &format!("dt = {dt} s (tick_hz = 1 / dt), substep_s"), e))
}

fn core_of(
    py: Python<'_>,
    vehicle: &quad_dynamics::Vehicle,
    dt: f64,
    substep_s: f64,
    integrator: &str,
    wind: Option<&Bound<'_, PyAny>>,
    seed: u64,
    wind_duration_s: f64,
    sensors: Option<&str>,
) -> PyResult<Core> {
    check_rates(py, dt, substep_s)?;
    let in_loop = sensor_profile(sensors)?
        .map(|p| InLoop::matched(p, 1.0 / dt, vehicle.gravity))
        .transpose()
        .map_err(|e| dynamics_error(py, "sensors", e))?;
    Ok(Core {
        plant: Quadcopter::new(vehicle.clone()),
        integrator: self::integrator(py, integrator, 1e-9)?,
        wind: wind_from(py, wind, seed, wind_duration_s)?,
        substep_s,
        in_loop,
    })
}

fn state_from(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<StateVector> {
    Ok(StateVector::from(fixed::<STATE_DIM>(obj, name)?))
}

/// One vehicle stepped from Python: `step(rotor_speeds)` holds the command over one tick `dt`
/// (integrated in sub-steps of at most `substep_s`) and returns the new state (20 floats).
#[pyclass(module = "quadpinn._quadpinn", name = "Sim")]
pub struct Sim {
    core: Core,
    env: Env,
    hz: f64,
}

#[pymethods]
impl Sim {
    #[new]
    #[pyo3(signature = (vehicle=None, dt=0.005, substep_s=1e-3, integrator="rk4", wind=None, seed=0, wind_duration_s=60.0, state=None, randomize=None, sensors=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        dt: f64,
        substep_s: f64,
        integrator: &str,
        wind: Option<&Bound<'_, PyAny>>,
        seed: u64,
        wind_duration_s: f64,
        state: Option<&Bound<'_, PyAny>>,
        randomize: Option<&Bound<'_, PyDict>>,
        sensors: Option<&str>,
    ) -> PyResult<Self> {
        // A randomised vehicle is the one simulated (drawn from `seed`).
        let nominal = vehicle_or_paper(vehicle);
        let vehicle = randomization(py, randomize)?.draw(&nominal, seed).unwrap_or(nominal);
        let core = core_of(py, &vehicle, dt, substep_s, integrator, wind, seed, wind_duration_s, sensors)?;
        let x = match state {
            Some(s) => state_from(s, "state")?,
            None => core.plant.hover_state(nalgebra::Vector3::zeros()),
        };
        let mut env = Env::new(x, seed);
        core.start_sensing(&mut env);
        Ok(Self { core, env, hz: 1.0 / dt })
    }

    /// Back to `state` (20 floats; default: a hover at the origin) at t = 0.
    #[pyo3(signature = (state=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        state: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = match state {
            Some(s) => state_from(s, "state")?,
            None => self.core.plant.hover_state(nalgebra::Vector3::zeros()),
        };
        self.env.restart(x);
        self.core.start_sensing(&mut self.env);
        Ok(self.env.x.as_slice().to_vec().into_pyarray(py))
    }

    /// Holds `rotor_speeds` (4 floats, rad/s; clamped to the vehicle's range by the plant) for one
    /// tick and returns the new state. Raises SimulationError if the state stops being finite.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        rotor_speeds: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = fixed::<4>(rotor_speeds, "rotor_speeds")?;
        if let Some(why) = &self.env.failed {
            return Err(SimulationError::new_err(format!(
                "the simulation stopped earlier: {why}; call reset()"
            )));
        }
        self.core.step(&mut self.env, &u, self.hz);
        if let Some(why) = &self.env.failed {
            return Err(SimulationError::new_err(why.clone()));
        }
        Ok(PyArray1::from_slice(py, self.env.x.as_slice()))
    }

    /// The current state (20 floats).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.env.x.as_slice())
    }

    /// With `sensors`, the EKF's estimate of the state (20 floats; its rotor entries 0), else None.
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.env.sensing.as_ref().map(|s| PyArray1::from_slice(py, s.estimate().as_slice()))
    }

    /// The time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.env.time(self.hz)
    }

    /// The tick period, s.
    #[getter]
    fn dt(&self) -> f64 {
        1.0 / self.hz
    }
}

/// B vehicles stepped at once: `step(rotor_cmds)` with a float64 (B, 4) array returns the (B, 20)
/// states, every vehicle integrated as `Sim` does, in parallel on a rayon pool with the GIL
/// released. A vehicle whose state stops being finite is frozen and flagged in `failed` (no
/// exception: the others go on).
#[pyclass(module = "quadpinn._quadpinn", name = "BatchSim")]
pub struct BatchSim {
    core: Core,
    envs: Vec<Env>,
    hz: f64,
    pool: Option<rayon::ThreadPool>,
}

/// Vehicles per rayon task: fewer than this run on the calling thread.
const MIN_PER_TASK: usize = 64;

/// The vehicle count of a batched simulator or environment: 1 to 2^24.
pub(crate) fn check_count(py: Python<'_>, n: usize) -> PyResult<()> {
    if (1..=1 << 24).contains(&n) {
        Ok(())
    } else {
        Err(config_error(py, "", format!("`n` = {n} is invalid: expected 1 to {}", 1 << 24), &[]))
    }
}

/// A pool of `threads` threads, or None (rayon's global pool).
pub(crate) fn pool_of(py: Python<'_>, threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(config_error(
            py,
            "",
            "`threads` = 0 is invalid: expected at least 1 (None: rayon's global pool)",
            &[],
        )),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(Some)
            .map_err(|e| PyValueError::new_err(format!("cannot start {t} threads: {e}"))),
    }
}

impl BatchSim {
    fn run<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(p) => p.install(f),
            None => f(),
        }
    }

    fn states_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = self.envs.iter().flat_map(|e| e.x.iter().copied()).collect();
        v.into_pyarray(py).reshape([self.envs.len(), STATE_DIM])
    }
}

#[pymethods]
impl BatchSim {
    #[new]
    #[pyo3(signature = (vehicle=None, n=1, dt=0.005, substep_s=1e-3, integrator="rk4", wind=None, seed=0, wind_duration_s=60.0, threads=None, wind_per_vehicle=false, randomize=None, sensors=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        n: usize,
        dt: f64,
        substep_s: f64,
        integrator: &str,
        wind: Option<&Bound<'_, PyAny>>,
        seed: u64,
        wind_duration_s: f64,
        threads: Option<usize>,
        wind_per_vehicle: bool,
        randomize: Option<&Bound<'_, PyDict>>,
        sensors: Option<&str>,
    ) -> PyResult<Self> {
        check_count(py, n)?;
        let vehicle = vehicle_or_paper(vehicle);
        let core = core_of(py, &vehicle, dt, substep_s, integrator, wind, seed, wind_duration_s, sensors)?;
        let x = core.plant.hover_state(nalgebra::Vector3::zeros());
        let pool = pool_of(py, threads)?;
        // Vehicle i: its own draw of the vehicle, of the wind and of the sensors' noise from seed + i.
        let mut envs: Vec<Env> = (0..n).map(|i| Env::new(x, seed.wrapping_add(i as u64))).collect();
        let r = randomization(py, randomize)?;
        let cfg = wind_config(py, wind)?;
        for e in envs.iter_mut() {
            e.plant = r.draw(core.plant.vehicle(), e.seed).map(|v| Box::new(Quadcopter::new(v)));
            if wind_per_vehicle {
                e.wind = Some(
                    flight::conditions::wind_of(&cfg, e.seed, wind_duration_s)
                        .map_err(|e| dynamics_error(py, "wind", e))?,
                );
            }
            core.start_sensing(e);
        }
        Ok(Self { core, envs, hz: 1.0 / dt, pool })
    }

    /// Number of vehicles.
    fn __len__(&self) -> usize {
        self.envs.len()
    }

    /// Sets the states of every vehicle (`states` (B, 20)) or of the vehicles `env_ids`
    /// (`states` (len(env_ids), 20)), at t = 0; default: a hover at the origin. Returns the states.
    #[pyo3(signature = (states=None, env_ids=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        states: Option<&Bound<'py, PyAny>>,
        env_ids: Option<Vec<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.envs.len();
        let ids: Vec<usize> = env_ids.unwrap_or_else(|| (0..n).collect());
        if let Some(&bad) = ids.iter().find(|&&i| i >= n) {
            return Err(PyValueError::new_err(format!("`env_ids` has {bad}: expected indices below {n}")));
        }
        let xs: Vec<StateVector> = match states {
            None => vec![self.core.plant.hover_state(nalgebra::Vector3::zeros()); ids.len()],
            Some(s) => with_f64_values(s, "states", 2, Some(STATE_DIM), |v, shape| {
                if shape[0] != ids.len() {
                    return Err(PyValueError::new_err(format!(
                        "`states` must have shape ({}, {STATE_DIM}) (one row per reset vehicle), got {shape:?}",
                        ids.len()
                    )));
                }
                Ok(v.chunks_exact(STATE_DIM).map(StateVector::from_column_slice).collect())
            })?,
        };
        for (&i, x) in ids.iter().zip(xs) {
            self.envs[i].restart(x);
            self.core.start_sensing(&mut self.envs[i]);
        }
        self.states_array(py)
    }

    /// Holds `rotor_cmds` (float64 (B, 4), rad/s, read without a copy when C-contiguous) for one
    /// tick of `dt` (default: the constructor's) and returns the (B, 20) states, or writes them
    /// into `out` (float64 (B, 20), C-contiguous) and returns it.
    #[pyo3(signature = (rotor_cmds, dt=None, out=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        rotor_cmds: &Bound<'py, PyAny>,
        dt: Option<f64>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.envs.len();
        if let Some(dt) = dt
            && 1.0 / dt != self.hz
        {
            check_rates(py, dt, self.core.substep_s)?;
            if self.core.in_loop.is_some() {
                return Err(PyValueError::new_err(format!(
                    "`dt` = {dt} is invalid with `sensors`: the IMU runs at the constructor's dt ({} s)",
                    1.0 / self.hz
                )));
            }
            // A new period: every vehicle's time goes on from where it is.
            let hz = self.hz;
            for e in &mut self.envs {
                e.t0 = e.time(hz);
                e.j = 0;
            }
            self.hz = 1.0 / dt;
        }
        let out = match out {
            Some(o) => {
                crate::convert::check_f64_array(&o, "out", 2, Some(STATE_DIM))?;
                let a = o.cast::<PyArray2<f64>>()?;
                if a.shape()[0] != n || !a.is_c_contiguous() {
                    return Err(PyValueError::new_err(format!(
                        "`out` must be a C-contiguous float64 array of shape ({n}, {STATE_DIM}), got {:?}",
                        a.shape()
                    )));
                }
                o
            }
            None => PyArray2::<f64>::zeros(py, [n, STATE_DIM], false).into_any(),
        };
        let out_arr = out.cast::<PyArray2<f64>>()?.clone();
        let mut rw = out_arr.try_readwrite().map_err(|e| PyValueError::new_err(format!("`out`: {e}")))?;
        let out_slice = rw.as_slice_mut().expect("checked C-contiguous");
        with_f64_values(rotor_cmds, "rotor_cmds", 2, Some(4), |cmds, shape| {
            if shape[0] != n {
                return Err(PyValueError::new_err(format!(
                    "`rotor_cmds` must have shape ({n}, 4) (one row per vehicle), got {shape:?}"
                )));
            }
            let hz = self.hz;
            let core = &self.core;
            let envs = &mut self.envs;
            let pool = &self.pool;
            if n < MIN_PER_TASK {
                // Too few for a task of their own: on this thread, with the GIL (no hand-off to
                // a pool and back per step).
                for ((e, u), o) in
                    envs.iter_mut().zip(cmds.chunks_exact(4)).zip(out_slice.chunks_exact_mut(STATE_DIM))
                {
                    core.step(e, u, hz);
                    o.copy_from_slice(e.x.as_slice());
                }
                return Ok(());
            }
            py.detach(|| {
                let mut work = move || {
                    envs.par_iter_mut()
                        .zip(cmds.par_chunks_exact(4))
                        .zip(out_slice.par_chunks_exact_mut(STATE_DIM))
                        .with_min_len(MIN_PER_TASK)
                        .for_each(|((e, u), o)| {
                            core.step(e, u, hz);
                            o.copy_from_slice(e.x.as_slice());
                        })
                };
                match pool {
                    Some(p) => p.install(work),
                    None => work(),
                }
            });
            Ok(())
        })?;
        drop(rw);
        Ok(out)
    }

    /// The (B, 20) states.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.states_array(py)
    }

    /// With `sensors`, the (B, 20) EKF estimates of the states (rotor entries 0), else None.
    #[getter]
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        if self.core.in_loop.is_none() {
            return Ok(None);
        }
        let mut v = Vec::with_capacity(self.envs.len() * STATE_DIM);
        for e in &self.envs {
            v.extend_from_slice(
                e.sensing.as_ref().expect("started with the simulator").estimate().as_slice(),
            );
        }
        v.into_pyarray(py).reshape([self.envs.len(), STATE_DIM]).map(Some)
    }

    /// Whether each vehicle's simulation stopped (its state stopped being finite), (B,) bool.
    #[getter]
    fn failed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.envs.iter().map(|e| e.failed.is_some()).collect::<Vec<bool>>().into_pyarray(py)
    }

    /// Why vehicle `i` stopped, or None.
    fn failure(&self, i: usize) -> PyResult<Option<String>> {
        self.envs
            .get(i)
            .map(|e| e.failed.clone())
            .ok_or_else(|| PyValueError::new_err(format!("no vehicle {i}")))
    }

    /// Each vehicle's time since its reset, s, (B,).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let hz = self.hz;
        self.envs.iter().map(|e| e.time(hz)).collect::<Vec<f64>>().into_pyarray(py)
    }

    /// The tick period, s.
    #[getter]
    fn dt(&self) -> f64 {
        1.0 / self.hz
    }

    /// Threads of its own pool (None: rayon's global pool, RAYON_NUM_THREADS or the cores).
    #[getter]
    fn threads(&self) -> usize {
        self.run(rayon::current_num_threads)
    }
}

/// A helpful TypeError for a plant state that is not 20 floats (re-used by the controllers).
pub fn measured_state(obj: &Bound<'_, PyAny>) -> PyResult<StateVector> {
    state_from(obj, "state").map_err(|e| {
        if e.is_instance_of::<PyTypeError>(obj.py()) {
            PyTypeError::new_err(format!(
                "{} (the plant state: 20 floats, see quadpinn.STATE_INDEX)",
                e.value(obj.py())
            ))
        } else {
            e
        }
    })
}
