"""Compatibility shim: FourWSTrack-v0 lives in :mod:`fourws_gym.envs.track` (the old import
path ``fourws_gym.envs.track_env`` keeps working)."""

from fourws_gym.envs.track import *  # noqa: F403
from fourws_gym.envs.track import __all__ as __all__
