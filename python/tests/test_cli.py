"""The same numbers from Python as from the CLI, bit for bit."""

import subprocess

import numpy as np
import pytest

import quadpinn as q


def read_csv(path):
    # NumPy's parser rounds correctly: the CLI's shortest round-trip text reads back to its bits.
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)


@pytest.mark.parametrize("integrator", ["rk4", "dopri5", "euler"])
def test_simulate_matches_the_cli_bit_for_bit(cli, root, tmp_path, integrator):
    out = tmp_path / "traj.csv"
    subprocess.run(
        [str(cli), "simulate", "--duration", "2", "--integrator", integrator, "--tick-hz", "250", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    header, table = read_csv(out)
    assert header == list(q.TRAJECTORY_COLUMNS)
    traj = q.simulate(duration=2.0, integrator=integrator, tick_hz=250.0)
    assert traj["table"].shape == table.shape
    assert np.array_equal(traj["table"], table), np.max(np.abs(traj["table"] - table))
    # The same schedule given as an array, and the vehicle from its file.
    rows = np.loadtxt(root / "configs/rotor-speeds/demo.csv", delimiter=",", skiprows=1, ndmin=2)
    vehicle = q.Vehicle.from_file(root / "configs/vehicles/paper.toml")
    again = q.simulate(vehicle, rows, duration=2.0, integrator=integrator, tick_hz=250.0)
    assert np.array_equal(again["table"], table)


def test_fly_matches_the_cli_bit_for_bit(cli, root, tmp_path):
    out = tmp_path / "fly.csv"
    ctl_file = root / "configs/controllers/pidff-tuned.toml"
    subprocess.run([str(cli), "fly", "--controller", str(ctl_file), "--out", str(out)], check=True, capture_output=True)
    _, table = read_csv(out)
    flight = q.fly(q.Controller.from_file(ctl_file))
    assert np.array_equal(flight["trajectory"]["table"], table)


def test_fly_in_the_configs_conditions_matches_the_cli(cli, root, tmp_path):
    out = tmp_path / "fly.csv"
    ctl_file = root / "configs/controllers/pid-realistic.toml"
    subprocess.run(
        [str(cli), "fly", "--controller", str(ctl_file), "--config-conditions", "--seed", "3", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    _, table = read_csv(out)
    flight = q.fly(q.Controller.from_file(ctl_file), conditions="config", seed=3)
    assert flight["estimation"] is not None, "the EKF flew"
    assert np.array_equal(flight["trajectory"]["table"], table)
    other = q.fly(q.Controller.from_file(ctl_file), conditions="config", seed=4)
    assert not np.array_equal(other["trajectory"]["table"], table), "another seed, other noise"
