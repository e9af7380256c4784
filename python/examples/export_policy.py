"""Exports a Stable-Baselines3 PPO policy (policy.zip of ppo_hover.py, MlpPolicy) as a quadpinn
policy file, so that the project's flight loop flies it like any controller:

    python python/examples/export_policy.py results/ppo-hover/policy.zip results/ppo-hover/policy.toml
    quadpinn fly --policy results/ppo-hover/policy.toml --config CONFIG.toml

The file holds the deterministic action: the policy network (tanh between its layers) and the
action head (linear), the tick the policy was trained at and the environment's normalize_obs
(from the summary.json beside the zip, written by ppo_hover.py). Format: flight::rl::policy.
"""

from __future__ import annotations

import argparse
import json
import os


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_zip")
    ap.add_argument("out_toml")
    ap.add_argument("--dt", type=float, default=0.01, help="the tick the policy was trained at, s")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO

    model = PPO.load(args.policy_zip, device="cpu")
    pol = model.policy
    linears = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    acts = [m for m in pol.mlp_extractor.policy_net if not isinstance(m, torch.nn.Linear)]
    if any(not isinstance(a, torch.nn.Tanh) for a in acts):
        raise SystemExit(f"only tanh policies are exported, this one has {acts}")
    linears.append(pol.action_net)
    summary = os.path.join(os.path.dirname(os.path.abspath(args.policy_zip)), "summary.json")
    normalize = False
    if os.path.exists(summary):
        with open(summary) as f:
            normalize = bool(json.load(f).get("env_kwargs", {}).get("normalize_obs", False))
    lines = [
        f"# Exported from {args.policy_zip} by python/examples/export_policy.py",
        'format = "quadpinn-policy"',
        "version = 1",
        'activation = "tanh"',
        f"dt_s = {args.dt!r}",
        f"normalize_obs = {'true' if normalize else 'false'}",
        'action = "rotor_speeds"',
    ]
    for lin in linears:
        w = lin.weight.detach().double().numpy()
        b = lin.bias.detach().double().numpy()
        rows = ",\n    ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in w)
        lines += ["", "[[layer]]", f"weight = [\n    {rows},\n]", "bias = [" + ", ".join(repr(float(v)) for v in b) + "]"]
    tmp = args.out_toml + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, args.out_toml)
    print(f"wrote {args.out_toml}: layers {[tuple(l.weight.shape) for l in linears]}, normalize_obs={normalize}")


if __name__ == "__main__":
    main()
