"""The env stack of a training run, built the same way for training, validation and the
evaluation of a trained agent.

    env = make_vec_env(64, env_kwargs, wrappers=[...], reward=None, residual_scale=0.5,
                       autoreset_mode=AutoresetMode.SAME_STEP)

From the inside out: FourWS-v0 with the run's ``env_kwargs`` and reward; the user's
wrappers in order (Gymnasium single-env wrappers first: they make the env a
``SyncVectorEnv`` of wrapped single envs, seeded like the native one; then vector
wrappers on the vector env); last, for a residual agent, :class:`fourws_gym.wrappers.
ResidualAction` on top of AnalyticFourWS. Without single-env wrappers the env is the native
batched ``FourWSVectorEnv``.

A wrapper or reward is given as ``{"entry_point": "package.module:Name", "kwargs": {...}}``
(YAML), or as the class/callable itself (Python).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv, VectorWrapper

from agents.common.config import EntryPoint
from fourws_gym.envs import FourWSEnv, FourWSVectorEnv
from fourws_gym.wrappers import ResidualAction

__all__ = ["build_reward", "make_vec_env"]


WrapperLike = EntryPoint | type | Callable[..., Any]


def _wrapper(w: WrapperLike) -> tuple[Callable[..., Any], dict[str, Any], bool]:
    """(factory, kwargs, is_vector) of one wrapper spec."""
    if isinstance(w, EntryPoint):
        fn, kwargs = w.load(), dict(w.kwargs)
    elif callable(w):
        fn, kwargs = w, {}
    else:
        raise ValueError(f"wrapper {w!r} must be an EntryPoint, a wrapper class or a callable(env) -> env")
    is_vector = isinstance(fn, type) and issubclass(fn, VectorWrapper)
    if isinstance(fn, type) and not (is_vector or issubclass(fn, gym.Wrapper)):
        raise ValueError(f"wrapper {fn!r} is neither a gymnasium.Wrapper nor a gymnasium.vector.VectorWrapper")
    return fn, kwargs, is_vector


def build_reward(reward: EntryPoint | Any | None) -> Any:
    """The reward object of an env: None (default), an instance, or an EntryPoint to call."""
    if isinstance(reward, EntryPoint):
        return reward.load()(**reward.kwargs)
    return reward


def make_vec_env(
    num_envs: int,
    env_kwargs: Mapping[str, Any],
    wrappers: Sequence[WrapperLike] = (),
    reward: EntryPoint | Any | None = None,
    residual_scale: float = 0.0,
    autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
    residual_gains: Mapping[str, float] | None = None,
) -> VectorEnv:
    """The run's env stack (see the module docstring).

    :param num_envs: sub-envs
    :param env_kwargs: FourWS-v0 arguments; ``vehicle`` and ``scenario`` may be lists of
        ``num_envs`` entries; a shorter ``vehicle`` list is cycled (sub-env i drives entry
        i % len: a curriculum over nominal vehicles, each sub-env's residual base built for
        its own vehicle)
    :param wrappers: user wrappers, applied in order (single-env ones before vector ones)
    :param reward: the reward (None: the default StabilityReward with ``env_kwargs``'s weights)
    :param residual_scale: > 0: a residual agent on top of AnalyticFourWS
    :param autoreset_mode: NEXT_STEP for evaluation rollouts, SAME_STEP for SB3
    :param residual_gains: the AnalyticGains fields of the residual base (None: the defaults)
    """
    specs = [_wrapper(w) for w in wrappers]
    n_single = 0
    for k, (_, _, is_vec) in enumerate(specs):
        if not is_vec:
            if n_single != k:
                raise ValueError("single-env wrappers must come before vector wrappers in `wrappers`")
            n_single += 1
    kwargs = dict(env_kwargs)
    veh = kwargs.get("vehicle")
    if isinstance(veh, list | tuple):
        if not veh:
            raise ValueError("env_kwargs.vehicle is an empty list: give a vehicle or a list of them")
        if len(veh) > num_envs:
            raise ValueError(
                f"env_kwargs.vehicle lists {len(veh)} vehicles for {num_envs} sub-envs: at most one per sub-env"
            )
        if len(veh) < num_envs:
            kwargs["vehicle"] = [veh[i % len(veh)] for i in range(num_envs)]
    rew = build_reward(reward)
    if rew is not None:
        kwargs["reward"] = rew
    env: VectorEnv
    if n_single == 0:
        env = FourWSVectorEnv(num_envs, autoreset_mode=autoreset_mode, **kwargs)
    else:
        per_env = {k: v for k, v in kwargs.items() if k in ("vehicle", "scenario") and isinstance(v, list | tuple)}

        def make(i: int) -> Callable[[], gym.Env]:
            def thunk() -> gym.Env:
                kw = {**kwargs, **{k: v[i] for k, v in per_env.items()}}
                e: gym.Env = FourWSEnv(**kw)
                for fn, wk, _ in specs[:n_single]:
                    e = fn(e, **wk)
                return e

            return thunk

        env = SyncVectorEnv([make(i) for i in range(num_envs)], autoreset_mode=autoreset_mode)
    for fn, wk, _ in specs[n_single:]:
        env = fn(env, **wk)
    if residual_scale > 0:
        env = ResidualAction(env, scale=residual_scale, base=_residual_base(env, kwargs, residual_gains))
    return env


def _residual_base(env: VectorEnv, kwargs: Mapping[str, Any], gains: Mapping[str, float] | None) -> Any:
    from fourws_gym.controllers import AnalyticFourWS, GroupedPolicy, recorded_gains

    actuators = kwargs.get("actuators", "front_rear")
    g = recorded_gains(gains, "residual_gains")
    vehicle = kwargs.get("vehicle")
    if isinstance(vehicle, list | tuple):
        keys = [v if isinstance(v, str) else repr(v) for v in vehicle]
        distinct = list(dict.fromkeys(keys))
        if len(distinct) > 1:  # one AnalyticFourWS per nominal vehicle, each on its own sub-envs
            first = [vehicle[keys.index(k)] for k in distinct]
            return GroupedPolicy([AnalyticFourWS(v, actuators, g) for v in first], [distinct.index(k) for k in keys])
        vehicle = vehicle[0]
    if vehicle is None:
        vehicle = "4wdev" if actuators == "front_rear_yaw" else "sedan"
    return AnalyticFourWS(vehicle, actuators, g)
