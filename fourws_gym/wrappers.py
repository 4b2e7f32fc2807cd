"""Gymnasium vector wrappers of fourws-gym.

* :class:`ResidualAction`: the agent's action is a residual on top of a base controller,
  applied action = clip(base(o) + scale x agent action, -1, 1) (residual policy learning:
  Johannink et al., ICRA 2019; Silver et al., 2018). The same wrapper is used in training,
  in validation and when a trained residual agent is evaluated
  (:func:`fourws_gym.controllers.residual.compose_residual` is its one formula).

Like any Gymnasium wrapper they compose with the native vector env::

    venv = gym.make_vec("FourWS-v0", num_envs=64, vectorization_mode="vector_entry_point")
    venv = ResidualAction(venv, scale=0.5)          # base: AnalyticFourWS for the env's car
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from fourws_gym.config import check_range
from fourws_gym.controllers.residual import compose_residual

__all__ = ["ResidualAction"]


class ResidualAction(VectorWrapper):
    """Residual actions on top of a base controller.

    The wrapper remembers the latest observation (from ``reset`` and ``step``; with
    SAME_STEP autoreset that is already the next episode's first one) and applies
    clip(base.predict(obs) + scale x action, -1, 1). ``info["residual_base_action"]`` holds
    the base controller's action of the step.

    :param env: a FourWS-v0 vector env (any autoreset mode)
    :param base: a controller with the SB3 ``predict`` interface; None: ``AnalyticFourWS``
        for the env's nominal vehicle and actuator mode
    :param scale: residual authority in action units, (0, 2]
    """

    def __init__(self, env: VectorEnv, base: Any = None, scale: float = 0.5) -> None:
        super().__init__(env)
        self.scale = check_range("scale", scale, 0.0, 2.0, low_inclusive=False)
        if base is None:
            from fourws_gym.controllers import AnalyticFourWS

            base = AnalyticFourWS.from_env(env.unwrapped)
        self.base = base
        self._obs: np.ndarray | None = None

    def get_state(self) -> dict[str, Any]:
        """The wrapper's running state (the latest observation), for checkpoints."""
        return {"obs": None if self._obs is None else self._obs.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result."""
        self._obs = None if state["obs"] is None else np.asarray(state["obs"]).copy()

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.asarray(obs)
        return obs, info

    def compose(self, observation: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(applied action, base action) for a batch of observations and agent actions."""
        base, _ = self.base.predict(observation)
        return compose_residual(base, action, self.scale), np.asarray(base, dtype=np.float32)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        applied, base = self.compose(self._obs, np.asarray(actions, dtype=np.float64))
        obs, rew, term, trunc, info = self.env.step(applied)
        self._obs = np.asarray(obs)
        info = dict(info)
        info["residual_base_action"] = base
        info["_residual_base_action"] = np.ones(self.num_envs, dtype=np.bool_)
        return obs, rew, term, trunc, info
