"""Bad inputs raise clear exceptions naming what is wrong."""

import numpy as np
import pytest

import quadpinn as q


def test_an_invalid_vehicle_field_is_named_with_its_range():
    with pytest.raises(q.ConfigError) as e:
        q.Vehicle(mass_kg=-1.0, rotors={"speed_min_rad_s": 2000.0})
    msg = str(e.value)
    assert "mass_kg" in msg and "-1" in msg and "> 0" in msg, msg
    assert "speed_min_rad_s" in msg, "every invalid field is reported"
    names = [f[0] for f in e.value.fields]
    assert "mass_kg" in names
    assert isinstance(e.value, ValueError)


def test_unknown_keys_are_named():
    with pytest.raises(q.ConfigError, match="mass"):
        q.Vehicle(mass=1.0)
    with pytest.raises(q.ConfigError, match="thrust_coef"):
        q.Vehicle(rotors={"thrust_coef": 1e-5})
    with pytest.raises(q.ConfigError, match="gains_typo"):
        q.Controller.from_toml('name = "x"\ngains_typo = 1\n')
    with pytest.raises(q.ConfigError, match="estimatr"):
        q.fly(q.Controller.bundled("pid-tuned"), conditions={"estimatr": "ekf"})
    with pytest.raises(q.ConfigError, match="epoch"):
        q.ExperimentConfig.star().replace(run={"epoch": 3})


def test_keyword_vehicles_validate_like_files():
    v = q.Vehicle(mass_kg=1.5)
    assert v.mass_kg == 1.5 and v.hover_speed > q.Vehicle.paper().hover_speed
    assert q.Vehicle.from_toml(v.to_toml()).mass_kg == 1.5
    with pytest.raises(q.ConfigError, match="vehicle"):
        q.Vehicle.from_toml("mass_kg = ")


@pytest.fixture
def sim():
    return q.BatchSim(n=3)


def test_batch_inputs_are_checked(sim):
    with pytest.raises(ValueError, match=r"shape \(3, 4\)"):
        sim.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        sim.step(np.zeros((3, 5)))
    with pytest.raises(TypeError, match="float64"):
        sim.step(np.zeros((3, 4), dtype=np.float32))
    with pytest.raises(TypeError, match="float64"):
        sim.step(np.zeros((3, 4), dtype=np.int64))
    with pytest.raises(TypeError, match="NumPy"):
        sim.step([[500.0] * 4] * 3)
    bad = np.full((3, 4), 500.0)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite.*row 1, column 2"):
        sim.step(bad)
    with pytest.raises(ValueError, match="states"):
        sim.reset(np.zeros((3, 19)))
    with pytest.raises(ValueError, match="env_ids"):
        sim.reset(env_ids=[5])


def test_single_sim_and_controller_inputs_are_checked():
    s = q.Sim()
    with pytest.raises(ValueError, match="4 values"):
        s.step([500.0] * 3)
    with pytest.raises(ValueError, match="not finite"):
        s.step([500.0, np.inf, 500.0, 500.0])
    c = q.Controller.bundled("pid-tuned")
    with pytest.raises(ValueError, match=r"shape \(20,\)"):
        c.update(0.0, None, np.zeros(12))
    with pytest.raises(ValueError, match="unknown key"):
        c.update(0.0, {"positon": (0, 0, 1)}, s.state)
    with pytest.raises(q.ConfigError, match="pid-tuned"):
        q.Controller.bundled("no-such-controller")


def test_options_are_validated():
    with pytest.raises(q.ConfigError, match="substep_s"):
        q.BatchSim(n=2, dt=0.005, substep_s=0.01)
    with pytest.raises(q.ConfigError, match="integrator"):
        q.simulate(integrator="rk45")
    with pytest.raises(q.ConfigError, match="tick_hz"):
        q.simulate(tick_hz=0.0)
    with pytest.raises(q.ConfigError, match="kind"):
        q.BatchSim(n=2, wind={"kind": "hurricane"})
    with pytest.raises(q.ConfigError, match="t_start"):
        q.simulate(rotor_speeds=np.array([[1.0, 500, 500, 500, 500], [0.5, 500, 500, 500, 500]]))


def test_a_non_finite_state_stops_the_single_sim_and_flags_a_batch_vehicle():
    x = q.Vehicle.paper().hover_state((0, 0, 1))
    x[3] = 1e300  # a velocity whose drag overflows
    s = q.Sim(state=x)
    with pytest.raises(q.SimulationError, match="non-finite"):
        s.step([500.0] * 4)
    b = q.BatchSim(n=2)
    b.reset(np.stack([x, q.Vehicle.paper().hover_state((0, 0, 1))]))
    b.step(np.full((2, 4), 500.0))
    assert b.failed.tolist() == [True, False]
    assert "non-finite" in b.failure(0)
