"""Gymnasium both ways: optinf's environments pass check_env; Gymnasium environments train
through optinf.rl.train (q_learning and lspi on a chain MDP, hireps on Pendulum-v1)."""

import traceback

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import optinf
import optinf.gym


@pytest.mark.parametrize("env_id", sorted(optinf.gym.ENVIRONMENTS))
def test_check_env_passes_on_every_optinf_environment(env_id):
    import warnings

    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # The checker's only remark may be its advice to normalise a Box to [-1, 1]: the pendulum's
    # space is its torque range in Nm, as the paper states it (an unbounded space would warn).
    remarks = [str(w.message) for w in caught if "symmetric and normalized space" not in str(w.message)]
    assert not remarks, remarks
    if env_id == "optinf/Pendulum-v0":
        assert np.isfinite(env.action_space.high).all() and env.action_space.high[0] == 30.0
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    again, _ = env.reset(seed=3)
    assert np.array_equal(obs, again)


class Chain(gymnasium.Env):
    """States 0..n-1 on a line, start at 0; action 1 moves right, 0 left; -1 per step; the
    episode ends at the right end. The optimal policy always moves right (n - 1 steps)."""

    def __init__(self, n=5, fail_at=None):
        self.n, self.fail_at = n, fail_at
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)
        self.steps = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.steps = 0, 0
        return self.s, {}

    def step(self, action):
        self.steps += 1
        if self.fail_at is not None and self.steps == self.fail_at:
            raise ValueError("the chain broke on purpose")
        self.s = min(self.n - 1, self.s + 1) if action == 1 else max(0, self.s - 1)
        done = self.s == self.n - 1
        return self.s, (0.0 if done else -1.0), done, self.steps >= 30, {}


MODEL = {
    "options": 2,
    "activation": {"type": "tabular"},
    "termination": {"type": "tabular", "init_prob": 0.5},
    "sub_policy": {"type": "categorical"},
    "init": {"type": "perturb", "scale": 0.5},
}


def _greedy_steps(model, env, episodes=5):
    policy = model.policy(seed=0, deterministic=True)
    lengths = []
    for e in range(episodes):
        obs, _ = env.reset(seed=e)
        policy.reset()
        for t in range(1, 31):  # noqa: B007 (t is read after the loop)
            action, _ = policy.act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        lengths.append(t if terminated else None)
    return lengths


@pytest.mark.parametrize("weighter", [
    {"type": "q_learning", "gamma": 0.95, "v": "max"},
    {"type": "lspi", "gamma": 0.95, "v": "max"},
])
def test_chain_mdp_is_learned_to_the_optimal_policy(weighter):
    env = Chain()
    result = optinf.rl.train(
        MODEL, env=env, weighter=weighter,
        rl={"iterations": 40, "episodes": 10, "damping": 0.3, "reuse": 3}, seed=0, max_steps=30,
    )
    assert len(result.metrics) == 40
    assert result.metrics[-1]["training"]["steps_to_goal"] < result.metrics[0]["training"]["steps_to_goal"]
    assert _greedy_steps(result.model, Chain()) == [4] * 5


def test_train_is_reproducible():
    kw = {"weighter": {"type": "q_learning", "gamma": 0.95}, "rl": {"iterations": 3, "episodes": 4}, "seed": 7, "max_steps": 30}
    a = optinf.rl.train(MODEL, env=Chain(), **kw)
    b = optinf.rl.train(MODEL, env=Chain(), **kw)
    assert a.model.to_json() == b.model.to_json()
    assert a.returns == b.returns


def test_gymnasium_pendulum_improves_with_hireps():
    model = {
        "options": 2,
        "features": {
            "quad": {"type": "polynomial", "input": "state", "degree": 2},
            "lin": {"type": "bias", "input": "state"},
            "value": {"type": "fourier", "input": "state", "order": 2},
        },
        "activation": {"type": "softmax", "features": "quad"},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5},
        "sub_policy": {"type": "linear_gaussian", "features": "lin", "init_std": 1.0},
        "init": {"type": "perturb", "scale": 1.0},
    }
    weighter = {"type": "hireps", "value_features": "value", "epsilon": 0.5, "kappa_factor": 0.9,
                "discount": 0.99, "solver": "newton"}
    result = optinf.rl.train(
        model, env=gymnasium.make("Pendulum-v1"), weighter=weighter,
        rl={"iterations": 6, "episodes": 10, "damping": 1.0}, seed=0,
    )
    returns = result.returns
    assert len(returns) == 6
    assert max(returns[1:]) > returns[0], returns


def test_optinf_environment_spec_trains_too():
    result = optinf.rl.train(
        MODEL, env={"type": "two_rooms"}, weighter={"type": "q_learning"},
        rl={"iterations": 2, "episodes": 3}, seed=0,
    )
    assert [m["iteration"] for m in result.metrics] == [1, 2]


def test_exception_in_step_reaches_the_caller_with_its_traceback(tmp_path):
    with pytest.raises(ValueError, match="the chain broke on purpose") as e:
        optinf.rl.train(MODEL, env=Chain(fail_at=3), weighter={"type": "q_learning"},
                        rl={"iterations": 2, "episodes": 3}, seed=0, max_steps=30)
    frames = [f.name for f in traceback.extract_tb(e.value.__traceback__)]
    assert "step" in frames
    assert list(tmp_path.iterdir()) == []  # train writes no file
