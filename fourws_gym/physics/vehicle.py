"""3-DOF vehicle model (longitudinal, lateral, yaw) with front and rear steer, RK4 integration.

Equations (seed 000 §1, seed 001 eqs. 7-11, DESIGN.md), small-angle kinematics as in the
seeds (beta = v_y / v_x, alpha_f = beta + a r / v_x - delta_f, alpha_r = beta - b r / v_x -
delta_r; valid while |beta| stays below roughly 15 deg, where the envs end an episode)::

    v_x' = r v_y + a_x                      a_x = sum F_x / m
    v_y' = -r v_x + a_y                     a_y = (F_yf cos delta_f + F_yr cos delta_r) / m
    r'   = (a F_yf cos delta_f - b F_yr cos delta_r + M) / I_z
    X'   = v_x cos psi - v_y sin psi,  Y' = v_x sin psi + v_y cos psi,  psi' = r

Loads (seed 000 §3): F_zf = m (g b - a_x h) / l, F_zr = m (g a + a_x h) / l, each kept above 5 %
of its static value. The longitudinal acceleration demand comes from a speed controller that
tracks the target speed of the maneuver, a_x,dem = a_profile + K_v (v_target - v_x) - r v_y,
limited to +-0.8 mu g (a driver does not floor it or lock the brakes in a spin); it is split
between the axles by ``drive_split_front`` (driving) or ``brake_split_front`` (braking); a
traction control keeps each driven axle's drive force below ``TRACTION_SHARE`` = 0.5 of its
mu F_z (its lateral capacity stays >= 87 %: the throttle never spins up a sliding driven axle,
where the bare demand would take kappa down to 0.1); and it is limited by the tires (brush: |F_x|
<= 0.995 mu F_z; UniTire: the wheel slip that gives the demand in pure slip, after which the
combined-slip model gives the forces the tire really delivers). A target speed below zero
means the throttle is released (coasting, as FMVSS 126 and the NHTSA fishhook run): no
longitudinal force. Steer drag (F_y sin delta) and aerodynamic drag are not modelled: the
speed controller would absorb them.

single_track: one tire per axle; the active yaw moment M_z acts directly on the body.
two_track: four wheels; lateral load transfer m (v_x r) h / d split by
``roll_stiffness_front_share`` (quasi-static lateral acceleration v_x r); the yaw-moment
command becomes a right-minus-left drive-force difference D on both axles,
D = 2 M_z / (d (cos delta_f + cos delta_r)), and the body feels the moment the tires deliver,
M_D = d/2 ((F_x,fr - F_x,fl) cos delta_f + (F_x,rr - F_x,rl) cos delta_r) (seed 001 eq. 8).

Integration: classic RK4 of the body states (v_x, v_y, r), inputs held over the control step
(zero-order hold), ``n_substeps`` substeps per control step ``dt``, or more where the fastest
body mode needs them (h rho <= 1 with rho the row-sum bound of the linear model's rate at the
current speed, :func:`fourws_gym.physics.common.internal_steps`: light cars, tiny yaw
inertias, large dt and low speeds integrate stably); heading and position follow
each substep with the trapezoid / midpoint rule on the RK4 states (second order, they do not
feed back into the forces). The actuators (first-order lag, rate and angle limits) are
updated once per substep before the RK4 substep, with the exact solution of the lag.
The default dt = 0.01 s with one substep (h = 10 ms) keeps h |lambda| < 0.5 for the fastest
body mode down to 30 km/h (|lambda| ~ (C_f + C_r)/(m v) + (a^2 C_f + b^2 C_r)/(I_z v)); RK4
is fourth order here: on saturating step steers the trajectory at h = 10 ms differs from the
h = 10/128 ms solution by < 3e-6 relative in beta and r, and each halving cuts the
difference ~16x (tests/test_vehicle.py checks halving changes beta and r by < 1e-4).

Below ``min_speed`` the slip angles would divide by ~0: the kernels evaluate forces at
v_x = min_speed (documented limit; the envs terminate there), the public functions raise.
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import (
    GRAVITY,
    KAPPA_MIN_RATIO,
    axle_loads_row,
    fastest_mode_rate_row,
    internal_steps,
    lateral_capacity,
    longitudinal_split,
    wheel_loads,
    yaw_force_difference,
)
from fourws_gym.physics.tires import (
    brush_fy_scalar,
    friction_reduction_scalar,
    unitire_scalar,
    unitire_slip_scalar,
)

__all__ = [
    "COAST",
    "GRAVITY",
    "SPEED_GAIN",
    "TRACTION_SHARE",
    "derivatives",
    "plant_outputs",
    "step",
    "step_batch",
]

SPEED_GAIN = 1.0  # K_v of the speed controller [1/s]
TRACTION_SHARE = 0.5  # a driven axle's drive force stays below this share of mu F_z
COAST = -1.0  # target speed meaning "throttle released": no longitudinal force


@jit(inline="always")
def _tire(
    alpha: float, fz: float, fx_dem: float, mu: float, c: float, kx: float, e: float, code: int
) -> tuple[float, float]:
    """(F_x, F_y) of one tire (or axle) for slip angle, load and longitudinal demand."""
    if code == L.TIRE_LINEAR:
        return fx_dem, -c * alpha
    if code == L.TIRE_BRUSH:
        fmax = KAPPA_MIN_RATIO * mu * fz
        fx = min(max(fx_dem, -fmax), fmax)
        kappa = friction_reduction_scalar(fx, fz, mu)
        return fx, brush_fy_scalar(alpha, fz, mu, c, kappa)
    sx = unitire_slip_scalar(fx_dem, fz, mu, kx, e)
    if sx < -0.9:
        sx = -0.9
    return unitire_scalar(sx, alpha, fz, mu, kx, c, e)


@jit(inline="always")
def forces_row(
    vx: float,
    vy: float,
    r: float,
    df: float,
    dr: float,
    cdf: float,
    cdr: float,
    mz: float,
    ax_dem: float,
    mu: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float, float]:
    """Tire and body forces of one vehicle (``cdf``, ``cdr``: cos of the steer angles).

    :return: (a_y, a_x, alpha_f, alpha_r, F_yf, F_yr, F_zf, F_zr, F_xf, F_xr, M_body, cap_f,
        cap_r) with cap the axles' lateral capacities (sum of mu F_z kappa over the wheels,
        with the forces each wheel really carries)
    """
    m = p[L.P_M]
    a = p[L.P_A]
    b = p[L.P_B]
    code = int(p[L.P_TIRE])
    e = p[L.P_E]
    vxe = max(vx, p[L.P_VMIN])
    fzf, fzr = axle_loads_row(p, ax_dem)
    beta = vy / vxe
    af = beta + a * r / vxe - df
    ar = beta - b * r / vxe - dr
    xf_dem, xr_dem = longitudinal_split(p, m * ax_dem)
    # traction control: a driven axle never takes more than TRACTION_SHARE of its friction
    if xf_dem > 0.0:
        xf_dem = min(xf_dem, TRACTION_SHARE * mu * fzf)
    if xr_dem > 0.0:
        xr_dem = min(xr_dem, TRACTION_SHARE * mu * fzr)
    if int(p[L.P_MODEL]) == L.MODEL_SINGLE_TRACK:
        fxf, fyf = _tire(af, fzf, xf_dem, mu, p[L.P_CF], p[L.P_KXF], e, code)
        fxr, fyr = _tire(ar, fzr, xr_dem, mu, p[L.P_CR], p[L.P_KXR], e, code)
        mbody = mz
        capf = lateral_capacity(fzf, fxf, mu)
        capr = lateral_capacity(fzr, fxr, mu)
    else:
        # lateral load transfer at the quasi-static lateral acceleration v_x r
        fzfl, fzfr, fzrl, fzrr = wheel_loads(p, fzf, fzr, vxe * r)
        diff = yaw_force_difference(mz, p[L.P_TRACK], cdf, cdr)
        xf = 0.5 * xf_dem
        xr = 0.5 * xr_dem
        cf2 = 0.5 * p[L.P_CF]
        cr2 = 0.5 * p[L.P_CR]
        kf2 = 0.5 * p[L.P_KXF]
        kr2 = 0.5 * p[L.P_KXR]
        fxfl, fyfl = _tire(af, fzfl, xf - 0.5 * diff, mu, cf2, kf2, e, code)
        fxfr, fyfr = _tire(af, fzfr, xf + 0.5 * diff, mu, cf2, kf2, e, code)
        fxrl, fyrl = _tire(ar, fzrl, xr - 0.5 * diff, mu, cr2, kr2, e, code)
        fxrr, fyrr = _tire(ar, fzrr, xr + 0.5 * diff, mu, cr2, kr2, e, code)
        fxf = fxfl + fxfr
        fyf = fyfl + fyfr
        fxr = fxrl + fxrr
        fyr = fyrl + fyrr
        mbody = 0.5 * p[L.P_TRACK] * ((fxfr - fxfl) * cdf + (fxrr - fxrl) * cdr)
        capf = lateral_capacity(fzfl, fxfl, mu) + lateral_capacity(fzfr, fxfr, mu)
        capr = lateral_capacity(fzrl, fxrl, mu) + lateral_capacity(fzrr, fxrr, mu)
    ay = (fyf * cdf + fyr * cdr) / m
    ax = (fxf + fxr) / m
    return ay, ax, af, ar, fyf, fyr, fzf, fzr, fxf, fxr, mbody, capf, capr


@jit(inline="always")
def speed_demand(
    vx: float, vy: float, r: float, v_target: float, a_profile: float, mu: float
) -> float:
    """a_x,dem = a_profile + K_v (v_target - v_x) - r v_y, limited to +-0.8 mu g [m/s^2]; 0
    when coasting (``v_target`` < 0)."""
    if v_target < 0.0:
        return 0.0
    lim = 0.8 * mu * GRAVITY
    return min(max(a_profile + SPEED_GAIN * (v_target - vx) - r * vy, -lim), lim)


@jit
def deriv_row(
    vx: float,
    vy: float,
    r: float,
    df: float,
    dr: float,
    cdf: float,
    cdr: float,
    mz: float,
    v_target: float,
    a_profile: float,
    mu: float,
    p: np.ndarray,
) -> tuple[float, float, float]:
    """Time derivative of the body states (v_x, v_y, r) of one vehicle."""
    ax_dem = speed_demand(vx, vy, r, v_target, a_profile, mu)
    ay, ax, _, _, fyf, fyr, _, _, _, _, mbody, _, _ = forces_row(
        vx, vy, r, df, dr, cdf, cdr, mz, ax_dem, mu, p
    )
    rdot = (p[L.P_A] * fyf * cdf - p[L.P_B] * fyr * cdr + mbody) / p[L.P_IZ]
    return r * vy + ax, -r * vx + ay, rdot


@jit(inline="always")
def actuator_update(
    u: float, cmd: float, umax: float, rate: float, gain: float, h: float
) -> float:
    """One substep of a first-order lag with rate and angle limits; ``gain`` = 1 - exp(-h/tau)
    (the exact lag solution over the substep)."""
    target = min(max(cmd, -umax), umax)
    du = (target - u) * gain
    lim = rate * h
    du = min(max(du, -lim), lim)
    return min(max(u + du, -umax), umax)


@jit
def plant_step_row(
    x: np.ndarray,
    act: np.ndarray,
    cmd: np.ndarray,
    df_driver: float,
    v_target: float,
    a_profile: float,
    mu: float,
    p: np.ndarray,
    dt: float,
    n_sub: int,
) -> None:
    """Advance one vehicle by one control step ``dt`` in place (actuators then RK4 body).

    :param x: plant state row (v_x, v_y, r, X, Y, psi), updated in place
    :param act: actuator state row (overlay, rear steer, yaw moment), updated in place
    :param cmd: actuator command row (overlay [rad], rear [rad], yaw moment [N m])
    :param df_driver: driver's front road-wheel angle [rad]
    :param v_target: target speed at the start of the step [m/s]
    :param a_profile: target acceleration over the step [m/s^2]
    :param mu: friction coefficient over the step [-]
    :param p: parameter row
    :param dt: control step [s]
    :param n_sub: RK4 substeps per control step, at least; more when the fastest body mode
        needs them (:func:`~fourws_gym.physics.common.internal_steps`)
    """
    n_sub = internal_steps(dt, fastest_mode_rate_row(p, x[L.X_VX]), n_sub)
    h = dt / n_sub
    vx = x[L.X_VX]
    vy = x[L.X_VY]
    r = x[L.X_R]
    gx = x[L.X_X]
    gy = x[L.X_Y]
    psi = x[L.X_PSI]
    ov = act[L.A_OVERLAY]
    rs = act[L.A_REAR]
    mz = act[L.A_MZ]
    g_ov = 1.0 - math.exp(-h / p[L.P_OTAU])
    g_rs = 1.0 - math.exp(-h / p[L.P_RTAU])
    g_mz = 1.0 - math.exp(-h / p[L.P_MTAU])
    for k in range(n_sub):
        ov = actuator_update(ov, cmd[L.A_OVERLAY], p[L.P_OMAX], p[L.P_ORATE], g_ov, h)
        rs = actuator_update(rs, cmd[L.A_REAR], p[L.P_RMAX], p[L.P_RRATE], g_rs, h)
        mz = actuator_update(mz, cmd[L.A_MZ], p[L.P_MMAX], p[L.P_MRATE], g_mz, h)
        df = df_driver + ov
        cdf = math.cos(df)
        cdr = math.cos(rs)
        vt0 = v_target + a_profile * (k * h)
        vt1 = vt0 + 0.5 * h * a_profile
        vt2 = vt0 + h * a_profile
        k1 = deriv_row(vx, vy, r, df, rs, cdf, cdr, mz, vt0, a_profile, mu, p)
        k2 = deriv_row(
            vx + 0.5 * h * k1[0], vy + 0.5 * h * k1[1], r + 0.5 * h * k1[2],
            df, rs, cdf, cdr, mz, vt1, a_profile, mu, p,
        )
        k3 = deriv_row(
            vx + 0.5 * h * k2[0], vy + 0.5 * h * k2[1], r + 0.5 * h * k2[2],
            df, rs, cdf, cdr, mz, vt1, a_profile, mu, p,
        )
        k4 = deriv_row(
            vx + h * k3[0], vy + h * k3[1], r + h * k3[2],
            df, rs, cdf, cdr, mz, vt2, a_profile, mu, p,
        )
        w = h / 6.0
        vx1 = vx + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        vy1 = vy + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        r1 = r + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        # position and heading: second order (trapezoid / midpoint) on the RK4 body states
        psi1 = psi + 0.5 * h * (r + r1)
        pm = 0.5 * (psi + psi1)
        vxm = 0.5 * (vx + vx1)
        vym = 0.5 * (vy + vy1)
        cp = math.cos(pm)
        sp = math.sin(pm)
        gx += h * (vxm * cp - vym * sp)
        gy += h * (vxm * sp + vym * cp)
        vx = vx1
        vy = vy1
        r = r1
        psi = psi1
    x[L.X_VX] = vx
    x[L.X_VY] = vy
    x[L.X_R] = r
    x[L.X_X] = gx
    x[L.X_Y] = gy
    x[L.X_PSI] = psi
    act[L.A_OVERLAY] = ov
    act[L.A_REAR] = rs
    act[L.A_MZ] = mz


@jit
def outputs_row(
    x: np.ndarray,
    act: np.ndarray,
    df_driver: float,
    v_target: float,
    a_profile: float,
    mu: float,
    p: np.ndarray,
    out: np.ndarray,
) -> None:
    """Diagnostics of one vehicle at its current state into ``out`` (layout ``O_*``)."""
    vx = x[L.X_VX]
    vy = x[L.X_VY]
    r = x[L.X_R]
    ax_dem = speed_demand(vx, vy, r, v_target, a_profile, mu)
    df = df_driver + act[L.A_OVERLAY]
    dr = act[L.A_REAR]
    res = forces_row(vx, vy, r, df, dr, math.cos(df), math.cos(dr), act[L.A_MZ], ax_dem, mu, p)
    for j in range(11):
        out[j] = res[j]
    out[L.O_CAPF] = res[11]
    out[L.O_CAPR] = res[12]
    out[L.O_BETA] = vy / max(vx, p[L.P_VMIN])


@jit
def step_batch(x, act, cmd, dfd, vt, ap, mu, p, dt, n_sub, out):
    """:func:`plant_step_row` and :func:`outputs_row` over N vehicles, in place, without
    argument checks (the batched kernel behind :func:`step`; for benchmarks)."""
    for i in range(x.shape[0]):
        plant_step_row(x[i], act[i], cmd[i], dfd[i], vt[i], ap[i], mu[i], p[i], dt, n_sub)
        outputs_row(x[i], act[i], dfd[i], vt[i], ap[i], mu[i], p[i], out[i])


@jit
def _deriv_batch(x, act, dfd, vt, ap, mu, p, dx, out):
    for i in range(x.shape[0]):
        df = dfd[i] + act[i, 0]
        dr = act[i, 1]
        d = deriv_row(
            x[i, 0], x[i, 1], x[i, 2], df, dr, math.cos(df), math.cos(dr), act[i, 2],
            vt[i], ap[i], mu[i], p[i],
        )
        dx[i, 0] = d[0]
        dx[i, 1] = d[1]
        dx[i, 2] = d[2]
        cp = math.cos(x[i, 5])
        sp = math.sin(x[i, 5])
        dx[i, 3] = x[i, 0] * cp - x[i, 1] * sp
        dx[i, 4] = x[i, 0] * sp + x[i, 1] * cp
        dx[i, 5] = x[i, 2]
        outputs_row(x[i], act[i], dfd[i], vt[i], ap[i], mu[i], p[i], out[i])


# --------------------------------------------------------------------------------------
# numpy-facing API with input validation


def _as_batch(name: str, value: object, width: int | None, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if width is not None:
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError(f"{name} must have shape (N, {width}) or ({width},), got {arr.shape}")
    else:
        arr = np.atleast_1d(arr)
        if arr.ndim != 1:
            raise ValueError(f"{name} must be a scalar or shape (N,), got {arr.shape}")
        if n is not None and arr.shape[0] == 1 and n > 1:
            arr = np.repeat(arr, n)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains NaN or inf at index {tuple(bad)}: {arr[tuple(bad)]!r}")
    return np.ascontiguousarray(arr)


def _params_batch(params: object, n: int) -> np.ndarray:
    to_array = getattr(params, "to_array", None)
    p = _as_batch("params", to_array() if callable(to_array) else params, L.NP, None)
    if p.shape[0] == 1 and n > 1:
        p = np.repeat(p, n, axis=0)
    if p.shape[0] != n:
        raise ValueError(f"params has {p.shape[0]} rows for {n} vehicles")
    if np.any(p[:, L.P_M] <= 0) or np.any(p[:, L.P_IZ] <= 0) or np.any(p[:, L.P_CF] <= 0):
        raise ValueError("params: mass, yaw_inertia and cornering stiffness must be > 0")
    return p


def _inputs(
    state: object, actuators: object, inputs: dict[str, object], params: object
) -> tuple[np.ndarray, ...]:
    x = _as_batch("state", state, L.NX, None)
    n = x.shape[0]
    act = _as_batch("actuators", np.zeros(L.NA) if actuators is None else actuators, L.NA, None)
    if act.shape[0] == 1 and n > 1:
        act = np.repeat(act, n, axis=0)
    p = _params_batch(params, n)
    known = {"delta_f", "v_target", "a_profile", "mu"}
    unknown = set(inputs) - known
    if unknown:
        raise ValueError(f"inputs: unknown key(s) {sorted(unknown)}; valid: {sorted(known)}")
    dfd = _as_batch("delta_f", inputs.get("delta_f", 0.0), None, n)
    past = np.abs(dfd) > p[:, L.P_DFMAX]
    if np.any(past):
        i = int(np.argmax(past))
        raise ValueError(
            f"delta_f={float(dfd[i])!r} rad of vehicle {i} is past its road_wheel_angle_max="
            f"{float(p[i, L.P_DFMAX])!r} rad (the steering rack's end stop); allowed: |delta_f| <= road_wheel_angle_max"
        )
    vt = _as_batch("v_target", inputs.get("v_target", x[:, L.X_VX]), None, n)
    ap = _as_batch("a_profile", inputs.get("a_profile", 0.0), None, n)
    mu = _as_batch("mu", inputs.get("mu", 1.0), None, n)
    if np.any(mu <= 0.0) or np.any(mu > 3.0):
        raise ValueError(f"mu must be in (0, 3], got {mu.min()!r}..{mu.max()!r}")
    low = x[:, L.X_VX] < p[:, L.P_VMIN]
    if np.any(low):
        i = int(np.argmax(low))
        raise ValueError(
            f"state v_x={x[i, L.X_VX]!r} m/s of vehicle {i} is below the model's min_speed "
            f"{p[i, L.P_VMIN]!r} m/s"
        )
    return x, act, p, dfd, vt, ap, mu


def derivatives(
    state: np.ndarray,
    inputs: dict[str, object],
    params: object,
    actuators: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """State derivative and diagnostics of N vehicles.

    :param state: (N, 6) or (6,) rows (v_x [m/s], v_y [m/s], r [rad/s], X [m], Y [m], psi [rad])
    :param inputs: ``delta_f`` driver front road-wheel angle [rad] (at most the vehicle's
        ``road_wheel_angle_max``), ``v_target`` [m/s]
        (default: current v_x), ``a_profile`` [m/s^2] (default 0), ``mu`` [-] (default 1);
        each a scalar or (N,)
    :param params: a ``VehicleParams`` or packed (N, NP) / (NP,) rows
    :param actuators: (N, 3) actuator positions (overlay [rad], rear steer [rad], M_z [N m])
    :return: (dx/dt (N, 6), outputs (N, NO), layout ``O_*`` in :mod:`.layout`)
    """
    x, act, p, dfd, vt, ap, mu = _inputs(state, actuators, inputs, params)
    dx = np.empty_like(x)
    out = np.empty((x.shape[0], L.NO))
    _deriv_batch(x, act, dfd, vt, ap, mu, p, dx, out)
    return dx, out


def step(
    state: np.ndarray,
    commands: np.ndarray,
    inputs: dict[str, object],
    params: object,
    actuators: np.ndarray | None = None,
    dt: float = 0.01,
    n_substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance N vehicles by one control step (pure: the arguments are not modified).

    :param state: (N, 6) plant rows, see :func:`derivatives`
    :param commands: (N, 3) actuator commands (overlay [rad], rear steer [rad], M_z [N m])
    :param inputs: driver and road inputs held over the step, see :func:`derivatives`
    :param params: a ``VehicleParams`` or packed rows
    :param actuators: (N, 3) actuator positions at the start of the step (default zeros)
    :param dt: control step [s]
    :param n_substeps: RK4 substeps per step
    :return: (new state, new actuator positions, outputs at the new state)
    """
    if not (math.isfinite(dt) and 0.0 < dt <= 0.1):
        raise ValueError(f"dt={dt!r} s is out of range; allowed: 0 < dt <= 0.1")
    if not (isinstance(n_substeps, int | np.integer) and 1 <= n_substeps <= 1000):
        raise ValueError(f"n_substeps={n_substeps!r} must be an integer in [1, 1000]")
    x, act, p, dfd, vt, ap, mu = _inputs(state, actuators, inputs, params)
    x = x.copy()
    act = act.copy()
    cmd = _as_batch("commands", commands, L.NA, None)
    if cmd.shape[0] == 1 and x.shape[0] > 1:
        cmd = np.repeat(cmd, x.shape[0], axis=0)
    out = np.empty((x.shape[0], L.NO))
    step_batch(x, act, cmd, dfd, vt, ap, mu, p, float(dt), int(n_substeps), out)
    return x, act, out


def plant_outputs(
    state: np.ndarray, inputs: dict[str, object], params: object, actuators: np.ndarray | None = None
) -> np.ndarray:
    """Diagnostics (layout ``O_*``) of N vehicles at their current state."""
    return derivatives(state, inputs, params, actuators)[1]
