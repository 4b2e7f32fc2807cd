"""Steps per second of FourWSTrack-v0 and of highway-env's racetrack-v0, in one run, one core.

    fourws throughput-track                 # 5 repeats each, medians
    fourws throughput-track --repeats 7 --steps 5000 --racetrack-steps 150

Both envs are made with ``gym.make`` (default configurations, the wrappers gym.make adds),
actions are sampled before the timing (``action_space.sample()`` with a fixed seed), nothing is
rendered, and an episode that ends is reset inside the timed loop (resets count). The process
is pinned to one CPU core (``os.sched_setaffinity``) and numba runs one thread.
Each repeat times ``--steps`` (ours) or ``--racetrack-steps`` (racetrack-v0) env steps after a
short warm-up; the table gives the median, min and max over the repeats, and the ratio of the
medians. One env step is 1/policy_frequency of simulated time: 0.05 s for FourWSTrack-v0
(5 physics steps at 100 Hz), 0.2 s for racetrack-v0 (3 simulation steps at 15 Hz); the table
also gives simulated seconds per wall-clock second.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from collections.abc import Sequence

import gymnasium as gym
import numba

import fourws_gym  # noqa: F401  (registers FourWSTrack-v0)
from agents.common.cli import parser, run_main


def pin_to_one_core() -> int | None:
    """Pin this process to one CPU core (the first it may use); its number, or None."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def steps_per_second(env_id: str, n_steps: int, repeats: int, warmup: int, seed: int = 0
                     ) -> tuple[list[float], float]:
    """Env steps per wall-clock second of each repeat, and the simulated time per step [s]."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps + warmup)]
    cfg = getattr(env.unwrapped, "config")  # noqa: B009  (highway-env's config dict)
    sim_dt = 1.0 / float(cfg["policy_frequency"])
    rates = []
    for _ in range(repeats):
        env.reset(seed=seed)
        for a in actions[:warmup]:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        t0 = time.perf_counter()
        for a in actions[warmup:]:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(n_steps / (time.perf_counter() - t0))
    env.close()
    return rates, sim_dt


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--steps", type=int, default=5000, help="FourWSTrack-v0 steps per repeat")
    p.add_argument("--racetrack-steps", type=int, default=100, help="racetrack-v0 steps per repeat")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws throughput-track") -> int:
    return run_main(build_parser, lambda a: (measure(a), 0)[1], argv, prog)


def measure(args: argparse.Namespace) -> dict[str, float]:
    """Time both envs; print the table; return the medians and their ratios."""
    core = pin_to_one_core()
    # one thread through the runtime API: changing NUMBA_NUM_THREADS in os.environ once numba's
    # threads are up breaks every later compile in the process (numba reloads its config)
    numba.set_num_threads(1)
    warnings.filterwarnings("ignore")  # racetrack-v0's "out of date" deprecation notice
    import highway_env  # noqa: F401  (registers racetrack-v0)

    ours, dt_ours = steps_per_second("FourWSTrack-v0", args.steps, args.repeats, warmup=200)
    theirs, dt_theirs = steps_per_second("racetrack-v0", args.racetrack_steps, args.repeats,
                                         warmup=5)
    rows = [("FourWSTrack-v0", ours, dt_ours, args.steps),
            ("racetrack-v0 (highway-env)", theirs, dt_theirs, args.racetrack_steps)]
    print(f"one core ({'core ' + str(core) if core is not None else 'not pinned'}), "
          f"{args.repeats} repeats, gym.make defaults, pre-sampled actions, no rendering")
    print(f"{'env':28s} {'steps/repeat':>12s} {'median steps/s':>15s} {'min':>10s} "
          f"{'max':>10s} {'sim s / step':>12s} {'sim s / wall s':>15s}")
    med = {}
    for name, rates, dt, n in rows:
        m = statistics.median(rates)
        med[name] = m
        print(f"{name:28s} {n:12d} {m:15.0f} {min(rates):10.0f} {max(rates):10.0f} "
              f"{dt:12.3f} {m * dt:15.1f}")
    ratio = med["FourWSTrack-v0"] / med["racetrack-v0 (highway-env)"]
    sim_ratio = ratio * dt_ours / dt_theirs
    print(f"ratio of the medians (steps/s): {ratio:.0f}x; of simulated time per wall second: "
          f"{sim_ratio:.0f}x")
    return {"fourws_track": med["FourWSTrack-v0"],
            "racetrack": med["racetrack-v0 (highway-env)"], "ratio": ratio,
            "sim_time_ratio": sim_ratio}


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.throughput_track"))
