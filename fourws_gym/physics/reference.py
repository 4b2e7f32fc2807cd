"""Linear 2-DOF (bicycle) reference model, seed 001 eq. 12, and its closed forms.

In this project's sign convention (positive axle stiffnesses C = -2 k of seed 001)::

    d/dt [beta, r] = A [beta, r] + B [delta_f, delta_r]
    A = [[-(C_f + C_r)/(m v),        -(a C_f - b C_r)/(m v^2) - 1],
         [-(a C_f - b C_r)/I_z,      -(a^2 C_f + b^2 C_r)/(I_z v)]]
    B = [[C_f/(m v),     C_r/(m v)],
         [a C_f/I_z,    -b C_r/I_z]]

Steady state with delta_r = 0: r = v delta_f / (l (1 + K v^2)), K = m/l^2 (b/C_f - a/C_r),
beta = (b - a m v^2 / (C_r l)) delta_f / (l (1 + K v^2)).
Zero steady-state sideslip rear/front ratio:
delta_r / delta_f = (-b + a m v^2/(C_r l)) / (a + b m v^2/(C_f l)), which changes sign at
v_0 = sqrt(C_r b l / (a m)).
"""

from __future__ import annotations

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import internal_steps

__all__ = [
    "linear_2dof_matrices",
    "steady_state_sideslip_gain",
    "steady_state_yaw_gain",
    "zero_sideslip_ratio",
]


@jit
def ref_step_row(
    beta: float, r: float, df: float, v: float, p: np.ndarray, dt: float
) -> tuple[float, float]:
    """The reference model over ``dt`` (front steer only: the driver's intended response),
    input held: RK4 in as many steps as its fastest mode needs
    (:func:`~fourws_gym.physics.common.internal_steps`; one at the default dt for cars of
    ordinary mass and inertia); the coefficients are computed once."""
    m = p[L.P_M]
    iz = p[L.P_IZ]
    a = p[L.P_A]
    b = p[L.P_B]
    cf = p[L.P_CF]
    cr = p[L.P_CR]
    inv_mv = 1.0 / (m * v)
    inv_v = 1.0 / v
    a11 = -(cf + cr) * inv_mv
    a12 = -(a * cf - b * cr) * inv_mv * inv_v - 1.0
    a21 = -(a * cf - b * cr) / iz
    a22 = -(a * a * cf + b * b * cr) / iz * inv_v
    u1 = cf * inv_mv * df
    u2 = a * cf / iz * df
    n = internal_steps(dt, max(abs(a11) + abs(a12), abs(a21) + abs(a22)), 1)
    h = dt / n
    for _ in range(n):
        k1b = a11 * beta + a12 * r + u1
        k1r = a21 * beta + a22 * r + u2
        b2 = beta + 0.5 * h * k1b
        r2 = r + 0.5 * h * k1r
        k2b = a11 * b2 + a12 * r2 + u1
        k2r = a21 * b2 + a22 * r2 + u2
        b3 = beta + 0.5 * h * k2b
        r3 = r + 0.5 * h * k2r
        k3b = a11 * b3 + a12 * r3 + u1
        k3r = a21 * b3 + a22 * r3 + u2
        b4 = beta + h * k3b
        r4 = r + h * k3r
        k4b = a11 * b4 + a12 * r4 + u1
        k4r = a21 * b4 + a22 * r4 + u2
        w = h / 6.0
        beta = beta + w * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
        r = r + w * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
    return beta, r


def _geom(vehicle: object) -> tuple[float, float, float, float, float, float]:
    p = vehicle.to_array() if hasattr(vehicle, "to_array") else np.asarray(vehicle, dtype=float)
    return p[L.P_M], p[L.P_IZ], p[L.P_A], p[L.P_B], p[L.P_CF], p[L.P_CR]


def _check_speed(v: np.ndarray) -> None:
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"speed must be finite and > 0 m/s, got {v!r}")


def linear_2dof_matrices(vehicle: object, v_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """(A (2x2), B (2x2)) of the linear model at speed ``v_mps`` [m/s]; B's columns are
    delta_f and delta_r.

    :param vehicle: a ``VehicleParams`` or packed parameter row
    :param v_mps: speed [m/s]
    """
    _check_speed(np.asarray(v_mps))
    m, iz, a, b, cf, cr = _geom(vehicle)
    A = np.array(
        [
            [-(cf + cr) / (m * v_mps), -(a * cf - b * cr) / (m * v_mps * v_mps) - 1.0],
            [-(a * cf - b * cr) / iz, -(a * a * cf + b * b * cr) / (iz * v_mps)],
        ]
    )
    B = np.array([[cf / (m * v_mps), cr / (m * v_mps)], [a * cf / iz, -b * cr / iz]])
    return A, B


def steady_state_yaw_gain(vehicle: object, v_mps: np.ndarray | float) -> np.ndarray:
    """r / delta_f = v_mps / (l (1 + K v_mps^2)) [1/s] with delta_r = 0."""
    v_mps = np.asarray(v_mps, dtype=float)
    _check_speed(v_mps)
    m, _, a, b, cf, cr = _geom(vehicle)
    ll = a + b
    k = m / ll**2 * (b / cf - a / cr)
    return v_mps / (ll * (1.0 + k * v_mps * v_mps))


def steady_state_sideslip_gain(vehicle: object, v_mps: np.ndarray | float) -> np.ndarray:
    """beta / delta_f = (b - a m v_mps^2 / (C_r l)) / (l (1 + K v_mps^2)) [-] with delta_r = 0."""
    v_mps = np.asarray(v_mps, dtype=float)
    _check_speed(v_mps)
    m, _, a, b, cf, cr = _geom(vehicle)
    ll = a + b
    k = m / ll**2 * (b / cf - a / cr)
    return (b - a * m * v_mps * v_mps / (cr * ll)) / (ll * (1.0 + k * v_mps * v_mps))


@jit(inline="always")
def zero_sideslip_ratio_scalar(v: float, p: np.ndarray) -> float:
    """delta_r / delta_f giving zero steady-state sideslip (linear model)."""
    m = p[L.P_M]
    a = p[L.P_A]
    b = p[L.P_B]
    cf = p[L.P_CF]
    cr = p[L.P_CR]
    ll = a + b
    return (-b + a * m * v * v / (cr * ll)) / (a + b * m * v * v / (cf * ll))


def zero_sideslip_ratio(vehicle: object, v_mps: np.ndarray | float) -> np.ndarray:
    """delta_r / delta_f = (-b + a m v_mps^2/(C_r l)) / (a + b m v_mps^2/(C_f l)) [-]."""
    v_mps = np.asarray(v_mps, dtype=float)
    _check_speed(v_mps)
    m, _, a, b, cf, cr = _geom(vehicle)
    ll = a + b
    return (-b + a * m * v_mps * v_mps / (cr * ll)) / (a + b * m * v_mps * v_mps / (cf * ll))
