"""Plugin libraries loaded with :func:`optinf.load_plugin`: every later call loads them too."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

from ._optinf import load_plugin as _load_plugin

_LOADED: list[str] = []


def load_plugin(path: Any) -> dict[str, Any]:
    """Loads the plugin library at ``path`` (its code runs in this process) and makes its kinds
    available to every later call. Gives what it holds: ``name``, ``path``, ``sha256``,
    ``framework_version`` and ``kinds`` (each ``family``, ``kind``, ``summary``)."""
    p = os.path.abspath(os.fspath(path))
    info = json.loads(_load_plugin(p))
    if p not in _LOADED:
        _LOADED.append(p)
    return info


def plugin_paths(extra: Sequence[Any] = ()) -> list[str]:
    """The loaded plugins and ``extra``."""
    return list(_LOADED) + [os.fspath(p) for p in extra]
