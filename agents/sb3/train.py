"""The stable-baselines3 backend (``algo: ppo`` / ``sac``): env, model, callbacks, learn.

Read top to bottom: the run's env stack (:mod:`agents.common.validation`: FourWS-v0's native
vector env in SAME_STEP autoreset mode with the run's reward, the user's Gymnasium wrappers
and, for a residual agent, :class:`fourws_gym.wrappers.ResidualAction`) as an SB3 VecEnv
(:class:`agents.sb3.vec_env.Sb3VecEnv`), VecMonitor, VecNormalize -> model -> callbacks
(checkpoints, validation, envelope-cost and tracking logs) -> learn -> final model and
learning curve.

In the run directory (:mod:`agents.common.rundir`): ``tb/`` (TensorBoard: rollout rewards,
envelope cost, tracking error, validation), ``checkpoints/`` (model, VecNormalize stats, SAC
replay buffer, every ``checkpoint_interval`` steps; the newest resume checkpoint
``checkpoints/last_*`` is what ``--resume`` continues from: PPO writes it at every rollout
end, SAC with each checkpoint), ``best/`` (the best validation objective), ``final/``.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.config import SB3Config
from agents.common.objective import is_better
from agents.common.rundir import append_eval_row, plot_learning_curve, rewind_records
from agents.common.validation import check_env, make_env, validate_policy
from agents.sb3.args import ON_POLICY, PPOLagrangianArgs, algo_class, parse_algo_kwargs
from agents.sb3.checkpoint import env_state, latest_checkpoint, load_checkpoint, save_checkpoint
from agents.sb3.policy import NormalizedPolicy
from agents.sb3.vec_env import Sb3VecEnv

__all__ = ["algo_kwargs", "build_env", "check_config", "latest_checkpoint", "train_sb3"]


def check_config(cfg: SB3Config, where: str) -> None:
    """The SB3 checks beyond the schema: every ``algo_kwargs`` name, type and range
    (:mod:`agents.sb3.args`), and a mirror-symmetric policy only on FourWS-v0's own
    observation."""
    parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, where)
    space = check_env(cfg, where)
    if cfg.symmetric:
        from fourws_gym.spec import FOURWS_OBS, FOURWS_OBS_INNOVATION

        if space.shape not in ((len(FOURWS_OBS),), (len(FOURWS_OBS_INNOVATION),)):
            raise ValueError(
                f"{where}: symmetric: true needs FourWS-v0's observation of {len(FOURWS_OBS)} components "
                f"({len(FOURWS_OBS_INNOVATION)} with observe_innovation); the wrappers make it {space.shape}: "
                "set symmetric: false"
            )


def algo_kwargs(cfg: SB3Config) -> dict[str, Any]:
    """The SB3 constructor keyword arguments of the config (schedules and activation classes
    resolved)."""
    return parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, "config").to_sb3()


def build_env(cfg: SB3Config, seed_offset: int = 0) -> Any:
    """The training env: the run's env stack (SAME_STEP autoreset) as an SB3 VecEnv, with
    VecMonitor and (optionally) VecNormalize."""
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = make_env(cfg, cfg.n_envs, AutoresetMode.SAME_STEP)
    env: Any = Sb3VecEnv(venv, seed=cfg.seed + seed_offset, info_keys=cfg.info_keys)
    args = parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, "config")
    if isinstance(args, PPOLagrangianArgs):
        from agents.sb3.lagrangian import CostPenalty

        env = CostPenalty(env, args.lambda_init)
    env = VecMonitor(env)
    if cfg.vec_normalize:
        gamma = float(cfg.algo_kwargs.get("gamma", 0.99))
        env = VecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
    return env


# ---- checkpoints and callbacks ----------------------------------------------------------------


def save_model_dir(model: Any, env: Any, target: Path) -> None:
    """A loadable agent directory (model.zip, normalization.json; best/ and final/)."""
    save_checkpoint(model, env, target, with_buffer=False)


def make_callbacks(cfg: SB3Config, run: Path, env: Any, resumed: dict[str, Any] | None = None) -> Any:
    """The run's callbacks: checkpoints (resume and numbered), envelope logs, validation.

    Their state (when the next numbered checkpoint and validation are due, the best
    validation score) lives in one dict that every checkpoint saves and ``resumed`` restores.
    """
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    is_ppo = cfg.algo in ON_POLICY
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
            if is_better(res, state["best"]):
                state["best"] = res["objective"]
                save_model_dir(self.model, env, run / "best")

    return CallbackList([Checkpoints(), EnvelopeLog(), Validation()])


def validate(model: Any, env: Any, cfg: SB3Config) -> dict[str, float]:
    """The SB3 model (with the training env's normalization) on the validation episodes."""
    return validate_policy(NormalizedPolicy.from_vec_normalize(model, env), cfg, symmetric=cfg.symmetric)


def train_sb3(
    cfg: SB3Config, run: Path, resume_from: Path | None = None, progress_bar: bool = True,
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

    torch.set_num_threads(cfg.torch_threads)
    cls = algo_class(cfg.algo)
    env = build_env(cfg)
    resumed = None
    if resume_from is not None:
        model, env, ck = load_checkpoint(resume_from, cls, env, tensorboard_log=str(run / "tb"))
        resumed = ck.get("callbacks") or None
        rewind_records(run, int(model.num_timesteps))
        if not ck.get("exact", True):
            print("warning: a wrapper's state could not be saved: the resumed run may differ", flush=True)
        print(f"resuming {run} from {resume_from.name} at {int(model.num_timesteps)} timesteps", flush=True)
    else:
        model = cls(
            cfg.policy, env, seed=cfg.seed, tensorboard_log=str(run / "tb"), verbose=0, device="cpu",
            **algo_kwargs(cfg),
        )
    remaining = cfg.total_timesteps - int(model.num_timesteps)
    extra = list(callbacks or [])
    args = parse_algo_kwargs(cfg.algo, cfg.algo_kwargs, cfg.n_envs, "config")
    if isinstance(args, PPOLagrangianArgs):
        from agents.sb3.lagrangian import CostPenalty, LagrangeUpdate

        penalty = _layer(env, CostPenalty)
        extra.insert(0, LagrangeUpdate(penalty, args.cost_limit, args.lambda_lr))
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=[make_callbacks(cfg, run, env, resumed), *extra],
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
    episodes = _episode_counters(env)
    (run / "done.json").write_text(json.dumps({
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "episodes_started": episodes,
    }))
    env.close()
    return final


def _layer(env: Any, cls: type) -> Any:
    """The first layer of type ``cls`` in an SB3 env's wrapper chain."""
    e = env
    while e is not None:
        if isinstance(e, cls):
            return e
        e = getattr(e, "venv", None)
    raise ValueError(f"the training env has no {cls.__name__} layer")


def _episode_counters(env: Any) -> list[int] | None:
    """Per sub-env, how many episodes the training env has started (from its state)."""
    for st in env_state(env)[0]:
        if isinstance(st, dict) and "core" in st:
            return [int(e) for e in st["core"]["episode"]]
    return None


