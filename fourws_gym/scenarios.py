"""Named, fixed evaluation scenarios (reproducible maneuvers), the standards' procedures, and
maneuver files.

Each scenario is a function of the vehicle (the standards scale their steering amplitude
from the vehicle's measured response) returning a :class:`~fourws_gym.maneuvers.Maneuver`.

=======================  ===================================================================
name                     maneuver (source)
=======================  ===================================================================
seed000_dry              60 km/h, 86 deg steering-wheel step (500 deg/s), mu 1.0 (seed 000 §5)
seed000_wet              the same at mu 0.5 (the driver's steer alone saturates the front axle)
iso7401_step             ISO 7401 step steer at 80 km/h, amplitude for a_y = 4 m/s^2 in the
                         linear range, 500 deg/s, mu 1.0 (ISO 7401:2011 §7.3)
fmvss126_swd             FMVSS 126 sine with dwell (49 CFR 571.126 S7.9), 0.7 Hz, 500 ms dwell,
                         80 km/h, throttle released at the beginning of steer, at the series'
                         largest amplitude max(6.5 A, 270 deg) (at most 300 deg); A from the
                         slowly increasing steer test (:func:`slowly_increasing_steer`)
fmvss126_swd_5a          the same at 5 A (the first amplitude of the responsiveness criterion)
fishhook_56, _80         NHTSA fishhook 1a (49 CFR 575.105, DOT HS 809 513): 6.5 A at 720 deg/s,
                         0.25 s dwell, reversal, 3 s hold; entry 56 / 80 km/h (35 / 50 mph),
                         throttle released at the beginning of steer
iso3888_2_lane_change    ISO 3888-2 double lane change at 80 km/h, mu 1.0, preview driver model
low_mu_sine              70 km/h, 45 deg sine at 0.5 Hz, mu 0.3
mu_jump                  80 km/h, 40 deg step, mu 1.0 -> 0.4 at 2.5 s
friction_drop            steady turn at 80 km/h at 0.65 of the grip limit of mu 0.9, then mu
                         0.4 from 2.0 s: the corner suddenly needs 1.5x the grip left
slalom                   18 m cone slalom at 65 km/h, mu 1.0, preview driver, the path's peak
                         lateral acceleration 0.85 mu g
straight                 100 km/h, zero steering, mu 1.0, 10 s (yaw drift check)
=======================  ===================================================================

:func:`fmvss126_series` builds the standard's whole amplitude series (1.5 A in steps of 0.5 A
up to the final amplitude, both steering directions); :func:`load_maneuver` reads a user's
maneuver file (CSV time series or YAML).
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fourws_gym import maneuvers as M
from fourws_gym.config import check_range, is_real, read_yaml
from fourws_gym.params import VehicleParams
from fourws_gym.physics.common import GRAVITY

__all__ = [
    "EVALUATION_SCENARIOS",
    "SCENARIOS",
    "SISResult",
    "check_steering_reach",
    "fmvss126_amplitude_deg",
    "fmvss126_maneuver",
    "fmvss126_series",
    "linear_fmvss126_a_deg",
    "load_maneuver",
    "make_scenario",
    "maneuver_from_series",
    "slowly_increasing_steer",
    "steer_for_lateral_accel_deg",
]

FMVSS126_SPEED_KMH = 80.0
FMVSS126_T0 = 0.5


def steer_for_lateral_accel_deg(vehicle: VehicleParams, speed_kmh: float, ay_mps2: float) -> float:
    """Steering-wheel angle [deg] giving the steady-state lateral acceleration ``ay_mps2``
    [m/s^2] at ``speed_kmh`` [km/h] in the linear model: delta_f = l (1 + K v^2) a_y / v^2."""
    v = check_range("speed_kmh", speed_kmh, 1.0, 400.0) / 3.6
    delta = vehicle.wheelbase * (1.0 + vehicle.understeer_gradient * v**2) * ay_mps2 / v**2
    return math.degrees(vehicle.steering_ratio * delta)


def linear_fmvss126_a_deg(vehicle: VehicleParams) -> float:
    """FMVSS 126's A [deg] from the linear model (0.3 g at 80 km/h): for comparison with the
    measured one."""
    return steer_for_lateral_accel_deg(vehicle, FMVSS126_SPEED_KMH, 0.3 * GRAVITY)


@dataclass(frozen=True)
class SISResult:
    """The slowly increasing steer test of FMVSS 126 S7.6.

    :param a_deg: A, the steering-wheel angle [deg] for 0.3 g: the mean |A| of both
        directions, each from a linear fit of a_y over steer between 0.1 g and 0.375 g
    :param a_left_deg: A of the counter-clockwise run [deg]
    :param a_right_deg: |A| of the clockwise run [deg]
    :param a_linear_deg: A of the linear model [deg]
    :param max_ay_g: peak lateral acceleration reached [g]
    """

    a_deg: float
    a_left_deg: float
    a_right_deg: float
    a_linear_deg: float
    max_ay_g: float


@functools.lru_cache(maxsize=64)
def slowly_increasing_steer(vehicle: VehicleParams, speed_kmh: float = FMVSS126_SPEED_KMH) -> SISResult:
    """Measure FMVSS 126's A the way the standard does (S7.6): at a constant ``speed_kmh``
    (80 km/h), the steering wheel turns at 13.5 deg/s until about 0.5 g, once to the left and
    once to the right; in each run a linear fit of the lateral acceleration over the steering
    angle between 0.1 g and 0.375 g gives the angle at 0.3 g; A is the mean of the two
    magnitudes. The car is the conventional one (no rear steer, no overlay), noise-free, and
    the speed controller holds the speed (the standard's driver does).

    :param vehicle: the vehicle
    :param speed_kmh: test speed [km/h]
    """
    from fourws_gym.simulate import simulate

    vals = []
    peak = 0.0
    # the steering wheel turns up to its end stop (720 deg, or less when the rack stops first)
    sw_max_deg = min(720.0, math.degrees(vehicle.steering_ratio * vehicle.road_wheel_angle_max))
    for sign in (1.0, -1.0):
        man = M.Maneuver(
            M.ramp_steer(sign * 13.5, t0=0.5, max_deg=sw_max_deg), M.SpeedProfile.from_kmh(speed_kmh),
            M.FrictionProfile(1.0), 40.0, name="sis",
        )
        tr = simulate(vehicle, man, stop_beta=None)
        ay = sign * tr.ay / GRAVITY
        sw = sign * np.degrees(tr.delta_f_driver) * vehicle.steering_ratio
        reach = np.flatnonzero(ay >= 0.5)
        end = int(reach[0]) if reach.size else len(ay)
        stopped = np.flatnonzero(sw >= sw_max_deg * (1.0 - 1.0e-9))  # held at the end stop from here
        if stopped.size:
            end = min(end, int(stopped[0]) + 1)
        ay, sw = ay[:end], sw[:end]
        sel = (ay >= 0.1) & (ay <= 0.375)
        if sel.sum() < 5:
            raise ValueError(
                f"slowly increasing steer: vehicle {vehicle.name!r} does not reach 0.375 g at {speed_kmh} km/h "
                f"(peak {ay.max():.2f} g, steering wheel up to {sw_max_deg:.0f} deg): FMVSS 126's A is undefined"
            )
        slope, icpt = np.polyfit(sw[sel], ay[sel], 1)
        vals.append((0.3 - icpt) / slope)
        peak = max(peak, float(ay.max()))
    return SISResult(
        a_deg=round(float(np.mean(vals)), 1), a_left_deg=float(vals[0]), a_right_deg=float(vals[1]),
        a_linear_deg=linear_fmvss126_a_deg(vehicle), max_ay_g=peak,
    )


def fmvss126_amplitude_deg(vehicle: VehicleParams, factor: float | None = None) -> float:
    """FMVSS 126 steering amplitude [deg]: ``factor`` x A, or (None) the series' largest,
    max(6.5 A, 270 deg) capped at 300 deg; A measured by :func:`slowly_increasing_steer`."""
    a = slowly_increasing_steer(vehicle).a_deg
    if factor is not None:
        return factor * a
    return min(max(6.5 * a, 270.0), 300.0)


def fmvss126_maneuver(
    vehicle: VehicleParams, factor: float | None = None, amplitude_deg: float | None = None, direction: float = 1.0,
) -> M.Maneuver:
    """FMVSS 126 sine with dwell at 80 km/h, throttle released at the beginning of steer
    (:func:`fmvss126_amplitude_deg`; ``amplitude_deg`` overrides; ``direction`` -1 steers
    right first)."""
    amp = fmvss126_amplitude_deg(vehicle, factor) if amplitude_deg is None else amplitude_deg
    if amplitude_deg is not None:
        label = f"{amp / slowly_increasing_steer(vehicle).a_deg:.1f}A"
    else:
        label = "max" if factor is None else f"{factor:g}A"
    return M.Maneuver(
        M.sine_with_dwell(direction * amp, 0.7, 0.5, t0=FMVSS126_T0),
        M.SpeedProfile.from_kmh(FMVSS126_SPEED_KMH, coast_from=FMVSS126_T0),
        M.FrictionProfile(1.0),
        duration=5.0,
        name=f"fmvss126_swd ({label}, {amp:.0f} deg)",
    )


def fmvss126_series(vehicle: VehicleParams) -> list[tuple[float, float, M.Maneuver]]:
    """The standard's series (S7.9): amplitudes 1.5 A, 2 A, ... in steps of 0.5 A up to 6.5 A,
    continued to 270 deg when 6.5 A is smaller, the last one max(6.5 A, 270 deg) capped at
    300 deg; each steered left first and right first.

    :return: (amplitude [deg], amplitude / A, maneuver) per run
    """
    a = slowly_increasing_steer(vehicle).a_deg
    final = fmvss126_amplitude_deg(vehicle)
    amps = []
    k = 1.5
    while k * a < final - 1e-9:
        amps.append(k * a)
        k += 0.5
    amps.append(final)
    return [
        (amp, amp / a, fmvss126_maneuver(vehicle, amplitude_deg=amp, direction=d)) for amp in amps for d in (1.0, -1.0)
    ]


def _seed000(mu: float, name: str) -> Callable[[VehicleParams], M.Maneuver]:
    def make(vehicle: VehicleParams) -> M.Maneuver:
        return M.Maneuver(
            M.step_steer(86.0, 500.0, t0=0.5), M.SpeedProfile.from_kmh(60.0),
            M.FrictionProfile(mu), duration=5.0, name=name,
        )

    return make


def _iso7401(vehicle: VehicleParams) -> M.Maneuver:
    amp = steer_for_lateral_accel_deg(vehicle, 80.0, 4.0)
    return M.Maneuver(
        M.step_steer(amp, 500.0, t0=0.5), M.SpeedProfile.from_kmh(80.0), M.FrictionProfile(1.0),
        duration=4.0, name="iso7401_step",
    )


def _fishhook(speed_kmh: float) -> Callable[[VehicleParams], M.Maneuver]:
    def make(vehicle: VehicleParams) -> M.Maneuver:
        amp = 6.5 * slowly_increasing_steer(vehicle).a_deg
        steer = M.fishhook(amp, 720.0, 0.25, t0=0.5, hold_s=3.0)
        return M.Maneuver(
            steer, M.SpeedProfile.from_kmh(speed_kmh, coast_from=0.5), M.FrictionProfile(1.0),
            duration=5.5, name=f"fishhook_{speed_kmh:.0f}",
        )

    return make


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


def _friction_drop(vehicle: VehicleParams) -> M.Maneuver:
    amp = steer_for_lateral_accel_deg(vehicle, 80.0, 0.65 * 0.9 * GRAVITY)
    return M.Maneuver(
        M.step_steer(amp, 300.0, t0=0.5), M.SpeedProfile.from_kmh(80.0),
        M.FrictionProfile(0.9, mu_after=0.4, t_jump=2.0), duration=6.0, name="friction_drop",
    )


def _slalom(vehicle: VehicleParams) -> M.Maneuver:
    v, spacing = 65.0 / 3.6, 18.0
    amp = 0.85 * GRAVITY / (v * v * (math.pi / spacing) ** 2)
    x, y = M.slalom_path(spacing, amp, n_cones=8, lead_in_m=20.0)
    return M.Maneuver(
        M.path_following(x, y, preview_time_s=0.5, x0=-20.0), M.SpeedProfile.from_kmh(65.0),
        M.FrictionProfile(1.0), duration=10.0, name="slalom",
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
    "fishhook_56": _fishhook(56.0),
    "fishhook_80": _fishhook(80.0),
    "iso3888_2_lane_change": _lane_change,
    "low_mu_sine": _low_mu_sine,
    "mu_jump": _mu_jump,
    "friction_drop": _friction_drop,
    "slalom": _slalom,
    "straight": _straight,
}

# the suite the benchmark reports (the straight road is its own check; the FMVSS 126 series
# is reported on its own)
EVALUATION_SCENARIOS = (
    "seed000_dry",
    "seed000_wet",
    "iso7401_step",
    "fmvss126_swd",
    "fishhook_56",
    "fishhook_80",
    "iso3888_2_lane_change",
    "low_mu_sine",
    "mu_jump",
    "friction_drop",
    "slalom",
)
FRICTION_DROP_SCENARIOS = ("mu_jump", "friction_drop")


def check_steering_reach(maneuver: M.Maneuver, vehicle: VehicleParams, dt: float = 0.01, role: str = "vehicle") -> None:
    """Refuse a maneuver that turns the steering wheel past ``vehicle``'s end stop
    (``steering_ratio x road_wheel_angle_max``, :attr:`VehicleParams.steering_wheel_max`): the
    front road wheels would have to turn past the rack. The profile is read at the times an
    env with control step ``dt`` reads it; a path-following maneuver (closed loop) passes (its
    driver stops at the end stop).

    :param maneuver: the maneuver
    :param vehicle: the vehicle that drives it
    :param dt: control step [s]
    :param role: how the message names the vehicle (``"vehicle"``, ``"plant"``)
    """
    s, tab = maneuver.to_arrays()
    peak, t_peak = M.peak_steering_wheel(s, tab, maneuver.duration, dt)
    stop = vehicle.steering_wheel_max
    if peak <= stop * (1.0 + 1.0e-12):
        return
    ratio = vehicle.steering_ratio
    rack = math.degrees(vehicle.road_wheel_angle_max)
    raise ValueError(
        f"scenario {maneuver.name!r} turns the steering wheel to {math.degrees(peak):.1f} deg (at t={t_peak:.2f} s): "
        f"with steering_ratio={ratio!r} of {role} {vehicle.name!r} that is a front road-wheel angle of "
        f"{math.degrees(peak / ratio):.1f} deg, past its road_wheel_angle_max={rack:.1f} deg (allowed: "
        f"|steering-wheel angle| <= steering_ratio x road_wheel_angle_max = {math.degrees(stop):.1f} deg); "
        f"raise steering_ratio to at least {peak / vehicle.road_wheel_angle_max:.3g} or road_wheel_angle_max "
        f"(at most 60 deg), or lower the steering amplitude"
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


_SERIES_KEYS = {"t_s", "steering_wheel_deg", "speed_kmh", "mu", "duration", "coast_from", "name"}


def _series_numbers(key: str, value: object, scalar_ok: bool) -> np.ndarray:
    """``value`` of time-series key ``key`` as a float array (0-d for a scalar); ``ValueError``
    naming the key and the value unless it is a real number (``scalar_ok``) or a 1-D sequence
    of them (strings, booleans, None, empty, nested or ragged lists are refused)."""
    what = "a number or a 1-D array of numbers" if scalar_ok else "a 1-D array of numbers"
    arr = None
    if not isinstance(value, str | bytes) and value is not None:
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            arr = None
    if arr is None or arr.dtype.kind not in "iuf" or arr.ndim > 1 or (arr.ndim == 0 and not scalar_ok) or arr.size == 0:
        raise ValueError(f"scenario: {key}={value!r} must be {what}")
    return arr.astype(float)


def maneuver_from_series(spec: Mapping[str, Any]) -> M.Maneuver:
    """Maneuver from user time series: ``t_s`` with ``steering_wheel_deg`` (arrays), ``speed_kmh``
    and ``mu`` (scalars or arrays on the same ``t_s``), optional ``duration`` [s],
    ``coast_from`` [s] (throttle released) and ``name``. Every value is a real number or an
    array of them (a string such as ``speed_kmh='80'`` is refused, naming the key)."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"scenario={spec!r} must be a mapping of time series")
    unknown = sorted(set(spec) - _SERIES_KEYS)
    if unknown:
        raise ValueError(f"scenario: unknown key(s) {unknown}; valid: {sorted(_SERIES_KEYS)}")
    if "t_s" not in spec or "steering_wheel_deg" not in spec:
        raise ValueError("scenario: a time-series scenario needs t_s and steering_wheel_deg")
    t = _series_numbers("t_s", spec["t_s"], scalar_ok=False)
    steering = M.table_steer(t, _series_numbers("steering_wheel_deg", spec["steering_wheel_deg"], scalar_ok=False))
    sp = _series_numbers("speed_kmh", spec.get("speed_kmh", 80.0), scalar_ok=True)
    coast = M.NO_JUMP
    if "coast_from" in spec:
        if not is_real(spec["coast_from"]):
            raise ValueError(f"scenario: coast_from={spec['coast_from']!r} must be a number")
        coast = float(spec["coast_from"])
    if sp.ndim:
        speed = M.SpeedProfile.from_series(t, sp)
        speed = M.SpeedProfile(speed.speed, table=speed.table, table_dt=speed.table_dt, coast_from=coast)
    else:
        speed = M.SpeedProfile.from_kmh(float(sp), coast_from=coast)
    mu = _series_numbers("mu", spec.get("mu", 1.0), scalar_ok=True)
    friction = M.FrictionProfile.from_series(t, mu) if mu.ndim else M.FrictionProfile(float(mu))
    duration = float(t[-1])
    if "duration" in spec:
        if not is_real(spec["duration"]):
            raise ValueError(f"scenario: duration={spec['duration']!r} must be a number")
        duration = float(spec["duration"])
    return M.Maneuver(steering, speed, friction, duration, name=str(spec.get("name", "time_series")))


_STEERING: dict[str, Callable[..., M.SteeringProfile]] = {
    "constant": M.constant_steer, "step": M.step_steer, "ramp": M.ramp_steer, "sine": M.sine_steer,
    "sine_with_dwell": M.sine_with_dwell, "single_sine": M.single_sine, "fishhook": M.fishhook,
}
_YAML_KEYS = {"name", "duration", "speed_kmh", "coast_from", "mu", "mu_after", "t_jump", "steering"}


def load_maneuver(path: str | Path) -> M.Maneuver:
    """A maneuver file: CSV or YAML.

    CSV: columns ``t_s`` and ``steering_wheel_deg`` (required), ``speed_kmh`` and ``mu``
    (optional, per row); the duration is the last ``t_s``. YAML: either the same time series
    as lists (keys of :func:`maneuver_from_series`), or a profile::

        name: my_sine_with_dwell
        duration: 5.0
        speed_kmh: 80.0
        coast_from: 0.5          # throttle released [s] (optional)
        mu: 1.0
        mu_after: 0.4            # optional friction jump ...
        t_jump: 2.5              # ... at this time [s]
        steering: {kind: sine_with_dwell, amplitude_deg: 150.0, freq_hz: 0.7, dwell_s: 0.5, t0: 0.5}

    ``steering.kind`` is one of constant, step, ramp, sine, sine_with_dwell, single_sine,
    fishhook; its other keys are that builder's arguments (:mod:`fourws_gym.maneuvers`).
    """
    import csv

    path = Path(path)
    if path.suffix.lower() == ".csv":
        try:
            with path.open(newline="") as fh:
                reader = csv.DictReader(fh)
                cols = list(reader.fieldnames or [])
                rows = list(reader)
        except OSError as exc:
            raise ValueError(f"{path}: cannot read: {exc}") from exc
        allowed = {"t_s", "steering_wheel_deg", "speed_kmh", "mu"}
        if "t_s" not in cols or "steering_wheel_deg" not in cols or set(cols) - allowed:
            raise ValueError(f"{path}: columns must be t_s, steering_wheel_deg[, speed_kmh][, mu]; got {cols}")
        spec: dict[str, Any] = {c: M.csv_column(path, rows, c) for c in cols}
        spec["name"] = path.stem
        return _named(maneuver_from_series(spec), path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"{path}: a maneuver file is .csv, .yaml or .yml")
    data = read_yaml(path)
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping at the top level")
    if "t_s" in data:
        return _named(maneuver_from_series({"name": path.stem, **data}), path)
    unknown = sorted(set(data) - _YAML_KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; valid: {sorted(_YAML_KEYS)} (or t_s + steering_wheel_deg)")
    for key in ("duration", "speed_kmh", "steering"):
        if key not in data:
            raise ValueError(f"{path}: missing key {key!r}")
    st = dict(data["steering"]) if isinstance(data["steering"], Mapping) else None
    if st is None or st.get("kind") not in _STEERING:
        raise ValueError(f"{path}: steering must be a mapping with kind one of {sorted(_STEERING)}")
    builder = _STEERING[st.pop("kind")]
    valid = sorted(inspect.signature(builder).parameters)
    bad = sorted(set(st) - set(valid))
    if bad:
        raise ValueError(f"{path}: steering: unknown key(s) {bad} for {builder.__name__}; valid: {valid}")
    try:
        steering = builder(**st)
        speed = M.SpeedProfile.from_kmh(float(data["speed_kmh"]), coast_from=float(data.get("coast_from", M.NO_JUMP)))
        friction = M.FrictionProfile(
            float(data.get("mu", 1.0)), None if data.get("mu_after") is None else float(data["mu_after"]),
            float(data.get("t_jump", M.NO_JUMP)),
        )
        return M.Maneuver(steering, speed, friction, float(data["duration"]), name=str(data.get("name", path.stem)))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from exc


def _named(man: M.Maneuver, path: Path) -> M.Maneuver:
    if man.name != "time_series":
        return man
    return M.Maneuver(man.steering, man.speed, man.friction, man.duration, path.stem)
