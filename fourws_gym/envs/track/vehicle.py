"""FourWSVehicle: a highway-env ``Vehicle`` that moves with fourws-gym's instrumented vehicle."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from fourws_gym import instrumented as V
from fourws_gym.envs.track import kernel as K
from fourws_gym.params import EKFParams, SensorParams, VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.task.core import FrictionEstimator

__all__ = ["FourWSVehicle"]

_ACTION_KEYS = ("acceleration", "rear_steering", "steering")


class FourWSVehicle(Vehicle):
    """A highway-env ``Vehicle`` that moves with fourws-gym's physics.

    Front and rear steer (each through its actuator: lag, rate and angle limits), nonlinear
    tires with load transfer, a speed controller or an acceleration command, then the shared
    instrumented vehicle (:mod:`fourws_gym.instrumented`): noisy sensors, the friction
    estimator and the EKF (seed 000 §2), which know the *nominal* vehicle ``params`` (the
    plant may differ: ``plant``). ``position``, ``heading`` and ``speed`` are views of the
    physics state (X, Y, psi, v_x); ``velocity`` includes the sideslip. highway-env's
    ``lane_index``/``lane`` (the nearest lane) are computed lazily when read, not at every
    step. :meth:`act` takes ``{"steering": front road-wheel angle [rad], "rear_steering":
    rear road-wheel angle [rad], "acceleration": [m/s^2] or None (track ``target_speed``)}``;
    :meth:`step` integrates the physics for ``dt`` with those commands held, so the vehicle
    also works inside highway-env's own ``Road.step``.

    :param road: the road
    :param position: CoG position (X, Y) [m]
    :param heading: yaw angle psi [rad]
    :param speed: initial longitudinal speed v_x [m/s]
    :param params: the nominal vehicle (preset, YAML path or parameters): what the ECU knows,
        and the plant unless ``plant`` is given
    :param physics_dt: physics step [s]
    :param front_steer_max: front road-wheel angle limit [rad]
    :param front_steer_rate_max: front steer rate limit [rad/s]
    :param front_steer_time_constant: front steer lag [s]
    :param sensors: sensor noise (``None``: defaults)
    :param ekf: EKF tuning (``None``: defaults)
    :param friction_estimator: the friction the ECU is given (``None``: defaults)
    :param mu: road friction coefficient [-]
    :param target_speed: speed the speed controller tracks without acceleration command
        (``None``: the initial speed) [m/s]
    :param plant: the true vehicle when it differs from ``params`` (a perturbed plant)
    """

    OVERHANG_FRONT = 0.9  # [m]
    OVERHANG_REAR = 1.0  # [m]

    def __init__(
        self,
        road: Road | None,
        position: Sequence[float],
        heading: float = 0.0,
        speed: float = 10.0,
        params: str | VehicleParams = "sedan",
        physics_dt: float = 0.01,
        front_steer_max: float = 0.5,
        front_steer_rate_max: float = 1.0,
        front_steer_time_constant: float = 0.05,
        sensors: SensorParams | None = None,
        ekf: EKFParams | None = None,
        friction_estimator: FrictionEstimator | None = None,
        mu: float = 1.0,
        target_speed: float | None = None,
        plant: str | VehicleParams | None = None,
    ) -> None:
        self.params = load_vehicle(params)
        self.plant = self.params if plant is None else load_vehicle(plant)
        self.sensors = sensors or SensorParams()
        self.ekf = ekf or EKFParams()
        self.friction_estimator = friction_estimator or FrictionEstimator()
        v = self.params
        self.LENGTH = v.wheelbase + self.OVERHANG_FRONT + self.OVERHANG_REAR
        self.WIDTH = v.track + 0.3
        self.pn = np.ascontiguousarray(v.to_array())
        self.p = np.ascontiguousarray(self.plant.to_array())
        self.x = np.zeros(L.NX)
        self.act_state = np.zeros(L.NA)
        self.xh = np.zeros(4)
        self.P = np.zeros((4, 4))
        self.ecu = np.zeros(V.NE)
        self.out = np.zeros(L.NO)
        self.envelope = np.zeros(V.NV)
        self.aux = np.zeros(K.NVA)
        self.front = np.zeros(K.NFA)
        self.vc = np.zeros(V.NVC)
        self.noise_key = np.int64(0)
        self.noise_episode = np.int64(0)
        self._lane_cache: tuple[tuple[float, float, float], Any, Any] | None = None
        self._time_debt = 0.0
        self.configure(physics_dt, front_steer_max, front_steer_rate_max,
                       front_steer_time_constant)
        super().__init__(road, position, heading, speed)
        self.color = (50, 200, 0)
        self.action = {"steering": 0.0, "rear_steering": 0.0, "acceleration": None}
        self.reset_state(self.position, self.heading, speed, mu=mu, target_speed=target_speed)

    # ---- configuration and state ------------------------------------------------------------
    def configure(self, physics_dt: float, front_steer_max: float, front_steer_rate_max: float,
                  front_steer_time_constant: float) -> None:
        """Set the physics step and the front steering actuator (the sensors, EKF and
        friction estimator of the constructor). The actuator's limit may not pass the
        steering rack's end stop (``road_wheel_angle_max`` of the vehicle and the plant)."""
        for role, veh in (("vehicle", self.params), ("plant", self.plant)):
            if front_steer_max > veh.road_wheel_angle_max * (1.0 + 1.0e-12):
                raise ValueError(
                    f"front_steer_max={front_steer_max!r} rad is past the road_wheel_angle_max="
                    f"{veh.road_wheel_angle_max!r} rad of {role} {veh.name!r} (the steering rack's end stop); allowed: "
                    f"front_steer_max <= road_wheel_angle_max"
                )
        fe = self.friction_estimator
        self.vc[:] = V.vehicle_config(physics_dt, 1, self.sensors, self.ekf, fe.mode,
                                      fe.nominal, fe.bias, fe.lag_s)
        f = self.front
        f[K.FA_MAX] = front_steer_max
        f[K.FA_RATE] = front_steer_rate_max
        f[K.FA_TAU] = front_steer_time_constant
        f[K.FA_VFLOOR] = self.plant.min_speed + 2.0

    def reset_state(
        self, position: Sequence[float] | np.ndarray, heading: float, speed: float, mu: float = 1.0,
        target_speed: float | None = None, key: int = 0, episode: int = 0,
    ) -> None:
        """Place the vehicle: straight driving at ``speed``, actuators centred, EKF at
        (0, 0, speed), time 0; sensor noise and per-episode biases from (``key``,
        ``episode``)."""
        if not speed >= self.plant.min_speed:
            raise ValueError(
                f"speed={speed!r} m/s is below the model's min_speed {self.plant.min_speed} m/s"
            )
        pos = (float(position[0]), float(position[1]))
        self.x[:] = 0.0
        self.x[L.X_VX] = speed
        self.x[L.X_X] = pos[0]
        self.x[L.X_Y] = pos[1]
        self.x[L.X_PSI] = heading
        self.aux[:] = 0.0
        self.aux[K.VA_MU] = mu
        self.aux[K.VA_VT] = speed if target_speed is None else target_speed
        self.noise_key = np.int64(key)
        self.noise_episode = np.int64(episode)
        V.instrumented_reset_row(
            self.x, self.act_state, self.xh, self.P, self.ecu, self.out, self.envelope, 0.0,
            self.aux[K.VA_VT], 0.0, mu, self.p, self.pn, self.vc, self.noise_key,
            self.noise_episode,
        )
        self.crashed = False
        self.impact = None
        self.history.clear()
        self._lane_cache = None
        self._time_debt = 0.0

    # ---- highway-env's state attributes, as views of the physics state ----------------------
    @property
    def position(self) -> np.ndarray:
        """CoG position (X, Y) [m] (a view of the physics state)."""
        return self.x[L.X_X : L.X_Y + 1]

    @position.setter
    def position(self, value: Sequence[float]) -> None:
        self.x[L.X_X : L.X_Y + 1] = value

    @property
    def heading(self) -> float:
        """Yaw angle psi [rad]."""
        return float(self.x[L.X_PSI])

    @heading.setter
    def heading(self, value: float) -> None:
        self.x[L.X_PSI] = value

    @property
    def speed(self) -> float:
        """Longitudinal speed v_x [m/s]."""
        return float(self.x[L.X_VX])

    @speed.setter
    def speed(self, value: float) -> None:
        self.x[L.X_VX] = value

    @property
    def velocity(self) -> np.ndarray:
        """World-frame velocity of the CoG [m/s] (with the sideslip, unlike highway-env's)."""
        c, s = math.cos(self.x[L.X_PSI]), math.sin(self.x[L.X_PSI])
        vx, vy = self.x[L.X_VX], self.x[L.X_VY]
        return np.array([vx * c - vy * s, vx * s + vy * c])

    def _pose(self) -> tuple[float, float, float]:
        return float(self.x[L.X_X]), float(self.x[L.X_Y]), float(self.x[L.X_PSI])

    def _lane(self) -> tuple[Any, Any]:
        key = self._pose()
        if self._lane_cache is None or self._lane_cache[0] != key:
            if self.road is None:
                self._lane_cache = (key, None, None)
            else:
                idx = self.road.network.get_closest_lane_index(self.position, self.heading)
                self._lane_cache = (key, idx, self.road.network.get_lane(idx))
        return self._lane_cache[1], self._lane_cache[2]

    @property
    def lane_index(self) -> Any:
        """highway-env's nearest lane (computed when read; not the reference route)."""
        return self._lane()[0]

    @lane_index.setter
    def lane_index(self, value: Any) -> None:
        lane = self.road.network.get_lane(value) if (self.road is not None and value) else None
        self._lane_cache = (self._pose(), value, lane)

    @property
    def lane(self) -> Any:
        """The lane of :attr:`lane_index`."""
        return self._lane()[1]

    @lane.setter
    def lane(self, value: Any) -> None:
        idx = self._lane_cache[1] if self._lane_cache is not None else None
        self._lane_cache = (self._pose(), idx, value)

    # ---- our state, by name ----------------------------------------------------------------
    @property
    def lateral_speed(self) -> float:
        """v_y [m/s]."""
        return float(self.x[L.X_VY])

    @property
    def yaw_rate(self) -> float:
        """r [rad/s]."""
        return float(self.x[L.X_R])

    @property
    def beta(self) -> float:
        """Sideslip angle [rad]."""
        return float(self.out[L.O_BETA])

    @property
    def front_steering(self) -> float:
        """Applied front road-wheel angle [rad]."""
        return float(self.aux[K.VA_DF] + self.act_state[L.A_OVERLAY])

    @property
    def rear_steering(self) -> float:
        """Applied rear road-wheel angle [rad]."""
        return float(self.act_state[L.A_REAR])

    @property
    def time(self) -> float:
        """Simulated time since the reset [s]."""
        return float(self.aux[K.VA_T])

    @property
    def estimate(self) -> np.ndarray:
        """EKF estimate (beta [rad], r [rad/s], v_x [m/s]); the filter's cornering-stiffness
        scale is :attr:`stiffness_scale_estimate`."""
        return self.xh[:3].copy()

    @property
    def stiffness_scale_estimate(self) -> float:
        """The EKF's estimate of the plant's cornering stiffness over the nominal one [-]."""
        return float(self.xh[3])

    @property
    def mu_observed(self) -> float:
        """The friction value the ECU is given [-]."""
        return float(self.ecu[V.E_MU_OBS])

    # ---- highway-env's stepping interface ---------------------------------------------------
    def act(self, action: dict | str | None = None) -> None:
        """Store the commands (see the class docstring) to be held by :meth:`step`."""
        if action:
            if not isinstance(action, Mapping):
                raise ValueError(f"action={action!r} must be a dict (steering, rear_steering, "
                                 "acceleration)")
            unknown = set(action) - set(_ACTION_KEYS)
            if unknown:
                raise ValueError(f"action: unknown key(s) {sorted(unknown)}; valid: "
                                 f"{list(_ACTION_KEYS)}")
            self.action = {**self.action, **action}

    def set_commands(self, steering: float, rear_steering: float,
                     acceleration: float | None) -> None:
        """Load the commands into the physics state (and into :attr:`action`)."""
        self.action = {"steering": steering, "rear_steering": rear_steering,
                       "acceleration": acceleration}
        aux = self.aux
        aux[K.VA_CMD_F] = steering
        aux[K.VA_CMD_R] = rear_steering
        aux[K.VA_LONG] = 0.0 if acceleration is None else 1.0
        aux[K.VA_CMD_A] = 0.0 if acceleration is None else acceleration

    def step(self, dt: float) -> None:
        """Integrate the physics over ``dt`` [s] with the commands of :meth:`act` held.

        The physics runs at its fixed step; a ``dt`` that is not a whole number of physics
        steps (highway-env's 1/15 s) carries the remainder over to the next call, so the
        simulated time follows the caller's clock to within one physics step.
        """
        a = self.action
        acc = a.get("acceleration")
        self.set_commands(float(a.get("steering", 0.0) or 0.0),
                          float(a.get("rear_steering", 0.0) or 0.0),
                          None if acc is None else float(acc))
        h = float(self.vc[V.VC_DT])
        self._time_debt += float(dt)
        n = math.floor(self._time_debt / h + 1.0e-9)
        self._time_debt -= n * h
        if n > 0:
            K.vehicle_advance(
                self.x, self.act_state, self.xh, self.P, self.ecu, self.out, self.envelope,
                self.aux, self.p, self.pn, self.vc, self.front, self.noise_key,
                self.noise_episode, np.int64(n),
            )
        self.on_state_update()

    def on_state_update(self) -> None:
        """highway-env's hook after a step: the lane is found lazily; history if recorded."""
        self._lane_cache = None
        if self.road is not None and self.road.record_history:
            snap = Vehicle(None, self.position.copy(), self.heading, self.speed)
            snap.color = self.color
            self.history.appendleft(snap)

    def clip_actions(self) -> None:
        """The actuators limit the commands (nothing to clip here)."""
