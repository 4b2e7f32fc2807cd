"""Ray Tune sweep over FourWS-v0 reward weights and RLlib PPO / SAC hyperparameters.

    fourws sweep --config configs/train/rllib_sweep.yaml [--address auto]
        [--num-samples N] [--stop-iters N] [--num-cpus N] [--output-dir DIR]

Each trial is one :mod:`agents.ray.train` run (the same config validation, env runners and
metrics) built from ``base`` + ``overrides`` + the trial's sample of ``search_space``, whose
keys are dotted paths into the training config (``env_kwargs.reward_weights.tracking``,
``algo_kwargs.lr``, ``model.fcnet_hiddens``, ``seed``). Trials run in parallel as far as the
cluster's CPUs allow (each reserves its driver CPU plus its env runners, as RLlib's
``default_resource_request``), optionally under an ASHA scheduler.

The sweep YAML (:class:`SweepConfig`) is validated strictly before Ray starts, by the
project's one config loader (:mod:`fourws_gym.config`: unknown keys, types, ranges; ``1e5``
is a number): the base training config with the overrides and the low and high corners of
the search space must each be a valid training config, and their ``best_config.yaml`` a
valid SB3 one.

Trials are ranked by ``metric`` (default ``score`` = 1 - time_outside - tracking_error -
spin_rate from :func:`agents.ray.train.fourws_metrics`; comparable across reward weights,
unlike the episode return), averaged over each trial's last ``rank_last_n`` iterations.

The sweep directory ``<output_dir>/<name>/`` holds Tune's experiment (one directory per
trial, with its final RLlib checkpoint) and

* ``results.csv`` / ``results.md``: one row per trial, best first (sampled values, metric,
  envelope metrics, return, env steps, checkpoint),
* ``best_config.yaml``: the best trial as a stable-baselines3 training config
  (``fourws train --config .../best_config.yaml``; RLlib names mapped to SB3's),
* ``best_rllib_config.yaml``: the best trial as an RLlib training config
  (``fourws rllib --config .../best_rllib_config.yaml``),
* ``best_policy.pt``: the best trial's final policy, exported for the benchmark.
"""

from __future__ import annotations

import argparse
import copy
import csv
import datetime as _dt
import math
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from agents.common.cli import add_config, add_out, parser, run_main
from agents.ray.train import (
    PROGRESS_COLUMNS,
    RLlibTrainConfig,
    build_algo_config,
    config_from_dict,
    fourws_metrics,
    init_ray,
    progress_row,
    save_checkpoint,
)
from fourws_gym.config import build, check_choice, check_int, from_dict, is_real, merge, read_yaml, to_dict

__all__ = [
    "SB3_KEYS",
    "SB3Settings",
    "SweepConfig",
    "load_sweep_config",
    "main",
    "run_sweep",
    "sample_spec",
    "sweep_config_from_dict",
    "to_sb3_config",
]

# the SB3 training-config keys best_config.yaml has, in order (agents.train validates them
# strictly; the keys of its TrainConfig left out take their defaults there)
SB3_KEYS = (
    "env_id", "algo", "seed", "n_envs", "total_timesteps", "torch_threads", "vec_normalize",
    "checkpoint_interval", "eval_interval", "eval_seeds", "env_kwargs", "algo_kwargs",
)
REPO_ROOT = Path(__file__).resolve().parents[2]
SAMPLERS = ("uniform", "loguniform", "quniform", "randint", "choice", "grid")
SEARCH_ROOTS = ("env_kwargs", "algo_kwargs", "model", "seed")
RESULT_METRICS = ("score", "time_outside", "tracking_error", "sideslip", "spin_rate",
                  "episode_return_mean", "episode_len_mean", "env_steps", "iteration")
# what a trial reports to Tune every iteration: the progress.csv columns
TRIAL_METRICS = PROGRESS_COLUMNS


@dataclass(frozen=True)
class SB3Settings:
    """The SB3 run settings of ``best_config.yaml`` that the sweep does not decide (the
    ``sb3`` section; ranges as ``agents.train.TrainConfig``'s).

    :param n_envs: parallel sub-envs
    :param total_timesteps: environment steps in total
    :param torch_threads: torch CPU threads
    :param vec_normalize: normalize observations and rewards with VecNormalize
    :param checkpoint_interval: steps between numbered checkpoints
    :param eval_interval: steps between validations
    :param eval_seeds: validation batches
    """

    n_envs: int = 8
    total_timesteps: int = 300_000
    torch_threads: int = 1
    vec_normalize: bool = True
    checkpoint_interval: int = 50_000
    eval_interval: int = 25_000
    eval_seeds: tuple[int, ...] = (0, 1)

    def __post_init__(self) -> None:
        check_int("n_envs", self.n_envs, 1, 65_536)
        check_int("total_timesteps", self.total_timesteps, 1, 10**10)
        check_int("torch_threads", self.torch_threads, 1, 256)
        if not isinstance(self.vec_normalize, bool):
            raise ValueError(f"vec_normalize={self.vec_normalize!r} must be true or false")
        check_int("checkpoint_interval", self.checkpoint_interval, 1, 10**10)
        check_int("eval_interval", self.eval_interval, 1, 10**10)
        if not self.eval_seeds:
            raise ValueError("eval_seeds=() must name at least one validation batch")
        for i, s in enumerate(self.eval_seeds):
            check_int(f"eval_seeds[{i}]", s, 0, 2**31 - 1)


SB3_DEFAULTS: dict[str, Any] = to_dict(SB3Settings())


@dataclass(frozen=True)
class SweepConfig:
    """A sweep YAML (``configs/train/rllib_sweep.yaml``; keys are these field names).

    Built strictly by :func:`load_sweep_config` / :func:`sweep_config_from_dict` (through
    :func:`fourws_gym.config.from_dict`: unknown keys, wrong types, out-of-range values are
    errors). Validation reads the base training config and builds the training config of the
    search space's low and high corners (:func:`agents.ray.train.config_from_dict`, and
    the SB3 config of each), so a bad sweep fails before Ray starts.

    :param base: the RLlib training config every trial starts from (a path: as given, else
        relative to the repository root; :func:`load_sweep_config` also tries the sweep
        file's directory)
    :param search_space: dotted path into the training config (``algo_kwargs.lr``,
        ``env_kwargs.reward_weights.tracking``, ``model.fcnet_hiddens``, ``seed``) ->
        ``{sampler: [args]}`` (samplers: :data:`SAMPLERS`) or a fixed value
    :param overrides: training-config values set for every trial (nested mappings merge)
    :param num_samples: trials (grid samplers: repetitions of the grid)
    :param max_concurrent_trials: trials at once (0: as many as the cluster's CPUs allow)
    :param metric: the reported metric trials are ranked by (``score`` = 1 - time_outside -
        tracking_error - spin_rate)
    :param mode: ``max`` or ``min`` of ``metric``
    :param rank_last_n: rank by the mean of each trial's last this many iterations
    :param scheduler: ``fifo`` or ``asha`` (early-stops weak trials)
    :param grace_period: ASHA: iterations before a trial may be stopped
    :param output_dir: parent of the sweep directory
    :param name: sweep directory name (None: env, algorithm and time)
    :param sb3: SB3 run settings of ``best_config.yaml``
    """

    base: str
    search_space: dict[str, Any]
    overrides: dict[str, Any] = field(default_factory=dict)
    num_samples: int = 8
    max_concurrent_trials: int = 0
    metric: str = "score"
    mode: Literal["max", "min"] = "max"
    rank_last_n: int = 5
    scheduler: Literal["fifo", "asha"] = "fifo"
    grace_period: int = 5
    output_dir: str = "runs/sweeps"
    name: str | None = None
    sb3: SB3Settings = field(default_factory=SB3Settings)
    base_path: Path = field(init=False, repr=False, compare=False)
    """the resolved ``base`` file"""
    base_config: dict[str, Any] = field(init=False, repr=False, compare=False)
    """the base training config as read from ``base_path``"""

    def __post_init__(self) -> None:
        check_int("num_samples", self.num_samples, 1, 1_000_000)
        check_int("max_concurrent_trials", self.max_concurrent_trials, 0, 1_000_000)
        check_choice("metric", self.metric, TRIAL_METRICS)
        check_choice("mode", self.mode, ("max", "min"))
        check_int("rank_last_n", self.rank_last_n, 1, 1_000_000)
        check_choice("scheduler", self.scheduler, ("fifo", "asha"))
        check_int("grace_period", self.grace_period, 1, 1_000_000)
        if self.name is not None and (not self.name or "/" in self.name or self.name in (".", "..")):
            raise ValueError(f"name={self.name!r} must be a directory name (no '/')")
        for key in self.overrides:
            if not isinstance(key, str):
                raise ValueError(f"overrides: keys must be strings, got {key!r}")
        object.__setattr__(self, "overrides", copy.deepcopy(self.overrides))
        object.__setattr__(self, "search_space", copy.deepcopy(self.search_space))
        if not self.search_space:
            raise ValueError("search_space is empty")
        for key, spec in self.search_space.items():
            if not isinstance(key, str) or key.split(".")[0] not in SEARCH_ROOTS:
                raise ValueError(f"search_space.{key}: must start with one of {list(SEARCH_ROOTS)}")
            _check_spec(f"search_space.{key}", spec)
        path = _resolve_base(self.base, ())
        base = read_yaml(path)
        if not isinstance(base, Mapping):
            raise ValueError(f"base={self.base!r}: {path} is not a mapping of training-config keys")
        object.__setattr__(self, "base_path", path)
        object.__setattr__(self, "base_config", dict(base))
        # every corner of the space must give a valid training config and SB3 config
        for pick in ("low", "high"):
            params = {k: _corner(v, pick) for k, v in self.search_space.items()}
            where = f"{pick} corner of search_space"
            cfg = self.trial_config(params, where)
            _check_sb3_config(to_sb3_config(cfg, self.sb3)[0], f"{where}: best_config.yaml")

    def trial_dict(self, params: Mapping[str, Any]) -> dict[str, Any]:
        """The training-config mapping of one trial: base, overrides, then ``params``
        (dotted path -> value)."""
        d = merge(copy.deepcopy(self.base_config), self.overrides)
        for key, value in params.items():
            d = _with_path(d, key, value)
        return d

    def trial_config(self, params: Mapping[str, Any], where: str = "<trial>") -> RLlibTrainConfig:
        """The validated training config of one trial."""
        return config_from_dict(self.trial_dict(params), where)


def _resolve_base(base: str, roots: Sequence[Path]) -> Path:
    p = Path(base)
    for cand in (p, *(r / p for r in roots), REPO_ROOT / p):
        if cand.is_file():
            return cand
    raise ValueError(f"base={base!r}: no such file")


def _with_path(d: Mapping[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A copy of ``d`` with ``value`` at the dotted path ``a.b.c`` (replacing what is there;
    missing mappings on the way are created). ``d`` itself is not changed."""
    keys = dotted.split(".")

    def put(node: Mapping[str, Any] | None, i: int) -> dict[str, Any]:
        out = dict(node or {})
        k = keys[i]
        if i == len(keys) - 1:
            out[k] = copy.deepcopy(value)
            return out
        child = out.get(k)
        if child is not None and not isinstance(child, Mapping):
            raise ValueError(f"search_space.{dotted}: {'.'.join(keys[: i + 1])}={child!r} is not a "
                             f"mapping in the base config")
        out[k] = put(child, i + 1)
        return out

    return put(d, 0)


def _check_sb3_config(data: Mapping[str, Any], where: str) -> None:
    """The strict checks of the training config schema (:mod:`agents.common.config`: keys,
    types, ranges; no SB3 import: the algo_kwargs names and the env stack are checked when
    ``fourws train`` loads it)."""
    from agents.common.config import parse_train_config  # here, not at the top: trials pickle this module

    parse_train_config(dict(data), where)


def _check_spec(where: str, spec: Any) -> None:
    if not isinstance(spec, Mapping):
        return  # a fixed value
    if len(spec) != 1 or next(iter(spec)) not in SAMPLERS:
        raise ValueError(f"{where}: {dict(spec)!r} must be one of {{sampler: args}} with "
                         f"sampler in {list(SAMPLERS)}, or a plain value")
    kind, args = next(iter(spec.items()))
    if not isinstance(args, list) or not args:
        raise ValueError(f"{where}: {kind} needs a list of arguments")
    if kind in ("uniform", "loguniform", "randint") and len(args) != 2:
        raise ValueError(f"{where}: {kind} takes [low, high]")
    if kind == "quniform" and len(args) != 3:
        raise ValueError(f"{where}: quniform takes [low, high, q]")
    if kind in ("uniform", "loguniform", "quniform", "randint"):
        if not all(is_real(a) for a in args):
            raise ValueError(f"{where}: {kind} arguments must be numbers, got {args!r}")
        if kind == "randint" and not all(float(a).is_integer() for a in args):
            raise ValueError(f"{where}: randint arguments must be integers, got {args!r}")
        if not args[0] < args[1]:
            raise ValueError(f"{where}: {kind} needs low < high")
        if kind == "loguniform" and args[0] <= 0:
            raise ValueError(f"{where}: loguniform needs low > 0")


def _corner(spec: Any, pick: str) -> Any:
    if not isinstance(spec, Mapping):
        return spec
    kind, args = next(iter(spec.items()))
    if kind in ("choice", "grid"):
        return args[0] if pick == "low" else args[-1]
    if kind == "randint":
        return args[0] if pick == "low" else args[1] - 1
    return args[0] if pick == "low" else args[1]


def sample_spec(spec: Any) -> Any:
    """The Tune search-space object of one spec (a plain value stays as it is)."""
    from ray import tune

    if not isinstance(spec, Mapping):
        return spec
    kind, args = next(iter(spec.items()))
    if kind == "uniform":
        return tune.uniform(*args)
    if kind == "loguniform":
        return tune.loguniform(*args)
    if kind == "quniform":
        return tune.quniform(*args)
    if kind == "randint":
        return tune.randint(*args)
    if kind == "choice":
        return tune.choice(args)
    return tune.grid_search(args)


def sweep_config_from_dict(data: Mapping[str, Any], source: str = "<dict>",
                           root: str | Path | None = None) -> SweepConfig:
    """Validate and build a sweep config; every problem raises ``ValueError`` naming the key.

    :param data: the sweep's keys (:class:`SweepConfig`'s fields)
    :param source: origin for error messages (the file name)
    :param root: directory a relative ``base`` is also looked up in (the sweep file's)
    """
    if isinstance(data, Mapping) and isinstance(data.get("base"), str) and root is not None:
        try:
            data = {**data, "base": str(_resolve_base(data["base"], (Path(root),)))}
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
    return from_dict(SweepConfig, data, source)


def load_sweep_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> SweepConfig:
    """Read (:func:`fourws_gym.config.read_yaml`: ``1e5`` is a number) and validate a sweep
    YAML; ``overrides`` (nested mappings merge) replace the file's values."""
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping at the top level, got {data!r}")
    data = merge(data, overrides or {})
    return sweep_config_from_dict(data, str(path), path.resolve().parent)


# ---------------------------------------------------------------------------------------------
# SB3 mapping
# ---------------------------------------------------------------------------------------------
def _per_env_fragment(cfg: RLlibTrainConfig) -> int:
    if isinstance(cfg.rollout_fragment_length, int):
        return cfg.rollout_fragment_length
    batch = int(cfg.algo_kwargs.get("train_batch_size_per_learner", 4000))
    return max(1, batch // (max(1, cfg.num_env_runners) * cfg.num_envs_per_env_runner))


def to_sb3_config(cfg: RLlibTrainConfig, sb3: SB3Settings | Mapping[str, Any] | None = None
                  ) -> tuple[dict[str, Any], list[str]]:
    """The SB3 training config (``agents.train`` format) of an RLlib one, and notes on what
    did not map one to one.

    PPO: lr -> learning_rate, lambda_ -> gae_lambda, clip_param -> clip_range,
    entropy_coeff -> ent_coef, num_epochs -> n_epochs, minibatch_size -> batch_size, the
    per-env rollout fragment -> n_steps, vf_loss_coeff -> vf_coef, grad_clip ->
    max_grad_norm, gamma. SAC: actor_lr -> learning_rate, train_batch_size_per_learner ->
    batch_size, tau, gamma, replay capacity -> buffer_size,
    num_steps_sampled_before_learning_starts -> learning_starts, initial_alpha -> ent_coef
    ("auto_<alpha>"). model.fcnet_hiddens -> policy_kwargs.net_arch.
    """
    s = to_dict(build(SB3Settings, sb3, "sb3"))
    a = cfg.algo_kwargs
    notes: list[str] = []
    kw: dict[str, Any] = {}
    if cfg.algo == "ppo":
        n_steps = _per_env_fragment(cfg)
        kw["learning_rate"] = a.get("lr", 5.0e-5)
        kw["n_steps"] = n_steps
        mb = int(a.get("minibatch_size", 128))
        buffer = n_steps * int(s["n_envs"])
        if mb > buffer:
            # keep the number of minibatches per epoch of the RLlib run
            rl_batch = int(a.get("train_batch_size_per_learner", mb))
            n_mb = max(1, rl_batch // mb)
            new = max(2, buffer // n_mb)
            notes.append(f"batch_size: RLlib minibatch_size {mb} > SB3 rollout "
                         f"{n_steps} x {s['n_envs']} envs; {new} keeps its {n_mb} minibatches")
            mb = new
        kw["batch_size"] = mb
        kw["n_epochs"] = int(a.get("num_epochs", 1))
        kw["gamma"] = a.get("gamma", 0.99)
        kw["gae_lambda"] = a.get("lambda_", 1.0)
        kw["clip_range"] = a.get("clip_param", 0.3)
        kw["ent_coef"] = a.get("entropy_coeff", 0.0)
        if "vf_loss_coeff" in a:
            kw["vf_coef"] = a["vf_loss_coeff"]
        if a.get("grad_clip") is not None:
            kw["max_grad_norm"] = a["grad_clip"]
        if a.get("use_kl_loss", True):
            notes.append("use_kl_loss: SB3's PPO has no KL penalty (not carried over)")
        mapped = {"lr", "lambda_", "clip_param", "entropy_coeff", "num_epochs", "minibatch_size",
                  "gamma", "vf_loss_coeff", "grad_clip", "use_kl_loss",
                  "train_batch_size_per_learner"}
    else:
        kw["learning_rate"] = a.get("actor_lr", 3.0e-5)
        if "critic_lr" in a and a["critic_lr"] != kw["learning_rate"]:
            notes.append(f"critic_lr {a['critic_lr']}: SB3 has one learning_rate (actor_lr used)")
        rb = a.get("replay_buffer_config") or {}
        if "capacity" in rb:
            kw["buffer_size"] = int(rb["capacity"])
        if "num_steps_sampled_before_learning_starts" in a:
            kw["learning_starts"] = int(a["num_steps_sampled_before_learning_starts"])
        kw["batch_size"] = int(a.get("train_batch_size_per_learner", 256))
        kw["tau"] = a.get("tau", 5.0e-3)
        kw["gamma"] = a.get("gamma", 0.99)
        if "initial_alpha" in a:
            kw["ent_coef"] = f"auto_{float(a['initial_alpha'])}"
        mapped = {"actor_lr", "critic_lr", "replay_buffer_config", "tau", "gamma",
                  "num_steps_sampled_before_learning_starts", "train_batch_size_per_learner",
                  "initial_alpha"}
    rest = sorted(set(a) - mapped)
    if rest:
        notes.append(f"RLlib-only settings not carried over: {rest}")
    model = cfg.resolved_model()
    kw["policy_kwargs"] = {"net_arch": list(model["fcnet_hiddens"])}
    default_act = "tanh" if cfg.algo == "ppo" else "relu"
    if model.get("fcnet_activation") != default_act:
        notes.append(f"fcnet_activation {model.get('fcnet_activation')}: SB3 {cfg.algo.upper()}"
                     f" uses {default_act} unless policy_kwargs.activation_fn is set")
    if cfg.obs_normalization != bool(s["vec_normalize"]):
        notes.append(f"vec_normalize={s['vec_normalize']} (sb3 section) while the RLlib run "
                     f"had obs_normalization={cfg.obs_normalization}")
    out = {
        "env_id": cfg.env_id,
        "algo": cfg.algo,
        "seed": cfg.seed,
        "n_envs": int(s["n_envs"]),
        "total_timesteps": int(s["total_timesteps"]),
        "torch_threads": int(s["torch_threads"]),
        "vec_normalize": bool(s["vec_normalize"]),
        "checkpoint_interval": int(s["checkpoint_interval"]),
        "eval_interval": int(s["eval_interval"]),
        "eval_seeds": [int(x) for x in s["eval_seeds"]],
        "env_kwargs": copy.deepcopy(cfg.env_kwargs),
        "algo_kwargs": kw,
    }
    assert tuple(out) == SB3_KEYS
    return out, notes


def _floats(obj: Any) -> Any:
    """Python floats (not numpy scalars) everywhere, integral floats of int fields kept."""
    if isinstance(obj, Mapping):
        return {str(k): _floats(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_floats(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str):
        return obj.item()
    return obj


def write_yaml(path: Path, data: Mapping[str, Any], header: str = "") -> None:
    """YAML that PyYAML reads back identically (floats as ``1.0e-05``, never ``1e-05``)."""
    text = yaml.safe_dump(_floats(data), sort_keys=False, default_flow_style=None, width=100)
    path.write_text(header + text, encoding="utf-8")


# ---------------------------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------------------------
def _trial(params: dict[str, Any], sweep: SweepConfig) -> None:
    """One Tune trial: an agents.ray.train run reporting every iteration."""
    from ray import tune

    cfg = sweep.trial_config(params)
    algo = build_algo_config(cfg).build_algo()
    if cfg.learner_torch_threads > 0:
        import torch

        torch.set_num_threads(cfg.learner_torch_threads)
    try:
        it = 0
        while True:
            result = algo.train()
            it = int(result.get("training_iteration", it + 1))
            row = progress_row(result)
            row.update(fourws_metrics(result))
            metrics = {k: v for k, v in row.items() if isinstance(v, int | float)}
            done = (cfg.stop_iters and it >= cfg.stop_iters) or (
                cfg.total_timesteps and int(row["env_steps"]) >= cfg.total_timesteps
            )
            if done:
                with tempfile.TemporaryDirectory() as tmp:
                    save_checkpoint(algo, Path(tmp) / "checkpoint", it, int(row["env_steps"]))
                    tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(
                        str(Path(tmp) / "checkpoint")))
                break
            tune.report(metrics)
    finally:
        algo.stop()


def run_sweep(sweep: SweepConfig, name: str | None = None, log: Any = print) -> dict[str, Any]:
    """Run the sweep (Ray must be initialized) and write its tables and best configs."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    cls = build_algo_config(sweep.trial_config({})).algo_class
    resources = cls.default_resource_request(build_algo_config(sweep.trial_config({})))
    space = {k: sample_spec(v) for k, v in sweep.search_space.items()}
    name = name or sweep.name or (
        f"{sweep.base_config.get('env_id', 'FourWS-v0')}__rllib-{sweep.base_config.get('algo', 'ppo')}"
        f"-sweep__{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    )
    out_dir = Path(sweep.output_dir).resolve() / name
    out_dir.mkdir(parents=True, exist_ok=True)
    scheduler = None
    if sweep.scheduler == "asha":
        stop = int(sweep.trial_config({}).stop_iters) or 100
        scheduler = ASHAScheduler(time_attr="training_iteration", max_t=stop,
                                  grace_period=min(sweep.grace_period, stop))
    trainable = tune.with_resources(tune.with_parameters(_trial, sweep=sweep), resources)
    tuner = tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            metric=sweep.metric, mode=sweep.mode, num_samples=sweep.num_samples,
            max_concurrent_trials=sweep.max_concurrent_trials or None, scheduler=scheduler,
        ),
        run_config=tune.RunConfig(name="tune", storage_path=str(out_dir), verbose=1),
    )
    grid = tuner.fit()
    rows = []
    for i in range(len(grid)):
        res = grid[i]
        params = {k: (res.config or {}).get(k) for k in sweep.search_space}
        df = res.metrics_dataframe
        trial = str((res.metrics or {}).get("trial_id") or Path(res.path).name)
        row: dict[str, Any] = {"trial": trial, "status": "ERROR" if res.error else "OK"}
        row.update(params)
        last = res.metrics or {}
        for m in RESULT_METRICS:
            row[m] = last.get(m, math.nan)
        if df is not None and sweep.metric in df and len(df):
            row[f"rank_{sweep.metric}"] = float(df[sweep.metric].tail(sweep.rank_last_n).mean())
        else:
            row[f"rank_{sweep.metric}"] = math.nan
        row["checkpoint"] = res.checkpoint.path if res.checkpoint else ""
        rows.append((row, params))
    key = f"rank_{sweep.metric}"
    sign = -1.0 if sweep.mode == "max" else 1.0
    rows.sort(key=lambda rp: (math.isnan(rp[0][key]), sign * (0.0 if math.isnan(rp[0][key])
                                                                else rp[0][key])))
    _write_tables(out_dir, [r for r, _ in rows], sweep)
    ok = [(r, p) for r, p in rows if r["status"] == "OK" and not math.isnan(r[key])]
    if not ok:
        raise RuntimeError(f"no trial of {out_dir} reported {sweep.metric}")
    best_row, best_params = ok[0]
    best_cfg = sweep.trial_config(best_params)
    write_yaml(out_dir / "best_rllib_config.yaml", best_cfg.as_dict(),
               f"# best trial {best_row['trial']} of {out_dir.name}: "
               f"{key} = {best_row[key]:.4f}\n")
    sb3, notes = to_sb3_config(best_cfg, sweep.sb3)
    header = (
        f"# stable-baselines3 config of the best trial {best_row['trial']} of sweep "
        f"{out_dir.name}\n# ({key} = {best_row[key]:.4f}); fourws train --config "
        f"{out_dir / 'best_config.yaml'}\n"
        + "".join(f"# note: {n}\n" for n in notes)
    )
    write_yaml(out_dir / "best_config.yaml", sb3, header)
    policy = None
    if best_row["checkpoint"]:
        from agents.ray.policy import export_policy

        policy = export_policy(best_row["checkpoint"], out_dir / "best_policy.pt")
    log(f"sweep dir: {out_dir}")
    log(f"best trial: {best_row['trial']}  {key} = {best_row[key]:.4f}  params {best_params}")
    return {"dir": out_dir, "best": best_row, "best_params": best_params,
            "best_config": out_dir / "best_config.yaml", "best_policy": policy,
            "rows": [r for r, _ in rows]}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return str(int(v)) if v.is_integer() and abs(v) < 1e15 else f"{v:.4g}"
    return str(v)


def _write_tables(out_dir: Path, rows: list[dict[str, Any]], sweep: SweepConfig) -> None:
    cols = list(rows[0]) if rows else []
    with open(out_dir / "results.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    short = [c for c in cols if c != "checkpoint"]
    lines = [
        f"# Sweep {out_dir.name}",
        "",
        f"Base config `{sweep.base_path}`; ranked by `{sweep.metric}` ({sweep.mode}), mean of "
        f"the last {sweep.rank_last_n} iterations. score = 1 - time_outside - tracking_error "
        f"- spin_rate.",
        "",
        "| " + " | ".join(short) + " |",
        "|" + "|".join("---" for _ in short) + "|",
    ]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in short) + " |" for r in rows]
    (out_dir / "results.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_config(p, required=True, what="sweep YAML (configs/train/rllib_sweep.yaml)")
    p.add_argument("--address", default=None, help="Ray cluster (HOST:PORT or auto)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray instance")
    p.add_argument("--num-samples", type=int, default=None, help="override num_samples")
    p.add_argument("--stop-iters", type=int, default=None, help="iterations per trial")
    add_out(p, None, "override the config's output_dir")
    p.add_argument("--name", default=None, help="sweep directory name")
    return p


def run(args: argparse.Namespace) -> int:
    over: dict[str, Any] = {}
    if args.num_samples is not None:
        over["num_samples"] = args.num_samples
    if args.out is not None:
        over["output_dir"] = str(args.out)
    if args.stop_iters is not None:
        over["overrides"] = {"stop_iters": args.stop_iters, "total_timesteps": 0}
    sweep = load_sweep_config(args.config, over)
    import ray
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    init_ray(args.address, args.num_cpus)
    try:
        run_sweep(sweep, args.name)
    finally:
        ray.shutdown()
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws sweep") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.ray.sweep"))
