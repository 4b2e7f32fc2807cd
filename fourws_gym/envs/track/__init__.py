"""FourWSTrack-v0: path following with front and rear steer on highway-env's roads.

Modules: :mod:`~fourws_gym.envs.track.route` (the reference route and its projection
kernels), :mod:`~fourws_gym.envs.track.roads` (highway-env roads, routes, scenarios),
:mod:`~fourws_gym.envs.track.vehicle` (:class:`FourWSVehicle`, a highway-env ``Vehicle``),
:mod:`~fourws_gym.envs.track.config` (:class:`TrackConfig`), :mod:`~fourws_gym.envs.track.kernel`
(the numba step, observation and reward), :mod:`~fourws_gym.envs.track.env`
(:class:`FourWSTrackEnv`) and :mod:`~fourws_gym.envs.track.viewer` (:class:`TrackViewer`).
"""

from fourws_gym.envs.track.config import ActionConfig, ObservationConfig, TrackConfig
from fourws_gym.envs.track.env import FourWSTrackEnv
from fourws_gym.envs.track.kernel import INFO_NAMES, REWARD_NAMES
from fourws_gym.envs.track.roads import SCENARIOS, lane_change_road, racetrack_road
from fourws_gym.envs.track.route import ReferenceRoute
from fourws_gym.envs.track.vehicle import FourWSVehicle
from fourws_gym.envs.track.viewer import TrackViewer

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
