"""The configuration of FourWSTrack-v0: frozen dataclasses built by the project's strict
loader (:mod:`fourws_gym.config`).

The env keeps highway-env's conventions on top of them: ``env.config`` is a plain dict
(:func:`default_dict` of the defaults, partial nested dicts merged into it with
:func:`merge_config`), turned into a :class:`TrackConfig` by :func:`load_config` whenever it
changed, so a dict edited in place is checked at the next reset. Unknown keys, wrong types
and out-of-range values raise ``ValueError`` naming the key path.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fourws_gym.config import check_choice, check_int, check_range, from_dict, merge, to_dict
from fourws_gym.envs.track.kernel import MAX_PREVIEW
from fourws_gym.envs.track.roads import SCENARIOS, Scenario
from fourws_gym.params import EKFParams, SensorParams, VehicleParams, load_vehicle
from fourws_gym.task.core import FrictionEstimator

__all__ = [
    "ActionConfig",
    "ObservationConfig",
    "TrackConfig",
    "default_dict",
    "load_config",
    "merge_config",
]


@dataclass(frozen=True)
class ActionConfig:
    """The action of FourWSTrack-v0 and the front steering actuator.

    :param longitudinal: the agent also commands the longitudinal acceleration (third action
        component); otherwise a speed controller holds ``target_speed``
    :param front_steer_max: front road-wheel angle at action 1, in (0, 0.7] [rad]
    :param front_steer_rate_max: front steer rate limit, in (0, 10] [rad/s]
    :param front_steer_time_constant: front steer lag, in [0.001, 1] [s]
    :param acceleration_max: acceleration at action 1, in (0, 10] [m/s^2] (the tires and
        the +-0.8 mu g limit of the speed controller bound it)
    """

    longitudinal: bool = False
    front_steer_max: float = 0.5
    front_steer_rate_max: float = 1.0
    front_steer_time_constant: float = 0.05
    acceleration_max: float = 4.0

    def __post_init__(self) -> None:
        check_range("front_steer_max", self.front_steer_max, 0.0, 0.7, low_inclusive=False)
        check_range("front_steer_rate_max", self.front_steer_rate_max, 0.0, 10.0,
                    low_inclusive=False)
        check_range("front_steer_time_constant", self.front_steer_time_constant, 0.001, 1.0)
        check_range("acceleration_max", self.acceleration_max, 0.0, 10.0, low_inclusive=False)

    @property
    def n_actions(self) -> int:
        """Action components: 3 with ``longitudinal``, else 2."""
        return 3 if self.longitudinal else 2


@dataclass(frozen=True)
class ObservationConfig:
    """The route features of the observation.

    :param preview_distances: distances ahead of the route curvature preview, 1 to 8 values
        in [0, 200] [m]
    :param true_state: observe the true (beta, r, v_x) instead of the EKF estimate (ablation)
    """

    preview_distances: tuple[float, ...] = (5.0, 10.0, 20.0, 30.0)
    true_state: bool = False

    def __post_init__(self) -> None:
        pd = self.preview_distances
        if not isinstance(pd, tuple) or not 1 <= len(pd) <= MAX_PREVIEW:
            raise ValueError(
                f"preview_distances={pd!r} must be a list of 1 to {MAX_PREVIEW} distances [m]"
            )
        for i, d in enumerate(pd):
            check_range(f"preview_distances[{i}]", d, 0.0, 200.0)


@dataclass(frozen=True)
class TrackConfig:
    """The configuration of FourWSTrack-v0 (the table in
    :class:`~fourws_gym.envs.track.env.FourWSTrackEnv`'s docstring).

    :param scenario: ``"racetrack"`` or ``"lane_change"``
    :param vehicle: vehicle preset name, YAML path or ``VehicleParams`` (the plant and the
        nominal vehicle the ECU knows)
    :param action: :class:`ActionConfig`
    :param observation: :class:`ObservationConfig`
    :param target_speed: speed the speed controller holds and the progress reward's
        reference, in [5, 45] and at least the vehicle's min_speed + 2; ``None``: the
        scenario's (12 racetrack, 25 lane change) [m/s]
    :param mu: road friction coefficient, in [0.1, 1.5] [-]
    :param route_offset: lateral shift of the reference route, left positive, in [-2, 2] [m]
    :param laps: racetrack: laps until the episode ends with success, in [1, 100]
    :param lane_change_length: length of the lane change, in [20, 150] [m]
    :param randomize_start: random initial lateral offset (+-0.5 m) and heading (+-0.05 rad)
    :param sensors: sensor noise
    :param ekf: EKF tuning
    :param friction_estimator: the friction value the ECU (EKF, estimated envelope,
        observation) is given
    :param spin_beta_limit: spin-out sideslip, in (0.01, 0.6] [rad]
    :param duration: episode time limit in (0, 3600]; ``None``: the scenario's (60 racetrack,
        20 lane change) [s]
    :param simulation_frequency: physics, sensor and EKF rate, in [100, 1000] [Hz]
    :param policy_frequency: agent decisions per second, dividing ``simulation_frequency`` [Hz]
    :param progress_reward: weight of the progress along the route, in [0, 1000]
    :param inside_reward: weight of the time share inside S_c, in [0, 1000]
    :param lateral_error_cost: weight of min((e_y / lateral_error_scale)^2, 1), in [0, 1000]
    :param heading_error_cost: weight of min((e_psi / heading_error_scale)^2, 1), in [0, 1000]
    :param violation_cost: weight of the clipped violation depth of S_c, in [0, 1000]
    :param action_cost: weight of the mean squared action, in [0, 1000]
    :param action_rate_cost: weight of the mean squared half action change, in [0, 1000]
    :param termination_cost: one-off penalty on leaving the road, spin-out or stall, in
        [0, 1000]
    :param lateral_error_scale: lateral error scale, in (0, 10] [m]
    :param heading_error_scale: heading error scale, in (0, 2] [rad]
    :param violation_depth_clip: margin depth where the violation penalty saturates, in
        (0, 10] [-]
    :param screen_width: viewer width, in [200, 4000] [px]
    :param screen_height: viewer height, in [200, 4000] [px]
    :param scaling: viewer zoom, in [1, 100] [px/m]
    :param centering_position: where the car sits in the frame (shares of width and height)
    :param offscreen_rendering: draw without a window; ``None``: unless ``render_mode="human"``
    :param real_time_rendering: human mode: pace the window to the simulated time
    :param render_agent: rgb_array of the window (not the off-screen surface) when one is open
    :param show_trajectories: draw the reference route and the driven path
    :param phase_plane_inset: draw FourWS-v0's phase plane in the top-left corner
    :param inset_size: inset height, in [80, 2000] [px]
    :param wheel_angle_scale: drawn wheel angle / true wheel angle, in [1, 10]
    :param vehicle_scale: drawn size of the car / true size, in [1, 5]
    """

    scenario: str = "racetrack"
    vehicle: str | VehicleParams = "sedan"
    action: ActionConfig = field(default_factory=ActionConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    target_speed: float | None = None
    mu: float = 1.0
    route_offset: float = 0.0
    laps: int = 1
    lane_change_length: float = 40.0
    randomize_start: bool = True
    sensors: SensorParams = field(default_factory=SensorParams)
    ekf: EKFParams = field(default_factory=EKFParams)
    friction_estimator: FrictionEstimator = field(default_factory=FrictionEstimator)
    spin_beta_limit: float = math.radians(15.0)
    duration: float | None = None
    simulation_frequency: int = 100
    policy_frequency: int = 20
    progress_reward: float = 1.0
    inside_reward: float = 0.2
    lateral_error_cost: float = 0.5
    heading_error_cost: float = 0.2
    violation_cost: float = 0.3
    action_cost: float = 0.02
    action_rate_cost: float = 0.1
    termination_cost: float = 10.0
    lateral_error_scale: float = 1.0
    heading_error_scale: float = 0.2
    violation_depth_clip: float = 1.0
    screen_width: int = 600
    screen_height: int = 600
    scaling: float = 6.0
    centering_position: tuple[float, float] = (0.5, 0.5)
    offscreen_rendering: bool | None = None
    real_time_rendering: bool = False
    render_agent: bool = True
    show_trajectories: bool = True
    phase_plane_inset: bool = True
    inset_size: int = 220
    wheel_angle_scale: float = 3.0
    vehicle_scale: float = 1.8

    def __post_init__(self) -> None:
        check_choice("scenario", self.scenario, SCENARIOS)
        veh = self.vehicle_params
        if self.target_speed is not None:
            check_range("target_speed", self.target_speed, 5.0, 45.0)
            if self.target_speed < veh.min_speed + 2.0:
                raise ValueError(f"target_speed={self.target_speed!r} must be >= the vehicle's "
                                 f"min_speed + 2 = {veh.min_speed + 2.0} m/s")
        if self.action.front_steer_max > veh.road_wheel_angle_max * (1.0 + 1.0e-12):
            raise ValueError(
                f"action.front_steer_max={self.action.front_steer_max!r} rad is past the road_wheel_angle_max="
                f"{veh.road_wheel_angle_max!r} rad of vehicle {veh.name!r} (the steering rack's end stop); allowed: "
                f"action.front_steer_max <= road_wheel_angle_max"
            )
        check_range("mu", self.mu, 0.1, 1.5)
        check_range("route_offset", self.route_offset, -2.0, 2.0)
        check_int("laps", self.laps, 1, 100)
        check_range("lane_change_length", self.lane_change_length, 20.0, 150.0)
        check_range("spin_beta_limit", self.spin_beta_limit, 0.01, 0.6, low_inclusive=False)
        if self.duration is not None:
            check_range("duration", self.duration, 0.0, 3600.0, low_inclusive=False)
        sf = check_int("simulation_frequency", self.simulation_frequency, 100, 1000)
        pf = check_int("policy_frequency", self.policy_frequency, 1, sf)
        if sf % pf:
            raise ValueError(
                f"policy_frequency={pf!r} must divide simulation_frequency={sf!r} (a whole "
                "number of physics steps per action)"
            )
        for name in REWARD_WEIGHTS:
            check_range(name, getattr(self, name), 0.0, 1000.0)
        check_range("lateral_error_scale", self.lateral_error_scale, 0.0, 10.0,
                    low_inclusive=False)
        check_range("heading_error_scale", self.heading_error_scale, 0.0, 2.0,
                    low_inclusive=False)
        check_range("violation_depth_clip", self.violation_depth_clip, 0.0, 10.0,
                    low_inclusive=False)
        check_int("screen_width", self.screen_width, 200, 4000)
        check_int("screen_height", self.screen_height, 200, 4000)
        check_range("scaling", self.scaling, 1.0, 100.0)
        for i, v in enumerate(self.centering_position):
            check_range(f"centering_position[{i}]", v, 0.0, 1.0)
        check_int("inset_size", self.inset_size, 80, 2000)
        check_range("wheel_angle_scale", self.wheel_angle_scale, 1.0, 10.0)
        check_range("vehicle_scale", self.vehicle_scale, 1.0, 5.0)

    @property
    def vehicle_params(self) -> VehicleParams:
        """The vehicle's parameters (``ValueError`` naming ``vehicle`` if it cannot be
        loaded)."""
        try:
            return load_vehicle(self.vehicle)
        except ValueError as exc:
            msg = str(exc)
            if "vehicle=" not in msg:
                msg = f"vehicle={self.vehicle!r}: {msg}"
            raise ValueError(msg) from exc

    @property
    def scenario_defaults(self) -> Scenario:
        """The scenario's start and defaults."""
        return SCENARIOS[self.scenario]

    @property
    def resolved_target_speed(self) -> float:
        """The target speed in use [m/s]."""
        ts = self.target_speed
        return float(self.scenario_defaults.target_speed if ts is None else ts)

    @property
    def resolved_duration(self) -> float:
        """The episode time limit in use [s]."""
        d = self.duration
        return float(self.scenario_defaults.duration if d is None else d)

    @property
    def frames(self) -> int:
        """Physics steps per env step."""
        return self.simulation_frequency // self.policy_frequency


REWARD_WEIGHTS = (
    "progress_reward", "inside_reward", "lateral_error_cost", "heading_error_cost",
    "violation_cost", "action_cost", "action_rate_cost", "termination_cost",
)
# the nested groups (a None in a config dict stands for the group's defaults)
_GROUPS = {
    f.name: f.default_factory
    for f in dataclasses.fields(TrackConfig)
    if f.default_factory is not dataclasses.MISSING
}


def default_dict() -> dict[str, Any]:
    """The default configuration as a fresh plain dict (highway-env's ``default_config``)."""
    return to_dict(TrackConfig())


def _groups_filled(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with ``None`` groups replaced by their defaults."""
    out = dict(data)
    for name, factory in _GROUPS.items():
        if name in out and out[name] is None:
            out[name] = to_dict(factory())
    return out


def load_config(data: Mapping[str, Any], source: str = "config") -> TrackConfig:
    """A :class:`TrackConfig` from a (partial) dict, strictly (missing keys take the
    defaults; ``None`` for a nested group means its defaults)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}={data!r} must be a dict of TrackConfig's fields")
    return from_dict(TrackConfig, _groups_filled(data), source)


def merge_config(base: Mapping[str, Any], delta: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated with a copy of ``delta`` (nested dicts merged key by key), validated
    with :func:`load_config`; ``ValueError`` on an unknown key or a bad value."""
    if not isinstance(delta, Mapping):
        raise ValueError(f"config={delta!r} must be a dict of TrackConfig's fields")
    new = merge(base, _groups_filled(copy.deepcopy(dict(delta))))
    load_config(new)
    return new
