"""The PINN from Python on a small config: training, Ctrl-C, weights and the plan."""

import numpy as np
import pytest

import quadpinn as q


@pytest.fixture(scope="module")
def small():
    return q.ExperimentConfig.star().replace(
        run={"epochs": 40, "points": 16, "hidden": [8, 8], "lbfgs_iters": 0, "backoffs": 0}
    )


def test_train_sample_save_and_fly(small, tmp_path):
    r = q.train_pinn(small, progress=False)
    assert r["epochs_run"] == 40 and not r["interrupted"] and r["stop"] == "completed"
    assert r["best_loss"] == pytest.approx(np.min(r["losses"]))
    plan = r["plan"]
    s = plan.sample([0.0, 1.0, 2.0])
    assert s["q"].shape == (3, 10) and s["dq"].shape == (3, 10) and plan.channels[6] == "thrust"
    path = tmp_path / "w.txt"
    plan.save(path)
    again = q.PinnPlan.from_weights(path=path, config=small)
    assert np.array_equal(again.sample([0.5])["q"], plan.sample([0.5])["q"])
    flight = q.fly(q.Controller.bundled("pid-tuned", config=small), small, pinn=again)
    assert flight["metrics"]["x"] == r["flight"]["metrics"]["x"], "the same flight as the training's"
    same = q.train_pinn(small, progress=False)
    assert same["weights"] == r["weights"], "the same seed trains the same bits"


def test_an_interrupt_stops_the_training_with_the_best_weights(small):
    seen = []

    def progress(epoch, total, loss):
        seen.append(loss)
        if epoch == 7:
            raise KeyboardInterrupt

    r = q.train_pinn(small.replace(run={"backoffs": 2}), progress=progress)
    assert r["interrupted"] and "interrupted after epoch 7" in r["stop"]
    assert r["epochs_run"] == 7 and r["backoffs"] == []
    assert r["best_loss"] == min(r["losses"]) <= min(seen)


def test_other_exceptions_from_the_callback_propagate(small):
    def progress(epoch, total, loss):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        q.train_pinn(small, progress=progress)


def test_bad_training_options_are_named(small):
    with pytest.raises(q.ConfigError, match="optimizer"):
        q.train_pinn(small, optimizer="adamw", progress=False)
    with pytest.raises(q.ConfigError, match="epochs"):
        q.train_pinn(small, epochs=0, progress=False)
