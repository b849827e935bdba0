"""optinf's environments as Gymnasium environments.

``import optinf`` registers them (when Gymnasium is installed)::

    env = gymnasium.make("optinf/Pendulum-v0")      # the under-powered pendulum (Sect. 5.1)
    env = gymnasium.make("optinf/TwoRooms-v0")      # the grid worlds of Sect. 5.2.1
    env = gymnasium.make("optinf/Corridors-v0")
    env = gymnasium.make("optinf/Obstacles-v0")

Keyword arguments of ``make`` are the environment's settings (its spec object's fields).
Observations of a Box space are float64 arrays, of a Discrete space ints.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np

from . import spaces
from ._optinf import RawEnv
from ._plugins import plugin_paths

#: Gymnasium id → optinf environment kind.
ENVIRONMENTS: dict[str, str] = {
    "optinf/Pendulum-v0": "pendulum",
    "optinf/TwoRooms-v0": "two_rooms",
    "optinf/Corridors-v0": "corridors",
    "optinf/Obstacles-v0": "obstacles",
}


class OptinfEnv(gymnasium.Env):
    """An optinf environment (kind ``kind`` with settings ``settings``) as a Gymnasium one."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        kind: str = "pendulum",
        render_mode: str | None = None,
        plugins: Sequence[Any] = (),
        **settings: Any,
    ) -> None:
        self.render_mode = render_mode
        self.kind = kind
        self._raw = RawEnv(json.dumps({"type": kind, **settings}), plugin_paths(plugins))
        self._obs = json.loads(self._raw.observation_space())
        self._act = json.loads(self._raw.action_space())
        self.observation_space = spaces.to_gym(self._obs)
        self.action_space = spaces.to_gym(self._act)
        if kind == "pendulum":
            # optinf's pendulum takes any finite torque and clips it to ±max_torque (its Gaussian
            # sub-policies propose raw torques); to Gymnasium agents, which need a bounded Box to
            # scale their actions, the space is the range that has an effect.
            limit = float(json.loads(self._raw.settings())["max_torque"])
            self.action_space = gymnasium.spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        self.max_steps = self._raw.max_steps()

    def _observation(self, obs: Any) -> Any:
        if self._obs["type"] == "discrete":
            return int(obs[0])
        return np.asarray(obs, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        return self._observation(self._raw.reset(episode_seed)), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._act["type"] == "discrete":
            a: Any = int(action)
        else:
            a = [float(x) for x in np.asarray(action, dtype=np.float64).reshape(-1)]
        obs, reward, terminated, truncated = self._raw.step(a)
        return self._observation(obs), float(reward), bool(terminated), bool(truncated), {}


def register_envs() -> None:
    """Registers :data:`ENVIRONMENTS` with Gymnasium (done by ``import optinf``)."""
    for env_id, kind in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="optinf.gym:OptinfEnv", kwargs={"kind": kind})
