"""One quadpinn Gymnasium environment beside gym-pybullet-drones' HoverAviary, the single-vehicle
RL environment most quadrotor RL papers start from, measured in one process, interleaved.

gym-pybullet-drones is not on PyPI; install it from its repository beside the package (it pins
its own NumPy, SciPy and PyBullet, so a venv of its own):

    pip install ./python "gym-pybullet-drones @ git+https://github.com/utiasDSL/gym-pybullet-drones"
    python python/bench/peer_envs.py [--rounds 3] [--steps 5000]

Both step one vehicle with random actions drawn beforehand (uniform in [-0.05, 0.05], near hover)
and reset when an episode ends; a reset's own cost is measured apart (median of the rounds). The
work is the same task, not the same computation: PyBullet's rigid-body engine against quadpinn's
ODE in RK4, HoverAviary's 72-value observation (state and an action buffer) against quadpinn's 16,
each environment's own reward, and episodes of 8 s (HoverAviary) and 5 s (Hover-v0). HoverAviary: PyBullet physics (``Physics.PYB``), kinematic
observation, RPM action, at its defaults (control 30 Hz, physics 240 Hz: 8 physics steps a step)
and at quadpinn's tick (control 100 Hz, physics 1 kHz: 10 physics steps of 1 ms a step).
quadpinn: ``QuadEnv("hover")`` (10 ms in ten 1 ms RK4 sub-steps) without and with the EKF as the
observation, and through ``gym.make`` (its wrappers included). Each configuration runs ``--rounds``
times in turn (A, B, C, ..., A, B, C, ...): the table gives the median of its rounds.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym
import numpy as np


def rate(env, actions, reshape) -> tuple[float, float]:
    """Env steps per wall second over len(actions) steps (resets at episode ends included), and
    the wall time of one reset, s."""
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(reshape(a))
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0), reset_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=5000, help="steps per measurement")
    args = ap.parse_args()

    import quadpinn.envs as qe
    from gym_pybullet_drones.envs.HoverAviary import HoverAviary

    actions = np.random.default_rng(0).uniform(-0.05, 0.05, (args.steps, 4)).astype(np.float32)
    one = lambda a: a[None, :]  # noqa: E731  (HoverAviary takes (1, 4))
    same = lambda a: a  # noqa: E731
    # (name, step description, step in s, make, action reshape)
    rows = [
        ("gym-pybullet-drones HoverAviary, defaults", "33 ms (8 PyBullet steps)", 1 / 30,
         lambda: HoverAviary(), one),
        ("gym-pybullet-drones HoverAviary, ctrl_freq=100, pyb_freq=1000", "10 ms (10 PyBullet steps)", 0.01,
         lambda: HoverAviary(ctrl_freq=100, pyb_freq=1000), one),
        ("quadpinn QuadEnv('hover')", "10 ms (10 RK4)", 0.01, lambda: qe.QuadEnv("hover"), same),
        ("quadpinn QuadEnv('hover', sensors='indoor') (EKF)", "10 ms (10 RK4)", 0.01,
         lambda: qe.QuadEnv("hover", sensors="indoor"), same),
        ("quadpinn/Hover-v0 (gym.make)", "10 ms (10 RK4)", 0.01, lambda: gym.make("quadpinn/Hover-v0"), same),
    ]
    envs = [row[3]() for row in rows]
    runs: list[list[tuple[float, float]]] = [[] for _ in rows]
    for _ in range(args.rounds):
        for i, row in enumerate(rows):
            runs[i].append(rate(envs[i], actions, row[4]))
    import gym_pybullet_drones  # noqa: F401
    import pybullet

    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"PyBullet API {pybullet.getAPIVersion()}, median of {args.rounds} interleaved rounds of {args.steps} steps")
    print()
    print("| environment | step | env steps/s | per simulated second | one reset |")
    print("| --- | --- | ---: | ---: | ---: |")
    for (name, tick, step_s, _, _), r in zip(rows, runs):
        m = statistics.median(x for x, _ in r)
        reset_ms = 1e3 * statistics.median(y for _, y in r)
        print(f"| {name} | {tick} | {m:,.0f} | {m * step_s:,.0f}x real time | {reset_ms:.3f} ms |")


if __name__ == "__main__":
    main()
