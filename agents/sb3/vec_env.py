"""A stable-baselines3 VecEnv over any Gymnasium vector env with SAME_STEP autoreset.

SB3 expects same-step autoreset: when a sub-env ends, ``step`` returns the first observation
of its next episode and puts the last one in ``infos[i]["terminal_observation"]`` (with
``"TimeLimit.truncated"`` for time-outs). Gymnasium's ``AutoresetMode.SAME_STEP`` is that
contract (``info["final_obs"]``, ``info["final_info"]``), so this adapter only changes the
container types: it never reaches into the env, and every Gymnasium wrapper on the vector
env (reward, observation, action, residual) is what SB3 trains on.

    venv = gym.make_vec("FourWS-v0", num_envs=64, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP)
    env = Sb3VecEnv(venv, seed=0)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

__all__ = ["Sb3VecEnv"]


class Sb3VecEnv(VecEnv):
    """SB3 VecEnv view of a Gymnasium ``VectorEnv`` in SAME_STEP autoreset mode.

    :param env: the vector env (wrappers included)
    :param seed: first reset seed: an int s (sub-env i gets s + i) or None
    :param info_keys: the per-sub-env info keys passed to SB3 each step (None: every key
        whose value is an array with one entry per sub-env; fewer keys are faster)
    """

    def __init__(self, env: VectorEnv, seed: int | None = None, info_keys: Sequence[str] | None = None) -> None:
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"Sb3VecEnv needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP, got {mode!r}"
            )
        self.venv = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._seed = seed
        self._seeded = False
        self._actions: np.ndarray | None = None
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self.render_mode = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is not None:
            self._seed = int(seed)
            self._seeded = False
        return [None] * self.num_envs

    def reset(self) -> np.ndarray:
        if not self._seeded and self._seed is not None:
            obs, info = self.venv.reset(seed=self._seed)
        else:
            obs, info = self.venv.reset()
        self._seeded = True
        self.reset_infos = self._split(info)
        return np.asarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None
        obs, rew, terminated, truncated, info = self.venv.step(self._actions)
        obs = np.asarray(obs)
        done = np.logical_or(terminated, truncated)
        infos = self._split(info)
        if done.any():
            final = info.get("final_obs")
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = np.asarray(final[i]) if final is not None else obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(rew, dtype=np.float32), done, infos

    def _split(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        """Gymnasium's dict of arrays -> SB3's list of per-sub-env dicts."""
        n = self.num_envs
        keys = self.info_keys
        if keys is None:
            keys = tuple(
                k for k, v in info.items()
                if not k.startswith("_") and k not in ("final_obs", "final_info")
                and isinstance(v, np.ndarray) and v.shape[:1] == (n,)
            )
        cols = [(k, info[k]) for k in keys if k in info]
        out: list[dict[str, Any]] = [{} for _ in range(n)]
        for k, v in cols:
            vals = v.tolist() if v.ndim == 1 else list(v)
            for i in range(n):
                out[i][k] = vals[i]
        return out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._idx(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self.venv, method_name)(*args, **kwargs)] * len(self._idx(indices))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        wrapped = False
        env: Any = self.venv
        while env is not None:
            if isinstance(env, wrapper_class):
                wrapped = True
                break
            env = getattr(env, "env", None)
        return [wrapped] * len(self._idx(indices))

    def _idx(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
