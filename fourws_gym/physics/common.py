"""Vehicle-dynamics helpers shared by every layer, defined once.

Scalar numba kernels (``*_row`` functions and the plain helpers) take the packed parameter
row of :mod:`fourws_gym.physics.layout`; the numpy controllers and scenario builders call
the same formulas through :class:`~fourws_gym.params.VehicleParams`'s properties, which
delegate here.

* gravity: :data:`GRAVITY`;
* axle loads with longitudinal load transfer and a floor (seed 000 §3):
  F_zf = m (g b - a_x h) / l, F_zr = m (g a + a_x h) / l, each kept above
  :data:`LOAD_FLOOR` x its static value;
* the friction reduction kappa = sqrt(1 - (F_x / (mu F_z))^2) of a tire carrying F_x, its
  lateral capacity mu F_z kappa, and an axle's (the sum over its wheels: two-track loads with
  lateral load transfer, each wheel's share of the drive force and of the yaw moment's
  left/right force difference D = 2 M_z / (d (cos delta_f + cos delta_r)));
* the brush saturation slip angle of an axle (seed 000 §3): alpha_sat = arctan(3 cap / C)
  with cap its lateral capacity (single axle: arctan(3 mu F_z kappa / C));
* the understeer gradient of the linear single-track model:
  K = m / l^2 (b / C_f - a / C_r) [s^2/m^2], r_ss = v delta / (l (1 + K v^2));
* the rate of the fastest body mode and the internal steps an explicit integrator needs:
  the spectral radius of the linear 2-DOF matrix A (seed 001 eq. 12) is bounded by its
  row-sum norm rho = max(|a11| + |a12|, |a21| + |a22|) [1/s] (the nonlinear tires' slope never
  exceeds C), and RK4 (or the EKF's Euler prediction) stays stable and accurate with
  h rho <= :data:`H_RHO_MAX`: a step ``dt`` is split into ceil(dt rho / H_RHO_MAX) steps.

Each formula is written once with numpy operations, so the same function compiles for the
scalar kernels and runs on numpy arrays: ``axle_loads(...)`` inside numba code,
``axle_loads_array(...)`` (its pure-Python original, ``.py_func``) on arrays.
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit

__all__ = [
    "GRAVITY",
    "H_RHO_MAX",
    "KAPPA_MIN_RATIO",
    "LOAD_FLOOR",
    "MAX_INTERNAL_STEPS",
    "MAX_STEERING_WHEEL",
    "YAW_SPLIT_COS_FLOOR",
    "alpha_sat_array",
    "alpha_sat_axle",
    "alpha_sat_capacity",
    "axle_capacities_row",
    "axle_loads",
    "axle_loads_array",
    "axle_loads_row",
    "fastest_mode_rate",
    "fastest_mode_rate_row",
    "friction_reduction",
    "internal_steps",
    "lateral_capacity",
    "lateral_capacity_array",
    "longitudinal_split",
    "understeer_gradient",
    "understeer_gradient_row",
    "wheel_loads",
    "yaw_force_difference",
]

GRAVITY = 9.81  # [m/s^2]
LOAD_FLOOR = 0.05  # minimum axle (and wheel) load as a share of its static value [-]
# the largest h rho of an explicit step (RK4's real stability limit is 2.79, Euler's 2)
H_RHO_MAX = 1.0
# the most internal steps a control step may need; vehicles needing more are refused
MAX_INTERNAL_STEPS = 2000
# |F_x| / (mu F_z) is kept below this, so that kappa = sqrt(1 - q^2) stays > 0.0999
KAPPA_MIN_RATIO = 0.995
# the largest steering-wheel angle any maneuver may command [rad]; a vehicle's own end stop,
# steering_ratio x road_wheel_angle_max, may be lower (VehicleParams.steering_wheel_max)
MAX_STEERING_WHEEL = math.radians(720.0)
# floor of cos(delta_f) + cos(delta_r) in the two-track yaw-moment split: the validated angles
# (front road wheels <= 60 deg + a 20 deg overlay, rear <= 20 deg) keep the sum above 1.11, so
# the floor never acts there; it keeps the split finite for any angle the public physics
# functions are given (at a sum of 0 the drive forces have no lever left)
YAW_SPLIT_COS_FLOOR = 1.0


@jit(inline="always")
def axle_loads(m: float, a: float, b: float, h: float, ax: float) -> tuple[float, float]:
    """(F_zf, F_zr) [N] of a vehicle of mass ``m`` [kg], CoG distances ``a``, ``b`` and height
    ``h`` [m] at longitudinal acceleration ``ax`` [m/s^2], each axle at least
    :data:`LOAD_FLOOR` of its static load."""
    ll = a + b
    fzf_s = m * GRAVITY * b / ll
    fzr_s = m * GRAVITY * a / ll
    dz = m * ax * h / ll
    return np.maximum(fzf_s - dz, LOAD_FLOOR * fzf_s), np.maximum(fzr_s + dz, LOAD_FLOOR * fzr_s)


@jit(inline="always")
def axle_loads_row(p: np.ndarray, ax: float) -> tuple[float, float]:
    """:func:`axle_loads` of the vehicle in parameter row ``p``."""
    return axle_loads(p[L.P_M], p[L.P_A], p[L.P_B], p[L.P_H], ax)


@jit(inline="always")
def longitudinal_split(p: np.ndarray, fx: float) -> tuple[float, float]:
    """(F_xf, F_xr) [N]: the total longitudinal force ``fx`` split by ``drive_split_front``
    when driving (fx >= 0) or ``brake_split_front`` when braking."""
    split = p[L.P_SPLIT] if fx >= 0.0 else p[L.P_BSPLIT]
    return split * fx, (1.0 - split) * fx


@jit(inline="always")
def friction_reduction(fx: float, fz: float, mu: float) -> float:
    """kappa = sqrt(1 - (F_x / (mu F_z))^2) of a tire carrying the longitudinal force ``fx``
    [N] at load ``fz`` [N] (|F_x| / (mu F_z) capped at :data:`KAPPA_MIN_RATIO`)."""
    q = np.minimum(np.abs(fx) / np.maximum(mu * fz, 1.0e-300), KAPPA_MIN_RATIO)
    return np.sqrt(1.0 - q * q)


@jit(inline="always")
def lateral_capacity(fz: float, fx: float, mu: float) -> float:
    """mu F_z kappa [N]: the lateral force a tire (or an axle) can still give while carrying
    ``fx``."""
    return mu * fz * friction_reduction(fx, fz, mu)


@jit(inline="always")
def alpha_sat_capacity(capacity: float, c: float) -> float:
    """Brush saturation slip angle [rad] of an axle of lateral capacity ``capacity`` [N] and
    cornering stiffness ``c`` [N/rad]: arctan(3 capacity / C), at least 1e-6."""
    return np.maximum(np.arctan(3.0 * capacity / c), 1.0e-6)


@jit(inline="always")
def alpha_sat_axle(fz: float, fx: float, mu: float, c: float) -> float:
    """Brush saturation slip angle [rad] of an axle: arctan(3 mu F_z kappa / C), kappa from its
    longitudinal force ``fx`` [N]; at least 1e-6 rad."""
    return alpha_sat_capacity(lateral_capacity(fz, fx, mu), c)


@jit(inline="always")
def wheel_loads(p: np.ndarray, fzf: float, fzr: float, ay: float) -> tuple[float, float, float, float]:
    """(F_z,fl, F_z,fr, F_z,rl, F_z,rr) [N] of a two-track vehicle: the axle loads split with
    the lateral load transfer m a_y h / d (shared by ``roll_stiffness_front_share``), which can
    lift at most 95 % of a wheel's share, so each axle's wheel loads add up to its load."""
    dfz = p[L.P_M] * ay * p[L.P_H] / p[L.P_TRACK]
    wf = 0.5 * fzf
    wr = 0.5 * fzr
    lim_f = (1.0 - LOAD_FLOOR) * wf
    lim_r = (1.0 - LOAD_FLOOR) * wr
    dfzf = min(max(p[L.P_ROLLF] * dfz, -lim_f), lim_f)
    dfzr = min(max((1.0 - p[L.P_ROLLF]) * dfz, -lim_r), lim_r)
    return wf - dfzf, wf + dfzf, wr - dfzr, wr + dfzr


@jit(inline="always")
def yaw_force_difference(mz: float, track: float, cdf: float, cdr: float) -> float:
    """Right-minus-left drive-force difference D [N] on each axle that makes the yaw moment
    ``mz`` [N m] (seed 001 eq. 8): D = 2 M_z / (d (cos delta_f + cos delta_r)), the cosine sum
    at least :data:`YAW_SPLIT_COS_FLOOR` (it never divides by a vanishing sum)."""
    return 2.0 * mz / (track * max(cdf + cdr, YAW_SPLIT_COS_FLOOR))


@jit(inline="always")
def axle_capacities_row(
    p: np.ndarray, fzf: float, fzr: float, fxf: float, fxr: float, ay: float, mz: float,
    cdf: float, cdr: float, mu: float,
) -> tuple[float, float]:
    """Lateral capacities (front, rear) [N] of the axles of the vehicle in row ``p``: single
    track, mu F_z kappa of each axle; two track, the sum over its wheels, each with its load
    (:func:`wheel_loads` at lateral acceleration ``ay``), half the axle's longitudinal force
    and half the yaw moment's force difference (:func:`yaw_force_difference`)."""
    if int(p[L.P_MODEL]) == L.MODEL_SINGLE_TRACK:
        return lateral_capacity(fzf, fxf, mu), lateral_capacity(fzr, fxr, mu)
    fzfl, fzfr, fzrl, fzrr = wheel_loads(p, fzf, fzr, ay)
    half = 0.5 * yaw_force_difference(mz, p[L.P_TRACK], cdf, cdr)
    capf = lateral_capacity(fzfl, 0.5 * fxf - half, mu) + lateral_capacity(fzfr, 0.5 * fxf + half, mu)
    capr = lateral_capacity(fzrl, 0.5 * fxr - half, mu) + lateral_capacity(fzrr, 0.5 * fxr + half, mu)
    return capf, capr


@jit(inline="always")
def understeer_gradient(m: float, a: float, b: float, cf: float, cr: float) -> float:
    """K = m / l^2 (b / C_f - a / C_r) [s^2/m^2] (C_f, C_r positive axle stiffnesses [N/rad])."""
    ll = a + b
    return m / (ll * ll) * (b / cf - a / cr)


@jit(inline="always")
def understeer_gradient_row(p: np.ndarray) -> float:
    """:func:`understeer_gradient` of the vehicle in parameter row ``p``."""
    return understeer_gradient(p[L.P_M], p[L.P_A], p[L.P_B], p[L.P_CF], p[L.P_CR])



@jit(inline="always")
def fastest_mode_rate(m: float, iz: float, a: float, b: float, cf: float, cr: float, v: float) -> float:
    """Row-sum norm of the linear 2-DOF system matrix at speed ``v`` [1/s]: an upper bound of
    the rate of the fastest body mode (mass ``m`` [kg], yaw inertia ``iz`` [kg m^2], CoG
    distances [m], axle stiffnesses [N/rad])."""
    a11 = (cf + cr) / (m * v)
    a12 = abs(a * cf - b * cr) / (m * v * v) + 1.0
    a21 = abs(a * cf - b * cr) / iz
    a22 = (a * a * cf + b * b * cr) / (iz * v)
    return max(a11 + a12, a21 + a22)


@jit(inline="always")
def fastest_mode_rate_row(p: np.ndarray, v: float) -> float:
    """:func:`fastest_mode_rate` of the vehicle in parameter row ``p`` at speed ``v`` (at
    least the model's minimum speed)."""
    return fastest_mode_rate(
        p[L.P_M], p[L.P_IZ], p[L.P_A], p[L.P_B], p[L.P_CF], p[L.P_CR], max(v, p[L.P_VMIN])
    )


@jit(inline="always")
def internal_steps(dt: float, rate: float, minimum: int) -> int:
    """Steps a span ``dt`` [s] is split into: at least ``minimum``, and enough that each
    step h has h x ``rate`` <= :data:`H_RHO_MAX` (capped at :data:`MAX_INTERNAL_STEPS`)."""
    n = int(math.ceil(dt * rate / H_RHO_MAX - 1.0e-9))
    return min(max(n, minimum, 1), MAX_INTERNAL_STEPS)


# the same formulas on numpy arrays (broadcasting), for the controllers and plotting
axle_loads_array = axle_loads.py_func
alpha_sat_array = alpha_sat_axle.py_func
lateral_capacity_array = lateral_capacity.py_func
