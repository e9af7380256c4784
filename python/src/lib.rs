//! `quadpinn._quadpinn`: the Python extension module of quadpinn (pyo3). A top layer like the
//! CLI: every computation is the workspace crates'; this crate converts Python values, validates
//! them with the crates' own checks and raises their errors as Python exceptions.
//!
//! The pure-Python package around it (python/quadpinn/) re-exports everything and adds the
//! Gymnasium environments; docs/python.md is the user's page.

mod control;
mod convert;
mod env;
mod pinn;
mod plant;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _quadpinn(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ConfigError", py.get_type::<convert::ConfigError>())?;
    m.add("SimulationError", py.get_type::<convert::SimulationError>())?;
    m.add_class::<plant::PyVehicle>()?;
    m.add_class::<plant::Sim>()?;
    m.add_class::<plant::BatchSim>()?;
    m.add_class::<env::EnvCore>()?;
    m.add_class::<control::PyConfig>()?;
    m.add_class::<control::PyController>()?;
    m.add_class::<pinn::PinnPlan>()?;
    m.add_function(wrap_pyfunction!(plant::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(control::fly, m)?)?;
    m.add_function(wrap_pyfunction!(pinn::train_pinn, m)?)?;
    m.add("STATE_DIM", quad_dynamics::STATE_DIM)?;
    let rl = pyo3::types::PyDict::new(py);
    rl.set_item("OBS_DIM", flight::rl::OBS_DIM)?;
    rl.set_item("OBS_SCALE", flight::rl::OBS_SCALE.to_vec())?;
    rl.set_item("OBS_CLIP", flight::rl::OBS_CLIP)?;
    rl.set_item("CRASH_PENALTY", flight::rl::CRASH_PENALTY)?;
    m.add("RL_TASK", rl)?;
    m.add("REFERENCE_FIELDS", control::REFERENCE_FIELDS.to_vec())?;
    m.add("PLAN_CHANNELS", pinn::PLAN_CHANNELS.to_vec())?;
    m.add("TRAJECTORY_COLUMNS", flight::replay::TRAJECTORY_COLUMNS.to_vec())?;
    m.add("AXES", flight::AXES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
