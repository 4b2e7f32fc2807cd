"""Named, fixed evaluation scenarios (reproducible maneuvers) and the validation set.

Each scenario is a function of the vehicle (ISO 7401 and FMVSS 126 scale their steering
amplitude from the vehicle's linear response) returning a :class:`~fourws_gym.maneuvers.Maneuver`.

========================  ===========================================================
name                      maneuver
========================  ===========================================================
seed000_dry               60 km/h, 86 deg steering-wheel step (500 deg/s), mu 1.0
seed000_wet               the same at mu 0.5 (the case where the driver's steer alone
                          saturates the front axle)
iso7401_step              ISO 7401 step steer at 80 km/h, amplitude for a_y = 4 m/s^2 in
                          the linear range, 500 deg/s, mu 1.0
fmvss126_swd              FMVSS 126 sine with dwell, 0.7 Hz, 500 ms dwell, 80 km/h, at its
                          largest amplitude max(6.5 A, 270 deg) (capped at 300 deg), mu 1.0
fmvss126_swd_5a           the same at 5 A (A: steer for 0.3 g, linear model)
iso3888_2_lane_change     ISO 3888-2 double lane change at 80 km/h, mu 1.0, steered by the
                          preview driver model
low_mu_sine               70 km/h, 45 deg sine at 0.5 Hz, mu 0.3
mu_jump                   80 km/h, 40 deg step, mu 1.0 -> 0.4 at 2.5 s (mid-corner)
straight                  100 km/h, zero steering, mu 1.0, 10 s (yaw drift check)
========================  ===========================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from fourws_gym import maneuvers as M
from fourws_gym.params import GRAVITY, VehicleParams

__all__ = [
    "EVALUATION_SCENARIOS",
    "SCENARIOS",
    "fmvss126_amplitude_deg",
    "fmvss126_maneuver",
    "make_scenario",
    "maneuver_from_series",
    "steer_for_lateral_accel_deg",
]


def steer_for_lateral_accel_deg(vehicle: VehicleParams, speed: float, ay: float) -> float:
    """Steering-wheel angle [deg] giving steady-state lateral acceleration ``ay`` [m/s^2] at
    ``speed`` [m/s] in the linear model: delta_f = l (1 + K v^2) a_y / v^2."""
    delta = vehicle.wheelbase * (1.0 + vehicle.understeer_gradient * speed**2) * ay / speed**2
    return math.degrees(vehicle.steering_ratio * delta)


def fmvss126_amplitude_deg(vehicle: VehicleParams, factor: float | None = None) -> float:
    """FMVSS 126 steering amplitude [deg]: ``factor`` x A, or (None) the largest of the test
    series, max(6.5 A, 270 deg) capped at 300 deg. A is the steering-wheel angle for 0.3 g at
    80 km/h (linear model; the standard measures it in a slowly increasing steer test)."""
    a = steer_for_lateral_accel_deg(vehicle, 80.0 / 3.6, 0.3 * GRAVITY)
    if factor is not None:
        return factor * a
    return min(max(6.5 * a, 270.0), 300.0)


def fmvss126_maneuver(vehicle: VehicleParams, factor: float | None = None) -> M.Maneuver:
    """FMVSS 126 sine with dwell at 80 km/h (see :func:`fmvss126_amplitude_deg`)."""
    amp = fmvss126_amplitude_deg(vehicle, factor)
    label = "max" if factor is None else f"{factor:g}A"
    return M.Maneuver(
        M.sine_with_dwell(amp, 0.7, 0.5, t0=0.5),
        M.SpeedProfile.from_kmh(80.0),
        M.FrictionProfile(1.0),
        duration=5.0,
        name=f"fmvss126_swd ({label}, {amp:.0f} deg)",
    )


def _seed000(mu: float, name: str) -> Callable[[VehicleParams], M.Maneuver]:
    def make(vehicle: VehicleParams) -> M.Maneuver:
        return M.Maneuver(
            M.step_steer(86.0, 500.0, t0=0.5), M.SpeedProfile.from_kmh(60.0),
            M.FrictionProfile(mu), duration=5.0, name=name,
        )

    return make


def _iso7401(vehicle: VehicleParams) -> M.Maneuver:
    amp = steer_for_lateral_accel_deg(vehicle, 80.0 / 3.6, 4.0)
    return M.Maneuver(
        M.step_steer(amp, 500.0, t0=0.5), M.SpeedProfile.from_kmh(80.0), M.FrictionProfile(1.0),
        duration=4.0, name="iso7401_step",
    )


def _lane_change(vehicle: VehicleParams) -> M.Maneuver:
    x, y = M.iso3888_2_path(vehicle_width=max(vehicle.track + 0.3, 1.5))
    return M.Maneuver(
        M.path_following(x, y, preview_time_s=0.5, x0=-30.0), M.SpeedProfile.from_kmh(80.0),
        M.FrictionProfile(1.0), duration=5.5, name="iso3888_2_lane_change",
    )


def _low_mu_sine(vehicle: VehicleParams) -> M.Maneuver:
    return M.Maneuver(
        M.sine_steer(45.0, 0.5, t0=0.5), M.SpeedProfile.from_kmh(70.0), M.FrictionProfile(0.3),
        duration=6.0, name="low_mu_sine",
    )


def _mu_jump(vehicle: VehicleParams) -> M.Maneuver:
    return M.Maneuver(
        M.step_steer(40.0, 300.0, t0=0.5), M.SpeedProfile.from_kmh(80.0),
        M.FrictionProfile(1.0, mu_after=0.4, t_jump=2.5), duration=6.0, name="mu_jump",
    )


def _straight(vehicle: VehicleParams) -> M.Maneuver:
    return M.Maneuver(
        M.constant_steer(0.0), M.SpeedProfile.from_kmh(100.0), M.FrictionProfile(1.0),
        duration=10.0, name="straight",
    )


SCENARIOS: dict[str, Callable[[VehicleParams], M.Maneuver]] = {
    "seed000_dry": _seed000(1.0, "seed000_dry"),
    "seed000_wet": _seed000(0.5, "seed000_wet"),
    "iso7401_step": _iso7401,
    "fmvss126_swd": lambda v: fmvss126_maneuver(v, None),
    "fmvss126_swd_5a": lambda v: fmvss126_maneuver(v, 5.0),
    "iso3888_2_lane_change": _lane_change,
    "low_mu_sine": _low_mu_sine,
    "mu_jump": _mu_jump,
    "straight": _straight,
}

# the suite the benchmark reports (the straight road is its own check)
EVALUATION_SCENARIOS = (
    "seed000_dry",
    "seed000_wet",
    "iso7401_step",
    "fmvss126_swd",
    "iso3888_2_lane_change",
    "low_mu_sine",
)


def make_scenario(name: str, vehicle: VehicleParams) -> M.Maneuver:
    """The named scenario for ``vehicle``.

    :param name: one of :data:`SCENARIOS`
    :param vehicle: the nominal vehicle
    """
    if name not in SCENARIOS:
        raise ValueError(
            f"scenario={name!r} is not known; valid: {['random', *sorted(SCENARIOS)]}"
        )
    try:
        return SCENARIOS[name](vehicle)
    except ValueError as exc:
        raise ValueError(f"scenario {name!r} cannot be built for vehicle {vehicle.name!r}: {exc}") from exc


_SERIES_KEYS = {"t_s", "steering_wheel_deg", "speed_kmh", "mu", "duration"}


def maneuver_from_series(spec: Mapping[str, Any]) -> M.Maneuver:
    """Maneuver from user time series: ``t_s`` with ``steering_wheel_deg`` (arrays), ``speed_kmh``
    and ``mu`` (scalars or arrays on the same ``t_s``), optional ``duration`` [s]."""
    unknown = sorted(set(spec) - _SERIES_KEYS)
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {unknown}; valid: {sorted(_SERIES_KEYS)}")
    if "t_s" not in spec or "steering_wheel_deg" not in spec:
        raise ValueError("scenario: a time-series scenario needs t_s and steering_wheel_deg")
    t = np.asarray(spec["t_s"], dtype=float)
    steering = M.table_steer(t, np.asarray(spec["steering_wheel_deg"], dtype=float))
    sp = spec.get("speed_kmh", 80.0)
    speed = (
        M.SpeedProfile.from_series(t, np.asarray(sp, dtype=float))
        if np.ndim(sp) else M.SpeedProfile.from_kmh(float(sp))
    )
    mu = spec.get("mu", 1.0)
    friction = (
        M.FrictionProfile.from_series(t, np.asarray(mu, dtype=float))
        if np.ndim(mu) else M.FrictionProfile(float(mu))
    )
    duration = float(spec.get("duration", float(t[-1])))
    return M.Maneuver(steering, speed, friction, duration, name="time_series")
