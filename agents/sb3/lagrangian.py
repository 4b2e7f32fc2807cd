"""PPO-Lagrangian: PPO on r - lambda c with the multiplier lambda adapted to a cost limit.

The safe-RL baseline of constrained MDPs (Ray, Achiam and Amodei 2019, "Benchmarking Safe
Exploration in Deep Reinforcement Learning"; OmniSafe's PPOLag): the cost is FourWS-v0's
``info["cost"]`` (1 outside S_c), the constraint is a mean cost per step of at most
``cost_limit``, and after every rollout the multiplier takes a projected gradient step,
lambda <- max(0, lambda + lambda_lr (mean cost per step of the rollout - cost_limit)).

:class:`CostPenalty` sits between the env and SB3's VecMonitor / VecNormalize, so PPO's
returns, advantages and normalization all see the penalized reward; its state (lambda and the
rollout's running cost) is saved with every checkpoint like any wrapper's attributes, so
``--resume`` continues exactly. :class:`LagrangeUpdate` is the callback that takes the step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["CostPenalty", "LagrangeUpdate"]


class CostPenalty(VecEnvWrapper):
    """reward - lambda x info["cost"]; keeps the raw reward in ``info["unpenalized_reward"]``.

    :param venv: the SB3 VecEnv (its infos carry ``cost``)
    :param lambda_init: the multiplier at the start
    """

    def __init__(self, venv: Any, lambda_init: float = 0.0) -> None:
        super().__init__(venv)
        self.lam = float(lambda_init)
        self.cost_sum = 0.0
        self.steps = 0

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rew, done, infos = self.venv.step_wait()
        cost = np.array([float(i["cost"]) for i in infos])
        self.cost_sum += float(cost.sum())
        self.steps += len(cost)
        for i, r in zip(infos, rew):
            i["unpenalized_reward"] = float(r)
        return obs, rew - self.lam * cost, done, infos

    def pop_mean_cost(self) -> float:
        """The mean cost per step since the last call (NaN if no step)."""
        mean = self.cost_sum / self.steps if self.steps else float("nan")
        self.cost_sum, self.steps = 0.0, 0
        return mean


class LagrangeUpdate(BaseCallback):
    """At every rollout end: lambda <- max(0, lambda + lr (mean cost - cost_limit)).

    :param penalty: the env's :class:`CostPenalty`
    :param cost_limit: the allowed mean cost per step
    :param lambda_lr: the step size
    """

    def __init__(self, penalty: CostPenalty, cost_limit: float, lambda_lr: float) -> None:
        super().__init__()
        self.penalty, self.cost_limit, self.lambda_lr = penalty, cost_limit, lambda_lr

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        cost = self.penalty.pop_mean_cost()
        if np.isfinite(cost):
            self.penalty.lam = max(0.0, self.penalty.lam + self.lambda_lr * (cost - self.cost_limit))
        self.logger.record("lagrangian/lambda", self.penalty.lam)
        self.logger.record("lagrangian/rollout_cost", cost)
