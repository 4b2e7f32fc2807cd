"""fourws-gym: reinforcement-learning environments for four-wheel-steering stability control.

``import fourws_gym`` registers ``FourWS-v0`` (with its native vector env) and
``FourWSTrack-v0``. The public namespace::

    import fourws_gym as fw
    env = fw.FourWSEnv(vehicle=fw.load_vehicle("sedan"), scenario="fmvss126_swd",
                       reward_weights=fw.RewardWeights(tracking=1.0))
    ctrl = fw.AnalyticFourWS.from_env(env)
    man = fw.Maneuver(fw.step_steer(86.0), fw.SpeedProfile.from_kmh(60.0), fw.FrictionProfile(0.5), 5.0)
    traj = fw.simulate(fw.load_vehicle("4wdev"), man)

Layers (each imports only those below it): ``physics`` (pure kernels) -> ``instrumented``
(one vehicle step: actuators, plant, sensors, EKF, envelope) -> ``task`` (transition,
observation, reward, termination) with ``maneuvers``/``scenarios``/``curriculum`` and
``spec`` -> ``envs`` (Gymnasium adapters), ``controllers``, ``wrappers``, ``evaluation``,
``rendering``.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from fourws_gym.controllers import (
    AnalyticFourWS,
    AnalyticGains,
    DualSpeedFeedforward,
    PassiveFWS,
    ResidualPolicy,
)
from fourws_gym.curriculum import Curriculum
from fourws_gym.envs import FourWSEnv, FourWSVectorEnv
from fourws_gym.maneuvers import (
    FrictionProfile,
    Maneuver,
    SpeedProfile,
    SteeringProfile,
    constant_steer,
    iso3888_2_path,
    multisine,
    path_following,
    ramp_steer,
    sine_steer,
    sine_with_dwell,
    single_sine,
    step_steer,
    table_steer,
    table_steer_from_csv,
)
from fourws_gym.params import (
    ActuatorParams,
    EKFParams,
    SensorParams,
    TireParams,
    VehicleParams,
    available_vehicles,
    load_vehicle,
)
from fourws_gym.scenarios import SCENARIOS, make_scenario
from fourws_gym.simulate import Trajectory, simulate
from fourws_gym.task import FrictionEstimator, RewardFunction, RewardWeights, StabilityReward
from fourws_gym.wrappers import ResidualAction

__version__ = "0.2.0"

if "FourWS-v0" not in registry:
    register(
        id="FourWS-v0",
        entry_point="fourws_gym.envs.fourws_env:FourWSEnv",
        vector_entry_point="fourws_gym.envs.vector_env:FourWSVectorEnv",
        disable_env_checker=False,
    )
if "FourWSTrack-v0" not in registry:
    register(
        id="FourWSTrack-v0",
        entry_point="fourws_gym.envs.track:FourWSTrackEnv",
    )

__all__ = [
    "SCENARIOS",
    "ActuatorParams",
    "AnalyticFourWS",
    "AnalyticGains",
    "Curriculum",
    "DualSpeedFeedforward",
    "EKFParams",
    "FourWSEnv",
    "FourWSTrackEnv",
    "FourWSVectorEnv",
    "FrictionEstimator",
    "FrictionProfile",
    "Maneuver",
    "PassiveFWS",
    "ResidualAction",
    "ResidualPolicy",
    "RewardFunction",
    "RewardWeights",
    "SensorParams",
    "SpeedProfile",
    "StabilityReward",
    "SteeringProfile",
    "TireParams",
    "TrackConfig",
    "TrackFollower",
    "Trajectory",
    "VehicleParams",
    "__version__",
    "available_vehicles",
    "constant_steer",
    "iso3888_2_path",
    "load_vehicle",
    "make_scenario",
    "multisine",
    "path_following",
    "ramp_steer",
    "simulate",
    "sine_steer",
    "sine_with_dwell",
    "single_sine",
    "step_steer",
    "table_steer",
    "table_steer_from_csv",
]


def __getattr__(name: str) -> Any:
    # FourWSTrack-v0 and its baseline import highway-env and pygame: only when asked for
    if name == "FourWSTrackEnv":
        from fourws_gym.envs.track import FourWSTrackEnv

        return FourWSTrackEnv
    if name == "TrackConfig":
        from fourws_gym.envs.track import TrackConfig

        return TrackConfig
    if name == "TrackFollower":
        from fourws_gym.controllers.track import TrackFollower

        return TrackFollower
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
