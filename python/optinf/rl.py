"""Reinforcement learning: the RL loop of the paper's Table 1 on any Gymnasium environment with
``Box`` or ``Discrete`` spaces, or on an optinf environment.

Each of L iterations samples M episodes from the current hierarchical policy, asks the
weighter (``q_learning``, ``lspi``, ``reps``, ``hireps`` or a plugin's) for one RL weight per
step, and runs weighted EM. The loop runs in Rust without the GIL; it calls back into Python
only for the environment's ``reset`` and ``step``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _arrays, spaces
from ._model import OptionModel
from ._optinf import train as _train
from ._plugins import plugin_paths


@dataclass
class TrainResult:
    """What :func:`train` gives: the trained model and one report per iteration."""

    model: OptionModel
    """The model after the last iteration."""
    metrics: list[dict[str, Any]] = field(default_factory=list)
    """Per iteration: ``iteration``, ``training`` (``average_return``, ``steps_to_goal``,
    ``option_usage``, ...), ``diagnostics`` (the weighter's), ``log_likelihood``,
    ``evaluation`` (or None), ``seconds``."""

    @property
    def returns(self) -> list[float]:
        """The average training return of every iteration."""
        return [m["training"]["average_return"] for m in self.metrics]


class _GymAdapter:
    """A Gymnasium environment in the shape the Rust loop calls: ``reset(seed)`` and
    ``step(action)`` with flat lists of floats."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.action_space = env.action_space
        self.discrete_action = spaces.is_discrete(env.action_space)

    def reset(self, seed: int) -> list[float]:
        obs, _info = self.env.reset(seed=int(seed))
        return _arrays.observation(obs)

    def step(self, action: Any) -> Any:
        if self.discrete_action:
            a: Any = int(action)
        else:
            space = self.action_space
            a = np.asarray(action, dtype=space.dtype).reshape(space.shape)
        obs, reward, terminated, truncated, _info = self.env.step(a)
        return _arrays.observation(obs), float(reward), bool(terminated), bool(truncated)


def _max_steps(env: Any, given: int | None) -> int:
    if given is not None:
        return int(given)
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None) if spec is not None else None
    if steps is None:
        raise ValueError(
            "the environment has no max_episode_steps (env.spec); pass max_steps= to train"
        )
    return int(steps)


def train(
    model_spec: dict[str, Any] | str | os.PathLike[str],
    env: Any,
    weighter: dict[str, Any],
    rl: dict[str, Any],
    seed: int = 0,
    plugins: Sequence[Any] = (),
    callback: Callable[[dict[str, Any]], Any] | None = None,
    max_steps: int | None = None,
) -> TrainResult:
    """Trains an option model by reinforcement learning.

    ``model_spec``: a model spec (dict or file) without spaces (they come from the
    environment). ``env``: a Gymnasium environment (or its id for ``gymnasium.make``) with
    ``Box``/``Discrete`` spaces, or an optinf environment spec such as ``{"type": "pendulum"}``.
    ``weighter``: e.g. ``{"type": "q_learning", "eta": 0.1}``. ``rl``: the loop's settings,
    e.g. ``{"iterations": 20, "episodes": 10}``. ``max_steps``: episode length cap (default:
    the environment's ``max_episode_steps``). ``callback(report)`` hears every iteration; an
    exception from it, or from the environment's ``step``, stops the loop and is raised with
    its traceback. Ctrl-C stops after the current iteration with ``KeyboardInterrupt``.
    """
    if isinstance(model_spec, dict):
        spec_text = json.dumps(model_spec)
    else:
        with open(os.fspath(model_spec), encoding="utf-8") as f:
            spec_text = f.read()
    cb = None
    if callback is not None:

        def cb(text: str) -> Any:
            return callback(json.loads(text))
    common = {"plugins": plugin_paths(plugins), "callback": cb}
    if isinstance(env, dict):
        raw, text = _train(
            spec_text, json.dumps(weighter), json.dumps(rl), int(seed),
            env_spec_json=json.dumps(env), **common,
        )
    else:
        if isinstance(env, str):
            import gymnasium

            env = gymnasium.make(env)
        adapter = _GymAdapter(env)
        raw, text = _train(
            spec_text, json.dumps(weighter), json.dumps(rl), int(seed),
            env=adapter,
            observation_space=spaces.to_json(env.observation_space),
            action_space=spaces.to_json(env.action_space),
            max_steps=_max_steps(env, max_steps),
            **common,
        )
    return TrainResult(model=OptionModel(raw), metrics=json.loads(text))
