"""optinf: option discovery for reinforcement learning by probabilistic inference (Daniel, van
Hoof, Peters, Neumann 2016), from Python, with numpy arrays and Gymnasium environments.

An option model — activation π(o|s), per-option termination π(b|s, ō) and sub-policy
π(a|s, o) — is fitted by a Baum–Welch EM to demonstrations (imitation, :class:`OptionModel`)
or trained with RL weights (:func:`optinf.rl.train`). Everything runs in Rust; long calls
release the GIL and stop on Ctrl-C.

Errors are :class:`Error` (subclasses :class:`SpecError`, :class:`DataError` (and its
:class:`InferenceError`), :class:`PluginError`, :class:`FileError`), each with the CLI's
one-line message.

:func:`optinf.ray.run` runs an experiment on a Ray cluster, one Ray task per job (``import
optinf.ray``; it needs Ray, ``pip install 'optinf[ray]'``, and is imported only when used).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

from . import rl, spaces
from ._data import Dataset
from ._model import FitReport, FitWarning, OptionModel, Policy
from ._optinf import (
    DataError,
    Error,
    FileError,
    InferenceError,
    PluginError,
    SpecError,
    __version__,
)
from ._optinf import list_kinds as _list_kinds
from ._optinf import run as _run
from ._plugins import load_plugin, plugin_paths

__all__ = [
    "DataError",
    "Dataset",
    "Error",
    "FileError",
    "FitReport",
    "FitWarning",
    "InferenceError",
    "OptionModel",
    "PluginError",
    "Policy",
    "SpecError",
    "__version__",
    "list_kinds",
    "load_plugin",
    "record_demonstrations",
    "rl",
    "run",
    "spaces",
]


def run(
    spec_path: Any,
    out: Any | None = None,
    quick: bool = False,
    progress: bool = True,
    force: bool = False,
    resume: bool = False,
    plugins: Sequence[Any] = (),
) -> dict[str, Any]:
    """Runs an experiment spec into a run folder, as ``optinf run`` does (``out``: the folder,
    default ``runs/<name>-<timestamp>``; ``quick``: apply the spec's quick patch; ``progress``:
    print each finished job on stderr). Gives the summary (``summary.json``) with the folder
    under ``"folder"``."""
    folder, summary = _run(
        os.fspath(spec_path),
        None if out is None else os.fspath(out),
        quick,
        force,
        resume,
        plugin_paths(plugins),
        progress,
    )
    result = json.loads(summary)
    if isinstance(result, dict):
        result.setdefault("folder", folder)
    return result


def record_demonstrations(
    env: dict[str, Any],
    episodes: int = 5,
    seed: int = 0,
    settings: dict[str, Any] | None = None,
    plugins: Sequence[Any] = (),
) -> Dataset:
    """Records ``episodes`` episodes of an optinf environment's demonstration policy (the
    pendulum's swing-up expert, a grid world's shortest-path walker), as ``optinf demos`` does:
    ``env`` is its spec object, e.g. ``{"type": "pendulum"}``; ``settings`` the
    demonstrator's, e.g. ``{"noise_std": 20}``."""
    from ._optinf import RawEnv

    raw = RawEnv(json.dumps(env), plugin_paths(plugins))
    return Dataset(raw.record_demonstrations(json.dumps(settings or {}), int(episodes), int(seed)))


def list_kinds(plugins: Sequence[Any] = ()) -> list[dict[str, str]]:
    """Every registered kind (built-in, loaded plugins, ``plugins``), as ``optinf list``
    prints them: ``family``, ``kind``, ``origin``, ``summary``."""
    return json.loads(_list_kinds(plugin_paths(plugins)))


def __getattr__(name: str) -> Any:
    # `optinf.ray` on first use: importing optinf does not import Ray.
    if name == "ray":
        import importlib

        return importlib.import_module(".ray", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


try:  # optinf's environments as Gymnasium environments, when Gymnasium is installed
    from . import gym as _gym

    _gym.register_envs()
except ImportError:  # pragma: no cover
    pass
