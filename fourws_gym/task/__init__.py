"""The FourWS-v0 task: transition, observation, reward and termination (numba kernel), the
replaceable reward, and the batched core the Gymnasium adapters wrap."""

from fourws_gym.task.core import FrictionEstimator, TaskCore
from fourws_gym.task.reward import STABILITY_TERMS, RewardFunction, RewardWeights, StabilityReward

__all__ = [
    "STABILITY_TERMS",
    "FrictionEstimator",
    "RewardFunction",
    "RewardWeights",
    "StabilityReward",
    "TaskCore",
]
