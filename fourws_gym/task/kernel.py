"""FourWS-v0's task kernel (numba): transition, info, observation, termination and reward as
separate row functions, composed by :func:`env_reset` and :func:`env_step` over N envs.

* transition (:func:`transition_row`): the maneuver's inputs at time t (driver steer,
  speed target, road friction), the instrumented vehicle (:mod:`fourws_gym.instrumented`),
  the driver's linear reference model, the driver input of the next step;
* info (:func:`info_row`): every reported quantity of the new state (true and estimated);
* observation (:func:`observe_row`): a pure function of the info row (what the ECU has);
* termination (:func:`termination_row`): spin-out or stall;
* reward: :func:`~fourws_gym.task.reward.stability_reward_row` (the default) or, for any
  other :class:`~fourws_gym.task.reward.RewardFunction`, Python after the kernel.

The single env calls the kernel with N = 1, the vector env with N = num_envs: one code path.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from fourws_gym import instrumented as V
from fourws_gym import maneuvers as M
from fourws_gym import spec
from fourws_gym.curriculum import sample_scenario
from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import GRAVITY
from fourws_gym.physics.reference import ref_step_row
from fourws_gym.task.reward import stability_reward_row

INFO_NAMES = spec.INFO_NAMES
NINFO = len(INFO_NAMES)
_I = {name: j for j, name in enumerate(INFO_NAMES)}
(
    I_BETA, I_R, I_VX, I_BETA_HAT, I_R_HAT, I_VX_HAT, I_DF, I_DR, I_RREF, I_MU, I_INSIDE,
    I_MARGIN, I_COST, I_FYF, I_FYR, I_T, I_AY, I_DFD, I_OV, I_MZ, I_MARGIN_FWS, I_ALPHA_F,
    I_ALPHA_R, I_X, I_Y, I_PSI, I_SW, I_RREF_OBS, I_MU_OBS, I_FZF, I_FZR, I_MARGIN_HAT,
    I_AFS, I_ARS, I_RMAX, I_RREF_LIN, I_AY_M, I_R_M, I_AX_M, I_UF_HAT, I_UR_HAT, I_UY_HAT,
    I_BETA_OBS, I_R_OBS, I_VX_OBS, I_AX, I_AY_INNOV_RAW, I_AY_INNOV, I_MZ_ACT,
) = (_I[n] for n in INFO_NAMES)
NOBS = len(spec.FOURWS_OBS)
OBS_LIMIT = spec.OBS_LIMIT
OBS_LOW = spec.FOURWS_OBS_LOW
OBS_HIGH = spec.FOURWS_OBS_HIGH
_SCALES = spec.FOURWS_OBS.scales
S_BETA, S_R, S_VX, S_ACC, S_DELTA = _SCALES[0], _SCALES[1], _SCALES[2], _SCALES[3], _SCALES[5]
S_INNOV = spec.FOURWS_OBS_INNOVATION.scales[-1]

# ---- task config row ------------------------------------------------------------------------
C_BETA_LIMIT = 0  # spin-out sideslip [rad]
C_TRUE_STATE = 1  # 1: observe the true (beta, r, v_x) instead of the EKF's
C_USE_OV = 2  # 1: the agent commands the front overlay
C_USE_REAR = 3
C_USE_MZ = 4
C_RANDOM = 5  # 1: draw each episode from the curriculum
C_BUILTIN_REWARD = 6  # 1: the kernel computes StabilityReward; 0: Python does
NCFG = 7

# ---- per-env task state row -----------------------------------------------------------------
X_T = 0  # time [s]
X_SW = 1  # driver's steering-wheel angle for the next step [rad]
X_REF_B = 2  # reference model beta [rad]
X_REF_R = 3  # reference model r [rad/s]
X_PREV_A = 4  # previous action (3)
NAUX = 7


@jit(inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@jit(inline="always")
def plant_road_wheel(sw: float, p: np.ndarray) -> float:
    """The plant's front road-wheel angle [rad] from the driver's steering-wheel angle ``sw``:
    sw / steering_ratio, held at the plant's ``road_wheel_angle_max`` (the driver's input stops
    at the nominal vehicle's end stop; a separate plant may have another ratio or rack)."""
    return _clip(sw / p[L.P_RATIO], -p[L.P_DFMAX], p[L.P_DFMAX])


@jit(inline="always")
def info_row(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, ecu: np.ndarray, out: np.ndarray,
    env: np.ndarray, aux: np.ndarray, p: np.ndarray, pn: np.ndarray, cfg: np.ndarray, mu: float,
    info: np.ndarray,
) -> None:
    """Every reported quantity of one env's current state into its info row: the vehicle's
    columns (:func:`fourws_gym.instrumented.vehicle_info_row`) and the task's."""
    dfd = aux[X_SW] / pn[L.P_RATIO]
    b_o, r_o, v_o = V.vehicle_info_row(x, act, xh, ecu, out, env, dfd, pn, cfg[C_TRUE_STATE] > 0.5, info)
    rref_lin = aux[X_REF_R]
    rmax_o = ecu[V.E_MU_OBS] * GRAVITY / v_o
    info[I_RREF_LIN] = rref_lin
    info[I_RREF] = _clip(rref_lin, -env[V.V_RMAX], env[V.V_RMAX])
    info[I_RREF_OBS] = _clip(rref_lin, -rmax_o, rmax_o)
    info[I_MU] = mu
    info[I_COST] = 0.0 if env[V.V_MARGIN] >= 0.0 else 1.0
    info[I_T] = aux[X_T]
    info[I_DFD] = dfd
    info[I_SW] = aux[X_SW]


@jit(inline="always")
def observe_row(info: np.ndarray, p: np.ndarray, obs: np.ndarray) -> None:
    """FourWS-v0's observation (:data:`fourws_gym.spec.FOURWS_OBS`) from an info row; ``p``
    gives the actuator limits. Every component is then clipped, in one loop, to its range in
    :data:`~fourws_gym.spec.FOURWS_OBS_LOW` / :data:`~fourws_gym.spec.FOURWS_OBS_HIGH` (inside
    the declared ``Box(-5, 5)``)."""
    obs[0] = info[I_BETA_OBS] / S_BETA
    obs[1] = info[I_R_OBS] / S_R
    obs[2] = info[I_VX_OBS] / S_VX
    obs[3] = info[I_AY_M] / S_ACC
    obs[4] = info[I_R_M] / S_R
    obs[5] = info[I_DFD] / S_DELTA
    # the actuators' own outputs over their limits (the yaw moment the actuator gives, not the
    # two-track body moment M_D the tires deliver, which the ECU does not know)
    obs[6] = info[I_DR] / p[L.P_RMAX] if p[L.P_RMAX] > 0.0 else 0.0
    obs[7] = info[I_OV] / p[L.P_OMAX] if p[L.P_OMAX] > 0.0 else 0.0
    obs[8] = info[I_MZ_ACT] / p[L.P_MMAX] if p[L.P_MMAX] > 0.0 else 0.0
    obs[9] = info[I_RREF_OBS] / S_R
    obs[10] = info[I_UF_HAT]
    obs[11] = info[I_UR_HAT]
    obs[12] = info[I_UY_HAT]
    obs[13] = info[I_MARGIN_HAT]
    obs[14] = info[I_MU_OBS]
    obs[15] = info[I_AX_M] / S_ACC
    if obs.shape[0] > NOBS:  # observe_innovation
        obs[NOBS] = info[I_AY_INNOV] / S_INNOV
    for j in range(obs.shape[0]):
        obs[j] = _clip(obs[j], OBS_LOW[j], OBS_HIGH[j])


@jit(inline="always")
def termination_row(info: np.ndarray, p: np.ndarray, cfg: np.ndarray) -> bool:
    """Spin-out (|beta| > the spin limit) or stall (v_x below the model's minimum speed)."""
    return abs(info[I_BETA]) > cfg[C_BETA_LIMIT] or info[I_VX] < p[L.P_VMIN]


@jit(inline="always")
def transition_row(
    s: np.ndarray, tab: np.ndarray, cmd: np.ndarray, x: np.ndarray, act: np.ndarray,
    xh: np.ndarray, P: np.ndarray, ecu: np.ndarray, aux: np.ndarray, out: np.ndarray,
    env: np.ndarray, p: np.ndarray, pn: np.ndarray, vc: np.ndarray, cfg: np.ndarray,
    key: np.int64, episode: np.int64, k: np.int64, unow: np.ndarray, A: np.ndarray,
    Pp: np.ndarray, T: np.ndarray, qd: np.ndarray, rd: np.ndarray,
) -> float:
    """One control step of one env with actuator commands ``cmd`` (SI); ``k`` is the new
    step count. Returns the road friction at the new time."""
    dt = vc[V.VC_DT]
    t = aux[X_T]
    dfd = plant_road_wheel(aux[X_SW], p)
    vt, ap = M.speed_at(s, tab, t)
    mu = M.friction_at(s, tab, t)
    t1 = k * dt
    mu1 = M.friction_at(s, tab, t1)
    V.instrumented_step_row(
        x, act, cmd, dfd, vt, ap, mu, mu1, p, pn, vc, xh, P, ecu, out, env, key, episode, k,
        unow, A, Pp, T, qd, rd,
    )
    aux[X_T] = t1
    # the driver's intended response: linear reference driven by this step's steer
    v_ref = max(x[L.X_VX], pn[L.P_VMIN]) if cfg[C_TRUE_STATE] > 0.5 else xh[2]
    rb, rr = ref_step_row(aux[X_REF_B], aux[X_REF_R], dfd, v_ref, pn, dt)
    aux[X_REF_B] = rb
    aux[X_REF_R] = rr
    # the driver's steer for the next step (shown in the observation)
    aux[X_SW] = M.driver_input(s, tab, x, t1, pn)
    return mu1


@jit
def env_reset(
    mask: np.ndarray, key: np.ndarray, episode: np.ndarray, step: np.ndarray,
    scen: np.ndarray, tab: np.ndarray, template: np.ndarray, p: np.ndarray, pb: np.ndarray,
    pn: np.ndarray, cfg: np.ndarray, cu: np.ndarray, vc: np.ndarray, x: np.ndarray, act: np.ndarray,
    xh: np.ndarray, P: np.ndarray, ecu: np.ndarray, aux: np.ndarray, out: np.ndarray,
    env: np.ndarray, obs: np.ndarray, info: np.ndarray, rew_terms: np.ndarray,
) -> None:
    """Reset the envs where ``mask`` is true (``episode`` must already be set). The plant
    ``p`` is the plant vehicle ``pb`` (the nominal ``pn`` unless the env was given another
    plant) with this episode's randomization; the ECU keeps ``pn``."""
    for i in range(mask.shape[0]):
        if not mask[i]:
            continue
        s = scen[i]
        if cfg[C_RANDOM] > 0.5:
            sample_scenario(key[i], episode[i], cu, pn[i], s)
        else:
            for j in range(s.shape[0]):
                s[j] = template[i, j]
        for j in range(L.NP):
            p[i, j] = pb[i, j]
        p[i, L.P_M] = pb[i, L.P_M] * s[M.S_RAND_M]
        p[i, L.P_IZ] = pb[i, L.P_IZ] * s[M.S_RAND_IZ]
        p[i, L.P_A] = pb[i, L.P_A] - s[M.S_RAND_A]
        p[i, L.P_B] = pb[i, L.P_B] + s[M.S_RAND_A]
        p[i, L.P_CF] = pb[i, L.P_CF] * s[M.S_RAND_CF]
        p[i, L.P_CR] = pb[i, L.P_CR] * s[M.S_RAND_CR]
        step[i] = 0
        for j in range(L.NX):
            x[i, j] = 0.0
        x[i, L.X_VX] = s[M.S_V0]
        x[i, L.X_X] = s[M.S_X0]
        for j in range(NAUX):
            aux[i, j] = 0.0
        mu = M.friction_at(s, tab[i], 0.0)
        vt, ap = M.speed_at(s, tab[i], 0.0)
        aux[i, X_SW] = M.driver_input(s, tab[i], x[i], 0.0, pn[i])
        V.instrumented_reset_row(
            x[i], act[i], xh[i], P[i], ecu[i], out[i], env[i], plant_road_wheel(aux[i, X_SW], p[i]),
            vt, ap, mu, p[i], pn[i], vc, key[i], episode[i],
        )
        info_row(x[i], act[i], xh[i], ecu[i], out[i], env[i], aux[i], p[i], pn[i], cfg, mu, info[i])
        observe_row(info[i], p[i], obs[i])
        for j in range(rew_terms.shape[1]):
            rew_terms[i, j] = 0.0


@jit
def env_step_rows(
    lo: int, hi: int,
    action: np.ndarray, autoreset: np.ndarray, active: np.ndarray, key: np.ndarray, episode: np.ndarray,
    step: np.ndarray, scen: np.ndarray, tab: np.ndarray, template: np.ndarray, p: np.ndarray,
    pb: np.ndarray, pn: np.ndarray, cfg: np.ndarray, cu: np.ndarray, vc: np.ndarray, rw: np.ndarray,
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    aux: np.ndarray, out: np.ndarray, env: np.ndarray, obs: np.ndarray, info: np.ndarray,
    rew_terms: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
) -> bool:
    """Advance the envs ``lo <= i < hi`` that are ``active`` by one control step (envs flagged
    ``autoreset`` reset instead: the NEXT_STEP autoreset of the vector env); the others are
    left as they are. Each row depends on its own arrays only, so any partition of the rows
    gives the same results (:func:`env_step_parallel`).

    ``action`` is (N, 3): (front overlay, rear steer, yaw moment), zero for the actuators the
    agent does not command; it is clipped to [-1, 1] in place (the documented behaviour for
    out-of-range actions). The reward and its terms are computed here for the built-in
    reward (``cfg[C_BUILTIN_REWARD]``), else left at zero for Python.

    :return: whether every observation and reward of these rows is finite
    """
    unow, A, Pp, T, qd, rd = V.instrumented_scratch(vc)
    cmd = np.empty(3)
    one = np.ones(1, dtype=np.bool_)
    n_used = cfg[C_USE_OV] + cfg[C_USE_REAR] + cfg[C_USE_MZ]
    builtin = cfg[C_BUILTIN_REWARD] > 0.5
    finite = True
    for i in range(lo, hi):
        if not active[i]:
            continue
        if autoreset[i]:
            episode[i] += 1
            env_reset(
                one, key[i : i + 1], episode[i : i + 1], step[i : i + 1], scen[i : i + 1],
                tab[i : i + 1], template[i : i + 1], p[i : i + 1], pb[i : i + 1], pn[i : i + 1], cfg, cu, vc,
                x[i : i + 1], act[i : i + 1], xh[i : i + 1], P[i : i + 1], ecu[i : i + 1],
                aux[i : i + 1], out[i : i + 1], env[i : i + 1], obs[i : i + 1], info[i : i + 1],
                rew_terms[i : i + 1],
            )
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
            continue
        s = scen[i]
        for j in range(3):
            action[i, j] = _clip(action[i, j], -1.0, 1.0)
        cmd[L.A_OVERLAY] = action[i, 0] * p[i, L.P_OMAX]
        cmd[L.A_REAR] = action[i, 1] * p[i, L.P_RMAX]
        cmd[L.A_MZ] = action[i, 2] * p[i, L.P_MMAX]
        step[i] += 1
        mu1 = transition_row(
            s, tab[i], cmd, x[i], act[i], xh[i], P[i], ecu[i], aux[i], out[i], env[i], p[i],
            pn[i], vc, cfg, key[i], episode[i], step[i], unow, A, Pp, T, qd, rd,
        )
        info_row(x[i], act[i], xh[i], ecu[i], out[i], env[i], aux[i], p[i], pn[i], cfg, mu1, info[i])
        observe_row(info[i], p[i], obs[i])
        term = termination_row(info[i], p[i], cfg)
        if builtin:
            reward[i] = stability_reward_row(
                info[i], action[i], aux[i, X_PREV_A : X_PREV_A + 3], n_used, term, rw, rew_terms[i]
            )
        else:
            reward[i] = 0.0
        for j in range(3):
            aux[i, X_PREV_A + j] = action[i, j]
        terminated[i] = term
        truncated[i] = (not term) and (aux[i, X_T] >= s[M.S_DURATION] - 1.0e-9)
        acc = reward[i]
        for j in range(obs.shape[1]):
            acc += obs[i, j]
        if not np.isfinite(acc):
            finite = False
    return finite


BLOCK = 64  # rows per task of the parallel step


@jit
def env_step(
    action: np.ndarray, autoreset: np.ndarray, active: np.ndarray, key: np.ndarray, episode: np.ndarray,
    step: np.ndarray, scen: np.ndarray, tab: np.ndarray, template: np.ndarray, p: np.ndarray,
    pb: np.ndarray, pn: np.ndarray, cfg: np.ndarray, cu: np.ndarray, vc: np.ndarray, rw: np.ndarray,
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    aux: np.ndarray, out: np.ndarray, env: np.ndarray, obs: np.ndarray, info: np.ndarray,
    rew_terms: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
) -> bool:
    """:func:`env_step_rows` over every env, on the calling thread."""
    return env_step_rows(
        0, action.shape[0], action, autoreset, active, key, episode, step, scen, tab, template, p, pb, pn, cfg, cu, vc,
        rw, x, act, xh, P, ecu, aux, out, env, obs, info, rew_terms, reward, terminated, truncated,
    )


@jit(parallel=True)
def env_step_parallel(
    action: np.ndarray, autoreset: np.ndarray, active: np.ndarray, key: np.ndarray, episode: np.ndarray,
    step: np.ndarray, scen: np.ndarray, tab: np.ndarray, template: np.ndarray, p: np.ndarray,
    pb: np.ndarray, pn: np.ndarray, cfg: np.ndarray, cu: np.ndarray, vc: np.ndarray, rw: np.ndarray,
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    aux: np.ndarray, out: np.ndarray, env: np.ndarray, obs: np.ndarray, info: np.ndarray,
    rew_terms: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
) -> bool:
    """:func:`env_step_rows` over every env in blocks of :data:`BLOCK` rows on numba's
    threads: the same results whatever the number of threads (every row is computed by the
    same code from its own arrays), and those of :func:`env_step` (with ``FOURWS_FASTMATH=1``
    only when both were compiled in one process: a fast-math kernel's last bits depend on
    numba's cache history; physics/_jit.py)."""
    n = action.shape[0]
    nb = (n + BLOCK - 1) // BLOCK
    ok = np.ones(nb, dtype=np.bool_)
    for b in prange(nb):
        ok[b] = env_step_rows(
            b * BLOCK, min(n, (b + 1) * BLOCK), action, autoreset, active, key, episode, step, scen, tab, template, p,
            pb, pn, cfg, cu, vc, rw, x, act, xh, P, ecu, aux, out, env, obs, info, rew_terms, reward, terminated,
            truncated,
        )
    return bool(ok.all())
