#!/usr/bin/env python3
"""The tables of docs/robustness.md from a study's report/robustness.json.

Usage: ci/robustness-tables.py results/robust/report/robustness.json [results/robust/flights]

Prints the two condition tables (position MAE in cm, mean +- 95 % half-width over the seeds that
did not crash, "crash k" where k of the flights crashed), the attitude MAE line's figures, the
estimate's error and the rotor energy ranges, and the two sweeps, in the page's layout, so that
every number of the page comes from one run of `quadpinn robust`. Given the study's flights
directory too, it adds the estimate's own error per condition (mean over the flights that did not
crash of each flight's position, velocity and attitude RMS), which the report leaves out.
"""
import glob
import json
import os
import statistics
import sys

CONDITIONS = {
    "ideal": "ideal", "indoor-ekf": "indoor-ekf", "outdoor-light": "outdoor-light",
    "outdoor-moderate": "outdoor-moderate", "mass+20%": "mass +20 %", "mass-20%": "mass -20 %",
    "inertia+30%": "inertia +30 %", "thrust-10%": "thrust -10 %", "motors-2x-slower": "motors 2x slower",
    "com-offset-1cm": "CoM offset 1 cm", "motor1-15%": "motor 1 at 85 %", "latency+5ms": "latency +5 ms",
    "combined": "combined",
}


def tuned_for_realistic(name):
    """The report's grouping of the controllers (experiments::figures::tuned_for_realistic)."""
    return "realistic" in name or "offset-free" in name


def short(name):
    return name.replace("PINN (Adam) in", "PINN in")


def cell_text(c):
    n, k, landed = c["flights"], c["crashed"], c.get("landed", 0)
    if k == n:
        return f"crash {n}"
    if k + landed == n:
        return f"landed {landed}" + (f", crash {k}" if k else "")
    p = c["position_mae_m"]
    text = f"{100 * p['mean']:.3f}"
    if p["ci95"] > 1e-12:
        text += f" ± {100 * p['ci95']:.3f}"
    if k or landed:
        text += " (" + ", ".join(x for x in [f"crash {k}" if k else "", f"landed {landed}" if landed else ""] if x) + ")"
    return text


def sweep_text(c):
    if c["crashed"] == c["flights"]:
        return "crash"
    text = f"{100 * c['position_mae_m']['mean']:.3f}"
    if c["crashed"]:
        text += f" ({c['crashed']} crashed)"
    return text


def main(path):
    d = json.load(open(path))
    cells = {(c["condition"], c["controller"]): c for c in d["cells"]}
    tuned = [c for c in d["controllers"] if not tuned_for_realistic(c)]
    realistic = [c for c in d["controllers"] if tuned_for_realistic(c)]
    for title, ctrls in [("Controllers tuned in the ideal world", tuned), ("Tuned with the EKF in the loop", realistic)]:
        print(f"{title}:\n")
        print("| condition | " + " | ".join(short(c) for c in ctrls) + " |")
        print("| --- |" + " --- |" * len(ctrls))
        for cond, label in CONDITIONS.items():
            print(f"| {label} | " + " | ".join(cell_text(cells[(cond, c)]) for c in ctrls) + " |")
        print()

    faults = [c for c in d["conditions"] if c not in CONDITIONS and "=" not in c]
    if faults:
        ctrls_all = d["controllers"]
        print("Faults (position MAE in cm over the flights that tracked to the end; crashed and landed counted):\n")
        print("| condition | " + " | ".join(short(c) for c in ctrls_all) + " |")
        print("| --- |" + " --- |" * len(ctrls_all))
        for cond in faults:
            print(f"| {cond} | " + " | ".join(cell_text(cells[(cond, c)]) for c in ctrls_all) + " |")
        print()

    print("Attitude MAE (mrad), '-' where every flight crashed:\n")
    ctrls = d["controllers"]
    print("| condition | " + " | ".join(short(c) for c in ctrls) + " |")
    print("| --- |" + " --- |" * len(ctrls))
    for cond in ["ideal", "indoor-ekf", "outdoor-light", "outdoor-moderate"]:
        row = []
        for c in ctrls:
            cell = cells[(cond, c)]
            row.append("-" if cell["crashed"] == cell["flights"] else f"{1000 * cell['attitude_mae_rad']['mean']:.2f}")
        print(f"| {cond} | " + " | ".join(row) + " |")
    print()

    for cond in ["indoor-ekf", "outdoor-light", "outdoor-moderate", "combined"]:
        rms = [cells[(cond, c)]["estimate_position_rms_m"] for c in ctrls]
        rms = [r["mean"] for r in rms if r is not None and r.get("n", 0) > 0]
        if rms:
            print(f"estimate position RMS, {cond}: {100 * min(rms):.3f}-{100 * max(rms):.3f} cm")
    for cond in ["ideal", "mass+20%", "outdoor-light", "outdoor-moderate"]:
        e = [cells[(cond, c)]["energy_j"]["mean"] for c in ctrls if cells[(cond, c)]["crashed"] < cells[(cond, c)]["flights"]]
        print(f"rotor energy, {cond}: {min(e):,.0f}-{max(e):,.0f} J")
    for c in ctrls:
        cell = cells[("outdoor-light", c)]
        if cell["crashed"] < cell["flights"]:
            print(f"  outdoor-light {short(c)}: energy {cell['energy_j']['mean']:,.0f} ± {cell['energy_j']['ci95']:,.0f} J, "
                  f"saturated {cell['saturated_s']['mean']:.2f} ± {cell['saturated_s']['ci95']:.2f} s")
    print()

    for sweep, unit in [("turbulence", "the Dryden wind speed at 6 m"), ("mass", "the flown mass over the nominal one")]:
        points = [c for c in d["conditions"] if c.startswith(sweep + "=")]
        print(f"Position MAE (cm) against {unit}:\n")
        print("| controller | " + " | ".join(p.split("=")[1] for p in points) + " |")
        print("| --- |" + " --- |" * len(points))
        for c in ctrls:
            print(f"| {short(c)} | " + " | ".join(sweep_text(cells[(p, c)]) for p in points) + " |")
        print()


def estimate_errors(flights):
    by_condition, faults = {}, {}
    for f in sorted(glob.glob(os.path.join(flights, "*.json"))):
        d = json.load(open(f))
        e = d.get("estimation")
        if not e:
            continue
        if d["outcome"] == "ok":
            by_condition.setdefault(d["condition"], []).append(e)
        # Every flight on the filter, whatever its outcome: what the faults did, what it refused.
        counts = e.get("faults", {})
        if any(counts.values()) or e["fixes_refused"] or e.get("gate_reopened", 0):
            t = faults.setdefault(d["condition"], {"flights": 0, "refused": 0, "reopened": 0, **{k: 0 for k in counts}})
            t["flights"] += 1
            t["refused"] += e["fixes_refused"]
            t["reopened"] += e.get("gate_reopened", 0)
            for k, v in counts.items():
                t[k] += v
    print("The estimate against the truth (flights that did not crash):\n")
    print("| condition | flights | position RMS (cm) | velocity RMS (cm/s) | attitude RMS (mrad) |")
    print("| --- | --- | --- | --- | --- |")
    for cond, es in by_condition.items():
        mean = lambda k: statistics.mean(e[k] for e in es)
        print(f"| {cond} | {len(es)} | {100 * mean('position_rms_m'):.3f} | {100 * mean('velocity_rms_m_s'):.2f} "
              f"| {1000 * mean('attitude_rms_rad'):.2f} |")
    print()
    if faults:
        keys = ["mocap_occluded", "mocap_dropped", "mocap_glitched", "gnss_lost", "gnss_jumped", "imu_saturated"]
        print("What the faults did, summed over every flight on the filter (any outcome):\n")
        print("| condition | flights | " + " | ".join(keys) + " | fixes refused | gate timeouts |")
        print("| --- |" + " --- |" * (len(keys) + 3))
        for cond, t in faults.items():
            print(f"| {cond} | {t['flights']} | " + " | ".join(f"{t.get(k, 0):,}" for k in keys)
                  + f" | {t['refused']:,} | {t['reopened']:,} |")
        print()


if __name__ == "__main__":
    main(sys.argv[1])
    if len(sys.argv) > 2:
        estimate_errors(sys.argv[2])
