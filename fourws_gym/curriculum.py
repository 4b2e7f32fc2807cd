"""The training curriculum of FourWS-v0 (``scenario="random"``) and its sampler.

:class:`Curriculum` is the distribution; :func:`sample_scenario` draws one episode's
maneuver (a scenario row, layout ``S_*`` of :mod:`fourws_gym.maneuvers`) from counter-based
random numbers of (key, episode), inside the kernels, so that sub-env i of a vector env and a
single env seeded the same draw the same episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fourws_gym import maneuvers as M
from fourws_gym.config import check_range
from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import GRAVITY, understeer_gradient_row
from fourws_gym.physics.rng import EPISODE_DRAW, hash_uniform

__all__ = ["Curriculum", "sample_scenario"]


# ---- curriculum row (Curriculum.to_array) ---------------------------------------------------
CU_V_MIN = 0
CU_V_MAX = 1
CU_MU_MIN = 2
CU_MU_MAX = 3
CU_P_JUMP = 4
CU_P_ACCEL = 5
CU_DURATION = 6
CU_RAND_MASS = 7
CU_RAND_IZ = 8
CU_RAND_CG = 9
CU_RAND_C = 10
CU_RANDOMIZE = 11  # 1: perturb the plant
CU_P_COAST = 12
CU_DROP_SHARE = 13
CU_LEVEL_MIN = 14
CU_LEVEL_MAX = 15
CU_LEVEL_SKEW = 16
CU_PROFILE = 17  # 6 cumulative shares: the draw's thresholds between the 7 profile kinds
NCU = 23

PROFILES = ("straight", "fast_ramp", "slow_ramp", "sine", "sine_with_dwell", "single_sine", "multisine")
DEFAULT_PROFILE_SHARES = (0.05, 0.2, 0.1, 0.15, 0.15, 0.15, 0.2)


@dataclass(frozen=True)
class Curriculum:
    """Distribution of the random training scenarios (``scenario="random"``).

    Driver input (shares ``profile_shares``, by default): 5 % straight, 20 % ramp-steps at
    200-500 deg/s, 10 % slow ramps at 10-50 deg/s, 15 % sines 0.2-1.5 Hz, 15 % sine-with-dwell
    0.5-0.9 Hz (dwell 0.25-0.75 s), 15 % one-period sines 0.3-1.0 Hz (lane-change-like), 20 %
    smooth multisines (4 components 0.1-1.5 Hz); amplitude ``lo + (hi - lo) u^skew`` (u
    uniform; ``steer_level`` = (lo, hi), ``steer_level_skew``; default 0.2 + 4.3 u^2) x the
    steering-wheel angle whose linear steady state reaches mu g: by default median 1.3x, up to 4.5x (FMVSS 126's largest
    amplitude at 80 km/h is about 4.2x), so most episodes push past the grip limit; capped at
    540 deg at the wheel and at the steering wheel's end stop (``steering_ratio x
    road_wheel_angle_max``; a multisine's four components, each up to half that amplitude, may
    add up to more: the driver's steer stops at the end stop); random sign, start
    0.3-1.3 s. Speed uniform in ``speed_kmh``; with ``accel_probability`` an acceleration
    window of 1-3 s at -3..2 m/s^2; with ``coast_probability`` (and no acceleration window)
    the driver releases the throttle when the steering starts and coasts, as FMVSS 126 and
    the NHTSA fishhook are driven. Friction uniform in ``mu``; with ``mu_jump_probability``
    a jump at a uniform time: with ``mu_drop_share`` a drop to a value uniform between the
    lowest friction and the current one (a wet or icy patch: the case a stability control
    is for), else a rise to a value uniform above it. Plant randomization (when enabled):
    mass and yaw inertia x (1 +- ``randomize_mass`` / ``randomize_inertia``), CoG shifted by
    +- ``randomize_cg`` m along the wheelbase, each axle's cornering stiffness x
    (1 +- ``randomize_stiffness``), all uniform; the EKF and the observation keep the
    nominal parameters.

    :param speed_kmh: (low, high) speed [km/h]
    :param mu: (low, high) friction coefficient [-]
    :param mu_jump_probability: chance of a mid-episode friction jump [-]
    :param mu_drop_share: share of the jumps that are drops [-]
    :param accel_probability: chance of an acceleration window [-]
    :param coast_probability: chance that the throttle is released at the start of steering
        [-]
    :param episode_duration: episode length [s]
    :param steer_level: (low, high) steering amplitude in multiples of the linear steer for
        mu g [-]
    :param steer_level_skew: exponent of the amplitude draw (1: uniform; > 1: more small
        amplitudes) [-]
    :param profile_shares: the shares of the seven driver-input kinds, in the order of
        :data:`PROFILES` (straight, fast ramp-step, slow ramp, sine, sine with dwell, one-period
        sine, multisine); each in [0, 1], summing to 1 (within 1e-9)
    :param randomize_mass: relative half-range of the mass [-]
    :param randomize_inertia: relative half-range of the yaw inertia [-]
    :param randomize_cg: CoG shift half-range [m]
    :param randomize_stiffness: relative half-range of each cornering stiffness [-]
    """

    speed_kmh: tuple[float, float] = (30.0, 130.0)
    mu: tuple[float, float] = (0.3, 1.0)
    mu_jump_probability: float = 0.3
    mu_drop_share: float = 0.75
    accel_probability: float = 0.2
    coast_probability: float = 0.25
    episode_duration: float = 6.0
    randomize_mass: float = 0.15
    randomize_inertia: float = 0.15
    randomize_cg: float = 0.1
    randomize_stiffness: float = 0.2
    steer_level: tuple[float, float] = (0.2, 4.5)
    steer_level_skew: float = 2.0
    profile_shares: tuple[float, ...] = DEFAULT_PROFILE_SHARES

    def __post_init__(self) -> None:
        shares = self.profile_shares
        if not isinstance(shares, tuple | list) or len(shares) != len(PROFILES):
            raise ValueError(
                f"profile_shares={shares!r} must list {len(PROFILES)} shares, one per driver-input kind {PROFILES}"
            )
        for name, share in zip(PROFILES, shares):
            check_range(f"profile_shares[{name}]", share, 0.0, 1.0)
        if abs(math.fsum(shares) - 1.0) > 1.0e-9:
            raise ValueError(f"profile_shares={tuple(shares)!r} must sum to 1 (they sum to {math.fsum(shares)!r})")
        object.__setattr__(self, "profile_shares", tuple(float(x) for x in shares))
        for name, (lo, hi), low, high in (
            ("speed_kmh", self.speed_kmh, 20.0, 200.0), ("mu", self.mu, 0.1, 1.5),
            ("steer_level", self.steer_level, 0.0, 10.0),
        ):
            check_range(f"{name}[0]", lo, low, high)
            check_range(f"{name}[1]", hi, low, high)
            if hi < lo:
                raise ValueError(f"{name}=({lo!r}, {hi!r}) must be (low, high) with low <= high")
        check_range("mu_jump_probability", self.mu_jump_probability, 0.0, 1.0)
        check_range("mu_drop_share", self.mu_drop_share, 0.0, 1.0)
        check_range("accel_probability", self.accel_probability, 0.0, 1.0)
        check_range("coast_probability", self.coast_probability, 0.0, 1.0)
        check_range("episode_duration", self.episode_duration, 2.5, 600.0)
        check_range("randomize_mass", self.randomize_mass, 0.0, 0.5)
        check_range("randomize_inertia", self.randomize_inertia, 0.0, 0.5)
        check_range("randomize_cg", self.randomize_cg, 0.0, 0.5)
        check_range("randomize_stiffness", self.randomize_stiffness, 0.0, 0.5)
        check_range("steer_level_skew", self.steer_level_skew, 0.1, 10.0)

    def to_array(self, randomize_vehicle: bool) -> np.ndarray:
        """The row :func:`sample_scenario` reads (layout ``CU_*``)."""
        c = np.zeros(NCU)
        c[CU_V_MIN] = self.speed_kmh[0] / 3.6
        c[CU_V_MAX] = self.speed_kmh[1] / 3.6
        c[CU_MU_MIN] = self.mu[0]
        c[CU_MU_MAX] = self.mu[1]
        c[CU_P_JUMP] = self.mu_jump_probability
        c[CU_P_ACCEL] = self.accel_probability
        c[CU_DURATION] = self.episode_duration
        c[CU_RAND_MASS] = self.randomize_mass
        c[CU_RAND_IZ] = self.randomize_inertia
        c[CU_RAND_CG] = self.randomize_cg
        c[CU_RAND_C] = self.randomize_stiffness
        c[CU_RANDOMIZE] = 1.0 if randomize_vehicle else 0.0
        c[CU_P_COAST] = self.coast_probability
        c[CU_DROP_SHARE] = self.mu_drop_share
        c[CU_LEVEL_MIN] = self.steer_level[0]
        c[CU_LEVEL_MAX] = self.steer_level[1]
        c[CU_LEVEL_SKEW] = self.steer_level_skew
        acc = 0.0
        for j, share in enumerate(self.profile_shares[:-1]):  # the default gives 0.05, 0.25, ..., 0.8 exactly
            acc += float(share)
            c[CU_PROFILE + j] = acc
        return c


@jit(inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@jit
def sample_scenario(key: np.int64, ep: np.int64, cu: np.ndarray, pn: np.ndarray, s: np.ndarray) -> None:
    """Draw episode ``ep`` of the env seeded ``key`` from the curriculum row ``cu`` into the
    scenario row ``s`` (distribution documented on :class:`Curriculum`; ``pn`` is the
    nominal vehicle, which scales the steering amplitude): :func:`_draw_scenario`, then the
    steering amplitude held at the steering wheel's end stop (:func:`_cap_steering`)."""
    _draw_scenario(key, ep, cu, pn, s)
    _cap_steering(s, pn)


@jit
def _cap_steering(s: np.ndarray, pn: np.ndarray) -> None:
    """Hold the drawn steering amplitude's magnitude at 540 deg and the steering wheel's end
    stop (steering_ratio x road_wheel_angle_max), the multisine's components scaled with it.
    Above the critical speed of an oversteering car 1 + K v^2 < 0 (no steady state): the steer
    for mu g has the wrong sign and min(level x it, 540 deg) no bound on its magnitude, which
    this cap gives. (Kept apart from the draw, which the cap never touches on the default cars,
    so that their draws keep every bit: with ``FOURWS_FASTMATH=1`` the kernels' fast-math
    reassociates a changed expression.)"""
    amp = s[M.S_AMP]
    stop = min(M.steering_wheel_stop(pn), math.radians(540.0))
    if abs(amp) <= stop:
        return
    scale = stop / abs(amp)
    s[M.S_AMP] = amp * scale
    for k in range(M.N_MULTISINE):
        s[M.S_MS_A + k] *= scale


@jit
def _draw_scenario(key: np.int64, ep: np.int64, cu: np.ndarray, pn: np.ndarray, s: np.ndarray) -> None:
    """The draw of :func:`sample_scenario` before the end-stop cap."""
    for j in range(s.shape[0]):
        s[j] = 0.0

    def u(k: int) -> float:
        return hash_uniform(key, ep, EPISODE_DRAW, k)

    dur = cu[CU_DURATION]
    s[M.S_DURATION] = dur
    v0 = cu[CU_V_MIN] + (cu[CU_V_MAX] - cu[CU_V_MIN]) * u(1)
    s[M.S_V0] = v0
    mu0 = cu[CU_MU_MIN] + (cu[CU_MU_MAX] - cu[CU_MU_MIN]) * u(2)
    s[M.S_MU0] = mu0
    s[M.S_MU1] = mu0
    s[M.S_MU_T] = M.NO_JUMP
    s[M.S_COAST] = M.NO_JUMP
    if u(3) < cu[CU_P_JUMP]:
        s[M.S_MU_T] = 1.0 + (dur - 2.0) * u(4)
        if u(36) < cu[CU_DROP_SHARE]:  # a drop (the dangerous kind): uniform below mu0
            s[M.S_MU1] = cu[CU_MU_MIN] + (mu0 - cu[CU_MU_MIN]) * u(5)
        else:
            s[M.S_MU1] = mu0 + (cu[CU_MU_MAX] - mu0) * u(5)
    if u(6) < cu[CU_P_ACCEL]:
        t0 = 0.5 + 2.0 * u(8)
        ta = 1.0 + 2.0 * u(9)
        ax = -3.0 + 5.0 * u(7)
        vend = _clip(v0 + ax * ta, 0.8 * cu[CU_V_MIN], cu[CU_V_MAX])
        s[M.S_AX] = (vend - v0) / ta
        s[M.S_AX_T0] = t0
        s[M.S_AX_T1] = t0 + ta
    # steering amplitude relative to the linear steady-state steer that reaches mu g
    ll = pn[L.P_A] + pn[L.P_B]
    kus = understeer_gradient_row(pn)
    d_lim = ll * (1.0 + kus * v0 * v0) * mu0 * GRAVITY / (v0 * v0)
    sw_lim = pn[L.P_RATIO] * d_lim
    uu = u(10)
    # default skew 2 on (0.2, 4.5): median 1.3, up to 4.5 (FMVSS 126's largest is ~4.2)
    level = cu[CU_LEVEL_MIN] + (cu[CU_LEVEL_MAX] - cu[CU_LEVEL_MIN]) * uu ** cu[CU_LEVEL_SKEW]
    sign = 1.0 if u(11) < 0.5 else -1.0
    amp = sign * min(level * sw_lim, math.radians(540.0))
    t_start = 0.3 + 1.0 * u(14)
    s[M.S_T0] = t_start
    if s[M.S_AX_T1] == 0.0 and u(35) < cu[CU_P_COAST]:
        s[M.S_COAST] = t_start
    s[M.S_AMP] = amp
    c = u(0)
    if c < cu[CU_PROFILE]:
        s[M.S_KIND] = M.K_CONST
        s[M.S_AMP] = 0.0
    elif c < cu[CU_PROFILE + 1]:
        s[M.S_KIND] = M.K_RAMP_STEP
        s[M.S_RATE] = math.radians(200.0 + 300.0 * u(12))
    elif c < cu[CU_PROFILE + 2]:
        s[M.S_KIND] = M.K_RAMP_STEP
        s[M.S_RATE] = math.radians(10.0 + 40.0 * u(12))
    elif c < cu[CU_PROFILE + 3]:
        s[M.S_KIND] = M.K_SINE
        s[M.S_FREQ] = 0.2 + 1.3 * u(13)
    elif c < cu[CU_PROFILE + 4]:
        s[M.S_KIND] = M.K_SWD
        s[M.S_FREQ] = 0.5 + 0.4 * u(13)
        s[M.S_DWELL] = 0.5 * u(15) + 0.25
    elif c < cu[CU_PROFILE + 5]:
        s[M.S_KIND] = M.K_SINGLE_SINE
        s[M.S_FREQ] = 0.3 + 0.7 * u(13)
    else:
        s[M.S_KIND] = M.K_MULTISINE
        for k in range(M.N_MULTISINE):
            s[M.S_MS_A + k] = amp * 0.5 * u(16 + k)
            s[M.S_MS_F + k] = 0.1 + 1.4 * u(20 + k)
            s[M.S_MS_P + k] = 2.0 * math.pi * u(24 + k)
    s[M.S_RAND_M] = 1.0
    s[M.S_RAND_IZ] = 1.0
    s[M.S_RAND_A] = 0.0
    s[M.S_RAND_CF] = 1.0
    s[M.S_RAND_CR] = 1.0
    if cu[CU_RANDOMIZE] > 0.5:
        s[M.S_RAND_M] = 1.0 + cu[CU_RAND_MASS] * (2.0 * u(30) - 1.0)
        s[M.S_RAND_IZ] = 1.0 + cu[CU_RAND_IZ] * (2.0 * u(31) - 1.0)
        s[M.S_RAND_A] = cu[CU_RAND_CG] * (2.0 * u(32) - 1.0)
        s[M.S_RAND_CF] = 1.0 + cu[CU_RAND_C] * (2.0 * u(33) - 1.0)
        s[M.S_RAND_CR] = 1.0 + cu[CU_RAND_C] * (2.0 * u(34) - 1.0)
