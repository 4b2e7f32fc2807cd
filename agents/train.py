"""Train an agent on FourWS-v0: stable-baselines3 PPO or SAC, or evolution strategies for a
residual on AnalyticFourWS (``algo: es``, :mod:`agents.es`: the shipped agent's recipe).

    python -m agents.train --config configs/train/es_residual.yaml [--seed 1] [--total-timesteps N]
    python -m agents.train --config configs/train/ppo.yaml
    python -m agents.train --resume runs/FourWS-v0__ppo__0__20261212-183000

Read top to bottom: config (validated before anything runs) -> run directory -> env (the
run's env stack of :mod:`agents.envs`: FourWS-v0's native vector env in SAME_STEP autoreset
mode with the run's reward, the user's Gymnasium wrappers and, for a residual agent,
:class:`fourws_gym.wrappers.ResidualAction`; then SB3's generic VecEnv view, VecMonitor,
VecNormalize) -> model -> callbacks (checkpoints, validation, envelope-cost and tracking
logs) -> learn -> final model and learning curve. Validation and the evaluation of the
trained agent build the same env stack, so a wrapper changes what is trained and what is
measured alike.

Run directory ``runs/<env>__<algo>__<seed>__<time>/``: ``config.yaml`` (resolved), ``tb/``
(TensorBoard: rollout rewards, envelope cost, tracking error, validation), ``checkpoints/``
(model, VecNormalize stats, SAC replay buffer, every ``checkpoint_interval`` steps; the
latest one, ``checkpoints/last``, is what ``--resume`` continues from: PPO writes it at every
rollout end, SAC with each checkpoint), ``best/`` (best validation score), ``final/``,
``eval.csv`` and ``learning_curve.png``. Validation runs the deterministic policy on fixed
random-curriculum episodes (seeds 20_000 + k), never the benchmark's evaluation suite.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from agents.checkpoint import latest_checkpoint
from agents.envs import EntryPoint
from fourws_gym.config import check_range, from_dict, merge, read_yaml, to_dict

VALIDATION_SEED = 20_000


@dataclass(frozen=True)
class TrainConfig:
    """Training configuration (the YAML's keys; unknown keys are errors).

    :param env_id: only ``FourWS-v0`` (FourWSTrack-v0 trains through its own Gymnasium API)
    :param algo: ``ppo``, ``sac`` or ``es`` (:mod:`agents.es`; needs ``residual_scale`` > 0;
        ``n_envs`` is then unused: the population's batch is pairs x episodes)
    :param total_timesteps: environment steps in total
    :param n_envs: parallel sub-envs (one batched core)
    :param seed: run seed (env sub-env i: seed + i; the model's seed)
    :param torch_threads: torch CPU threads (1: several times faster for small MLPs on 2 cores)
    :param vec_normalize: normalize observations and rewards with VecNormalize
    :param checkpoint_interval: steps between numbered checkpoints
    :param resume_interval_s: wall-clock seconds between resume checkpoints (the newest two
        are kept; each holds the run's complete state, so ``--resume`` continues exactly)
    :param eval_interval: steps between validations
    :param eval_seeds: validation batches; batch s holds ``eval_episodes`` fixed episodes
    :param eval_episodes: episodes per validation batch
    :param symmetric: evaluate (and ship) the policy wrapped mirror-symmetric (needs
        FourWS-v0's own observation: no observation-changing wrapper)
    :param residual_scale: 0: the agent commands the actuators; > 0: it learns a residual on
        top of AnalyticFourWS, applied action = clip(analytic + residual_scale * action, -1, 1)
        (:class:`fourws_gym.wrappers.ResidualAction`)
    :param residual_gains: the base's AnalyticGains fields; a new residual run records the
        defaults of its day here, so that the agent keeps the base it was trained with
    :param policy: SB3 policy class name
    :param env_kwargs: FourWSEnv constructor arguments
    :param reward: a reward replacing the default (``entry_point: "module:Class"``,
        ``kwargs``); None: the default StabilityReward (weights in ``env_kwargs.reward_weights``)
    :param wrappers: Gymnasium wrappers applied to the training, validation and evaluation
        envs, in order (``entry_point``, ``kwargs``; single-env wrappers before vector ones)
    :param info_keys: info keys passed to SB3 per step (the callbacks need the defaults)
    :param algo_kwargs: SB3 constructor arguments of ``algo`` (their exact names); for ``es``
        the fields of :class:`agents.es.ESSettings`
    """

    env_id: str
    algo: Literal["ppo", "sac", "es"]
    total_timesteps: int
    n_envs: int
    seed: int
    torch_threads: int = 1
    vec_normalize: bool = True
    checkpoint_interval: int = 50_000
    resume_interval_s: float = 30.0
    eval_interval: int = 25_000
    eval_seeds: tuple[int, ...] = (0, 1)
    eval_episodes: int = 32
    symmetric: bool = True
    residual_scale: float = 0.0
    residual_gains: dict[str, float] | None = None
    policy: str = "MlpPolicy"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    reward: EntryPoint | None = None
    wrappers: tuple[EntryPoint, ...] = ()
    info_keys: tuple[str, ...] = ("cost", "yaw_rate", "yaw_rate_ref", "yaw_rate_max", "beta")
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_id != "FourWS-v0":
            raise ValueError(f"env_id={self.env_id!r} is not supported; valid: ['FourWS-v0']")
        if self.algo not in ("ppo", "sac", "es"):
            raise ValueError(f"algo={self.algo!r} is not valid; valid: ['ppo', 'sac', 'es']")
        if self.algo == "es" and self.residual_scale <= 0:
            raise ValueError("algo='es' trains a residual on AnalyticFourWS: set residual_scale > 0 (e.g. 0.5)")
        check_range("total_timesteps", self.total_timesteps, 1, 1.0e10)
        check_range("n_envs", self.n_envs, 1, 65536)
        check_range("seed", self.seed, 0, 2**31)
        check_range("torch_threads", self.torch_threads, 1, 256)
        check_range("checkpoint_interval", self.checkpoint_interval, 1, 1.0e10)
        check_range("resume_interval_s", self.resume_interval_s, 0.0, 1.0e6)
        check_range("eval_interval", self.eval_interval, 1, 1.0e10)
        check_range("eval_episodes", self.eval_episodes, 1, 4096)
        check_range("residual_scale", self.residual_scale, 0.0, 2.0)
        if self.policy not in ("MlpPolicy",):
            raise ValueError(f"policy={self.policy!r} is not valid; valid: ['MlpPolicy']")
        if isinstance(self.env_kwargs.get("scenario"), list):
            raise ValueError("env_kwargs.scenario: training takes one scenario, not a list")
        vehicles = self.env_kwargs.get("vehicle")
        if isinstance(vehicles, list):
            self._check_vehicle_list(vehicles)
        if "reward" in self.env_kwargs:
            raise ValueError("env_kwargs.reward: give a custom reward as the top-level `reward` key")

    def _check_vehicle_list(self, vehicles: list[Any]) -> None:
        """``env_kwargs.vehicle`` as a list: nominal vehicles cycled over the sub-envs (each
        loads; for ES every member's episode k drives the same vehicle, so ``episodes`` is a
        multiple of their number)."""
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
        if self.algo != "es" and self.n_envs < len(vehicles):
            raise ValueError(
                f"env_kwargs.vehicle lists {len(vehicles)} vehicles: n_envs={self.n_envs} must be at least that"
            )
        if self.algo == "es":
            from agents.es import settings

            es = settings(self.algo_kwargs)
            episodes = es.episodes
            if es.stats_episodes < len(vehicles):
                raise ValueError(
                    f"env_kwargs.vehicle lists {len(vehicles)} vehicles: algo_kwargs.stats_episodes="
                    f"{es.stats_episodes} must be at least that"
                )
            if episodes % len(vehicles):
                raise ValueError(
                    f"env_kwargs.vehicle lists {len(vehicles)} vehicles: algo_kwargs.episodes={episodes} must be "
                    f"a multiple of {len(vehicles)} (every member drives each vehicle on the same episodes)"
                )


def _algo_class(algo: str) -> Any:
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Load and fully validate a training config (before anything is trained).

    Checks: known keys, types and ranges (TrainConfig, :mod:`fourws_gym.config`),
    ``algo_kwargs`` names against the SB3 constructor, ``env_kwargs``, reward and wrappers by
    building the env stack once.

    :param path: the YAML file
    :param overrides: values replacing the file's (None values are ignored; nested dicts merge)
    """
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    data = merge(data, {k: v for k, v in (overrides or {}).items() if v is not None})
    cfg = from_dict(TrainConfig, data, str(path))
    _check_algo_kwargs(cfg, str(path))
    _check_env(cfg, str(path))
    return cfg


def _check_algo_kwargs(cfg: TrainConfig, where: str) -> None:
    """Every SB3 argument's name, type and range (:mod:`agents.sb3_args`), before anything
    is created."""
    if cfg.algo == "es":
        from agents.es import settings

        settings(cfg.algo_kwargs, f"{where}: algo_kwargs")
        return
    from agents.sb3_args import parse_algo_kwargs

    parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, where)


def algo_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """The SB3 constructor keyword arguments of the config (schedules and activation classes
    resolved)."""
    from agents.sb3_args import parse_algo_kwargs

    return parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, "config").to_sb3()


def _check_env(cfg: TrainConfig, where: str) -> None:
    from agents.envs import make_vec_env

    if "render_mode" in cfg.env_kwargs:
        raise ValueError(f"{where}: env_kwargs.render_mode is not allowed in training")
    veh = cfg.env_kwargs.get("vehicle")
    n = len(veh) if isinstance(veh, list) and veh else 1  # one sub-env per listed vehicle: each base is built
    try:
        env = make_vec_env(
            n, cfg.env_kwargs, cfg.wrappers, cfg.reward, cfg.residual_scale, residual_gains=cfg.residual_gains
        )
    except (TypeError, ValueError) as exc:
        what = "env_kwargs" if not (cfg.reward or cfg.wrappers) else "env_kwargs/reward/wrappers"
        raise ValueError(f"{where}: {what}: {exc}") from exc
    if cfg.symmetric:
        from fourws_gym.spec import FOURWS_OBS, FOURWS_OBS_INNOVATION

        shape = env.single_observation_space.shape
        if shape not in ((len(FOURWS_OBS),), (len(FOURWS_OBS_INNOVATION),)):
            raise ValueError(
                f"{where}: symmetric: true needs FourWS-v0's observation of {len(FOURWS_OBS)} components "
                f"({len(FOURWS_OBS_INNOVATION)} with observe_innovation); the wrappers make it {shape}: "
                "set symmetric: false"
            )
    env.close()


# ---- run directory ------------------------------------------------------------------------


def new_run_dir(cfg: TrainConfig, root: Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = root / f"{cfg.env_id}__{cfg.algo}__{cfg.seed}__{stamp}"
    k = 1
    while run.exists():
        run = root / f"{cfg.env_id}__{cfg.algo}__{cfg.seed}__{stamp}-{k}"
        k += 1
    (run / "checkpoints").mkdir(parents=True)
    return run


def write_config(cfg: TrainConfig, run: Path) -> None:
    d = to_dict(cfg)
    (run / "config.yaml").write_text(yaml.safe_dump(d, sort_keys=False))


def make_env(cfg: TrainConfig, num_envs: int, autoreset_mode: Any = None, **env_overrides: Any) -> Any:
    """The run's Gymnasium env stack (:func:`agents.envs.make_vec_env`) with ``num_envs``
    sub-envs; ``env_overrides`` replace ``env_kwargs`` entries (evaluation: vehicle,
    scenario lists)."""
    from gymnasium.vector import AutoresetMode

    from agents.envs import make_vec_env

    mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else autoreset_mode
    kwargs = {**cfg.env_kwargs, **env_overrides}
    return make_vec_env(
        num_envs, kwargs, cfg.wrappers, cfg.reward, cfg.residual_scale, mode, residual_gains=cfg.residual_gains
    )


def build_env(cfg: TrainConfig, seed_offset: int = 0) -> Any:
    """The training env: the run's env stack (SAME_STEP autoreset) as an SB3 VecEnv, with
    VecMonitor and (optionally) VecNormalize."""
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.sb3_vec_env import Sb3VecEnv

    venv = make_env(cfg, cfg.n_envs, AutoresetMode.SAME_STEP)
    env: Any = Sb3VecEnv(venv, seed=cfg.seed + seed_offset, info_keys=cfg.info_keys)
    env = VecMonitor(env)
    if cfg.vec_normalize:
        gamma = float(cfg.algo_kwargs.get("gamma", 0.99))
        env = VecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
    return env


# ---- checkpoints and callbacks ----------------------------------------------------------------


def save_model_dir(model: Any, env: Any, target: Path) -> None:
    """A loadable agent directory (model.zip, normalization.json; best/ and final/)."""
    from agents.checkpoint import save_checkpoint

    save_checkpoint(model, env, target, with_buffer=False)


def make_callbacks(cfg: TrainConfig, run: Path, env: Any, resumed: dict[str, Any] | None = None) -> Any:
    """The run's callbacks: checkpoints (resume and numbered), envelope logs, validation.

    Their state (when the next numbered checkpoint and validation are due, the best
    validation score) lives in one dict that every checkpoint saves and ``resumed`` restores.
    """
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from agents.checkpoint import save_checkpoint

    is_ppo = cfg.algo == "ppo"
    state: dict[str, Any] = {"next_numbered": cfg.checkpoint_interval, "next_eval": cfg.eval_interval, "best": None}
    if resumed:
        state.update(resumed)

    class Checkpoints(BaseCallback):
        """At the start of a rollout (between two updates): the resume checkpoint
        ``checkpoints/last_<steps>`` every ``resume_interval_s`` seconds (the newest two are
        kept) and a numbered ``checkpoints/step_<steps>`` every ``checkpoint_interval`` steps."""

        def __init__(self) -> None:
            super().__init__()
            self.last_save = time.monotonic()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            if n == 0:
                return
            root = run / "checkpoints"
            with_buffer = not is_ppo
            if n >= state["next_numbered"]:
                while state["next_numbered"] <= n:
                    state["next_numbered"] += cfg.checkpoint_interval
                save_checkpoint(
                    self.model, env, root / f"step_{n:012d}", with_buffer=with_buffer, callbacks=dict(state)
                )
            if time.monotonic() - self.last_save >= cfg.resume_interval_s:
                save_checkpoint(
                    self.model, env, root / f"last_{n:012d}", with_buffer=with_buffer, callbacks=dict(state), keep=2
                )
                self.last_save = time.monotonic()

    class EnvelopeLog(BaseCallback):
        """Mean envelope cost and normalized yaw tracking error of the training rollouts."""

        def __init__(self) -> None:
            super().__init__()
            self.cost = 0.0
            self.err = 0.0
            self.n = 0

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                self.cost += info["cost"]
                e = (info["yaw_rate"] - info["yaw_rate_ref"]) / info["yaw_rate_max"]
                self.err += e * e
                self.n += 1
            if not is_ppo and self.n >= 10_000:
                self._flush()
            return True

        def _on_rollout_end(self) -> None:
            if is_ppo:
                self._flush()

        def _flush(self) -> None:
            if self.n:
                self.logger.record("train_env/envelope_cost", self.cost / self.n)
                self.logger.record("train_env/yaw_tracking_rms_norm", float(np.sqrt(self.err / self.n)))
            self.cost = self.err = 0.0
            self.n = 0

    class Validation(BaseCallback):
        """Validate on fixed curriculum episodes every ``eval_interval`` steps; keep the best."""

        def _on_step(self) -> bool:
            if self.num_timesteps >= state["next_eval"]:
                while state["next_eval"] <= self.num_timesteps:
                    state["next_eval"] += cfg.eval_interval
                self._evaluate()
            return True

        def _evaluate(self) -> None:
            res = validate(self.model, env, cfg)
            for k, v in res.items():
                self.logger.record(f"validation/{k}", v)
            append_eval_row(run, self.num_timesteps, res)
            if state["best"] is None or res["mean_reward"] > state["best"]:
                state["best"] = res["mean_reward"]
                save_model_dir(self.model, env, run / "best")

    return CallbackList([Checkpoints(), EnvelopeLog(), Validation()])


def validate(model: Any, env: Any, cfg: TrainConfig) -> dict[str, float]:
    """The SB3 model (with the training env's normalization) on the validation episodes
    (:func:`validate_policy`)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policies import NormalizedPolicy

    norm = None
    if isinstance(env, VecNormalize):
        rms: Any = env.obs_rms  # a RunningMeanStd (a dict only for Dict observation spaces)
        norm = {"mean": rms.mean, "var": rms.var, "clip_obs": env.clip_obs, "epsilon": env.epsilon}
    return validate_policy(NormalizedPolicy(model, norm), cfg, symmetric=cfg.symmetric)


def validate_policy(policy: Any, cfg: TrainConfig, symmetric: bool = False) -> dict[str, float]:
    """Deterministic policy (SB3 ``predict`` on the env stack's observation) on the fixed
    validation episodes (random curriculum, seeds 20 000 + 1000 s + j), through the run's env
    stack; ``symmetric`` wraps it in :class:`~fourws_gym.mirror.MirrorSymmetricPolicy`."""
    from fourws_gym.evaluation import rollout
    from fourws_gym.mirror import MirrorSymmetricPolicy

    if symmetric:
        policy = MirrorSymmetricPolicy(policy)
    keys = [VALIDATION_SEED + 1000 * s + j for s in cfg.eval_seeds for j in range(cfg.eval_episodes)]
    venv = make_env(cfg, len(keys))
    roll = rollout(policy, venv, seed=keys)
    venv.close()
    return validation_metrics(roll)


def append_eval_row(run: Path, timesteps: int, res: dict[str, float]) -> None:
    """One validation's row in ``run/eval.csv`` (the header with the first row)."""
    path = run / "eval.csv"
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["timesteps", *res])
        if new:
            w.writeheader()
        w.writerow({"timesteps": timesteps, **res})


def validation_metrics(roll: Any) -> dict[str, float]:
    """Mean reward per step, time outside S_c, spin-out rate and yaw RMSE of a rollout."""
    mask = np.arange(roll.reward.shape[0])[:, None] <= roll.length[None, :]
    mask[0] = False
    err = roll.data["yaw_rate"] - roll.data["yaw_rate_ref"]
    return {
        "mean_reward": float(np.mean(roll.reward.sum(axis=0) / np.maximum(roll.length, 1))),
        "time_outside": float((roll.data["cost"] * mask).sum() / mask.sum()),
        "spin_rate": float(roll.terminated.mean()),
        "yaw_rmse": float(np.sqrt((err**2 * mask).sum() / mask.sum())),
    }


def plot_learning_curve(run: Path) -> Path | None:
    """learning_curve.png from eval.csv (validation reward and time outside S_c)."""
    path = run / "eval.csv"
    if not path.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return None
    t = [int(r["timesteps"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(t, [float(r["mean_reward"]) for r in rows], marker="o")
    ax[0].set_xlabel("timesteps")
    ax[0].set_ylabel("validation mean reward per step")
    ax[1].plot(t, [100 * float(r["time_outside"]) for r in rows], marker="o", color="C3")
    ax[1].set_xlabel("timesteps")
    ax[1].set_ylabel("validation time outside S_c [%]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(run.name, fontsize=9)
    fig.tight_layout()
    out = run / "learning_curve.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# ---- main -------------------------------------------------------------------------------


def train(
    cfg: TrainConfig, run: Path, resume_from: Path | None = None, progress_bar: bool = True,
    callbacks: list[Any] | None = None,
) -> Path:
    """Train (or continue) into ``run``; returns the final model directory.

    :param cfg: the validated config
    :param run: the run directory (holds config.yaml)
    :param resume_from: a checkpoint directory to continue from exactly (model, optimizer,
        normalization, env and RNG states: the run ends as if never stopped)
    :param progress_bar: show SB3's progress bar
    :param callbacks: extra SB3 callbacks, run after the run's own
    """
    import torch

    from agents.checkpoint import load_checkpoint

    torch.set_num_threads(cfg.torch_threads)
    if cfg.algo == "es":
        from agents.es import train_es

        return train_es(cfg, run, resume=resume_from is not None, progress_bar=progress_bar)
    cls = _algo_class(cfg.algo)
    env = build_env(cfg)
    resumed = None
    if resume_from is not None:
        model, env, ck = load_checkpoint(resume_from, cls, env, tensorboard_log=str(run / "tb"))
        resumed = ck.get("callbacks") or None
        _rewind_records(run, int(model.num_timesteps))
        if not ck.get("exact", True):
            print("warning: a wrapper's state could not be saved: the resumed run may differ", flush=True)
        print(f"resuming {run} from {resume_from.name} at {int(model.num_timesteps)} timesteps", flush=True)
    else:
        model = cls(
            cfg.policy, env, seed=cfg.seed, tensorboard_log=str(run / "tb"), verbose=0, device="cpu",
            **algo_kwargs(cfg),
        )
    remaining = cfg.total_timesteps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=[make_callbacks(cfg, run, env, resumed), *(callbacks or [])],
            reset_num_timesteps=resume_from is None,
            progress_bar=progress_bar,
            tb_log_name=cfg.algo,
        )
    final = run / "final"
    save_model_dir(model, env, final)
    shutil.copy(run / "config.yaml", final / "config.yaml")
    if (run / "best").exists():
        shutil.copy(run / "config.yaml", run / "best" / "config.yaml")
    plot_learning_curve(run)
    core = env.unwrapped if hasattr(env, "unwrapped") else None
    episodes = _episode_counters(env)
    (run / "done.json").write_text(json.dumps({
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "episodes_started": episodes,
    }))
    del core
    env.close()
    return final


def _rewind_records(run: Path, num_timesteps: int) -> None:
    """Before a resume: drop what the killed process recorded after the checkpoint (the
    resumed run redoes it identically): eval.csv rows past it and a newer best/."""
    path = run / "eval.csv"
    if path.exists():
        with path.open() as fh:
            rows = list(csv.DictReader(fh))
        if rows:
            keep = [r for r in rows if int(r["timesteps"]) <= num_timesteps]
            with path.open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(keep)
    best = run / "best" / "state.json"
    if best.exists() and int(json.loads(best.read_text())["num_timesteps"]) > num_timesteps:
        shutil.rmtree(run / "best")


def _episode_counters(env: Any) -> list[int] | None:
    """Per sub-env, how many episodes the training env has started (from its state)."""
    from agents.checkpoint import env_state

    for st in env_state(env)[0]:
        if isinstance(st, dict) and "core" in st:
            return [int(e) for e in st["core"]["episode"]]
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, help="training config YAML")
    ap.add_argument("--resume", type=Path, help="run directory to continue from its last checkpoint")
    ap.add_argument("--seed", type=int, help="override the config's seed")
    ap.add_argument("--total-timesteps", type=int, help="override the config's total_timesteps")
    ap.add_argument("--torch-threads", type=int, help="override the config's torch_threads")
    ap.add_argument("--runs-dir", type=Path, default=Path("runs"))
    ap.add_argument("--no-progress-bar", action="store_true")
    args = ap.parse_args(argv)
    overrides = {"seed": args.seed, "total_timesteps": args.total_timesteps, "torch_threads": args.torch_threads}
    try:
        if args.resume is not None:
            if args.config is not None:
                raise ValueError("--resume takes the run directory's own config; drop --config")
            run = args.resume
            if not (run / "config.yaml").exists():
                raise ValueError(f"{run}: not a run directory (no config.yaml)")
            cfg = load_config(run / "config.yaml", overrides)
            if cfg.algo == "es":
                ckpt = run if (run / "checkpoints" / "es_state.npz").exists() else None
            else:
                ckpt = latest_checkpoint(run)
            if ckpt is not None and cfg.algo != "es":
                from agents.checkpoint import _verify

                _verify(ckpt)
            if ckpt is None:
                print(f"{run}: no checkpoint yet; starting over in the same directory", flush=True)
        elif args.config is not None:
            cfg = load_config(args.config, overrides)
            if cfg.residual_scale > 0 and cfg.residual_gains is None:
                import dataclasses

                from fourws_gym.controllers import AnalyticGains

                cfg = dataclasses.replace(cfg, residual_gains=to_dict(AnalyticGains()))
            run = new_run_dir(cfg, args.runs_dir)
            write_config(cfg, run)
            ckpt = None
        else:
            raise ValueError("give --config CONFIG or --resume RUN_DIR")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    os.environ.setdefault("OMP_NUM_THREADS", str(cfg.torch_threads))
    session = SessionRecord(run, argv if argv is not None else sys.argv[1:])
    final = train(cfg, run, ckpt, progress_bar=not args.no_progress_bar)
    session.close()
    t0 = session.t0
    print(f"done in {time.time() - t0:.0f} s: {final}", flush=True)
    return 0


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("fourws-gym", "numpy", "numba", "gymnasium", "torch", "stable-baselines3"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


class SessionRecord:
    """This process's entry in ``run/meta.json`` (one entry per session: the first run and each
    resume): command, start time, wall-clock, versions, machine and whether it ended.

    The entry is written when the session starts and its wall-clock is brought up to date every
    ``heartbeat_s`` seconds by a daemon thread (atomic replace), so a session killed with
    SIGKILL keeps its record, with ``"ended": false`` and its wall-clock to within
    ``heartbeat_s``.

    :param run: the run directory
    :param argv: the command-line arguments of this session
    :param heartbeat_s: seconds between updates of the wall-clock [s]
    """

    def __init__(self, run: Path, argv: list[str], heartbeat_s: float = 30.0) -> None:
        import platform
        import threading

        self.run, self.t0 = run, time.time()
        self.path = run / "meta.json"
        meta = json.loads(self.path.read_text()) if self.path.exists() else {"sessions": []}
        self.index = len(meta["sessions"])
        meta["sessions"].append({
            "command": " ".join(["python -m agents.train", *argv]),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "wall_clock_s": 0.0,
            "ended": False,
            "versions": versions(),
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        })
        self._lock = threading.Lock()
        self._write(meta)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, args=(heartbeat_s,), daemon=True)
        self._thread.start()

    def _write(self, meta: dict[str, Any]) -> None:
        meta["wall_clock_s"] = round(sum(s["wall_clock_s"] for s in meta["sessions"]), 1)
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, self.path)

    def _update(self, ended: bool) -> None:
        with self._lock:
            meta = json.loads(self.path.read_text())
            entry = meta["sessions"][self.index]
            entry["wall_clock_s"] = round(time.time() - self.t0, 1)
            entry["ended"] = ended
            self._write(meta)

    def _beat(self, heartbeat_s: float) -> None:
        while not self._stop.wait(heartbeat_s):
            self._update(ended=False)

    def close(self) -> None:
        """Stop the heartbeat and record the session as ended."""
        self._stop.set()
        self._thread.join()
        self._update(ended=True)

if __name__ == "__main__":
    sys.exit(main())
