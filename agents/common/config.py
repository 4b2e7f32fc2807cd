"""Training configs: the schema of every backend's YAML and the loader with ``base:``.

A training config is a YAML file whose keys are the fields of :class:`SB3Config` (``algo:
ppo`` / ``sac``) or :class:`ESConfig` (``algo: es``): unknown keys, wrong types and
out-of-range values fail naming the file and the key (:mod:`fourws_gym.config`). A config
may start from another with ``base: other.yaml`` (a path relative to the file; the base's
keys first, then this file's, nested mappings merged key by key), so a variant lists only
what it changes. The backend's own arguments (``algo_kwargs``) are validated by the backend
(:func:`agents.train.load_config` checks everything before a run starts).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.common.objective import Objective
from fourws_gym.config import check_choice, check_range, from_dict, merge, read_yaml, to_dict

__all__ = [
    "ALGOS",
    "ESConfig",
    "EntryPoint",
    "SB3Config",
    "TrainConfig",
    "config_class",
    "config_dict",
    "parse_train_config",
    "read_config_file",
    "resolve",
]

SB3_ALGOS = ("ppo", "sac", "tqc", "ppo_lagrangian")  # the keys of agents.sb3.args.ALGORITHMS
ALGOS = (*SB3_ALGOS, "es")


def resolve(entry_point: str) -> Any:
    """Import ``"package.module:Name"``; ``ValueError`` naming it if that fails."""
    mod, _, name = entry_point.partition(":")
    try:
        obj: Any = importlib.import_module(mod)
        for part in name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"entry_point={entry_point!r} cannot be imported: {exc}") from exc
    return obj


@dataclass(frozen=True)
class EntryPoint:
    """A class or function named by import path, with keyword arguments.

    :param entry_point: ``"package.module:Name"``
    :param kwargs: keyword arguments of the call
    """

    entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if ":" not in self.entry_point:
            raise ValueError(f"entry_point={self.entry_point!r} must be 'package.module:Name'")

    def load(self) -> Any:
        """The named object (imported)."""
        return resolve(self.entry_point)


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """The keys every training config has (the YAML's keys; unknown keys are errors).

    :param env_id: only ``FourWS-v0`` (FourWSTrack-v0 trains through its own Gymnasium API)
    :param algo: ``ppo``, ``sac``, ``tqc``, ``ppo_lagrangian`` (:class:`SB3Config`) or ``es``
        (:class:`ESConfig`)
    :param total_timesteps: environment steps in total
    :param seed: run seed (sub-env i of the training env: seed + i; the model's seed)
    :param resume_interval_s: wall-clock seconds between resume checkpoints (each holds the
        run's complete state, so ``--resume`` continues exactly)
    :param eval_interval: env steps between validations
    :param eval_seeds: validation batches; batch s holds ``eval_episodes`` fixed episodes
        (random curriculum, seeds 20 000 + 1000 s + j: never training's nor the benchmark's)
    :param eval_episodes: episodes per validation batch
    :param objective: the weights of the training objective (:mod:`agents.common.objective`):
        the ES fitness and, for every backend, which validation is ``best/``
    :param residual_scale: 0: the agent commands the actuators; > 0: it learns a residual on
        top of AnalyticFourWS, applied action = clip(analytic + residual_scale * action, -1, 1)
        (:class:`fourws_gym.wrappers.ResidualAction`)
    :param residual_gains: the base's AnalyticGains fields; a new residual run records the
        defaults of its day here, so that the agent keeps the base it was trained with
    :param env_kwargs: FourWSEnv constructor arguments (``vehicle`` may be a list: nominal
        vehicles cycled over the sub-envs, each with its own residual base)
    :param reward: a reward replacing the default (``entry_point: "module:Class"``,
        ``kwargs``); None: the default StabilityReward (weights in ``env_kwargs.reward_weights``)
    :param wrappers: Gymnasium wrappers applied to the training, validation and evaluation
        envs, in order (``entry_point``, ``kwargs``; single-env wrappers before vector ones)
    :param algo_kwargs: the backend's arguments: SB3 constructor arguments (their exact names,
        :mod:`agents.sb3.args`) or the fields of :class:`agents.es.train.ESSettings`
    """

    env_id: str = "FourWS-v0"
    algo: str
    total_timesteps: int
    seed: int = 0
    resume_interval_s: float = 30.0
    eval_interval: int = 25_000
    eval_seeds: tuple[int, ...] = (0, 1)
    eval_episodes: int = 32
    objective: Objective = field(default_factory=Objective)
    residual_scale: float = 0.0
    residual_gains: dict[str, float] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    reward: EntryPoint | None = None
    wrappers: tuple[EntryPoint, ...] = ()
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_id != "FourWS-v0":
            raise ValueError(f"env_id={self.env_id!r} is not supported; valid: ['FourWS-v0']")
        check_choice("algo", self.algo, ALGOS)
        check_range("total_timesteps", self.total_timesteps, 1, 1.0e11)
        check_range("seed", self.seed, 0, 2**31)
        check_range("resume_interval_s", self.resume_interval_s, 0.0, 1.0e6)
        check_range("eval_interval", self.eval_interval, 1, 1.0e11)
        check_range("eval_episodes", self.eval_episodes, 1, 4096)
        if not self.eval_seeds:
            raise ValueError("eval_seeds=[] must list at least one validation batch")
        check_range("residual_scale", self.residual_scale, 0.0, 2.0)
        if isinstance(self.env_kwargs.get("scenario"), list):
            raise ValueError("env_kwargs.scenario: training takes one scenario, not a list")
        if "reward" in self.env_kwargs:
            raise ValueError("env_kwargs.reward: give a custom reward as the top-level `reward` key")
        vehicles = self.env_kwargs.get("vehicle")
        if isinstance(vehicles, list):
            self._check_vehicle_list(vehicles)

    @property
    def vehicles(self) -> list[Any]:
        """The nominal training vehicles (a list of one unless ``env_kwargs.vehicle`` lists several)."""
        v = self.env_kwargs.get("vehicle")
        if isinstance(v, list):
            return list(v)
        return [v if v is not None else ("4wdev" if self.env_kwargs.get("actuators") == "front_rear_yaw" else "sedan")]

    def _check_vehicle_list(self, vehicles: list[Any]) -> None:
        from fourws_gym.params import load_vehicle

        if not vehicles:
            raise ValueError("env_kwargs.vehicle is an empty list: give a vehicle or a list of them")
        for k, v in enumerate(vehicles):
            try:
                load_vehicle(v)
            except (ValueError, OSError, TypeError) as exc:
                raise ValueError(f"env_kwargs.vehicle[{k}]={v!r}: {exc}") from exc
        if self.eval_episodes * len(self.eval_seeds) < len(vehicles):
            raise ValueError(
                f"env_kwargs.vehicle lists {len(vehicles)} vehicles: eval_episodes x len(eval_seeds) = "
                f"{self.eval_episodes * len(self.eval_seeds)} validation episodes must be at least that"
            )


@dataclass(frozen=True, kw_only=True)
class SB3Config(TrainConfig):
    """A stable-baselines3 / sb3-contrib run (``algo: ppo``, ``sac``, ``tqc``, ``ppo_lagrangian``):
    :class:`TrainConfig`'s keys and

    :param n_envs: parallel sub-envs of the training env (one batched vector env)
    :param torch_threads: torch CPU threads (1: several times faster for small MLPs on 2 cores)
    :param vec_normalize: normalize observations and rewards with VecNormalize
    :param checkpoint_interval: env steps between numbered checkpoints
    :param symmetric: evaluate (and ship) the policy wrapped mirror-symmetric (needs
        FourWS-v0's own observation: no observation-changing wrapper)
    :param policy: SB3 policy class name
    :param info_keys: info keys passed to SB3 per step (the callbacks need the defaults)
    """

    n_envs: int
    torch_threads: int = 1
    vec_normalize: bool = True
    checkpoint_interval: int = 50_000
    symmetric: bool = True
    policy: str = "MlpPolicy"
    info_keys: tuple[str, ...] = ("cost", "yaw_rate", "yaw_rate_ref", "yaw_rate_max", "beta")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("algo", self.algo, SB3_ALGOS)
        check_range("n_envs", self.n_envs, 1, 65536)
        check_range("torch_threads", self.torch_threads, 1, 256)
        check_range("checkpoint_interval", self.checkpoint_interval, 1, 1.0e11)
        if self.policy not in ("MlpPolicy",):
            raise ValueError(f"policy={self.policy!r} is not valid; valid: ['MlpPolicy']")
        vehicles = self.env_kwargs.get("vehicle")
        if isinstance(vehicles, list) and self.n_envs < len(vehicles):
            raise ValueError(
                f"env_kwargs.vehicle lists {len(vehicles)} vehicles: n_envs={self.n_envs} must be at least that"
            )


@dataclass(frozen=True, kw_only=True)
class ESConfig(TrainConfig):
    """An evolution-strategies run of a residual on AnalyticFourWS (``algo: es``):
    :class:`TrainConfig`'s keys only (the batch is the population times ``algo_kwargs.episodes``
    sub-envs; the residual is mirror-symmetric by construction)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.algo != "es":
            raise ValueError(f"algo={self.algo!r}: an ESConfig has algo: es")
        if self.residual_scale <= 0:
            raise ValueError("algo='es' trains a residual on AnalyticFourWS: set residual_scale > 0 (e.g. 0.5)")


def config_class(algo: object) -> type[TrainConfig]:
    """The schema of a config with ``algo``."""
    check_choice("algo", algo, ALGOS)
    return ESConfig if algo == "es" else SB3Config


def parse_train_config(data: Any, where: str) -> TrainConfig:
    """The schema's instance of a mapping (strict; no backend checks: see
    :func:`agents.train.load_config`)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping at the top level")
    if "algo" not in data:
        raise ValueError(f"{where}: missing key(s) ['algo'] (one of {list(ALGOS)})")
    try:
        cls = config_class(data["algo"])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc
    return from_dict(cls, data, where)


def read_config_file(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A config file's mapping with its ``base:`` chain applied (bases first)."""
    path = Path(path)
    if path.resolve() in _seen:
        chain = " -> ".join(str(p) for p in (*_seen, path.resolve()))
        raise ValueError(f"{path}: base: chain loops ({chain})")
    data = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ValueError(f"{path}: base={base!r} must be the path of another config (relative to this file)")
    base_path = (path.parent / base) if not Path(base).is_absolute() else Path(base)
    if not base_path.exists():
        raise ValueError(f"{path}: base={base!r}: {base_path} does not exist")
    return merge(read_config_file(base_path, (*_seen, path.resolve())), data)


def config_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The resolved config as plain YAML-able data (what a run's ``config.yaml`` holds)."""
    return to_dict(cfg)
