"""Batched evaluation of policies on FourWS-v0: rollouts through the native vector env and
the per-episode metrics used by the benchmark, the training callbacks and the gain tuning.

Each sub-env of the vector env runs exactly one episode (its first); the rollout stops when
all have ended. Metrics are computed per sub-env from the recorded info arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from fourws_gym.envs.vector_env import FourWSVectorEnv

__all__ = [
    "RECORD_KEYS",
    "EpisodeMetrics",
    "Rollout",
    "episode_metrics",
    "evaluate_policy",
    "fmvss126_criteria",
    "rollout",
]

RECORD_KEYS = (
    "t", "beta", "yaw_rate", "yaw_rate_ref", "yaw_rate_ref_linear", "beta_hat", "yaw_rate_hat",
    "vx", "delta_f", "delta_f_driver", "delta_r", "front_overlay", "yaw_moment", "Fyf", "Fyr",
    "cost", "envelope_margin", "envelope_margin_fws", "mu", "y", "x", "psi", "ay",
    "steering_wheel", "alpha_f", "alpha_r", "alpha_f_sat", "alpha_r_sat", "yaw_rate_max",
)


@dataclass
class Rollout:
    """Recorded histories: ``data[key]`` is (T, N); ``length[i]`` the steps of sub-env i
    (rows 0..length[i] are valid, row 0 is the reset state); ``reward`` (T, N) (row 0 zero);
    ``terminated`` (N,) whether it ended by termination (spin-out / stall)."""

    data: dict[str, np.ndarray]
    reward: np.ndarray
    length: np.ndarray
    terminated: np.ndarray
    dt: float

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """Histories of sub-env i, trimmed to its episode."""
        n = int(self.length[i]) + 1
        out = {k: v[:n, i] for k, v in self.data.items()}
        out["reward"] = self.reward[:n, i]
        return out


def rollout(
    policy: Any, env: VectorEnv, seed: int | Sequence[int] = 0, max_steps: int = 100_000
) -> Rollout:
    """Run one episode in every sub-env of ``env`` with ``policy`` (SB3 ``predict``).

    :param policy: deterministic policy with ``predict(obs, state, episode_start, deterministic)``
    :param env: a FourWS-v0 vector env in NEXT_STEP autoreset mode, wrapped or not (its
        sub-envs may hold different scenarios)
    :param seed: an int s (sub-env i is seeded s + i) or one seed per sub-env
    :param max_steps: safety bound on the rollout length
    """
    mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"rollout needs a NEXT_STEP autoreset env (the ended step's info is recorded), got {mode!r}")
    obs, info = env.reset(seed=seed)  # type: ignore[arg-type]
    n = env.num_envs
    rows: dict[str, list[np.ndarray]] = {k: [np.asarray(info[k], dtype=float).copy()] for k in RECORD_KEYS}
    rewards = [np.zeros(n)]
    done = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=np.int64)
    term_flag = np.zeros(n, dtype=bool)
    state = None
    starts = np.ones(n, dtype=bool)
    for k in range(1, max_steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
        starts = np.zeros(n, dtype=bool)
        obs, rew, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        for key in RECORD_KEYS:
            rows[key].append(np.asarray(info[key], dtype=float).copy())
        rewards.append(np.where(done, 0.0, rew))
        ended = (terminated | truncated) & ~done
        length[ended] = k
        term_flag[ended] = terminated[ended]
        done |= ended
        if done.all():
            break
    else:
        length[~done] = max_steps
    data = {k: np.stack(v) for k, v in rows.items()}
    dt = float(np.max(data["t"][1])) if len(data["t"]) > 1 else 0.01
    return Rollout(data, np.stack(rewards), length, term_flag, dt)


@dataclass(frozen=True)
class EpisodeMetrics:
    """Metrics of one episode (SI units unless the name says otherwise).

    :param time_outside: share of steps with the true state outside S_c [-]
    :param max_abs_beta_deg: max |beta| [deg]
    :param yaw_rmse: RMS of r - r_ref [rad/s]
    :param steady_state_yaw_error: (mean r - mean r_ref) / |mean r_ref| over the last second,
        NaN where |mean r_ref| < 0.02 rad/s (no steady yaw demand) [-]
    :param peak_rear_fy: max |F_yr| [N]
    :param rear_steer_activity: mean |d delta_r / dt| [rad/s]
    :param spin_out: ended by |beta| beyond the spin limit (or a stall)
    :param mean_reward: mean per-step reward
    :param max_distance_from_origin: max of the normalized phase-plane distance
        sqrt((beta / alpha_r,sat)^2 + (r / r_max)^2) [-]
    :param final_distance_from_origin: the same at the end of the episode [-]
    :param yaw_drift_deg_s: mean |r| over the last half of the episode [deg/s] (straight road)
    """

    time_outside: float
    max_abs_beta_deg: float
    yaw_rmse: float
    steady_state_yaw_error: float
    peak_rear_fy: float
    rear_steer_activity: float
    spin_out: bool
    mean_reward: float
    max_distance_from_origin: float
    final_distance_from_origin: float
    yaw_drift_deg_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def episode_metrics(ep: dict[str, np.ndarray], terminated: bool, dt: float) -> EpisodeMetrics:
    """Metrics of one trimmed episode (``Rollout.episode``)."""
    r, rref = ep["yaw_rate"][1:], ep["yaw_rate_ref"][1:]
    n_last = max(1, min(len(r), int(round(1.0 / dt))))
    mean_ref = float(np.mean(rref[-n_last:])) if len(rref) else 0.0
    sse = (
        (float(np.mean(r[-n_last:])) - mean_ref) / abs(mean_ref) if abs(mean_ref) >= 0.02 else math.nan
    )
    dist = np.sqrt((ep["beta"] / ep["alpha_r_sat"]) ** 2 + (ep["yaw_rate"] / ep["yaw_rate_max"]) ** 2)
    half = max(1, len(r) // 2)
    return EpisodeMetrics(
        time_outside=float(np.mean(ep["cost"][1:])) if len(r) else 0.0,
        max_abs_beta_deg=float(np.degrees(np.max(np.abs(ep["beta"])))),
        yaw_rmse=float(np.sqrt(np.mean((r - rref) ** 2))) if len(r) else 0.0,
        steady_state_yaw_error=sse,
        peak_rear_fy=float(np.max(np.abs(ep["Fyr"]))),
        rear_steer_activity=float(np.mean(np.abs(np.diff(ep["delta_r"])) / dt)) if len(r) else 0.0,
        spin_out=bool(terminated),
        mean_reward=float(np.mean(ep["reward"][1:])) if len(r) else 0.0,
        max_distance_from_origin=float(np.max(dist)),
        final_distance_from_origin=float(dist[-1]),
        yaw_drift_deg_s=float(np.degrees(np.mean(np.abs(r[-half:])))) if len(r) else 0.0,
    )


def fmvss126_criteria(
    ep: dict[str, np.ndarray], t_start: float, freq_hz: float = 0.7, dwell_s: float = 0.5,
    terminated: bool = False,
) -> dict[str, Any]:
    """FMVSS 126 sine-with-dwell pass criteria of one episode.

    Completion of steer (COS) at t_start + 1/f + dwell. The yaw rate 1.00 s and 1.75 s after
    COS must not exceed 35 % and 20 % of the first peak of yaw rate after the steering wheel
    changes sign (the second lobe); the lateral displacement of the CoG 1.07 s after the
    beginning of steer (BOS) must be at least 1.83 m (vehicles up to 3 500 kg GVWR). A spin-out
    fails. Displacement is measured along the initial heading (global y).

    :return: dict with ``ratio_1_00``, ``ratio_1_75``, ``lateral_displacement_m`` and
        ``pass`` (bool), plus the limits
    """
    t = ep["t"]
    r = ep["yaw_rate"]
    cos_t = t_start + 1.0 / freq_hz + dwell_s
    t_sign = t_start + 0.5 / freq_hz  # the steering wheel changes sign half a period in
    lobe = (t >= t_sign) & (t <= cos_t + 0.5)
    if terminated or not lobe.any() or t[-1] < cos_t + 1.75:
        return {
            "ratio_1_00": math.nan, "ratio_1_75": math.nan, "lateral_displacement_m": math.nan,
            "pass": False, "limits": {"ratio_1_00": 0.35, "ratio_1_75": 0.20, "lateral_m": 1.83},
        }
    # second lobe: the steer is negative there (first lobe positive), so the peak is the min
    k_peak = np.argmax(np.where(lobe, -r, -np.inf))
    peak = r[k_peak]

    def at(time: float) -> float:
        return float(np.interp(time, t, r))

    ratio1 = at(cos_t + 1.0) / peak if peak != 0 else math.inf
    ratio2 = at(cos_t + 1.75) / peak if peak != 0 else math.inf
    lat = float(np.interp(t_start + 1.07, t, ep["y"]))
    ok = ratio1 <= 0.35 and ratio2 <= 0.20 and lat >= 1.83
    return {
        "ratio_1_00": float(ratio1), "ratio_1_75": float(ratio2), "lateral_displacement_m": lat,
        "pass": bool(ok), "limits": {"ratio_1_00": 0.35, "ratio_1_75": 0.20, "lateral_m": 1.83},
    }


def evaluate_policy(
    policy: Any,
    scenarios: Sequence[str],
    vehicle: str = "sedan",
    actuators: str = "front_rear",
    seeds: Sequence[int] = (0, 1, 2),
    **env_kwargs: Any,
) -> dict[str, list[EpisodeMetrics]]:
    """Metrics of ``policy`` on each named scenario and noise seed, in one batched rollout.

    :return: scenario name -> list of metrics (one per seed)
    """
    names = [s for s in scenarios for _ in seeds]
    keys = [int(sd) for _ in scenarios for sd in seeds]
    env = FourWSVectorEnv(len(names), vehicle=vehicle, scenario=names, actuators=actuators, **env_kwargs)
    roll = rollout(policy, env, seed=keys)
    out: dict[str, list[EpisodeMetrics]] = {s: [] for s in scenarios}
    for i, name in enumerate(names):
        out[name].append(episode_metrics(roll.episode(i), bool(roll.terminated[i]), roll.dt))
    return out
