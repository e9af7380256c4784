"""quadpinn: the quadcopter plant, the PID / FOPID / PID+FF / SE(3) / LQR controllers and the PINN
controller of the quadpinn Rust workspace, at Rust speed, from Python.

Everything computes in the Rust crates (the extension module ``quadpinn._quadpinn``); this package
re-exports it and adds the Gymnasium environments (``quadpinn.envs``), registered as
``quadpinn/Hover-v0`` and ``quadpinn/Track-v0`` when Gymnasium is installed. See docs/python.md.

The plant state is 20 floats (world ENU position and velocity, ZYX Euler angles, FLU body rates,
rotor speeds and rotor accelerations); ``STATE_INDEX`` names the slices.
"""

from ._quadpinn import (
    AXES,
    PLAN_CHANNELS,
    REFERENCE_FIELDS,
    STATE_DIM,
    TRAJECTORY_COLUMNS,
    BatchSim,
    ConfigError,
    Controller,
    ExperimentConfig,
    PinnPlan,
    Sim,
    SimulationError,
    Vehicle,
    __version__,
    fly,
    simulate,
    train_pinn,
)

#: Slices of the 20-float plant state (quad_dynamics::state::idx).
STATE_INDEX = {
    "position": slice(0, 3),
    "velocity": slice(3, 6),
    "euler": slice(6, 9),
    "omega": slice(9, 12),
    "rotor_speeds": slice(12, 16),
    "rotor_accels": slice(16, 20),
}

__all__ = [
    "AXES",
    "PLAN_CHANNELS",
    "REFERENCE_FIELDS",
    "STATE_DIM",
    "STATE_INDEX",
    "TRAJECTORY_COLUMNS",
    "BatchSim",
    "ConfigError",
    "Controller",
    "ExperimentConfig",
    "PinnPlan",
    "Sim",
    "SimulationError",
    "Vehicle",
    "__version__",
    "fly",
    "simulate",
    "train_pinn",
]

try:  # The environments need Gymnasium, an optional dependency (pip install quadpinn[gym]).
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - exercised only without gymnasium
    pass
else:
    from .envs import register_envs as _register_envs

    _register_envs()
