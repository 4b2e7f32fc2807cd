"""Baseline controllers with the stable-baselines3 policy interface."""

from typing import Any

from fourws_gym.controllers.baselines import (
    AnalyticFourWS,
    AnalyticGains,
    DualSpeedFeedforward,
    PassiveFWS,
    critical_speeds,
    recorded_gains,
)
from fourws_gym.controllers.grouped import GroupedPolicy
from fourws_gym.controllers.residual import ResidualPolicy

__all__ = [
    "AnalyticFourWS",
    "AnalyticGains",
    "DualSpeedFeedforward",
    "GroupedPolicy",
    "PassiveFWS",
    "ResidualPolicy",
    "TrackFollower",
    "critical_speeds",
    "recorded_gains",
]


def __getattr__(name: str) -> Any:
    # the FourWSTrack-v0 baseline imports highway-env: only when asked for
    if name == "TrackFollower":
        from fourws_gym.controllers.track import TrackFollower

        return TrackFollower
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
