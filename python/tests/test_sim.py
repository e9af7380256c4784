"""The step-by-step simulators give the same bits as the Rust flights, whatever the batch and
the thread count."""

import numpy as np
import pytest

import quadpinn as q


def random_commands(rng, steps, n, vehicle):
    h = vehicle.hover_speed
    return h + 30.0 * rng.standard_normal((steps, n, 4))


def test_batch_equals_single_vehicle_bit_for_bit():
    v = q.Vehicle.paper()
    rng = np.random.default_rng(0)
    n, steps = 5, 200
    cmds = random_commands(rng, steps, n, v)
    starts = np.stack([v.hover_state((0.1 * i, 0.0, 1.0)) for i in range(n)])
    batch = q.BatchSim(v, n, dt=0.005)
    batch.reset(starts)
    singles = [q.Sim(v, dt=0.005, state=starts[i]) for i in range(n)]
    for k in range(steps):
        xs = batch.step(cmds[k])
        for i, s in enumerate(singles):
            assert np.array_equal(s.step(cmds[k, i]), xs[i])
    assert np.array_equal(batch.times, np.full(n, steps / 200.0))


def test_thread_count_does_not_change_the_numbers():
    v = q.Vehicle.paper()
    rng = np.random.default_rng(1)
    n, steps = 300, 50
    cmds = random_commands(rng, steps, n, v)
    runs = []
    for threads in (1, 2, 3):
        b = q.BatchSim(v, n, dt=0.004, threads=threads)
        assert b.threads == threads
        out = np.empty((n, 20))
        for k in range(steps):
            b.step(cmds[k], out=out)
        runs.append(out.copy())
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def test_stepping_a_controller_from_python_is_the_rust_flight():
    """Controller.update + Sim.step, one tick at a time, fly the same bits as `fly` (the MPC reads
    the config's path ahead when the reference is None, as the flight passes it)."""
    cfg = q.ExperimentConfig.star()
    for name in ("pid-tuned", "pidff-tuned", "se3-tuned", "mpc-start"):
        ctl = q.Controller.bundled(name)
        flight = q.fly(ctl, cfg)
        states = flight["trajectory"]["state"]
        sim = q.Sim(dt=1.0 / cfg.tick_hz, substep_s=cfg.substep_s, state=states[0])
        x = states[0]
        for k in range(states.shape[0] - 1):
            cmd = ctl.update(k / cfg.tick_hz, None, x)
            assert np.array_equal(cmd, flight["trajectory"]["command"][k])
            x = sim.step(cmd)
        assert np.array_equal(x, states[-1]), name


def test_the_batch_replays_a_schedule_as_simulate_does():
    v = q.Vehicle.paper()
    rows = np.array([[0.0, 530.0, 520.0, 530.0, 520.0], [0.5, 515.0, 525.0, 515.0, 525.0]])
    traj = q.simulate(v, rows, duration=1.0, tick_hz=200.0)
    b = q.BatchSim(v, 1, dt=0.005)
    b.reset(traj["state"][:1])
    for k in range(1, traj["t"].size):
        t = (k - 1) / 200.0
        cmd = rows[0, 1:] if t < 0.5 - 1e-12 else rows[1, 1:]
        x = b.step(cmd.reshape(1, 4))
        assert np.array_equal(x[0], traj["state"][k]), k


def test_batch_reset_of_some_vehicles_and_wind():
    v = q.Vehicle.paper()
    b = q.BatchSim(v, 4, wind={"kind": "dryden", "severity": "moderate"}, seed=7)
    x0 = b.reset(np.stack([v.hover_state((0, 0, 1.5))] * 4))
    for _ in range(20):
        xs = b.step(np.full((4, 4), v.hover_speed))
    assert not np.array_equal(xs[0], x0[0]), "the turbulence moves the vehicle"
    b.reset(env_ids=[2])
    assert np.array_equal(b.states[2], v.hover_state()) and b.times[2] == 0.0
    assert b.times[0] == pytest.approx(0.1)
    calm = q.BatchSim(v, 1)
    calm.reset(x0[:1])
    for _ in range(20):
        y = calm.step(np.full((1, 4), v.hover_speed))
    assert np.array_equal(y[0], x0[0]), "still air: the hover holds exactly"


def test_inputs_are_read_without_a_copy_and_outputs_written_in_place():
    b = q.BatchSim(n=8)
    cmds = np.full((8, 4), q.Vehicle.paper().hover_speed)
    out = np.zeros((8, 20))
    r = b.step(cmds, out=out)
    assert r is out
    # A non-contiguous view is copied and gives the same result.
    wide = np.full((8, 8), q.Vehicle.paper().hover_speed)
    b2 = q.BatchSim(n=8)
    assert np.array_equal(b2.step(wide[:, ::2]), out)


def test_each_batch_vehicle_can_have_its_own_vehicle_and_wind():
    # Vehicle i of the batch is Sim(seed=seed + i) with the same options, bit for bit.
    v = q.Vehicle.paper()
    wind = {"kind": "dryden", "severity": "moderate"}
    r = {"mass": 0.2, "inertia": 0.2, "thrust": 0.1, "motor_time": 0.5}
    x0 = v.hover_state((0.0, 0.0, 1.5))
    b = q.BatchSim(v, 3, wind=wind, seed=5, wind_duration_s=2.0, wind_per_vehicle=True, randomize=r)
    b.reset(np.tile(x0, (3, 1)))
    u = np.full((3, 4), v.hover_speed)
    singles = [q.Sim(v, wind=wind, seed=5 + i, wind_duration_s=2.0, randomize=r, state=x0) for i in range(3)]
    for _ in range(100):
        xs = b.step(u)
        for i, s in enumerate(singles):
            assert np.array_equal(xs[i], s.step(u[i]))
    assert not np.array_equal(xs[0], xs[1]) and not np.array_equal(xs[1], xs[2])
    # Without the options the vehicles share the vehicle and the wind: the same start, the same flight.
    shared = q.BatchSim(v, 2, wind=wind, seed=5, wind_duration_s=2.0)
    shared.reset(np.tile(x0, (2, 1)))
    for _ in range(50):
        ys = shared.step(u[:2])
    assert np.array_equal(ys[0], ys[1])
    with pytest.raises(q.ConfigError, match="randomize.thrust"):
        q.Sim(v, randomize={"thrust": 2.0})


def test_the_simulators_can_carry_the_ekf_on_their_sensors():
    # Vehicle i of the batch has the sensor noise of Sim(seed=seed + i): the same estimates.
    v = q.Vehicle.paper()
    x0 = v.hover_state((0.0, 0.0, 1.5))
    u = np.full((3, 4), v.hover_speed)
    b = q.BatchSim(v, 3, dt=0.005, seed=5, sensors="indoor")
    b.reset(np.tile(x0, (3, 1)))
    singles = [q.Sim(v, dt=0.005, seed=5 + i, state=x0, sensors="indoor") for i in range(3)]
    assert np.array_equal(b.estimates[0], singles[0].estimate)
    for _ in range(200):
        xs = b.step(u)
        for s in singles:
            s.step(u[0])
    est = b.estimates
    for i, s in enumerate(singles):
        assert np.array_equal(est[i], s.estimate)
        assert np.array_equal(xs[i], s.state), "the sensors do not change the flight"
    miss = np.linalg.norm(est[:, 0:3] - xs[:, 0:3], axis=1)
    assert np.all((miss > 0) & (miss < 0.01)), miss
    assert not np.array_equal(est[0], est[1]), "each vehicle its own noise"
    # A reset starts the filter again from the seed: the same estimates again.
    singles[0].reset(x0)
    for _ in range(200):
        singles[0].step(u[0])
    assert np.array_equal(singles[0].estimate, est[0])
    assert q.Sim(v).estimate is None and q.BatchSim(v, 2).estimates is None
    with pytest.raises(ValueError, match="`sensors` = \"gps\""):
        q.Sim(v, sensors="gps")
    with pytest.raises(ValueError, match="with `sensors`"):
        b.step(u, dt=0.01)
