"""Batched evaluation of policies on FourWS-v0: rollouts through the native vector env and
the per-episode metrics used by the benchmark, the training callbacks and the gain tuning.

Each sub-env of the vector env runs exactly one episode (its first); the rollout stops when
all have ended. Metrics are computed per sub-env from the recorded info arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from fourws_gym import maneuvers as M
from fourws_gym.envs.vector_env import FourWSVectorEnv

__all__ = [
    "RECORD_KEYS",
    "EpisodeMetrics",
    "Rollout",
    "ScenarioResult",
    "aggregate",
    "episode_metrics",
    "evaluate",
    "evaluate_fmvss126_series",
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

    :param time_outside: share of the maneuver's full duration with the true state outside
        S_c [-]; a run that spun out counts the rest of the maneuver as outside
    :param max_abs_beta_deg: max |beta| [deg]
    :param yaw_rmse: RMS of r - r_ref [rad/s]
    :param steady_state_yaw_error: (mean r - mean r_ref) / |mean r_ref| over the last second,
        NaN where |mean r_ref| < 0.02 rad/s (no steady yaw demand) [-]
    :param peak_rear_fy: max |F_yr| [N]
    :param rear_steer_activity: mean |d delta_r / dt| [rad/s]
    :param spin_out: ended by |beta| beyond the spin limit (or a stall)
    :param steps: control steps driven; :param duration_steps: the maneuver's full length in
        steps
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
    steps: int = 0
    duration_steps: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def episode_metrics(
    ep: dict[str, np.ndarray], terminated: bool, dt: float, duration_steps: int | None = None
) -> EpisodeMetrics:
    """Metrics of one trimmed episode (``Rollout.episode``).

    :param duration_steps: the maneuver's length in control steps (default: the steps driven);
        the time outside S_c is a share of it, the steps a spun-out run did not drive counting
        as outside
    """
    r, rref = ep["yaw_rate"][1:], ep["yaw_rate_ref"][1:]
    n_last = max(1, min(len(r), int(round(1.0 / dt))))
    mean_ref = float(np.mean(rref[-n_last:])) if len(rref) else 0.0
    sse = (
        (float(np.mean(r[-n_last:])) - mean_ref) / abs(mean_ref) if abs(mean_ref) >= 0.02 else math.nan
    )
    dist = np.sqrt((ep["beta"] / ep["alpha_r_sat"]) ** 2 + (ep["yaw_rate"] / ep["yaw_rate_max"]) ** 2)
    half = max(1, len(r) // 2)
    full = max(len(r), int(duration_steps) if duration_steps else len(r), 1)
    outside = float(np.sum(ep["cost"][1:])) + (full - len(r) if terminated else 0)
    return EpisodeMetrics(
        time_outside=outside / full,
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
        steps=len(r),
        duration_steps=full,
    )


# per-scenario aggregation: a metric and over which runs it is averaged
ALL_RUNS = ("time_outside", "max_abs_beta_deg")
NON_SPUN_RUNS = ("yaw_rmse", "steady_state_yaw_error", "peak_rear_fy", "rear_steer_activity", "mean_reward",
                 "yaw_drift_deg_s")


def aggregate(per_seed: Sequence[EpisodeMetrics]) -> dict[str, Any]:
    """The metrics of one scenario over its noise seeds, honestly: ``time_outside`` and
    ``max_abs_beta_deg`` are means over every run (a spun-out run counts its remaining time
    as outside); the tracking metrics are means over the runs that did not spin out (``None``
    if all did) and the steady-state yaw error over those with a steady yaw demand; ``n``,
    ``n_spun`` and ``n_steady`` say over how many runs; ``worst_*`` are the extremes.

    :param per_seed: one :class:`EpisodeMetrics` per noise seed
    """
    runs = list(per_seed)
    if not runs:
        raise ValueError("aggregate: no runs")
    ok = [m for m in runs if not m.spin_out]
    out: dict[str, Any] = {"n": len(runs), "n_spun": len(runs) - len(ok), "spin_out": len(ok) < len(runs)}
    for key in ALL_RUNS:
        vals = [getattr(m, key) for m in runs]
        out[key] = float(np.mean(vals))
        out["worst_" + key] = float(np.max(vals))
    for key in NON_SPUN_RUNS:
        vals = [getattr(m, key) for m in ok if math.isfinite(getattr(m, key))]
        out[key] = float(np.mean(vals)) if vals else None
        if key == "steady_state_yaw_error":
            out["n_steady"] = len(vals)
    return out


def fmvss126_criteria(
    ep: dict[str, np.ndarray], t_start: float, freq_hz: float = 0.7, dwell_s: float = 0.5,
    terminated: bool = False, direction: float = 1.0, responsiveness: bool = True,
) -> dict[str, Any]:
    """FMVSS 126 sine-with-dwell pass criteria of one episode (49 CFR 571.126 S5.2).

    Completion of steer (COS) at t_start + 1/f + dwell. Lateral stability: the yaw rate 1.00 s
    and 1.75 s after COS must not exceed 35 % and 20 % of the first peak of yaw rate after the
    steering wheel changes sign (the second lobe). Responsiveness (runs at 5 A and above,
    ``responsiveness``): the lateral displacement of the CoG 1.07 s after the beginning of
    steer (BOS) must be at least 1.83 m (vehicles up to 3 500 kg GVWR). A spin-out fails.
    Displacement is measured along the initial heading (global y).

    :param direction: +1 when the first steering lobe is to the left, -1 to the right
    :param responsiveness: apply the lateral-displacement criterion
    :return: dict with ``ratio_1_00``, ``ratio_1_75``, ``lateral_displacement_m``,
        ``stability_pass``, ``pass`` (bool), plus the limits
    """
    t = ep["t"]
    r = direction * ep["yaw_rate"]
    cos_t = t_start + 1.0 / freq_hz + dwell_s
    t_sign = t_start + 0.5 / freq_hz  # the steering wheel changes sign half a period in
    lobe = (t >= t_sign) & (t <= cos_t + 0.5)
    if terminated or not lobe.any() or t[-1] < cos_t + 1.75:
        return {
            "ratio_1_00": math.nan, "ratio_1_75": math.nan, "lateral_displacement_m": math.nan,
            "stability_pass": False, "pass": False,
            "limits": {"ratio_1_00": 0.35, "ratio_1_75": 0.20, "lateral_m": 1.83},
        }
    # second lobe: the steer is negative there (first lobe positive), so the peak is the min
    k_peak = np.argmax(np.where(lobe, -r, -np.inf))
    peak = r[k_peak]

    def at(time: float) -> float:
        return float(np.interp(time, t, r))

    ratio1 = at(cos_t + 1.0) / peak if peak != 0 else math.inf
    ratio2 = at(cos_t + 1.75) / peak if peak != 0 else math.inf
    lat = float(np.interp(t_start + 1.07, t, direction * ep["y"]))
    stable = ratio1 <= 0.35 and ratio2 <= 0.20
    ok = stable and (lat >= 1.83 or not responsiveness)
    return {
        "ratio_1_00": float(ratio1), "ratio_1_75": float(ratio2), "lateral_displacement_m": lat,
        "stability_pass": bool(stable), "pass": bool(ok),
        "limits": {"ratio_1_00": 0.35, "ratio_1_75": 0.20, "lateral_m": 1.83},
    }


@dataclass
class ScenarioResult:
    """One scenario's evaluation over its noise seeds.

    :param name: scenario label
    :param metrics: :func:`aggregate` of the runs (plus ``fmvss126_pass`` for FMVSS 126)
    :param per_seed: one :class:`EpisodeMetrics` per seed
    :param seeds: the noise seeds
    :param fmvss126: the FMVSS 126 criteria per seed (None for other maneuvers)
    :param first: the histories of the first seed's episode (for plots)
    """

    name: str
    metrics: dict[str, Any]
    per_seed: list[EpisodeMetrics]
    seeds: list[int]
    fmvss126: list[dict[str, Any]] | None
    first: dict[str, np.ndarray]


def _maneuver(s: Any, vehicle: Any) -> tuple[str, M.Maneuver]:
    from fourws_gym.scenarios import make_scenario

    if isinstance(s, M.Maneuver):
        return s.name, s
    if isinstance(s, str):
        return s, make_scenario(s, vehicle)
    raise ValueError(f"scenario {s!r} must be a scenario name or a Maneuver")


def evaluate(
    policy: Any,
    vehicle: Any = "sedan",
    scenarios: Sequence[str | M.Maneuver] = (),
    actuators: str = "front_rear",
    seeds: Sequence[int] = tuple(range(10)),
    make_env: Callable[..., VectorEnv] | None = None,
    **env_kwargs: Any,
) -> dict[str, ScenarioResult]:
    """The benchmark's metrics of ``policy`` on each scenario and noise seed, all episodes in
    one batched rollout; what :mod:`agents.eval.benchmark` reports.

    :param policy: deterministic policy (SB3 ``predict``) on the env's observations
    :param vehicle: preset name, YAML path or ``VehicleParams``
    :param scenarios: scenario names (:data:`fourws_gym.scenarios.SCENARIOS`) or ``Maneuver``s
    :param actuators: the actuator mode
    :param seeds: sensor-noise seeds (each scenario runs once per seed)
    :param make_env: ``make_env(num_envs, vehicle=..., scenario=[...], actuators=...)`` for an
        agent's own env stack (default: :class:`FourWSVectorEnv`)
    :param env_kwargs: further FourWS-v0 arguments
    :return: scenario label -> :class:`ScenarioResult`
    """
    from fourws_gym.params import load_vehicle

    veh = load_vehicle(vehicle)
    named = [_maneuver(s, veh) for s in scenarios]
    labels = [n for n, _ in named]
    if len(set(labels)) != len(labels):
        raise ValueError(f"scenario labels must be unique, got {labels}")
    mans = [m for _, m in named for _ in seeds]
    keys = [int(sd) for _ in named for sd in seeds]
    factory = make_env or FourWSVectorEnv
    env = factory(len(mans), vehicle=veh, scenario=mans, actuators=actuators, **env_kwargs)
    roll = rollout(policy, env, seed=keys)
    env.close()
    out: dict[str, ScenarioResult] = {}
    for k, (name, man) in enumerate(named):
        idx = range(k * len(seeds), (k + 1) * len(seeds))
        per_seed, fm = [], []
        steps = int(round(man.duration / roll.dt))
        for i in idx:
            ep = roll.episode(i)
            per_seed.append(episode_metrics(ep, bool(roll.terminated[i]), roll.dt, steps))
            if man.steering.kind == M.K_SWD:
                st = man.steering
                fm.append(
                    fmvss126_criteria(ep, st.t0, st.freq, st.dwell, bool(roll.terminated[i]),
                                      direction=1.0 if st.amplitude >= 0 else -1.0)
                )
        metrics = aggregate(per_seed)
        metrics["fmvss126_pass"] = all(f["pass"] for f in fm) if fm else None
        out[name] = ScenarioResult(name, metrics, per_seed, [int(s) for s in seeds], fm or None,
                                   roll.episode(idx[0]))
    return out


def evaluate_fmvss126_series(
    policy: Any, vehicle: Any = "sedan", actuators: str = "front_rear", seeds: Sequence[int] = (0,),
    make_env: Callable[..., VectorEnv] | None = None, **env_kwargs: Any,
) -> dict[str, Any]:
    """FMVSS 126's whole sine-with-dwell series (:func:`fourws_gym.scenarios.fmvss126_series`:
    1.5 A to the final amplitude, both directions) with its pass criteria: every run
    laterally stable, and every run at 5 A or more responsive.

    :return: dict with ``pass``, ``a_deg`` (the measured A), ``runs`` (amplitude, direction,
        seed, criteria) and the worst ratios and smallest displacement
    """
    from fourws_gym.params import load_vehicle
    from fourws_gym.scenarios import fmvss126_series, slowly_increasing_steer

    veh = load_vehicle(vehicle)
    series = fmvss126_series(veh)
    mans = [m for _, _, m in series for _ in seeds]
    keys = [int(sd) for _ in series for sd in seeds]
    factory = make_env or FourWSVectorEnv
    env = factory(len(mans), vehicle=veh, scenario=mans, actuators=actuators, **env_kwargs)
    roll = rollout(policy, env, seed=keys)
    env.close()
    runs = []
    for i, man in enumerate(mans):
        amp, ka, _ = series[i // len(seeds)]
        st = man.steering
        direction = 1.0 if st.amplitude >= 0 else -1.0
        c = fmvss126_criteria(roll.episode(i), st.t0, st.freq, st.dwell, bool(roll.terminated[i]), direction,
                              responsiveness=ka >= 5.0 - 1e-9)
        runs.append({"amplitude_deg": amp, "amplitude_A": ka, "direction": direction, "seed": keys[i], **c})
    resp = [r["lateral_displacement_m"] for r in runs
            if r["amplitude_A"] >= 5.0 - 1e-9 and math.isfinite(r["lateral_displacement_m"])]
    ratios = [max(r["ratio_1_00"] / 0.35, r["ratio_1_75"] / 0.20) for r in runs if math.isfinite(r["ratio_1_00"])]
    return {
        "pass": all(r["pass"] for r in runs),
        "a_deg": slowly_increasing_steer(veh).a_deg,
        "n_runs": len(runs),
        "n_failed": sum(not r["pass"] for r in runs),
        "n_spun": int(np.sum(roll.terminated)),
        "worst_ratio_share": float(max(ratios)) if ratios else math.nan,
        "min_lateral_displacement_m": float(min(resp)) if resp else math.nan,
        "runs": runs,
    }


def evaluate_policy(
    policy: Any,
    scenarios: Sequence[str],
    vehicle: str = "sedan",
    actuators: str = "front_rear",
    seeds: Sequence[int] = (0, 1, 2),
    **env_kwargs: Any,
) -> dict[str, list[EpisodeMetrics]]:
    """Per-seed metrics of ``policy`` on each named scenario (:func:`evaluate` without the
    aggregation).

    :return: scenario name -> list of metrics (one per seed)
    """
    res = evaluate(policy, vehicle, scenarios, actuators, seeds, **env_kwargs)
    return {name: r.per_seed for name, r in res.items()}
