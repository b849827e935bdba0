"""``optinf.OptionModel``: build, fit, score, save and run an option model."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from . import _arrays, spaces
from ._data import Dataset, PathLike
from ._optinf import RawDataset, RawModel, RawPolicy
from ._plugins import plugin_paths

SpecLike = Union[dict[str, Any], str, "os.PathLike[str]"]


class FitWarning(UserWarning):
    """What the data could not support in a fit (an option that got no data, a flat
    log-likelihood, ...); the message is the one ``optinf fit`` prints."""


@dataclass
class FitReport:
    """How EM went: one entry per E-step (iteration 0 is the initial parameters)."""

    log_likelihood: list[float]
    """Σ log p(τ) after each iteration."""
    option_usage: list[list[float]]
    """The fraction of steps in each option, after each iteration."""
    iterations: int
    """The number of M-steps taken."""
    converged: bool
    """True when the tolerance stopped EM (False: the iteration cap)."""
    warnings: list[str] = field(default_factory=list)
    """The fit's warnings (also raised as :class:`FitWarning`)."""
    summary: dict[str, Any] = field(default_factory=dict)
    """The ``"fitted"`` record saved with the model (as ``optinf fit`` writes it)."""
    history: list[dict[str, Any]] = field(default_factory=list)
    """Every iteration's full report (log-likelihood, relative change, usage, durations)."""
    auto: dict[str, Any] | None = None
    """For a spec whose options are ``{"auto": ...}``: the settings and how K was chosen
    (``report.chosen``, the criterion of every K tried in ``report.candidates``, or the
    prune/merge steps in ``report.changes``); the history is the chosen fit's."""


def _trajectory_data(model: OptionModel, trajectory: Any) -> tuple[RawDataset, bool]:
    """A data set of one trajectory ``(states, actions)`` (or a Dataset as it is), in the
    model's spaces; the flag says whether it was one trajectory."""
    if isinstance(trajectory, Dataset):
        return trajectory._raw, False
    if not isinstance(trajectory, (tuple, list)) or len(trajectory) < 2:
        raise TypeError("a trajectory is (states, actions) or (states, actions, rewards), or give a Dataset")
    states, actions = trajectory[0], trajectory[1]
    data = Dataset.from_arrays(
        [states],
        [actions],
        observation_space=model.observation_space,
        action_space=model.action_space,
    )
    return data._raw, True


class Policy:
    """The hierarchical policy of a model (the paper's Eq. 2) for any control loop::

        policy = model.policy(seed=0)
        policy.reset()
        action, option = policy.act(observation)

    At each step the active option terminates with π(b|s, ō); a new one is drawn from
    π(o|s); the action from π(a|s, o). ``deterministic=True`` takes each sub-policy's mean
    action (options are still sampled). ``policy.terminated`` says whether the last ``act``
    switched options.
    """

    def __init__(self, raw: RawPolicy, discrete: bool) -> None:
        self._raw = raw
        self._discrete = discrete
        self.terminated = True

    def reset(self) -> None:
        """Starts a new episode (the next act activates an option)."""
        self._raw.reset()

    def act(self, observation: Any) -> tuple[int | np.ndarray, int]:
        """The action in ``observation`` and the active option: ``(action, option)``, the
        action an int for a discrete action space, a float64 array otherwise."""
        action, option, terminated = self._raw.act(_arrays.observation(observation))
        self.terminated = terminated
        return action, option


class OptionModel:
    """An option model: activation π(o|s), per-option termination π(b|s, ō) and sub-policy
    π(a|s, o), fitted by EM (Daniel et al. 2016). Build it with :meth:`from_spec` or
    :meth:`load`."""

    def __init__(self, raw: RawModel) -> None:
        self._raw = raw

    @classmethod
    def from_spec(
        cls,
        spec: SpecLike,
        data: Dataset | tuple[spaces.SpaceLike, spaces.SpaceLike] | None = None,
        plugins: Sequence[PathLike] = (),
    ) -> OptionModel:
        """Builds the model of ``spec`` — a dict, or the path of a spec file (whose relative
        plugin paths are resolved against its folder, as ``optinf fit`` does) — over the spaces
        of ``data`` (a Dataset, or ``(observation_space, action_space)``), unless the spec names
        its own. ``plugins`` are loaded besides the spec's and those of :func:`optinf.load_plugin`.
        """
        extra = plugin_paths(plugins)
        kwargs: dict[str, Any] = {}
        if isinstance(data, Dataset):
            kwargs["data"] = data._raw
        elif data is not None:
            obs, act = data
            kwargs["observation_space"] = spaces.to_json(obs)
            kwargs["action_space"] = spaces.to_json(act)
        if isinstance(spec, dict):
            raw = RawModel.build(None, json.dumps(spec), "model spec", extra, **kwargs)
        else:
            raw = RawModel.build(os.fspath(spec), None, "", extra, **kwargs)
        return cls(raw)

    @classmethod
    def load(cls, path: PathLike, plugins: Sequence[PathLike] = ()) -> OptionModel:
        """Loads a model saved by :meth:`save` or ``optinf fit``."""
        return cls(RawModel.load(os.fspath(path), plugin_paths(plugins)))

    @classmethod
    def from_dict(cls, d: dict[str, Any], plugins: Sequence[PathLike] = ()) -> OptionModel:
        """A model from :meth:`to_dict`'s form (a saved model)."""
        return cls.from_spec(d, None, plugins)

    def save(self, path: PathLike, overwrite: bool = False) -> None:
        """Saves the model atomically, in the format and bytes of ``optinf fit``."""
        self._raw.save(os.fspath(path), overwrite)

    def to_dict(self) -> dict[str, Any]:
        """The saved-model form: spaces, features, every component with its parameters."""
        return json.loads(self._raw.to_json())

    def to_json(self) -> str:
        """The saved-model JSON text (what :meth:`save` writes)."""
        return self._raw.to_json()

    @property
    def options(self) -> int:
        """The number of options K."""
        return self._raw.options()

    @property
    def observation_space(self) -> dict[str, Any]:
        """The observation space (optinf's dict form)."""
        return json.loads(self._raw.observation_space())

    @property
    def action_space(self) -> dict[str, Any]:
        """The action space (optinf's dict form)."""
        return json.loads(self._raw.action_space())

    def fit(
        self,
        data: Dataset,
        seed: int | None = None,
        callback: Callable[[dict[str, Any]], Any] | None = None,
    ) -> FitReport:
        """Fits the model to ``data`` by EM from a fresh initialisation, exactly as ``optinf
        fit`` does (``seed``: the spec's seed when None). ``callback(report)`` hears every
        iteration (a dict: ``iteration``, ``log_likelihood``, ``relative_change``,
        ``option_usage``, ...); an exception from it stops the fit and is raised. Warnings are
        raised as :class:`FitWarning`. The GIL is released while EM runs; Ctrl-C stops it
        after the current iteration with ``KeyboardInterrupt``. When the spec's options are
        ``{"auto": {...}}`` the number of options is chosen from ``data`` as ``optinf fit``
        chooses it, the model takes the chosen K, and :attr:`FitReport.auto` says how."""
        if not isinstance(data, Dataset):
            raise TypeError(f"fit takes an optinf.Dataset, not {type(data).__name__}")
        cb = None
        if callback is not None:

            def cb(text: str) -> Any:
                return callback(json.loads(text))
        source = data.source if data.source is not None else "<arrays>"
        out = json.loads(self._raw.fit(data._raw, source, seed, cb))
        history, summary = out["history"], out["summary"]
        msgs = summary.get("warnings", [])
        for w in msgs:
            warnings.warn(w, FitWarning, stacklevel=2)
        return FitReport(
            log_likelihood=[h["log_likelihood"] for h in history],
            option_usage=[h["option_usage"] for h in history],
            iterations=summary["em_iterations"],
            converged=summary["converged"],
            warnings=msgs,
            summary=summary,
            history=history,
            auto=summary.get("options"),
        )

    def log_likelihood(self, data: Dataset | Any) -> np.ndarray:
        """log p(τ) of every trajectory of ``data`` (a float64 array), or of one trajectory
        ``(states, actions)`` (an array of one)."""
        raw, _ = _trajectory_data(self, data)
        return self._raw.log_likelihood(raw)

    def posteriors(self, trajectory: Any) -> np.ndarray | list[np.ndarray]:
        """The E-step's posteriors of a trajectory ``(states, actions)`` as a ``(T, K, 2)``
        array: ``[t, o, 0]`` = p(o_t = o, b_t = 0 | τ), ``[t, o, 1]`` = p(o_t = o, b_t = 1 | τ)
        — the numbers of ``optinf score --posteriors``. Given a Dataset, a list of them."""
        raw, one = _trajectory_data(self, trajectory)
        out = self._raw.posteriors(raw)
        return out[0] if one else out

    def segment(self, trajectory: Any) -> tuple[np.ndarray, np.ndarray] | list[tuple[np.ndarray, np.ndarray]]:
        """The most likely option path (Viterbi) of a trajectory: ``(options, terminations)``,
        int64 and bool arrays of length T. Given a Dataset, a list of them."""
        raw, one = _trajectory_data(self, trajectory)
        out = self._raw.segment(raw)
        return out[0] if one else out

    def policy(self, seed: int = 0, deterministic: bool = False) -> Policy:
        """A hierarchical policy of this model drawing from ``seed`` (it follows later fits)."""
        return Policy(self._raw.policy(seed, deterministic), spaces.is_discrete(self.action_space))

    def __repr__(self) -> str:
        return f"OptionModel({self.options} options)"
