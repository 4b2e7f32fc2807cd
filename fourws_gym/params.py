"""Frozen, validated parameter dataclasses: vehicle, tire, actuators, sensors and EKF.

All values are SI (kg, m, s, rad, N). Cornering stiffnesses are positive axle values
(DESIGN.md conventions). The presets ship inside the package
(``fourws_gym/presets/vehicles/*.yaml``, package data read with :mod:`importlib.resources`)
and load by name with :func:`load_vehicle`, as do a user's own YAML files; loading is strict
(see :mod:`fourws_gym.config`: every key, no unknown ones).

Example::

    from fourws_gym.params import load_vehicle
    sedan = load_vehicle("sedan")
    sedan.understeer_gradient  # K [s^2/m^2], r_ss = v delta / (l (1 + K v^2))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fourws_gym.config import check_range, from_dict, read_yaml
from fourws_gym.physics import layout as L
from fourws_gym.physics.common import GRAVITY, MAX_STEERING_WHEEL, understeer_gradient
from fourws_gym.physics.ekf import MEASUREMENT_STD_MIN

PRESETS = resources.files("fourws_gym") / "presets" / "vehicles"

# validated range of VehicleParams.road_wheel_angle_max [rad]: with the front overlay (<= 20 deg)
# and the rear steer (<= 20 deg) the cosines of the two axles' angles add up to > 1.1, which
# keeps the two-track yaw-moment split (physics.common.yaw_force_difference) well defined
ROAD_WHEEL_ANGLE_RANGE = (math.radians(5.0), math.radians(60.0))

TireModel = Literal["linear", "brush", "unitire"]
ChassisModel = Literal["single_track", "two_track"]

__all__ = [
    "GRAVITY",
    "ActuatorParams",
    "EKFParams",
    "SensorParams",
    "TireParams",
    "VehicleParams",
    "available_vehicles",
    "load_vehicle",
    "preset_path",
]


@dataclass(frozen=True)
class TireParams:
    """Tire model and its stiffnesses, per axle.

    :param model: ``"linear"`` (F_y = -C alpha), ``"brush"`` (Fiala brush with friction
        reduction kappa from the longitudinal force, seed 000 §3) or ``"unitire"`` (combined
        slip, seed 001 eqs. 1-6)
    :param cornering_stiffness_front: front axle cornering stiffness C_f [N/rad], positive
    :param cornering_stiffness_rear: rear axle cornering stiffness C_r [N/rad], positive
    :param longitudinal_stiffness_front: front axle longitudinal slip stiffness k_x [N per
        unit slip] (UniTire)
    :param longitudinal_stiffness_rear: rear axle longitudinal slip stiffness [N per unit slip]
    :param curvature_factor: UniTire curvature factor E [-] of
        F = 1 - exp(-phi - E phi^2 - (E^2 + 1/12) phi^3)
    """

    model: TireModel
    cornering_stiffness_front: float
    cornering_stiffness_rear: float
    longitudinal_stiffness_front: float
    longitudinal_stiffness_rear: float
    curvature_factor: float

    def __post_init__(self) -> None:
        if self.model not in ("linear", "brush", "unitire"):
            raise ValueError(
                f"model={self.model!r} is not one of ['linear', 'brush', 'unitire']"
            )
        check_range("cornering_stiffness_front", self.cornering_stiffness_front, 1.0e3, 2.0e6)
        check_range("cornering_stiffness_rear", self.cornering_stiffness_rear, 1.0e3, 2.0e6)
        check_range("longitudinal_stiffness_front", self.longitudinal_stiffness_front, 1.0e3, 1.0e7)
        check_range("longitudinal_stiffness_rear", self.longitudinal_stiffness_rear, 1.0e3, 1.0e7)
        check_range("curvature_factor", self.curvature_factor, -2.0, 2.0)

    @property
    def code(self) -> int:
        """Integer code of the model used by the kernels."""
        return {"linear": L.TIRE_LINEAR, "brush": L.TIRE_BRUSH, "unitire": L.TIRE_UNITIRE}[
            self.model
        ]


@dataclass(frozen=True)
class ActuatorParams:
    """Steering and yaw-moment actuators: angle/moment limit, rate limit, first-order lag.

    Each actuator follows u' = clip((u_cmd - u) / tau, -rate, rate), u in [-max, max]
    (integrated exactly for the lag, per substep, see :func:`fourws_gym.physics.vehicle.actuator_update`).

    :param rear_steer_max: rear road-wheel angle limit [rad]
    :param rear_steer_rate_max: rear steer rate limit [rad/s]
    :param rear_steer_time_constant: rear steer lag [s]
    :param front_overlay_max: front steer overlay (active front steering) limit [rad]
    :param front_overlay_rate_max: overlay rate limit [rad/s]
    :param front_overlay_time_constant: overlay lag [s]
    :param yaw_moment_max: active yaw moment limit [N m]; 0 means the vehicle has none
    :param yaw_moment_rate_max: yaw moment rate limit [N m/s]
    :param yaw_moment_time_constant: yaw moment lag (motor torque response) [s]
    """

    rear_steer_max: float
    rear_steer_rate_max: float
    rear_steer_time_constant: float
    front_overlay_max: float
    front_overlay_rate_max: float
    front_overlay_time_constant: float
    yaw_moment_max: float
    yaw_moment_rate_max: float
    yaw_moment_time_constant: float

    def __post_init__(self) -> None:
        check_range("rear_steer_max", self.rear_steer_max, 0.0, math.radians(20.0))
        check_range("rear_steer_rate_max", self.rear_steer_rate_max, 0.0, 10.0, low_inclusive=False)
        check_range("rear_steer_time_constant", self.rear_steer_time_constant, 1.0e-3, 2.0)
        check_range("front_overlay_max", self.front_overlay_max, 0.0, math.radians(20.0))
        check_range(
            "front_overlay_rate_max", self.front_overlay_rate_max, 0.0, 10.0, low_inclusive=False
        )
        check_range("front_overlay_time_constant", self.front_overlay_time_constant, 1.0e-3, 2.0)
        check_range("yaw_moment_max", self.yaw_moment_max, 0.0, 2.0e4)
        check_range("yaw_moment_rate_max", self.yaw_moment_rate_max, 0.0, 1.0e6, low_inclusive=False)
        check_range("yaw_moment_time_constant", self.yaw_moment_time_constant, 1.0e-3, 2.0)


@dataclass(frozen=True)
class VehicleParams:
    """A vehicle: chassis geometry and inertia, tires, actuators.

    :param name: preset name
    :param model: ``"single_track"`` (axle forces, seed 000 §1) or ``"two_track"`` (per-wheel
        loads and forces, active yaw moment M_D from left/right drive-force difference,
        seed 001 eqs. 7-8)
    :param mass: m [kg]
    :param yaw_inertia: I_z [kg m^2]
    :param cg_to_front_axle: a [m]
    :param cg_to_rear_axle: b [m]
    :param cg_height: h [m], longitudinal (and, two-track, lateral) load transfer
    :param track: d [m]
    :param steering_ratio: steering-wheel angle / front road-wheel angle [-]
    :param drive_split_front: share of a positive (driving) longitudinal force on the front
        axle [-]
    :param brake_split_front: share of a negative (braking) longitudinal force on the front
        axle [-]
    :param roll_stiffness_front_share: share of the lateral load transfer taken by the front
        axle (two-track only) [-]
    :param min_speed: the model is not defined below this speed (slip angles divide by v_x)
        [m/s]; envs terminate below it, the public physics functions raise
    :param tire: tire model and stiffnesses
    :param actuators: steering and yaw-moment actuators
    :param road_wheel_angle_max: the steering rack's end stop: the largest front road-wheel
        angle the driver's steering wheel can give [rad], in [5, 60] deg; default 45 deg, the
        upper end of production racks (35-45 deg), which a steering ratio of 16 (the presets')
        reaches at 720 deg at the wheel, the largest steering-wheel angle a maneuver may
        command. The steering wheel turns at most ``steering_ratio x road_wheel_angle_max``
        (its end stop): an env refuses a maneuver that needs more, the random curriculum and
        the path-following driver stop there. Optional in vehicle files (added after 0.2; a
        file without it gets the default)
    """

    name: str
    model: ChassisModel
    mass: float
    yaw_inertia: float
    cg_to_front_axle: float
    cg_to_rear_axle: float
    cg_height: float
    track: float
    steering_ratio: float
    drive_split_front: float
    brake_split_front: float
    roll_stiffness_front_share: float
    min_speed: float
    tire: TireParams
    actuators: ActuatorParams
    road_wheel_angle_max: float = dataclasses.field(default=math.radians(45.0), metadata={"optional": True})

    def __post_init__(self) -> None:
        if self.model not in ("single_track", "two_track"):
            raise ValueError(f"model={self.model!r} is not one of ['single_track', 'two_track']")
        check_range("mass", self.mass, 50.0, 1.0e4)
        check_range("yaw_inertia", self.yaw_inertia, 5.0, 1.0e5)
        check_range("cg_to_front_axle", self.cg_to_front_axle, 0.05, 5.0)
        check_range("cg_to_rear_axle", self.cg_to_rear_axle, 0.05, 5.0)
        check_range("cg_height", self.cg_height, 0.0, 2.0)
        check_range("track", self.track, 0.3, 3.0)
        check_range("steering_ratio", self.steering_ratio, 1.0, 40.0)
        check_range("drive_split_front", self.drive_split_front, 0.0, 1.0)
        check_range("brake_split_front", self.brake_split_front, 0.0, 1.0)
        check_range("roll_stiffness_front_share", self.roll_stiffness_front_share, 0.0, 1.0)
        check_range("min_speed", self.min_speed, 0.5, 20.0)
        check_range("road_wheel_angle_max", self.road_wheel_angle_max, *ROAD_WHEEL_ANGLE_RANGE)
        if not isinstance(self.tire, TireParams):
            raise ValueError(f"tire={self.tire!r} must be a TireParams")
        if not isinstance(self.actuators, ActuatorParams):
            raise ValueError(f"actuators={self.actuators!r} must be an ActuatorParams")

    # ---- derived quantities ----------------------------------------------------------
    @property
    def wheelbase(self) -> float:
        """l = a + b [m]."""
        return self.cg_to_front_axle + self.cg_to_rear_axle

    @property
    def static_load_front(self) -> float:
        """F_zf,static = m g b / l [N]."""
        return self.mass * GRAVITY * self.cg_to_rear_axle / self.wheelbase

    @property
    def static_load_rear(self) -> float:
        """F_zr,static = m g a / l [N]."""
        return self.mass * GRAVITY * self.cg_to_front_axle / self.wheelbase

    @property
    def understeer_gradient(self) -> float:
        """K = m / l^2 (b / C_f - a / C_r) [s^2/m^2]; r_ss = v delta / (l (1 + K v^2))."""
        t = self.tire
        return float(
            understeer_gradient(
                self.mass, self.cg_to_front_axle, self.cg_to_rear_axle,
                t.cornering_stiffness_front, t.cornering_stiffness_rear,
            )
        )

    @property
    def zero_sideslip_speed(self) -> float:
        """Speed where the zero-sideslip rear/front steer ratio changes sign [m/s].

        v_0 = sqrt(C_r b l / (a m)): counter-phase below, in-phase above.
        """
        return math.sqrt(
            self.tire.cornering_stiffness_rear
            * self.cg_to_rear_axle
            * self.wheelbase
            / (self.cg_to_front_axle * self.mass)
        )

    @property
    def steering_wheel_max(self) -> float:
        """The steering wheel's end stop [rad]: ``steering_ratio x road_wheel_angle_max``, at
        most the 720 deg any maneuver may command."""
        return min(self.steering_ratio * self.road_wheel_angle_max, MAX_STEERING_WHEEL)

    @property
    def has_yaw_moment(self) -> bool:
        """Whether the vehicle has an active yaw-moment actuator."""
        return self.actuators.yaw_moment_max > 0.0

    def with_changes(self, **changes: object) -> VehicleParams:
        """Return a validated copy with some fields replaced; ``tire`` and ``actuators`` take
        a dict of the fields to change in them (or a whole ``TireParams`` /
        ``ActuatorParams``)::

            sedan.with_changes(mass=1700.0, tire={"cornering_stiffness_rear": 1.2e5})
        """
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"with_changes: unknown field(s) {unknown}; valid: {sorted(names)}")
        data: dict[str, Any] = {}
        for k, v in changes.items():
            current = getattr(self, k)
            if dataclasses.is_dataclass(current) and isinstance(v, Mapping):
                sub = {f.name: getattr(current, f.name) for f in dataclasses.fields(current)}
                data[k] = from_dict(type(current), {**sub, **v}, f"with_changes({k}=...)")
            else:
                data[k] = v
        full = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return from_dict(VehicleParams, {**full, **data}, "with_changes")

    def to_array(self) -> np.ndarray:
        """Pack into the float64 row the kernels use (layout in :mod:`.physics.layout`)."""
        p = np.zeros(L.NP)
        t, act = self.tire, self.actuators
        p[L.P_M] = self.mass
        p[L.P_IZ] = self.yaw_inertia
        p[L.P_A] = self.cg_to_front_axle
        p[L.P_B] = self.cg_to_rear_axle
        p[L.P_H] = self.cg_height
        p[L.P_TRACK] = self.track
        p[L.P_CF] = t.cornering_stiffness_front
        p[L.P_CR] = t.cornering_stiffness_rear
        p[L.P_KXF] = t.longitudinal_stiffness_front
        p[L.P_KXR] = t.longitudinal_stiffness_rear
        p[L.P_E] = t.curvature_factor
        p[L.P_SPLIT] = self.drive_split_front
        p[L.P_BSPLIT] = self.brake_split_front
        p[L.P_ROLLF] = self.roll_stiffness_front_share
        p[L.P_MODEL] = L.MODEL_TWO_TRACK if self.model == "two_track" else L.MODEL_SINGLE_TRACK
        p[L.P_TIRE] = t.code
        p[L.P_RATIO] = self.steering_ratio
        p[L.P_VMIN] = self.min_speed
        p[L.P_RMAX] = act.rear_steer_max
        p[L.P_RRATE] = act.rear_steer_rate_max
        p[L.P_RTAU] = act.rear_steer_time_constant
        p[L.P_OMAX] = act.front_overlay_max
        p[L.P_ORATE] = act.front_overlay_rate_max
        p[L.P_OTAU] = act.front_overlay_time_constant
        p[L.P_MMAX] = act.yaw_moment_max
        p[L.P_MRATE] = act.yaw_moment_rate_max
        p[L.P_MTAU] = act.yaw_moment_time_constant
        p[L.P_DFMAX] = self.road_wheel_angle_max
        return p


@dataclass(frozen=True)
class SensorParams:
    """Production sensors: lateral accelerometer, yaw-rate gyro, longitudinal accelerometer.

    White Gaussian noise on each; optionally a gyro bias drawn once per episode from
    N(0, gyro_bias_std^2) and held constant.

    :param lateral_accel_noise_std: a_y noise [m/s^2]
    :param yaw_rate_noise_std: r noise [rad/s]
    :param longitudinal_accel_noise_std: a_x noise [m/s^2]
    :param gyro_bias_std: standard deviation of the per-episode gyro bias [rad/s]; 0 = off
    """

    lateral_accel_noise_std: float = 0.1
    yaw_rate_noise_std: float = 0.005
    longitudinal_accel_noise_std: float = 0.1
    gyro_bias_std: float = 0.0

    def __post_init__(self) -> None:
        check_range("lateral_accel_noise_std", self.lateral_accel_noise_std, 0.0, 5.0)
        check_range("yaw_rate_noise_std", self.yaw_rate_noise_std, 0.0, 0.5)
        check_range("longitudinal_accel_noise_std", self.longitudinal_accel_noise_std, 0.0, 5.0)
        check_range("gyro_bias_std", self.gyro_bias_std, 0.0, 0.1)


@dataclass(frozen=True)
class EKFParams:
    """Extended Kalman Filter tuning (seed 000 §2, with an adaptive cornering stiffness):
    x = [beta, r, v_x, theta], z = [a_y, r]; theta scales both axles' cornering stiffness of
    the filter's nominal model (1 at the start of an episode, a random walk, kept in
    [0.5, 1.5]).

    Q and R are diagonal; the values are standard deviations per filter step (Q) and per
    measurement (R).

    :param process_noise_std: per-step process noise of (beta [rad], r [rad/s], v_x [m/s])
    :param measurement_noise_std: measurement noise of (a_y [m/s^2], r [rad/s]), each in
        [1e-6, 100] (:data:`~fourws_gym.physics.ekf.MEASUREMENT_STD_MIN`: a smaller variance is
        lost next to the predicted measurement covariance in double precision)
    :param initial_std: initial estimate standard deviation of (beta, r, v_x)
    :param stiffness_process_noise_std: per-step random-walk noise of theta [-]; 0 turns the
        adaptation off: theta stays 1 and the filter is the fixed-stiffness one exactly
        (``stiffness_initial_std`` is then not used)
    :param stiffness_initial_std: initial standard deviation of theta [-]
    """

    process_noise_std: tuple[float, float, float] = (2.0e-4, 5.0e-3, 2.0e-2)
    measurement_noise_std: tuple[float, float] = (0.1, 0.005)
    initial_std: tuple[float, float, float] = (1.0e-2, 1.0e-2, 0.1)
    stiffness_process_noise_std: float = 1.0e-3
    stiffness_initial_std: float = 0.15

    def __post_init__(self) -> None:
        for name, values, n in (
            ("process_noise_std", self.process_noise_std, 3),
            ("measurement_noise_std", self.measurement_noise_std, 2),
            ("initial_std", self.initial_std, 3),
        ):
            if len(values) != n:
                raise ValueError(f"{name}={values!r} must have {n} entries")
            for i, v in enumerate(values):
                if name == "measurement_noise_std":
                    check_range(f"{name}[{i}]", float(v), MEASUREMENT_STD_MIN, 100.0)
                else:
                    check_range(f"{name}[{i}]", float(v), 0.0, 100.0, low_inclusive=False)
        check_range("stiffness_process_noise_std", self.stiffness_process_noise_std, 0.0, 0.1)
        check_range("stiffness_initial_std", self.stiffness_initial_std, 0.0, 1.0)

    @property
    def adaptive_stiffness(self) -> bool:
        """Whether the filter estimates theta (``stiffness_process_noise_std`` > 0)."""
        return self.stiffness_process_noise_std > 0.0

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance (4x4; beta, r, v_x, theta)."""
        return np.diag(np.square([*self.process_noise_std, self.stiffness_process_noise_std]))

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance (2x2)."""
        return np.diag(np.square(self.measurement_noise_std))

    @property
    def P0(self) -> np.ndarray:
        """Initial covariance (4x4; theta's variance 0 when the adaptation is off)."""
        s_theta = self.stiffness_initial_std if self.adaptive_stiffness else 0.0
        return np.diag(np.square([*self.initial_std, s_theta]))


_VEHICLE_CACHE: dict[tuple[str, int, int], VehicleParams] = {}


def available_vehicles() -> list[str]:
    """Names of the vehicle presets shipped in the package."""
    return sorted(p.name[: -len(".yaml")] for p in PRESETS.iterdir() if p.name.endswith(".yaml"))


def preset_path(name: str) -> Path:
    """The YAML file of the preset ``name`` (inside the installed package).

    :param name: a name in :func:`available_vehicles`
    """
    ref = PRESETS / f"{name}.yaml"
    if not ref.is_file():
        raise ValueError(f"vehicle={name!r} is not a preset; available: {available_vehicles()}")
    with resources.as_file(ref) as path:
        return Path(path)


def load_vehicle(name_or_path: str | Path | VehicleParams) -> VehicleParams:
    """Load a vehicle preset by name (``"sedan"``, ``"4wdev"``) or from a YAML path.

    Files are read strictly (every key, no unknown ones); a file is read again when it
    changed since it was last loaded.

    :param name_or_path: preset name, path to a YAML file, or a ``VehicleParams`` (returned)
    :return: the validated parameters
    """
    if isinstance(name_or_path, VehicleParams):
        return name_or_path
    if not isinstance(name_or_path, str | Path):
        raise ValueError(
            f"vehicle={name_or_path!r} must be a preset name {available_vehicles()}, a path to a "
            f"YAML file or a VehicleParams"
        )
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = preset_path(str(name_or_path))
    try:
        st = path.resolve().stat()
    except OSError as exc:
        raise ValueError(f"vehicle={str(name_or_path)!r}: cannot read {path}: {exc}") from exc
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _VEHICLE_CACHE:
        data = read_yaml(path)
        _VEHICLE_CACHE[key] = from_dict(VehicleParams, data if data is not None else {}, str(path), require_all=True)
    return _VEHICLE_CACHE[key]
