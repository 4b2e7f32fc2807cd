"""Tune AnalyticFourWS's gains on the *training* scenario distribution (never the eval suite).

    python -m agents.tune_analytic [--episodes 256] [--limit-episodes 0] [--rounds 2] [--out FILE.json]

The committed record (AnalyticGains' defaults) is ``--episodes 1024 --limit-episodes 512``,
then ``--amend yaw_deadband=0.005`` (a gain the search does not tune: the deadband on the
yaw-rate error, set from the gyro's noise; the amendment records the objective before and
after on the record's own episodes).

Objective: FourWS-v0's reward (the agents' training objective) per step of the *full*
episode, over ``--episodes`` random training episodes (scenario="random", plant randomization
on, fixed seeds 10_000.. so that candidates are compared on the same episodes): an episode
that spins out earns nothing for the steps it did not drive (the per-step mean over the
driven steps would reward an early spin), summed over the configurations the benchmark uses:
the sedan and the 4WDEV with front overlay + rear steer, and the 4WDEV with the yaw moment
too; with ``--limit-episodes`` also the same three on a limit-handling set of the training
curriculum (:data:`LIMIT_CURRICULUM`: steering amplitudes uniform in 2.5-4.5x the linear steer
for mu g, coasting in half the episodes). Why the limit set: the default curriculum has ~12 %
of its episodes above 3.5x, so tuned on it alone (``agents/results/analytic_tuning_training_only.json``)
the objective barely saw the high-amplitude spin-outs a stability control is for (the gains
of that tuning spun the 4WDEV in 4 of 10 FMVSS 126 runs at 270 deg, which is how the gap was
found; candidates are still evaluated on training episodes only, never on the evaluation
suite). Coordinate search: each gain in turn over a grid around the current best,
``--rounds`` passes. The baseline is the safety yardstick, so the objective also weighs its two goals
directly: a spin-out costs ``SPIN_PENALTY`` more per spun episode (the reward's own
termination penalty, 10 once in a 600-step episode, barely moves a per-step mean) and each
point of the share of steps outside S_c costs ``OUTSIDE_PENALTY`` / 100. (With the reward and
a spin penalty of 10 alone the search traded safety for yaw tracking: 0.9 % spins and 7.8 %
outside on the sedan's held-out training episodes, and spins on the benchmark's friction
drops.) Candidates differ by ~0.01 while one spun episode in 256 moves the objective by
0.12, so use ``--episodes`` >= 1024. A candidate replaces the current best only if its
paired improvement (per episode index, summed over the configurations and the sets) exceeds ``--accept-z``
standard errors of that improvement, so that a change within the episode-to-episode noise
does not move a gain; the default 0 accepts any improvement of the objective, the rule the
committed record was made with. The search starts from
:data:`START_GAINS` (AnalyticGains' values before any tuning). The record (every candidate's objective,
time outside S_c, spin-out rate and yaw RMSE) is written as JSON; AnalyticGains' defaults are
set from its ``best`` entry (tests/test_controllers.py checks they agree).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from fourws_gym.controllers import AnalyticFourWS, AnalyticGains, recorded_gains
from fourws_gym.curriculum import Curriculum
from fourws_gym.envs.vector_env import FourWSVectorEnv
from fourws_gym.evaluation import rollout

CONFIGS = (("sedan", "front_rear"), ("4wdev", "front_rear"), ("4wdev", "front_rear_yaw"))
GRIDS: dict[str, tuple[float, ...]] = {
    "k_yaw": (0.0, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 3.0),
    "k_yaw_rear_4ws": (0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5),
    "ay_slack": (0.03, 0.05, 0.1, 0.15, 0.2, 0.3, 50.0),
    "rear_release": (0.0, 0.5, 1.0),
    "ff_nonlinear": (0.0, 0.25, 0.5, 0.75, 1.0),
    "k_beta_rate": (0.0, 0.1, 0.3, 0.5, 0.8, 1.2),
    "k_beta": (0.0, 0.2, 0.4, 0.6, 1.0, 1.5),
    "front_margin": (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
    "rear_margin": (0.4, 0.5, 0.6, 0.8, 0.9, 1.0, 1.2),
    "yaw_margin": (0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0),
    "yaw_moment_bandwidth": (0.0, 2.0, 4.0, 8.0, 12.0, 16.0),
    "front_gate": (0.0, 0.15, 0.3, 0.45, 0.6),
    "k_yaw_rear": (0.0, 0.05, 0.1, 0.2, 0.4),
}
SEED0 = 10_000
LIMIT_SEED0 = 20_000
# the gains before any tuning: every search starts here, so the command alone reproduces it
START_GAINS = AnalyticGains(
    k_yaw=1.5, k_yaw_rear=0.1, k_yaw_rear_4ws=0.5, k_beta_rate=0.1, k_beta=0.0, front_margin=0.4,
    rear_margin=1.2, rear_release=0.0, yaw_margin=0.7, ay_slack=0.1, ff_nonlinear=1.0,
    yaw_moment_bandwidth=8.0, front_gate=0.0, threshold=0.05, yaw_deadband=0.0,
)
SPIN_PENALTY = 30.0
OUTSIDE_PENALTY = 1.0
# The limit-handling set (``--limit-episodes``): the training curriculum with its steering
# amplitudes drawn uniformly between 2.5x and 4.5x the linear steer for mu g instead of skewed
# towards small ones, and the throttle released at the start of steering in half the episodes
# instead of a quarter. The default curriculum puts ~12 % of its episodes above 3.5x, where a
# stability control earns its keep, so its objective barely sees spin-outs there.
LIMIT_CURRICULUM = Curriculum(steer_level=(2.5, 4.5), steer_level_skew=1.0, coast_probability=0.5)


def evaluate(gains: AnalyticGains, envs: dict[tuple[str, str, str], FourWSVectorEnv]) -> dict[str, Any]:
    """Objective and diagnostics of one gain set; ``envs`` is keyed by (episode set, vehicle,
    actuators)."""
    total = 0.0
    per_set: dict[str, Any] = {}
    detail = {}
    for (eset, veh, act), env in envs.items():
        ctrl = AnalyticFourWS(veh, act, gains)
        roll = rollout(ctrl, env, seed=SEED0 if eset == "training" else LIMIT_SEED0)
        full = int(round(env.episode_durations[0] / env.dt))  # random episodes: one duration
        mean_reward = float(np.mean(roll.reward.sum(axis=0) / full))
        mask = np.arange(roll.reward.shape[0])[:, None] <= roll.length[None, :]
        mask[0] = False
        cost = roll.data["cost"]
        err = roll.data["yaw_rate"] - roll.data["yaw_rate_ref"]
        key = f"{veh}/{act}" if eset == "training" else f"{eset}:{veh}/{act}"
        detail[key] = {
            "mean_reward": mean_reward,
            "time_outside": float((cost * mask).sum() / mask.sum()),
            "spin_rate": float(roll.terminated.mean()),
            "yaw_rmse": float(np.sqrt((err**2 * mask).sum() / mask.sum())),
        }
        total += (
            mean_reward - SPIN_PENALTY * float(roll.terminated.mean())
            - OUTSIDE_PENALTY * detail[key]["time_outside"]
        )
        ep_outside = (cost * mask).sum(axis=0) / np.maximum(mask.sum(axis=0), 1)
        per_set[eset] = per_set.get(eset, 0.0) + (
            roll.reward.sum(axis=0) / full - SPIN_PENALTY * roll.terminated - OUTSIDE_PENALTY * ep_outside
        )
    # paired per episode index within a set (summed over the configurations)
    per_episode = {k: np.asarray(v, dtype=float) for k, v in per_set.items()}
    return {"objective": total, "detail": detail, "per_episode": per_episode}


def improvement(cand: dict[str, Any], best: dict[str, Any]) -> tuple[float, float]:
    """Paired objective improvement of ``cand`` over ``best`` and its standard error: the sum
    over the episode sets of the mean per-episode difference (as the objective weighs them),
    its variance the sum of theirs."""
    gain, var = 0.0, 0.0
    for k, c in cand["per_episode"].items():
        d = c - best["per_episode"][k]
        gain += float(d.mean())
        var += float(d.var(ddof=1)) / len(d)
    return gain, float(np.sqrt(var))


def make_envs(episodes: int, limit_episodes: int) -> dict[tuple[str, str, str], FourWSVectorEnv]:
    """The objective's vector envs: ``episodes`` random training episodes per configuration,
    and ``limit_episodes`` of :data:`LIMIT_CURRICULUM` (0: none)."""
    envs = {
        ("training", veh, act): FourWSVectorEnv(episodes, vehicle=veh, actuators=act, scenario="random")
        for veh, act in CONFIGS
    }
    if limit_episodes:
        envs.update({
            ("limit", veh, act): FourWSVectorEnv(
                limit_episodes, vehicle=veh, actuators=act, scenario="random", curriculum=LIMIT_CURRICULUM,
            )
            for veh, act in CONFIGS
        })
    return envs


def entry(g: AnalyticGains, ev: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """One record entry: the gains, the objective and its diagnostics."""
    return {"gains": dataclasses.asdict(g), **{k: v for k, v in ev.items() if k != "per_episode"}, **extra}


def amend(path: Path, settings: list[str], argv: list[str]) -> None:
    """``--amend``: set gains that the search does not tune on the record's best, evaluate
    before and after on the record's own episodes, and append the amendment to the record."""
    record = json.loads(path.read_text())
    known = {f.name for f in dataclasses.fields(AnalyticGains)}
    changes: dict[str, float] = {}
    for item in settings:
        name, sep, value = item.partition("=")
        if not sep or name not in known:
            raise ValueError(f"--amend {item!r}: expected NAME=VALUE with NAME one of {sorted(known)}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise ValueError(f"--amend {item!r}: value {value!r} is not a number") from None
    t0 = time.time()
    # a gain the record predates takes the value it had before it was added (ADDED_GAINS)
    before_g = recorded_gains(record["best"]["gains"], f"{path}: best.gains")
    after_g = dataclasses.replace(before_g, **changes)
    envs = make_envs(record["episodes_per_configuration"], record["limit_episodes_per_configuration"])
    before, after = evaluate(before_g, envs), evaluate(after_g, envs)
    gain, se = improvement(after, before)
    record.setdefault("amendments", []).append({
        "command": " ".join(["python -m agents.tune_analytic", *argv]),
        "set": changes,
        "before": entry(before_g, before),
        "after": entry(after_g, after),
        "improvement": gain,
        "improvement_se": se,
        "wall_clock_s": round(time.time() - t0, 1),
    })
    record["best"] = entry(after_g, after)
    path.write_text(json.dumps(record, indent=1))
    print(f"objective {before['objective']:.4f} -> {after['objective']:.4f} ({gain:+.4f} +- {se:.4f}); "
          f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=256, help="training episodes per configuration")
    ap.add_argument("--rounds", type=int, default=2, help="coordinate-search passes")
    ap.add_argument("--limit-episodes", type=int, default=0,
                    help="episodes per configuration of the limit-handling set (LIMIT_CURRICULUM; "
                         "seeds from 20000), added to the objective (0: none)")
    ap.add_argument("--out", type=Path, default=Path("agents/results/analytic_tuning.json"))
    ap.add_argument("--accept-z", type=float, default=0.0,
                    help="standard errors the paired improvement must exceed to accept a candidate "
                         "(0: any improvement of the objective, the rule of the committed record)")
    ap.add_argument("--amend", action="append", default=[], metavar="NAME=VALUE",
                    help="instead of searching: set a gain that is not searched (e.g. yaw_deadband, set from "
                         "the sensor noise) on the best of the record at --out, evaluate both on the record's "
                         "episodes and append the amendment to the record (its best becomes the amended gains)")
    args = ap.parse_args(argv)
    argv = list(sys.argv[1:] if argv is None else argv)
    t0 = time.time()
    if args.amend:
        amend(args.out, args.amend, argv)
        return
    if args.episodes < 2 or args.limit_episodes < 0:
        raise ValueError(f"--episodes={args.episodes} must be >= 2 and --limit-episodes={args.limit_episodes} >= 0")
    envs = make_envs(args.episodes, args.limit_episodes)
    best = START_GAINS
    best_eval = evaluate(best, envs)

    history = [entry(best, best_eval)]
    print(f"start objective {best_eval['objective']:.4f}")
    for rnd in range(args.rounds):
        for name, grid in GRIDS.items():
            for value in grid:
                if value == getattr(best, name):
                    continue
                cand = dataclasses.replace(best, **{name: value})
                ev = evaluate(cand, envs)
                gain, se = improvement(ev, best_eval)
                if args.accept_z > 0:
                    accepted = gain > args.accept_z * se
                else:  # the committed record's rule: any improvement of the objective
                    accepted = ev["objective"] > best_eval["objective"] + 1e-6
                history.append(entry(cand, ev, improvement=gain, improvement_se=se, accepted=accepted))
                if accepted:
                    best, best_eval = cand, ev
                    print(f"round {rnd} {name}={value}: objective {ev['objective']:.4f} "
                          f"(+{gain:.4f} +- {se:.4f})", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "command": " ".join(["python -m agents.tune_analytic", *argv]),
        "acceptance": (f"paired per-episode improvement > {args.accept_z} standard errors" if args.accept_z > 0
                       else "any improvement of the objective"),
        "objective": "sum over configurations (and episode sets) of (the reward per step of the full episode - "
        f"{SPIN_PENALTY} x the spin-out rate - {OUTSIDE_PENALTY} x the share of steps outside S_c) "
        "on random training episodes",
        "configurations": [f"{v}/{a}" for v, a in CONFIGS],
        "episodes_per_configuration": args.episodes,
        "seeds": f"{SEED0}..{SEED0 + args.episodes - 1}",
        "limit_episodes_per_configuration": args.limit_episodes,
        "limit_curriculum": dataclasses.asdict(LIMIT_CURRICULUM) if args.limit_episodes else None,
        "limit_seeds": f"{LIMIT_SEED0}..{LIMIT_SEED0 + args.limit_episodes - 1}" if args.limit_episodes else None,
        "best": entry(best, best_eval),
        "default_start": history[0],
        "candidates": history,
        "wall_clock_s": round(time.time() - t0, 1),
    }
    args.out.write_text(json.dumps(record, indent=1))
    print(json.dumps(record["best"], indent=1))
    print(f"wrote {args.out} ({len(history)} candidates, {record['wall_clock_s']} s)")


if __name__ == "__main__":
    main()
