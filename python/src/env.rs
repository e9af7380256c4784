//! `EnvCore`: the Gymnasium environments' vehicles, stepped and scored by `flight::rl` (the task's
//! definitions live there; python/quadpinn/envs.py wraps this in Gymnasium's API). One vehicle,
//! or a few, step on the calling thread with the GIL held (no hand-off to a pool per step);
//! many step on a rayon pool with the GIL released, as `BatchSim` does. Each episode draws its
//! own wind realisation, randomised vehicle and sensor noise from the seed its reset is given.

use flight::rl::{ActionMode, Episode, OBS_DIM, Reference, StepOutcome, Task, TaskOptions};
use nalgebra::Vector3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quad_dynamics::{STATE_DIM, StateVector};
use rayon::prelude::*;

use crate::convert::{dynamics_error, type_name, with_f64_values};
use crate::plant::{
    PyVehicle, check_count, pool_of, randomization, sensor_profile, vehicle_or_paper, wind_config,
};

/// Vehicles below which a step stays on the calling thread (and keeps the GIL).
const MIN_PARALLEL: usize = 128;

/// The vehicles of one task (see `flight::rl`): `step(actions)` for B vehicles at once,
/// `step_one(action)` for a single environment (returns Gymnasium's 5-tuple).
#[pyclass(module = "quadpinn._quadpinn", name = "EnvCore")]
pub struct EnvCore {
    task: Task,
    episodes: Vec<Episode>,
    pool: Option<rayon::ThreadPool>,
}

/// Four finite floats from a float32 or float64 array of 4 values (any shape) or a sequence.
fn action4(obj: &Bound<'_, PyAny>) -> PyResult<[f64; 4]> {
    let mut a = [0.0; 4];
    let n = if let Ok(arr) = obj.cast::<PyArrayDyn<f32>>() {
        let ro = arr.try_readonly().map_err(|e| PyValueError::new_err(format!("`action`: {e}")))?;
        let v = ro.as_array();
        for (a, v) in a.iter_mut().zip(v.iter()) {
            *a = f64::from(*v);
        }
        v.len()
    } else if let Ok(arr) = obj.cast::<PyArrayDyn<f64>>() {
        let ro = arr.try_readonly().map_err(|e| PyValueError::new_err(format!("`action`: {e}")))?;
        let v = ro.as_array();
        a.iter_mut().zip(v.iter()).for_each(|(a, v)| *a = *v);
        v.len()
    } else {
        let v: Vec<f64> = obj.extract().map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err(format!(
                "`action` must be 4 floats (a float32 or float64 array or a sequence), got {}",
                type_name(obj)
            ))
        })?;
        a.iter_mut().zip(&v).for_each(|(a, v)| *a = *v);
        v.len()
    };
    if n != 4 {
        return Err(PyValueError::new_err(format!("`action` must have 4 values, got {n}")));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("the actions must be finite, got {a:?}")));
    }
    Ok(a)
}

impl EnvCore {
    fn info_dict<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let ep = &self.episodes[i];
        let (p, v, yaw) = self.task.reference_at(ep);
        let d = PyDict::new(py);
        d.set_item("t", ep.k as f64 * self.task.options().dt)?;
        d.set_item("state", PyArray1::from_slice(py, ep.x.as_slice()))?;
        d.set_item("position_error_m", self.task.position_error(ep))?;
        d.set_item("crash_reason", ep.crash.map(|c| c.name()))?;
        d.set_item("estimate", ep.estimate().map(|x| PyArray1::from_slice(py, x.as_slice())))?;
        let r = PyDict::new(py);
        r.set_item("position_m", PyArray1::from_slice(py, p.as_slice()))?;
        r.set_item("velocity_m_s", PyArray1::from_slice(py, v.as_slice()))?;
        r.set_item("yaw_rad", yaw)?;
        d.set_item("reference", r)?;
        Ok(d)
    }
}

#[pymethods]
impl EnvCore {
    /// `reference`: float64 (steps + 1, 7), per tick position (3), velocity (3), yaw.
    #[new]
    #[pyo3(signature = (reference, vehicle=None, n=1, dt=0.01, substep_s=1e-3, action="rotor_speeds", max_tilt_deg=90.0, max_error_m=5.0, normalize_obs=false, wind=None, randomize=None, latency_s=0.0, yaw_weight=0.0, sensors=None, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        reference: &Bound<'_, PyAny>,
        vehicle: Option<PyRef<'_, PyVehicle>>,
        n: usize,
        dt: f64,
        substep_s: f64,
        action: &str,
        max_tilt_deg: f64,
        max_error_m: f64,
        normalize_obs: bool,
        wind: Option<&Bound<'_, PyAny>>,
        randomize: Option<&Bound<'_, PyDict>>,
        latency_s: f64,
        yaw_weight: f64,
        sensors: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        check_count(py, n)?;
        let action = match action {
            "rotor_speeds" => ActionMode::RotorSpeeds,
            "wrench" => ActionMode::Wrench,
            other => {
                return Err(PyValueError::new_err(format!(
                    "`action` = {other:?} is invalid: expected 'rotor_speeds' or 'wrench'"
                )));
            }
        };
        let sensors = sensor_profile(sensors)?;
        let reference = with_f64_values(reference, "reference", 2, Some(7), |v, _| {
            let rows = v.chunks_exact(7);
            Ok(Reference {
                position: rows.clone().map(|r| Vector3::new(r[0], r[1], r[2])).collect(),
                velocity: rows.clone().map(|r| Vector3::new(r[3], r[4], r[5])).collect(),
                yaw: rows.map(|r| r[6]).collect(),
            })
        })?;
        let ticks = latency_s / dt;
        if !(ticks >= 0.0 && (ticks - ticks.round()).abs() < 1e-9) {
            return Err(PyValueError::new_err(format!(
                "`latency_s` = {latency_s} is invalid: expected a whole number of ticks of dt = {dt} s (0, {dt}, {}, ...)",
                2.0 * dt
            )));
        }
        let opts = TaskOptions {
            dt,
            substep_s,
            action,
            max_tilt_rad: max_tilt_deg.to_radians(),
            max_error_m,
            normalize_obs,
            wind: wind_config(py, wind)?,
            randomize: randomization(py, randomize)?,
            latency_ticks: ticks.round() as usize,
            yaw_weight,
            sensors,
        };
        let task = Task::new(vehicle_or_paper(vehicle), reference, opts)
            .map_err(|e| dynamics_error(py, "the environment", e))?;
        let start = task.start();
        Ok(Self { task, episodes: vec![Episode::new(start); n], pool: pool_of(py, threads)? })
    }

    /// Number of vehicles.
    fn __len__(&self) -> usize {
        self.episodes.len()
    }

    /// Restarts the vehicles `env_ids` from `states` (float64 (len(env_ids), 20)) at t = 0, each
    /// episode's randomised vehicle, wind realisation and latency drawn from its entry of `seeds`.
    fn reset(&mut self, states: &Bound<'_, PyAny>, env_ids: Vec<usize>, seeds: Vec<u64>) -> PyResult<()> {
        let n = self.episodes.len();
        if let Some(&bad) = env_ids.iter().find(|&&i| i >= n) {
            return Err(PyValueError::new_err(format!("`env_ids` has {bad}: expected indices below {n}")));
        }
        if seeds.len() != env_ids.len() {
            return Err(PyValueError::new_err(format!(
                "`seeds` has {} entries: expected one per reset vehicle ({})",
                seeds.len(),
                env_ids.len()
            )));
        }
        with_f64_values(states, "states", 2, Some(STATE_DIM), |v, shape| {
            if shape[0] != env_ids.len() {
                return Err(PyValueError::new_err(format!(
                    "`states` must have shape ({}, {STATE_DIM}) (one row per reset vehicle), got {shape:?}",
                    env_ids.len()
                )));
            }
            for ((&i, x), &seed) in env_ids.iter().zip(v.chunks_exact(STATE_DIM)).zip(&seeds) {
                self.episodes[i] = self.task.episode(StateVector::from_column_slice(x), seed);
            }
            Ok(())
        })
    }

    /// One tick of every vehicle with `actions` (float64 (B, 4), finite; clipped to [-1, 1]):
    /// (observations float32 (B, 16), rewards (B,), terminated (B,), truncated (B,)).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let n = self.episodes.len();
        let mut obs = vec![0f32; n * OBS_DIM];
        let mut outcomes = vec![StepOutcome { reward: 0.0, terminated: false, truncated: false }; n];
        with_f64_values(actions, "actions", 2, Some(4), |a, shape| {
            if shape[0] != n {
                return Err(PyValueError::new_err(format!(
                    "`actions` must have shape ({n}, 4) (one row per vehicle), got {shape:?}"
                )));
            }
            let task = &self.task;
            let one = |((ep, a), (o, s)): ((&mut Episode, &[f64]), (&mut [f32], &mut StepOutcome))| {
                *s = task.step(ep, &[a[0], a[1], a[2], a[3]]);
                task.observe(ep, o.try_into().expect("16 values"));
            };
            let episodes = &mut self.episodes;
            if n < MIN_PARALLEL {
                episodes
                    .iter_mut()
                    .zip(a.chunks_exact(4))
                    .zip(obs.chunks_exact_mut(OBS_DIM).zip(outcomes.iter_mut()))
                    .for_each(one);
            } else {
                let pool = &self.pool;
                let (obs, outcomes) = (&mut obs, &mut outcomes);
                py.detach(move || {
                    let mut work = move || {
                        episodes
                            .par_iter_mut()
                            .zip(a.par_chunks_exact(4))
                            .zip(obs.par_chunks_exact_mut(OBS_DIM).zip(outcomes.par_iter_mut()))
                            .with_min_len(MIN_PARALLEL / 2)
                            .for_each(one)
                    };
                    match pool {
                        Some(p) => p.install(work),
                        None => work(),
                    }
                });
            }
            Ok(())
        })?;
        let obs = obs.into_pyarray(py).reshape([n, OBS_DIM])?;
        let rewards: Vec<f64> = outcomes.iter().map(|s| s.reward).collect();
        let term: Vec<bool> = outcomes.iter().map(|s| s.terminated).collect();
        let trunc: Vec<bool> = outcomes.iter().map(|s| s.truncated).collect();
        Ok((obs, rewards.into_pyarray(py), term.into_pyarray(py), trunc.into_pyarray(py)))
    }

    /// One tick of vehicle 0 with `action` (4 floats, any float array or sequence): Gymnasium's
    /// (observation float32 (16,), reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step_one<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let a = action4(action)?;
        let s = self.task.step(&mut self.episodes[0], &a);
        let mut o = [0f32; OBS_DIM];
        self.task.observe(&self.episodes[0], &mut o);
        Ok((PyArray1::from_slice(py, &o), s.reward, s.terminated, s.truncated, self.info_dict(py, 0)?))
    }

    /// The observations, float32 (B, 16).
    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut obs = vec![0f32; self.episodes.len() * OBS_DIM];
        for (ep, o) in self.episodes.iter().zip(obs.chunks_exact_mut(OBS_DIM)) {
            self.task.observe(ep, o.try_into().expect("16 values"));
        }
        obs.into_pyarray(py).reshape([self.episodes.len(), OBS_DIM])
    }

    /// Vehicle `i`'s info: t, state, position_error_m, crash_reason, estimate, reference.
    fn info<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        if i >= self.episodes.len() {
            return Err(PyValueError::new_err(format!("no vehicle {i}")));
        }
        self.info_dict(py, i)
    }

    /// Every vehicle's info as a vector env gives it: t, position_error_m and crash_reason as
    /// arrays, each with its `_` mask.
    fn infos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let eps = &self.episodes;
        let dt = self.task.options().dt;
        let t: Vec<f64> = eps.iter().map(|e| e.k as f64 * dt).collect();
        let err: Vec<f64> = eps.iter().map(|e| self.task.position_error(e)).collect();
        let none = py.None();
        let names: Vec<Py<PyAny>> = eps
            .iter()
            .map(|e| match e.crash {
                Some(c) => pyo3::types::PyString::intern(py, c.name()).into_any().unbind(),
                None => none.clone_ref(py),
            })
            .collect();
        let d = PyDict::new(py);
        d.set_item("t", t.into_pyarray(py))?;
        d.set_item("position_error_m", err.into_pyarray(py))?;
        d.set_item("crash_reason", names.into_pyarray(py))?;
        let mask = || vec![true; eps.len()].into_pyarray(py);
        for key in ["t", "position_error_m", "crash_reason"] {
            d.set_item(format!("_{key}"), mask())?;
        }
        Ok(d)
    }

    /// The (B, 20) plant states.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = self.episodes.iter().flat_map(|e| e.x.iter().copied()).collect();
        v.into_pyarray(py).reshape([self.episodes.len(), STATE_DIM])
    }

    /// Ticks since each vehicle's reset, (B,).
    #[getter]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.episodes.iter().map(|e| e.k as u64).collect::<Vec<u64>>().into_pyarray(py)
    }

    /// Ticks of an episode.
    #[getter]
    fn steps(&self) -> usize {
        self.task.reference().steps()
    }
}
