"""FourWSTrack-v0's numba kernel: the vehicle's physics step, the route features, the info
row, the observation and the reward.

* transition (:func:`vehicle_physics_step`): the front steering actuator (lag, rate and
  angle limits), the speed controller's target, then the shared instrumented vehicle
  (:func:`fourws_gym.instrumented.instrumented_step_row`: rear actuator, plant, sensors,
  friction estimate, EKF with the *nominal* vehicle, true envelope);
* route (:func:`route_update`): projection onto the reference route, progress and the
  end-of-episode flags;
* info (:func:`info_row`): FourWS-v0's columns (:data:`fourws_gym.spec.INFO_NAMES`), then the
  track's (:data:`TRACK_INFO_NAMES`);
* observation (:func:`observe_row`): :data:`fourws_gym.spec.TRACK_OBS` from the info row,
  plus the curvature preview read from the route;
* reward (:func:`reward_row`): the terms :data:`REWARD_NAMES`.

:func:`track_step` composes them for one env step. No gymnasium, pygame or highway-env here.
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym import instrumented as V
from fourws_gym import spec
from fourws_gym.envs.track.route import (
    R_EDGE_L,
    R_EDGE_R,
    R_KAPPA,
    R_PSI,
    R_S,
    route_at,
    route_project,
)
from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import GRAVITY
from fourws_gym.physics.vehicle import actuator_update

__all__ = [
    "INFO_BOOL",
    "INFO_INT",
    "INFO_NAMES",
    "REWARD_NAMES",
    "TRACK_INFO_NAMES",
    "info_row",
    "observe_row",
    "reward_row",
    "route_update",
    "track_observe",
    "track_step",
    "vehicle_advance",
    "vehicle_physics_step",
]

# ---- vehicle row (FourWSVehicle.aux) -----------------------------------------------------
VA_T = 0  # time since the reset [s]
VA_STEP = 1  # physics steps since the reset
VA_DF = 2  # front road-wheel angle (front steering actuator state) [rad]
VA_VT = 3  # target speed of the speed controller [m/s]
VA_MU = 4  # road friction coefficient [-]
VA_CMD_F = 5  # front road-wheel angle command [rad]
VA_CMD_R = 6  # rear steer command [rad]
VA_CMD_A = 7  # longitudinal acceleration command [m/s^2] (used when VA_LONG = 1)
VA_LONG = 8  # 1: acceleration command, 0: the speed controller tracks VA_VT
NVA = 9

# ---- front steering actuator row (FourWSVehicle.front) -------------------------------------
FA_MAX = 0  # front road-wheel angle limit [rad]
FA_RATE = 1  # rate limit [rad/s]
FA_TAU = 2  # time constant [s]
FA_VFLOOR = 3  # braking commands are ignored below this speed [m/s]
NFA = 4

# ---- track configuration row (env.tcfg) ----------------------------------------------------
TC_FRAMES = 0  # physics steps per env step
TC_CLOSED = 1  # 1: the route is a loop
TC_NSEG = 2  # route segments
TC_LENGTH = 3  # route length (one lap) [m]
TC_LAPS = 4  # laps to finish a loop
TC_END = 5  # an open route is finished this far before its end [m]
TC_BETA_LIMIT = 6  # spin-out sideslip [rad]
TC_VREF = 7  # target speed [m/s]
TC_W_PROG = 8  # reward weights (8), in REWARD_NAMES order from "progress"
TC_W_INSIDE = 9
TC_W_LAT = 10
TC_W_HEAD = 11
TC_W_VIOL = 12
TC_W_ACT = 13
TC_W_RATE = 14
TC_W_TERM = 15
TC_LAT_SCALE = 16  # lateral error scale of the reward [m]
TC_HEAD_SCALE = 17  # heading error scale of the reward [rad]
TC_DEPTH_CLIP = 18  # violation depth where the penalty saturates [-]
TC_TRUE_STATE = 19  # 1: observe the true (beta, r, v_x)
TC_NACT = 20  # action components (2 or 3)
TC_RMAX_ACT = 21  # rear steer at action 1 [rad]
TC_FMAX_ACT = 22  # front steer at action 1 [rad]
TC_NPREV = 23  # number of preview distances
TC_PREV0 = 24  # preview distances [m] (MAX_PREVIEW)
MAX_PREVIEW = 8
NTC = TC_PREV0 + MAX_PREVIEW

# ---- track state row (env.tstate) ----------------------------------------------------------
TS_SEG = 0  # route segment of the car
TS_S = 1  # arc length of the car's projection on the route [m]
TS_PROG = 2  # progress along the route since the start [m]
TS_PREV_A = 3  # previous action (3)
TS_EY = 6  # lateral error [m], left positive
TS_EPSI = 7  # heading error [rad]
TS_KAPPA = 8  # route curvature at the car [1/m]
TS_OFF = 9  # flags: off road, spun out, stalled, route finished
TS_SPUN = 10
TS_STALL = 11
TS_SUCCESS = 12
TS_EL = 13  # distance of the road edges from the route, left and right [m]
TS_ER = 14
TS_COST = 15  # share of the step's physics steps outside S_c
TS_DEPTH = 16  # mean clipped violation depth of the step
NTS = 17

# ---- info row: FourWS-v0's columns, then the track's ---------------------------------------
TRACK_INFO_NAMES = (
    "lateral_error", "heading_error", "progress", "route_s", "route_curvature", "off_road",
    "spun_out", "stalled", "is_success", "laps_completed", "target_speed",
    "left_edge_distance", "right_edge_distance",
)
INFO_NAMES = spec.INFO_NAMES + TRACK_INFO_NAMES
NINFO = len(INFO_NAMES)
INFO_BOOL = (*spec.INFO_BOOL, "off_road", "spun_out", "stalled", "is_success")
INFO_INT = ("laps_completed",)
_I = {name: j for j, name in enumerate(INFO_NAMES)}
I_DF = _I["delta_f"]
I_DR = _I["delta_r"]
I_DFD = _I["delta_f_driver"]
I_RREF = _I["yaw_rate_ref"]
I_RREF_LIN = _I["yaw_rate_ref_linear"]
I_RREF_OBS = _I["yaw_rate_ref_observed"]
I_MU = _I["mu"]
I_MU_OBS = _I["mu_observed"]
I_MARGIN_HAT = _I["envelope_margin_hat"]
I_COST = _I["cost"]
I_T = _I["t"]
I_SW = _I["steering_wheel"]
I_AY_M = _I["ay_measured"]
I_R_M = _I["yaw_rate_measured"]
I_AX_M = _I["ax_measured"]
I_UF_HAT = _I["front_utilization_hat"]
I_UR_HAT = _I["rear_utilization_hat"]
I_UY_HAT = _I["yaw_utilization_hat"]
I_BETA_OBS = _I["beta_observed"]
I_R_OBS = _I["yaw_rate_observed"]
I_VX_OBS = _I["vx_observed"]
I_EY = _I["lateral_error"]
I_EPSI = _I["heading_error"]
I_PROG = _I["progress"]
I_S = _I["route_s"]
I_KAPPA = _I["route_curvature"]
I_OFF = _I["off_road"]
I_SPUN = _I["spun_out"]
I_STALL = _I["stalled"]
I_SUCCESS = _I["is_success"]
I_LAPS = _I["laps_completed"]
I_VT = _I["target_speed"]
I_EL = _I["left_edge_distance"]
I_ER = _I["right_edge_distance"]

# ---- observation (spec.TRACK_OBS, then the curvature preview) -------------------------------
_O = spec.TRACK_OBS
NOBS_BASE = len(_O)
OBS_LIMIT = spec.OBS_LIMIT
O_BETA, O_R, O_VX = _O.index("beta_hat"), _O.index("yaw_rate_hat"), _O.index("vx_hat")
O_AY, O_RM, O_AX = _O.index("ay_measured"), _O.index("yaw_rate_measured"), _O.index("ax_measured")
O_DF, O_DR = _O.index("delta_f"), _O.index("delta_r")
O_UF, O_UR, O_UY, O_MARGIN = (
    _O.index("front_utilization"), _O.index("rear_utilization"), _O.index("yaw_utilization"),
    _O.index("envelope_margin_hat"),
)
O_MU, O_VT = _O.index("mu_observed"), _O.index("target_speed")
O_EY, O_EPSI, O_EL, O_ER, O_KAPPA = (
    _O.index("lateral_error"), _O.index("heading_error"), _O.index("left_edge_distance"),
    _O.index("right_edge_distance"), _O.index("route_curvature"),
)


def _scale(name: str) -> float:
    s = _O.scales[_O.index(name)]
    assert s is not None, name
    return float(s)


S_BETA, S_R, S_VX, S_ACC = _scale("beta_hat"), _scale("yaw_rate_hat"), _scale("vx_hat"), _scale(
    "ay_measured")
S_LAT, S_HEAD, S_EDGE, S_KAPPA = (
    _scale("lateral_error"), _scale("heading_error"), _scale("left_edge_distance"),
    _scale("route_curvature"),
)

# ---- reward terms ---------------------------------------------------------------------------
REWARD_NAMES = (
    "alive", "progress", "inside", "lateral", "heading", "violation", "action", "action_rate",
    "termination",
)
NREW = len(REWARD_NAMES)


@jit(inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@jit(inline="always")
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# =============================================================================================
# transition
# =============================================================================================


@jit
def vehicle_physics_step(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    out: np.ndarray, env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray,
    vc: np.ndarray, fa: np.ndarray, key: np.int64, episode: np.int64, cmd: np.ndarray,
    unow: np.ndarray, A: np.ndarray, Pp: np.ndarray, T: np.ndarray, qd: np.ndarray,
    rd: np.ndarray,
) -> None:
    """One physics step ``vc[VC_DT]`` of one vehicle with the commands in ``aux`` held: the
    front steering actuator, then the instrumented vehicle (plant ``p``; the ECU gets the
    nominal vehicle ``pn`` and the friction estimator's value)."""
    dt = vc[V.VC_DT]
    mu = aux[VA_MU]
    df = actuator_update(
        aux[VA_DF], aux[VA_CMD_F], fa[FA_MAX], fa[FA_RATE], 1.0 - math.exp(-dt / fa[FA_TAU]), dt
    )
    aux[VA_DF] = df
    if aux[VA_LONG] > 0.5:
        a_cmd = aux[VA_CMD_A]
        if a_cmd < 0.0 and x[L.X_VX] < fa[FA_VFLOOR]:
            a_cmd = 0.0
        vt = x[L.X_VX]
        ap = a_cmd
    else:
        vt = aux[VA_VT]
        ap = 0.0
    cmd[L.A_OVERLAY] = 0.0
    cmd[L.A_REAR] = aux[VA_CMD_R]
    cmd[L.A_MZ] = 0.0
    aux[VA_STEP] += 1.0
    k = np.int64(aux[VA_STEP])
    V.instrumented_step_row(
        x, act, cmd, df, vt, ap, mu, mu, p, pn, vc, xh, P, ecu, out, env, key, episode, k,
        unow, A, Pp, T, qd, rd,
    )
    aux[VA_T] = aux[VA_STEP] * dt


@jit
def vehicle_advance(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    out: np.ndarray, env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray,
    vc: np.ndarray, fa: np.ndarray, key: np.int64, episode: np.int64, n: np.int64,
) -> None:
    """``n`` physics steps of one vehicle with the commands held (``FourWSVehicle.step``)."""
    unow, A, Pp, T, qd, rd = V.instrumented_scratch(vc)
    cmd = np.empty(3)
    for _ in range(n):
        vehicle_physics_step(x, act, xh, P, ecu, out, env, aux, p, pn, vc, fa, key, episode,
                             cmd, unow, A, Pp, T, qd, rd)


# =============================================================================================
# route
# =============================================================================================


@jit
def route_update(x: np.ndarray, out: np.ndarray, p: np.ndarray, R: np.ndarray,
                 tcfg: np.ndarray, ts: np.ndarray) -> bool:
    """Project the vehicle onto the route, update progress and the end-of-episode flags.

    :return: whether the episode ends here (off road, spun out, stalled or route finished)
    """
    closed = tcfg[TC_CLOSED] > 0.5
    nseg = np.int64(tcfg[TC_NSEG])
    length = tcfg[TC_LENGTH]
    seg, u, lat = route_project(R, closed, nseg, np.int64(ts[TS_SEG]), x[L.X_X], x[L.X_Y])
    s_new = R[R_S, seg] + u * (R[R_S, seg + 1] - R[R_S, seg])
    dsp = s_new - ts[TS_S]
    if closed:
        dsp = (dsp + 0.5 * length) % length - 0.5 * length
    ts[TS_PROG] += dsp
    ts[TS_S] = s_new
    ts[TS_SEG] = seg
    ts[TS_EY] = lat
    uc = _clip(u, 0.0, 1.0)
    psi_r = R[R_PSI, seg] + uc * (R[R_PSI, seg + 1] - R[R_PSI, seg])
    ts[TS_EPSI] = _wrap(x[L.X_PSI] - psi_r)
    ts[TS_KAPPA] = R[R_KAPPA, seg] + uc * (R[R_KAPPA, seg + 1] - R[R_KAPPA, seg])
    ts[TS_EL] = R[R_EDGE_L, seg] + uc * (R[R_EDGE_L, seg + 1] - R[R_EDGE_L, seg])
    ts[TS_ER] = R[R_EDGE_R, seg] + uc * (R[R_EDGE_R, seg + 1] - R[R_EDGE_R, seg])
    off = lat > ts[TS_EL] or lat < -ts[TS_ER]
    spun = abs(out[L.O_BETA]) > tcfg[TC_BETA_LIMIT] or abs(ts[TS_EPSI]) > 0.5 * math.pi
    stall = x[L.X_VX] < p[L.P_VMIN]
    if closed:
        done = ts[TS_PROG] >= tcfg[TC_LAPS] * length - 1.0e-9
    else:
        done = s_new >= length - tcfg[TC_END]
    ts[TS_OFF] = 1.0 if off else 0.0
    ts[TS_SPUN] = 1.0 if spun else 0.0
    ts[TS_STALL] = 1.0 if stall else 0.0
    ts[TS_SUCCESS] = 1.0 if (done and not (off or spun or stall)) else 0.0
    return off or spun or stall or done


# =============================================================================================
# info and observation
# =============================================================================================


@jit
def info_row(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, ecu: np.ndarray, out: np.ndarray,
    env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray, tcfg: np.ndarray,
    ts: np.ndarray, info: np.ndarray,
) -> None:
    """Every reported quantity of the current state into the info row (:data:`INFO_NAMES`).

    As FourWS-v0's: the ECU's quantities (observed state, estimated envelope, r_ref as
    observed) use the nominal vehicle ``pn``, the given friction and the measured a_x; the
    "driver" steer is the front steering actuator's angle and r_ref is v_x times the route's
    curvature at the car."""
    dfa = aux[VA_DF]
    vx = x[L.X_VX]
    b_o, r_o, v_o = V.vehicle_info_row(x, act, xh, ecu, out, env, dfa, pn, tcfg[TC_TRUE_STATE] > 0.5, info)
    kappa = ts[TS_KAPPA]
    rmax = env[V.V_RMAX]
    rref_lin = max(vx, p[L.P_VMIN]) * kappa
    rmax_o = ecu[V.E_MU_OBS] * GRAVITY / v_o
    info[I_RREF_LIN] = rref_lin
    info[I_RREF] = _clip(rref_lin, -rmax, rmax)
    info[I_RREF_OBS] = _clip(v_o * kappa, -rmax_o, rmax_o)
    info[I_MU] = aux[VA_MU]
    info[I_COST] = ts[TS_COST]
    info[I_T] = aux[VA_T]
    info[I_DFD] = dfa
    info[I_SW] = dfa * pn[L.P_RATIO]
    # the track's columns
    closed = tcfg[TC_CLOSED] > 0.5
    info[I_EY] = ts[TS_EY]
    info[I_EPSI] = ts[TS_EPSI]
    info[I_PROG] = ts[TS_PROG]
    info[I_S] = ts[TS_S]
    info[I_KAPPA] = kappa
    info[I_OFF] = ts[TS_OFF]
    info[I_SPUN] = ts[TS_SPUN]
    info[I_STALL] = ts[TS_STALL]
    info[I_SUCCESS] = ts[TS_SUCCESS]
    info[I_LAPS] = (
        math.floor(max(ts[TS_PROG], 0.0) / tcfg[TC_LENGTH] + 1.0e-9) if closed else 0.0
    )
    info[I_VT] = tcfg[TC_VREF]
    info[I_EL] = ts[TS_EL] - ts[TS_EY]
    info[I_ER] = ts[TS_ER] + ts[TS_EY]


@jit
def observe_row(info: np.ndarray, R: np.ndarray, tcfg: np.ndarray, ts: np.ndarray,
                obs: np.ndarray) -> None:
    """The observation (:data:`fourws_gym.spec.TRACK_OBS`, then the route curvature at the
    preview distances) from an info row and the route."""
    lim = OBS_LIMIT
    obs[O_BETA] = _clip(info[I_BETA_OBS] / S_BETA, -lim, lim)
    obs[O_R] = _clip(info[I_R_OBS] / S_R, -lim, lim)
    obs[O_VX] = _clip(info[I_VX_OBS] / S_VX, -lim, lim)
    obs[O_AY] = _clip(info[I_AY_M] / S_ACC, -lim, lim)
    obs[O_RM] = _clip(info[I_R_M] / S_R, -lim, lim)
    obs[O_AX] = _clip(info[I_AX_M] / S_ACC, -lim, lim)
    obs[O_DF] = _clip(info[I_DF] / tcfg[TC_FMAX_ACT], -lim, lim)
    obs[O_DR] = _clip(info[I_DR] / tcfg[TC_RMAX_ACT], -lim, lim) if tcfg[TC_RMAX_ACT] > 0.0 else 0.0
    obs[O_UF] = _clip(info[I_UF_HAT], -lim, lim)
    obs[O_UR] = _clip(info[I_UR_HAT], -lim, lim)
    obs[O_UY] = _clip(info[I_UY_HAT], -lim, lim)
    obs[O_MARGIN] = _clip(info[I_MARGIN_HAT], -lim, 1.0)
    obs[O_MU] = _clip(info[I_MU_OBS], -lim, lim)
    obs[O_VT] = _clip(info[I_VT] / S_VX, -lim, lim)
    obs[O_EY] = _clip(info[I_EY] / S_LAT, -lim, lim)
    obs[O_EPSI] = _clip(info[I_EPSI] / S_HEAD, -lim, lim)
    obs[O_EL] = _clip(info[I_EL] / S_EDGE, -lim, lim)
    obs[O_ER] = _clip(info[I_ER] / S_EDGE, -lim, lim)
    obs[O_KAPPA] = _clip(info[I_KAPPA] / S_KAPPA, -lim, lim)
    closed = tcfg[TC_CLOSED] > 0.5
    nseg = np.int64(tcfg[TC_NSEG])
    for j in range(int(tcfg[TC_NPREV])):
        kj = route_at(R, closed, nseg, tcfg[TC_LENGTH], ts[TS_S] + tcfg[TC_PREV0 + j], R_KAPPA)
        obs[NOBS_BASE + j] = _clip(kj / S_KAPPA, -lim, lim)


@jit
def track_observe(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, ecu: np.ndarray, out: np.ndarray,
    env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray, R: np.ndarray,
    tcfg: np.ndarray, ts: np.ndarray, obs: np.ndarray, info: np.ndarray,
) -> None:
    """Info row and observation of the current state (route features from ``ts``)."""
    info_row(x, act, xh, ecu, out, env, aux, p, pn, tcfg, ts, info)
    observe_row(info, R, tcfg, ts, obs)


# =============================================================================================
# reward and the env step
# =============================================================================================


@jit
def reward_row(tcfg: np.ndarray, ts: np.ndarray, action: np.ndarray, progress: float,
               t_step: float, rew: np.ndarray) -> float:
    """The reward terms (:data:`REWARD_NAMES`) of a step into ``rew``; returns their sum.

    :param action: (3,) the step's action in [-1, 1] (the first ``TC_NACT`` are used); the
        previous action in ``ts`` is updated
    :param progress: distance made along the route in the step [m]
    :param t_step: simulated time of the step [s]
    """
    prog = progress / (tcfg[TC_VREF] * t_step)
    ey = ts[TS_EY] / tcfg[TC_LAT_SCALE]
    ep = ts[TS_EPSI] / tcfg[TC_HEAD_SCALE]
    nact = int(tcfg[TC_NACT])
    eff = 0.0
    rate = 0.0
    for j in range(nact):
        eff += action[j] * action[j]
        da = 0.5 * (action[j] - ts[TS_PREV_A + j])
        rate += da * da
        ts[TS_PREV_A + j] = action[j]
    eff /= nact
    rate /= nact
    term = ts[TS_OFF] > 0.5 or ts[TS_SPUN] > 0.5 or ts[TS_STALL] > 0.5
    w_lat = tcfg[TC_W_LAT]
    w_head = tcfg[TC_W_HEAD]
    w_viol = tcfg[TC_W_VIOL]
    w_act = tcfg[TC_W_ACT]
    w_rate = tcfg[TC_W_RATE]
    rew[0] = w_lat + w_head + w_viol + w_act + w_rate
    rew[1] = tcfg[TC_W_PROG] * _clip(prog, 0.0, 2.0)
    rew[2] = tcfg[TC_W_INSIDE] * (1.0 - ts[TS_COST])
    rew[3] = -w_lat * min(ey * ey, 1.0)
    rew[4] = -w_head * min(ep * ep, 1.0)
    rew[5] = -w_viol * ts[TS_DEPTH]
    rew[6] = -w_act * eff
    rew[7] = -w_rate * rate
    rew[8] = -tcfg[TC_W_TERM] if term else 0.0
    tot = 0.0
    for j in range(NREW):
        tot += rew[j]
    return tot


@jit
def track_step(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    out: np.ndarray, env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray,
    vc: np.ndarray, fa: np.ndarray, key: np.int64, episode: np.int64, R: np.ndarray,
    tcfg: np.ndarray, ts: np.ndarray, action: np.ndarray, obs: np.ndarray, info: np.ndarray,
    rew: np.ndarray,
) -> float:
    """One env step: the commands in ``aux`` held over ``TC_FRAMES`` physics steps (stopping
    early when the episode ends), then the info row, the observation and the reward terms.

    ``action`` is (3,) in [-1, 1] (front steer, rear steer, acceleration). :return: the reward
    """
    unow, A, Pp, T, qd, rd = V.instrumented_scratch(vc)
    cmd = np.empty(3)
    frames = int(tcfg[TC_FRAMES])
    clip = tcfg[TC_DEPTH_CLIP]
    prog0 = ts[TS_PROG]
    n_done = 0
    n_out = 0.0
    depth = 0.0
    for _ in range(frames):
        vehicle_physics_step(x, act, xh, P, ecu, out, env, aux, p, pn, vc, fa, key, episode,
                             cmd, unow, A, Pp, T, qd, rd)
        n_done += 1
        margin = env[V.V_MARGIN]
        if margin < 0.0:
            n_out += 1.0
            depth += min(-margin, clip) / clip
        if route_update(x, out, p, R, tcfg, ts):
            break
    ts[TS_COST] = n_out / n_done
    ts[TS_DEPTH] = depth / n_done
    track_observe(x, act, xh, ecu, out, env, aux, p, pn, R, tcfg, ts, obs, info)
    return reward_row(tcfg, ts, action, ts[TS_PROG] - prog0, n_done * vc[V.VC_DT], rew)
