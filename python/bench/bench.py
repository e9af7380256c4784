"""Speed of the quadpinn plant from Python, beside the same plant in pure Python and NumPy
(numpy_plant.py, checked against the Rust plant first) and beside RotorPy (an installable Python
quadrotor simulator, when it is installed: pip install rotorpy), and the Gymnasium environments
(one quadpinn/Hover-v0 through gym.make, the vector environment), in one run.

    python python/bench/bench.py [--quick] [--threads 2] [--batch 4096]

A "step" is one tick of `dt` with the rotor commands held; a "vehicle-step" one vehicle advanced by
one tick. RK4 with 1 ms sub-steps everywhere (RotorPy: its own scipy solve_ivp, RK45 by default)
but in the row of the vector environment with `substep_s = dt` (one RK4 step per 10 ms tick).
Prints a Markdown table with the ratios to the pure-Python loop.
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import quadpinn as q  # noqa: E402
from numpy_plant import NumpyPlant, PurePlant  # noqa: E402


def timed(fn, min_s):
    """Best-of-3 rate of fn() -> units done, each run at least min_s long: (per wall second, per
    CPU second of this process, every thread's time added)."""
    best = (0.0, 0.0)
    for _ in range(3):
        units, t0, c0 = 0, time.perf_counter(), time.process_time()
        while True:
            units += fn()
            dt = time.perf_counter() - t0
            if dt >= min_s:
                break
        rate = (units / dt, units / max(time.process_time() - c0, 1e-9))
        best = max(best, rate)
    return best


def check_references(v):
    """The Python plants agree with the Rust one (to rounding) before they are timed."""
    x0 = v.hover_state((0.0, 0.0, 1.5))
    x0[3:12] = [0.5, -0.3, 0.2, 0.1, -0.05, 0.3, 0.3, -0.2, 0.1]
    u = np.array([540.0, 510.0, 530.0, 505.0])
    s, pp, npl = q.Sim(v, dt=0.005, state=x0), PurePlant(v), NumpyPlant(v)
    xp, xn = list(x0), x0[None, :].copy()
    for _ in range(200):
        xr = s.step(u)
        xp = pp.step(xp, list(u), 0.005, 1e-3)
        xn = npl.step(xn, u[None, :], 0.005, 1e-3)
    err = max(np.max(np.abs(xr - np.array(xp))), np.max(np.abs(xr - xn[0])))
    assert err < 1e-8, f"the Python plants differ from the Rust plant by {err}"
    return err


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter measurements")
    ap.add_argument("--threads", type=int, default=2, help="threads of the batched simulator")
    ap.add_argument("--batch", type=int, default=4096, help="vehicles of the batched simulator")
    args = ap.parse_args()
    min_s = 0.3 if args.quick else 1.0
    v = q.Vehicle.paper()
    hover = v.hover_speed
    load0 = os.getloadavg()
    err = check_references(v)
    rows = []

    def single_rust(dt):
        sim = q.Sim(v, dt=dt, state=v.hover_state((0, 0, 1.5)))
        u = [hover + 1.0, hover - 1.0, hover + 1.0, hover - 1.0]

        def run():
            for _ in range(10_000):
                sim.step(u)
            return 10_000

        return timed(run, min_s)

    def batch_rust(n, threads, dt=1e-3, steps=50):
        sim = q.BatchSim(v, n, dt=dt, threads=threads)
        sim.reset(np.tile(v.hover_state((0, 0, 1.5)), (n, 1)))
        u = np.full((n, 4), hover)
        u[:, ::2] += 1.0
        out = np.empty((n, 20))

        def run():
            for _ in range(steps):
                sim.step(u, out=out)
            return steps * n

        return timed(run, min_s)

    def pure(dt):
        plant = PurePlant(v)
        x = list(v.hover_state((0, 0, 1.5)))
        u = [hover + 1.0, hover - 1.0, hover + 1.0, hover - 1.0]

        def run():
            nonlocal x
            for _ in range(200):
                x = plant.step(x, u, dt, 1e-3)
            return 200

        return timed(run, min_s)

    def numpy_batch(n, dt=1e-3):
        plant = NumpyPlant(v)
        x = np.tile(v.hover_state((0, 0, 1.5)), (n, 1))
        u = np.full((n, 4), hover)

        def run():
            nonlocal x
            for _ in range(10):
                x = plant.step(x, u, dt, 1e-3)
            return 10 * n

        return timed(run, min_s)

    def rotorpy(dt):
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor

        quad = Multirotor(quad_params)
        state = dict(quad.initial_state)
        w = np.full(4, np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
        state["rotor_speeds"] = w.copy()
        control = {"cmd_motor_speeds": w}

        def run():
            nonlocal state
            for _ in range(100):
                state = quad.step(state, control, dt)
            return 100

        return timed(run, min_s)

    try:
        import rotorpy as _rp  # noqa: F401

        have_rotorpy = True
    except ImportError:
        have_rotorpy = False

    ref = pure(1e-3)
    rows.append(("pure Python loop (floats, math), 1 vehicle", "1 ms", ref, "vehicle-steps/s"))
    rows.append(("NumPy, 1 vehicle", "1 ms", numpy_batch(1), "vehicle-steps/s"))
    rows.append((f"NumPy, {args.batch} vehicles vectorised", "1 ms", numpy_batch(args.batch), "vehicle-steps/s"))
    if have_rotorpy:
        rows.append(("RotorPy Multirotor.step (scipy RK45), 1 vehicle", "1 ms", rotorpy(1e-3), "vehicle-steps/s"))
        rows.append(("RotorPy Multirotor.step (scipy RK45), 1 vehicle", "5 ms", rotorpy(5e-3), "steps/s"))
    single = single_rust(1e-3)
    rows.append(("quadpinn Sim.step from Python, 1 vehicle", "1 ms", single, "steps/s"))
    rows.append(("quadpinn Sim.step from Python, 1 vehicle", "5 ms (5 RK4)", single_rust(5e-3), "steps/s"))
    rows.append((f"quadpinn BatchSim, {args.batch} vehicles, 1 thread", "1 ms", batch_rust(args.batch, 1), "vehicle-steps/s"))
    batch = batch_rust(args.batch, args.threads)
    rows.append((f"quadpinn BatchSim, {args.batch} vehicles, {args.threads} threads", "1 ms", batch, "vehicle-steps/s"))
    rows.append(
        (f"quadpinn BatchSim, 64 vehicles, {args.threads} threads", "1 ms", batch_rust(64, args.threads, steps=2000), "vehicle-steps/s")
    )
    (hover, vec_default, vec_one), env_table = env_rows(args, min_s)
    rows.extend(env_table)

    print(f"Python {platform.python_version()}, {os.cpu_count()} logical CPUs, NumPy {np.__version__}, quadpinn {q.__version__}")
    print(f"Python plants checked against the Rust plant: largest state difference {err:.1e} after 1 s")
    print()
    print(f"load average before: {load0}, after: {os.getloadavg()}")
    print()
    print("| what | tick | rate (per wall s) | per CPU s | unit | vs pure Python |")
    print("| --- | --- | ---: | ---: | --- | ---: |")
    for name, tick, (rate, cpu), unit in rows:
        print(f"| {name} | {tick} | {rate:,.0f} | {cpu:,.0f} | {unit} | {rate / ref[0]:,.1f}x |")
    print()
    print(f"- single-vehicle Sim.step (1 ms) >= 100,000 steps/s: {single[0]:,.0f} ({'met' if single[0] >= 1e5 else 'MISSED'})")
    print(
        f"- batched, {args.threads} threads (1 ms) >= 5,000,000 vehicle-steps/s: {batch[0]:,.0f} "
        f"({'met' if batch[0] >= 5e6 else 'MISSED'}; per CPU second {batch[1]:,.0f})"
    )
    print(f"- quadpinn/Hover-v0 through gym.make, random actions, >= 100,000 env steps/s: {hover:,.0f} "
          f"({'met' if hover >= 1e5 else 'MISSED'})")
    print(f"- QuadVectorEnv of {args.batch}, {args.threads} threads, >= 5,000,000 vehicle-steps/s: "
          f"{vec_default:,.0f} at the default 1 ms sub-steps, {vec_one:,.0f} with substep_s = dt "
          f"({'met' if max(vec_default, vec_one) >= 5e6 else 'MISSED'})")


def env_rows(args, min_s):
    """The Gymnasium environments: one Hover-v0 through gym.make (its wrappers included) with
    random actions drawn beforehand, with ``action_space.sample()`` per step and observing the
    indoor EKF (``sensors="indoor"``), and the vector environment at the default sub-steps and
    with one RK4 step per tick. Returns the goal rates (Hover-v0, vector default, vector one RK4)
    and the table rows."""
    import gymnasium as gym

    import quadpinn.envs as qe

    def single(sample, **kw):
        env = gym.make("quadpinn/Hover-v0", **kw)
        env.reset(seed=0)
        env.action_space.seed(0)
        acts = np.random.default_rng(0).uniform(-0.05, 0.05, (10_000, 4)).astype(np.float32)

        def run():
            for i in range(10_000):
                a = env.action_space.sample() * 0.05 if sample else acts[i]
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
            return 10_000

        return timed(run, min_s)

    def vector(substep_s):
        env = qe.QuadVectorEnv(num_envs=args.batch, threads=args.threads, substep_s=substep_s)
        env.reset(seed=0)
        a = np.random.default_rng(0).uniform(-0.05, 0.05, (args.batch, 4)).astype(np.float32)

        def run():
            for _ in range(10):
                env.step(a)
            return 10 * args.batch

        return timed(run, min_s)

    hover, sampled, ekf = single(False), single(True), single(False, sensors="indoor")
    vec_default, vec_one = vector(1e-3), vector(0.01)
    rows = [
        ("quadpinn/Hover-v0 (gym.make), random actions drawn beforehand", "10 ms (10 RK4)", hover, "env steps/s"),
        ("quadpinn/Hover-v0 (gym.make), action_space.sample() each step", "10 ms (10 RK4)", sampled, "env steps/s"),
        ("quadpinn/Hover-v0 (gym.make), random actions, sensors=\"indoor\" (EKF)", "10 ms (10 RK4)", ekf, "env steps/s"),
        (f"QuadVectorEnv, {args.batch} vehicles, {args.threads} threads", "10 ms (10 RK4)", vec_default, "vehicle-steps/s"),
        (f"QuadVectorEnv, {args.batch} vehicles, {args.threads} threads, substep_s = dt", "10 ms (1 RK4)", vec_one, "vehicle-steps/s"),
    ]
    return (hover[0], vec_default[0], vec_one[0]), rows


if __name__ == "__main__":
    main()
