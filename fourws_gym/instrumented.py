"""The instrumented vehicle: one step of actuators -> plant -> outputs -> sensors -> friction
estimate -> EKF -> true envelope, for one vehicle (numba, row functions).

Every env (FourWS-v0, its vector env, FourWSTrack-v0) advances its cars through
:func:`instrumented_step_row`, so the plant, the sensors and the ECU behave identically in
all of them. What the ECU knows, decided once here:

* **parameters**: the *nominal* vehicle ``pn`` (the plant ``p`` may be randomized around
  it); the ECU never sees the perturbed plant;
* **friction**: the value the friction estimator gives (``mu_observation``): ``"estimate"``
  (default) follows the true road friction through a first-order lag of ``mu_lag_s`` with
  a relative bias drawn per episode uniformly in +-``mu_bias``; ``"true"`` is exact;
  ``"nominal"`` is always ``mu_nominal``. The EKF and the estimated envelope use it;
* **inputs**: the front road-wheel angle and rear steer the actuators deliver, the yaw
  moment *command*, and the measured a_x.

Sensors (counter-based noise, :mod:`fourws_gym.physics.rng`, channels 0-2 per physics
step k): a_y,m = a_y + sigma_ay n0, r_m = r + bias + sigma_r n1, a_x,m = a_x + sigma_ax n2,
with a per-episode gyro bias ~ N(0, gyro_bias_std^2).

State rows (per vehicle): the plant ``x`` (layout X_*), the actuators ``act`` (A_*), the EKF
estimate ``xh`` (beta, r, v_x, theta: the cornering-stiffness scale of the ECU's model) and
covariance ``P`` (4, 4), the ECU row ``ecu`` (E_*), the
plant outputs ``out`` (O_*) and the true envelope ``env`` (V_*). Configuration: the row
``vc`` (VC_*), built by :func:`vehicle_config` from the sensor, EKF and friction settings.
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import axle_capacities_row, axle_loads_row, longitudinal_split
from fourws_gym.physics.ekf import NXH, ekf_step_row, variance_ceiling
from fourws_gym.physics.envelope import envelope_row
from fourws_gym.physics.rng import EPISODE_DRAW, hash_normal, hash_normal_pair, hash_uniform
from fourws_gym.physics.vehicle import outputs_row, plant_step_row
from fourws_gym.spec import INFO_NAMES, MU_OBSERVATION_MODES

__all__ = [
    "INNOVATION_TAU_S",
    "MU_ESTIMATE",
    "MU_NOMINAL",
    "MU_TRUE",
    "estimated_envelope_row",
    "instrumented_reset_row",
    "instrumented_scratch",
    "instrumented_step_row",
    "observed_state",
    "vehicle_config",
    "vehicle_info_row",
]

# per-episode draw channels of the instrumented vehicle (the task's own start at 0)
CH_GYRO_BIAS = 40
CH_MU_BIAS = 41

MU_TRUE = MU_OBSERVATION_MODES["true"]
MU_ESTIMATE = MU_OBSERVATION_MODES["estimate"]
MU_NOMINAL = MU_OBSERVATION_MODES["nominal"]

# ---- ECU row ---------------------------------------------------------------------------
E_GYRO_BIAS = 0  # gyro bias of this episode [rad/s]
E_MU_OBS = 1  # friction the ECU is given [-]
E_MU_BIAS = 2  # relative bias of the friction estimate this episode [-]
E_UPREV = 3  # EKF inputs of the previous step (4): delta_f, delta_r, M_z command, a_x,m
E_AY = 7  # measured lateral acceleration [m/s^2]
E_R = 8  # measured yaw rate [rad/s]
E_AX = 9  # measured longitudinal acceleration [m/s^2]
E_AY_INNOV_RAW = 10  # the EKF's a_y innovation of the last step: measured - predicted [m/s^2]
E_AY_INNOV = 11  # the same, low-passed over INNOVATION_TAU_S [m/s^2]
NE = 12

INNOVATION_TAU_S = 0.1
"""Time constant of the ECU's low-pass of the EKF's a_y innovation [s] (the
``ay_innovation`` observation). The innovation itself is white noise of ~0.1 m/s^2 while the
filter's model holds and spikes for one step when the tires suddenly give less than the model
allows (a friction drop: ~2 m/s^2 on the sedan's ``mu_jump``), after which the filter explains
the rest by a wrong sideslip; over 0.1 s the low-pass keeps that spike and the following biased
innovations visible for ~0.2 s (0.2-0.45 m/s^2) above its noise (at most 0.06-0.16 m/s^2 on the
benchmark's ISO 7401, slalom, lane change, seed 000, low-mu sine and straight runs). It is
also large (up to ~0.6 m/s^2) where the tires saturate beyond the filter's model without a
friction change, as in FMVSS 126 at 270 deg."""

# ---- true envelope row ------------------------------------------------------------------
V_UF = 0  # front utilization alpha_f / alpha_f,sat (signed)
V_UR = 1  # rear utilization alpha_r / alpha_r,sat
V_UY = 2  # yaw utilization r / r_max
V_MARGIN = 3  # 4WS margin 1 - max(|u|), > 0 inside S_c
V_MARGIN_FWS = 4  # FWS (rear-only lines, delta_r = 0) margin
V_AFS = 5  # alpha_f,sat [rad]
V_ARS = 6  # alpha_r,sat [rad]
V_RMAX = 7  # r_max = mu g / v_x [rad/s]
NV = 8

# ---- configuration row --------------------------------------------------------------------
VC_DT = 0  # physics step [s]
VC_NSUB = 1  # RK4 substeps per physics step
VC_NOISE_AY = 2
VC_NOISE_R = 3
VC_NOISE_AX = 4
VC_GYRO_BIAS = 5
VC_Q = 6  # EKF process noise std (3)
VC_R = 9  # EKF measurement noise std (2)
VC_P0 = 11  # EKF initial std (3)
VC_MU_MODE = 14
VC_MU_NOMINAL = 15
VC_MU_BIAS = 16  # half-range of the relative friction-estimate bias [-]
VC_MU_TAU = 17  # friction-estimate lag [s]
VC_Q_THETA = 18  # EKF process noise std of the stiffness scale theta (0: fixed stiffness)
VC_P0_THETA = 19  # EKF initial std of theta (0 when the adaptation is off)
NVC = 20


def vehicle_config(
    dt: float, substeps: int, sensors: object, ekf: object, mu_observation: str,
    mu_nominal: float, mu_bias: float, mu_lag_s: float,
) -> np.ndarray:
    """The configuration row ``vc`` of :func:`instrumented_step_row`.

    :param dt: physics step [s]
    :param substeps: RK4 substeps per physics step
    :param sensors: :class:`~fourws_gym.params.SensorParams`
    :param ekf: :class:`~fourws_gym.params.EKFParams`
    :param mu_observation: ``"estimate"``, ``"true"`` or ``"nominal"``
    :param mu_nominal: friction given in ``"nominal"`` mode [-]
    :param mu_bias: half-range of the per-episode relative bias of the estimate [-]
    :param mu_lag_s: time constant of the estimate's lag [s]
    """
    vc = np.zeros(NVC)
    vc[VC_DT] = dt
    vc[VC_NSUB] = substeps
    vc[VC_NOISE_AY] = sensors.lateral_accel_noise_std  # type: ignore[attr-defined]
    vc[VC_NOISE_R] = sensors.yaw_rate_noise_std  # type: ignore[attr-defined]
    vc[VC_NOISE_AX] = sensors.longitudinal_accel_noise_std  # type: ignore[attr-defined]
    vc[VC_GYRO_BIAS] = sensors.gyro_bias_std  # type: ignore[attr-defined]
    vc[VC_Q : VC_Q + 3] = ekf.process_noise_std  # type: ignore[attr-defined]
    vc[VC_R : VC_R + 2] = ekf.measurement_noise_std  # type: ignore[attr-defined]
    vc[VC_P0 : VC_P0 + 3] = ekf.initial_std  # type: ignore[attr-defined]
    vc[VC_Q_THETA] = ekf.stiffness_process_noise_std  # type: ignore[attr-defined]
    vc[VC_P0_THETA] = math.sqrt(ekf.P0[3, 3])  # type: ignore[attr-defined]
    vc[VC_MU_MODE] = MU_OBSERVATION_MODES[mu_observation]
    vc[VC_MU_NOMINAL] = mu_nominal
    vc[VC_MU_BIAS] = mu_bias
    vc[VC_MU_TAU] = mu_lag_s
    return vc


@jit
def instrumented_scratch(
    vc: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Work arrays of :func:`instrumented_step_row`: (unow, A, Pp, T, q, r) with the EKF's Q
    (4: beta, r, v_x, theta) and R diagonals in q and r."""
    qd = np.empty(NXH)
    rd = np.empty(2)
    for j in range(3):
        qd[j] = vc[VC_Q + j] * vc[VC_Q + j]
    qd[3] = vc[VC_Q_THETA] * vc[VC_Q_THETA]
    for j in range(2):
        rd[j] = vc[VC_R + j] * vc[VC_R + j]
    return np.empty(4), np.empty((NXH, NXH)), np.empty((NXH, NXH)), np.empty((NXH, NXH)), qd, rd


@jit(inline="always")
def _sensors(x: np.ndarray, out: np.ndarray, ecu: np.ndarray, vc: np.ndarray, key: np.int64,
             episode: np.int64, k: np.int64) -> None:
    n0, n1 = hash_normal_pair(key, episode, k, 0)
    n2, _ = hash_normal_pair(key, episode, k, 1)
    ecu[E_AY] = out[L.O_AY] + vc[VC_NOISE_AY] * n0
    ecu[E_R] = x[L.X_R] + ecu[E_GYRO_BIAS] + vc[VC_NOISE_R] * n1
    ecu[E_AX] = out[L.O_AX] + vc[VC_NOISE_AX] * n2


@jit(inline="always")
def _true_envelope(x: np.ndarray, act: np.ndarray, out: np.ndarray, df_base: float,
                   p: np.ndarray, mu: float, env: np.ndarray) -> None:
    vx = max(x[L.X_VX], p[L.P_VMIN])
    e = envelope_row(
        out[L.O_BETA], x[L.X_R], vx, df_base + act[L.A_OVERLAY], act[L.A_REAR], mu,
        out[L.O_CAPF], out[L.O_CAPR], p[L.P_CF], p[L.P_CR], p[L.P_A], p[L.P_B],
    )
    for j in range(NV):
        env[j] = e[j]


@jit
def instrumented_reset_row(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, P: np.ndarray, ecu: np.ndarray,
    out: np.ndarray, env: np.ndarray, df_base: float, vt: float, ap: float, mu: float,
    p: np.ndarray, pn: np.ndarray, vc: np.ndarray, key: np.int64, episode: np.int64,
) -> None:
    """Start an episode: the plant state ``x`` must be set by the caller (speed, position);
    the actuators start at zero, the EKF at (0, 0, v_x, theta = 1) with covariance P0, the
    per-episode sensor biases are drawn, and outputs, measurements and the true envelope
    are filled.

    :param df_base: front road-wheel angle before the overlay [rad]
    :param vt: target speed [m/s] and ``ap`` target acceleration [m/s^2] of the speed
        controller
    :param mu: road friction [-]
    """
    for j in range(L.NA):
        act[j] = 0.0
    xh[0] = 0.0
    xh[1] = 0.0
    xh[2] = x[L.X_VX]
    xh[3] = 1.0
    for a in range(NXH):
        for b in range(NXH):
            P[a, b] = 0.0
    for a in range(3):
        P[a, a] = vc[VC_P0 + a] * vc[VC_P0 + a]
    P[3, 3] = vc[VC_P0_THETA] * vc[VC_P0_THETA]
    variance_ceiling(P)  # an initial variance beyond the filter's domain starts at its ceiling
    for j in range(NE):
        ecu[j] = 0.0
    ecu[E_GYRO_BIAS] = vc[VC_GYRO_BIAS] * hash_normal(key, episode, EPISODE_DRAW, CH_GYRO_BIAS)
    ecu[E_MU_BIAS] = vc[VC_MU_BIAS] * (2.0 * hash_uniform(key, episode, EPISODE_DRAW, CH_MU_BIAS) - 1.0)
    mode = int(vc[VC_MU_MODE])
    if mode == MU_TRUE:
        ecu[E_MU_OBS] = mu
    elif mode == MU_ESTIMATE:
        ecu[E_MU_OBS] = mu * (1.0 + ecu[E_MU_BIAS])
    else:
        ecu[E_MU_OBS] = vc[VC_MU_NOMINAL]
    outputs_row(x, act, df_base, vt, ap, mu, p, out)
    _sensors(x, out, ecu, vc, key, episode, np.int64(0))
    ecu[E_UPREV + 0] = df_base
    ecu[E_UPREV + 1] = 0.0
    ecu[E_UPREV + 2] = 0.0
    ecu[E_UPREV + 3] = ecu[E_AX]
    _true_envelope(x, act, out, df_base, p, mu, env)


@jit(inline="always")
def instrumented_step_row(
    x: np.ndarray, act: np.ndarray, cmd: np.ndarray, df_base: float, vt: float, ap: float,
    mu: float, mu_next: float, p: np.ndarray, pn: np.ndarray, vc: np.ndarray,
    xh: np.ndarray, P: np.ndarray, ecu: np.ndarray, out: np.ndarray, env: np.ndarray,
    key: np.int64, episode: np.int64, k: np.int64, unow: np.ndarray, A: np.ndarray,
    Pp: np.ndarray, T: np.ndarray, qd: np.ndarray, rd: np.ndarray,
) -> None:
    """Advance one vehicle by one physics step ``vc[VC_DT]``, in place.

    Actuators and RK4 plant with the commands ``cmd`` (overlay [rad], rear [rad], yaw moment
    [N m]) held, then at the new state: plant outputs, sensors of physics step ``k`` (the
    new step count), the friction estimate, one EKF cycle (nominal vehicle ``pn``, given
    friction) and the true envelope (plant ``p``, road friction ``mu_next``).

    :param df_base: front road-wheel angle before the overlay [rad] (the driver's, or the
        front steering actuator's)
    :param vt: target speed at the start of the step [m/s]; ``ap`` the target acceleration
    :param mu: road friction over the step; ``mu_next`` at its end [-]
    :param unow: ... ``rd``: the work arrays of :func:`instrumented_scratch`
    """
    dt = vc[VC_DT]
    plant_step_row(x, act, cmd, df_base, vt, ap, mu, p, dt, int(vc[VC_NSUB]))
    outputs_row(x, act, df_base, vt + ap * dt, ap, mu_next, p, out)
    _sensors(x, out, ecu, vc, key, episode, k)
    mode = int(vc[VC_MU_MODE])
    if mode == MU_TRUE:
        ecu[E_MU_OBS] = mu_next
    elif mode == MU_ESTIMATE:
        target = mu_next * (1.0 + ecu[E_MU_BIAS])
        ecu[E_MU_OBS] += (target - ecu[E_MU_OBS]) * (1.0 - math.exp(-dt / vc[VC_MU_TAU]))
    unow[0] = df_base + act[L.A_OVERLAY]
    unow[1] = act[L.A_REAR]
    unow[2] = act[L.A_MZ]  # the ECU knows its yaw-moment command, not what the tires give
    unow[3] = ecu[E_AX]
    ecu[E_AY_INNOV_RAW] = ekf_step_row(
        xh, P, ecu[E_UPREV : E_UPREV + 4], unow, ecu[E_AY], ecu[E_R], ecu[E_MU_OBS], pn, qd, rd,
        dt, A, Pp, T,
    )
    ecu[E_AY_INNOV] += (ecu[E_AY_INNOV_RAW] - ecu[E_AY_INNOV]) * (1.0 - math.exp(-dt / INNOVATION_TAU_S))
    for j in range(4):
        ecu[E_UPREV + j] = unow[j]
    _true_envelope(x, act, out, df_base, p, mu_next, env)


@jit(inline="always")
def estimated_envelope_row(
    beta: float, r: float, vx: float, df: float, dr: float, mu: float, axm: float, aym: float,
    mz: float, pn: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float]:
    """The envelope as the ECU sees it: the observed state (beta, r, v_x), the applied steer
    angles, the given friction, the nominal vehicle ``pn``, the measured a_x (axle loads and
    longitudinal forces from m a_x,m) and, two-track, the measured a_y (wheel loads) and the
    yaw moment ``mz`` (each wheel's share of its force difference). Returns
    :func:`~fourws_gym.physics.envelope.envelope_row`'s tuple."""
    fzf, fzr = axle_loads_row(pn, axm)
    fxf, fxr = longitudinal_split(pn, pn[L.P_M] * axm)
    capf, capr = axle_capacities_row(pn, fzf, fzr, fxf, fxr, aym, mz, math.cos(df), math.cos(dr), mu)
    return envelope_row(beta, r, vx, df, dr, mu, capf, capr, pn[L.P_CF], pn[L.P_CR], pn[L.P_A], pn[L.P_B])


# ---- the vehicle's columns of the info row (spec.INFO_NAMES) -------------------------------
_I = {name: j for j, name in enumerate(INFO_NAMES)}
(
    I_BETA, I_R, I_VX, I_BETA_HAT, I_R_HAT, I_VX_HAT, I_DF, I_DR, I_MU_OBS, I_INSIDE, I_MARGIN,
    I_MARGIN_FWS, I_FYF, I_FYR, I_FZF, I_FZR, I_AY, I_AX, I_OV, I_MZ, I_ALPHA_F, I_ALPHA_R, I_AFS,
    I_ARS, I_RMAX, I_X, I_Y, I_PSI, I_AY_M, I_R_M, I_AX_M, I_UF_HAT, I_UR_HAT, I_UY_HAT,
    I_MARGIN_HAT, I_BETA_OBS, I_R_OBS, I_VX_OBS, I_AY_INNOV_RAW, I_AY_INNOV, I_MZ_ACT,
) = (
    _I[n] for n in (
        "beta", "yaw_rate", "vx", "beta_hat", "yaw_rate_hat", "vx_hat", "delta_f", "delta_r",
        "mu_observed", "inside_envelope", "envelope_margin", "envelope_margin_fws", "Fyf", "Fyr",
        "Fzf", "Fzr", "ay", "ax", "front_overlay", "yaw_moment", "alpha_f", "alpha_r",
        "alpha_f_sat", "alpha_r_sat", "yaw_rate_max", "x", "y", "psi", "ay_measured",
        "yaw_rate_measured", "ax_measured", "front_utilization_hat", "rear_utilization_hat",
        "yaw_utilization_hat", "envelope_margin_hat", "beta_observed", "yaw_rate_observed",
        "vx_observed", "ay_innovation_raw", "ay_innovation", "yaw_moment_actuator",
    )
)


@jit(inline="always")
def observed_state(
    x: np.ndarray, out: np.ndarray, xh: np.ndarray, pn: np.ndarray, true_state: bool
) -> tuple[float, float, float]:
    """(beta, r, v_x) the ECU works with: the EKF estimate, or (``true_state``, an ablation)
    the plant's true state."""
    if true_state:
        return out[L.O_BETA], x[L.X_R], max(x[L.X_VX], pn[L.P_VMIN])
    return xh[0], xh[1], xh[2]


@jit(inline="always")
def vehicle_info_row(
    x: np.ndarray, act: np.ndarray, xh: np.ndarray, ecu: np.ndarray, out: np.ndarray,
    env: np.ndarray, df_base: float, pn: np.ndarray, true_state: bool, info: np.ndarray,
) -> tuple[float, float, float]:
    """The vehicle's columns of the info row: true state, estimate, applied steer, forces and
    loads, measurements, the true envelope and the ECU's estimated envelope (of the observed
    state, nominal vehicle ``pn``, given friction). The task fills its own columns (r_ref,
    time, cost, the driver's steer). Returns the observed (beta, r, v_x)."""
    b_o, r_o, v_o = observed_state(x, out, xh, pn, true_state)
    df = df_base + act[L.A_OVERLAY]
    dr = act[L.A_REAR]
    e = estimated_envelope_row(b_o, r_o, v_o, df, dr, ecu[E_MU_OBS], ecu[E_AX], ecu[E_AY], act[L.A_MZ], pn)
    info[I_BETA] = out[L.O_BETA]
    info[I_R] = x[L.X_R]
    info[I_VX] = x[L.X_VX]
    info[I_BETA_HAT] = xh[0]
    info[I_R_HAT] = xh[1]
    info[I_VX_HAT] = xh[2]
    info[I_DF] = df
    info[I_DR] = dr
    info[I_MU_OBS] = ecu[E_MU_OBS]
    info[I_INSIDE] = 1.0 if env[V_MARGIN] >= 0.0 else 0.0
    info[I_MARGIN] = env[V_MARGIN]
    info[I_MARGIN_FWS] = env[V_MARGIN_FWS]
    info[I_FYF] = out[L.O_FYF]
    info[I_FYR] = out[L.O_FYR]
    info[I_FZF] = out[L.O_FZF]
    info[I_FZR] = out[L.O_FZR]
    info[I_AY] = out[L.O_AY]
    info[I_AX] = out[L.O_AX]
    info[I_OV] = act[L.A_OVERLAY]
    info[I_MZ] = out[L.O_MZ]  # the moment the tires deliver (two-track: M_D, not bounded by the actuator)
    info[I_MZ_ACT] = act[L.A_MZ]  # the actuator's output, what the ECU commands and knows
    info[I_ALPHA_F] = out[L.O_ALPHA_F]
    info[I_ALPHA_R] = out[L.O_ALPHA_R]
    info[I_AFS] = env[V_AFS]
    info[I_ARS] = env[V_ARS]
    info[I_RMAX] = env[V_RMAX]
    info[I_X] = x[L.X_X]
    info[I_Y] = x[L.X_Y]
    info[I_PSI] = x[L.X_PSI]
    info[I_AY_M] = ecu[E_AY]
    info[I_R_M] = ecu[E_R]
    info[I_AX_M] = ecu[E_AX]
    info[I_UF_HAT] = e[0]
    info[I_UR_HAT] = e[1]
    info[I_UY_HAT] = e[2]
    info[I_MARGIN_HAT] = e[3]
    info[I_BETA_OBS] = b_o
    info[I_R_OBS] = r_o
    info[I_VX_OBS] = v_o
    info[I_AY_INNOV_RAW] = ecu[E_AY_INNOV_RAW]
    info[I_AY_INNOV] = ecu[E_AY_INNOV]
    return b_o, r_o, v_o
