"""Fuzz FourWS-v0's vector env over the whole validated range of its settings.

    fourws fuzz [--steps 1000000] [--seed 0] [--out runs/fuzz] [--time-limit 3600]
    fourws fuzz --seed 0 --config 17      # replay one configuration, print what it drew

Each configuration is drawn from its own generator ``numpy.random.default_rng([seed, k])``
(so ``--config k`` replays configuration k alone) over the ranges the library validates, with
the ends of each range drawn on purpose now and then:

* the vehicle (every ``VehicleParams`` field: mass, inertia and stiffnesses log-uniform;
  geometry, heights, splits, the steering ratio (1-40, half the time 10-25), the rack's
  ``road_wheel_angle_max``, actuator limits, rates and lags; single- or two-track; linear,
  brush or UniTire tires), sometimes a list of vehicles (one per sub-env) or a separate
  ``plant``;
* the EKF (``EKFParams``: every process and initial standard deviation log-uniform over
  [1e-7, 100], the measurement ones over their validated [1e-6, 100], the stiffness
  adaptation on or off), the sensors (``SensorParams``, noise and gyro bias), the friction
  estimator (or the short ``mu_observation``/``mu_nominal`` form), ``dt`` (1 ms to 0.1 s)
  and ``substeps`` (1-100),
  the actuator mode, ``observe_true_state``, ``observe_innovation``, ``spin_beta_limit``, the
  reward weights (every ``RewardWeights`` field) or a Python reward, both autoreset modes;
* the scenarios: the random curriculum (every ``Curriculum`` field, ``randomize_vehicle``
  on, off or default), every named scenario, user time series, and maneuvers built from every
  steering profile (multisines, fishhooks, path following included);

then drives the vector env with random, bang-bang, out-of-range, zero or oscillating actions.
On every step it checks that the observation (and, with ``AutoresetMode.SAME_STEP``, each final
observation) lies in the declared observation space, that every float in the info is finite and
that each sub-env's reward equals the sum of its ``info["reward_terms"]`` (those of
``info["final_info"]`` for a sub-env that ended in a SAME_STEP step) within 1e-12 relative.

A setting the library refuses at construction (``ValueError``: e.g. a vehicle too stiff for its
inertia to integrate, a maneuver that turns the wheels past the rack) is counted as refused,
its message grouped with the numbers taken out. Anything else is a failure: an exception at
construction or while stepping (``FloatingPointError``, the env's own non-finite check, counted
apart), an observation outside the space, a non-finite value, a reward that is not the sum of
its terms. The target is 0 failures; the script exits 1 otherwise. The report (JSON, default
``runs/fuzz.json``, untracked) has the counts, the refusal messages with their counts and every
failure with its configuration and the command that replays it.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import re
import sys
import time
import traceback
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode

import fourws_gym as fw
from agents.common.cli import add_out, parser, run_main
from fourws_gym import maneuvers as M
from fourws_gym.config import to_dict
from fourws_gym.physics.ekf import MEASUREMENT_STD_MIN
from fourws_gym.task.reward import RewardFunction, RewardWeights

SCENARIO_NAMES = sorted(fw.SCENARIOS)
EDGE = 0.08  # chance that a drawn value is one end of its range
REL_TOL = 1.0e-12  # reward = sum of its terms, relative
MAX_FAILURES_KEPT = 25


class _Draw:
    """Draws from one generator, now and then at the ends of the range."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def u(self, lo: float, hi: float) -> float:
        r = self.rng.uniform()
        if r < EDGE / 2:
            return float(lo)
        if r < EDGE:
            return float(hi)
        return float(self.rng.uniform(lo, hi))

    def log(self, lo: float, hi: float) -> float:
        r = self.rng.uniform()
        if r < EDGE / 2:
            return float(lo)
        if r < EDGE:
            return float(hi)
        return float(math.exp(self.rng.uniform(math.log(lo), math.log(hi))))

    def choice(self, options: list[Any]) -> Any:
        return options[int(self.rng.integers(len(options)))]

    def p(self, prob: float) -> bool:
        return bool(self.rng.uniform() < prob)


def random_vehicle(d: _Draw) -> fw.VehicleParams:
    """A vehicle anywhere in VehicleParams' validated ranges (it may still be refused by an
    env, e.g. when it cannot be integrated stably)."""
    base = fw.load_vehicle(d.choice(["sedan", "4wdev"]))
    tire = {
        "model": d.choice(["linear", "brush", "unitire"]),
        "cornering_stiffness_front": d.log(1.0e3, 2.0e6),
        "cornering_stiffness_rear": d.log(1.0e3, 2.0e6),
        "longitudinal_stiffness_front": d.log(1.0e3, 1.0e7),
        "longitudinal_stiffness_rear": d.log(1.0e3, 1.0e7),
        "curvature_factor": d.u(-2.0, 2.0),
    }
    act = {
        "rear_steer_max": d.u(0.0, math.radians(20.0)),
        "rear_steer_rate_max": d.log(1.0e-3, 10.0),
        "rear_steer_time_constant": d.log(1.0e-3, 2.0),
        "front_overlay_max": d.u(0.0, math.radians(20.0)),
        "front_overlay_rate_max": d.log(1.0e-3, 10.0),
        "front_overlay_time_constant": d.log(1.0e-3, 2.0),
        "yaw_moment_max": 0.0 if d.p(0.4) else d.log(1.0, 2.0e4),
        "yaw_moment_rate_max": d.log(1.0, 1.0e6),
        "yaw_moment_time_constant": d.log(1.0e-3, 2.0),
    }
    return base.with_changes(
        name="fuzz",
        model=d.choice(["single_track", "two_track"]),
        mass=d.log(50.0, 1.0e4),
        yaw_inertia=d.log(5.0, 1.0e5),
        cg_to_front_axle=d.u(0.05, 5.0),
        cg_to_rear_axle=d.u(0.05, 5.0),
        cg_height=d.u(0.0, 2.0),
        track=d.u(0.3, 3.0),
        steering_ratio=d.log(1.0, 40.0) if d.p(0.5) else d.u(10.0, 25.0),
        drive_split_front=d.u(0.0, 1.0),
        brake_split_front=d.u(0.0, 1.0),
        roll_stiffness_front_share=d.u(0.0, 1.0),
        min_speed=d.u(0.5, 20.0),
        road_wheel_angle_max=math.radians(45.0) if d.p(0.5) else d.u(math.radians(5.0), math.radians(60.0)),
        tire=tire,
        actuators=act,
    )


def random_ekf(d: _Draw) -> dict[str, Any] | None:
    """EKFParams over their validated ranges (None: the default filter)."""
    if d.p(0.3):
        return None
    return {
        "process_noise_std": [d.log(1.0e-7, 100.0) for _ in range(3)],
        "measurement_noise_std": [d.log(MEASUREMENT_STD_MIN, 100.0) for _ in range(2)],
        "initial_std": [d.log(1.0e-7, 100.0) for _ in range(3)],
        "stiffness_process_noise_std": 0.0 if d.p(0.3) else d.log(1.0e-7, 0.1),
        "stiffness_initial_std": d.u(0.0, 1.0),
    }


class _FuzzReward(RewardFunction):
    """A Python reward (the path after the kernel): bounded terms of the true state."""

    names = ("inside", "yaw", "effort")

    def terms(self, info: Mapping[str, np.ndarray], action: np.ndarray, previous_action: np.ndarray,
              terminated: np.ndarray) -> Mapping[str, np.ndarray]:
        err = (info["yaw_rate"] - info["yaw_rate_ref"]) / info["yaw_rate_max"]
        return {
            "inside": 1.0 - info["cost"],
            "yaw": -np.minimum(err * err, 1.0),
            "effort": -0.1 * np.mean(np.square(action), axis=1) - 5.0 * terminated,
        }


def random_maneuver(d: _Draw) -> M.Maneuver:
    """A maneuver from one of the steering profiles, speeds and friction profiles."""
    kind = d.choice(["step", "sine", "swd", "single_sine", "multisine", "fishhook", "slalom", "lane_change", "ramp"])
    amp = d.u(-720.0, 720.0)
    t0 = d.u(0.0, 2.0)
    if kind == "step":
        steer = M.step_steer(amp, d.log(1.0, 5000.0), t0)
    elif kind == "ramp":
        steer = M.ramp_steer(d.u(-100.0, 100.0) or 1.0, t0, abs(amp))
    elif kind == "sine":
        steer = M.sine_steer(amp, d.log(0.01, 10.0), t0)
    elif kind == "swd":
        steer = M.sine_with_dwell(amp, d.u(0.1, 2.0), d.u(0.0, 2.0), t0)
    elif kind == "single_sine":
        steer = M.single_sine(amp, d.u(0.1, 3.0), t0)
    elif kind == "multisine":
        k = int(d.rng.integers(1, 5))
        steer = M.multisine(tuple(d.u(-400.0, 400.0) for _ in range(k)), tuple(d.u(0.01, 3.0) for _ in range(k)),
                            tuple(d.u(0.0, 6.3) for _ in range(k)), t0)
    elif kind == "fishhook":
        steer = M.fishhook(amp, d.u(1.0, 1500.0), d.u(0.0, 1.0), t0, d.u(0.0, 3.0))
    elif kind == "slalom":
        x, y = M.slalom_path(d.u(5.0, 60.0), d.u(0.0, 5.0), int(d.rng.integers(2, 10)))
        steer = M.path_following(x, y, d.u(0.05, 5.0), x0=-d.u(0.0, 50.0))
    else:
        x, y = M.iso3888_2_path(d.u(1.0, 3.0))
        steer = M.path_following(x, y, d.u(0.05, 5.0), x0=-d.u(0.0, 50.0))
    v = d.u(11.0, 250.0)
    speed = M.SpeedProfile.from_kmh(v, coast_from=d.u(0.0, 5.0) if d.p(0.3) else M.NO_JUMP)
    friction = M.FrictionProfile(d.u(0.05, 1.5), d.u(0.05, 1.5) if d.p(0.4) else None, d.u(0.0, 6.0))
    return M.Maneuver(steer, speed, friction, d.u(0.5, 8.0), name=f"fuzz_{kind}")


def random_series(d: _Draw, sw_max_deg: float) -> dict[str, Any]:
    """A time-series scenario, steering within +-720 deg or (half the time) within the
    vehicle's end stop ``sw_max_deg``."""
    t = np.linspace(0.0, d.u(1.0, 8.0), int(d.rng.integers(2, 50)))
    amp = 720.0 if d.p(0.5) else sw_max_deg
    spec: dict[str, Any] = {"t_s": t, "steering_wheel_deg": d.rng.uniform(-amp, amp, t.size)}
    spec["speed_kmh"] = d.rng.uniform(11.0, 250.0, t.size) if d.p(0.7) else d.u(11.0, 250.0)
    spec["mu"] = d.rng.uniform(0.05, 1.5, t.size) if d.p(0.7) else d.u(0.05, 1.5)
    if d.p(0.3):
        spec["coast_from"] = d.u(0.0, 5.0)
    if d.p(0.3):
        spec["duration"] = d.u(0.5, 8.0)
    return spec


def random_options(d: _Draw, n: int) -> dict[str, Any]:
    """FourWS-v0 vector-env arguments drawn over their validated ranges."""
    vehicle: Any = random_vehicle(d)
    if n <= 8 and d.p(0.15):
        vehicle = [vehicle] + [random_vehicle(d) for _ in range(n - 1)]
    all_yaw = all(v.has_yaw_moment for v in (vehicle if isinstance(vehicle, list) else [vehicle]))
    kind = d.choice(["random", "random", "named", "series", "maneuver"])
    kw: dict[str, Any] = {
        "vehicle": vehicle,
        "actuators": d.choice(["rear", "front_rear"] + (["front_rear_yaw"] * 2 if all_yaw else [])),
        "dt": d.choice([1.0e-3, 0.002, 0.005, 0.01, 0.01, 0.02, 0.05, 0.1, d.log(1.0e-3, 0.1)]),
        "substeps": d.choice([1, 1, 1, 2, 5, 20, 100]),
        "observe_true_state": d.p(0.15),
        "observe_innovation": d.p(0.3),
        "sensors": {
            "lateral_accel_noise_std": d.u(0.0, 5.0),
            "yaw_rate_noise_std": d.u(0.0, 0.5),
            "longitudinal_accel_noise_std": d.u(0.0, 5.0),
            "gyro_bias_std": d.u(0.0, 0.1),
        },
        "ekf": random_ekf(d),
        "spin_beta_limit": d.u(0.0101, 0.6),
        "autoreset_mode": d.choice([AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]),
    }
    if d.p(0.2):
        kw["mu_observation"] = d.choice(["estimate", "true", "nominal"])
        kw["mu_nominal"] = d.u(0.05, 1.5)
    else:
        kw["friction_estimator"] = {
            "mode": d.choice(["estimate", "true", "nominal"]),
            "lag_s": d.log(1.0e-3, 10.0),
            "bias": d.u(0.0, 0.5),
            "nominal": d.u(0.05, 1.5),
        }
    if d.p(0.1):
        kw["reward"] = _FuzzReward()
    else:
        w = {f.name: d.log(1.0e-3, 1000.0) if d.p(0.8) else 0.0 for f in fields(RewardWeights)}
        for name in ("violation_depth_clip", "sideslip_scale", "tracking_scale"):
            w[name] = d.log(1.0e-3, 1000.0)
        kw["reward_weights"] = w
    if d.p(0.1):
        kw["plant"] = random_vehicle(d)
    if kind == "random":
        lo = d.u(20.0, 200.0)
        mlo = d.u(0.1, 1.5)
        slo = d.u(0.0, 10.0)
        kw["scenario"] = "random"
        kw["randomize_vehicle"] = d.choice([None, True, False])
        kw["curriculum"] = {
            "speed_kmh": [lo, d.u(lo, 200.0)],
            "mu": [mlo, d.u(mlo, 1.5)],
            "mu_jump_probability": d.u(0.0, 1.0),
            "mu_drop_share": d.u(0.0, 1.0),
            "accel_probability": d.u(0.0, 1.0),
            "coast_probability": d.u(0.0, 1.0),
            "episode_duration": d.u(2.5, 8.0),
            "randomize_mass": d.u(0.0, 0.5),
            "randomize_inertia": d.u(0.0, 0.5),
            "randomize_cg": d.u(0.0, 0.5),
            "randomize_stiffness": d.u(0.0, 0.5),
            "steer_level": [slo, d.u(slo, 10.0)],
            "steer_level_skew": d.log(0.1, 10.0),
        }
    elif kind == "named":
        kw["scenario"] = [d.choice(SCENARIO_NAMES) for _ in range(n)] if d.p(0.7) else d.choice(SCENARIO_NAMES)
    elif kind == "series":
        first = vehicle[0] if isinstance(vehicle, list) else vehicle
        kw["scenario"] = random_series(d, math.degrees(first.steering_wheel_max))
    else:
        kw["scenario"] = [random_maneuver(d) for _ in range(n)] if n <= 8 and d.p(0.5) else random_maneuver(d)
    if kind != "random" and d.p(0.05):
        kw["randomize_vehicle"] = False
    return kw


def _actions(d: _Draw, kind: str, k: int, shape: tuple[int, ...]) -> np.ndarray:
    if kind == "uniform":
        return d.rng.uniform(-1.0, 1.0, shape)
    if kind == "bang":
        return np.sign(d.rng.uniform(-1.0, 1.0, shape))
    if kind == "out_of_range":
        return d.rng.uniform(-50.0, 50.0, shape)
    if kind == "zero":
        return np.zeros(shape)
    return np.full(shape, math.sin(0.05 * k))  # "sine"


def describe(kw: Mapping[str, Any]) -> dict[str, Any]:
    """The drawn arguments as plain data (for the report)."""

    def conv(v: Any) -> Any:
        if isinstance(v, fw.VehicleParams | M.Maneuver):
            return to_dict(v)
        if isinstance(v, list):
            return [conv(x) for x in v]
        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, Mapping):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, AutoresetMode):
            return v.name
        if isinstance(v, RewardFunction):
            return type(v).__name__
        return v

    return {k: conv(v) for k, v in kw.items()}


def refusal_kind(message: str) -> str:
    """A refusal message with its numbers and quoted names taken out (groups like refusals)."""
    m = re.sub(r"'[^']*'", "'…'", message)
    m = re.sub(r"\[[^\]]*\]", "[…]", m)
    m = re.sub(r"-?\d+(\.\d+)?(e[-+]?\d+)?", "#", m)
    return m


def _reward_mismatch(reward: np.ndarray, terms: Mapping[str, Any], rows: np.ndarray) -> int:
    """Sub-envs in ``rows`` whose reward is not the sum of their terms (1e-12 relative)."""
    if not rows.any():
        return 0
    names = [k for k in terms if not k.startswith("_")]
    if not names:
        return int(np.count_nonzero((reward != 0.0) & rows))
    vals = np.stack([np.asarray(terms[k], dtype=np.float64) for k in names], axis=1)
    total = vals.sum(axis=1)
    scale = np.maximum(1.0, np.abs(vals).sum(axis=1))
    bad = np.abs(reward - total) > REL_TOL * scale
    return int(np.count_nonzero(bad & rows))


def run_config(seed: int, index: int, verbose: bool = False) -> dict[str, Any]:
    """Configuration ``index`` of ``seed``: draw, build (maybe refused), reset, step; the outcome."""
    d = _Draw(np.random.default_rng([seed, index]))
    n = int(d.choice([1, 8, 64, 256]))
    steps = int(d.rng.integers(50, 600))
    base = {"index": index, "num_envs": n, "replay": f"fourws fuzz --seed {seed} --config {index}"}
    try:
        kw = random_options(d, n)
    except ValueError as exc:  # a drawn combination the dataclasses refuse (e.g. a maneuver's range)
        return {**base, "outcome": "refused", "reason": f"draw: {exc}", "steps": 0, "calls": 0}
    desc = describe(kw)
    if verbose:
        print(json.dumps(desc, indent=1, default=str)[:20000])
    t_build = time.time()
    try:
        env = fw.FourWSVectorEnv(n, **kw)
    except ValueError as exc:
        return {**base, "outcome": "refused", "reason": str(exc), "steps": 0, "calls": 0}
    except Exception as exc:
        return {**base, "outcome": "exception", "where": "construction", "error": f"{type(exc).__name__}: {exc}",
                "trace": traceback.format_exc(limit=6), "config": desc, "steps": 0, "calls": 0}
    t_build = time.time() - t_build
    kind = str(d.choice(["uniform", "bang", "out_of_range", "zero", "sine"]))
    shape = env.action_space.shape
    assert shape is not None  # a Box
    same_step = env.autoreset_mode == AutoresetMode.SAME_STEP
    space, single = env.observation_space, env.single_observation_space
    assert isinstance(single, Box)
    done_steps = calls = 0
    counts = Counter()  # type: Counter[str]
    problems: list[str] = []
    k = -1
    try:
        obs, info = env.reset(seed=int(d.rng.integers(0, 2**40)))
        if not space.contains(obs):
            counts["obs_outside"] += int(np.count_nonzero((obs < single.low) | (obs > single.high)) or 1)
            problems.append("reset observation outside the observation space")
        for k in range(steps):
            obs, r, te, tr, info = env.step(_actions(d, kind, k, shape))
            calls += 1
            done_steps += n
            counts["episodes_ended"] += int(np.count_nonzero(te | tr))
            if not space.contains(obs):
                bad = (obs < single.low) | (obs > single.high) | ~np.isfinite(obs)
                counts["obs_outside"] += int(np.count_nonzero(bad)) or 1
                cols = sorted({int(j) for j in np.argwhere(bad)[:, 1]})
                problems.append(f"step {k}: observation outside the space in components {cols}")
            ended = te | tr
            if same_step and ended.any():
                for i in np.flatnonzero(ended):
                    if not single.contains(info["final_obs"][i]):
                        counts["obs_outside"] += 1
                        problems.append(f"step {k}: final_obs of sub-env {i} outside the space")
                counts["reward_mismatch"] += _reward_mismatch(r, info["final_info"]["reward_terms"], ended)
                counts["reward_mismatch"] += _reward_mismatch(r, info["reward_terms"], ~ended)
            else:
                counts["reward_mismatch"] += _reward_mismatch(r, info["reward_terms"], np.ones(n, dtype=bool))
            nonfinite = [key for key, v in info.items() if isinstance(v, np.ndarray) and v.dtype.kind == "f"
                         and not np.all(np.isfinite(v))]
            if not np.all(np.isfinite(r)) or nonfinite:
                counts["non_finite"] += 1
                problems.append(f"step {k}: non-finite reward or info {nonfinite}")
            if len(problems) > 5:
                break
    except Exception as exc:
        kind_out = "floating_point_error" if isinstance(exc, FloatingPointError) else "exception"
        return {**base, "outcome": kind_out, "where": f"step {k}", "error": f"{type(exc).__name__}: {exc}",
                "trace": traceback.format_exc(limit=6), "config": desc, "actions": kind, "steps": done_steps,
                "calls": calls, "counts": dict(counts)}
    if counts["obs_outside"] or counts["reward_mismatch"] or counts["non_finite"]:
        return {**base, "outcome": "check_failed", "problems": problems[:6], "config": desc, "actions": kind,
                "steps": done_steps, "calls": calls, "counts": dict(counts)}
    return {**base, "outcome": "ok", "steps": done_steps, "calls": calls, "counts": dict(counts),
            "autoreset": "same_step" if same_step else "next_step", "build_s": round(t_build, 2)}


def fuzz(total_steps: int, seed: int, time_limit_s: float = 3600.0, progress_s: float | None = None) -> dict[str, Any]:
    """Configurations until ``total_steps`` env steps (sub-env transitions) were driven, or
    the time limit; the report. ``progress_s``: print a line to stderr this often."""
    t0 = last = time.time()
    results = []
    steps = 0
    index = 0
    while steps < total_steps and time.time() - t0 < time_limit_s:
        res = run_config(seed, index)
        results.append(res)
        steps += res["steps"]
        index += 1
        if res["outcome"] not in ("ok", "refused"):
            print(f"FAILURE {res['outcome']} ({res['replay']}): {res.get('error') or res.get('problems')}",
                  file=sys.stderr, flush=True)
        if progress_s is not None and time.time() - last > progress_s:
            last = time.time()
            print(f"{last - t0:.0f} s: {index} configurations, {steps:,} env steps", file=sys.stderr, flush=True)
    outcomes = Counter(r["outcome"] for r in results)
    refusals = Counter(refusal_kind(r["reason"]) for r in results if r["outcome"] == "refused")
    examples: dict[str, str] = {}
    for r in results:
        if r["outcome"] == "refused":
            examples.setdefault(refusal_kind(r["reason"]), r["reason"])
    failures = [r for r in results if r["outcome"] not in ("ok", "refused")]
    total = Counter()  # type: Counter[str]
    for r in results:
        total.update(r.get("counts", {}))
    ran = [r for r in results if r["outcome"] != "refused"]
    return {
        "command": f"fourws fuzz --steps {total_steps} --seed {seed}",
        "seed": seed,
        "configurations": len(results),
        "configurations_run": len(ran),
        "configurations_refused": outcomes.get("refused", 0),
        "env_steps": steps,
        "vector_steps": steps,  # the name of earlier reports: sub-env transitions, as env_steps
        "step_calls": sum(r.get("calls", 0) for r in results),
        "episodes_ended": total.get("episodes_ended", 0),
        "autoreset_modes": dict(Counter(r["autoreset"] for r in results if r["outcome"] == "ok")),
        "outcomes": dict(outcomes),
        "exceptions": outcomes.get("exception", 0),
        "floating_point_errors": outcomes.get("floating_point_error", 0),
        "observations_outside_space": total.get("obs_outside", 0),
        "reward_sum_mismatches": total.get("reward_mismatch", 0),
        "non_finite": total.get("non_finite", 0),
        "refusals": [{"count": c, "message": m, "example": examples[m]} for m, c in refusals.most_common()],
        "failures": failures[:MAX_FAILURES_KEPT],
        "failures_total": len(failures),
        "wall_clock_s": round(time.time() - t0, 1),
        "machine": f"{platform.machine()}, python {platform.python_version()}, numpy {np.__version__}",
    }


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps (sub-env transitions) to drive in total")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (configuration k: rng([seed, k]))")
    add_out(p, "runs/fuzz", "folder of the JSON report fuzz.json")
    p.add_argument("--time-limit", type=float, default=3600.0, help="stop drawing configurations after this [s]")
    p.add_argument("--config", type=int, default=None, help="replay this one configuration and print it")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws fuzz") -> int:
    return run_main(build_parser, run, argv, prog)


def run(args: argparse.Namespace) -> int:
    if args.config is not None:
        res = run_config(args.seed, args.config, verbose=True)
        print(json.dumps({k: v for k, v in res.items() if k != "config"}, indent=1, default=str))
        return 0 if res["outcome"] in ("ok", "refused") else 1
    rep = fuzz(args.steps, args.seed, args.time_limit, progress_s=60.0)
    args.out.mkdir(parents=True, exist_ok=True)
    out = args.out / "fuzz.json"
    out.write_text(json.dumps(rep, indent=1, default=str))
    print(
        f"{rep['env_steps']:,} env steps ({rep['step_calls']:,} vector-env step calls) over "
        f"{rep['configurations']} configurations ({rep['configurations_run']} run, "
        f"{rep['configurations_refused']} refused) in {rep['wall_clock_s']:.0f} s: {rep['outcomes']}"
    )
    print(
        f"  exceptions {rep['exceptions']}, FloatingPointErrors {rep['floating_point_errors']}, observations "
        f"outside the space {rep['observations_outside_space']}, reward-sum mismatches "
        f"{rep['reward_sum_mismatches']}, non-finite {rep['non_finite']}"
    )
    for item in rep["refusals"][:12]:
        print(f"  refused ({item['count']}): {item['example'][:160]}")
    for f in rep["failures"][:10]:
        print(f"  FAILURE {f['outcome']} ({f['replay']}): {f.get('error') or f.get('problems')}")
    print(f"report: {out}")
    return 1 if rep["failures_total"] else 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.fuzz"))
