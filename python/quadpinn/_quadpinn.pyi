"""Type stubs of quadpinn._quadpinn, the Rust extension (pyo3) of the quadpinn package."""

from os import PathLike
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayLike = Union[Sequence[float], FloatArray]
StrPath = Union[str, "PathLike[str]"]

__version__: str
#: Length of the plant state (20).
STATE_DIM: int
#: flight::rl's constants: OBS_DIM, OBS_SCALE, OBS_CLIP, CRASH_PENALTY (quadpinn.envs re-exports them).
RL_TASK: dict[str, Any]
#: Columns of a reference array (ExperimentConfig.reference_array).
REFERENCE_FIELDS: list[str]
#: Channels of a PINN plan (PinnPlan.sample).
PLAN_CHANNELS: list[str]
#: Columns of the CLI's trajectory CSV and of the `table` array of a trajectory.
TRAJECTORY_COLUMNS: list[str]
#: Axes of a flight's metrics: x, y, z, roll, pitch, yaw.
AXES: list[str]

class ConfigError(ValueError):
    """An invalid vehicle, controller, config, conditions or option. The message names every
    invalid field with its value and allowed range, or the unknown key; `fields` lists
    (name, value, expected) tuples when the Rust side listed them."""

    fields: list[tuple[str, str, str]]

class SimulationError(RuntimeError):
    """A simulation stopped: the state became non-finite (time and component in the message)."""

class Vehicle:
    """A validated vehicle (quad_dynamics::Vehicle). `Vehicle(**kwargs)` is the paper's vehicle
    changed by TOML keys: top-level (`mass_kg=1.3`) and sections as dicts
    (`rotors={"thrust_coeff": 1.2e-5}`); raises ConfigError like a file would."""

    def __init__(self, **kwargs: Any) -> None: ...
    @staticmethod
    def paper() -> Vehicle:
        """The paper's vehicle (configs/vehicles/paper.toml)."""
    @staticmethod
    def from_toml(text: str) -> Vehicle:
        """A vehicle from TOML text."""
    @staticmethod
    def from_file(path: StrPath) -> Vehicle:
        """A vehicle from a TOML file."""
    def replace(self, **kwargs: Any) -> Vehicle:
        """A copy with TOML keys merged in (as the constructor)."""
    def to_toml(self) -> str:
        """The vehicle as TOML text."""
    def hover_state(self, position: Optional[ArrayLike] = None) -> FloatArray:
        """The 20-float state of a hover at `position` (default the origin)."""
    def mix(self, wrenches: FloatArray) -> FloatArray:
        """Rotor speeds (B, 4) for wrenches (B, 4): thrust N, torques N m (clamped)."""
    @property
    def name(self) -> str: ...
    @property
    def mass_kg(self) -> float: ...
    @property
    def gravity(self) -> float: ...
    @property
    def inertia(self) -> tuple[float, float, float]: ...
    @property
    def thrust_coeff(self) -> float: ...
    @property
    def drag_torque_coeff(self) -> float: ...
    @property
    def motor_offset_m(self) -> float: ...
    @property
    def speed_min(self) -> float: ...
    @property
    def speed_max(self) -> float: ...
    @property
    def hover_speed(self) -> float:
        """The rotor speed that holds a hover, rad/s."""

def simulate(
    vehicle: Optional[Vehicle] = None,
    rotor_speeds: Union[None, StrPath, FloatArray] = None,
    duration: float = 6.0,
    integrator: str = "rk4",
    substep_s: float = 1e-3,
    tick_hz: float = 200.0,
    latency_s: float = 0.0,
    tol: float = 1e-9,
) -> dict[str, Any]:
    """Replays piecewise-constant rotor commands from a hover at the origin, as
    `quadpinn simulate` does (bit for bit). `rotor_speeds`: a CSV file (t_start,w1,w2,w3,w4), a
    float64 (n, 5) array of the same columns, or None (configs/rotor-speeds/demo.csv).
    `integrator`: "rk4", "dopri5" (tolerance `tol`) or "euler". Returns `t` (n,), `state`
    (n, 20), `command` and `rotor_speeds` (n, 4), `table` (n, 13: TRAJECTORY_COLUMNS) and
    `evaluations`."""

class Sim:
    """One vehicle stepped from Python: each `step` holds the rotor commands for `dt` (RK4
    sub-steps of at most `substep_s`). `wind`: a [conditions.wind] dict, e.g.
    {"kind": "dryden", "severity": "light"}, drawn from `seed`. `randomize`: {"mass": 0.2,
    "inertia": 0.2, "thrust": 0.1, "motor_time": 0.5}, the vehicle's factors drawn uniformly in
    [1 - r, 1 + r] from `seed` (flight::rl::Randomization). `sensors`: "indoor" or "outdoor",
    the project's sensors (IMU at `dt`) into its EKF, noise from `seed`: `estimate` after each
    step and reset (the true state is still `step`'s return)."""

    def __init__(
        self,
        vehicle: Optional[Vehicle] = None,
        dt: float = 0.005,
        substep_s: float = 1e-3,
        integrator: str = "rk4",
        wind: Optional[Mapping[str, Any]] = None,
        seed: int = 0,
        wind_duration_s: float = 60.0,
        state: Optional[ArrayLike] = None,
        randomize: Optional[Mapping[str, float]] = None,
        sensors: Optional[str] = None,
    ) -> None: ...
    def reset(self, state: Optional[ArrayLike] = None) -> FloatArray:
        """Back to `state` (default: a hover at the origin) at t = 0."""
    def step(self, rotor_speeds: ArrayLike) -> FloatArray:
        """Holds 4 rotor speed commands (rad/s) for one tick; returns the new state (20,).
        Raises SimulationError if the state stops being finite."""
    @property
    def state(self) -> FloatArray: ...
    @property
    def estimate(self) -> Optional[FloatArray]:
        """With `sensors`, the EKF's estimate (20,; rotor entries 0), else None."""
    @property
    def time(self) -> float: ...
    @property
    def dt(self) -> float: ...

class BatchSim:
    """B vehicles stepped at once in Rust on a rayon pool (its own with `threads`, else the
    global one), the GIL released; the same bits as `Sim` for each vehicle, whatever the
    thread count. A vehicle whose state stops being finite is frozen and flagged in `failed`.
    Vehicle i is `Sim(seed=seed + i, ...)`'s with `randomize` (its own vehicle) and, with
    `wind_per_vehicle=True`, its own wind realisation (else one realisation for all), and with
    `sensors` its own sensor noise (`estimates`; `step(dt=...)` cannot change the period then)."""

    def __init__(
        self,
        vehicle: Optional[Vehicle] = None,
        n: int = 1,
        dt: float = 0.005,
        substep_s: float = 1e-3,
        integrator: str = "rk4",
        wind: Optional[Mapping[str, Any]] = None,
        seed: int = 0,
        wind_duration_s: float = 60.0,
        threads: Optional[int] = None,
        wind_per_vehicle: bool = False,
        randomize: Optional[Mapping[str, float]] = None,
        sensors: Optional[str] = None,
    ) -> None: ...
    def __len__(self) -> int: ...
    def reset(self, states: Optional[FloatArray] = None, env_ids: Optional[Sequence[int]] = None) -> FloatArray:
        """Sets the states (B, 20) of every vehicle, or (len(env_ids), 20) of some, at t = 0;
        default a hover at the origin. Returns every state (B, 20)."""
    def step(self, rotor_cmds: FloatArray, dt: Optional[float] = None, out: Optional[FloatArray] = None) -> FloatArray:
        """Holds `rotor_cmds` (float64 (B, 4), rad/s; read without a copy when C-contiguous) for
        one tick and returns the states (B, 20), written into `out` when given. Raises
        TypeError for another dtype, ValueError for a wrong shape or a non-finite value."""
    @property
    def states(self) -> FloatArray: ...
    @property
    def estimates(self) -> Optional[FloatArray]:
        """With `sensors`, the (B, 20) EKF estimates, else None."""
    @property
    def failed(self) -> npt.NDArray[np.bool_]: ...
    def failure(self, i: int) -> Optional[str]:
        """Why vehicle i stopped, or None."""
    @property
    def times(self) -> FloatArray: ...
    @property
    def dt(self) -> float: ...
    @property
    def threads(self) -> int: ...

class EnvCore:
    """The vehicles of a Gymnasium environment's task (flight::rl; quadpinn.envs wraps it):
    stepped, observed and scored in Rust, on the calling thread below 128 vehicles, else on a
    rayon pool with the GIL released."""

    def __init__(
        self,
        reference: FloatArray,
        vehicle: Optional[Vehicle] = None,
        n: int = 1,
        dt: float = 0.01,
        substep_s: float = 1e-3,
        action: str = "rotor_speeds",
        max_tilt_deg: float = 90.0,
        max_error_m: float = 5.0,
        normalize_obs: bool = False,
        wind: Optional[Mapping[str, Any]] = None,
        randomize: Optional[Mapping[str, float]] = None,
        latency_s: float = 0.0,
        yaw_weight: float = 0.0,
        sensors: Optional[str] = None,
        threads: Optional[int] = None,
    ) -> None:
        """`reference`: float64 (steps + 1, 7), per tick position, velocity, yaw."""
    def __len__(self) -> int: ...
    def reset(self, states: FloatArray, env_ids: Sequence[int], seeds: Sequence[int]) -> None:
        """Restarts the vehicles env_ids from states (len(env_ids), 20) at t = 0, each episode's
        randomised vehicle, wind realisation, latency and sensor noise drawn from its seed."""
    def step(self, actions: FloatArray) -> tuple[npt.NDArray[np.float32], FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """One tick of every vehicle (actions float64 (B, 4)): observations, rewards, terminated, truncated."""
    def step_one(self, action: Any) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """One tick of vehicle 0: Gymnasium's 5-tuple."""
    def obs(self) -> npt.NDArray[np.float32]: ...
    def info(self, i: int) -> dict[str, Any]: ...
    def infos(self) -> dict[str, Any]: ...
    @property
    def states(self) -> FloatArray: ...
    @property
    def k(self) -> npt.NDArray[np.uint64]: ...
    @property
    def steps(self) -> int: ...

class ExperimentConfig:
    """An experiment config (trajectory, rates, [run], [conditions]); star() is the default."""

    @staticmethod
    def star() -> ExperimentConfig:
        """configs/star.toml (compiled in)."""
    @staticmethod
    def from_toml(text: str) -> ExperimentConfig: ...
    @staticmethod
    def from_file(path: StrPath) -> ExperimentConfig: ...
    def replace(self, **sections: Any) -> ExperimentConfig:
        """A copy with sections merged in, e.g. run={"epochs": 50}."""
    def to_toml(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def duration(self) -> float: ...
    @property
    def tick_hz(self) -> float: ...
    @property
    def substep_s(self) -> float: ...
    @property
    def run(self) -> dict[str, Any]: ...
    @property
    def conditions(self) -> dict[str, Any]: ...
    def reference(self, t: float) -> dict[str, Any]:
        """The reference at t: position, velocity, acceleration, jerk, snap, yaw, yaw_rate, yaw_accel."""
    def reference_array(self, times: Sequence[float]) -> FloatArray:
        """The reference at `times`, (n, 18), columns REFERENCE_FIELDS."""
    def desired(self, times: Sequence[float], vehicle: Optional[Vehicle] = None) -> FloatArray:
        """Desired x, y, z, roll, pitch, yaw (flatness attitude) at `times`, (n, 6)."""
    def ticks(self) -> FloatArray:
        """The controller's tick times over the trajectory."""

class Controller:
    """A controller file (PID / FOPID / PID+FF cascade, SE(3), LQR) for a vehicle at a config's
    tick rate; `update` steps it."""

    @staticmethod
    def from_file(path: StrPath, vehicle: Optional[Vehicle] = None, config: Optional[ExperimentConfig] = None) -> Controller: ...
    @staticmethod
    def from_toml(text: str, vehicle: Optional[Vehicle] = None, config: Optional[ExperimentConfig] = None) -> Controller: ...
    @staticmethod
    def bundled(name: str, vehicle: Optional[Vehicle] = None, config: Optional[ExperimentConfig] = None) -> Controller:
        """A file of configs/controllers by name, e.g. "pid-tuned", "pidff-tuned", "se3-tuned"."""
    @staticmethod
    def bundled_names() -> list[str]: ...
    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> str:
        """"cascade", "se3" or "lqr"."""
    @property
    def feedforward(self) -> bool: ...
    @property
    def dt(self) -> float: ...
    def to_toml(self) -> str: ...
    def reset(self) -> None:
        """Back to rest: the next update starts the controller at its state."""
    def update(self, t: float, reference: Union[None, Mapping[str, Any], ArrayLike], state: ArrayLike) -> FloatArray:
        """Rotor speed commands (4,) at time t for `reference` (a dict, 18 floats, or None: the
        config's trajectory at t) given the plant `state` (20 floats)."""
    @property
    def last_command(self) -> Optional[dict[str, Any]]:
        """clipped, thrust, torque, rate_sp of the last update."""

def fly(
    controller: Controller,
    config: Optional[ExperimentConfig] = None,
    vehicle: Optional[Vehicle] = None,
    seed: int = 0,
    conditions: Union[None, str, Mapping[str, Any]] = None,
    pinn: Optional[PinnPlan] = None,
) -> dict[str, Any]:
    """Flies the controller along the config's trajectory as `quadpinn fly` does (bit for bit).
    `conditions`: None (ideal), "config" (its [conditions]) or a [conditions] dict. Returns
    name, metrics (per axis mae, mse, ise, max), rotors, crash, estimation, clipped_ticks and
    trajectory (t, state, command, rotor_speeds, table, desired, errors)."""

class PinnPlan:
    """A trained PINN for a config's trajectory; `sample` evaluates it."""

    @staticmethod
    def from_weights(text: Optional[str] = None, path: Optional[StrPath] = None, config: Optional[ExperimentConfig] = None) -> PinnPlan: ...
    def to_text(self) -> str: ...
    def save(self, path: StrPath) -> None: ...
    @property
    def channels(self) -> list[str]: ...
    @property
    def n_params(self) -> int: ...
    @property
    def precision(self) -> str: ...
    def sample(self, times: Optional[Sequence[float]] = None) -> dict[str, FloatArray]:
        """t (n,), q, dq, ddq (n, 10): the channels and their time derivatives."""

def train_pinn(
    config: Optional[ExperimentConfig] = None,
    vehicle: Optional[Vehicle] = None,
    optimizer: str = "adam",
    epochs: Optional[int] = None,
    lbfgs_iters: Optional[int] = None,
    lr: Optional[float] = None,
    seed: Optional[int] = None,
    progress: Union[None, bool, Callable[[int, int, float], Any]] = None,
    fly: bool = True,
) -> dict[str, Any]:
    """Trains one PINN of the config's [run] as `quadpinn run` does and flies it. Ctrl-C stops
    it and returns the best weights (interrupted=True). Returns model, optimizer, lr,
    epochs_run, best_loss, best_epoch, stop, interrupted, diverged, backoffs, lbfgs, precision,
    losses, plan_errors, train_s, weights (text), flight (as fly's) and plan (a PinnPlan)."""
