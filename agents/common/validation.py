"""A run's env stack and its validation: the same for every backend.

Validation runs the deterministic policy on fixed random-curriculum episodes (seeds
20 000 + 1000 s + j for the config's ``eval_seeds`` s and j < ``eval_episodes``), never the
training episodes nor the benchmark's maneuvers, through the run's env stack (so a wrapper
changes what is trained and what is measured alike), and scores it with the run's
:class:`~agents.common.objective.Objective`: ``best/`` is the validation with the highest
objective.
"""

from __future__ import annotations

from typing import Any

from agents.common.config import TrainConfig
from agents.common.envs import make_vec_env
from agents.common.objective import validation_metrics

__all__ = ["VALIDATION_SEED", "check_env", "make_env", "validate_policy", "validation_seeds"]

VALIDATION_SEED = 20_000


def make_env(cfg: TrainConfig, num_envs: int, autoreset_mode: Any = None, **env_overrides: Any) -> Any:
    """The run's Gymnasium env stack (:func:`agents.common.envs.make_vec_env`) with
    ``num_envs`` sub-envs (NEXT_STEP autoreset unless given); ``env_overrides`` replace
    ``env_kwargs`` entries (evaluation: vehicle, scenario lists)."""
    from gymnasium.vector import AutoresetMode

    mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else autoreset_mode
    kwargs = {**cfg.env_kwargs, **env_overrides}
    return make_vec_env(
        num_envs, kwargs, cfg.wrappers, cfg.reward, cfg.residual_scale, mode, residual_gains=cfg.residual_gains
    )


def check_env(cfg: TrainConfig, where: str) -> Any:
    """Build the run's env stack once (one sub-env per listed vehicle, so every residual base
    is built): a bad ``env_kwargs``, reward or wrapper fails here, naming the key. Returns the
    single observation space."""
    if "render_mode" in cfg.env_kwargs:
        raise ValueError(f"{where}: env_kwargs.render_mode is not allowed in training")
    try:
        env = make_env(cfg, len(cfg.vehicles))
    except (TypeError, ValueError) as exc:
        what = "env_kwargs" if not (cfg.reward or cfg.wrappers) else "env_kwargs/reward/wrappers"
        raise ValueError(f"{where}: {what}: {exc}") from exc
    space = env.single_observation_space
    env.close()
    return space


def validation_seeds(cfg: TrainConfig) -> list[int]:
    """The fixed validation episodes' seeds."""
    return [VALIDATION_SEED + 1000 * s + j for s in cfg.eval_seeds for j in range(cfg.eval_episodes)]


def validate_policy(policy: Any, cfg: TrainConfig, symmetric: bool = False) -> dict[str, float]:
    """A deterministic policy (SB3 ``predict`` on the env stack's observation) on the
    validation episodes: :func:`~agents.common.objective.validation_metrics` with the run's
    objective; ``symmetric`` wraps it in :class:`~fourws_gym.mirror.MirrorSymmetricPolicy`."""
    from fourws_gym.evaluation import rollout
    from fourws_gym.mirror import MirrorSymmetricPolicy

    if symmetric:
        policy = MirrorSymmetricPolicy(policy)
    keys = validation_seeds(cfg)
    venv = make_env(cfg, len(keys))
    roll = rollout(policy, venv, seed=keys)
    venv.close()
    return validation_metrics(roll, cfg.objective)
