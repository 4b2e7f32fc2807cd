"""Extended Kalman Filter for sideslip estimation (seed 000 §2) with an adaptive cornering
stiffness, batched over N vehicles.

State x = [beta, r, v_x, theta], input u = [delta_f, delta_r, M_z, a_x,measured],
measurement z = [a_y, r] (lateral accelerometer and yaw-rate gyro). theta scales both axles'
cornering stiffness (C_f, C_r -> theta C_f, theta C_r; 1 = the nominal vehicle): a random
walk, so that the filter follows a plant whose tires are stiffer or softer than its model.
The model is the single-track model of seed 000 with the *nominal* vehicle parameters
(stiffness x theta) and the friction value the controller is given, brush tires (linear if
the nominal tire model is linear), loads and kappa from the measured a_x::

    beta'  = (F_yf cos delta_f + F_yr cos delta_r) / (m v_x) - r
    r'     = (a F_yf cos delta_f - b F_yr cos delta_r + M_z) / I_z
    v_x'   = a_x,m + r beta v_x
    theta' = 0 (+ process noise)
    a_y    = (F_yf cos delta_f + F_yr cos delta_r) / m

theta is observable in cornering below the limit: alpha_f - alpha_r = l r / v_x - delta_f +
delta_r is kinematic, and a_y and the yaw dynamics give the axle forces. At the limit the
forces no longer depend on C (brush: dF/dtheta = -C tan(alpha) (1 - u)^2 with the
utilization u = |tan alpha| / z_sat, 0 when saturated), and with an axle saturated beta and
theta are not separately observable: theta's Kalman gain is faded out between the
utilizations :data:`GATE_LOW` and :data:`GATE_HIGH` of the more utilized axle (a consider,
or Schmidt, update of theta; the Joseph form keeps P the covariance of that gain), so theta
only random-walks there instead of absorbing the friction error. theta is kept in
[0.5, 1.5] (:data:`THETA_MIN`, :data:`THETA_MAX`). With zero theta process noise and zero
initial theta variance (``EKFParams(stiffness_process_noise_std=0)``) the theta row and
column of P stay exactly 0, theta stays 1, and the filter is the fixed-stiffness 3-state
filter (bit for bit).

Discretised with forward Euler at the filter step dt: x_{k|k-1} = x + dt f(x, u_{k-1}),
A_k = I + dt df/dx (analytic Jacobian, incl. d/dtheta: brush F = -C' z (1 - q|z| + q^2 z^2/3),
C' = theta C, q = C'/(3 D), z = tan alpha gives dF/dtheta = (dF/dz) z / theta, 0 when
saturated; linear F = -theta C alpha gives -C alpha). Update with the Joseph form
P = (I - K C) P (I - K C)^T + K R K^T, then symmetrised, which keeps P symmetric positive
semi-definite (definite while theta's variance is positive). After the update v_x is kept
between the model's minimum speed and :data:`SPEED_CLAMP` (100 m/s), |r| below
:data:`YAW_RATE_CLAMP` (10 rad/s), |beta| below 0.6 rad and theta inside [0.5, 1.5] (the
filter's model is meaningless beyond; the envs end an episode well before), and each variance
below the square of that range (:data:`VARIANCE_CEILING`). With the innovation covariance
floored at R (exact in exact arithmetic, see :func:`ekf_step_row`) these keep the filter finite
for every tuning ``EKFParams`` accepts, however badly it matches the sensors (a filter told the
accelerometer is 10^7 times better than it is chased its noise to r = 10^3 rad/s, v_x = 10^127
m/s and overflowed); none of them acts on a well-tuned filter.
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

__all__ = [
    "GATE_HIGH",
    "GATE_LOW",
    "MEASUREMENT_STD_MIN",
    "NXH",
    "SPEED_CLAMP",
    "THETA_MAX",
    "THETA_MIN",
    "VARIANCE_CEILING",
    "YAW_RATE_CLAMP",
    "ekf_batch",
    "ekf_jacobians",
    "ekf_step",
    "ekf_step_row",
    "stiffness_gate",
    "variance_ceiling",
]

NXH = 4  # filter states: beta, r, v_x, theta
BETA_CLAMP = 0.6
THETA_MIN = 0.5  # range of the cornering-stiffness scale theta [-]
THETA_MAX = 1.5
# the rest of the filter model's domain: |r| (a yaw-rate gyro's range is 1.7-5 rad/s) and v_x
# (the maneuvers' speeds end at 70 m/s) [rad/s, m/s]
YAW_RATE_CLAMP = 10.0
SPEED_CLAMP = 100.0
# ceiling of each state's variance: the square of its clamp (theta: of its range); a larger
# variance carries no information the clamps leave, and bounding it keeps P finite when the
# tuning makes the filter chase noise (P <- D P D, D diagonal: still symmetric PSD)
VARIANCE_CEILING = (BETA_CLAMP**2, YAW_RATE_CLAMP**2, SPEED_CLAMP**2, (THETA_MAX - THETA_MIN) ** 2)
# smallest measurement noise standard deviation [m/s^2, rad/s]: its variance (1e-12) must stay
# resolvable next to the predicted measurement covariance in double precision
MEASUREMENT_STD_MIN = 1.0e-6
# theta's gain is faded out between these utilizations u = |tan alpha| / z_sat of the more
# utilized axle: at the limit the forces no longer depend on C (brush: dF/dtheta =
# -C z (1 - u)^2, 0 from u = 1 on), and with an axle saturated beta and theta are not
# separately observable, so theta would otherwise wander along with any friction error
GATE_LOW = 0.9
GATE_HIGH = 1.0


@jit(inline="always")
def _axle(
    alpha: float, fz: float, fx: float, mu: float, c: float, theta: float, linear: bool
) -> tuple[float, float, float, float]:
    """(F_y, dF_y/dalpha, dF_y/dtheta, utilization |tan alpha| / z_sat) of an axle of
    stiffness theta c (utilization 0 for the linear tire, 1 when saturated or unloaded)."""
    if linear:
        return -theta * c * alpha, -theta * c, -c * alpha, 0.0
    fmax = KAPPA_MIN_RATIO * mu * fz
    fxc = min(max(fx, -fmax), fmax)
    kappa = friction_reduction_scalar(fxc, fz, mu)
    fy, dfda = brush_fy_dfy_scalar(alpha, fz, mu, theta * c, kappa)
    if dfda == 0.0:  # saturated (or unloaded): the force does not depend on C
        return fy, 0.0, 0.0, 1.0
    # F = g(theta c tan(alpha)): dF/dtheta = (dF/dz) z / theta, dF/dalpha = (dF/dz)(1 + z^2)
    z = math.tan(alpha)
    return fy, dfda, dfda * z / ((1.0 + z * z) * theta), abs(z) * theta * c / (3.0 * mu * fz * kappa)


@jit(inline="always")
def ekf_model_row(
    beta: float, r: float, vx: float, theta: float, df: float, dr: float, mz: float,
    axm: float, mu: float, p: np.ndarray,
) -> tuple[
    float, float, float,
    float, float, float, float, float, float, float, float, float, float, float, float,
    float, float, float, float, float, float,
]:
    """Model of one vehicle: (f_beta, f_r, f_vx, J[0:3, 0:4] (row-major; theta's row of f
    and J is 0), a_y, dAy/dbeta, dAy/dr, dAy/dvx, dAy/dtheta, the larger axle utilization
    |tan alpha| / z_sat (brush; 0 for the linear tire))."""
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
    fyf, dff, tff, uf = _axle(af, fzf, fxf, mu, p[L.P_CF], theta, linear)
    fyr, dfr, tfr, ur = _axle(ar, fzr, fxr, mu, p[L.P_CR], theta, linear)
    cf = math.cos(df)
    cr = math.cos(dr)
    fy = fyf * cf + fyr * cr
    ay = fy / m
    # d(alpha)/d(state)
    # alpha_f: d/dbeta = 1, d/dr = a/v, d/dv = -a r / v^2 ; alpha_r: 1, -b/v, b r / v^2
    dfy_db = dff * cf + dfr * cr
    dfy_dr = dff * cf * a / v - dfr * cr * b / v
    dfy_dv = -dff * cf * a * r / (v * v) + dfr * cr * b * r / (v * v)
    dfy_dt = tff * cf + tfr * cr
    dmz_db = a * dff * cf - b * dfr * cr
    dmz_dr = a * a * dff * cf / v + b * b * dfr * cr / v
    dmz_dv = -a * a * dff * cf * r / (v * v) - b * b * dfr * cr * r / (v * v)
    dmz_dt = a * tff * cf - b * tfr * cr
    f0 = fy / (m * v) - r
    f1 = (a * fyf * cf - b * fyr * cr + mz) / iz
    f2 = axm + r * beta * v
    j00 = dfy_db / (m * v)
    j01 = dfy_dr / (m * v) - 1.0
    j02 = dfy_dv / (m * v) - fy / (m * v * v)
    j03 = dfy_dt / (m * v)
    j10 = dmz_db / iz
    j11 = dmz_dr / iz
    j12 = dmz_dv / iz
    j13 = dmz_dt / iz
    j20 = r * v
    j21 = beta * v
    j22 = r * beta
    return (
        f0, f1, f2, j00, j01, j02, j03, j10, j11, j12, j13, j20, j21, j22, 0.0,
        ay, dfy_db / m, dfy_dr / m, dfy_dv / m, dfy_dt / m, max(uf, ur),
    )


@jit(inline="always")
def stiffness_gate(u: float) -> float:
    """Weight of theta's Kalman gain at axle utilization ``u``: 1 up to :data:`GATE_LOW`,
    0 from :data:`GATE_HIGH`, linear between."""
    if u <= GATE_LOW:
        return 1.0
    if u >= GATE_HIGH:
        return 0.0
    return (GATE_HIGH - u) / (GATE_HIGH - GATE_LOW)


@jit(inline="always")
def _sandwich(A: np.ndarray, P: np.ndarray, out: np.ndarray, T: np.ndarray) -> None:
    """out = A P A^T for 4x4 matrices (``T`` scratch), symmetric by construction."""
    for i in range(NXH):
        for j in range(NXH):
            T[i, j] = A[i, 0] * P[0, j] + A[i, 1] * P[1, j] + A[i, 2] * P[2, j] + A[i, 3] * P[3, j]
    for i in range(NXH):
        for j in range(i, NXH):
            v = T[i, 0] * A[j, 0] + T[i, 1] * A[j, 1] + T[i, 2] * A[j, 2] + T[i, 3] * A[j, 3]
            out[i, j] = v
            out[j, i] = v


@jit(inline="always")
def variance_ceiling(P: np.ndarray) -> None:
    """Scale row and column i of ``P`` by sqrt(ceiling_i / P_ii) where P_ii exceeds
    :data:`VARIANCE_CEILING` (a diagonal congruence: P stays symmetric PSD)."""
    d0 = math.sqrt(VARIANCE_CEILING[0] / P[0, 0]) if P[0, 0] > VARIANCE_CEILING[0] else 1.0
    d1 = math.sqrt(VARIANCE_CEILING[1] / P[1, 1]) if P[1, 1] > VARIANCE_CEILING[1] else 1.0
    d2 = math.sqrt(VARIANCE_CEILING[2] / P[2, 2]) if P[2, 2] > VARIANCE_CEILING[2] else 1.0
    d3 = math.sqrt(VARIANCE_CEILING[3] / P[3, 3]) if P[3, 3] > VARIANCE_CEILING[3] else 1.0
    if d0 == 1.0 and d1 == 1.0 and d2 == 1.0 and d3 == 1.0:
        return
    d = (d0, d1, d2, d3)
    for i in range(NXH):
        for j in range(NXH):
            P[i, j] *= d[i] * d[j]
    for i in range(NXH):
        P[i, i] = min(P[i, i], VARIANCE_CEILING[i])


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
) -> float:
    """One predict-update cycle of one vehicle, in place on ``xh`` (4,) and ``P`` (4, 4).

    ``u_prev``/``u_now`` rows are (delta_f, delta_r, M_z, a_x,m) of step k-1 and k; ``q``
    (4,) and ``rr`` (2,) the diagonals of Q and R; ``A``, ``Pp``, ``T`` scratch (4, 4) arrays.

    :return: the lateral-acceleration innovation z_ay - h(x_k|k-1, u_k) [m/s^2]: the measured
        a_y minus what the model predicts before the update
    """
    # predict: Euler x + h f(x, u) in n steps (n = 1 unless the model's fastest mode needs
    # more, see physics.common.internal_steps); A = prod_k (I + h J_k); theta is constant
    n = internal_steps(dt, fastest_mode_rate_row(p, xh[2]), 1)
    h = dt / n
    xb = xh[0]
    xr = xh[1]
    xv = xh[2]
    th = xh[3]
    for j in range(NXH):
        A[3, j] = 1.0 if j == 3 else 0.0
    for k in range(n):
        res = ekf_model_row(xb, xr, xv, th, u_prev[0], u_prev[1], u_prev[2], u_prev[3], mu, p)
        if k == 0:
            for i in range(3):
                for j in range(NXH):
                    A[i, j] = h * res[3 + NXH * i + j] + (1.0 if i == j else 0.0)
        else:  # A <- (I + h J) A (rows 0-2; theta's row stays e_3), with Pp and T as scratch
            for i in range(3):
                for j in range(NXH):
                    Pp[i, j] = h * res[3 + NXH * i + j] + (1.0 if i == j else 0.0)
            for i in range(3):
                for j in range(NXH):
                    T[i, j] = (
                        Pp[i, 0] * A[0, j] + Pp[i, 1] * A[1, j] + Pp[i, 2] * A[2, j]
                        + Pp[i, 3] * A[3, j]
                    )
            for i in range(3):
                for j in range(NXH):
                    A[i, j] = T[i, j]
        xb = xb + h * res[0]
        xr = xr + h * res[1]
        xv = max(xv + h * res[2], p[L.P_VMIN])
    # Pp = A P A^T + Q  (T = A P, then T A^T; symmetric: upper triangle, mirrored)
    _sandwich(A, P, Pp, T)
    for i in range(NXH):
        Pp[i, i] += q[i]
    # update with h(x_pred, u_now)
    hres = ekf_model_row(xb, xr, xv, th, u_now[0], u_now[1], u_now[2], u_now[3], mu, p)
    h0 = hres[15]
    c0 = hres[16]
    c1 = hres[17]
    c2 = hres[18]
    c3 = hres[19]
    # PHt (4x2): column 0 = Pp c^T, column 1 = Pp e_r (C row 1 = [0, 1, 0, 0])
    ph00 = Pp[0, 0] * c0 + Pp[0, 1] * c1 + Pp[0, 2] * c2 + Pp[0, 3] * c3
    ph10 = Pp[1, 0] * c0 + Pp[1, 1] * c1 + Pp[1, 2] * c2 + Pp[1, 3] * c3
    ph20 = Pp[2, 0] * c0 + Pp[2, 1] * c1 + Pp[2, 2] * c2 + Pp[2, 3] * c3
    ph30 = Pp[3, 0] * c0 + Pp[3, 1] * c1 + Pp[3, 2] * c2 + Pp[3, 3] * c3
    ph01 = Pp[0, 1]
    ph11 = Pp[1, 1]
    ph21 = Pp[2, 1]
    ph31 = Pp[3, 1]
    s00 = c0 * ph00 + c1 * ph10 + c2 * ph20 + c3 * ph30 + rr[0]
    s01 = c0 * ph01 + c1 * ph11 + c2 * ph21 + c3 * ph31
    s10 = ph10
    s11 = ph11 + rr[1]
    # S = C Pp C^T + R: s00 >= r0, s11 >= r1 and det S >= s00 r1 (its Schur complement is at
    # least r1) for any PSD Pp; smaller computed values are round-off (an ill-conditioned
    # tuning), and the floors keep S invertible. They never act on a well-conditioned filter.
    s00 = max(s00, rr[0])
    s11 = max(s11, rr[1])
    det = max(s00 * s11 - s01 * s10, s00 * rr[1])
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
    # theta learns only below the limit: its gain fades out between the utilizations
    # GATE_LOW and GATE_HIGH of the more utilized axle (a consider / Schmidt update: the
    # Joseph form below gives the covariance of this suboptimal gain exactly)
    w = stiffness_gate(hres[20])
    k30 = (ph30 * i00 + ph31 * i10) * w
    k31 = (ph30 * i01 + ph31 * i11) * w
    y0 = z0 - h0
    y1 = z1 - xr
    xh[0] = xb + k00 * y0 + k01 * y1
    xh[1] = xr + k10 * y0 + k11 * y1
    xh[2] = xv + k20 * y0 + k21 * y1
    xh[3] = th + k30 * y0 + k31 * y1
    # Joseph form: P = (I - K C) Pp (I - K C)^T + K R K^T, with C = [c, [0, 1, 0, 0]]
    # A <- I - K C
    kk0 = (k00, k10, k20, k30)
    kk1 = (k01, k11, k21, k31)
    cc = (c0, c1, c2, c3)
    for i in range(NXH):
        for j in range(NXH):
            v = (1.0 if i == j else 0.0) - kk0[i] * cc[j]
            if j == 1:
                v -= kk1[i]
            A[i, j] = v
    _sandwich(A, Pp, P, T)
    for i in range(NXH):
        for j in range(i, NXH):
            v = P[i, j] + kk0[i] * rr[0] * kk0[j] + kk1[i] * rr[1] * kk1[j]
            P[i, j] = v
            P[j, i] = v
    vmin = p[L.P_VMIN]
    if xh[2] < vmin:
        xh[2] = vmin
    elif xh[2] > SPEED_CLAMP:
        xh[2] = SPEED_CLAMP
    if xh[1] > YAW_RATE_CLAMP:
        xh[1] = YAW_RATE_CLAMP
    elif xh[1] < -YAW_RATE_CLAMP:
        xh[1] = -YAW_RATE_CLAMP
    variance_ceiling(P)
    if xh[0] > BETA_CLAMP:
        xh[0] = BETA_CLAMP
    elif xh[0] < -BETA_CLAMP:
        xh[0] = -BETA_CLAMP
    if xh[3] > THETA_MAX:
        xh[3] = THETA_MAX
    elif xh[3] < THETA_MIN:
        xh[3] = THETA_MIN
    return y0


@jit
def ekf_batch(xh, P, u_prev, u_now, z, mu, p, q, rr, dt, innovation):
    """:func:`ekf_step_row` over N vehicles, in place, without argument checks (the batched
    kernel behind :func:`ekf_step`; for benchmarks); the a_y innovations go to ``innovation``
    (N,)."""
    A = np.empty((NXH, NXH))
    Pp = np.empty((NXH, NXH))
    T = np.empty((NXH, NXH))
    for i in range(xh.shape[0]):
        innovation[i] = ekf_step_row(
            xh[i], P[i], u_prev[i], u_now[i], z[i, 0], z[i, 1], mu[i], p[i], q, rr, dt, A, Pp, T
        )


@jit
def _model_batch(x, u, mu, p, out):
    for i in range(x.shape[0]):
        res = ekf_model_row(
            x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i, 0], u[i, 1], u[i, 2], u[i, 3], mu[i], p[i]
        )
        for j in range(21):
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


def _check_theta(x: np.ndarray) -> None:
    if np.any(x[:, 3] <= 0.0):
        raise ValueError(f"x[:, 3] (theta, the stiffness scale) must be > 0, got {x[:, 3]!r}")


def ekf_jacobians(
    x: np.ndarray, u: np.ndarray, mu: object, params: object
) -> dict[str, np.ndarray]:
    """The filter model at (x, u) for N vehicles: continuous f, its Jacobian, h and C.

    :param x: (N, 4) estimates (beta [rad], r [rad/s], v_x [m/s], theta [-])
    :param u: (N, 4) inputs (delta_f [rad], delta_r [rad], M_z [N m], a_x,m [m/s^2])
    :param mu: friction coefficient the filter assumes, scalar or (N,)
    :param params: nominal ``VehicleParams`` or packed rows
    :return: ``f`` (N, 4), ``F`` (N, 4, 4) = df/dx, ``h`` (N, 2), ``H`` (N, 2, 4) (theta's
        row of f and F is 0), ``utilization`` (N,): the larger axle utilization |tan alpha| /
        z_sat that gates theta's gain (:func:`stiffness_gate`)
    """
    x_ = _rows("x", x, NXH)
    _check_theta(x_)
    n = x_.shape[0]
    u_ = _rows("u", u, 4, n)
    mu_ = _rows("mu", mu, 1, n)
    p = _param_rows(params, n)
    out = np.empty((n, 21))
    _model_batch(x_, u_, mu_, p, out)
    f = np.zeros((n, NXH))
    f[:, 0:3] = out[:, 0:3]
    F = np.zeros((n, NXH, NXH))
    F[:, 0:3, :] = out[:, 3:15].reshape(n, 3, NXH)
    H = np.zeros((n, 2, NXH))
    H[:, 0, :] = out[:, 16:20]
    H[:, 1, 1] = 1.0
    return {
        "f": f, "F": F, "h": np.stack([out[:, 15], x_[:, 1]], axis=1), "H": H,
        "utilization": out[:, 20].copy(),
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
    return_innovation: bool = False,
) -> tuple[np.ndarray, ...]:
    """One predict-update cycle for N vehicles (pure: returns new arrays).

    :param x: (N, 4) estimates (beta, r, v_x, theta)
    :param P: (N, 4, 4) covariances
    :param u_prev: (N, 4) inputs of step k-1 (prediction)
    :param u_now: (N, 4) inputs of step k (measurement model)
    :param z: (N, 2) measurements (a_y [m/s^2], r [rad/s])
    :param mu: friction the filter assumes, scalar or (N,)
    :param params: nominal ``VehicleParams`` or packed rows
    :param Q: (4, 4) diagonal process noise covariance (theta's entry may be 0: fixed
        stiffness, with P's theta row and column 0)
    :param R: (2, 2) diagonal measurement noise covariance
    :param dt: filter step [s]
    :param return_innovation: also return the (N,) lateral-acceleration innovations
        z_ay - h(x_k|k-1, u_k) [m/s^2] of the update
    :return: (x, P) after the update (and the innovations)
    """
    x_ = _rows("x", x, NXH).copy()
    _check_theta(x_)
    n = x_.shape[0]
    P_ = np.asarray(P, dtype=np.float64)
    if P_.ndim == 2:
        P_ = P_[None]
    if P_.shape != (n, NXH, NXH) and P_.shape != (1, NXH, NXH):
        raise ValueError(f"P must have shape (N, 4, 4), got {P_.shape}")
    if not np.all(np.isfinite(P_)):
        raise ValueError("P contains NaN or inf")
    P_ = np.ascontiguousarray(np.broadcast_to(P_, (n, NXH, NXH))).copy()
    q = np.ascontiguousarray(np.diag(np.asarray(Q, dtype=float)))
    rr = np.ascontiguousarray(np.diag(np.asarray(R, dtype=float)))
    if (
        q.shape != (NXH,) or rr.shape != (2,) or np.any(q[:3] <= 0) or not q[3] >= 0
        or np.any(rr < MEASUREMENT_STD_MIN**2)
    ):
        raise ValueError(
            "Q must be (4, 4) and R (2, 2), both with positive diagonals (Q's theta entry >= 0, R's at "
            f"least {MEASUREMENT_STD_MIN**2:g}: a standard deviation of at least {MEASUREMENT_STD_MIN:g})"
        )
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} must be > 0 s")
    innovation = np.zeros(n)
    ekf_batch(
        x_, P_, _rows("u_prev", u_prev, 4, n), _rows("u_now", u_now, 4, n), _rows("z", z, 2, n),
        _rows("mu", mu, 1, n), _param_rows(params, n), q, rr, float(dt), innovation,
    )
    return (x_, P_, innovation) if return_innovation else (x_, P_)
