"""The baseline controllers as one compiled kernel over a batch of observations.

:func:`controller_actions` computes, for every row of a batch of FourWS-v0 observations, the
action of :class:`~fourws_gym.controllers.PassiveFWS`,
:class:`~fourws_gym.controllers.DualSpeedFeedforward` or
:class:`~fourws_gym.controllers.AnalyticFourWS` in one loop of scalar math, writing the actions
(float64, before the float32 cast of ``predict``) into an output array. It is their numpy
implementation (``predict_reference``) operation for operation, compiled strict (no fast-math
flags), so it gives numpy's bits except where the numpy law itself runs numba's fast-math array
code (see the note above :func:`_friction_reduction_fm`): there it agrees to a few ulps. The
controller's parameters travel as one float64 row (:func:`controller_row`, built once per
controller):

* ``[0, NP)``: the nominal vehicle's row, :meth:`~fourws_gym.params.VehicleParams.to_array`
  (layout in :mod:`fourws_gym.physics.layout`: geometry, mass, inertia, stiffnesses, CoG height,
  drive and brake split, tire model and curvature factor, minimum speed, actuator limits);
* ``C_*`` slots from ``NP`` on: the law (passive, feedforward, analytic), the actuator mode (the
  number of action columns, the actuator of each, whether the overlay and the yaw moment act),
  the actuator limits the encoder divides by, the critical speeds and the mode weight's
  constants, the front gate's denominator;
* ``C_GAINS`` on: the fields of :class:`~fourws_gym.controllers.AnalyticGains` in their
  declaration order (:data:`GAIN_NAMES`; zeros for the two simpler laws).

Observation indices and scales come from :data:`fourws_gym.spec.FOURWS_OBS` (the controllers
read its first 16 components by name; a 17th, ``observe_innovation=True``, is only checked to be
finite).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import GRAVITY, alpha_sat_axle, axle_loads, friction_reduction
from fourws_gym.physics.tires import brush_slip_for_force_scalar, unitire_slip_scalar
from fourws_gym.spec import FOURWS_OBS

__all__ = [
    "GAIN_NAMES",
    "KIND_ANALYTIC",
    "KIND_FEEDFORWARD",
    "KIND_PASSIVE",
    "NC",
    "controller_actions",
    "controller_row",
]

# --- the laws ---------------------------------------------------------------------------
KIND_PASSIVE = 0  # PassiveFWS: every actuator at zero
KIND_FEEDFORWARD = 1  # DualSpeedFeedforward: w(v) k(v) delta_f,driver on the rear
KIND_ANALYTIC = 2  # AnalyticFourWS

# --- controller slots after the vehicle row -----------------------------------------------
C_KIND = L.NP + 0  # KIND_*
C_NACT = L.NP + 1  # number of action columns of the actuator mode
C_ACT = L.NP + 2  # C_ACT + j: the actuator (layout A_*) of action column j (3 slots)
C_LIM = L.NP + 5  # C_LIM + k: limit of actuator k, the SI value of action 1.0 (0: none) (3 slots)
C_HAS_OVERLAY = L.NP + 8  # 1.0: the overlay is commanded and has a limit (the analytic law's front part)
C_HAS_MZ = L.NP + 9  # 1.0: the yaw moment is commanded and has a limit (step 6)
C_VLOW = L.NP + 10  # low critical speed v_low [m/s] (a record: the kernel reads v_0 and the two spans)
C_VHIGH = L.NP + 11  # high critical speed v_high [m/s] (inf: no in-phase mode)
C_V0 = L.NP + 12  # the mode weight's midpoint v_0 [m/s]
C_DBELOW = L.NP + 13  # max(v_0 - v_low, 1e-6) [m/s]
C_DABOVE = L.NP + 14  # max(v_high - v_0, 1e-6) [m/s] (unused when v_high is inf)
C_GATE_DEN = L.NP + 15  # max(1 - front_gate, 1e-6) [-]
C_GAINS = L.NP + 16

GAIN_NAMES = (
    "k_yaw", "k_yaw_rear", "k_yaw_rear_4ws", "k_beta_rate", "k_beta", "front_margin", "rear_margin",
    "rear_release", "yaw_margin", "ay_slack", "ff_nonlinear", "yaw_moment_bandwidth", "front_gate",
    "threshold", "yaw_deadband",
)
G_K_YAW = C_GAINS + 0
G_K_YAW_REAR = C_GAINS + 1
G_K_YAW_REAR_4WS = C_GAINS + 2
G_K_BETA_RATE = C_GAINS + 3
G_K_BETA = C_GAINS + 4
G_FRONT_MARGIN = C_GAINS + 5
G_REAR_MARGIN = C_GAINS + 6
G_REAR_RELEASE = C_GAINS + 7
G_YAW_MARGIN = C_GAINS + 8
G_AY_SLACK = C_GAINS + 9
G_FF_NONLINEAR = C_GAINS + 10
G_MZ_BANDWIDTH = C_GAINS + 11
G_FRONT_GATE = C_GAINS + 12
G_YAW_DEADBAND = C_GAINS + 14
NC = C_GAINS + len(GAIN_NAMES)  # length of the controller row

# --- observation components the controllers read (index, SI scale), from the spec ----------
_N_OBS = len(FOURWS_OBS)


def _obs(name: str) -> tuple[int, float]:
    j = FOURWS_OBS.index(name)
    scale = FOURWS_OBS.scales[j]
    if scale is None:  # the actuator-scaled components are not read by the controllers
        raise ValueError(f"observation {name!r} has no fixed scale")
    return j, float(scale)


I_BETA, S_BETA = _obs("beta_hat")
I_R, S_R = _obs("yaw_rate_hat")
I_VX, S_VX = _obs("vx_hat")
I_AY, S_AY = _obs("ay_measured")
I_RM, S_RM = _obs("yaw_rate_measured")
I_DFD, S_DFD = _obs("delta_f_driver")
I_RREF, S_RREF = _obs("yaw_rate_ref")
I_MU, S_MU = _obs("mu_observed")
I_AX, S_AX = _obs("ax_measured")
MU_MIN, MU_MAX = 0.05, 1.5  # the friction value is clipped to this range before use


def controller_row(
    vehicle: Any, actuators: tuple[int, ...] | np.ndarray, limits: np.ndarray, kind: int,
    v_low: float = 0.0, v_high: float = math.inf, gains: Any = None,
) -> np.ndarray:
    """The float64 parameter row of :func:`controller_actions` (layout in the module docstring).

    :param vehicle: the nominal :class:`~fourws_gym.params.VehicleParams`
    :param actuators: the actuator (layout ``A_*``) of each action column
    :param limits: (overlay [rad], rear [rad], yaw moment [N m]) limits, the SI value of action 1.0
    :param kind: ``KIND_PASSIVE``, ``KIND_FEEDFORWARD`` or ``KIND_ANALYTIC``
    :param v_low: low critical speed [m/s] (feedforward and analytic)
    :param v_high: high critical speed [m/s], inf for none
    :param gains: :class:`~fourws_gym.controllers.AnalyticGains` (analytic only)
    """
    act = [int(k) for k in np.asarray(actuators).ravel()]
    if not 1 <= len(act) <= L.NA or any(not 0 <= k < L.NA for k in act):
        raise ValueError(f"actuators={act!r} must name 1..{L.NA} actuators among 0..{L.NA - 1}")
    if kind not in (KIND_PASSIVE, KIND_FEEDFORWARD, KIND_ANALYTIC):
        raise ValueError(f"kind={kind!r} is not one of {(KIND_PASSIVE, KIND_FEEDFORWARD, KIND_ANALYTIC)}")
    lim = np.asarray(limits, dtype=np.float64)
    p = np.zeros(NC)
    p[: L.NP] = vehicle.to_array()
    p[C_KIND] = kind
    p[C_NACT] = len(act)
    p[C_ACT : C_ACT + len(act)] = act
    p[C_LIM : C_LIM + L.NA] = lim
    p[C_HAS_OVERLAY] = float(bool(lim[L.A_OVERLAY] > 0 and L.A_OVERLAY in act))
    p[C_HAS_MZ] = float(bool(lim[L.A_MZ] > 0 and L.A_MZ in act))
    # the constants of baselines.mode_weight, computed with the same Python float operations
    p[C_VLOW], p[C_VHIGH] = v_low, v_high
    v0 = 0.5 * (v_low + v_high) if math.isfinite(v_high) else v_low
    p[C_V0] = v0
    p[C_DBELOW] = max(v0 - v_low, 1.0e-6)
    p[C_DABOVE] = max(v_high - v0, 1.0e-6) if math.isfinite(v_high) else 1.0
    if gains is not None:
        p[C_GATE_DEN] = max(1.0 - gains.front_gate, 1e-6)
        p[C_GAINS:NC] = [float(getattr(gains, name)) for name in GAIN_NAMES]
    return p


# The kernel is compiled strict (no fast-math flags), so that its arithmetic is numpy's,
# operation for operation. One piece of the numpy law runs through numba's array code instead:
# lateral_capacity_array calls the jitted friction_reduction on arrays, compiled with the
# project's flags (physics/_jit.py: strict by default; with FOURWS_FASTMATH=1 its 1 - q^2 is
# contracted into one fused multiply-add). It matters: the brush inverse is ill-conditioned
# where the demanded force reaches the capacity (d/dq (1 - q)^(1/3) is unbounded as q -> 1),
# and there one ulp of the capacity moves the feedforward by up to ~1e-6 rad. So the kernel
# calls friction_reduction as a separately compiled function with the project's flags, which
# gives the array code's bits under either setting. (The saturation angles and the UniTire
# inverse also come from numba's array code in the numpy law; they are well-conditioned, and
# the strict inlined helpers agree with them to a few ulps.)


@jit
def _friction_reduction_fm(fx: float, fz: float, mu: float) -> float:
    """:func:`~fourws_gym.physics.common.friction_reduction` with the project's flags (strict
    unless ``FOURWS_FASTMATH=1``), as ``lateral_capacity_array`` computes it."""
    return friction_reduction(fx, fz, mu)


@jit(inline="always")
def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip of a scalar: min(max(x, lo), hi)."""
    return min(max(x, lo), hi)


@jit(inline="always")
def _mode_weight(v: float, v0: float, d_below: float, d_above: float, in_phase: bool) -> float:
    """baselines.mode_weight at speed ``v`` [m/s] (1 counter-phase / in-phase, 0 at v_0), with
    the constants of :func:`controller_row` (``in_phase``: v_high is finite)."""
    below = _clip((v0 - v) / d_below, 0.0, 1.0)
    above = _clip((v - v0) / d_above, 0.0, 1.0) if in_phase else 0.0
    s = max(below, above)
    # outside the fade (most rows) without the cosine: cos(0) = 1 and cos(pi) rounds to -1
    # exactly, so these are the formula's own values
    if s >= 1.0:
        return 1.0
    if s <= 0.0:
        return 0.0
    return 0.5 - 0.5 * np.cos(np.pi * s)


@jit(inline="always")
def _deadband(e: float, width: float) -> float:
    """baselines.deadband of a scalar."""
    if width <= 0.0:
        return e
    return e * _clip(abs(e) / width - 1.0, 0.0, 1.0)


@jit(inline="always")
def _encode(cmd: float, lim: float) -> float:
    """One command [SI] as an action: clip(cmd / lim, -1, 1), 0 where the actuator has no limit."""
    if lim > 0.0:
        return _clip(cmd / lim, -1.0, 1.0)
    return 0.0


@jit(strict=True)
def controller_actions(obs: np.ndarray, p: np.ndarray, out: np.ndarray) -> int:
    """Actions of the controller in row ``p`` for every observation row, written into ``out``.

    :param obs: (N, 16) or (N, 17) normalized FourWS-v0 observations, float64
    :param p: the controller row of :func:`controller_row`
    :param out: (N, n_act) float64, overwritten with the actions in [-1, 1] (before a float32 cast)
    :return: the number of rows with a NaN or inf (their actions are not computed: the caller
        raises)
    """
    # every parameter in a local: the stores into ``out`` could alias ``p`` for the compiler
    n, width = obs.shape
    kind = int(p[C_KIND])
    n_act = int(p[C_NACT])
    act0, act1, act2 = int(p[C_ACT]), int(p[C_ACT + 1]), int(p[C_ACT + 2])
    lim0, lim1, lim2 = p[C_LIM + L.A_OVERLAY], p[C_LIM + L.A_REAR], p[C_LIM + L.A_MZ]
    m, iz, a, b, h = p[L.P_M], p[L.P_IZ], p[L.P_A], p[L.P_B], p[L.P_H]
    cf, cr, e_tire = p[L.P_CF], p[L.P_CR], p[L.P_E]
    ll = a + b  # VehicleParams.wheelbase
    drive_split, brake_split, v_min = p[L.P_SPLIT], p[L.P_BSPLIT], p[L.P_VMIN]
    unitire = int(p[L.P_TIRE]) == L.TIRE_UNITIRE
    has_overlay = p[C_HAS_OVERLAY] > 0.0
    has_mz = p[C_HAS_MZ] > 0.0
    v0, d_below, d_above, in_phase = p[C_V0], p[C_DBELOW], p[C_DABOVE], math.isfinite(p[C_VHIGH])
    gate_den = p[C_GATE_DEN]
    k_yaw, k_beta_rate, k_beta = p[G_K_YAW], p[G_K_BETA_RATE], p[G_K_BETA]
    k_r = p[G_K_YAW_REAR_4WS] if has_overlay else p[G_K_YAW_REAR]
    front_margin, rear_margin, rel = p[G_FRONT_MARGIN], p[G_REAR_MARGIN], p[G_REAR_RELEASE]
    yaw_margin, ay_slack, k_ff = p[G_YAW_MARGIN], p[G_AY_SLACK], p[G_FF_NONLINEAR]
    bw, front_gate, yaw_deadband = p[G_MZ_BANDWIDTH], p[G_FRONT_GATE], p[G_YAW_DEADBAND]
    bad = 0
    for i in range(n):
        finite = True
        for j in range(width):
            if not math.isfinite(obs[i, j]):
                finite = False
        if not finite:
            bad += 1
            continue
        c_overlay = 0.0
        c_rear = 0.0
        c_mz = 0.0
        if kind != KIND_PASSIVE:
            # decode (baselines._ObsController._decode)
            v = max(obs[i, I_VX] * S_VX, v_min)
            dfd = obs[i, I_DFD] * S_DFD
            w = _mode_weight(v, v0, d_below, d_above, in_phase)
            if kind == KIND_FEEDFORWARD:
                zs = (-b + a * m * v * v / (cr * ll)) / (a + b * m * v * v / (cf * ll))
                c_rear = zs * w * dfd
            else:
                beta = obs[i, I_BETA] * S_BETA
                r = obs[i, I_R] * S_R
                r_ref = obs[i, I_RREF] * S_RREF
                mu = _clip(obs[i, I_MU] * S_MU, MU_MIN, MU_MAX)
                ax = obs[i, I_AX] * S_AX
                ay_m = obs[i, I_AY] * S_AY
                r_m = obs[i, I_RM] * S_RM
                # 1. yaw target
                r_cap = min(yaw_margin * mu * GRAVITY / v, (abs(ay_m) + ay_slack * mu * GRAVITY) / v)
                r_des = _clip(r_ref, -r_cap, r_cap)
                beta_rate = ay_m / v - r_m
                # saturation angles at the measured a_x (_saturation_angles)
                fzf, fzr = axle_loads(m, a, b, h, ax)
                split = drive_split if ax >= 0 else brake_split
                fx = m * ax
                afs = alpha_sat_axle(fzf, split * fx, mu, cf)
                ars = alpha_sat_axle(fzr, (1.0 - split) * fx, mu, cr)
                # the feedforward's axle slips (_ff_slips)
                fyf = m * v * r_des * b / ll
                fyr = m * v * r_des * a / ll
                ff_f = -fyf / cf
                ff_r = -fyr / cr
                if k_ff > 0.0:
                    capf = mu * fzf * _friction_reduction_fm(split * m * ax, fzf, mu)
                    capr = mu * fzr * _friction_reduction_fm((1.0 - split) * m * ax, fzr, mu)
                    if unitire:
                        nl_f = np.arctan(unitire_slip_scalar(fyf, capf / mu, mu, cf, e_tire))
                        nl_r = np.arctan(unitire_slip_scalar(fyr, capr / mu, mu, cr, e_tire))
                    else:
                        nl_f = brush_slip_for_force_scalar(fyf, capf, cf)
                        nl_r = brush_slip_for_force_scalar(fyr, capr, cr)
                    ff_f = (1.0 - k_ff) * ff_f + k_ff * nl_f
                    ff_r = (1.0 - k_ff) * ff_r + k_ff * nl_r
                # rear_command: 2 (rear part), 3 (rear yaw feedback), 4 and 5 (rear limit)
                c_front = beta + a * r / v
                c_rr = beta - b * r / v
                gate = _clip((abs(c_front - dfd) / afs - front_gate) / gate_den, 0.0, 1.0)
                dr_star = -b * r_des / v - ff_r
                if dr_star * r_des < 0.0:
                    dr_star = dr_star * (1.0 - gate)
                e_r = _deadband(r_des - r, yaw_deadband)
                dr = w * dr_star - k_r * e_r
                dr = dr - k_beta_rate * beta_rate - k_beta * beta
                lo_s = c_rr - rear_margin * ars
                hi_s = c_rr + rear_margin * ars
                lo = rel * lo_s + (1.0 - rel) * min(lo_s, 0.0)
                hi = rel * hi_s + (1.0 - rel) * max(hi_s, 0.0)
                c_rear = _clip(dr, lo, hi)
                # 2. (front part), 3. yaw feedback on the overlay, 5. the front limit
                if has_overlay:
                    df_star = a * r_des / v - ff_f
                    df = dfd + w * (df_star - dfd) + k_yaw * e_r
                    df = _clip(df, c_front - front_margin * afs, c_front + front_margin * afs)
                    c_overlay = df - dfd
                # 6. yaw moment
                if has_mz:
                    c_mz = iz * (gate * bw * e_r - bw * 0.5 * beta_rate)
        # encode (baselines._ObsController._encode64): each column its actuator's command
        for j in range(n_act):
            k = act0 if j == 0 else (act1 if j == 1 else act2)
            if k == L.A_OVERLAY:
                out[i, j] = _encode(c_overlay, lim0)
            elif k == L.A_REAR:
                out[i, j] = _encode(c_rear, lim1)
            else:
                out[i, j] = _encode(c_mz, lim2)
    return bad
