"""Fly the tuned PID and PID+FF controllers on the star (configs/star.toml) and compare them;
plot the xy paths and the position errors with matplotlib when it is installed.

    python python/examples/fly_pid.py [--out star.png]
"""

import argparse

import numpy as np

import quadpinn as q


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="star.png", help="where to save the figure (matplotlib only)")
    args = ap.parse_args()
    cfg = q.ExperimentConfig.star()
    flights = {name: q.fly(q.Controller.bundled(name), cfg) for name in ("pid-tuned", "pidff-tuned")}
    print("| controller | " + " | ".join(f"MAE {a}" for a in q.AXES) + " | energy (J) |")
    print("| --- |" + " --- |" * (len(q.AXES) + 1))
    for name, f in flights.items():
        maes = " | ".join(f"{f['metrics'][a]['mae']:.3e}" for a in q.AXES)
        print(f"| {name} | {maes} | {f['rotors']['energy_j']:.1f} |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no figure (pip install matplotlib)")
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ref = next(iter(flights.values()))["trajectory"]["desired"]
    ax1.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    for name, f in flights.items():
        tr = f["trajectory"]
        ax1.plot(tr["state"][:, 0], tr["state"][:, 1], lw=1, label=name)
        ax2.plot(tr["t"], np.linalg.norm(tr["errors"][:, :3], axis=1), lw=1, label=name)
    ax1.set(xlabel="x (m)", ylabel="y (m)", title="the star, xy", aspect="equal")
    ax2.set(xlabel="t (s)", ylabel="|position error| (m)", yscale="log", title="position error")
    ax1.legend()
    ax2.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
