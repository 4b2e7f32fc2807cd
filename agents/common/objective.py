"""The one training objective, the masked rollout metrics and "best", defined once.

Every figure that ranks controllers on training-distribution episodes comes from here: the ES
fitness (:mod:`agents.es.train`), the validation that picks ``best/`` in every backend
(:mod:`agents.common.validation`), the held-out comparison and its seed selection
(:mod:`agents.eval.heldout`) and the gain tuning of AnalyticFourWS
(:mod:`agents.tools.tune_analytic`).

Per episode (its steps driven: a spun-out episode ends early)::

    objective = reward per step - cost_weight x share of steps outside S_c - spin_weight x spun

with ``reward per step`` the episode's reward summed over its steps divided by their number.
A rollout (:class:`fourws_gym.evaluation.Rollout`) holds row 0 as the reset state and rows
1..length[i] as sub-env i's steps: :func:`episode_stats` masks everything else.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fourws_gym.config import check_range

__all__ = ["EpisodeStats", "Objective", "episode_stats", "is_better", "validation_metrics"]


@dataclass(frozen=True)
class Objective:
    """Weights of the training objective (see the module docstring).

    :param cost_weight: weight of the share of an episode's steps outside S_c [reward per step]
    :param spin_weight: penalty of a spun-out episode [reward per step]
    """

    cost_weight: float = 2.0
    spin_weight: float = 1.0

    def __post_init__(self) -> None:
        check_range("objective.cost_weight", self.cost_weight, 0.0, 100.0)
        check_range("objective.spin_weight", self.spin_weight, 0.0, 100.0)

    def per_episode(self, stats: EpisodeStats) -> np.ndarray:
        """The objective of every episode of ``stats``."""
        return stats.reward_per_step - self.cost_weight * stats.outside - self.spin_weight * stats.spun


@dataclass(frozen=True)
class EpisodeStats:
    """Per-episode sums of a batch of episodes (arrays of the same shape).

    :param reward: reward summed over the episode's steps
    :param cost_steps: steps outside S_c (``info["cost"]`` summed)
    :param steps: steps driven
    :param spun: 1.0 where the episode ended by termination (spin-out or stall), else 0.0
    :param yaw_sq_err: sum over the steps of (r - r_ref)^2 [rad^2/s^2] (NaN where not recorded)
    """

    reward: np.ndarray
    cost_steps: np.ndarray
    steps: np.ndarray
    spun: np.ndarray
    yaw_sq_err: np.ndarray

    @property
    def reward_per_step(self) -> np.ndarray:
        return self.reward / np.maximum(self.steps, 1)

    @property
    def outside(self) -> np.ndarray:
        """Share of each episode's steps outside S_c."""
        return self.cost_steps / np.maximum(self.steps, 1)


def episode_stats(roll: Any) -> EpisodeStats:
    """The per-episode sums of a :class:`~fourws_gym.evaluation.Rollout` (rows 1..length)."""
    mask = np.arange(roll.reward.shape[0])[:, None] <= roll.length[None, :]
    mask[0] = False
    data = roll.data
    if "yaw_rate" in data and "yaw_rate_ref" in data:
        err = data["yaw_rate"] - data["yaw_rate_ref"]
        yaw = (err**2 * mask).sum(axis=0)
    else:
        yaw = np.full(roll.length.shape, np.nan)
    return EpisodeStats(
        reward=(roll.reward * mask).sum(axis=0),
        cost_steps=(data["cost"] * mask).sum(axis=0),
        steps=mask.sum(axis=0).astype(np.float64),
        spun=np.asarray(roll.terminated, dtype=np.float64),
        yaw_sq_err=yaw,
    )


def validation_metrics(roll: Any, objective: Objective | None = None) -> dict[str, float]:
    """A rollout's figures: mean reward per step (mean over episodes), time outside S_c and
    yaw RMSE (over all steps driven), spin-out rate, and the mean per-episode ``objective``.

    :param roll: a rollout (one episode per sub-env)
    :param objective: the weights (default: :class:`Objective`'s)
    """
    s = episode_stats(roll)
    steps = max(float(s.steps.sum()), 1.0)
    return {
        "mean_reward": float(np.mean(s.reward_per_step)),
        "time_outside": float(s.cost_steps.sum() / steps),
        "spin_rate": float(s.spun.mean()),
        "yaw_rmse": float(np.sqrt(s.yaw_sq_err.sum() / steps)),
        "objective": float(np.mean((objective or Objective()).per_episode(s))),
    }


def is_better(candidate: dict[str, float], best: float | None) -> bool:
    """Whether validation figures ``candidate`` beat the best objective so far (``best/`` of
    every backend keeps the policy with the highest validation objective)."""
    return best is None or candidate["objective"] > best
