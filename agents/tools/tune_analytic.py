"""``fourws tune-analytic``: tune AnalyticFourWS's gains on the *training* distribution
(never the evaluation suite).

    fourws tune-analytic --episodes 1024 --limit-episodes 512 [--out runs/tune_analytic]
    fourws tune-analytic --amend yaw_deadband=0.005 --record agents/results/analytic_tuning.json

Objective: :data:`OBJECTIVE`, the shared training objective (:mod:`agents.common.objective`:
reward per step - ``cost_weight`` x the share of steps outside S_c - ``spin_weight`` x spun,
per episode) with a spin-out costing 30 and the share outside 1, averaged over ``--episodes``
random training episodes (plant randomization on, fixed seeds 10 000.. so that candidates
are compared on the same episodes) and summed over the configurations the benchmark uses:
the sedan and the 4WDEV with front overlay + rear steer, and the 4WDEV with the yaw moment
too. With ``--limit-episodes`` the same three also drive a limit-handling set of the
training curriculum (:data:`LIMIT_CURRICULUM`: steering amplitudes uniform in 2.5-4.5x the
linear steer for mu g, coasting in half the episodes): the default curriculum has ~12 % of
its episodes above 3.5x, so an objective on it alone barely sees the high-amplitude
spin-outs a stability control is for.

Search: coordinate search from :data:`START_GAINS` (the gains before any tuning), each gain
in turn over its grid (:data:`GRIDS`), ``--rounds`` passes. A candidate replaces the best if
its objective is higher (or, with ``--accept-z``, if its paired per-episode improvement
exceeds that many standard errors). Candidates differ by ~0.01 while one spun episode in
256 moves the objective by 0.12, so use ``--episodes`` >= 1024.

The record (every candidate's objective, time outside S_c, spin-out rate and yaw RMSE) is
written to ``<out>/analytic_tuning.json``; the committed one is
``agents/results/analytic_tuning.json`` (``--episodes 1024 --limit-episodes 512``, then
``--amend yaw_deadband=0.005``: a gain the search does not tune, set from the gyro's noise),
and AnalyticGains' defaults are its ``best`` entry (tests/test_controllers.py checks they
agree). That record was computed before the objective was shared: its reward term was the
reward per step of the *full* episode (a spun-out episode earned nothing for the steps it
did not drive), where the shared objective averages over the steps driven; with a spin-out
costing 30 reward-steps either way, no spin can pay, but a re-run's figures differ slightly.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import add_out, parser, run_main
from agents.common.objective import Objective, episode_stats, validation_metrics
from agents.common.rundir import atomic_write_text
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
# the tuning objective: the shared one with a spin-out costing 30 (reward per step ~1, so no
# spin is ever worth it) and the share of steps outside S_c costing 1
OBJECTIVE = Objective(cost_weight=1.0, spin_weight=30.0)
# The limit-handling set (``--limit-episodes``): the training curriculum with its steering
# amplitudes drawn uniformly between 2.5x and 4.5x the linear steer for mu g instead of skewed
# towards small ones, and the throttle released at the start of steering in half the episodes
# instead of a quarter. The default curriculum puts ~12 % of its episodes above 3.5x, where a
# stability control earns its keep, so its objective barely sees spin-outs there.
LIMIT_CURRICULUM = Curriculum(steer_level=(2.5, 4.5), steer_level_skew=1.0, coast_probability=0.5)


def score_rollout(roll: Any, objective: Objective = OBJECTIVE) -> tuple[dict[str, float], np.ndarray]:
    """One configuration's figures (:func:`~agents.common.objective.validation_metrics`) and
    its per-episode objective."""
    return validation_metrics(roll, objective), objective.per_episode(episode_stats(roll))


def evaluate(gains: AnalyticGains, envs: dict[tuple[str, str, str], FourWSVectorEnv]) -> dict[str, Any]:
    """Objective and diagnostics of one gain set; ``envs`` is keyed by (episode set, vehicle,
    actuators). The objective is :data:`OBJECTIVE` per episode (:mod:`agents.common.objective`),
    averaged over each configuration's episodes and summed over the configurations."""
    total = 0.0
    per_set: dict[str, Any] = {}
    detail = {}
    for (eset, veh, act), env in envs.items():
        ctrl = AnalyticFourWS(veh, act, gains)
        roll = rollout(ctrl, env, seed=SEED0 if eset == "training" else LIMIT_SEED0)
        key = f"{veh}/{act}" if eset == "training" else f"{eset}:{veh}/{act}"
        detail[key], per_episode = score_rollout(roll)
        total += float(per_episode.mean())
        per_set[eset] = per_set.get(eset, 0.0) + per_episode
    # paired per episode index within a set (summed over the configurations)
    return {"objective": total, "detail": detail, "per_episode": {k: np.asarray(v) for k, v in per_set.items()}}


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
        "command": " ".join(["fourws tune-analytic", *argv]),
        "set": changes,
        "before": entry(before_g, before),
        "after": entry(after_g, after),
        "improvement": gain,
        "improvement_se": se,
        "wall_clock_s": round(time.time() - t0, 1),
    })
    record["best"] = entry(after_g, after)
    atomic_write_text(path, json.dumps(record, indent=1))
    print(f"objective {before['objective']:.4f} -> {after['objective']:.4f} ({gain:+.4f} +- {se:.4f}); "
          f"wrote {path}")


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--episodes", type=int, default=256, help="training episodes per configuration")
    p.add_argument("--rounds", type=int, default=2, help="coordinate-search passes")
    p.add_argument("--limit-episodes", type=int, default=0,
                   help="episodes per configuration of the limit-handling set (LIMIT_CURRICULUM; "
                        "seeds from 20000), added to the objective (0: none)")
    add_out(p, "runs/tune_analytic", "folder of the record analytic_tuning.json")
    p.add_argument("--accept-z", type=float, default=0.0,
                   help="standard errors the paired improvement must exceed to accept a candidate "
                        "(0: any improvement of the objective, the rule of the committed record)")
    p.add_argument("--amend", action="append", default=[], metavar="NAME=VALUE",
                   help="instead of searching: set a gain that is not searched (e.g. yaw_deadband, set from "
                        "the sensor noise) on the best of the record --record, evaluate both on the record's "
                        "episodes and append the amendment to it (its best becomes the amended gains)")
    p.add_argument("--record", type=Path, metavar="JSON",
                   help="with --amend: the record to amend in place (e.g. agents/results/analytic_tuning.json)")
    return p


def run(args: argparse.Namespace, argv: list[str]) -> int:
    t0 = time.time()
    if args.amend:
        if args.record is None:
            raise ValueError("--amend changes a record in place: name it with --record FILE.json")
        amend(args.record, args.amend, argv)
        return 0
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
    args.out.mkdir(parents=True, exist_ok=True)
    out = args.out / "analytic_tuning.json"
    record = {
        "command": " ".join(["fourws tune-analytic", *argv]),
        "acceptance": (f"paired per-episode improvement > {args.accept_z} standard errors" if args.accept_z > 0
                       else "any improvement of the objective"),
        "objective": "sum over configurations (and episode sets) of the mean per-episode objective "
        f"(reward per step - {OBJECTIVE.cost_weight} x the share of steps outside S_c - {OBJECTIVE.spin_weight} "
        "x spun; agents.common.objective) on random training episodes",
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
    atomic_write_text(out, json.dumps(record, indent=1))
    print(json.dumps(record["best"], indent=1))
    print(f"wrote {out} ({len(history)} candidates, {record['wall_clock_s']} s)")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws tune-analytic") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, argv), argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.tune_analytic"))
