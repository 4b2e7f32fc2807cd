"""Fuzz FourWS-v0's vector env over the whole validated range of its settings.

    fourws fuzz [--steps 1000000] [--seed 0] [--out runs/fuzz.json]

Each configuration draws a vehicle anywhere in the range ``VehicleParams`` validates (mass,
inertia, stiffnesses log-uniform; geometry, heights, splits, actuator limits and lags
uniform; tire and chassis model), a control step and substeps, the actuator mode, the
friction estimator, observe_true_state, reward weights, and the scenarios (the random
curriculum with its randomization ranges, every named scenario, user time series), then drives
the vector env with random, bang-bang, out-of-range and oscillating actions. A setting the
library refuses at construction (``ValueError``: e.g. a vehicle too stiff for its inertia to
integrate) is counted as refused with its message; anything else that goes wrong is a
failure: a non-finite observation, reward or info value, or any exception while stepping.
The target is 0 failures; the script exits 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

import fourws_gym as fw
from fourws_gym.config import to_dict

SCENARIO_NAMES = sorted(fw.SCENARIOS)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_vehicle(rng: np.random.Generator) -> fw.VehicleParams:
    """A vehicle anywhere in VehicleParams' validated ranges (it may still be refused by an
    env, e.g. when it cannot be integrated stably)."""
    base = fw.load_vehicle("sedan" if rng.uniform() < 0.5 else "4wdev")
    tire = {
        "model": str(rng.choice(["linear", "brush", "unitire"])),
        "cornering_stiffness_front": _log_uniform(rng, 1.0e3, 2.0e6),
        "cornering_stiffness_rear": _log_uniform(rng, 1.0e3, 2.0e6),
        "longitudinal_stiffness_front": _log_uniform(rng, 1.0e3, 1.0e7),
        "longitudinal_stiffness_rear": _log_uniform(rng, 1.0e3, 1.0e7),
        "curvature_factor": float(rng.uniform(-2.0, 2.0)),
    }
    act = {
        "rear_steer_max": float(rng.uniform(0.0, math.radians(20.0))),
        "rear_steer_rate_max": float(rng.uniform(0.01, 10.0)),
        "rear_steer_time_constant": float(rng.uniform(1.0e-3, 2.0)),
        "front_overlay_max": float(rng.uniform(0.0, math.radians(20.0))),
        "front_overlay_rate_max": float(rng.uniform(0.01, 10.0)),
        "front_overlay_time_constant": float(rng.uniform(1.0e-3, 2.0)),
        "yaw_moment_max": float(rng.choice([0.0, rng.uniform(0.0, 2.0e4)])),
        "yaw_moment_rate_max": float(rng.uniform(1.0, 1.0e6)),
        "yaw_moment_time_constant": float(rng.uniform(1.0e-3, 2.0)),
    }
    return base.with_changes(
        name="fuzz",
        model=str(rng.choice(["single_track", "two_track"])),
        mass=_log_uniform(rng, 50.0, 1.0e4),
        yaw_inertia=_log_uniform(rng, 5.0, 1.0e5),
        cg_to_front_axle=float(rng.uniform(0.05, 5.0)),
        cg_to_rear_axle=float(rng.uniform(0.05, 5.0)),
        cg_height=float(rng.uniform(0.0, 2.0)),
        track=float(rng.uniform(0.3, 3.0)),
        steering_ratio=float(rng.uniform(1.0, 40.0)),
        drive_split_front=float(rng.uniform(0.0, 1.0)),
        brake_split_front=float(rng.uniform(0.0, 1.0)),
        roll_stiffness_front_share=float(rng.uniform(0.0, 1.0)),
        min_speed=float(rng.uniform(0.5, 20.0)),
        tire=tire,
        actuators=act,
    )


def random_options(rng: np.random.Generator, n: int, vehicle: fw.VehicleParams) -> dict[str, Any]:
    """FourWS-v0 arguments drawn over their validated ranges."""
    kind = rng.choice(["random", "named", "series"])
    kw: dict[str, Any] = {
        "vehicle": vehicle,
        "actuators": str(rng.choice(["rear", "front_rear"] + (["front_rear_yaw"] if vehicle.has_yaw_moment else []))),
        "dt": float(rng.choice([1.0e-3, 0.005, 0.01, 0.02, 0.05, 0.1])),
        "substeps": int(rng.choice([1, 1, 2, 5])),
        "observe_true_state": bool(rng.uniform() < 0.2),
        "friction_estimator": {
            "mode": str(rng.choice(["estimate", "true", "nominal"])),
            "lag_s": float(rng.uniform(1.0e-3, 2.0)),
            "bias": float(rng.uniform(0.0, 0.5)),
            "nominal": float(rng.uniform(0.05, 1.5)),
        },
        "sensors": {
            "lateral_accel_noise_std": float(rng.uniform(0.0, 5.0)),
            "yaw_rate_noise_std": float(rng.uniform(0.0, 0.5)),
            "longitudinal_accel_noise_std": float(rng.uniform(0.0, 5.0)),
            "gyro_bias_std": float(rng.uniform(0.0, 0.1)),
        },
        "reward_weights": {k: float(rng.uniform(0.0, 10.0)) for k in ("inside", "violation", "tracking", "sideslip")},
        "spin_beta_limit": float(rng.uniform(0.02, 0.6)),
    }
    if kind == "random":
        lo = float(rng.uniform(20.0, 200.0))
        mlo = float(rng.uniform(0.1, 1.5))
        kw["scenario"] = "random"
        kw["curriculum"] = {
            "speed_kmh": [lo, float(rng.uniform(lo, 200.0))],
            "mu": [mlo, float(rng.uniform(mlo, 1.5))],
            "mu_jump_probability": float(rng.uniform()),
            "mu_drop_share": float(rng.uniform()),
            "accel_probability": float(rng.uniform()),
            "coast_probability": float(rng.uniform()),
            "episode_duration": float(rng.uniform(2.5, 8.0)),
            "randomize_mass": float(rng.uniform(0.0, 0.5)),
            "randomize_inertia": float(rng.uniform(0.0, 0.5)),
            "randomize_cg": float(rng.uniform(0.0, 0.5)),
            "randomize_stiffness": float(rng.uniform(0.0, 0.5)),
        }
    elif kind == "named":
        kw["scenario"] = [str(rng.choice(SCENARIO_NAMES)) for _ in range(n)]
    else:
        t = np.linspace(0.0, float(rng.uniform(1.0, 8.0)), int(rng.integers(2, 50)))
        kw["scenario"] = {
            "t_s": t,
            "steering_wheel_deg": rng.uniform(-720.0, 720.0, t.size),
            "speed_kmh": rng.uniform(11.0, 250.0, t.size),
            "mu": rng.uniform(0.05, 1.5, t.size),
        }
    return kw


def _actions(rng: np.random.Generator, kind: str, k: int, shape: tuple[int, ...]) -> np.ndarray:
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, shape)
    if kind == "bang":
        return np.sign(rng.uniform(-1.0, 1.0, shape))
    if kind == "out_of_range":
        return rng.uniform(-50.0, 50.0, shape)
    if kind == "zero":
        return np.zeros(shape)
    return np.full(shape, math.sin(0.05 * k))  # "sine"


def run_config(rng: np.random.Generator, n: int, steps: int) -> dict[str, Any]:
    """One configuration: build (maybe refused), reset, step; the outcome."""
    try:
        vehicle = random_vehicle(rng)
    except ValueError as exc:  # a drawn combination VehicleParams refuses (e.g. 0 stiffness)
        return {"outcome": "refused", "reason": f"vehicle: {exc}", "steps": 0}
    kw = random_options(rng, n, vehicle)
    desc = {k: (to_dict(v) if k == "vehicle" else v) for k, v in kw.items() if k != "scenario"}
    desc["scenario"] = kw["scenario"] if isinstance(kw["scenario"], str | list) else "time series"
    try:
        env = fw.FourWSVectorEnv(n, **kw)
    except ValueError as exc:
        return {"outcome": "refused", "reason": str(exc), "steps": 0, "config": desc}
    kind = str(rng.choice(["uniform", "bang", "out_of_range", "zero", "sine"]))
    shape = env.action_space.shape
    assert shape is not None  # a Box
    done = 0
    try:
        obs, info = env.reset(seed=int(rng.integers(0, 2**40)))
        for k in range(steps):
            obs, r, te, tr, info = env.step(_actions(rng, kind, k, shape))
            bad = [key for key, v in info.items() if isinstance(v, np.ndarray) and v.dtype.kind == "f"
                   and not np.all(np.isfinite(v))]
            if not (np.all(np.isfinite(obs)) and np.all(np.isfinite(r))) or bad:
                return {"outcome": "non_finite", "steps": done, "quantities": bad, "config": desc, "actions": kind}
            done += n
    except Exception as exc:
        return {
            "outcome": "exception", "steps": done, "error": f"{type(exc).__name__}: {exc}",
            "trace": traceback.format_exc(limit=4), "config": desc, "actions": kind,
        }
    return {"outcome": "ok", "steps": done}


def fuzz(total_steps: int, seed: int, time_limit_s: float = 3600.0) -> dict[str, Any]:
    """Configurations until ``total_steps`` vector steps were driven (or the time limit)."""
    rng = np.random.default_rng(seed)
    t0 = time.time()
    results = []
    steps = 0
    while steps < total_steps and time.time() - t0 < time_limit_s:
        n = int(rng.choice([1, 8, 64, 256]))
        res = run_config(rng, n, int(rng.integers(50, 600)))
        results.append(res)
        steps += res["steps"]
    outcomes = Counter(r["outcome"] for r in results)
    reasons = Counter(r["reason"].split(":")[0] if r["outcome"] == "refused" else "" for r in results)
    return {
        "seed": seed,
        "configurations": len(results),
        "vector_steps": steps,
        "outcomes": dict(outcomes),
        "refusal_kinds": {k: v for k, v in reasons.items() if k},
        "failures": [r for r in results if r["outcome"] in ("non_finite", "exception")],
        "wall_clock_s": round(time.time() - t0, 1),
    }


def main(argv: list[str] | None = None, prog: str = "fourws fuzz") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000, help="vector env steps to drive in total")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/fuzz.json"))
    args = ap.parse_args(argv)
    rep = fuzz(args.steps, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rep, indent=1, default=str))
    print(
        f"{rep['vector_steps']:,} vector steps over {rep['configurations']} configurations in "
        f"{rep['wall_clock_s']:.0f} s: {rep['outcomes']}"
    )
    for kind, count in sorted(rep["refusal_kinds"].items(), key=lambda kv: -kv[1]):
        print(f"  refused ({count}): {kind}")
    for f in rep["failures"][:10]:
        print(f"  FAILURE {f['outcome']}: {f.get('error') or f.get('quantities')}")
    print(f"report: {args.out}")
    return 1 if rep["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
