"""A fit from numpy arrays is `optinf fit` to the byte; posteriors are `optinf score`'s to the bit."""

import json
import subprocess

import numpy as np

import optinf


def _arrays(demos):
    states = [np.asfortranarray(s) for s, _, _ in demos]  # non-contiguous in C order: copied
    actions = [a[::1] for _, a, _ in demos]
    rewards = [r for _, _, r in demos]
    return states, actions, rewards


def test_fit_from_numpy_is_byte_identical_to_optinf_fit(tmp_path, monkeypatch, optinf_bin, demos, pendulum_model_spec):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.json").write_text(json.dumps(pendulum_model_spec))
    states, actions, rewards = _arrays(demos)
    assert not states[0].flags["C_CONTIGUOUS"]
    data = optinf.Dataset.from_arrays(
        states, actions, rewards,
        observation_space=demos.observation_space, action_space=demos.action_space,
        source="demo.json",
    )
    data.save("demo.json")
    model = optinf.OptionModel.from_spec("spec.json", data)
    report = model.fit(data, seed=3)
    model.save("python.json")
    subprocess.run(
        [optinf_bin, "fit", "--spec", "spec.json", "--data", "demo.json", "--out", "cli.json", "--seed", "3", "-q"],
        check=True,
    )
    py_bytes = (tmp_path / "python.json").read_bytes()
    assert py_bytes == (tmp_path / "cli.json").read_bytes()
    saved = json.loads(py_bytes)
    assert saved["fitted"]["log_likelihood_history"] == report.log_likelihood
    assert len(report.log_likelihood) == report.iterations + 1
    assert all(abs(sum(u) - 1) < 1e-9 for u in report.option_usage)
    # A fit of a different seed gives different bytes: the comparison can fail.
    other = optinf.OptionModel.from_spec("spec.json", data)
    other.fit(data, seed=4)
    assert other.to_json().encode() != py_bytes


def test_an_automatic_number_of_options_is_chosen_as_optinf_fit_chooses_it(
    tmp_path, monkeypatch, optinf_bin, demos, pendulum_model_spec
):
    monkeypatch.chdir(tmp_path)
    spec = dict(pendulum_model_spec, options={"auto": {"max": 3, "strategy": "select", "criterion": "bic"}})
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    demos.save("demo.json")
    data = optinf.Dataset.load("demo.json")
    model = optinf.OptionModel.from_spec("spec.json", data)
    assert model.options == 3  # K_max until the fit chooses
    report = model.fit(data, seed=2)
    model.save("python.json")
    subprocess.run(
        [optinf_bin, "fit", "--spec", "spec.json", "--data", "demo.json", "--out", "cli.json", "--seed", "2", "-q"],
        check=True,
    )
    assert (tmp_path / "python.json").read_bytes() == (tmp_path / "cli.json").read_bytes()
    assert report.auto is not None
    candidates = report.auto["report"]["candidates"]
    assert [c["options"] for c in candidates] == [1, 2, 3]
    best = min(candidates, key=lambda c: c["bic"])
    assert report.auto["report"]["chosen"] == model.options == best["options"]


def test_posteriors_equal_optinf_score_to_the_bit(tmp_path, monkeypatch, optinf_bin, demos, pendulum_model_spec):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.json").write_text(json.dumps(pendulum_model_spec))
    demos.save(tmp_path / "demo.json")
    subprocess.run(
        [optinf_bin, "fit", "--spec", "spec.json", "--data", "demo.json", "--out", "model.json", "-q"], check=True
    )
    subprocess.run(
        [optinf_bin, "score", "--model", "model.json", "--data", "demo.json", "--posteriors", "post.json"],
        check=True, capture_output=True,
    )
    doc = json.loads((tmp_path / "post.json").read_text())
    model = optinf.OptionModel.load("model.json")
    data = optinf.Dataset.load("demo.json")
    lls = model.log_likelihood(data)
    for i, traj in enumerate(doc["trajectories"]):
        states, actions, _ = data[i]
        p = model.posteriors((states, actions))
        assert p.shape == (len(states), model.options, 2)
        assert np.array_equal(p[:, :, 0], np.array(traj["stay"]))
        assert np.array_equal(p[:, :, 1], np.array(traj["switch"]))
        assert lls[i] == traj["log_likelihood"]
    options, terminations = model.segment(data[0][:2])
    assert options.shape == terminations.shape == (len(data[0][0]),)
    assert terminations[0] and options.dtype == np.int64


def test_dataset_round_trip_and_indexing(tmp_path, demos):
    path = tmp_path / "d.json"
    demos.save(path)
    back = optinf.Dataset.load(path)
    assert len(back) == len(demos) == 5
    for (s1, a1, r1), (s2, a2, r2) in zip(back, demos):
        assert np.array_equal(s1, s2) and np.array_equal(a1, a2) and np.array_equal(r1, r2)
    assert back[-1][0].shape == (100, 3)
    assert back.source == str(path)


def test_policy_acts_in_a_control_loop(demos, pendulum_model_spec):
    model = optinf.OptionModel.from_spec(pendulum_model_spec, demos)
    model.fit(demos)
    env = optinf.gym.OptinfEnv("pendulum")
    policy = model.policy(seed=1)
    obs, _ = env.reset(seed=0)
    policy.reset()
    options = set()
    for _ in range(100):
        action, option = policy.act(obs)
        options.add(option)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert action.shape == (1,) and options <= set(range(3))
    # Same seed, same decisions.
    a, b = model.policy(seed=5), model.policy(seed=5)
    assert [a.act(demos[0][0][t])[1] for t in range(20)] == [b.act(demos[0][0][t])[1] for t in range(20)]
