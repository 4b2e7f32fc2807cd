"""Extended Kalman Filter for sideslip estimation (seed 000 §2), batched over N vehicles.

State x = [beta, r, v_x], input u = [delta_f, delta_r, M_z, a_x,measured], measurement
z = [a_y, r] (lateral accelerometer and yaw-rate gyro). The model is the single-track model
of seed 000 with the *nominal* vehicle parameters and the friction value the controller is
given, brush tires (linear if the nominal tire model is linear), loads and kappa from the
measured a_x::

    beta' = (F_yf cos delta_f + F_yr cos delta_r) / (m v_x) - r
    r'    = (a F_yf cos delta_f - b F_yr cos delta_r + M_z) / I_z
    v_x'  = a_x,m + r beta v_x
    a_y   = (F_yf cos delta_f + F_yr cos delta_r) / m

Discretised with forward Euler at the filter step dt: x_{k|k-1} = x + dt f(x, u_{k-1}),
A_k = I + dt df/dx (analytic Jacobian). Update with the Joseph form
P = (I - K C) P (I - K C)^T + K R K^T, then symmetrised, which keeps P symmetric positive
definite. v_x is kept above the model's minimum speed and |beta| below 0.6 rad after the
update (the filter's model is meaningless beyond; the envs end an episode well before).
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import (
    KAPPA_MIN_RATIO,
    axle_loads_row,
    fastest_mode_rate_row,
    internal_steps,
    longitudinal_split,
)
from fourws_gym.physics.tires import brush_fy_dfy_scalar, friction_reduction_scalar

__all__ = ["ekf_batch", "ekf_jacobians", "ekf_step", "ekf_step_row"]

BETA_CLAMP = 0.6


@jit(inline="always")
def _axle(alpha: float, fz: float, fx: float, mu: float, c: float, linear: bool) -> tuple[float, float]:
    if linear:
        return -c * alpha, -c
    fmax = KAPPA_MIN_RATIO * mu * fz
    fxc = min(max(fx, -fmax), fmax)
    kappa = friction_reduction_scalar(fxc, fz, mu)
    return brush_fy_dfy_scalar(alpha, fz, mu, c, kappa)


@jit
def ekf_model_row(
    beta: float, r: float, vx: float, df: float, dr: float, mz: float, axm: float, mu: float,
    p: np.ndarray,
) -> tuple[
    float, float, float,
    float, float, float, float, float, float, float, float, float,
    float, float, float, float,
]:
    """Model of one vehicle: (f_beta, f_r, f_vx, J00..J22 (row-major), a_y, dAy/dbeta,
    dAy/dr, dAy/dvx)."""
    m = p[L.P_M]
    iz = p[L.P_IZ]
    a = p[L.P_A]
    b = p[L.P_B]
    linear = int(p[L.P_TIRE]) == L.TIRE_LINEAR
    v = max(vx, p[L.P_VMIN])
    fzf, fzr = axle_loads_row(p, axm)
    fxf, fxr = longitudinal_split(p, m * axm)
    af = beta + a * r / v - df
    ar = beta - b * r / v - dr
    fyf, dff = _axle(af, fzf, fxf, mu, p[L.P_CF], linear)
    fyr, dfr = _axle(ar, fzr, fxr, mu, p[L.P_CR], linear)
    cf = math.cos(df)
    cr = math.cos(dr)
    fy = fyf * cf + fyr * cr
    ay = fy / m
    # d(alpha)/d(state)
    # alpha_f: d/dbeta = 1, d/dr = a/v, d/dv = -a r / v^2 ; alpha_r: 1, -b/v, b r / v^2
    dfy_db = dff * cf + dfr * cr
    dfy_dr = dff * cf * a / v - dfr * cr * b / v
    dfy_dv = -dff * cf * a * r / (v * v) + dfr * cr * b * r / (v * v)
    dmz_db = a * dff * cf - b * dfr * cr
    dmz_dr = a * a * dff * cf / v + b * b * dfr * cr / v
    dmz_dv = -a * a * dff * cf * r / (v * v) - b * b * dfr * cr * r / (v * v)
    f0 = fy / (m * v) - r
    f1 = (a * fyf * cf - b * fyr * cr + mz) / iz
    f2 = axm + r * beta * v
    j00 = dfy_db / (m * v)
    j01 = dfy_dr / (m * v) - 1.0
    j02 = dfy_dv / (m * v) - fy / (m * v * v)
    j10 = dmz_db / iz
    j11 = dmz_dr / iz
    j12 = dmz_dv / iz
    j20 = r * v
    j21 = beta * v
    j22 = r * beta
    return (
        f0, f1, f2, j00, j01, j02, j10, j11, j12, j20, j21, j22,
        ay, dfy_db / m, dfy_dr / m, dfy_dv / m,
    )


@jit(inline="always")
def _sandwich(A: np.ndarray, P: np.ndarray, out: np.ndarray, T: np.ndarray) -> None:
    """out = A P A^T for 3x3 matrices (``T`` scratch), symmetric by construction."""
    for i in range(3):
        for j in range(3):
            T[i, j] = A[i, 0] * P[0, j] + A[i, 1] * P[1, j] + A[i, 2] * P[2, j]
    for i in range(3):
        for j in range(i, 3):
            v = T[i, 0] * A[j, 0] + T[i, 1] * A[j, 1] + T[i, 2] * A[j, 2]
            out[i, j] = v
            out[j, i] = v


@jit
def ekf_step_row(
    xh: np.ndarray,
    P: np.ndarray,
    u_prev: np.ndarray,
    u_now: np.ndarray,
    z0: float,
    z1: float,
    mu: float,
    p: np.ndarray,
    q: np.ndarray,
    rr: np.ndarray,
    dt: float,
    A: np.ndarray,
    Pp: np.ndarray,
    T: np.ndarray,
) -> None:
    """One predict-update cycle of one vehicle, in place on ``xh`` (3,) and ``P`` (3, 3).

    ``u_prev``/``u_now`` rows are (delta_f, delta_r, M_z, a_x,m) of step k-1 and k; ``q`` and
    ``rr`` the diagonals of Q and R; ``A``, ``Pp``, ``T`` scratch (3, 3) arrays.
    """
    # predict: Euler x + h f(x, u) in n steps (n = 1 unless the model's fastest mode needs
    # more, see physics.common.internal_steps); A = prod_k (I + h J_k)
    n = internal_steps(dt, fastest_mode_rate_row(p, xh[2]), 1)
    h = dt / n
    xb = xh[0]
    xr = xh[1]
    xv = xh[2]
    for k in range(n):
        res = ekf_model_row(xb, xr, xv, u_prev[0], u_prev[1], u_prev[2], u_prev[3], mu, p)
        if k == 0:
            for i in range(3):
                for j in range(3):
                    A[i, j] = h * res[3 + 3 * i + j] + (1.0 if i == j else 0.0)
        else:  # A <- (I + h J) A, with Pp and T as scratch
            for i in range(3):
                for j in range(3):
                    Pp[i, j] = h * res[3 + 3 * i + j] + (1.0 if i == j else 0.0)
            for i in range(3):
                for j in range(3):
                    T[i, j] = Pp[i, 0] * A[0, j] + Pp[i, 1] * A[1, j] + Pp[i, 2] * A[2, j]
            for i in range(3):
                for j in range(3):
                    A[i, j] = T[i, j]
        xb = xb + h * res[0]
        xr = xr + h * res[1]
        xv = max(xv + h * res[2], p[L.P_VMIN])
    # Pp = A P A^T + Q  (T = A P, then T A^T; symmetric: upper triangle, mirrored)
    _sandwich(A, P, Pp, T)
    for i in range(3):
        Pp[i, i] += q[i]
    # update with h(x_pred, u_now)
    hres = ekf_model_row(xb, xr, xv, u_now[0], u_now[1], u_now[2], u_now[3], mu, p)
    h0 = hres[12]
    c00 = hres[13]
    c01 = hres[14]
    c02 = hres[15]
    # PHt (3x2): column 0 = Pp c0^T, column 1 = Pp e_r (C row 1 = [0, 1, 0])
    ph00 = Pp[0, 0] * c00 + Pp[0, 1] * c01 + Pp[0, 2] * c02
    ph10 = Pp[1, 0] * c00 + Pp[1, 1] * c01 + Pp[1, 2] * c02
    ph20 = Pp[2, 0] * c00 + Pp[2, 1] * c01 + Pp[2, 2] * c02
    ph01 = Pp[0, 1]
    ph11 = Pp[1, 1]
    ph21 = Pp[2, 1]
    s00 = c00 * ph00 + c01 * ph10 + c02 * ph20 + rr[0]
    s01 = c00 * ph01 + c01 * ph11 + c02 * ph21
    s10 = ph10
    s11 = ph11 + rr[1]
    det = s00 * s11 - s01 * s10
    i00 = s11 / det
    i01 = -s01 / det
    i10 = -s10 / det
    i11 = s00 / det
    k00 = ph00 * i00 + ph01 * i10
    k01 = ph00 * i01 + ph01 * i11
    k10 = ph10 * i00 + ph11 * i10
    k11 = ph10 * i01 + ph11 * i11
    k20 = ph20 * i00 + ph21 * i10
    k21 = ph20 * i01 + ph21 * i11
    y0 = z0 - h0
    y1 = z1 - xr
    xh[0] = xb + k00 * y0 + k01 * y1
    xh[1] = xr + k10 * y0 + k11 * y1
    xh[2] = xv + k20 * y0 + k21 * y1
    # Joseph form: P = (I - K C) Pp (I - K C)^T + K R K^T, with C = [[c00,c01,c02],[0,1,0]]
    # A <- I - K C
    A[0, 0] = 1.0 - k00 * c00
    A[0, 1] = -k00 * c01 - k01
    A[0, 2] = -k00 * c02
    A[1, 0] = -k10 * c00
    A[1, 1] = 1.0 - k10 * c01 - k11
    A[1, 2] = -k10 * c02
    A[2, 0] = -k20 * c00
    A[2, 1] = -k20 * c01 - k21
    A[2, 2] = 1.0 - k20 * c02
    _sandwich(A, Pp, P, T)
    kk0 = (k00, k10, k20)
    kk1 = (k01, k11, k21)
    for i in range(3):
        for j in range(i, 3):
            v = P[i, j] + kk0[i] * rr[0] * kk0[j] + kk1[i] * rr[1] * kk1[j]
            P[i, j] = v
            P[j, i] = v
    vmin = p[L.P_VMIN]
    if xh[2] < vmin:
        xh[2] = vmin
    if xh[0] > BETA_CLAMP:
        xh[0] = BETA_CLAMP
    elif xh[0] < -BETA_CLAMP:
        xh[0] = -BETA_CLAMP


@jit
def ekf_batch(xh, P, u_prev, u_now, z, mu, p, q, rr, dt):
    """:func:`ekf_step_row` over N vehicles, in place, without argument checks (the batched
    kernel behind :func:`ekf_step`; for benchmarks)."""
    A = np.empty((3, 3))
    Pp = np.empty((3, 3))
    T = np.empty((3, 3))
    for i in range(xh.shape[0]):
        ekf_step_row(
            xh[i], P[i], u_prev[i], u_now[i], z[i, 0], z[i, 1], mu[i], p[i], q, rr, dt, A, Pp, T
        )


@jit
def _model_batch(x, u, mu, p, out):
    for i in range(x.shape[0]):
        res = ekf_model_row(x[i, 0], x[i, 1], x[i, 2], u[i, 0], u[i, 1], u[i, 2], u[i, 3], mu[i], p[i])
        for j in range(16):
            out[i, j] = res[j]


def _rows(name: str, v: object, width: int, n: int | None = None) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 1 and width > 1:
        a = a[None, :]
    if width == 1:
        a = np.atleast_1d(a)
        if n is not None and a.shape[0] == 1 and n > 1:
            a = np.repeat(a, n)
        if a.ndim != 1:
            raise ValueError(f"{name} must be a scalar or (N,), got {a.shape}")
    elif a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {a.shape}")
    if n is not None and a.shape[0] == 1 and n > 1:
        a = np.repeat(a, n, axis=0)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf: {a!r}")
    return np.ascontiguousarray(a)


def _param_rows(params: object, n: int) -> np.ndarray:
    to_array = getattr(params, "to_array", None)
    return _rows("params", to_array() if callable(to_array) else params, L.NP, n)


def ekf_jacobians(
    x: np.ndarray, u: np.ndarray, mu: object, params: object
) -> dict[str, np.ndarray]:
    """The filter model at (x, u) for N vehicles: continuous f, its Jacobian, h and C.

    :param x: (N, 3) estimates (beta [rad], r [rad/s], v_x [m/s])
    :param u: (N, 4) inputs (delta_f [rad], delta_r [rad], M_z [N m], a_x,m [m/s^2])
    :param mu: friction coefficient the filter assumes, scalar or (N,)
    :param params: nominal ``VehicleParams`` or packed rows
    :return: ``f`` (N, 3), ``F`` (N, 3, 3) = df/dx, ``h`` (N, 2), ``H`` (N, 2, 3)
    """
    x_ = _rows("x", x, 3)
    n = x_.shape[0]
    u_ = _rows("u", u, 4, n)
    mu_ = _rows("mu", mu, 1, n)
    p = _param_rows(params, n)
    out = np.empty((n, 16))
    _model_batch(x_, u_, mu_, p, out)
    H = np.zeros((n, 2, 3))
    H[:, 0, :] = out[:, 13:16]
    H[:, 1, 1] = 1.0
    return {
        "f": out[:, 0:3].copy(),
        "F": out[:, 3:12].reshape(n, 3, 3).copy(),
        "h": np.stack([out[:, 12], x_[:, 1]], axis=1),
        "H": H,
    }


def ekf_step(
    x: np.ndarray,
    P: np.ndarray,
    u_prev: np.ndarray,
    u_now: np.ndarray,
    z: np.ndarray,
    mu: object,
    params: object,
    Q: np.ndarray,
    R: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One predict-update cycle for N vehicles (pure: returns new arrays).

    :param x: (N, 3) estimates
    :param P: (N, 3, 3) covariances
    :param u_prev: (N, 4) inputs of step k-1 (prediction)
    :param u_now: (N, 4) inputs of step k (measurement model)
    :param z: (N, 2) measurements (a_y [m/s^2], r [rad/s])
    :param mu: friction the filter assumes, scalar or (N,)
    :param params: nominal ``VehicleParams`` or packed rows
    :param Q: (3, 3) diagonal process noise covariance
    :param R: (2, 2) diagonal measurement noise covariance
    :param dt: filter step [s]
    :return: (x, P) after the update
    """
    x_ = _rows("x", x, 3).copy()
    n = x_.shape[0]
    P_ = np.asarray(P, dtype=np.float64)
    if P_.ndim == 2:
        P_ = P_[None]
    if P_.shape != (n, 3, 3) and P_.shape != (1, 3, 3):
        raise ValueError(f"P must have shape (N, 3, 3), got {P_.shape}")
    if not np.all(np.isfinite(P_)):
        raise ValueError("P contains NaN or inf")
    P_ = np.ascontiguousarray(np.broadcast_to(P_, (n, 3, 3))).copy()
    q = np.ascontiguousarray(np.diag(np.asarray(Q, dtype=float)))
    rr = np.ascontiguousarray(np.diag(np.asarray(R, dtype=float)))
    if q.shape != (3,) or rr.shape != (2,) or np.any(q <= 0) or np.any(rr <= 0):
        raise ValueError("Q must be (3, 3) and R (2, 2), both with positive diagonals")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} must be > 0 s")
    ekf_batch(
        x_, P_, _rows("u_prev", u_prev, 4, n), _rows("u_now", u_now, 4, n), _rows("z", z, 2, n),
        _rows("mu", mu, 1, n), _param_rows(params, n), q, rr, float(dt),
    )
    return x_, P_
