"""The interface spec of the envs: observation and action names, scales, mirror signs,
actuator modes and the info columns, in one place.

Controllers, the mirror maps, the task kernel and FourWSTrack-v0 read these tables instead
of hard-coded indices::

    from fourws_gym.spec import FOURWS_OBS, decode_observation
    FOURWS_OBS.index("yaw_rate_ref")            # 9
    d = decode_observation(obs, vehicle)         # SI values by name

Mirror signs: the left-right mirror (the world reflected about the vehicle's x axis) flips
every lateral quantity (beta, r, a_y, steer angles, yaw moment, r_ref, signed utilizations,
lateral offsets, heading errors, curvatures): sign -1; speed, friction, a_x, the envelope
margin and edge distances keep their value (sign +1, the two edge distances swap places).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fourws_gym.physics import layout as L

__all__ = [
    "ACTION_NAMES",
    "ACTUATOR_MODES",
    "FOURWS_OBS",
    "FOURWS_OBS_HIGH",
    "FOURWS_OBS_INNOVATION",
    "FOURWS_OBS_LOW",
    "INFO_BOOL",
    "INFO_NAMES",
    "MU_OBSERVATION_MODES",
    "OBS_LIMIT",
    "TRACK_OBS",
    "ObservationSpec",
    "action_limits",
    "decode_observation",
    "fourws_observation_spec",
]

OBS_LIMIT = 5.0  # every normalized observation component is clipped to +-OBS_LIMIT

# normalization scales shared by FourWS-v0 and FourWSTrack-v0 [SI units per observation unit]
BETA_SCALE = math.radians(10.0)  # [rad]
YAW_RATE_SCALE = 1.0  # [rad/s]
SPEED_SCALE = 40.0  # [m/s]
ACCEL_SCALE = 10.0  # [m/s^2]
DELTA_SCALE = 0.15  # [rad]
INNOVATION_SCALE = 1.0  # [m/s^2]

# actuator modes: which actuators (physics.layout A_* indices) the agent commands
ACTUATOR_MODES: dict[str, tuple[int, ...]] = {
    "rear": (L.A_REAR,),
    "front_rear": (L.A_OVERLAY, L.A_REAR),
    "front_rear_yaw": (L.A_OVERLAY, L.A_REAR, L.A_MZ),
}
ACTION_NAMES = ("front_overlay", "rear_steer", "yaw_moment")  # by actuator index A_*

# the friction value the ECU (the EKF and the observation) is given
MU_OBSERVATION_MODES = {"true": 0, "estimate": 1, "nominal": 2}


@dataclass(frozen=True)
class ObservationSpec:
    """Names, scales and mirror signs of an observation vector.

    :param names: component names, in order
    :param scales: SI value of one observation unit; ``None`` where the scale is the
        vehicle's actuator limit (see :func:`decode_observation`)
    :param units: unit of the SI value
    :param mirror: +1 (kept) or -1 (flipped) under the left-right mirror
    :param descriptions: one line per component (the env docstrings' tables)
    """

    names: tuple[str, ...]
    scales: tuple[float | None, ...]
    units: tuple[str, ...]
    mirror: tuple[float, ...]
    descriptions: tuple[str, ...]

    def __post_init__(self) -> None:
        n = len(self.names)
        if not (len(self.scales) == len(self.units) == len(self.mirror) == len(self.descriptions) == n):
            raise ValueError("ObservationSpec: every column must have one entry per name")

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of component ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"observation {name!r} is not one of {list(self.names)}") from None

    @property
    def mirror_signs(self) -> np.ndarray:
        """The mirror signs as a float64 array."""
        return np.asarray(self.mirror, dtype=np.float64)


_FOURWS_ROWS: tuple[tuple[str, float | None, str, float, str], ...] = (
    ("beta_hat", BETA_SCALE, "rad", -1, "EKF sideslip beta_hat, / 10 deg"),
    ("yaw_rate_hat", YAW_RATE_SCALE, "rad/s", -1, "EKF yaw rate r_hat, / 1 rad/s"),
    ("vx_hat", SPEED_SCALE, "m/s", 1, "EKF speed vx_hat, / 40 m/s"),
    ("ay_measured", ACCEL_SCALE, "m/s^2", -1, "measured lateral acceleration, / 10 m/s^2"),
    ("yaw_rate_measured", YAW_RATE_SCALE, "rad/s", -1, "measured yaw rate, / 1 rad/s"),
    ("delta_f_driver", DELTA_SCALE, "rad", -1, "driver's front road-wheel angle, / 0.15 rad"),
    ("delta_r", None, "rad", -1, "current rear steer angle, / rear limit"),
    ("front_overlay", None, "rad", -1, "current front overlay, / overlay limit (0 if none)"),
    ("yaw_moment", None, "N m", -1, "current yaw moment of the actuator, / yaw-moment limit (0 if none)"),
    ("yaw_rate_ref", YAW_RATE_SCALE, "rad/s", -1, "driver's intended yaw rate r_ref, / 1 rad/s"),
    ("front_utilization", 1.0, "-", -1, "front utilization alpha_f / alpha_f,sat (estimated, signed)"),
    ("rear_utilization", 1.0, "-", -1, "rear utilization alpha_r / alpha_r,sat (estimated, signed)"),
    ("yaw_utilization", 1.0, "-", -1, "yaw utilization r / r_max (estimated, signed)"),
    ("envelope_margin_hat", 1.0, "-", 1, "envelope margin 1 - max(abs(10..12)) (estimated, <= 1)"),
    ("mu_observed", 1.0, "-", 1, "friction value the controller is given"),
    ("ax_measured", ACCEL_SCALE, "m/s^2", 1, "measured longitudinal acceleration, / 10 m/s^2"),
)
_INNOVATION_ROW = (
    "ay_innovation", INNOVATION_SCALE, "m/s^2", -1.0,
    "EKF a_y innovation (measured - predicted), low-passed over 0.1 s, / 1 m/s^2",
)

FOURWS_OBS = ObservationSpec(*(tuple(col) for col in zip(*_FOURWS_ROWS)))
"""FourWS-v0's observation (16 components)."""

FOURWS_OBS_INNOVATION = ObservationSpec(*(tuple(col) for col in zip(*_FOURWS_ROWS, _INNOVATION_ROW)))
"""FourWS-v0's observation with ``observe_innovation=True`` (17 components: :data:`FOURWS_OBS`,
then the ECU's low-passed a_y innovation)."""


# the range the task kernel clips each observation component to (one loop over these), inside
# the declared observation space Box(-OBS_LIMIT, OBS_LIMIT); the estimated envelope margin is
# at most 1 by construction (1 - max |utilization|)
FOURWS_OBS_LOW = np.full(len(FOURWS_OBS_INNOVATION), -OBS_LIMIT)
FOURWS_OBS_HIGH = np.array([1.0 if n == "envelope_margin_hat" else OBS_LIMIT for n in FOURWS_OBS_INNOVATION.names])


def fourws_observation_spec(width: int) -> ObservationSpec:
    """The spec of a FourWS-v0 observation of ``width`` components: :data:`FOURWS_OBS` (16) or
    :data:`FOURWS_OBS_INNOVATION` (17, ``observe_innovation=True``)."""
    for spec in (FOURWS_OBS, FOURWS_OBS_INNOVATION):
        if width == len(spec):
            return spec
    raise ValueError(
        f"a FourWS-v0 observation has {len(FOURWS_OBS)} components ({len(FOURWS_OBS_INNOVATION)} with "
        f"observe_innovation=True), got {width}"
    )

# the columns of FourWS-v0's info row (vector env: one array per name); FourWSTrack-v0
# appends its own
INFO_NAMES = (
    "beta", "yaw_rate", "vx", "beta_hat", "yaw_rate_hat", "vx_hat", "delta_f", "delta_r",
    "yaw_rate_ref", "mu", "inside_envelope", "envelope_margin", "cost", "Fyf", "Fyr", "t",
    "ay", "delta_f_driver", "front_overlay", "yaw_moment", "envelope_margin_fws", "alpha_f",
    "alpha_r", "x", "y", "psi", "steering_wheel", "yaw_rate_ref_observed", "mu_observed",
    "Fzf", "Fzr", "envelope_margin_hat", "alpha_f_sat", "alpha_r_sat", "yaw_rate_max",
    "yaw_rate_ref_linear", "ay_measured", "yaw_rate_measured", "ax_measured",
    "front_utilization_hat", "rear_utilization_hat", "yaw_utilization_hat", "beta_observed",
    "yaw_rate_observed", "vx_observed", "ax", "ay_innovation_raw", "ay_innovation",
    "yaw_moment_actuator",
)
INFO_BOOL = ("inside_envelope",)


def action_limits(vehicle: Any) -> np.ndarray:
    """(front overlay [rad], rear steer [rad], yaw moment [N m]) limits of ``vehicle``, in
    actuator order (A_*): the SI value of action 1.0."""
    act = vehicle.actuators
    return np.array([act.front_overlay_max, act.rear_steer_max, act.yaw_moment_max])


def decode_observation(obs: np.ndarray, vehicle: Any) -> dict[str, np.ndarray]:
    """FourWS-v0 observations (..., 16) or (..., 17) (``observe_innovation=True``) in SI
    units, by component name.

    :param obs: normalized observation(s)
    :param vehicle: the nominal :class:`~fourws_gym.params.VehicleParams` (actuator limits)
    :return: name -> array of shape ``obs.shape[:-1]``
    """
    o = np.asarray(obs, dtype=np.float64)
    if o.ndim == 0 or o.shape[-1] not in (len(FOURWS_OBS), len(FOURWS_OBS_INNOVATION)):
        raise ValueError(
            f"observation has shape {o.shape}, expected (..., {len(FOURWS_OBS)}) or (..., "
            f"{len(FOURWS_OBS_INNOVATION)}) (observe_innovation=True)"
        )
    spec = fourws_observation_spec(o.shape[-1])
    if not np.all(np.isfinite(o)):
        raise ValueError("observation contains NaN or inf")
    lim = action_limits(vehicle)
    scale_of = {"delta_r": lim[L.A_REAR], "front_overlay": lim[L.A_OVERLAY], "yaw_moment": lim[L.A_MZ]}
    out = {}
    for j, (name, scale) in enumerate(zip(spec.names, spec.scales)):
        s = scale_of[name] if scale is None else scale
        out[name] = o[..., j] * s
    return out

# FourWSTrack-v0's observation: 19 components, then the route curvature at each of the env's
# preview distances (scale and mirror sign of "route_curvature"); the edge distances swap
# places under the mirror
_TRACK_ROWS: tuple[tuple[str, float | None, str, float, str], ...] = (
    ("beta_hat", BETA_SCALE, "rad", -1, "EKF sideslip beta_hat, / 10 deg"),
    ("yaw_rate_hat", YAW_RATE_SCALE, "rad/s", -1, "EKF yaw rate r_hat, / 1 rad/s"),
    ("vx_hat", SPEED_SCALE, "m/s", 1, "EKF speed vx_hat, / 40 m/s"),
    ("ay_measured", ACCEL_SCALE, "m/s^2", -1, "measured lateral acceleration, / 10 m/s^2"),
    ("yaw_rate_measured", YAW_RATE_SCALE, "rad/s", -1, "measured yaw rate, / 1 rad/s"),
    ("ax_measured", ACCEL_SCALE, "m/s^2", 1, "measured longitudinal acceleration, / 10 m/s^2"),
    ("delta_f", None, "rad", -1, "front road-wheel angle, / action.front_steer_max"),
    ("delta_r", None, "rad", -1, "rear road-wheel angle, / the vehicle's rear steer limit"),
    ("front_utilization", 1.0, "-", -1, "front utilization alpha_f / alpha_f,sat (estimated, signed)"),
    ("rear_utilization", 1.0, "-", -1, "rear utilization alpha_r / alpha_r,sat (estimated, signed)"),
    ("yaw_utilization", 1.0, "-", -1, "yaw utilization r / r_max (estimated, signed)"),
    ("envelope_margin_hat", 1.0, "-", 1, "envelope margin 1 - max(abs(8..10)) (estimated, <= 1)"),
    ("mu_observed", 1.0, "-", 1, "friction value the controller is given"),
    ("target_speed", SPEED_SCALE, "m/s", 1, "target speed, / 40 m/s"),
    ("lateral_error", 2.0, "m", -1, "lateral offset from the route e_y (left positive), / 2 m"),
    ("heading_error", 0.5, "rad", -1, "heading error psi - psi_route, / 0.5 rad"),
    ("left_edge_distance", 5.0, "m", 1, "distance to the left road edge, / 5 m"),
    ("right_edge_distance", 5.0, "m", 1, "distance to the right road edge, / 5 m"),
    ("route_curvature", 0.05, "1/m", -1, "route curvature at the car (left positive), / 0.05 1/m"),
)

TRACK_OBS = ObservationSpec(*(tuple(col) for col in zip(*_TRACK_ROWS)))
"""FourWSTrack-v0's observation without the curvature preview (19 components)."""
