"""Gymnasium environments of fourws-gym: thin adapters over the task (:mod:`fourws_gym.task`)."""

from typing import Any

from fourws_gym.envs.fourws_env import FourWSEnv
from fourws_gym.envs.vector_env import FourWSVectorEnv

__all__ = ["FourWSEnv", "FourWSTrackEnv", "FourWSVectorEnv"]


def __getattr__(name: str) -> Any:
    # FourWSTrackEnv imports highway-env and pygame: only when asked for
    if name == "FourWSTrackEnv":
        from fourws_gym.envs.track import FourWSTrackEnv

        return FourWSTrackEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
