"""Observation and action spaces: optinf's JSON form and Gymnasium's ``Box`` / ``Discrete``.

optinf writes a space as ``{"type": "discrete", "n": 4}`` or
``{"type": "box", "low": [-1.0, None], "high": [1.0, None]}`` (``None``: an unbounded side).
Every function here accepts either form, or a Gymnasium space.
"""

from __future__ import annotations

import json
import math
from typing import Any, Union

SpaceLike = Union[dict[str, Any], Any]


def to_dict(space: SpaceLike) -> dict[str, Any]:
    """The optinf JSON form of ``space`` (a dict in that form, or a Gymnasium Box/Discrete)."""
    if isinstance(space, dict):
        return space
    cls = type(space).__name__
    if cls == "Discrete" and hasattr(space, "n"):
        start = int(getattr(space, "start", 0))
        if start != 0:
            raise ValueError(f"Discrete spaces must start at 0 for optinf, this one starts at {start}")
        return {"type": "discrete", "n": int(space.n)}
    if cls == "Box" and hasattr(space, "low"):
        low = [float(x) for x in space.low.reshape(-1)]
        high = [float(x) for x in space.high.reshape(-1)]
        return {
            "type": "box",
            "low": [x if math.isfinite(x) else None for x in low],
            "high": [x if math.isfinite(x) else None for x in high],
        }
    raise TypeError(
        f"a space must be a dict in optinf's form or a gymnasium Box or Discrete, not {cls}"
    )


def to_json(space: SpaceLike) -> str:
    """``to_dict(space)`` as JSON text."""
    return json.dumps(to_dict(space))


def to_gym(space: SpaceLike) -> Any:
    """A Gymnasium space (float64 for a Box) for ``space``."""
    import numpy as np
    from gymnasium import spaces

    d = to_dict(space)
    if d["type"] == "discrete":
        return spaces.Discrete(int(d["n"]))
    low = np.array([-np.inf if x is None else x for x in d["low"]], dtype=np.float64)
    high = np.array([np.inf if x is None else x for x in d["high"]], dtype=np.float64)
    return spaces.Box(low=low, high=high, dtype=np.float64)


def dim(space: SpaceLike) -> int:
    """The width of one row: 1 for a discrete space, the dimension of a box."""
    d = to_dict(space)
    return 1 if d["type"] == "discrete" else len(d["low"])


def is_discrete(space: SpaceLike) -> bool:
    """True for a discrete space."""
    return to_dict(space)["type"] == "discrete"
