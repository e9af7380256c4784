"""A trained baseline: Stable-Baselines3's PPO, default settings, on quadpinn/Hover-v0 (or Track-v0).

The heavy RL stack is not a dependency of quadpinn (PyTorch pulls gigabytes); install it beside
the package in a venv of its own:

    pip install ./python stable-baselines3 matplotlib
    python python/examples/ppo_hover.py --steps 600000 --out results/ppo-hover

It trains PPO("MlpPolicy") with SB3's defaults on ``make_vec_env("quadpinn/Hover-v0", n_envs=4)``,
evaluates the deterministic policy every ``--eval-every`` steps on 20 episodes (seeds 1000-1019,
never trained on), and writes into ``--out``:

- ``curve.csv``: steps, wall time, mean evaluation return, crashes of 20, mean and largest end
  position error (m), and the same for the training episodes' returns;
- ``curve.svg``: the learning curve (return and end position error against steps);
- ``policy.zip``: the final policy (SB3's format), ``best.zip``: the policy of the best evaluation
  (fewest crashes, then the highest return), ``summary.json``: the final and the best evaluation.

The goal of docs/python.md: no crash in the 20 evaluation episodes and an end position error below
5 cm, within 10 minutes of training on a 2-core machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time

import gymnasium as gym
import numpy as np

import quadpinn.envs  # noqa: F401  (registers quadpinn/Hover-v0 and quadpinn/Track-v0)


def evaluate(model, env_id: str, env_kwargs: dict, episodes: int = 20, seed0: int = 1000) -> dict:
    """The deterministic policy on `episodes` episodes: returns, crashes, end position errors."""
    env = gym.make(env_id, **env_kwargs)
    returns, crashes, end_err = [], 0, []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed0 + ep)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            total += r
            done = term or trunc
        returns.append(total)
        crashes += int(term)
        end_err.append(info["position_error_m"])
    env.close()
    return {
        "return_mean": float(np.mean(returns)),
        "crashes": crashes,
        "episodes": episodes,
        "end_error_mean_m": float(np.mean(end_err)),
        "end_error_max_m": float(np.max(end_err)),
    }


def figure(rows: list, path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["steps"] for r in rows]) / 1e3
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(steps, [r["return_mean"] for r in rows], "o-", color="#7f7f7f", label="evaluation (deterministic, 20 episodes)")
    a.plot(steps, [r["train_return_mean"] for r in rows], "--", color="#e6ab02", label="training episodes")
    crashed = [r for r in rows if r["crashes"] > 0]
    if crashed:
        a.plot([r["steps"] / 1e3 for r in crashed], [r["return_mean"] for r in crashed], "x", color="#d62728",
               markersize=9, label="some evaluation episodes crashed")
    a.set_xlabel("environment steps (thousands)")
    a.set_ylabel("episode return")
    a.legend(loc="lower right", fontsize=8)
    a.grid(alpha=0.3)
    b.semilogy(steps, [r["end_error_mean_m"] for r in rows], "o-", color="#7f7f7f", label="mean")
    b.semilogy(steps, [r["end_error_max_m"] for r in rows], "v--", color="#008080", label="largest")
    b.axhline(0.05, color="black", lw=1, ls=":", label="goal: 5 cm")
    b.set_xlabel("environment steps (thousands)")
    b.set_ylabel("end position error (m), 20 evaluation episodes")
    b.legend(loc="upper right", fontsize=8)
    b.grid(alpha=0.3, which="both")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=["hover", "track"], default="hover")
    ap.add_argument("--steps", type=int, default=600_000, help="training environment steps")
    ap.add_argument("--n-envs", type=int, default=4)
    ap.add_argument("--eval-every", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--normalize-obs", action="store_true", help="the environments' normalize_obs=True")
    ap.add_argument("--sensors", choices=["indoor", "outdoor"], help="observe the EKF on these sensors")
    ap.add_argument("--yaw-weight", type=float, default=0.0, help="the environments' yaw_weight")
    ap.add_argument("--wind", choices=["light", "moderate", "severe"], help="Dryden turbulence of this severity")
    ap.add_argument("--out", default="results/ppo-hover")
    args = ap.parse_args()
    if args.steps < 1 or args.n_envs < 1 or args.eval_every < 1:
        ap.error("--steps, --n-envs and --eval-every must be at least 1")

    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    env_id = "quadpinn/Hover-v0" if args.task == "hover" else "quadpinn/Track-v0"
    env_kwargs = {"normalize_obs": True} if args.normalize_obs else {}
    if args.sensors:
        env_kwargs["sensors"] = args.sensors
    if args.yaw_weight:
        env_kwargs["yaw_weight"] = args.yaw_weight
    if args.wind:
        env_kwargs["wind"] = {"kind": "dryden", "severity": args.wind}
    os.makedirs(args.out, exist_ok=True)
    venv = make_vec_env(env_id, n_envs=args.n_envs, seed=args.seed, env_kwargs=env_kwargs)
    model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0)
    rows: list = []
    start = time.perf_counter()

    class Curve(BaseCallback):
        """Evaluates every --eval-every steps (the evaluation's time not counted as training)."""

        def __init__(self) -> None:
            super().__init__()
            self.next, self.eval_s, self.best = args.eval_every, 0.0, None

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += args.eval_every
                t0 = time.perf_counter()
                ev = evaluate(self.model, env_id, env_kwargs)
                self.eval_s += time.perf_counter() - t0
                buf = self.model.ep_info_buffer
                train = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
                row = {"steps": self.num_timesteps, "train_s": time.perf_counter() - start - self.eval_s,
                       **ev, "train_return_mean": train}
                rows.append(row)
                # The best so far: fewest crashes, then the highest return (PPO can get worse).
                key = (-ev["crashes"], ev["return_mean"])
                if self.best is None or key > self.best[0]:
                    self.best = (key, row)
                    self.model.save(os.path.join(args.out, "best.zip"))
                print(f"{row['steps']:>8} steps {row['train_s']:7.1f} s: eval return {ev['return_mean']:7.1f}, "
                      f"crashes {ev['crashes']}/20, end error mean {100 * ev['end_error_mean_m']:.1f} cm, "
                      f"max {100 * ev['end_error_max_m']:.1f} cm; train return {train:.1f}", flush=True)
            return True

    curve = Curve()
    model.learn(total_timesteps=args.steps, callback=curve)
    train_s = time.perf_counter() - start - curve.eval_s
    final = evaluate(model, env_id, env_kwargs)
    model.save(os.path.join(args.out, "policy.zip"))
    with open(os.path.join(args.out, "curve.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()) if rows else ["steps"])
        w.writeheader()
        w.writerows(rows)
    summary = {"env": env_id, "env_kwargs": env_kwargs, "steps": args.steps, "n_envs": args.n_envs,
               "seed": args.seed, "train_s": train_s, "final": final,
               "best": curve.best[1] if curve.best else None,
               "goal_met": final["crashes"] == 0 and final["end_error_max_m"] < 0.05}
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    if rows:
        figure(rows, os.path.join(args.out, "curve.svg"),
               f"SB3 PPO (defaults) on {env_id}, {args.n_envs} environments, seed {args.seed}")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
