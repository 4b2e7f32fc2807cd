"""Maneuvers: steering-wheel, speed and friction profiles over time.

A :class:`Maneuver` packs into one float64 row (layout ``S_*`` below) plus an optional table
block, so that the kernels evaluate the driver's inputs at any time without Python, for one
vehicle or thousands. Steering profiles are steering-wheel angles [rad inside]; the front
road-wheel angle is that divided by the vehicle's steering ratio.

Profiles (constructors take degrees / km/h where their argument names say so)::

    constant_steer(angle_deg)
    step_steer(amplitude_deg, rate_deg_s=500, t0=0.5)     ramp-step as ISO 7401 (ramp rate)
    ramp_steer(rate_deg_s, t0, max_deg)                   slow ramp (a ramp-step, low rate)
    sine_steer(amplitude_deg, freq_hz, t0)
    sine_with_dwell(amplitude_deg, freq_hz=0.7, dwell_s=0.5, t0)     FMVSS 126
    single_sine(amplitude_deg, freq_hz, t0)               one period: a lane-change-like doublet
    multisine(amplitudes_deg, freqs_hz, phases_rad, t0)   smooth random-like input
    table_steer(t_s, steering_wheel_deg) / from CSV       user time series
    path_following(path_x_m, path_y_m, preview_time_s)    a driver model steers (ISO 3888-2)

    SpeedProfile(speed_kmh, accel, t_accel_start, t_accel_end) or a table
    FrictionProfile(mu, mu_after, t_jump) or a table
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fourws_gym.config import check_range
from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import MAX_STEERING_WHEEL
from fourws_gym.physics.vehicle import COAST

__all__ = [
    "FrictionProfile",
    "Maneuver",
    "SpeedProfile",
    "SteeringProfile",
    "constant_steer",
    "csv_column",
    "fishhook",
    "iso3888_2_path",
    "multisine",
    "path_following",
    "ramp_steer",
    "sine_steer",
    "sine_with_dwell",
    "single_sine",
    "slalom_path",
    "step_steer",
    "table_steer",
    "table_steer_from_csv",
]

# steering kinds
K_CONST = 0
K_RAMP_STEP = 1
K_SINE = 2
K_SWD = 3
K_SINGLE_SINE = 4
K_MULTISINE = 5
K_TABLE = 6
K_PATH = 7

N_MULTISINE = 4

# scenario row layout
S_KIND = 0
S_AMP = 1  # steering-wheel amplitude [rad]
S_T0 = 2  # start time [s]
S_RATE = 3  # ramp rate [rad/s]
S_FREQ = 4  # [Hz]
S_DWELL = 5  # [s]
S_MS_A = 6  # 4 multisine amplitudes [rad]
S_MS_F = 10  # 4 multisine frequencies [Hz]
S_MS_P = 14  # 4 multisine phases [rad]
S_V0 = 18  # initial and target speed [m/s]
S_AX = 19  # target acceleration in the window [m/s^2]
S_AX_T0 = 20
S_AX_T1 = 21
S_MU0 = 22
S_MU1 = 23
S_MU_T = 24  # friction jump time [s] (1e9: none)
S_DURATION = 25
S_TAB_STEER = 26  # 1: steering from table channel 0
S_TAB_SPEED = 27  # 1: speed from table channel 1
S_TAB_MU = 28  # 1: friction from table channel 2
S_TAB_LEN = 29  # samples in the table
S_TAB_DT = 30  # table sample spacing: [s], or [m] of x for a path
S_PREVIEW = 31  # driver preview time [s] (path following)
S_RAND_M = 32  # plant randomization: mass factor
S_RAND_IZ = 33  # yaw inertia factor
S_RAND_A = 34  # CoG shift toward the front axle [m]
S_RAND_CF = 35  # front cornering stiffness factor
S_RAND_CR = 36  # rear cornering stiffness factor
S_X0 = 37  # initial global x [m] (path following starts before the path)
S_COAST = 38  # throttle released from this time on [s] (1e9: never)
NSC = 39

NO_JUMP = 1.0e9


@dataclass(frozen=True)
class SteeringProfile:
    """Steering-wheel angle profile; build it with the constructors of this module.

    :param kind: profile code (``K_*``)
    :param amplitude: steering-wheel amplitude [rad] (or the constant angle)
    :param t0: start time [s]
    :param rate: ramp rate [rad/s] (ramp-step)
    :param freq: frequency [Hz]
    :param dwell: dwell time [s] (sine with dwell)
    :param ms_amplitudes: multisine amplitudes [rad]
    :param ms_freqs: multisine frequencies [Hz]
    :param ms_phases: multisine phases [rad]
    :param table: steering-wheel samples [rad] at spacing ``table_dt`` (table) or the path's
        lateral position [m] at x spacing ``table_dt`` [m] (path following)
    :param table_dt: sample spacing [s] or [m]
    :param preview_time: driver preview time [s] (path following)
    :param x0: path following: initial global x of the vehicle [m]
    """

    kind: int
    amplitude: float = 0.0
    t0: float = 0.0
    rate: float = 0.0
    freq: float = 0.0
    dwell: float = 0.0
    ms_amplitudes: tuple[float, ...] = (0.0,) * N_MULTISINE
    ms_freqs: tuple[float, ...] = (0.0,) * N_MULTISINE
    ms_phases: tuple[float, ...] = (0.0,) * N_MULTISINE
    table: tuple[float, ...] = ()
    table_dt: float = 0.0
    preview_time: float = 0.0
    x0: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in range(8):
            raise ValueError(f"kind={self.kind!r} is not a steering profile code 0..7")
        if not (math.isfinite(self.amplitude) and abs(self.amplitude) <= MAX_STEERING_WHEEL):
            lim = math.degrees(MAX_STEERING_WHEEL)
            raise ValueError(
                f"steering-wheel amplitude {math.degrees(self.amplitude):.1f} deg is out of range; allowed: "
                f"-{lim:.0f} deg <= amplitude <= {lim:.0f} deg"
            )
        check_range("t0", self.t0, 0.0, 1.0e4)
        check_range("rate", self.rate, 0.0, 100.0)
        check_range("freq", self.freq, 0.0, 10.0)
        check_range("dwell", self.dwell, 0.0, 10.0)
        for name in ("ms_amplitudes", "ms_freqs", "ms_phases"):
            vals = getattr(self, name)
            if len(vals) != N_MULTISINE:
                raise ValueError(f"{name} must have {N_MULTISINE} entries, got {len(vals)}")
            for i, v in enumerate(vals):
                check_range(f"{name}[{i}]", v, -100.0, 100.0)
        if self.kind in (K_TABLE, K_PATH):
            if len(self.table) < 2:
                raise ValueError(f"table needs at least 2 samples, got {len(self.table)}")
            check_range("table_dt", self.table_dt, 0.0, 100.0, low_inclusive=False)
            for i, v in enumerate(self.table):
                if not math.isfinite(v):
                    raise ValueError(f"table[{i}]={v!r} must be finite")
            if self.kind == K_TABLE:
                peak = max(abs(v) for v in self.table)
                if peak > MAX_STEERING_WHEEL:
                    raise ValueError(
                        f"steering-wheel table reaches {math.degrees(peak):.1f} deg; allowed: at most "
                        f"{math.degrees(MAX_STEERING_WHEEL):.0f} deg"
                    )
        if self.kind == K_PATH:
            check_range("preview_time", self.preview_time, 0.05, 5.0)
        check_range("x0", self.x0, -1.0e4, 1.0e4)


def constant_steer(angle_deg: float) -> SteeringProfile:
    """Constant steering-wheel angle (from t = 0)."""
    return SteeringProfile(K_CONST, amplitude=math.radians(angle_deg))


def step_steer(amplitude_deg: float, rate_deg_s: float = 500.0, t0: float = 0.5) -> SteeringProfile:
    """Ramp-step as in ISO 7401: from 0 at ``t0`` to the amplitude at ``rate_deg_s``, held."""
    check_range("rate_deg_s", rate_deg_s, 0.0, 5000.0, low_inclusive=False)
    return SteeringProfile(
        K_RAMP_STEP, amplitude=math.radians(amplitude_deg), t0=t0, rate=math.radians(rate_deg_s)
    )


def ramp_steer(rate_deg_s: float, t0: float = 0.5, max_deg: float = 360.0) -> SteeringProfile:
    """Slow ramp steer (e.g. ISO 4138 / the FMVSS 126 slowly-increasing-steer at 13.5 deg/s)."""
    sign = 1.0 if rate_deg_s >= 0 else -1.0
    return step_steer(sign * abs(max_deg), abs(rate_deg_s), t0)


def sine_steer(amplitude_deg: float, freq_hz: float, t0: float = 0.5) -> SteeringProfile:
    """Continuous sine from ``t0``."""
    check_range("freq_hz", freq_hz, 0.0, 10.0, low_inclusive=False)
    return SteeringProfile(K_SINE, amplitude=math.radians(amplitude_deg), t0=t0, freq=freq_hz)


def sine_with_dwell(
    amplitude_deg: float, freq_hz: float = 0.7, dwell_s: float = 0.5, t0: float = 0.5
) -> SteeringProfile:
    """FMVSS 126 sine with dwell: 3/4 of a sine period, hold the second peak for ``dwell_s``,
    finish the last quarter period, then zero. Steering completes at
    t0 + 1/freq + dwell (1.93 s after the start at 0.7 Hz and 0.5 s)."""
    check_range("freq_hz", freq_hz, 0.0, 10.0, low_inclusive=False)
    return SteeringProfile(
        K_SWD, amplitude=math.radians(amplitude_deg), t0=t0, freq=freq_hz, dwell=dwell_s
    )


def single_sine(amplitude_deg: float, freq_hz: float, t0: float = 0.5) -> SteeringProfile:
    """One full sine period (a lane-change-like doublet), then zero."""
    check_range("freq_hz", freq_hz, 0.0, 10.0, low_inclusive=False)
    return SteeringProfile(K_SINGLE_SINE, amplitude=math.radians(amplitude_deg), t0=t0, freq=freq_hz)


def multisine(
    amplitudes_deg: tuple[float, ...],
    freqs_hz: tuple[float, ...],
    phases_rad: tuple[float, ...],
    t0: float = 0.0,
) -> SteeringProfile:
    """Sum of up to four sines, faded in over the first second after ``t0``."""
    n = len(amplitudes_deg)
    if not (1 <= n <= N_MULTISINE) or len(freqs_hz) != n or len(phases_rad) != n:
        raise ValueError(f"multisine takes 1..{N_MULTISINE} components of equal length")
    pad = N_MULTISINE - n
    return SteeringProfile(
        K_MULTISINE,
        t0=t0,
        ms_amplitudes=tuple(math.radians(a) for a in amplitudes_deg) + (0.0,) * pad,
        ms_freqs=tuple(float(f) for f in freqs_hz) + (0.0,) * pad,
        ms_phases=tuple(float(p) for p in phases_rad) + (0.0,) * pad,
    )


def _resample(t: np.ndarray, y: np.ndarray, dt: float, name: str) -> tuple[float, ...]:
    check_range(f"{name}.dt", dt, 1.0e-4, 1.0)
    try:
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: t and values must be arrays of numbers: {exc}") from exc
    if t.ndim != 1 or y.shape != t.shape or t.size < 2:
        raise ValueError(f"{name}: t and values must be 1-D arrays of equal length >= 2")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError(f"{name}: time series contains NaN or inf")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{name}: t must be strictly increasing")
    if t[0] != 0.0:
        raise ValueError(f"{name}: t must start at 0, got {t[0]!r}")
    if t[-1] / dt > 1.0e7:
        raise ValueError(f"{name}: {t[-1]} s at dt={dt} s is more than 1e7 samples")
    grid = np.arange(0.0, t[-1] + 0.5 * dt, dt)
    return tuple(float(v) for v in np.interp(grid, t, y))


def table_steer(t_s: np.ndarray, steering_wheel_deg: np.ndarray, dt: float = 0.01) -> SteeringProfile:
    """User steering-wheel time series (held at its last value after the end).

    :param t_s: sample times [s], strictly increasing from 0
    :param steering_wheel_deg: steering-wheel angles [deg]
    :param dt: resampling step [s]
    """
    vals = _resample(np.asarray(t_s), np.radians(np.asarray(steering_wheel_deg, dtype=float)), dt, "steering")
    return SteeringProfile(K_TABLE, table=vals, table_dt=dt)


def table_steer_from_csv(path: str | Path, dt: float = 0.01) -> SteeringProfile:
    """Steering time series from a CSV with header columns ``t_s`` and ``steering_wheel_deg``."""
    path = Path(path)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        if "t_s" not in cols or "steering_wheel_deg" not in cols:
            raise ValueError(f"{path}: needs columns t_s and steering_wheel_deg, got {cols}")
        rows = list(reader)
    t, y = (csv_column(path, rows, c) for c in ("t_s", "steering_wheel_deg"))
    return table_steer(t, y, dt)


def csv_column(path: Path, rows: list[dict[str, str | None]], col: str) -> np.ndarray:
    """Column ``col`` of CSV rows as floats; ``ValueError`` naming the file, the line and the
    field for a missing or non-numeric value."""
    out = np.empty(len(rows))
    for k, r in enumerate(rows):
        v = r.get(col)
        if v is None or v.strip() == "":
            raise ValueError(f"{path}: line {k + 2}: field {col!r} is missing")
        try:
            out[k] = float(v)
        except ValueError:
            raise ValueError(f"{path}: line {k + 2}: {col}={v!r} is not a number") from None
    return out


def fishhook(
    amplitude_deg: float, rate_deg_s: float = 720.0, dwell_s: float = 0.25, t0: float = 0.5,
    hold_s: float = 3.0, dt: float = 0.01,
) -> SteeringProfile:
    """NHTSA fishhook (Fishhook 1a of the rollover-resistance rating, 49 CFR 575.105 and
    NHTSA's test report DOT HS 809 513): steer at ``rate_deg_s`` to ``amplitude_deg`` (6.5 A in
    the standard, A the steering-wheel angle for 0.3 g from the slowly increasing steer test),
    hold for ``dwell_s``, reverse at the same rate to -amplitude, hold ``hold_s``, return to 0.
    The standard sets the dwell by the roll-rate peak (our 3-DOF model has no roll: a fixed
    0.25 s, its typical value).

    :param amplitude_deg: steering-wheel amplitude [deg]
    :param rate_deg_s: steering rate [deg/s]
    :param dwell_s: hold at the first peak [s]
    :param t0: start [s]
    :param hold_s: hold at the reversed peak [s]
    :param dt: table spacing [s]
    """
    check_range("rate_deg_s", rate_deg_s, 1.0, 5000.0)
    check_range("dwell_s", dwell_s, 0.0, 10.0)
    check_range("hold_s", hold_s, 0.0, 60.0)
    ramp = abs(amplitude_deg) / rate_deg_s
    knots_t = [0.0, t0, t0 + ramp, t0 + ramp + dwell_s, t0 + 3.0 * ramp + dwell_s,
               t0 + 3.0 * ramp + dwell_s + hold_s, t0 + 4.0 * ramp + dwell_s + hold_s]
    knots_y = [0.0, 0.0, amplitude_deg, amplitude_deg, -amplitude_deg, -amplitude_deg, 0.0]
    t = np.arange(0.0, knots_t[-1] + dt, dt)
    return table_steer(t, np.interp(t, knots_t, knots_y), dt)


def slalom_path(
    cone_spacing_m: float = 18.0, amplitude_m: float = 1.0, n_cones: int = 8, lead_in_m: float = 20.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Centerline of a slalom through ``n_cones`` cones ``cone_spacing_m`` apart: after a
    straight lead-in, y = A sin(pi (x - lead_in) / spacing) (one half-period per cone gap,
    faded in and out over one gap), then straight. Peak lateral acceleration to follow it at
    speed v: about v^2 A (pi / spacing)^2.

    :return: (x [m], y [m]) samples every 0.25 m
    """
    check_range("cone_spacing_m", cone_spacing_m, 2.0, 200.0)
    check_range("amplitude_m", amplitude_m, 0.0, 20.0)
    length = (n_cones + 1) * cone_spacing_m
    x = np.arange(0.0, lead_in_m + length + 40.0 + 1e-9, 0.25)
    s = x - lead_in_m
    fade = np.clip(np.minimum(s, length - s) / cone_spacing_m, 0.0, 1.0)
    y = np.where((s > 0) & (s < length), amplitude_m * fade * np.sin(np.pi * s / cone_spacing_m), 0.0)
    return x, y


def path_following(
    path_x_m: np.ndarray, path_y_m: np.ndarray, preview_time_s: float = 0.6, x0: float = -30.0,
    dx: float = 0.25,
) -> SteeringProfile:
    """A preview (pure-pursuit) driver model steers the front wheels along y(x).

    The driver aims at the path point one preview distance max(5 m, v_x preview_time) ahead,
    steers delta_f = atan(l kappa) (1 + K v_x^2) with kappa = 2 e_lat / L^2 (pure pursuit, with
    the nominal understeer gradient K), steering-wheel angle = steering ratio x delta_f.

    :param path_x_m: path x [m], strictly increasing, must start at 0 (the vehicle starts at
        ``x0`` < 0 on y = 0)
    :param path_y_m: path lateral position [m]
    :param preview_time_s: preview time [s]
    :param x0: initial x of the vehicle [m]
    :param dx: resampling step of the path [m]
    """
    vals = _resample(np.asarray(path_x_m), np.asarray(path_y_m), dx, "path")
    return SteeringProfile(K_PATH, table=vals, table_dt=dx, preview_time=preview_time_s, x0=x0)


def iso3888_2_path(vehicle_width: float = 1.85) -> tuple[np.ndarray, np.ndarray]:
    """Centerline of the ISO 3888-2 obstacle-avoidance (double lane change) course.

    Lanes (for vehicle width W): entry 0-12 m, width 1.1 W + 0.25, centered on y = 0; side lane
    25.5-36.5 m, width W + 1, its right edge 1 m left of the entry lane's left edge; exit lane
    49-61 m, width 1.3 W + 0.25, its right edge in line with the entry lane's right edge.
    Between lanes the centerline is a cosine blend.

    :return: (x [m], y [m]) samples 0..100 m
    """
    w1 = 1.1 * vehicle_width + 0.25
    w3 = vehicle_width + 1.0
    w5 = 1.3 * vehicle_width + 0.25
    y3 = 0.5 * w1 + 1.0 + 0.5 * w3
    y5 = -0.5 * w1 + 0.5 * w5
    x = np.arange(0.0, 100.0 + 1e-9, 0.25)

    def blend(x: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        s = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
        return y0 + (y1 - y0) * 0.5 * (1.0 - np.cos(np.pi * s))

    y = np.where(
        x < 25.5, blend(x, 12.0, 25.5, 0.0, y3),
        np.where(x < 49.0, blend(x, 36.5, 49.0, y3, y5), blend(x, 61.0, 75.0, y5, 0.0)),
    )
    return x, y


@dataclass(frozen=True)
class SpeedProfile:
    """Target speed: constant, optionally with a constant acceleration window.

    :param speed: initial (and target) speed [m/s]
    :param accel: target acceleration inside [t_start, t_end) [m/s^2]
    :param t_start: start of the acceleration window [s]
    :param t_end: end of the acceleration window [s]
    :param coast_from: the driver releases the throttle at this time [s] and coasts from then
        on (no drive or brake force), as FMVSS 126 and the NHTSA fishhook prescribe at the
        beginning of steer; default: never
    :param table: optional target speed samples [m/s] at spacing ``table_dt`` (overrides)
    :param table_dt: [s]
    """

    speed: float
    accel: float = 0.0
    t_start: float = 0.0
    t_end: float = 0.0
    table: tuple[float, ...] = ()
    table_dt: float = 0.0
    coast_from: float = NO_JUMP

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 3.0, 70.0)
        check_range("coast_from", self.coast_from, 0.0, NO_JUMP)
        check_range("accel", self.accel, -10.0, 10.0)
        check_range("t_start", self.t_start, 0.0, 1.0e4)
        check_range("t_end", self.t_end, self.t_start, 1.0e4)
        final = self.speed + self.accel * (self.t_end - self.t_start)
        check_range("final speed (speed + accel (t_end - t_start))", final, 3.0, 70.0)
        for i, v in enumerate(self.table):
            check_range(f"table[{i}] (speed)", v, 3.0, 70.0)

    @classmethod
    def from_kmh(
        cls, speed_kmh: float, accel: float = 0.0, t_start: float = 0.0, t_end: float = 0.0,
        coast_from: float = NO_JUMP,
    ) -> SpeedProfile:
        """Constant speed in km/h, optional acceleration window [m/s^2, s] and throttle
        release (``coast_from`` [s])."""
        return cls(check_range("speed_kmh", speed_kmh, 10.8, 252.0) / 3.6, accel, t_start, t_end, coast_from=coast_from)

    @classmethod
    def from_series(cls, t_s: np.ndarray, speed_kmh: np.ndarray, dt: float = 0.01) -> SpeedProfile:
        """User target-speed time series [s, km/h]."""
        vals = _resample(np.asarray(t_s), np.asarray(speed_kmh, dtype=float) / 3.6, dt, "speed")
        return cls(vals[0], table=vals, table_dt=dt)


@dataclass(frozen=True)
class FrictionProfile:
    """Road friction over time: mu until ``t_jump``, then ``mu_after``, or a table.

    :param mu: friction coefficient [-]
    :param mu_after: friction after the jump [-]
    :param t_jump: jump time [s] (default: never)
    :param table: optional friction samples at spacing ``table_dt`` (overrides)
    :param table_dt: [s]
    """

    mu: float
    mu_after: float | None = None
    t_jump: float = NO_JUMP
    table: tuple[float, ...] = ()
    table_dt: float = 0.0

    def __post_init__(self) -> None:
        check_range("mu", self.mu, 0.05, 1.5)
        if self.mu_after is not None:
            check_range("mu_after", self.mu_after, 0.05, 1.5)
        check_range("t_jump", self.t_jump, 0.0, NO_JUMP)
        for i, v in enumerate(self.table):
            check_range(f"table[{i}] (mu)", v, 0.05, 1.5)

    @classmethod
    def from_series(cls, t_s: np.ndarray, mu: np.ndarray, dt: float = 0.01) -> FrictionProfile:
        """User friction time series."""
        vals = _resample(np.asarray(t_s), np.asarray(mu, dtype=float), dt, "friction")
        return cls(vals[0], table=vals, table_dt=dt)


@dataclass(frozen=True)
class Maneuver:
    """A maneuver: steering, speed and friction over ``duration`` seconds.

    :param steering: steering-wheel profile
    :param speed: target speed profile
    :param friction: friction profile
    :param duration: episode length [s]
    :param name: label
    """

    steering: SteeringProfile
    speed: SpeedProfile
    friction: FrictionProfile
    duration: float
    name: str = "custom"

    def __post_init__(self) -> None:
        check_range("duration", self.duration, 0.05, 3600.0)
        if not isinstance(self.steering, SteeringProfile):
            raise ValueError(f"steering={self.steering!r} must be a SteeringProfile")
        if not isinstance(self.speed, SpeedProfile):
            raise ValueError(f"speed={self.speed!r} must be a SpeedProfile")
        if not isinstance(self.friction, FrictionProfile):
            raise ValueError(f"friction={self.friction!r} must be a FrictionProfile")
        dts = {
            d for d, tab in (
                (self.steering.table_dt, self.steering.table),
                (self.speed.table_dt, self.speed.table),
                (self.friction.table_dt, self.friction.table),
            ) if tab
        }
        if len(dts) > 1:
            raise ValueError(f"all tables of a maneuver must share one spacing, got {sorted(dts)}")

    @property
    def table_length(self) -> int:
        """Samples in the longest table (0 without tables)."""
        return max(len(self.steering.table), len(self.speed.table), len(self.friction.table))

    def to_arrays(self, table_length: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pack into a scenario row (NSC,) and a table block (3, T).

        :param table_length: pad the tables to this length (>= ``table_length``)
        """
        st, sp, fr = self.steering, self.speed, self.friction
        s = np.zeros(NSC)
        s[S_KIND] = st.kind
        s[S_AMP] = st.amplitude
        s[S_T0] = st.t0
        s[S_RATE] = st.rate
        s[S_FREQ] = st.freq
        s[S_DWELL] = st.dwell
        s[S_MS_A : S_MS_A + N_MULTISINE] = st.ms_amplitudes
        s[S_MS_F : S_MS_F + N_MULTISINE] = st.ms_freqs
        s[S_MS_P : S_MS_P + N_MULTISINE] = st.ms_phases
        s[S_V0] = sp.speed
        s[S_AX] = sp.accel
        s[S_AX_T0] = sp.t_start
        s[S_AX_T1] = sp.t_end
        s[S_COAST] = sp.coast_from
        s[S_MU0] = fr.mu
        s[S_MU1] = fr.mu if fr.mu_after is None else fr.mu_after
        s[S_MU_T] = fr.t_jump
        s[S_DURATION] = self.duration
        s[S_PREVIEW] = st.preview_time
        s[S_X0] = st.x0
        s[S_RAND_M] = 1.0
        s[S_RAND_IZ] = 1.0
        s[S_RAND_A] = 0.0
        s[S_RAND_CF] = 1.0
        s[S_RAND_CR] = 1.0
        n = max(self.table_length, 2) if table_length is None else table_length
        if n < self.table_length:
            raise ValueError(f"table_length={n} is shorter than the maneuver's tables")
        tab = np.zeros((3, n))
        dt = 0.0
        for ch, (flag, values, spacing) in enumerate(
            (
                (S_TAB_STEER, st.table, st.table_dt),
                (S_TAB_SPEED, sp.table, sp.table_dt),
                (S_TAB_MU, fr.table, fr.table_dt),
            )
        ):
            if values:
                s[flag] = 1.0
                tab[ch, : len(values)] = values
                tab[ch, len(values) :] = values[-1]
                dt = spacing
        s[S_TAB_LEN] = self.table_length
        s[S_TAB_DT] = dt
        return s, tab


# --------------------------------------------------------------------------------------
# kernel-side evaluation


@jit(inline="always")
def _interp(tab: np.ndarray, ch: int, pos: float, n: int) -> float:
    if pos <= 0.0:
        return tab[ch, 0]
    if pos >= n - 1:
        return tab[ch, n - 1]
    k = int(pos)
    w = pos - k
    return tab[ch, k] * (1.0 - w) + tab[ch, k + 1] * w


@jit
def steering_wheel_at(s: np.ndarray, tab: np.ndarray, t: float) -> float:
    """Open-loop steering-wheel angle [rad] of scenario row ``s`` at time ``t`` (0 for the
    path-following kind, whose angle comes from the driver model)."""
    kind = int(s[S_KIND])
    amp = s[S_AMP]
    if kind == K_CONST:
        return amp
    if kind == K_TABLE:
        return _interp(tab, 0, t / s[S_TAB_DT], int(s[S_TAB_LEN]))
    if kind == K_PATH:
        return 0.0
    tt = t - s[S_T0]
    if tt < 0.0:
        return 0.0
    f = s[S_FREQ]
    if kind == K_RAMP_STEP:
        mag = min(abs(amp), s[S_RATE] * tt)
        return mag if amp >= 0.0 else -mag
    if kind == K_SINE:
        return amp * math.sin(2.0 * math.pi * f * tt)
    if kind == K_SWD:
        t34 = 0.75 / f
        dwell = s[S_DWELL]
        if tt < t34:
            return amp * math.sin(2.0 * math.pi * f * tt)
        if tt < t34 + dwell:
            return -amp
        if tt < 1.0 / f + dwell:
            return amp * math.sin(2.0 * math.pi * f * (tt - dwell))
        return 0.0
    if kind == K_SINGLE_SINE:
        if tt < 1.0 / f:
            return amp * math.sin(2.0 * math.pi * f * tt)
        return 0.0
    # multisine, faded in over one second
    acc = 0.0
    for k in range(N_MULTISINE):
        acc += s[S_MS_A + k] * math.sin(2.0 * math.pi * s[S_MS_F + k] * tt + s[S_MS_P + k])
    return acc * min(tt, 1.0)


@jit
def speed_at(s: np.ndarray, tab: np.ndarray, t: float) -> tuple[float, float]:
    """(target speed [m/s], target acceleration [m/s^2]) at time ``t``; (COAST, 0) once the
    throttle is released (``physics.vehicle.COAST``: no longitudinal force)."""
    if t >= s[S_COAST]:
        return COAST, 0.0
    if s[S_TAB_SPEED] > 0.5:
        dt = s[S_TAB_DT]
        n = int(s[S_TAB_LEN])
        v = _interp(tab, 1, t / dt, n)
        v2 = _interp(tab, 1, (t + dt) / dt, n)
        return v, (v2 - v) / dt
    t0 = s[S_AX_T0]
    t1 = s[S_AX_T1]
    ax = s[S_AX]
    v = s[S_V0] + ax * (min(max(t, t0), t1) - t0)
    return v, (ax if (t >= t0 and t < t1) else 0.0)


@jit
def friction_at(s: np.ndarray, tab: np.ndarray, t: float) -> float:
    """Road friction coefficient at time ``t``."""
    if s[S_TAB_MU] > 0.5:
        return _interp(tab, 2, t / s[S_TAB_DT], int(s[S_TAB_LEN]))
    return s[S_MU0] if t < s[S_MU_T] else s[S_MU1]


@jit
def path_y_at(s: np.ndarray, tab: np.ndarray, x: float) -> float:
    """Lateral position of the path at global x (y = 0 before its start)."""
    if x <= 0.0:
        return tab[0, 0]
    return _interp(tab, 0, x / s[S_TAB_DT], int(s[S_TAB_LEN]))


@jit
def driver_steering_wheel(
    s: np.ndarray, tab: np.ndarray, gx: float, gy: float, psi: float, vx: float,
    wheelbase: float, understeer_gradient: float, steering_ratio: float,
) -> float:
    """Pure-pursuit preview driver: steering-wheel angle [rad] for the path in ``tab``."""
    lp = max(5.0, vx * s[S_PREVIEW])
    xt = gx + lp * math.cos(psi)
    yt = path_y_at(s, tab, xt)
    dxg = xt - gx
    dyg = yt - gy
    e_lat = -math.sin(psi) * dxg + math.cos(psi) * dyg
    ld2 = dxg * dxg + dyg * dyg
    kappa = 2.0 * e_lat / ld2
    delta = math.atan(wheelbase * kappa) * (1.0 + understeer_gradient * vx * vx)
    sw = steering_ratio * delta
    return min(max(sw, -MAX_STEERING_WHEEL), MAX_STEERING_WHEEL)


@jit(inline="always")
def steering_wheel_stop(pn: np.ndarray) -> float:
    """The steering wheel's end stop [rad] of the vehicle in parameter row ``pn``:
    steering_ratio x road_wheel_angle_max, at most :data:`MAX_STEERING_WHEEL`."""
    return min(pn[L.P_RATIO] * pn[L.P_DFMAX], MAX_STEERING_WHEEL)


@jit
def driver_input(s: np.ndarray, tab: np.ndarray, x: np.ndarray, t: float, pn: np.ndarray) -> float:
    """The driver's steering-wheel angle [rad] at time ``t``: the profile, or for a
    path-following maneuver the preview driver on the plant state ``x`` (layout ``X_*``),
    with the nominal vehicle ``pn`` (wheelbase, understeer gradient, steering ratio); held
    at the steering wheel's end stop (:func:`steering_wheel_stop`: the front road wheels never
    turn past ``road_wheel_angle_max``). The envs refuse a fixed maneuver that would reach past
    the stop (:func:`fourws_gym.scenarios.check_steering_reach`), so the stop only acts on the
    closed-loop path-following driver and on the random curriculum's multisines."""
    if int(s[S_KIND]) == K_PATH:
        ll = pn[L.P_A] + pn[L.P_B]
        kus = pn[L.P_M] / (ll * ll) * (pn[L.P_B] / pn[L.P_CF] - pn[L.P_A] / pn[L.P_CR])
        sw = driver_steering_wheel(s, tab, x[L.X_X], x[L.X_Y], x[L.X_PSI], x[L.X_VX], ll, kus, pn[L.P_RATIO])
    else:
        sw = steering_wheel_at(s, tab, t)
    stop = steering_wheel_stop(pn)
    return min(max(sw, -stop), stop)


@jit
def peak_steering_wheel(s: np.ndarray, tab: np.ndarray, duration: float, dt: float) -> tuple[float, float]:
    """(largest |steering-wheel angle| [rad], its time [s]) of the open-loop profile of
    scenario row ``s`` at the times an env with control step ``dt`` reads it (k dt up to one
    step past ``duration``); (0, 0) for a path-following maneuver (closed loop)."""
    if int(s[S_KIND]) == K_PATH:
        return 0.0, 0.0
    n = int(duration / dt) + 2
    peak = 0.0
    t_peak = 0.0
    for k in range(n + 1):
        t = k * dt
        v = abs(steering_wheel_at(s, tab, t))
        if v > peak:
            peak = v
            t_peak = t
    return peak, t_peak
