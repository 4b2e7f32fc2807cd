"""``fourws headroom``: how far below AnalyticFourWS can the time outside S_c go on a maneuver,
with the same actuators, for a controller that knew everything in advance? The foresight
bounds the goal criterion is set from.

    fourws headroom                                   # sedan and 4wdev, the goal cases, seeds 0..2
    fourws headroom --seeds 3 --out agents/results    # regenerate the committed record
    fourws headroom --vehicle sedan --scenario fmvss126_swd --seeds 1

For one maneuver, vehicle and noise seed, :func:`search` looks for an **open-loop** action
sequence (the front overlay and the rear steer, through the env's actuator model) that
minimizes the benchmark's time outside S_c under its yaw-tracking criterion (yaw RMSE <= 1.1 x
AnalyticFourWS's on the sedan, 1.65 x on another car; a penalty on the excess), starting from
the actions AnalyticFourWS applied on that run: applied action = clip(baseline's recorded
action + delta(t), -1, 1), delta piecewise linear between knots, found by the cross-entropy
method (every candidate drives the same seed, so the search sees no noise). On the
friction-change maneuvers the correction starts at the change (no controller sees it
coming); from then on it knows the maneuver, the new friction and the plant, which no causal
controller does. What it finds is an *upper* bound on the least time outside with foresight
(a better search could find less); the bound of a case is the least over a portfolio of
searches (:data:`PORTFOLIO`), per seed, averaged over the seeds.

Writes ``<out>/headroom.json`` (the record: settings, per seed the baseline's figures, every
search's result and the bound) and ``headroom_bounds.md``; the benchmark reads
``agents/results/headroom.json`` for the restated time-outside criterion
(:func:`agents.eval.report.time_outside_limit`). The earlier single searches and what they
showed are in ``agents/results/headroom.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True)
class SearchSettings:
    """One search of the portfolio (:func:`search`'s arguments).

    :param generations: generations
    :param population: candidates per generation (elite: an eighth)
    :param knot_s: spacing of the correction's knots [s]
    :param init_std: initial std of the correction [action units]
    :param smoothing: share of the elite statistics in each update (1: plain CEM)
    :param rng_seed: the search's own seed
    """

    generations: int
    population: int
    knot_s: float
    init_std: float
    smoothing: float
    rng_seed: int


# Started at the baseline (narrow), and twice wide (any action sequence within reach of the
# first generations; the widest searches of agents/results/headroom.md found the least time
# outside on the sedan's FMVSS 126)
PORTFOLIO = (
    SearchSettings(40, 128, 0.1, 0.3, 1.0, 0),
    SearchSettings(60, 256, 0.2, 1.5, 1.0, 11),
    SearchSettings(60, 256, 0.15, 1.5, 1.0, 13),
)
QUICK = (SearchSettings(4, 16, 0.2, 0.3, 1.0, 0),)
YAW_RATIO = 1.1  # the yaw criterion on the trained vehicle (x 1.5 on an unseen one)


def bounds_record(
    vehicles: Sequence[str], cases: Sequence[str], seeds: Sequence[int], portfolio: Sequence[SearchSettings],
    command: str, log: Any = print,
) -> dict[str, Any]:
    """The foresight bounds: for each vehicle, case and noise seed the least time outside S_c
    any search of ``portfolio`` reaches within the yaw criterion (yaw RMSE <= 1.1 x the
    baseline's, x 1.5 on a vehicle other than the sedan); a case's bound is its mean over the
    seeds (as the benchmark's time outside is). The record stores the baseline's own figures
    of every run, so that a change of the plant, the envelope or the baseline shows."""
    from agents.eval.report import tolerance_factor

    t0 = time.time()
    bounds: dict[str, dict[str, Any]] = {}
    for veh in vehicles:
        ratio = YAW_RATIO * tolerance_factor("trained" if veh == TRAINED_VEHICLE else "unseen")
        for sc in cases:
            per_seed: list[dict[str, Any]] = []
            for noise_seed in seeds:
                tried = []
                for st in portfolio:
                    r = search(veh, sc, noise_seed, st.population, max(2, st.population // 8), st.generations,
                               st.knot_s, ratio, rng_seed=st.rng_seed, init_std=st.init_std, smoothing=st.smoothing)
                    tried.append(float(r["best"]["time_outside"]))
                    log(f"{veh} {sc} seed {noise_seed} {st}: baseline {100 * r['baseline']['time_outside']:.1f} % "
                        f"-> {100 * tried[-1]:.1f} %")
                per_seed.append({
                    "seed": int(noise_seed),
                    "baseline_time_outside": float(r["baseline"]["time_outside"]),
                    "baseline_yaw_rmse": float(r["baseline"]["yaw_rmse"]),
                    "searches": tried,
                    "bound": min(tried),
                })
            bounds.setdefault(veh, {})[sc] = {
                "bound": float(np.mean([float(p["bound"]) for p in per_seed])),
                "baseline_time_outside": float(np.mean([float(p["baseline_time_outside"]) for p in per_seed])),
                "yaw_ratio": ratio,
                "per_seed": per_seed,
            }
    return {
        "command": command,
        "generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "seeds": [int(s) for s in seeds],
        "portfolio": [dataclasses.asdict(st) for st in portfolio],
        "bounds": bounds,
        "wall_clock_s": round(time.time() - t0, 1),
    }


def record_markdown(record: dict[str, Any]) -> list[str]:
    from agents.eval.report import time_outside_limit

    lines = [
        "| vehicle | case | AnalyticFourWS | foresight bound | limit (restated) | per seed: baseline -> bound |",
        "|---|---|---:|---:|---:|---|",
    ]
    for veh, cases in record["bounds"].items():
        role = "trained" if veh == TRAINED_VEHICLE else "unseen"
        for sc, c in cases.items():
            b, bound = c["baseline_time_outside"], c["bound"]
            seeds = ", ".join(
                f"{100 * p['baseline_time_outside']:.1f} -> {100 * p['bound']:.1f}" for p in c["per_seed"]
            )
            lines.append(f"| {veh} | {sc} | {100 * b:.1f} % | {100 * bound:.1f} % | "
                         f"{100 * time_outside_limit(b, bound, role):.1f} % | {seeds} |")
    return lines


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_vehicle(p, ("sedan", "4wdev"))
    p.add_argument("--scenario", action="append", default=[], metavar="NAME",
                   help=f"named scenario; repeatable (default: {', '.join(DEFAULT_CASES)})")
    add_seeds(p, "3", "sensor-noise seeds searched (each with the whole portfolio)")
    p.add_argument("--quick", action="store_true", help="one tiny search per case (a smoke test, not a bound)")
    add_out(p, "runs/headroom", "folder of headroom.json (agents/results holds the committed record)")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws headroom") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


def run(args: argparse.Namespace, command: str) -> int:
    vehicles = args.vehicle or ["sedan", "4wdev"]
    cases = args.scenario or list(DEFAULT_CASES)
    record = bounds_record(vehicles, cases, args.seeds, QUICK if args.quick else PORTFOLIO, command)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "headroom.json").write_text(json.dumps(record, indent=1))
    lines = record_markdown(record)
    (args.out / "headroom_bounds.md").write_text(
        f"`{command}` in {record['wall_clock_s']:.0f} s (noise seeds {record['seeds']}):\n\n" + "\n".join(lines) + "\n"
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.headroom"))
