"""FourWSTrack-v0: path following with front and rear steer on highway-env's roads."""

from __future__ import annotations

import copy
import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.road.road import Road

from fourws_gym.envs.checks import check_action, check_seed
from fourws_gym.envs.track import kernel as K
from fourws_gym.envs.track.config import TrackConfig, default_dict, load_config, merge_config
from fourws_gym.envs.track.roads import Scenario, make_world
from fourws_gym.envs.track.route import ReferenceRoute
from fourws_gym.envs.track.vehicle import FourWSVehicle
from fourws_gym.params import VehicleParams
from fourws_gym.physics import layout as L
from fourws_gym.physics.rng import EPISODE_DRAW, hash_uniform
from fourws_gym.spec import OBS_LIMIT, TRACK_OBS

__all__ = ["FourWSTrackEnv"]

# per-episode draw channels of the start (the instrumented vehicle's are 40 and 41)
CH_START_LATERAL = 50
CH_START_HEADING = 51
START_LATERAL = 0.5  # half-range of the random start's lateral offset [m]
START_HEADING = 0.05  # half-range of the random start's heading error [rad]
ACTION_NAMES = ("front_steer", "rear_steer", "acceleration")
_VIEWER_KEYS = ("screen_width", "screen_height", "scaling", "centering_position",
                "offscreen_rendering")


class FourWSTrackEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Path following with four-wheel steering on highway-env's roads. The agent steers the front
    *and* the rear axle of fourws-gym's vehicle model (3-DOF, nonlinear brush or UniTire tires
    with load transfer, steering actuators with lag and rate limits) along a fixed reference
    route, sees what a production ECU has (EKF estimates from noisy lateral-acceleration and
    yaw-rate sensors, a road-friction estimate) plus route features, and should make progress
    while keeping the true state inside the phase-plane stability envelope S_c (seed 000 §4).
    Two scenarios: ``"racetrack"`` is highway-env's ``racetrack-v0`` loop (two 5 m lanes,
    360 m per lap along the centerline, radii down to 17.5 m); ``"lane_change"`` is a straight
    two-lane road (highway-env's ``straight_road_network``) with one lane change to the left
    (a quintic lateral profile over ``lane_change_length``).

    The reference route is fixed at reset: the racetrack's centerline (the line between its
    two lanes, ``route_offset`` shifts it), or lane 0's centre with the lane change into
    lane 1. Lateral offset, heading error, curvature preview, progress and the off-road test
    are computed against it, not against the lane highway-env finds nearest at each step.

    ```python
    import gymnasium as gym
    import fourws_gym  # noqa: F401  (registers FourWSTrack-v0)
    env = gym.make("FourWSTrack-v0", config={"scenario": "racetrack", "target_speed": 10.0},
                   render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    frame = env.render()  # (600, 600, 3) uint8
    ```

    **Design: highway-env composed, not subclassed.** The env is a plain ``gymnasium.Env``
    that owns highway-env's world: ``env.unwrapped.road`` (a ``Road`` with its
    ``RoadNetwork``), ``env.unwrapped.vehicle`` (a :class:`FourWSVehicle`, subclass of
    highway-env's ``Vehicle``, also in ``controlled_vehicles`` and ``road.vehicles``) and the
    viewer (:class:`TrackViewer`, a subclass of highway-env's ``EnvViewer``). It does not
    derive from highway-env's ``AbstractEnv``: that class's step (``Road.act``/``Road.step``
    per frame, its observation and action types) is exactly what this env replaces with one
    numba call per step (physics, sensors, EKF, envelope and route features; highway-env's
    per-step nearest-lane search and occupancy grid are what make its ``racetrack-v0`` slow),
    so a subclass would override nearly all of it. highway-env's conventions are kept:
    ``config`` is a dict, :meth:`default_config`, :meth:`configure`, ``time``, ``steps``.
    Frames: highway-env's world (x, y, heading) is our ISO 8855 ground frame (X, Y, psi) one
    to one; its viewer draws +y downwards, so the scene appears mirrored (a left turn looks
    like a right turn).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: (front steer, rear steer), or ``(3,)`` with
    ``action.longitudinal=True``: (front steer, rear steer, acceleration). Values outside
    [-1, 1] are clipped, NaN/inf raise ``ValueError``.

    | Num | Action | Scale |
    |-----|--------|-------|
    | 0 | front road-wheel angle command | x ``action.front_steer_max`` [rad] |
    | 1 | rear road-wheel angle command | x the vehicle's ``rear_steer_max`` [rad] |
    | 2 | longitudinal acceleration (optional) | x ``action.acceleration_max`` [m/s^2] |

    Actuators between the action and the tires: the front steer has a first-order lag and a
    rate limit (``action.front_steer_time_constant``, ``action.front_steer_rate_max``), the
    rear steer the vehicle preset's actuator (lag, rate and angle limits); the acceleration
    is the speed controller's a_x demand (at most +-0.8 mu g; braking is ignored below the
    model's minimum speed + 2 m/s).

    The front command is the absolute front road-wheel angle; it goes through a front steering
    actuator of its own into the plant's driver-steer input (the vehicle's bounded front-steer
    overlay stays at zero). Without the acceleration component, the speed controller holds
    ``target_speed``. The action is held for ``simulation_frequency / policy_frequency``
    physics steps.

    ## Observation Space

    ``Box(-5, 5, (19 + n_preview,), float32)``, normalized, each component clipped to its bound
    (names in ``env.unwrapped.obs_names``; names, scales and mirror signs of the first 19 in
    :data:`fourws_gym.spec.TRACK_OBS`):

    | Num | Observation | Scale / unit |
    |-----|-------------|--------------|
    | 0 | EKF sideslip beta_hat | / 10 deg |
    | 1 | EKF yaw rate r_hat | / 1 rad/s |
    | 2 | EKF speed vx_hat | / 40 m/s |
    | 3 | measured lateral acceleration | / 10 m/s^2 |
    | 4 | measured yaw rate | / 1 rad/s |
    | 5 | measured longitudinal acceleration | / 10 m/s^2 |
    | 6 | front road-wheel angle | / ``action.front_steer_max`` |
    | 7 | rear road-wheel angle | / rear steer limit |
    | 8 | front utilization alpha_f / alpha_f,sat | estimated, signed |
    | 9 | rear utilization alpha_r / alpha_r,sat | estimated, signed |
    | 10 | yaw utilization r / r_max | estimated, signed |
    | 11 | envelope margin 1 - max(abs(8..10)) | estimated, clipped <= 1 |
    | 12 | friction coefficient given to the controller | [-] |
    | 13 | target speed | / 40 m/s |
    | 14 | lateral offset from the route e_y (left positive) | / 2 m |
    | 15 | heading error psi - psi_route | / 0.5 rad |
    | 16 | distance to the left road edge | / 5 m |
    | 17 | distance to the right road edge | / 5 m |
    | 18 | route curvature at the car (left positive) | / 0.05 1/m |
    | 19 + i | route curvature ``preview_distances[i]`` ahead | / 0.05 1/m |

    What the ECU knows is decided once, in the instrumented vehicle shared with FourWS-v0
    (:mod:`fourws_gym.instrumented`): the EKF and components 0-2 and 8-11 use the *nominal*
    vehicle (never a perturbed plant), the measured a_x and the friction the friction
    estimator gives (``friction_estimator``: ``"estimate"``, the default, follows the road
    friction through a 0.3 s lag with a per-episode relative bias uniform in +-5 %;
    ``"true"``: exact; ``"nominal"``: always its ``nominal`` value). With
    ``observation.true_state`` the true (beta, r, v_x) replace the EKF estimate (ablation).

    ## Rewards

    Per step (every term in ``info["reward_terms"]``, weights in the config)::

        alive     = lateral + heading + violation + action + action_rate weights (constant)
        progress  = progress_reward clip(ds / (target_speed T), 0, 2)   ds along the route
        inside    = inside_reward (1 - cost)
        lateral   = -lateral_error_cost min((e_y / lateral_error_scale)^2, 1)
        heading   = -heading_error_cost min((e_psi / heading_error_scale)^2, 1)
        violation = -violation_cost mean over the physics steps of min(max(-margin, 0), clip) / clip
        action    = -action_cost mean(action^2)
        action_rate = -action_rate_cost mean(((action - previous action) / 2)^2)
        termination = -termination_cost   on leaving the road, spin-out or stall

    Before the one-off termination penalty every step's reward is >= 0 (ending early never
    pays). ``info["cost"]`` is the share of the step's physics steps whose true state was
    outside S_c (1.0 / 0.0 as FourWS-v0 when both frequencies are equal), for safe RL.

    ## Starting State

    On the route at 20 m (racetrack, on the first straight) or 10 m (lane change), at the
    target speed, driving straight, actuators centred, EKF at (0, 0, v). With
    ``randomize_start`` the lateral offset is uniform in +-0.5 m and the heading error in
    +-0.05 rad (drawn from the seed). The seed also sets the sensor noise, the per-episode
    gyro bias and the friction estimate's bias.

    ## Episode End

    Termination: the CoG leaves the road (``info["off_road"]``, tested against the route's
    road edges, as highway-env's on-lane test), spin-out (``info["spun_out"]``: |beta| >
    ``spin_beta_limit`` or |heading error| > 90 deg), stall (v_x below the model's minimum
    speed), or success (``info["is_success"]``: ``laps`` laps completed, or the end of the lane
    change road). Truncation: ``duration``. No TimeLimit wrapper is needed.

    ## Info

    Every column of FourWS-v0's info (:data:`fourws_gym.spec.INFO_NAMES`: true ``beta``,
    ``yaw_rate``, ``vx``, ``ax``; EKF ``beta_hat``, ``yaw_rate_hat``, ``vx_hat``; applied
    ``delta_f``, ``delta_r``; ``mu`` and ``mu_observed``; ``inside_envelope``,
    ``envelope_margin`` of the true state at the end of the step; ``cost``; axle forces
    ``Fyf``, ``Fyr``; ``t``; the measurements ``ay_measured``, ``yaw_rate_measured``,
    ``ax_measured``; the estimated envelope ``front/rear/yaw_utilization_hat``,
    ``envelope_margin_hat``; the observed state ``beta/yaw_rate/vx_observed`` ...), with
    ``delta_f_driver`` the front steering actuator's angle, ``yaw_rate_ref`` = v_x
    kappa_route (the yaw rate that follows the route's curvature at the car) clipped to
    +-mu g / v_x (``yaw_rate_ref_linear``: unclipped; ``yaw_rate_ref_observed``: from the
    observed speed and the given friction), then the track's (names in
    ``fourws_gym.envs.track.kernel.INFO_NAMES``): ``lateral_error`` [m] (left positive),
    ``heading_error`` [rad], ``progress`` [m along the route since the start], ``route_s``
    [m], ``route_curvature`` [1/m], ``off_road``, ``spun_out``, ``stalled``, ``is_success``,
    ``laps_completed``, ``target_speed`` [m/s], ``left_edge_distance``,
    ``right_edge_distance`` [m]; plus ``crashed`` and ``reward_terms``.

    ## Arguments

    ``gym.make("FourWSTrack-v0", config={...}, render_mode=None | "rgb_array" | "human")``.
    As highway-env: :meth:`default_config` gives the defaults (a plain dict), ``config=`` and
    ``env.reset(options={"config": {...}})`` (or ``env.unwrapped.configure({...})`` before a
    reset) merge into the current configuration, nested dicts key by key; a dict edited in
    place (``env.unwrapped.config[...] = ...``) is checked at the next reset. Unlike
    highway-env, an unknown key raises ``ValueError`` listing the valid keys, and a bad value
    raises ``ValueError`` naming the key, the value and the allowed range. ``None`` for a
    nested group (``action``, ``observation``, ``sensors``, ``ekf``,
    ``friction_estimator``) means its defaults. The configuration is a
    :class:`~fourws_gym.envs.track.config.TrackConfig` (``env.unwrapped.track_config``).

    | key | default | meaning |
    |---|---|---|
    | ``scenario`` | ``"racetrack"`` | ``"racetrack"`` (highway-env's loop) or ``"lane_change"`` (see Description) |
    | ``vehicle`` | ``"sedan"`` | vehicle preset name, YAML path or ``VehicleParams`` |
    | ``target_speed`` | ``None`` | held speed, progress reference [m/s] in [5, 45]; ``None``: 12 / 25 (lane change) |
    | ``mu`` | ``1.0`` | road friction coefficient, in [0.1, 1.5] |
    | ``route_offset`` | ``0.0`` | lateral shift of the reference route [m], left positive, in [-2, 2] |
    | ``laps`` | ``1`` | racetrack: laps until the episode ends with success, integer in [1, 100] |
    | ``lane_change_length`` | ``40.0`` | length of the lane change [m], in [20, 150] |
    | ``randomize_start`` | ``True`` | random initial lateral offset (+-0.5 m) and heading (+-0.05 rad) |
    | ``sensors`` | ``SensorParams()`` | sensor noise: dict of ``SensorParams`` fields (merged) |
    | ``ekf`` | ``EKFParams()`` | EKF tuning: dict of ``EKFParams`` fields (merged) |
    | ``friction_estimator`` | ``FrictionEstimator()`` | the friction the ECU gets: dict of its fields (merged) |
    | ``spin_beta_limit`` | radians(15) | spin-out sideslip [rad], in (0.01, 0.6] |
    | ``duration`` | ``None`` | episode time limit [s] in (0, 3600]; ``None``: 60 (racetrack), 20 (lane change) |
    | ``simulation_frequency`` | ``100`` | physics, sensor and EKF rate [Hz], integer in [100, 1000] |
    | ``policy_frequency`` | ``20`` | agent decisions per second [Hz], integer dividing ``simulation_frequency`` |
    | ``progress_reward`` | ``1.0`` | weight of the progress along the route |
    | ``inside_reward`` | ``0.2`` | weight of the time share inside S_c |
    | ``lateral_error_cost`` | ``0.5`` | weight of min((e_y / lateral_error_scale)^2, 1) |
    | ``heading_error_cost`` | ``0.2`` | weight of min((e_psi / heading_error_scale)^2, 1) |
    | ``violation_cost`` | ``0.3`` | weight of the clipped violation depth of S_c |
    | ``action_cost`` | ``0.02`` | weight of the mean squared action |
    | ``action_rate_cost`` | ``0.1`` | weight of the mean squared half action change |
    | ``termination_cost`` | ``10.0`` | one-off penalty on leaving the road, spin-out or stall |
    | ``lateral_error_scale`` | ``1.0`` | lateral error scale [m], in (0, 10] |
    | ``heading_error_scale`` | ``0.2`` | heading error scale [rad], in (0, 2] |
    | ``violation_depth_clip`` | ``1.0`` | margin depth where the violation penalty saturates, in (0, 10] |
    | ``screen_width`` | ``600`` | viewer width [px], integer in [200, 4000] |
    | ``screen_height`` | ``600`` | viewer height [px], integer in [200, 4000] |
    | ``scaling`` | ``6.0`` | viewer zoom [px/m], in [1, 100] |
    | ``centering_position`` | ``[0.5, 0.5]`` | where the car sits in the frame (share of width, height) |
    | ``offscreen_rendering`` | ``None`` | draw without a window (``None``: unless ``render_mode="human"``) |
    | ``real_time_rendering`` | ``False`` | human mode: pace the window to the simulated time |
    | ``render_agent`` | ``True`` | rgb_array of the window (not the off-screen surface) if one is open |
    | ``show_trajectories`` | ``True`` | draw the reference route and the driven path |
    | ``phase_plane_inset`` | ``True`` | draw FourWS-v0's phase plane in the top-left corner |
    | ``inset_size`` | ``220`` | inset height [px], integer in [80, 2000] |
    | ``wheel_angle_scale`` | ``3.0`` | drawn wheel angle / true wheel angle, in [1, 10] |
    | ``vehicle_scale`` | ``1.8`` | drawn size of our car / true size, in [1, 5] |
    | ``action.longitudinal`` | ``False`` | the agent also commands the acceleration (third component) |
    | ``action.front_steer_max`` | ``0.5`` | front road-wheel angle at action 1 [rad], in (0, 0.7] |
    | ``action.front_steer_rate_max`` | ``1.0`` | front steer rate limit [rad/s], in (0, 10] |
    | ``action.front_steer_time_constant`` | ``0.05`` | front steer lag [s], in [0.001, 1] |
    | ``action.acceleration_max`` | ``4.0`` | acceleration at action 1 [m/s^2], in (0, 10] |
    | ``observation.preview_distances`` | ``[5.0, 10.0, 20.0, 30.0]`` | curvature preview [m], 1 to 8 in [0, 200] |
    | ``observation.true_state`` | ``False`` | observe the true (beta, r, v_x), not the EKF's (ablation) |

    Notes: ``route_offset`` is measured from the racetrack's centerline or from the lane
    centres of the lane change; a 40 m lane change at 25 m/s asks 0.92 g at its peak if
    followed exactly. ``friction_estimator`` takes ``mode`` (``"estimate"``, ``"true"``,
    ``"nominal"``), ``lag_s`` [s], ``bias`` (half-range of the relative per-episode bias)
    and ``nominal`` (:class:`fourws_gym.task.FrictionEstimator`). Without
    ``action.longitudinal`` a speed controller holds ``target_speed``.

    ## Version History

    * v0: initial release. Since then, without a version bump: the ECU (EKF, estimated
      envelope, observation) gets the nominal vehicle and the friction estimator's value
      (``friction_estimator``, default ``"estimate"``; before, the true friction), the
      measurements carry sensor noise from the reset on, and the info has FourWS-v0's newer
      columns.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 20}
    action_space: spaces.Box
    observation_space: spaces.Box
    road: Road  # highway-env's road (with its network)
    route: ReferenceRoute  # the reference route of the episode

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        self.viewer: Any = None  # first: close() must work after a failed init
        self._inset: Any = None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not valid; valid: {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self.config: dict[str, Any] = self.default_config()
        self.configure(config)
        self.controlled_vehicles: list[FourWSVehicle] = []
        self.time = 0.0
        self.steps = 0
        self.done = False
        self.trail: deque[tuple[float, float]] = deque(maxlen=3000)
        self.last_info: dict[str, Any] = {}
        self._applied: dict[str, Any] = {}
        self._cfg = load_config(self.config)
        self._world_key: Any = None
        self._vehicle_key: Any = None
        self._key_set = False
        self._key = 0
        self._episode = 0
        self._needs_reset = True
        self._apply(self._cfg)

    # ---- configuration ------------------------------------------------------------------------
    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The default configuration (a fresh dict; keys and meaning in the class docstring)."""
        return default_dict()

    def configure(self, config: dict | None) -> None:
        """Merge ``config`` into the configuration (validated; applied at the next reset)."""
        if config:
            self.config = merge_config(self.config, config)
        else:
            load_config(self.config)
        if self.config["offscreen_rendering"] is None:
            self.config["offscreen_rendering"] = self.render_mode != "human"

    @property
    def track_config(self) -> TrackConfig:
        """The configuration in use (applied at the last reset)."""
        return self._cfg

    @property
    def vehicle(self) -> FourWSVehicle:
        """The controlled vehicle (highway-env's name)."""
        return self.controlled_vehicles[0]

    @vehicle.setter
    def vehicle(self, vehicle: FourWSVehicle) -> None:
        """Replace the controlled vehicle (e.g. one with a perturbed ``plant``): it gets the
        configuration's physics step and front actuator, is put on the road and placed at the
        next reset (a configuration change of the vehicle, sensors, EKF or friction estimator
        builds a new one)."""
        if not isinstance(vehicle, FourWSVehicle):
            raise ValueError(f"vehicle={vehicle!r} must be a FourWSVehicle")
        self.controlled_vehicles = [vehicle]
        self.road.vehicles = [vehicle]
        vehicle.road = self.road
        if hasattr(self, "tcfg"):
            a = self._cfg.action
            vehicle.configure(1.0 / self._cfg.simulation_frequency, a.front_steer_max,
                              a.front_steer_rate_max, a.front_steer_time_constant)
            self.tcfg[K.TC_RMAX_ACT] = vehicle.params.actuators.rear_steer_max
            self._action_scale = (a.front_steer_max, float(self.tcfg[K.TC_RMAX_ACT]),
                                  a.acceleration_max)
        self._needs_reset = True

    @property
    def scenario(self) -> Scenario:
        """The scenario in use."""
        return self._cfg.scenario_defaults

    @property
    def target_speed(self) -> float:
        """The target speed in use [m/s]."""
        return self._cfg.resolved_target_speed

    @property
    def duration(self) -> float:
        """The episode time limit in use [s]."""
        return self._cfg.resolved_duration

    @property
    def vehicle_params(self) -> VehicleParams:
        """The nominal vehicle's parameters."""
        return self.vehicle.params

    def _apply(self, c: TrackConfig) -> None:
        """Build (or reuse) the road, route, vehicle and kernel arrays for ``c``."""
        old = self._applied
        if self.viewer is not None and old and any(
            self.config[k] != old[k] for k in _VIEWER_KEYS
        ):
            self.viewer.close()
            self.viewer = None
        self._cfg = c
        self.metadata = {**type(self).metadata, "render_fps": c.policy_frequency}
        a, o = c.action, c.observation
        n_act, n_obs = a.n_actions, len(TRACK_OBS) + len(o.preview_distances)
        if getattr(self, "action_space", None) is None or self.action_space.shape != (n_act,):
            self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        if (getattr(self, "observation_space", None) is None
                or self.observation_space.shape != (n_obs,)):
            self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (n_obs,), dtype=np.float32)
        self.obs_names = TRACK_OBS.names + tuple(
            f"curvature_ahead_{d:g}m" for d in o.preview_distances
        )
        self.action_names = ACTION_NAMES[:n_act]
        world_key = (c.scenario, c.route_offset, c.lane_change_length)
        if world_key != self._world_key:
            self.road, self.route = make_world(c.scenario, c.route_offset, c.lane_change_length,
                                               self.np_random)
            self._world_key = world_key
            self._vehicle_key = None
        dt = 1.0 / c.simulation_frequency
        vehicle_key = (repr(c.vehicle), c.sensors, c.ekf, c.friction_estimator)
        if vehicle_key != self._vehicle_key:
            veh = FourWSVehicle(
                self.road, (0.0, 0.0), 0.0, c.resolved_target_speed, params=c.vehicle_params,
                physics_dt=dt, front_steer_max=a.front_steer_max,
                front_steer_rate_max=a.front_steer_rate_max,
                front_steer_time_constant=a.front_steer_time_constant, sensors=c.sensors,
                ekf=c.ekf, friction_estimator=c.friction_estimator, mu=c.mu,
            )
            self.controlled_vehicles = [veh]
            self._vehicle_key = vehicle_key
        self.road.vehicles = [self.vehicle]
        self.vehicle.road = self.road
        self.vehicle.configure(dt, a.front_steer_max, a.front_steer_rate_max,
                               a.front_steer_time_constant)
        r = self.route
        t = np.zeros(K.NTC)
        t[K.TC_FRAMES] = c.frames
        t[K.TC_CLOSED] = 1.0 if r.closed else 0.0
        t[K.TC_NSEG] = r.n_segments
        t[K.TC_LENGTH] = r.length
        t[K.TC_LAPS] = c.laps
        t[K.TC_END] = 10.0
        t[K.TC_BETA_LIMIT] = c.spin_beta_limit
        t[K.TC_VREF] = c.resolved_target_speed
        t[K.TC_W_PROG : K.TC_W_TERM + 1] = (
            c.progress_reward, c.inside_reward, c.lateral_error_cost, c.heading_error_cost,
            c.violation_cost, c.action_cost, c.action_rate_cost, c.termination_cost,
        )
        t[K.TC_LAT_SCALE] = c.lateral_error_scale
        t[K.TC_HEAD_SCALE] = c.heading_error_scale
        t[K.TC_DEPTH_CLIP] = c.violation_depth_clip
        t[K.TC_TRUE_STATE] = 1.0 if o.true_state else 0.0
        t[K.TC_NACT] = n_act
        t[K.TC_RMAX_ACT] = self.vehicle.params.actuators.rear_steer_max
        t[K.TC_FMAX_ACT] = a.front_steer_max
        t[K.TC_NPREV] = len(o.preview_distances)
        t[K.TC_PREV0 : K.TC_PREV0 + len(o.preview_distances)] = o.preview_distances
        self.tcfg = t
        self.tstate = np.zeros(K.NTS)
        self._start_pose = r.at(c.scenario_defaults.start)
        self._obs = np.zeros(n_obs)
        self._info = np.zeros(K.NINFO)
        self._rew = np.zeros(K.NREW)
        self._act3 = np.zeros(3)
        self._route_table = r.table
        self._action_scale = (a.front_steer_max, float(t[K.TC_RMAX_ACT]), a.acceleration_max)
        self._duration = c.resolved_duration
        self._applied = copy.deepcopy(self.config)

    # ---- gymnasium API --------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset; ``options={"config": {...}}`` merges a configuration first (highway-env's
        convention; other option keys raise ``ValueError``)."""
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if options:
            unknown = sorted(set(options) - {"config"})
            if unknown:
                raise ValueError(f"options: unknown key(s) {unknown}; valid: ['config']")
            if options.get("config"):
                self.configure(options["config"])
        if self.config != self._applied:
            self._apply(load_config(self.config))
        if seed is not None:
            self._key, self._episode = seed, 0
            self._key_set = True
        elif not self._key_set:
            self._key = int(self.np_random.integers(0, 2**62))
            self._episode = 0
            self._key_set = True
        else:
            self._episode += 1
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._reset_state()
        self._needs_reset = False
        info = self._make_info()
        self.last_info = info
        self.trail.clear()
        self.trail.append((float(self.vehicle.x[L.X_X]), float(self.vehicle.x[L.X_Y])))
        if self._inset is not None:
            self._inset.reset()
        if self.render_mode == "human":
            self.render()
        return self._obs.astype(np.float32), info

    def _reset_state(self) -> None:
        c = self._cfg
        r = self.route
        key, ep = np.int64(self._key), np.int64(self._episode)
        dy = dpsi = 0.0
        if c.randomize_start:
            dy = START_LATERAL * (2.0 * hash_uniform(key, ep, EPISODE_DRAW, CH_START_LATERAL) - 1.0)
            dpsi = START_HEADING * (
                2.0 * hash_uniform(key, ep, EPISODE_DRAW, CH_START_HEADING) - 1.0)
        q = self._start_pose
        pos = (q["x"] - dy * math.sin(q["psi"]), q["y"] + dy * math.cos(q["psi"]))
        veh = self.vehicle
        vt = c.resolved_target_speed
        veh.reset_state(pos, q["psi"] + dpsi, vt, mu=c.mu, target_speed=vt, key=int(key),
                        episode=int(ep))
        veh.set_commands(0.0, 0.0, None)
        ts = self.tstate
        ts[:] = 0.0
        seg, s, _ = r.locate(veh.position)
        ts[K.TS_SEG] = seg
        ts[K.TS_S] = s
        K.route_update(veh.x, veh.out, veh.p, r.table, self.tcfg, ts)
        ts[K.TS_PROG] = 0.0
        ts[K.TS_SUCCESS] = 0.0
        K.track_observe(veh.x, veh.act_state, veh.xh, veh.ecu, veh.out, veh.envelope, veh.aux,
                        veh.p, veh.pn, r.table, self.tcfg, ts, self._obs, self._info)
        self._rew[:] = 0.0

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ended)")
        n_act = self.action_space.shape[0]
        a = check_action(action, n_act, None)
        veh = self.controlled_vehicles[0]
        act3 = self._act3
        act3[:n_act] = a
        fmax, rmax, amax = self._action_scale
        veh.set_commands(float(a[0]) * fmax, float(a[1]) * rmax,
                         float(a[2]) * amax if n_act == 3 else None)
        reward = K.track_step(
            veh.x, veh.act_state, veh.xh, veh.P, veh.ecu, veh.out, veh.envelope, veh.aux, veh.p,
            veh.pn, veh.vc, veh.front, veh.noise_key, veh.noise_episode, self._route_table,
            self.tcfg, self.tstate, act3, self._obs, self._info, self._rew,
        )
        veh.on_state_update()
        obs = self._obs.astype(np.float32)
        if not np.isfinite(obs).all():
            raise FloatingPointError(f"non-finite observation {obs!r}: please report this bug")
        ts = self.tstate
        self.time = veh.time
        self.steps += 1
        terminated = bool(ts[K.TS_OFF] > 0.5 or ts[K.TS_SPUN] > 0.5 or ts[K.TS_STALL] > 0.5
                          or ts[K.TS_SUCCESS] > 0.5 or veh.crashed)
        truncated = (not terminated) and self.time >= self._duration - 1.0e-9
        self._needs_reset = terminated or truncated
        self.done = self._needs_reset
        info = self._make_info()
        self.last_info = info
        self.trail.append((float(veh.x[L.X_X]), float(veh.x[L.X_Y])))
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, truncated, info

    def _make_info(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(zip(K.INFO_NAMES, self._info.tolist()))
        for k in K.INFO_BOOL:
            d[k] = bool(d[k])
        for k in K.INFO_INT:
            d[k] = int(d[k])
        d["crashed"] = bool(self.controlled_vehicles[0].crashed)
        d["reward_terms"] = dict(zip(K.REWARD_NAMES, self._rew.tolist()))
        return d

    # ---- rendering ------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """Draw with highway-env's viewer (see :class:`TrackViewer`): ``"rgb_array"`` returns
        the frame (screen_height, screen_width, 3) uint8, ``"human"`` shows a window."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self.viewer is None:
            from fourws_gym.envs.track.viewer import TrackViewer

            self.viewer = TrackViewer(self)
        self.viewer.display()
        if not self.viewer.offscreen:
            self.viewer.handle_events()
        if self.render_mode == "rgb_array":
            return np.asarray(self.viewer.get_image())
        return None

    def inset_image(self, height: int) -> np.ndarray:
        """The phase-plane inset (height, width, 3) of the current step: the phase-plane panel
        of FourWS-v0's :class:`~fourws_gym.rendering.PhasePlaneRenderer`."""
        if self._inset is None:
            from fourws_gym.rendering import PhasePlaneRenderer

            w = max(round(height * 16 / 9 * 1.6), 320)
            h = max(round(height * 1.6), 200)
            self._inset = PhasePlaneRenderer(self.vehicle_params, (w, h), "rgb_array")
            self._inset.reset()
        img = self._inset.draw(self.last_info)
        left = self._inset.phase_plane_width
        if 0 < left < img.shape[1]:
            img = img[:, :left]
        return np.asarray(img)

    def close(self) -> None:
        """Close the viewer and the inset renderer."""
        self.done = True
        if self._inset is not None:
            self._inset.close()
            self._inset = None
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None

    # ---- copies ---------------------------------------------------------------------------------
    def __deepcopy__(self, memo: dict[int, Any]) -> FourWSTrackEnv:
        cls = self.__class__
        result = cls.__new__(cls)
        memo[id(self)] = result
        for k, v in self.__dict__.items():
            setattr(result, k, None if k in ("viewer", "_inset") else copy.deepcopy(v, memo))
        return result

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["viewer"] = None
        state["_inset"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
