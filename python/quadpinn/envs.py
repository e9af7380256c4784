"""Gymnasium environments of the quadpinn plant: ``quadpinn/Hover-v0`` and ``quadpinn/Track-v0``,
one vehicle each (:class:`QuadEnv`), and :class:`QuadVectorEnv`, a ``gymnasium.vector.VectorEnv``
of B vehicles stepped together by the batched simulator (:class:`quadpinn.BatchSim`: Rust, every
core, the GIL released).

Both tasks share one definition (docs/python.md has it as a table):

Observation (float32, 16): position error ``p - p_ref`` (m, world ENU), velocity error
``v - v_ref`` (m/s), roll, pitch and yaw error ``yaw - yaw_ref`` wrapped to (-pi, pi] (rad), body
rates (rad/s, FLU), and the rotor speeds normalised as the actions, ``(w - w_hover) / dw``.

Action (float32, 4, in [-1, 1]):

* ``action="rotor_speeds"`` (default): rotor speed commands ``w_i = w_hover + a_i dw`` with
  ``dw = min(w_max - w_hover, w_hover - w_min)`` (a = 0 hovers); the motors follow with their
  own dynamics.
* ``action="wrench"``: collective thrust ``T = m g (1 + a_0)`` and body torques
  ``tau = a_{1:3} * (0.5 d m g / 4, 0.5 d m g / 4, 0.5 (c / b) m g / 4)`` (d the motor offset,
  b and c the thrust and drag-torque coefficients), mixed into rotor speeds by the vehicle's
  mixer (quad_dynamics::Mixer, squared speeds clamped to the rotor range).

Reward per step: an alive bonus of 1 minus bounded costs,
``1 - 0.5 min(|e_p|, 1) - 0.2 min(|e_v| / 2, 1) - 0.1 min(|omega| / 5, 1) - 0.05 |a|^2 / 4``
``- yaw_weight min(|e_yaw| / pi, 1)`` (``yaw_weight`` 0 by default, at most 0.15; between 0.15 -
``yaw_weight`` and 1: every step in the air earns something), and ``-10`` on the step that crashes
(no reward after it): staying up always beats crashing, whatever the errors. ``terminated`` on a crash: below the ground (z < 0), roll or pitch beyond
``max_tilt_deg`` (default 90, as flight::CrashLimits), a position error beyond
``max_error_m`` (5 m), or a non-finite state. ``truncated`` when the episode's time is up
(Hover: ``episode_s`` = 5 s; Track: the config's trajectory, 25.2 s for configs/star.toml).

Hover: hold ``target`` (default (0, 0, 1.5) m, yaw 0) from a start drawn around it. Track: follow
the experiment config's reference (default configs/star.toml) from around its start. The start:
position offset uniform in ``+-init_noise`` m per axis, velocity ``+-init_noise / 2`` m/s, roll
and pitch ``+-init_noise / 5`` rad, rotors at hover speed; ``init_noise=0`` starts exactly at
the reference. ``reset(seed=s)`` seeds the draw (Gymnasium's ``np_random``); the vector env's
vehicle ``i`` draws from seed ``s + i``, the same numbers as a single env reset with ``s + i``.

Realism (flight::rl, docs/python.md), each episode drawing its own from the same generator:

* ``wind``: a ``[conditions.wind]`` dict (``{"kind": "dryden", "severity": "light"}``), a
  realisation of its own per episode and vehicle;
* ``randomize``: ``{"mass": 0.2, "inertia": 0.2, "thrust": 0.1, "motor_time": 0.5}``, each
  factor drawn uniformly in ``[1 - r, 1 + r]`` per episode (the actions and observations keep the
  nominal vehicle's scales);
* ``latency_s``: a whole number of ticks between an action and the tick it commands;
* ``sensors``: ``"indoor"`` (IMU at the step rate and motion capture at 100 Hz) or ``"outdoor"``
  (IMU, GNSS at 10 Hz, barometer and magnetometer at 50 Hz) makes the observation of the
  estimate of the project's error-state EKF on those simulated sensors, as the controllers meet
  them in ``quadpinn fly --config-conditions`` (the rotor entries then the rotors predicted from
  the actions through the motor's time constant); the reward and the ends stay of the true state,
  and ``info["estimate"]`` holds the estimate (None without sensors).

The stepping is Rust's (flight::rl through quadpinn.EnvCore): a single environment on the
calling thread, a vector environment of 128 vehicles or more on a rayon pool.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
    from gymnasium.utils import seeding
    from gymnasium.vector import VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError as e:  # pragma: no cover
    raise ImportError("quadpinn.envs needs gymnasium: pip install 'quadpinn[gym]'") from e

from ._quadpinn import RL_TASK as _rl
from ._quadpinn import EnvCore, ExperimentConfig, Vehicle

__all__ = ["QuadEnv", "QuadVectorEnv", "register_envs", "OBS_DIM", "ACTIONS", "FRAME", "OBS_SCALE", "OBS_CLIP"]

#: Length of an observation (flight::rl::OBS_DIM).
OBS_DIM = _rl["OBS_DIM"]
#: The action modes.
ACTIONS = ("rotor_speeds", "wrench")
#: Penalty added on the step that crashes (flight::rl::CRASH_PENALTY).
CRASH_PENALTY = _rl["CRASH_PENALTY"]
#: With ``normalize_obs=True`` each observation is divided by these scales (position error 1 m,
#: velocity error 2 m/s, roll and pitch 0.5 rad, yaw error pi rad, body rates 5 rad/s, rotors 1:
#: already normalised) and clipped to +-OBS_CLIP (flight::rl::OBS_SCALE, OBS_CLIP).
OBS_SCALE = np.array(_rl["OBS_SCALE"])
#: The bound of a normalised observation.
OBS_CLIP = _rl["OBS_CLIP"]


class _Batch:
    """B vehicles of one task on one EnvCore (flight::rl): the reference, the start draws, resets."""

    def __init__(
        self,
        n: int,
        task: str,
        vehicle: Optional[Vehicle],
        config: Optional[ExperimentConfig],
        dt: float,
        substep_s: float,
        action: str,
        target: Any,
        episode_s: Optional[float],
        init_noise: float,
        max_tilt_deg: float,
        max_error_m: float,
        wind: Optional[dict],
        threads: Optional[int],
        normalize_obs: bool = False,
        randomize: Optional[dict] = None,
        latency_s: float = 0.0,
        sensors: Optional[str] = None,
        yaw_weight: float = 0.0,
    ) -> None:
        if task not in ("hover", "track"):
            raise ValueError(f"`task` = {task!r} is invalid: expected 'hover' or 'track'")
        if action not in ACTIONS:
            raise ValueError(f"`action` = {action!r} is invalid: expected one of {ACTIONS}")
        if not (np.isfinite(init_noise) and init_noise >= 0.0):
            raise ValueError(f"`init_noise` = {init_noise} is invalid: expected a finite number >= 0")
        self.vehicle = vehicle if vehicle is not None else Vehicle.paper()
        self.n, self.init_noise = n, float(init_noise)
        if task == "hover":
            tgt = np.asarray(target if target is not None else (0.0, 0.0, 1.5), dtype=np.float64)
            if tgt.shape != (3,) or not np.all(np.isfinite(tgt)):
                raise ValueError(f"`target` must be 3 finite floats, got {target!r}")
            duration = 5.0 if episode_s is None else float(episode_s)
            steps = int(round(duration / dt))
            self.ref_p = np.tile(tgt, (steps + 1, 1))
            self.ref_v = np.zeros((steps + 1, 3))
            self.ref_yaw = np.zeros(steps + 1)
        else:
            cfg = config if config is not None else ExperimentConfig.star()
            duration = cfg.duration if episode_s is None else float(episode_s)
            steps = int(round(duration / dt))
            ref = cfg.reference_array([k * dt for k in range(steps + 1)])
            self.ref_p, self.ref_v, self.ref_yaw = ref[:, 0:3].copy(), ref[:, 3:6].copy(), ref[:, 15].copy()
        if steps < 1:
            raise ValueError(f"the episode ({duration} s) must last at least one step of {dt} s")
        self.steps = steps
        # The vehicles, their step, observation, reward and ends: Rust (flight::rl), on this
        # thread for a few vehicles, on a pool of `threads` for many.
        reference = np.column_stack([self.ref_p, self.ref_v, self.ref_yaw])
        self.core = EnvCore(reference, self.vehicle, n, dt=dt, substep_s=substep_s, action=action,
                            max_tilt_deg=max_tilt_deg, max_error_m=max_error_m,
                            normalize_obs=bool(normalize_obs), wind=wind, randomize=randomize,
                            latency_s=float(latency_s), yaw_weight=float(yaw_weight), sensors=sensors,
                            threads=threads)
        self.per_episode_draws = wind is not None or bool(randomize) or sensors is not None

    @property
    def states(self) -> np.ndarray:
        return self.core.states

    @property
    def k(self) -> np.ndarray:
        return self.core.k

    def start_states(self, rngs: list):
        """Start states of len(rngs) vehicles and the seeds of their episodes (wind realisation,
        randomised vehicle, sensor noise), one draw each from its generator."""
        x = np.empty((len(rngs), 20))
        seeds = []
        base = self.vehicle.hover_state(tuple(self.ref_p[0]))
        s = self.init_noise
        for i, rng in enumerate(rngs):
            u = rng.uniform(-1.0, 1.0, size=8)
            x[i] = base
            x[i, 0:3] += s * u[0:3]
            x[i, 3:6] = self.ref_v[0] + 0.5 * s * u[3:6]
            x[i, 6:8] = 0.2 * s * u[6:8]
            x[i, 8] = self.ref_yaw[0]
            # Drawn only when something is random per episode: without wind, randomisation or
            # sensors the generator gives the starts it gave before these options existed.
            seeds.append(int(rng.integers(0, 2**63)) if self.per_episode_draws else 0)
        return x, seeds

    def reset(self, ids: np.ndarray, rngs: list) -> None:
        x, seeds = self.start_states(rngs)
        self.core.reset(x, [int(i) for i in ids], seeds)

    def obs(self) -> np.ndarray:
        return self.core.obs()

    def step(self, actions: np.ndarray):
        # Rust checks that every action is finite (a ValueError naming the first that is not).
        a = np.ascontiguousarray(np.asarray(actions, dtype=np.float64).reshape(self.n, 4))
        return self.core.step(a)

    def info(self, i: int) -> dict:
        """What a vehicle's ``info`` holds (see the module docstring)."""
        return self.core.info(i)


def _spaces(normalize_obs: bool = False):
    bound = OBS_CLIP if normalize_obs else np.inf
    obs = spaces.Box(-bound, bound, shape=(OBS_DIM,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    return obs, act


#: Size of a rendered frame (height, width): a top view (x, y) and a side view (x, z) side by side.
FRAME = (240, 480)


def _draw_line(img, p0, p1, color, width=1):
    """A line of pixels from p0 to p1 (row, column floats), clipped to the image."""
    n = int(max(abs(p1[0] - p0[0]), abs(p1[1] - p0[1]))) + 1
    t = np.linspace(0.0, 1.0, n)
    rows = np.round(p0[0] + t * (p1[0] - p0[0])).astype(int)
    cols = np.round(p0[1] + t * (p1[1] - p0[1])).astype(int)
    for dr in range(-(width // 2), width // 2 + 1):
        for dc in range(-(width // 2), width // 2 + 1):
            r, c = rows + dr, cols + dc
            ok = (r >= 0) & (r < img.shape[0]) & (c >= 0) & (c < img.shape[1])
            img[r[ok], c[ok]] = color


class _Renderer:
    """RGB frames of one vehicle against its reference: numpy only, no display, no GPU."""

    def __init__(self, ref_p: np.ndarray, arm_m: float) -> None:
        lo, hi = ref_p.min(axis=0) - 1.0, ref_p.max(axis=0) + 1.0
        lo[2], hi[2] = min(lo[2], 0.0), max(hi[2], 1.0)
        self.lo, self.span = lo, float(np.max(hi - lo))
        self.arm = max(arm_m, 0.05 * self.span)
        self.ref = ref_p

    def px(self, a: float, b: float, lo_a: float, lo_b: float, col0: int):
        h = FRAME[0]
        scale = (h - 20) / self.span
        return (h - 10 - (b - lo_b) * scale, col0 + 10 + (a - lo_a) * scale)

    def frame(self, x: np.ndarray, k: int) -> np.ndarray:
        img = np.full((*FRAME, 3), 255, dtype=np.uint8)
        img[:, FRAME[1] // 2] = 200
        lo = self.lo
        views = [(0, 1, 0), (0, 2, FRAME[1] // 2)]  # top (x, y), side (x, z)
        r, p, y = (x[6:9] if np.all(np.isfinite(x[6:9])) else np.zeros(3))
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        body_x = np.array([cy * cp, sy * cp, -sp])
        body_y = np.array([cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr])
        for a, b, col0 in views:
            pts = [self.px(q[a], q[b], lo[a], lo[b], col0) for q in self.ref[:: max(1, len(self.ref) // 400)]]
            for q0, q1 in zip(pts, pts[1:]):
                _draw_line(img, q0, q1, (190, 190, 190))
            g = self.px(self.ref[k][a], self.ref[k][b], lo[a], lo[b], col0)
            _draw_line(img, (g[0] - 3, g[1]), (g[0] + 3, g[1]), (44, 160, 44), 3)
            if np.all(np.isfinite(x[0:3])):
                c = x[0:3]
                for axis, color in ((body_x, (214, 39, 40)), (body_y, (31, 119, 180))):
                    e0 = self.px(c[a] - self.arm * axis[a], c[b] - self.arm * axis[b], lo[a], lo[b], col0)
                    e1 = self.px(c[a] + self.arm * axis[a], c[b] + self.arm * axis[b], lo[a], lo[b], col0)
                    _draw_line(img, e0, e1, color, 3)
        return img


class QuadEnv(gym.Env):
    """One vehicle hovering (``task="hover"``) or tracking a config's reference (``"track"``).

    See the module docstring for the spaces, the reward and the ends of an episode.
    ``render_mode="rgb_array"``: :meth:`render` returns a frame (uint8, ``FRAME`` + (3,)): a top
    view and a side view of the reference (grey, the current point green) and the vehicle (its
    body x axis red, y axis blue). ``"human"`` shows the frames with matplotlib (installed
    separately) as the episode runs.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 25}

    def __init__(
        self,
        task: str = "hover",
        vehicle: Optional[Vehicle] = None,
        config: Optional[ExperimentConfig] = None,
        dt: float = 0.01,
        substep_s: float = 1e-3,
        action: str = "rotor_speeds",
        target: Any = None,
        episode_s: Optional[float] = None,
        init_noise: float = 0.3,
        max_tilt_deg: float = 90.0,
        max_error_m: float = 5.0,
        wind: Optional[dict] = None,
        render_mode: Optional[str] = None,
        normalize_obs: bool = False,
        randomize: Optional[dict] = None,
        latency_s: float = 0.0,
        sensors: Optional[str] = None,
        yaw_weight: float = 0.0,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"`render_mode` = {render_mode!r} is invalid: expected None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self._b = _Batch(1, task, vehicle, config, dt, substep_s, action, target, episode_s, init_noise,
                         max_tilt_deg, max_error_m, wind, None, normalize_obs, randomize, latency_s, sensors,
                         yaw_weight)
        self.observation_space, self.action_space = _spaces(normalize_obs)
        self.task = task
        self._renderer = _Renderer(self._b.ref_p, self._b.vehicle.motor_offset_m)
        self._ended = True
        self._figure = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self._b.reset(np.array([0]), [self.np_random])
        self._ended = False
        if self.render_mode == "human":
            self.render()
        return self._b.obs()[0], self._b.info(0)

    def step(self, action):
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset() first")
        out = self._b.core.step_one(action)
        self._ended = out[2] or out[3]
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        """The current frame (``rgb_array``), or shown in a window (``human``); None without a mode."""
        if self.render_mode is None:
            return None
        frame = self._renderer.frame(self._b.states[0], min(int(self._b.k[0]), self._b.steps))
        if self.render_mode == "rgb_array":
            return frame
        try:
            import matplotlib.pyplot as plt
        except ImportError as e:
            raise ImportError("render_mode='human' shows frames with matplotlib: pip install matplotlib") from e
        if self._figure is None:
            self._figure = plt.imshow(frame)
            plt.axis("off")
        else:
            self._figure.set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure.figure)
            self._figure = None


class QuadVectorEnv(VectorEnv):
    """``num_envs`` vehicles of one task, stepped together by :class:`quadpinn.BatchSim`.

    Autoreset: Gymnasium's next-step mode (``metadata["autoreset_mode"]``): the step after a
    vehicle's episode ended resets it (reward 0, not terminated or truncated) and returns its
    first observation. Vehicle ``i`` is reset with seed ``seed + i`` at ``reset(seed=seed)``.
    """

    metadata = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 16,
        task: str = "hover",
        vehicle: Optional[Vehicle] = None,
        config: Optional[ExperimentConfig] = None,
        dt: float = 0.01,
        substep_s: float = 1e-3,
        action: str = "rotor_speeds",
        target: Any = None,
        episode_s: Optional[float] = None,
        init_noise: float = 0.3,
        max_tilt_deg: float = 90.0,
        max_error_m: float = 5.0,
        wind: Optional[dict] = None,
        threads: Optional[int] = None,
        max_episode_steps: Optional[int] = None,
        normalize_obs: bool = False,
        randomize: Optional[dict] = None,
        latency_s: float = 0.0,
        sensors: Optional[str] = None,
        yaw_weight: float = 0.0,
    ) -> None:
        # gym.make_vec passes the registration's max_episode_steps: the episode unless episode_s
        # says otherwise (a vector env truncates itself; no TimeLimit wraps it).
        if episode_s is None and max_episode_steps is not None:
            episode_s = int(max_episode_steps) * dt
        self.num_envs = int(num_envs)
        self._b = _Batch(self.num_envs, task, vehicle, config, dt, substep_s, action, target, episode_s,
                         init_noise, max_tilt_deg, max_error_m, wind, threads, normalize_obs, randomize, latency_s,
                         sensors, yaw_weight)
        self.single_observation_space, self.single_action_space = _spaces(normalize_obs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.task = task
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._done = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._b.reset(np.arange(self.num_envs), self._rngs)
        self._done[:] = False
        return self._b.obs(), self._infos()

    def _infos(self) -> dict:
        """Per-vehicle info as Gymnasium's vector envs give it: arrays, each with its ``_`` mask."""
        return self._b.core.infos()

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 4)
        obs, reward, term, trunc = self._b.step(a)
        ids = np.flatnonzero(self._done)
        if ids.size:
            self._b.reset(ids, [self._rngs[i] for i in ids])
            obs = self._b.obs()
            reward[ids], term[ids], trunc[ids] = 0.0, False, False
        self._done = term | trunc
        return obs, reward, term, trunc, self._infos()


def register_envs() -> None:
    """Registers ``quadpinn/Hover-v0``, ``quadpinn/Track-v0`` and their vector versions (idempotent;
    ``import quadpinn`` calls it when Gymnasium is installed)."""
    for name, task in (("Hover-v0", "hover"), ("Track-v0", "track")):
        env_id = f"quadpinn/{name}"
        if env_id in gym.registry:
            continue
        # The time limit as Gymnasium's TimeLimit: the default episode at the default 10 ms step
        # (Hover 5 s; Track the star's 25.2 s). gym.make(..., episode_s=E) ends at the shorter of
        # E and the TimeLimit: pass max_episode_steps=E/dt with it (the vector env takes
        # max_episode_steps as its episode when episode_s is not given).
        steps = 500 if task == "hover" else int(round(ExperimentConfig.star().duration / 0.01))
        gym.register(
            id=env_id,
            entry_point="quadpinn.envs:QuadEnv",
            kwargs={"task": task},
            vector_entry_point="quadpinn.envs:QuadVectorEnv",
            max_episode_steps=steps,
            disable_env_checker=False,
        )
