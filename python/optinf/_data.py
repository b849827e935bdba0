"""``optinf.Dataset``: trajectories of states, actions and rewards with their spaces."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from typing import Any, Union

import numpy as np

from . import _arrays, spaces
from ._optinf import RawDataset

PathLike = Union[str, "os.PathLike[str]"]
Trajectory = tuple[np.ndarray, np.ndarray, np.ndarray | None]


class Dataset:
    """A validated data set: every trajectory checked against the observation and action
    spaces (finite values, widths, whole numbers in ``0..n`` for a discrete space, as many
    actions and rewards as states). Errors name the trajectory and the step.

    ``len(data)`` is the number of trajectories; ``data[i]`` gives trajectory ``i`` as
    ``(states, actions, rewards)``: states ``(T, d)`` float64, actions ``(T,)`` int64 for a
    discrete action space or ``(T, d_a)`` float64, rewards ``(T,)`` float64 or ``None``.

    ``source`` names the data in a fitted model's summary (``"data"``); :meth:`load` sets it to
    the path as given, as ``optinf fit`` records the path it was given.
    """

    def __init__(self, raw: RawDataset, source: str | None = None) -> None:
        self._raw = raw
        self.source = source

    @classmethod
    def from_arrays(
        cls,
        states: Sequence[Any],
        actions: Sequence[Any],
        rewards: Sequence[Any | None] | None = None,
        observation_space: spaces.SpaceLike = None,
        action_space: spaces.SpaceLike = None,
        source: str | None = None,
    ) -> Dataset:
        """A data set from one array per trajectory.

        ``states[i]`` is ``(T_i, d)`` (or ``(T_i,)`` when d = 1, e.g. a discrete state),
        ``actions[i]`` ``(T_i, d_a)`` or ``(T_i,)``, ``rewards[i]`` ``(T_i,)`` or None. The
        spaces are Gymnasium ``Box`` / ``Discrete`` or dicts in optinf's form
        (``{"type": "box", "low": [...], "high": [...]}``, ``{"type": "discrete", "n": 4}``).
        Any numeric dtype is accepted and non-contiguous arrays are copied.
        """
        if observation_space is None or action_space is None:
            raise TypeError("from_arrays needs observation_space and action_space")
        if isinstance(states, np.ndarray) and states.ndim >= 2 and states.dtype != object:
            states = list(states)
        if isinstance(actions, np.ndarray) and actions.ndim >= 1 and actions.dtype != object:
            actions = list(actions)
        obs_w = spaces.dim(observation_space)
        act_w = spaces.dim(action_space)
        s = [_arrays.rows(x, i, "states", obs_w) for i, x in enumerate(states)]
        a = [_arrays.rows(x, i, "actions", act_w) for i, x in enumerate(actions)]
        r = None
        if rewards is not None:
            r = [None if x is None else _arrays.vector(x, i, "rewards") for i, x in enumerate(rewards)]
        raw = RawDataset.from_arrays(
            s, a, r, spaces.to_json(observation_space), spaces.to_json(action_space)
        )
        return cls(raw, source)

    @classmethod
    def load(cls, path: PathLike) -> Dataset:
        """Reads a demonstrations file (``optinf-demonstrations``, as ``optinf demos`` writes)."""
        return cls(RawDataset.load(os.fspath(path)), os.fspath(path))

    @classmethod
    def from_json(cls, text: str, source: str | None = None) -> Dataset:
        """Parses the demonstrations format from a string."""
        return cls(RawDataset.from_json(text, source or "data set"), source)

    def save(self, path: PathLike, overwrite: bool = False) -> None:
        """Writes the demonstrations file atomically (refusing to replace a file unless
        ``overwrite``); the data's ``source`` becomes ``path`` if it had none."""
        self._raw.save(os.fspath(path), overwrite)
        if self.source is None:
            self.source = os.fspath(path)

    def to_json(self) -> str:
        """The demonstrations format as a string."""
        return self._raw.to_json()

    @property
    def observation_space(self) -> dict[str, Any]:
        """The observation space (optinf's dict form; ``optinf.spaces.to_gym`` converts it)."""
        return json.loads(self._raw.observation_space())

    @property
    def action_space(self) -> dict[str, Any]:
        """The action space (optinf's dict form)."""
        return json.loads(self._raw.action_space())

    @property
    def total_steps(self) -> int:
        """The number of steps of all trajectories."""
        return self._raw.total_steps()

    def __len__(self) -> int:
        return len(self._raw)

    def __getitem__(self, i: int) -> Trajectory:
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"trajectory {i} of a data set of {n} trajectories")
        return self._raw.trajectory(i)

    def __iter__(self) -> Iterator[Trajectory]:
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        return (
            f"Dataset({len(self)} trajectories, {self.total_steps} steps, "
            f"observation {self.observation_space['type']}, action {self.action_space['type']})"
        )
