"""Natively batched FourWS-v0: N vehicles stepped by one kernel call, no per-env Python loop."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fourws_gym import maneuvers as M
from fourws_gym.curriculum import Curriculum
from fourws_gym.envs.checks import check_action, check_seeds, info_row_to_dict
from fourws_gym.envs.fourws_env import check_render_size
from fourws_gym.params import EKFParams, SensorParams, VehicleParams
from fourws_gym.spec import ACTUATOR_MODES, INFO_BOOL, INFO_NAMES, OBS_LIMIT
from fourws_gym.task.core import FrictionEstimator, TaskCore
from fourws_gym.task.reward import RewardFunction, RewardWeights

__all__ = ["FourWSVectorEnv"]

_AUTORESET_MODES = {AutoresetMode.NEXT_STEP: "next_step", AutoresetMode.SAME_STEP: "same_step"}


class FourWSVectorEnv(VectorEnv):
    """N FourWS-v0 environments in one set of arrays.

    Create it with ``gym.make_vec("FourWS-v0", num_envs=N, vectorization_mode="vector_entry_point",
    **kwargs)``; the keyword arguments are those of :class:`~fourws_gym.envs.FourWSEnv`, and
    ``vehicle`` and ``scenario`` may also be lists of length N (one per sub-env).

    * Seeding: ``reset(seed=s)`` gives sub-env i the trajectory of a single env reset with
      ``seed=s + i`` (all randomness is counter-based, see :mod:`fourws_gym.physics.rng`);
      seeds are integers in [0, 2**62), as for the single env.
    * Autoreset (``autoreset_mode``): ``AutoresetMode.NEXT_STEP`` (default): the step after a
      sub-env terminated or truncated resets it (its action is ignored, reward 0).
      ``AutoresetMode.SAME_STEP``: an ended sub-env resets within the same ``step``, which
      returns the first observation of its next episode; the last observation and info are
      in ``info["final_obs"]`` and ``info["final_info"]`` with the masks ``_final_obs`` and
      ``_final_info`` (Gymnasium's convention; what SB3's VecEnv API needs). Both modes drive
      the same episodes.
    * Truncation: each sub-env at its maneuver's duration (no TimeLimit wrapper).
    * Infos: each key of the single env's info as an array of shape (N,), with the boolean mask
      ``"_key"`` (all true: every sub-env reports every step); ``reward_terms`` is a dict of
      arrays with its own masks. Arrays are fresh each step (earlier infos stay valid).
    * ``render()`` draws sub-env 0.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int,
        vehicle: str | VehicleParams | Sequence[str | VehicleParams] | None = None,
        scenario: str | M.Maneuver | Mapping[str, Any] | Sequence[str | M.Maneuver] = "random",
        actuators: str = "front_rear",
        dt: float = 0.01,
        substeps: int = 1,
        sensors: SensorParams | Mapping[str, Any] | None = None,
        ekf: EKFParams | Mapping[str, Any] | None = None,
        mu_observation: str = "estimate",
        mu_nominal: float = 1.0,
        friction_estimator: FrictionEstimator | Mapping[str, Any] | None = None,
        observe_true_state: bool = False,
        randomize_vehicle: bool | None = None,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        reward: RewardFunction | Callable[..., Mapping[str, np.ndarray]] | None = None,
        curriculum: Curriculum | Mapping[str, Any] | None = None,
        spin_beta_limit: float = math.radians(15.0),
        plant: str | VehicleParams | None = None,
        observe_innovation: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        render_size: Sequence[int] = (960, 540),
        **unknown: Any,
    ) -> None:
        self._renderer: Any = None  # first: gymnasium 1.2's VectorEnv.__del__ closes even a failed init
        if unknown:
            params = inspect.signature(type(self).__init__).parameters
            valid = sorted(p for p in params if p not in ("self", "unknown"))
            raise TypeError(f"{type(self).__name__}: unknown argument(s) {sorted(unknown)}; valid: {valid}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not valid; valid: {self.metadata['render_modes']}")
        self.render_size = check_render_size(render_size)
        modes: dict[Any, AutoresetMode] = {m: m for m in _AUTORESET_MODES}
        modes.update({v: m for m, v in _AUTORESET_MODES.items()})
        if not isinstance(autoreset_mode, AutoresetMode | str) or autoreset_mode not in modes:
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r} is not valid; valid: AutoresetMode.NEXT_STEP, "
                f"AutoresetMode.SAME_STEP (or {sorted(_AUTORESET_MODES.values())})"
            )
        self.autoreset_mode = modes[autoreset_mode]
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.core = TaskCore(
            num_envs, vehicle, scenario, actuators, dt, substeps, sensors, ekf, mu_observation,
            mu_nominal, friction_estimator, observe_true_state, randomize_vehicle, reward_weights,
            reward, curriculum, spin_beta_limit, plant, observe_innovation,
        )
        self.num_envs = self.core.num_envs
        self.render_mode = render_mode
        n_act = len(ACTUATOR_MODES[actuators])
        self.single_action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self.single_observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, self.core.obs.shape[1:], dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._n_act = n_act
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._no_reset = np.zeros(self.num_envs, dtype=np.bool_)
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._mask = np.ones(self.num_envs, dtype=np.bool_)
        self._mask.flags.writeable = False
        self._key_set = False
        self._needs_reset = True

    @property
    def dt(self) -> float:
        """The control step [s]."""
        return self.core.dt

    @property
    def episode_durations(self) -> np.ndarray:
        """Each sub-env's episode length [s] (its maneuver's duration; the curriculum's
        ``episode_duration`` for ``scenario="random"``), shape (N,)."""
        core = self.core
        return np.array(
            [core.curriculum.episode_duration if m is None else m.duration for m in core.maneuvers], dtype=np.float64
        )

    @property
    def filter_state(self) -> np.ndarray:
        """The ECU's EKF estimate of every sub-env after the last step, a copy of shape (N, 4):
        columns [beta_hat [rad], r_hat [rad/s], v_x_hat [m/s], theta_hat [-]] (theta: the
        cornering-stiffness scale, 1 = the nominal vehicle; :mod:`fourws_gym.physics.ekf`).
        The first three are also in ``info`` (``beta_hat``, ``yaw_rate_hat``, ``vx_hat``);
        theta_hat is only here."""
        return np.array(self.core.xh, dtype=np.float64, copy=True)

    def get_state(self) -> dict[str, Any]:
        """The env's complete running state (the task core's arrays, autoreset flags, the
        seeding generator): with :meth:`set_state` an env built with the same arguments
        continues exactly where this one is, e.g. after a training run was killed."""
        return {
            "core": self.core.get_state(),
            "autoreset": self._autoreset.copy(),
            "key_set": self._key_set,
            "needs_reset": self._needs_reset,
            "np_random": self.np_random.bit_generator.state,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result."""
        self.core.set_state(state["core"])
        self._autoreset[:] = state["autoreset"]
        self._key_set = bool(state["key_set"])
        self._needs_reset = bool(state["needs_reset"])
        self.np_random.bit_generator.state = state["np_random"]

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-envs. ``seed``: an int s (sub-env i gets s + i) or a list of N ints."""
        if options:
            raise ValueError(f"options: unknown key(s) {sorted(options)}; FourWS-v0 takes none")
        core = self.core
        if seed is not None:
            keys = check_seeds(seed, self.num_envs)
            self._np_random, _ = gym.utils.seeding.np_random(int(keys[0]))
            core.set_keys(keys)
            self._key_set = True
        elif not self._key_set:
            core.set_keys(self.np_random.integers(0, 2**61, size=self.num_envs, dtype=np.int64))
            self._key_set = True
        else:
            core.episode += 1
        core.reset(self._all)
        self._autoreset[:] = False
        self._needs_reset = False
        return core.obs.astype(np.float32), self._infos()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, self._n_act, self.num_envs, clip=False)
        core = self.core
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        core.step(a, self._no_reset if same_step else self._autoreset)
        obs = core.obs.astype(np.float32)
        terminated = core.terminated.copy()
        truncated = core.truncated.copy()
        reward = core.reward.copy()
        done = terminated | truncated
        if same_step and done.any():
            final_obs = obs.copy()
            final_cols, final_rew = core.info, core.rew
            core.episode[done] += 1
            core.reset(done)
            obs = core.obs.astype(np.float32)
            info = self._infos()
            fo = np.empty(self.num_envs, dtype=object)
            fo[:] = None
            for i in np.flatnonzero(done):
                fo[i] = final_obs[i]
            info["final_obs"] = fo
            info["_final_obs"] = done
            info["final_info"] = self._infos(final_cols, final_rew, done)
            info["_final_info"] = done
        else:
            info = self._infos()
            if not same_step:
                np.logical_or(terminated, truncated, out=self._autoreset)
        return obs, reward, terminated, truncated, info

    @property
    def builtin_reward(self) -> bool:
        """Whether the reward is the built-in :class:`~fourws_gym.task.StabilityReward`
        (computed in the kernel; :meth:`step_active` needs it)."""
        return bool(self.core.reward_fn.builtin)

    def step_active(
        self, actions: np.ndarray, active: np.ndarray, info_keys: Sequence[str] = ("cost",)
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step only the ``active`` sub-envs (NEXT_STEP autoreset mode, the built-in reward):
        the others keep their state and observation and report reward 0, terminated and
        truncated False. For batched searches that advance a subset of the sub-envs, e.g. an
        ES population that forks from one sub-env (:meth:`copy_rows`). Returns the info columns
        ``info_keys`` only (copies), not the full info dict.

        :param actions: (num_envs, n_actions) actions (those of idle sub-envs are ignored)
        :param active: (num_envs,) bool, the sub-envs to step
        :param info_keys: names of :data:`fourws_gym.spec.INFO_NAMES` to return
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        if self.autoreset_mode != AutoresetMode.NEXT_STEP:
            raise ValueError("step_active needs the NEXT_STEP autoreset mode")
        act = np.asarray(active, dtype=np.bool_)
        if act.shape != (self.num_envs,):
            raise ValueError(f"active has shape {act.shape}, expected ({self.num_envs},)")
        cols = [INFO_NAMES.index(k) for k in info_keys if k in INFO_NAMES]
        if len(cols) != len(info_keys):
            raise ValueError(f"info_keys {list(info_keys)}: valid names are {list(INFO_NAMES)}")
        a = check_action(actions, self._n_act, self.num_envs, clip=False)
        core = self.core
        core.step(a, self._autoreset & act, act)
        done = core.terminated | core.truncated
        self._autoreset[act] = done[act]
        info = {k: core.info[:, j].copy() for k, j in zip(info_keys, cols)}
        return core.obs.astype(np.float32), core.reward.copy(), core.terminated.copy(), core.truncated.copy(), info

    def copy_rows(self, src: Sequence[int] | np.ndarray, dst: Sequence[int] | np.ndarray) -> None:
        """Sub-env ``src[k]``'s whole state (episode, step, plant, estimator, observation, and
        whether it is due for an autoreset) into sub-env ``dst[k]``: it continues exactly as
        ``src[k]`` would (the same noise: the key is copied too)."""
        s = np.asarray(src, dtype=np.intp)
        d = np.asarray(dst, dtype=np.intp)
        if s.shape != d.shape or s.ndim != 1:
            raise ValueError(f"src and dst must be 1-D of the same length, got {s.shape} and {d.shape}")
        for name, idx in (("src", s), ("dst", d)):
            if idx.size and (idx.min() < 0 or idx.max() >= self.num_envs):
                raise ValueError(f"{name} indices must be in [0, {self.num_envs}), got {idx.tolist()}")
        self.core.copy_rows(s, d)
        self._autoreset[d] = self._autoreset[s]

    def _infos(
        self, cols: np.ndarray | None = None, rew: np.ndarray | None = None, mask: np.ndarray | None = None
    ) -> dict[str, Any]:
        core = self.core
        cols = core.info if cols is None else cols
        rew = core.rew if rew is None else rew
        mask = self._mask if mask is None else mask
        info: dict[str, Any] = {}
        for j, name in enumerate(INFO_NAMES):
            info[name] = cols[:, j]
            info["_" + name] = mask
        for name in INFO_BOOL:
            info[name] = info[name] > 0.5
        terms: dict[str, Any] = {}
        for j, name in enumerate(core.reward_names):
            terms[name] = rew[:, j]
            terms["_" + name] = mask
        info["reward_terms"] = terms
        info["_reward_terms"] = mask
        return info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        from fourws_gym.rendering import PhasePlaneRenderer

        if self._renderer is None:
            self._renderer = PhasePlaneRenderer(self.core.vehicle, self.render_size, "rgb_array")
            self._renderer.reset()
        return self._renderer.draw(info_row_to_dict(self.core.info[0], self.core.rew[0], self.core.reward_names))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
