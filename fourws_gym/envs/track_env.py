"""Compatibility shim: FourWSTrack-v0 lives in :mod:`fourws_gym.envs.track`."""

from fourws_gym.envs.track import (
    INFO_NAMES,
    REWARD_NAMES,
    SCENARIOS,
    ActionConfig,
    FourWSTrackEnv,
    FourWSVehicle,
    ObservationConfig,
    ReferenceRoute,
    TrackConfig,
    TrackViewer,
    lane_change_road,
    racetrack_road,
)

__all__ = [
    "INFO_NAMES",
    "REWARD_NAMES",
    "SCENARIOS",
    "ActionConfig",
    "FourWSTrackEnv",
    "FourWSVehicle",
    "ObservationConfig",
    "ReferenceRoute",
    "TrackConfig",
    "TrackViewer",
    "lane_change_road",
    "racetrack_road",
]
