"""Headroom: how far below AnalyticFourWS can the time outside S_c go on a maneuver, with the
same actuators, for a controller that knew everything in advance?

    fourws headroom                                   # sedan and 4wdev, the goal cases
    fourws headroom --vehicle sedan --scenario fmvss126_swd --generations 60

For one maneuver, vehicle and noise seed this searches an **open-loop** action sequence (the
front overlay and the rear steer, through the env's actuator model) that minimizes the
benchmark's time outside S_c, starting from the actions AnalyticFourWS applied on that run:
applied action = clip(baseline's recorded action + delta(t), -1, 1), delta piecewise linear
between knots every ``--knot-s`` seconds, found by the cross-entropy method (every candidate
drives the same seed, so the search sees no noise). On the friction-change maneuvers the
correction starts at the change (before it, the actions are the baseline's: no controller
sees a friction change coming); from then on it knows the maneuver, the new friction and the
plant, which no causal controller does. The figure it finds is what that foresight reaches,
an *upper* bound on the least time outside with foresight (a better search could find less);
it is not a bound on what a causal controller reaches, only a measure of the room there is.

Two searches per case:

* ``outside only``: minimize time outside (a spun-out run counts the rest as outside);
* ``with tracking``: the same under the benchmark's yaw-tracking goal criterion, yaw RMSE
  <= ``--yaw-ratio`` x AnalyticFourWS's (a penalty on the excess).

The table compares both with AnalyticFourWS and with the benchmark's goal limit for the agents
(:func:`agents.eval.report.time_outside_limit` x AnalyticFourWS: 0.5 on the sedan the agents
were trained on, 0.75 on any other vehicle). Writes
``--out`` (default ``runs/headroom/headroom.json`` and ``headroom.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.common.cli import add_out, add_seeds, add_vehicle, parser, run_main

DEFAULT_CASES = ("fmvss126_swd", "mu_jump", "friction_drop")
TRAINED_VEHICLE = "sedan"  # the shipped agents' training vehicle: every other one is "unseen"


class _Recorder:
    """Wraps a policy and records the actions it returns, step by step."""

    def __init__(self, policy: Any) -> None:
        self.policy, self.actions = policy, []  # type: ignore[var-annotated]

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        a, state = self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        self.actions.append(np.asarray(a, dtype=np.float64).copy())
        return a, state


class _OpenLoop:
    """Applies ``actions[k]`` (one row per sub-env) at the k-th step, whatever it observes."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.k = actions, 0  # (steps, n_envs, n_act)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        k = min(self.k, len(self.actions) - 1)
        self.k += 1
        return self.actions[k].astype(np.float32), state


def _metrics(policy: Any, vehicle: str, scenario: str, seed: int, n: int) -> tuple[list[Any], float]:
    """Each sub-env's episode metrics on ``scenario`` (all seeded ``seed``) and the control
    step [s]."""
    from fourws_gym.envs.vector_env import FourWSVectorEnv
    from fourws_gym.evaluation import episode_metrics, rollout
    from fourws_gym.params import load_vehicle
    from fourws_gym.scenarios import make_scenario

    man = make_scenario(scenario, load_vehicle(vehicle))
    env = FourWSVectorEnv(n, vehicle=vehicle, scenario=scenario, actuators="front_rear")
    roll = rollout(policy, env, seed=[seed] * n)
    env.close()
    steps = int(round(man.duration / roll.dt))
    return [episode_metrics(roll.episode(i), bool(roll.terminated[i]), roll.dt, steps) for i in range(n)], roll.dt


def search(vehicle: str, scenario: str, seed: int = 0, population: int = 128, elite: int = 16,
           generations: int = 40, knot_s: float = 0.1, yaw_ratio: float | None = None,
           rng_seed: int = 0, after_friction_change: bool = True, init_std: float = 0.3,
           smoothing: float = 1.0) -> dict[str, Any]:
    """Cross-entropy search of an open-loop correction to AnalyticFourWS's recorded actions.

    :param vehicle: preset name
    :param scenario: named scenario (:data:`fourws_gym.scenarios.SCENARIOS`)
    :param seed: the sensor-noise seed every candidate drives
    :param population: candidates per generation
    :param elite: candidates kept to refit the sampling distribution
    :param generations: generations of the search
    :param knot_s: spacing of the correction's knots [s]
    :param yaw_ratio: if given, yaw RMSE above ``yaw_ratio`` x the baseline's is penalized
    :param rng_seed: seed of the search
    :param after_friction_change: on a maneuver with a friction change, the correction is zero
        before it (no controller can see a friction change coming); otherwise from the start
    :param init_std: the correction's initial standard deviation [action units]; 1.0 or more
        lets the first generations reach any action sequence, not only ones near the baseline's
    :param smoothing: share of each generation's elite statistics in the new sampling mean and
        std (1: plain CEM, which collapses within ~25 generations; below 1 the std shrinks
        slower and the search explores longer)
    :return: baseline and best metrics, the search's history, the best correction at the knots
        (``knot_t_s``, ``best_correction`` (knots, actions) before the clip) and the baseline's
        actions sampled at the knot spacing
    """
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.params import load_vehicle
    from fourws_gym.scenarios import make_scenario

    man = make_scenario(scenario, load_vehicle(vehicle))
    t_free = man.friction.t_jump if after_friction_change and man.friction.t_jump < man.duration else 0.0

    rec = _Recorder(AnalyticFourWS(vehicle, "front_rear"))
    runs, dt = _metrics(rec, vehicle, scenario, seed, 1)
    base = runs[0]
    base_actions = np.stack(rec.actions)[:, 0, :]  # (steps, n_act)
    steps, n_act = base_actions.shape
    t = np.arange(steps) * dt
    knots = max(2, int(round((t[-1] - t_free) / knot_s)) + 1)
    t_knots = np.linspace(t_free, t[-1], knots)
    free = t >= t_free

    def actions_for(deltas: np.ndarray) -> np.ndarray:  # (P, knots, n_act) -> (steps, P, n_act)
        out = np.empty((steps, len(deltas), n_act))
        for p, d in enumerate(deltas):
            for j in range(n_act):
                out[:, p, j] = base_actions[:, j] + free * np.interp(t, t_knots, d[:, j])
        return np.clip(out, -1.0, 1.0)

    def cost(m: Any) -> float:
        c = m.time_outside
        if yaw_ratio is not None and not m.spin_out:
            c += 0.1 * max(0.0, m.yaw_rmse / base.yaw_rmse - yaw_ratio) / yaw_ratio
        return c

    def ok(m: Any) -> bool:
        return yaw_ratio is None or (not m.spin_out and m.yaw_rmse <= yaw_ratio * base.yaw_rmse)

    rng = np.random.default_rng(rng_seed)
    mean = np.zeros((knots, n_act))
    std = np.full((knots, n_act), init_std)
    best, best_cost, history = base, cost(base), []
    best_delta = np.zeros((knots, n_act))
    for _ in range(generations):
        deltas = mean + std * rng.standard_normal((population, knots, n_act))
        deltas[0] = mean  # the current mean is always a candidate
        ms, _ = _metrics(_OpenLoop(actions_for(deltas)), vehicle, scenario, seed, population)
        costs = np.array([cost(m) for m in ms])
        order = np.argsort(costs, kind="stable")
        top = deltas[order[:elite]]
        mean = smoothing * top.mean(axis=0) + (1.0 - smoothing) * mean
        std = np.maximum(smoothing * top.std(axis=0) + (1.0 - smoothing) * std, 0.02)
        k = int(order[0])
        if costs[k] < best_cost and ok(ms[k]):
            best, best_cost, best_delta = ms[k], float(costs[k]), deltas[k].copy()
        history.append(float(best.time_outside))
    return {"vehicle": vehicle, "scenario": scenario, "seed": seed, "baseline": base.as_dict(),
            "best": best.as_dict(), "history": history, "yaw_ratio": yaw_ratio, "correction_from_s": t_free,
            "init_std": init_std, "rng_seed": rng_seed, "smoothing": smoothing,
            "knot_t_s": t_knots.tolist(), "best_correction": best_delta.tolist(),
            "baseline_actions": base_actions[:: max(1, int(round(knot_s / dt)))].tolist()}


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_vehicle(p, ("sedan", "4wdev"))
    p.add_argument("--scenario", action="append", default=[], metavar="NAME",
                   help=f"named scenario; repeatable (default: {', '.join(DEFAULT_CASES)})")
    add_seeds(p, "1", "sensor-noise seeds searched (one search per seed)")
    p.add_argument("--generations", type=int, default=40)
    p.add_argument("--population", type=int, default=128)
    p.add_argument("--knot-s", type=float, default=0.1)
    p.add_argument("--init-std", type=float, default=0.3,
                   help="initial std of the correction [action units]; 1 or more searches globally")
    p.add_argument("--smoothing", type=float, default=1.0,
                   help="share of each generation's elite in the new mean and std (1: plain CEM)")
    p.add_argument("--seed", type=int, default=0, help="seed of the search's sampling")
    p.add_argument("--yaw-ratio", type=float, default=1.1, help="the tracking search's yaw RMSE bound")
    add_out(p, "runs/headroom")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws headroom") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


def run(args: argparse.Namespace, command: str) -> int:
    from agents.eval.report import time_outside_limit
    from fourws_gym.config import check_int, check_range

    check_int("--generations", args.generations, 1, 100_000)
    check_int("--population", args.population, 4, 100_000)
    check_range("--knot-s", args.knot_s, 0.01, 10.0)
    check_range("--yaw-ratio", args.yaw_ratio, 1.0, 100.0)
    check_range("--init-std", args.init_std, 0.01, 10.0)
    check_range("--smoothing", args.smoothing, 0.01, 1.0)
    vehicles = args.vehicle or ["sedan", "4wdev"]
    cases = args.scenario or list(DEFAULT_CASES)
    t0 = time.time()
    results = []
    for veh in vehicles:
        for sc in cases:
            for noise_seed in args.seeds:
                for ratio in (None, args.yaw_ratio):
                    r = search(veh, sc, noise_seed, args.population, max(2, args.population // 8),
                               args.generations, args.knot_s, ratio, rng_seed=args.seed, init_std=args.init_std,
                               smoothing=args.smoothing)
                    results.append(r)
                    print(f"{veh} {sc} seed {noise_seed} {'tracking' if ratio else 'outside only'}: baseline "
                          f"{100 * r['baseline']['time_outside']:.1f} % -> "
                          f"{100 * r['best']['time_outside']:.1f} %", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "headroom.json").write_text(json.dumps(results, indent=1))
    lines = [
        "# Headroom: open-loop search below AnalyticFourWS",
        "",
        f"`{command}` in "
        f"{time.time() - t0:.0f} s; noise seeds {args.seeds}, {args.generations} generations of "
        f"{args.population}, knots every {args.knot_s} s, initial std {args.init_std:g}, smoothing "
        f"{args.smoothing:g}, search seed {args.seed}. An upper bound on the least time outside S_c "
        "that foresight of the maneuver reaches with the front overlay and rear steer.",
        "",
        "| vehicle | case | seed | AnalyticFourWS | goal limit | outside only | with yaw RMSE <= "
        f"{args.yaw_ratio} x (yaw RMSE ratio) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for k in range(0, len(results), 2):
        a, b = results[k], results[k + 1]
        base = a["baseline"]["time_outside"]
        limit = time_outside_limit("trained" if a["vehicle"] == TRAINED_VEHICLE else "unseen") * base
        ratio = b["best"]["yaw_rmse"] / a["baseline"]["yaw_rmse"]
        lines.append(
            f"| {a['vehicle']} | {a['scenario']} | {a['seed']} | {100 * base:.1f} % | {100 * limit:.1f} % | "
            f"{100 * a['best']['time_outside']:.1f} % | {100 * b['best']['time_outside']:.1f} % ({ratio:.2f}) |"
        )
    (args.out / "headroom.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.headroom"))
