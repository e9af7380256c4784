"""The Gymnasium environments: the checker, seeding, the vector env, crashes and time limits."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadpinn as q
from quadpinn.envs import QuadEnv, QuadVectorEnv


@pytest.mark.parametrize("env_id", ["quadpinn/Hover-v0", "quadpinn/Track-v0"])
def test_the_registered_envs_pass_the_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("action", ["rotor_speeds", "wrench"])
def test_both_action_modes_hover_at_zero(action):
    env = QuadEnv("hover", action=action, init_noise=0.0)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, r, term, trunc, _ = env.step(np.zeros(4, dtype=np.float32))
    assert not term and not trunc
    assert np.max(np.abs(obs[:6])) < 1e-6 and r > 0.99
    check_env(QuadEnv("track", action=action), skip_render_check=True)


def rollout(env, seed, steps=40):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(123)
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, 4).astype(np.float32))
        out.append(obs)
        if term or trunc:
            break
    return np.array(out)


def test_seeding_is_reproducible_and_seeds_differ():
    a = rollout(QuadEnv("track"), 5)
    b = rollout(QuadEnv("track"), 5)
    c = rollout(QuadEnv("track"), 6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], c[0])


def test_a_crash_terminates_and_the_time_limit_truncates():
    env = QuadEnv("hover", init_noise=0.0, target=(0.0, 0.0, 0.3))
    env.reset(seed=0)
    for _ in range(500):
        _, r, term, trunc, info = env.step(-np.ones(4, dtype=np.float32))
        if term:
            break
    assert term and not trunc and r < -5 and info["state"][2] < 0.0
    env = QuadEnv("hover", init_noise=0.0, episode_s=0.1)
    env.reset(seed=0)
    ends = [env.step(np.zeros(4, dtype=np.float32))[3] for _ in range(10)]
    assert ends == [False] * 9 + [True]


def test_the_vector_env_is_the_single_env_per_vehicle():
    n = 4
    venv = QuadVectorEnv(n, task="track")
    singles = [QuadEnv("track") for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=10 + i)
        assert np.array_equal(o, obs[i])
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-0.2, 0.2, (n, 4)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, t1, t2, _ = e.step(a[i])
            assert np.array_equal(o, obs[i]) and r == rew[i] and t1 == term[i] and t2 == trunc[i]


def test_the_vector_env_autoresets_on_the_next_step():
    venv = gym.make_vec("quadpinn/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        episode_s=0.05, init_noise=0.0)
    assert isinstance(venv.unwrapped, QuadVectorEnv)
    obs, _ = venv.reset(seed=0)
    zeros = np.zeros((3, 4), dtype=np.float32)
    for _ in range(4):
        venv.step(zeros)
    _, _, term, trunc, _ = venv.step(zeros)
    assert trunc.all() and not term.any()
    obs2, rew, term, trunc, _ = venv.step(zeros)
    assert np.array_equal(obs2, obs) and not trunc.any() and np.all(rew == 0.0)
    assert venv.observation_space.shape == (3, 16) and venv.action_space.shape == (3, 4)


def test_the_envs_render_and_take_the_libraries_options():
    # Stable-Baselines3's make_vec_env passes render_mode="rgb_array"; gym.make wraps a TimeLimit.
    env = gym.make("quadpinn/Hover-v0", render_mode="rgb_array")
    assert env.spec.max_episode_steps == 500
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (*q.envs.FRAME, 3) and first.dtype == np.uint8
    assert (first < 250).any(), "the reference and the vehicle are drawn"
    for _ in range(30):
        env.step(np.full(4, 0.3, dtype=np.float32))
    assert not np.array_equal(env.render(), first), "the vehicle moved in the frame"
    assert gym.make("quadpinn/Track-v0").spec.max_episode_steps == 2520
    with pytest.raises(ValueError, match="render_mode"):
        QuadEnv(render_mode="bogus")
    # A longer episode passes its TimeLimit too (docs/python.md).
    long = gym.make("quadpinn/Hover-v0", episode_s=10.0, max_episode_steps=1000, init_noise=0.0)
    long.reset(seed=0)
    ends = [long.step(np.zeros(4, dtype=np.float32))[3] for _ in range(1000)]
    assert ends[-1] and not any(ends[:-1])


def test_the_time_limit_truncates_and_an_ended_episode_must_be_reset():
    env = gym.make("quadpinn/Hover-v0", init_noise=0.0)
    env.reset(seed=0)
    ends = [env.step(np.zeros(4, dtype=np.float32))[3] for _ in range(500)]
    assert ends[-1] and not any(ends[:-1])
    raw = QuadEnv("hover", init_noise=0.0, episode_s=0.02)
    raw.reset(seed=0)
    raw.step(np.zeros(4, dtype=np.float32))
    assert raw.step(np.zeros(4, dtype=np.float32))[3]
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(np.zeros(4, dtype=np.float32))


def test_info_says_the_error_the_reference_and_why_it_crashed():
    env = QuadEnv("hover", init_noise=0.0, target=(0.0, 0.0, 0.3))
    _, info = env.reset(seed=0)
    assert info["position_error_m"] == 0.0 and info["crash_reason"] is None
    assert np.allclose(info["reference"]["position_m"], (0.0, 0.0, 0.3))
    while True:
        _, r, term, _, info = env.step(-np.ones(4, dtype=np.float32))
        if term:
            break
    assert info["crash_reason"] == "ground" and r == -10.0 and info["position_error_m"] > 0.3
    venv = QuadVectorEnv(3, task="hover")
    _, infos = venv.reset(seed=0)
    assert infos["position_error_m"].shape == (3,) and infos["_position_error_m"].all()


def test_staying_up_beats_crashing():
    # The case: holding hover speeds from the noisy start against diving into the ground.
    def episode(action):
        env = gym.make("quadpinn/Hover-v0")
        env.reset(seed=3)
        total, rewards = 0.0, []
        while True:
            _, r, term, trunc, _ = env.step(np.full(4, action, dtype=np.float32))
            rewards.append(r)
            total += r
            if term or trunc:
                return total, rewards, term

    hold, hold_r, hold_crashed = episode(0.0)
    dive, dive_r, dive_crashed = episode(-1.0)
    assert dive_crashed and dive_r[-1] == -10.0
    assert hold > dive, (hold, dive)
    # Every step in the air earns between 0.15 and 1.
    flown = hold_r[:-1] if hold_crashed else hold_r
    assert min(flown) >= 0.15 and max(flown) <= 1.0


def test_normalised_observations_are_the_raw_ones_over_their_scales():
    raw, scaled = QuadEnv("track"), QuadEnv("track", normalize_obs=True)
    assert scaled.observation_space.high[0] == q.envs.OBS_CLIP
    o1, _ = raw.reset(seed=2)
    o2, _ = scaled.reset(seed=2)
    rng = np.random.default_rng(1)
    seen = []
    for _ in range(100):
        a = rng.uniform(-0.2, 0.2, 4).astype(np.float32)
        o1, *_ = raw.step(a)
        o2, *_ = scaled.step(a)
        assert np.allclose(o2, np.clip(o1 / q.envs.OBS_SCALE, -10, 10), rtol=1e-6, atol=1e-6)
        seen.append(o2)
    # The scales are of the order of what a flight shows: no component dwarfs the others.
    spread = np.std(np.array(seen), axis=0)
    assert spread.max() < 3.0, spread
    check_env(QuadEnv("hover", normalize_obs=True), skip_render_check=True)


def test_many_vehicles_on_a_pool_are_the_same_bits_as_on_one_thread():
    # 200 vehicles step on a rayon pool (128 or more), fewer on the calling thread.
    a = np.random.default_rng(7).uniform(-0.3, 0.3, (30, 200, 4))
    runs = []
    for threads in (1, 2):
        env = QuadVectorEnv(num_envs=200, threads=threads, wind={"kind": "dryden", "severity": "light"})
        env.reset(seed=3)
        runs.append([env.step(a[k])[0] for k in range(30)])
    assert all(np.array_equal(x, y) for x, y in zip(*runs))


def test_realism_options_change_what_they_should():
    def end_state(seed, **kw):
        env = QuadEnv("hover", init_noise=0.0, **kw)
        env.reset(seed=seed)
        for _ in range(100):
            _, _, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
        return info["state"]

    still = end_state(0)
    # A randomised vehicle drifts from the nominal hover, differently per seed, the same for one.
    r = {"mass": 0.2, "inertia": 0.2, "thrust": 0.1, "motor_time": 0.5}
    a, a2, b = end_state(0, randomize=r), end_state(0, randomize=r), end_state(1, randomize=r)
    assert np.array_equal(a, a2) and not np.array_equal(a, b)
    assert abs(a[2] - still[2]) > 1e-3, "another mass or thrust: the nominal hover speeds climb or sink"
    # Turbulence: each episode a realisation of its own.
    w = {"kind": "dryden", "severity": "moderate"}
    assert not np.array_equal(end_state(0, wind=w), end_state(1, wind=w))
    assert not np.array_equal(end_state(0, wind=w), still)
    # Latency: the first ticks fly hover commands whatever the action.
    env = QuadEnv("hover", init_noise=0.0, latency_s=0.03)
    env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.ones(4, dtype=np.float32))
    assert np.max(np.abs(obs[:12])) < 1e-6
    obs, *_ = env.step(np.ones(4, dtype=np.float32))
    assert obs[12] > 0.0, "the fourth tick's command is the first action: the rotors speed up"


def test_with_sensors_the_observation_is_the_ekf_estimate():
    def episode(seed, sensors):
        env = QuadEnv("hover", init_noise=0.0, sensors=sensors)
        obs, info = env.reset(seed=seed)
        out = [obs]
        for _ in range(100):
            obs, reward, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
            assert not term
            out.append(obs)
        return np.array(out), info

    truth, info_t = episode(0, None)
    assert info_t["estimate"] is None
    indoor, info = episode(0, "indoor")
    again, _ = episode(0, "indoor")
    other, _ = episode(1, "indoor")
    assert np.array_equal(indoor, again) and not np.array_equal(indoor, other)
    # The true state hovers at the target (its observation zero); the estimate is a few mm off.
    assert np.max(np.abs(truth[:, :12])) < 1e-6
    miss = np.abs(indoor[:, 0:3]).max()
    assert 1e-5 < miss < 0.02, miss
    assert np.linalg.norm(info["estimate"][0:3] - info["state"][0:3]) < 0.02
    # The rotor entries: the predicted rotors of hover commands, hover.
    assert np.max(np.abs(indoor[:, 12:])) < 1e-6
    # Outdoors (GNSS) the estimate is worse than indoors (motion capture).
    outdoor, _ = episode(0, "outdoor")
    assert np.abs(outdoor[:, 0:3]).max() > miss
    vec = QuadVectorEnv(num_envs=2, init_noise=0.0, sensors="indoor")
    obs, _ = vec.reset(seed=0)
    assert np.array_equal(obs[0], indoor[0])


def test_the_vector_env_gives_each_vehicle_its_own_turbulence():
    env = QuadVectorEnv(num_envs=2, init_noise=0.0, wind={"kind": "dryden", "severity": "moderate"})
    env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(np.zeros((2, 4), dtype=np.float32))
    assert not np.array_equal(obs[0], obs[1])


def test_bad_realism_options_are_named():
    with pytest.raises(ValueError, match="randomize.gravity"):
        QuadEnv("hover", randomize={"gravity": 0.1})
    with pytest.raises(Exception, match="randomize.mass"):
        QuadEnv("hover", randomize={"mass": 0.9})
    with pytest.raises(ValueError, match="latency_s"):
        QuadEnv("hover", latency_s=0.015)
    with pytest.raises(ValueError, match='`sensors` = "gps" is invalid'):
        QuadEnv("hover", sensors="gps")
    with pytest.raises(Exception, match="yaw_weight"):
        QuadEnv("hover", yaw_weight=0.5)
