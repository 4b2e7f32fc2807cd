"""Distributed PPO / SAC on FourWS-v0 with Ray RLlib (new API stack).

    fourws rllib --config configs/train/rllib_ppo.yaml
    fourws rllib --config configs/train/rllib_ppo.yaml --address auto
    fourws rllib --config configs/train/rllib_sac.yaml --stop-iters 5

Each env runner (a Ray actor, one CPU by default) owns one native ``FourWSVectorEnv`` of
``num_envs_per_env_runner`` cars, created through ``gym.make_vec(...,
vectorization_mode="vector_entry_point")`` (``gym_env_vectorize_mode="vector_entry_point"``),
so one ``env.step`` advances all of its cars in one kernel call. Without ``--address`` a local
Ray instance is started; with ``--address HOST:PORT`` (or ``auto``) the run joins an existing
cluster (``ray start --head`` on the head node, ``ray start --address HOST:PORT`` on the others).

The config file is validated strictly before Ray starts (:mod:`fourws_gym.config`, the
project's one config loader): an unknown key, a value of the wrong type or range, an RLlib
training argument that the algorithm does not have, or an env argument ``FourWSEnv`` rejects is
an error. ``1e5`` in the YAML is a number.

A run writes ``runs/<env>__rllib-<algo>__<seed>__<time>/`` with

* ``config.yaml``: the resolved config (with the command-line overrides applied),
* ``progress.csv``: one row per training iteration (env steps, throughput, episode return,
  envelope metrics of :class:`FourWSStats`, learner losses),
* ``checkpoints/iter_NNNNNN/`` (the last ``keep_checkpoints``) and ``checkpoints/final/``:
  RLlib checkpoints (``Algorithm.from_checkpoint`` restores them),
* ``policy.pt``: the final policy exported for ray-free evaluation
  (:mod:`agents.ray.policy`), so ``fourws benchmark --agent RUN_DIR/policy.pt``
  works in an environment without Ray.

Env runners see the env through :class:`RLlibFourWSVectorEnv` (a ``FourWSVectorEnv``): it
spreads RLlib's per-runner seeds over all cars, drops the per-step info dicts that RLlib
would otherwise copy into every episode (``env_infos: true`` keeps them), and counts the
reward-weight-independent envelope statistics that the sweep ranks trials by.
"""

from __future__ import annotations

import argparse
import copy
import csv
import inspect
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from gymnasium.vector import AutoresetMode

from agents.common.cli import add_config, add_out, parser, run_main
from agents.common.rundir import atomic_write_text, new_run_dir
from fourws_gym.config import (
    check_choice,
    check_int,
    check_range,
    from_dict,
    merge,
    read_yaml,
    to_dict,
)
from fourws_gym.envs import FourWSEnv, FourWSVectorEnv

__all__ = [
    "ALGOS",
    "RLLIB_ENV_NAME",
    "FourWSStats",
    "RLlibFourWSVectorEnv",
    "RLlibTrainConfig",
    "build_algo_config",
    "config_from_dict",
    "episode_steps",
    "fourws_metrics",
    "init_ray",
    "load_config",
    "main",
    "make_run_dir",
    "spread_seed",
    "train",
]

ALGOS = ("ppo", "sac")
ENV_IDS = ("FourWS-v0",)
RLLIB_ENV_NAME = "fourws_gym-FourWS-v0"
# DefaultModelConfig fields the exported policy (agents.ray.policy) reproduces exactly.
MODEL_KEYS = (
    "fcnet_hiddens", "fcnet_activation", "head_fcnet_hiddens", "head_fcnet_activation",
    "free_log_std", "log_std_clip_param", "vf_share_layers",
)
ACTIVATIONS = ("tanh", "relu", "silu", "swish", "elu", "linear")
DEFAULT_MODEL: dict[str, dict[str, Any]] = {
    "ppo": {"fcnet_hiddens": [64, 64], "fcnet_activation": "tanh", "vf_share_layers": False},
    "sac": {"fcnet_hiddens": [256, 256], "fcnet_activation": "relu"},
}


# ---------------------------------------------------------------------------------------------
# config
# ---------------------------------------------------------------------------------------------
MAX_COUNT = 10**12  # upper bound of step / iteration counts


@dataclass(frozen=True)
class RLlibTrainConfig:
    """One RLlib training run (``configs/train/rllib_*.yaml``; keys are these field names).

    Built strictly by :func:`config_from_dict` / :func:`load_config` (through
    :func:`fourws_gym.config.from_dict`: unknown keys, wrong types and out-of-range values
    are errors naming the key); the checks here need neither Ray nor an env.
    """

    env_id: str = "FourWS-v0"
    """registered env id (FourWS-v0: the one with a native vector env)"""
    algo: Literal["ppo", "sac"] = "ppo"
    """ppo | sac"""
    seed: int = 0
    """RLlib seed; env runner k seeds its cars from seed + k (see :func:`spread_seed`)"""
    total_timesteps: int = 5_000_000
    """stop once this many env steps have been sampled (0: no limit)"""
    stop_iters: int = 0
    """stop after this many training iterations (0: no limit)"""
    num_env_runners: int = 2
    """remote env-runner actors (0: sample in the driver process)"""
    num_envs_per_env_runner: int = 256
    """cars in each runner's native vector env"""
    rollout_fragment_length: int | str = "auto"
    """steps per car per sample call ("auto": batch / (runners x envs))"""
    num_cpus_per_env_runner: float = 1.0
    """CPUs Ray reserves for each env runner"""
    num_cpus_for_main_process: float = 1.0
    """CPUs Ray reserves for the driver (algorithm + local learner)"""
    num_learners: int = 0
    """remote learner actors (0: learn in the driver process)"""
    num_gpus_per_learner: float = 0.0
    """GPUs per learner (needs num_learners >= 1 for remote GPU learners)"""
    torch_threads: int = 1
    """torch intra-op threads in each env runner"""
    learner_torch_threads: int = 0
    """torch threads in the driver / local learner (0: leave torch's default)"""
    obs_normalization: bool = False
    """RLlib MeanStdFilter on observations (the env already scales them to about [-1, 1])"""
    env_infos: bool = False
    """pass the env's per-step info dicts to RLlib episodes (slow with many cars)"""
    checkpoint_interval: int = 10
    """save a checkpoint every this many iterations (0: only at the end)"""
    keep_checkpoints: int = 3
    """periodic checkpoints kept (the final one is always kept)"""
    export_policy: bool = True
    """write RUN_DIR/policy.pt (ray-free policy) at the end"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """FourWSEnv constructor kwargs (the same for every car)"""
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    """RLlib ``AlgorithmConfig.training()`` kwargs, exactly their names (lr, lambda_, ...)"""
    model: dict[str, Any] = field(default_factory=dict)
    """RLlib ``DefaultModelConfig`` fields (subset: see MODEL_KEYS)"""

    def __post_init__(self) -> None:
        check_choice("env_id", self.env_id, ENV_IDS)
        check_choice("algo", self.algo, ALGOS)
        check_int("seed", self.seed, 0, 2**31 - 1)
        for name in ("total_timesteps", "stop_iters", "checkpoint_interval", "keep_checkpoints"):
            check_int(name, getattr(self, name), 0, MAX_COUNT)
        check_int("num_env_runners", self.num_env_runners, 0, 100_000)
        check_int("num_learners", self.num_learners, 0, 10_000)
        check_int("num_envs_per_env_runner", self.num_envs_per_env_runner, 1, 65_536)
        check_int("torch_threads", self.torch_threads, 1, 1024)
        check_int("learner_torch_threads", self.learner_torch_threads, 0, 1024)
        for name in ("num_cpus_per_env_runner", "num_cpus_for_main_process", "num_gpus_per_learner"):
            check_range(name, getattr(self, name), 0.0, 1024.0)
        for name in ("obs_normalization", "env_infos", "export_policy"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r} must be true or false")
        rfl = self.rollout_fragment_length
        if rfl != "auto":
            if isinstance(rfl, str):
                raise ValueError(f"rollout_fragment_length={rfl!r} must be 'auto' or an integer >= 1")
            check_int("rollout_fragment_length", rfl, 1, 1_000_000)
        if self.algo == "sac" and rfl == "auto":
            raise ValueError("rollout_fragment_length='auto': SAC needs an integer rollout_fragment_length")
        if self.total_timesteps == 0 and self.stop_iters == 0:
            raise ValueError("total_timesteps=0 and stop_iters=0: set one of them (both 0: no end)")
        for name in ("env_kwargs", "algo_kwargs", "model"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise ValueError(f"{name}={value!r} must be a mapping")
            bad = [k for k in value if not isinstance(k, str)]
            if bad:
                raise ValueError(f"{name}: keys must be strings, got {bad!r}")
            # a private deep copy in plain Python types (numpy scalars of Tune samples
            # included), so the config writes as YAML and no caller's dict aliases it
            object.__setattr__(self, name, _plain(value))
        for reserved in ("num_envs", "render_mode"):
            if reserved in self.env_kwargs:
                raise ValueError(f"env_kwargs.{reserved} is set by the trainer, remove it")
        self._check_model()

    def _check_model(self) -> None:
        unknown = sorted(set(self.model) - set(MODEL_KEYS))
        if unknown:
            raise ValueError(f"model: unknown key(s) {unknown}; valid: {list(MODEL_KEYS)}")
        m = self.resolved_model()
        for key in ("fcnet_activation", "head_fcnet_activation"):
            if key in m:
                check_choice(f"model.{key}", m[key], ACTIVATIONS)
        for key in ("fcnet_hiddens", "head_fcnet_hiddens"):
            if key in m:
                hid = m[key]
                if not isinstance(hid, list):
                    raise ValueError(f"model.{key}={hid!r} must be a list of integers >= 1")
                for i, h in enumerate(hid):
                    check_int(f"model.{key}[{i}]", h, 1, 1_000_000)
        for key in ("free_log_std", "vf_share_layers"):
            if key in m and not isinstance(m[key], bool):
                raise ValueError(f"model.{key}={m[key]!r} must be true or false")
        if "log_std_clip_param" in m:
            check_range("model.log_std_clip_param", m["log_std_clip_param"], 0.0, 1.0e6)
        if self.algo == "sac" and m.get("free_log_std"):
            raise ValueError("model.free_log_std=True is not supported by RLlib SAC")

    def resolved_model(self) -> dict[str, Any]:
        """The RLlib ``DefaultModelConfig`` fields: this algorithm's defaults, then ``model``."""
        return {**copy.deepcopy(DEFAULT_MODEL[self.algo]), **copy.deepcopy(self.model)}

    def as_dict(self) -> dict[str, Any]:
        """Plain Python types, round-tripping through YAML and :func:`config_from_dict`."""
        return to_dict(self)


def _training_arg_names(algo: str) -> set[str]:
    """Names ``AlgorithmConfig.training()`` of ``algo`` accepts (deprecated ones excluded)."""
    from ray._common.deprecation import DEPRECATED_VALUE
    from ray.rllib.algorithms.algorithm_config import AlgorithmConfig

    names: set[str] = set()
    for fn in (_algo_config_class(algo).training, AlgorithmConfig.training):
        for p in inspect.signature(fn).parameters.values():
            if p.kind is p.KEYWORD_ONLY and not (
                isinstance(p.default, int) and p.default == DEPRECATED_VALUE
            ):
                names.add(p.name)
    # deprecated, old stack, or not expressible in YAML
    names -= {"model", "learner_class", "learner_connector", "num_sgd_iter", "lr_schedule",
              "entropy_coeff_schedule", "vf_share_layers", "sgd_minibatch_size",
              "num_aggregator_actors_per_learner", "max_requests_in_flight_per_aggregator_actor",
              "max_requests_in_flight_per_sampler_worker"}
    return names


def _algo_config_class(algo: str) -> Any:
    if algo == "ppo":
        from ray.rllib.algorithms.ppo import PPOConfig

        return PPOConfig
    from ray.rllib.algorithms.sac import SACConfig

    return SACConfig


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> RLlibTrainConfig:
    """Validate and build a config; every problem raises ``ValueError`` naming the key.

    :func:`fourws_gym.config.from_dict` builds :class:`RLlibTrainConfig` (unknown keys, types,
    ranges, defaults); then the checks that need Ray or an env: ``algo_kwargs`` names against
    the algorithm's ``training()`` signature, and ``env_kwargs`` by building one ``FourWSEnv``.
    """
    cfg = from_dict(RLlibTrainConfig, data, source)
    # env kwargs: FourWSEnv's own checks (unknown argument -> TypeError, bad value -> ValueError)
    try:
        FourWSEnv(**cfg.env_kwargs).close()
    except (TypeError, ValueError) as e:
        raise ValueError(f"{source}: env_kwargs: {e}") from None
    # RLlib training kwargs
    allowed = _training_arg_names(cfg.algo)
    unknown = sorted(set(cfg.algo_kwargs) - allowed)
    if unknown:
        raise ValueError(
            f"{source}: algo_kwargs: unknown key(s) {unknown} for RLlib {cfg.algo.upper()}; "
            f"valid: {sorted(allowed)}"
        )
    for key, value in cfg.algo_kwargs.items():
        if isinstance(value, str) and _is_number_text(value):
            raise ValueError(f"{source}: algo_kwargs.{key}={value!r} is a string, not a number")
    return cfg


def _is_number_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _plain(v: Any) -> Any:
    """A deep copy in plain Python types (dicts, lists, Python scalars)."""
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def load_config(path: str | Path) -> RLlibTrainConfig:
    """Read (:func:`fourws_gym.config.read_yaml`: ``1e5`` is a number) and validate a YAML
    training config."""
    data = read_yaml(path)
    return config_from_dict(data if data is not None else {}, str(path))


# ---------------------------------------------------------------------------------------------
# the env as env runners see it
# ---------------------------------------------------------------------------------------------
def spread_seed(seed: int, num_envs: int) -> np.ndarray:
    """Per-car keys from one RLlib env-runner seed.

    RLlib seeds env runner k with ``seed + k`` and ``FourWSVectorEnv`` seeds car i with
    ``s + i``, so runners k and k + 1 would replay the same cars shifted by one. The keys are
    instead drawn from ``SeedSequence(seed)``: reproducible, and disjoint between runners.
    """
    state = np.random.SeedSequence(int(seed)).generate_state(num_envs, dtype=np.uint64)
    return (state >> np.uint64(2)).astype(np.int64)


# FourWSStats slots
_S_STEPS, _S_OUTSIDE, _S_TRACK, _S_EPISODES, _S_SPINS, _S_SIDESLIP, _S_EPLEN = range(7)
STAT_NAMES = ("steps", "outside_steps", "tracking_sum", "episodes", "spin_outs", "sideslip_sum",
              "episode_lengths")


class FourWSStats:
    """Reward-weight-independent counters over all cars of one env runner.

    Per sampled step (the reset step of an autoreset is not counted), from the env's public
    info arrays: outside S_c (``cost``), the tracking error
    ``min(((yaw_rate - yaw_rate_ref) / yaw_rate_max)^2, 1)``, the sideslip term
    ``min((beta / 5 deg)^2, 1)``, and the step as a fraction of its maneuver's full length
    (``episode_lengths``: driving time in full episodes); per ended episode: whether it spun
    out (terminated).
    """

    def __init__(self) -> None:
        self.v = np.zeros(len(STAT_NAMES))

    def add(self, info: Mapping[str, Any], active: np.ndarray, terminated: np.ndarray,
            truncated: np.ndarray, full_steps: np.ndarray) -> None:
        """Count one vector-env step.

        :param info: the step's info dict (arrays of shape (N,))
        :param active: cars that stepped (False: the reset step of an autoreset)
        :param terminated: the step's terminations
        :param truncated: the step's truncations
        :param full_steps: steps of each car's full episode
        """
        v = self.v
        v[_S_STEPS] += np.count_nonzero(active)
        v[_S_OUTSIDE] += float(np.asarray(info["cost"])[active].sum())
        r = np.asarray(info["yaw_rate"])[active]
        r_ref = np.asarray(info["yaw_rate_ref"])[active]
        r_max = np.asarray(info["yaw_rate_max"])[active]
        err = (r - r_ref) / np.maximum(r_max, 1e-6)
        v[_S_TRACK] += float(np.minimum(err * err, 1.0).sum())
        bn = np.asarray(info["beta"])[active] / math.radians(5.0)
        v[_S_SIDESLIP] += float(np.minimum(bn * bn, 1.0).sum())
        v[_S_EPLEN] += float(np.sum(1.0 / full_steps[active]))
        v[_S_EPISODES] += np.count_nonzero((terminated | truncated) & active)
        v[_S_SPINS] += np.count_nonzero(terminated & active)

    def pop(self) -> dict[str, float]:
        out = dict(zip(STAT_NAMES, self.v.tolist(), strict=True))
        self.v[:] = 0.0
        return out


def episode_steps(env: FourWSVectorEnv) -> np.ndarray:
    """Steps in each car's full episode: its maneuver's duration / dt, at least 1.

    Constant per car (a fixed maneuver keeps its duration; ``scenario="random"`` always lasts
    the curriculum's ``episode_duration``): :attr:`FourWSVectorEnv.episode_durations` / dt.
    """
    venv = env.unwrapped
    return np.maximum(venv.episode_durations / float(venv.dt), 1.0)


class RLlibFourWSVectorEnv(FourWSVectorEnv):
    """``FourWSVectorEnv`` as RLlib env runners use it (see the module docstring).

    Autoreset: Gymnasium's NEXT_STEP (RLlib's convention), the vector env's default.

    :param num_envs: cars
    :param env_infos: return the per-step info dicts (False: ``{}``)
    :param torch_threads: ``torch.set_num_threads`` in this process (0: leave it)
    :param kwargs: ``FourWSEnv`` kwargs
    """

    def __init__(self, num_envs: int, env_infos: bool = False, torch_threads: int = 0,
                 **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        if self.autoreset_mode != AutoresetMode.NEXT_STEP:
            raise ValueError(f"autoreset_mode={self.autoreset_mode!r}: RLlib env runners need NEXT_STEP")
        self.env_infos = bool(env_infos)
        self.stats = FourWSStats()
        self.full_steps = episode_steps(self)
        # cars whose episode ended on the last step: NEXT_STEP resets them on this one
        self._ended = np.zeros(self.num_envs, dtype=np.bool_)
        if torch_threads > 0:
            import torch

            torch.set_num_threads(int(torch_threads))

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> Any:
        if isinstance(seed, int | np.integer):
            seed = spread_seed(int(seed), self.num_envs)
        obs, info = super().reset(seed=seed, options=options)
        self._ended[:] = False
        return obs, (info if self.env_infos else {})

    def step(self, actions: np.ndarray) -> Any:
        active = ~self._ended
        obs, rew, terminated, truncated, info = super().step(actions)
        self.stats.add(info, active, terminated, truncated, self.full_steps)
        np.logical_or(terminated, truncated, out=self._ended)
        return obs, rew, terminated, truncated, (info if self.env_infos else {})


def make_rllib_env(ctx: Mapping[str, Any]) -> Any:
    """RLlib env creator (registered as :data:`RLLIB_ENV_NAME`).

    RLlib's env runner registers it with gymnasium as ``vector_entry_point`` and calls
    ``gym.make_vec(..., vectorization_mode="vector_entry_point")``, which calls this with
    ``num_envs`` added to the env config; without ``num_envs`` it builds a single env.
    """
    kw = dict(ctx)
    num_envs = kw.pop("num_envs", None)
    env_infos = kw.pop("env_infos", False)
    threads = kw.pop("torch_threads", 0)
    if num_envs is None:
        return FourWSEnv(**kw)
    return RLlibFourWSVectorEnv(int(num_envs), env_infos=env_infos, torch_threads=threads, **kw)


def _callbacks_class() -> type:
    from ray.rllib.callbacks.callbacks import RLlibCallback

    class FourWSCallbacks(RLlibCallback):
        """Logs each runner's :class:`FourWSStats` as sums under ``env_runners/fourws``."""

        def on_sample_end(self, *, env_runner: Any = None, metrics_logger: Any = None,
                          samples: Any = None, **kwargs: Any) -> None:
            env = getattr(getattr(env_runner, "env", None), "unwrapped", None)
            stats = getattr(env, "stats", None)
            if stats is None or metrics_logger is None:
                return
            for k, val in stats.pop().items():
                metrics_logger.log_value(("fourws", k), val, reduce="sum")

    return FourWSCallbacks


def fourws_metrics(result: Mapping[str, Any]) -> dict[str, float]:
    """Envelope metrics of one training iteration (all cars of all runners).

    ``time_outside``: share of steps outside S_c; ``tracking_error``: mean
    ``min(((r - r_ref) / r_max)^2, 1)``; ``sideslip``: mean ``min((beta / 5 deg)^2, 1)``;
    ``spin_rate``: spin-outs per full episode length of driving (600 steps of the default
    curriculum; unlike spin-outs per ended episode, not biased early in training, when the
    only episodes that have ended are the ones that spun out); ``score = 1 - time_outside -
    tracking_error - spin_rate`` (higher is better; comparable across reward weights, unlike
    the return).
    """
    s = result.get("env_runners", {}).get("fourws", {})
    steps = float(s.get("steps", 0.0))
    if steps <= 0:
        return {}
    driven = float(s.get("episode_lengths", 0.0))
    out = {
        "time_outside": float(s.get("outside_steps", 0.0)) / steps,
        "tracking_error": float(s.get("tracking_sum", 0.0)) / steps,
        "sideslip": float(s.get("sideslip_sum", 0.0)) / steps,
        "spin_rate": float(s.get("spin_outs", 0.0)) / driven if driven > 0 else 0.0,
        "episodes": float(s.get("episodes", 0.0)),
    }
    out["score"] = 1.0 - out["time_outside"] - out["tracking_error"] - out["spin_rate"]
    return out


# ---------------------------------------------------------------------------------------------
# RLlib config, Ray
# ---------------------------------------------------------------------------------------------
def build_algo_config(cfg: RLlibTrainConfig) -> Any:
    """The RLlib ``AlgorithmConfig`` (PPOConfig / SACConfig) of ``cfg``."""
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(RLLIB_ENV_NAME, make_rllib_env)
    # torch_threads applies to remote runners; with none, the env lives in the driver, whose
    # threads learner_torch_threads sets
    threads = cfg.torch_threads if cfg.num_env_runners > 0 else 0
    env_config = {**cfg.env_kwargs, "env_infos": cfg.env_infos, "torch_threads": threads}
    runner_kw: dict[str, Any] = {
        "num_env_runners": cfg.num_env_runners,
        "num_envs_per_env_runner": cfg.num_envs_per_env_runner,
        "num_cpus_per_env_runner": cfg.num_cpus_per_env_runner,
        "rollout_fragment_length": cfg.rollout_fragment_length,
        "gym_env_vectorize_mode": "vector_entry_point",
    }
    if cfg.obs_normalization:
        runner_kw["env_to_module_connector"] = _mean_std_filter
    algo_kwargs = dict(cfg.algo_kwargs)
    conf = (
        _algo_config_class(cfg.algo)()
        .environment(RLLIB_ENV_NAME, env_config=env_config)
        .env_runners(**runner_kw)
        .learners(num_learners=cfg.num_learners, num_gpus_per_learner=cfg.num_gpus_per_learner)
        .resources(num_cpus_for_main_process=cfg.num_cpus_for_main_process)
        .training(**algo_kwargs)
        .rl_module(model_config=DefaultModelConfig(**cfg.resolved_model()))
        .callbacks(_callbacks_class())
        .debugging(seed=cfg.seed)
    )
    return conf


def _mean_std_filter(env: Any = None, spaces: Any = None, device: Any = None) -> Any:
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    return MeanStdFilter()


def init_ray(address: str | None = None, num_cpus: int | None = None,
             ship_code: bool | None = None) -> None:
    """Connect to ``address`` (a cluster started with ``ray start --head``) or start a local
    Ray instance (``num_cpus``: its CPU count, default all). Idempotent.

    ``ship_code`` (default: when joining a cluster) uploads this checkout's ``agents`` and
    ``fourws_gym`` packages to the cluster's workers (``runtime_env.py_modules``); the
    workers still need the dependencies (``pip install "fourws-gym[ray]"`` on every node).
    """
    import ray

    if ray.is_initialized():
        return
    # the env creator, env class and callbacks of this module travel by value, so env
    # runners need only fourws_gym installed, not this checkout
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
    if address:
        if ship_code is None or ship_code:
            import fourws_gym

            root = Path(__file__).resolve().parents[1]  # the agents package
            kw["runtime_env"] = {"py_modules": [str(root), str(Path(fourws_gym.__file__).parent)]}
        ray.init(address=address, **kw)
    else:
        # "local": a new instance even where `ray start` left a cluster to join
        ray.init(address="local", num_cpus=num_cpus, **kw)


def make_run_dir(cfg: RLlibTrainConfig, root: str | Path = "runs") -> Path:
    """A new ``root/<env>__rllib-<algo>__<seed>__<time>/`` (:func:`agents.common.rundir.new_run_dir`)."""
    return new_run_dir(Path(root), cfg.env_id, f"rllib-{cfg.algo}", cfg.seed)


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete RLlib checkpoint of a run (``checkpoints/final`` or the highest
    ``checkpoints/iter_NNNNNN``), or None."""
    root = Path(run_dir) / "checkpoints"
    if (root / "final" / ITER_FILE).exists():
        return root / "final"
    done = sorted(d for d in root.glob("iter_*") if (d / ITER_FILE).exists())
    return done[-1] if done else None


# ---------------------------------------------------------------------------------------------
# training loop
# ---------------------------------------------------------------------------------------------
PROGRESS_COLUMNS = (
    "iteration", "time_total_s", "time_this_iter_s", "env_steps", "env_steps_this_iter",
    "env_steps_per_s", "sample_time_s", "learn_time_s", "episode_return_mean",
    "episode_len_mean", "episodes", "time_outside", "tracking_error", "sideslip", "spin_rate",
    "score", "policy_loss", "vf_loss", "entropy", "mean_kl_loss", "qf_loss", "alpha_value",
)


def progress_row(result: Mapping[str, Any]) -> dict[str, Any]:
    """The progress.csv row of one ``algo.train()`` result."""
    er = result.get("env_runners", {})
    timers = result.get("timers", {})
    learner = result.get("learners", {}).get("default_policy", {})
    steps_iter = er.get("num_env_steps_sampled", math.nan)
    sample_t = timers.get("env_runner_sampling_timer", math.nan)
    row: dict[str, Any] = {
        "iteration": result.get("training_iteration"),
        "time_total_s": result.get("time_total_s"),
        "time_this_iter_s": result.get("time_this_iter_s"),
        "env_steps": result.get("num_env_steps_sampled_lifetime",
                                er.get("num_env_steps_sampled_lifetime")),
        "env_steps_this_iter": steps_iter,
        "env_steps_per_s": steps_iter / sample_t if sample_t and sample_t > 0 else math.nan,
        "sample_time_s": sample_t,
        "learn_time_s": timers.get("learner_update_timer", math.nan),
        "episode_return_mean": er.get("episode_return_mean", math.nan),
        "episode_len_mean": er.get("episode_len_mean", math.nan),
    }
    row.update(fourws_metrics(result))
    for k in ("policy_loss", "vf_loss", "entropy", "mean_kl_loss", "qf_loss", "alpha_value"):
        row[k] = learner.get(k, math.nan)
    return {k: _scalar(row.get(k, math.nan)) for k in PROGRESS_COLUMNS}


def _scalar(v: Any) -> Any:
    try:
        return float(v) if not isinstance(v, int) else v
    except (TypeError, ValueError):
        return math.nan


def _env_steps(result: Mapping[str, Any]) -> int:
    v = result.get("num_env_steps_sampled_lifetime")
    if v is None:
        v = result.get("env_runners", {}).get("num_env_steps_sampled_lifetime", 0)
    return int(v)


ITER_FILE = "fourws_iteration.json"


def save_checkpoint(algo: Any, path: Path, iteration: int, env_steps: int) -> Path:
    """``algo.save_to_path`` into ``path`` (replaced if it exists), written into a temporary
    directory and renamed into place; ``fourws_iteration.json`` (written last) marks it
    complete with the iteration and env steps it holds."""
    tmp = path.with_name(f".{path.name}.tmp")
    for d in (tmp, path):
        if d.exists():
            shutil.rmtree(d)
    path.parent.mkdir(parents=True, exist_ok=True)
    algo.save_to_path(str(tmp.resolve()))
    (tmp / ITER_FILE).write_text(json.dumps({"iteration": iteration, "env_steps": env_steps}))
    os.replace(tmp, path)
    return path


def _rewind_progress(run_dir: Path, iteration: int) -> list[dict[str, Any]]:
    """The progress rows up to ``iteration`` (rows a killed run wrote after its last
    checkpoint are dropped: the resumed run redoes those iterations)."""
    path = run_dir / "progress.csv"
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return [r for r in csv.DictReader(fh) if r.get("iteration") and int(float(r["iteration"])) <= iteration]


def train(cfg: RLlibTrainConfig, run_dir: Path, log: Any = print, resume: bool = False) -> dict[str, Any]:
    """Train until ``total_timesteps`` / ``stop_iters``; Ray must be initialized.

    :param resume: continue from the run's newest checkpoint (:func:`latest_checkpoint`):
        the algorithm's state (weights, optimizer, connectors' statistics, counters) is
        restored with ``Algorithm.restore_from_path`` and ``progress.csv`` keeps the rows up
        to it; RLlib's sampling is not bit-for-bit reproducible, so the resumed run continues
        the same training, not the identical one
    :return: ``{"checkpoint": final checkpoint dir, "policy": policy.pt or None,
        "last": the last progress row}``
    """
    run_dir = Path(run_dir)
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(cfg.as_dict(), sort_keys=False))
    algo = build_algo_config(cfg).build_algo()
    if cfg.learner_torch_threads > 0:
        import torch

        torch.set_num_threads(cfg.learner_torch_threads)
    ckpt_dir = run_dir / "checkpoints"
    kept = sorted(d for d in ckpt_dir.glob("iter_*") if (d / ITER_FILE).exists())
    rows: list[dict[str, Any]] = []
    it = env_steps = 0
    start = latest_checkpoint(run_dir) if resume else None
    if start is not None:
        algo.restore_from_path(str(start.resolve()))
        mark = json.loads((start / ITER_FILE).read_text())
        it, env_steps = int(mark["iteration"]), int(mark["env_steps"])
        rows = _rewind_progress(run_dir, it)
        log(f"resuming {run_dir} from {start.name} (iteration {it}, {env_steps} env steps)")
    elif resume:
        log(f"{run_dir}: no checkpoint yet; starting over in the same directory")
    last: dict[str, Any] = rows[-1] if rows else {}
    final = ckpt_dir / "final"
    try:
        if start is None or start.name != "final":
            with open(run_dir / "progress.csv", "w", newline="", encoding="utf-8") as f:
                writer = csv.DictWriter(f, fieldnames=list(PROGRESS_COLUMNS))
                writer.writeheader()
                writer.writerows(rows)
                f.flush()
                while True:
                    result = algo.train()
                    it += 1
                    env_steps = _env_steps(result)
                    last = progress_row(result)
                    last["iteration"] = it
                    writer.writerow(last)
                    f.flush()
                    log(
                        f"iter {it:4d}  steps {int(last['env_steps']):>10d}  "
                        f"{last['env_steps_per_s']:9.0f} steps/s  "
                        f"return {last['episode_return_mean']:8.2f}  "
                        f"outside {last['time_outside']:.3f}  score {last['score']:.3f}"
                    )
                    done = (cfg.stop_iters and it >= cfg.stop_iters) or (
                        cfg.total_timesteps and env_steps >= cfg.total_timesteps
                    )
                    if done:
                        break
                    if cfg.checkpoint_interval and it % cfg.checkpoint_interval == 0:
                        kept.append(save_checkpoint(algo, ckpt_dir / f"iter_{it:06d}", it, env_steps))
                        while len(kept) > cfg.keep_checkpoints:
                            shutil.rmtree(kept.pop(0), ignore_errors=True)
            final = save_checkpoint(algo, final, it, env_steps)
    finally:
        algo.stop()
    policy = None
    if cfg.export_policy:
        from agents.ray.policy import export_policy

        policy = export_policy(final, run_dir / "policy.pt")
    log(f"final checkpoint: {final}")
    if policy is not None:
        log(f"exported policy:  {policy}")
    return {"checkpoint": final, "policy": policy, "last": last}


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_config(p, required=False, what="RLlib config YAML (configs/train/rllib_*.yaml)")
    p.add_argument("--resume", type=Path, metavar="RUN",
                   help="run directory to continue from its newest RLlib checkpoint")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (HOST:PORT or 'auto'); default: start a local Ray")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="CPUs of the local Ray instance (ignored with --address)")
    p.add_argument("--stop-iters", type=int, default=None, help="override stop_iters")
    p.add_argument("--total-timesteps", type=int, default=None, help="override total_timesteps")
    p.add_argument("--num-env-runners", type=int, default=None, help="override num_env_runners")
    p.add_argument("--num-envs-per-env-runner", type=int, default=None,
                   help="override num_envs_per_env_runner")
    p.add_argument("--seed", type=int, default=None, help="override seed")
    add_out(p, "runs", "parent folder of the run directory")
    p.add_argument("--no-ship-code", action="store_true",
                   help="with --address: do not upload agents/ and fourws_gym/ to the cluster")
    return p


def config_with_overrides(args: argparse.Namespace, path: Path) -> RLlibTrainConfig:
    """The config file with the command-line overrides applied, validated."""
    data = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping at the top level, got {data!r}")
    over: dict[str, Any] = {}
    for key in ("stop_iters", "total_timesteps", "num_env_runners", "num_envs_per_env_runner",
                "seed"):
        v = getattr(args, key)
        if v is not None:
            over[key] = v
    if args.stop_iters is not None and args.total_timesteps is None:
        over["total_timesteps"] = 0  # --stop-iters alone decides the end
    return config_from_dict(merge(data, over), str(path))


def run(args: argparse.Namespace) -> int:
    if args.resume is not None:
        if args.config is not None:
            raise ValueError("--resume takes the run directory's own config; drop --config")
        run_dir = Path(args.resume)
        if not (run_dir / "config.yaml").exists():
            raise ValueError(f"{run_dir}: not a run directory (no config.yaml)")
        cfg = config_with_overrides(args, run_dir / "config.yaml")
    elif args.config is not None:
        cfg = config_with_overrides(args, args.config)
        run_dir = make_run_dir(cfg, args.out)
    else:
        raise ValueError("give --config CONFIG or --resume RUN_DIR")
    print(f"run dir: {run_dir}")
    init_ray(args.address, args.num_cpus, ship_code=not args.no_ship_code)
    import ray

    t0 = time.perf_counter()
    try:
        train(cfg, run_dir, resume=args.resume is not None)
    finally:
        ray.shutdown()
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws rllib") -> int:
    os.environ.setdefault("RAY_DEDUP_LOGS", "1")
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.ray.train"))
