"""Throughput of the physics and of FourWS-v0 against reference environments, in one run.

    fourws throughput [--repeats 5] [--quick]

Pins the process to one CPU core (os.sched_setaffinity) so that every figure is one core's.
Prints medians over ``--repeats`` timed runs (the ratio columns compare medians measured in
this same run; machines here are noisy):

* physics step (actuators + RK4 + tires, then sensors + EKF) for N = 1 and N = 4096 vehicles,
  through the batched numba kernels the envs use (no Python per vehicle);
* FourWS-v0 through ``gym.make`` (default wrappers; actions pre-sampled), single env;
* FourWS-v0's native vector env at N = 64, 1024, 4096 (env-steps/s = N x steps/s);
* highway-env ``lane-keeping-v0`` and Gymnasium ``CartPole-v1`` (single), and CartPole's
  native vector env (``vectorization_mode="vector_entry_point"``) at N = 4096.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers lane-keeping-v0)
import numpy as np

import fourws_gym  # noqa: F401  (registers the envs)
from agents.common.cli import parser, run_main
from fourws_gym.params import EKFParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics.ekf import ekf_batch
from fourws_gym.physics.vehicle import step_batch


def _median_rate(fn: Callable[[], int], repeats: int, min_time: float) -> float:
    """Median over repeats of (work units / second); each repeat runs >= min_time."""
    fn()  # warm up (JIT, caches)
    rates = []
    for _ in range(repeats):
        n = 0
        t0 = time.perf_counter()
        while True:
            n += fn()
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        rates.append(n / dt)
    return statistics.median(rates)


def physics_rate(n: int, repeats: int, min_time: float) -> float:
    """Vehicle-steps/s of plant step + EKF for ``n`` vehicles."""
    veh = load_vehicle("sedan")
    p = np.ascontiguousarray(np.repeat(veh.to_array()[None], n, 0))
    x = np.zeros((n, L.NX))
    x[:, L.X_VX] = 20.0
    act = np.zeros((n, L.NA))
    cmd = np.zeros((n, L.NA))
    cmd[:, L.A_REAR] = 0.01
    dfd = np.full(n, 0.03)
    vt = np.full(n, 20.0)
    ap = np.zeros(n)
    mu = np.full(n, 0.8)
    out = np.zeros((n, L.NO))
    ekf = EKFParams()
    q = np.ascontiguousarray(np.diag(ekf.Q))  # beta, r, v_x, stiffness scale theta
    rr = np.square(np.array(ekf.measurement_noise_std))
    xh = np.zeros((n, 4))
    xh[:, 2] = 20.0
    xh[:, 3] = 1.0
    P = np.repeat(ekf.P0[None], n, 0)
    u = np.zeros((n, 4))
    z = np.zeros((n, 2))
    innovation = np.zeros(n)
    steps = max(1, 20_000 // n)

    def run() -> int:
        for _ in range(steps):
            step_batch(x, act, cmd, dfd, vt, ap, mu, p, 0.01, 1, out)
            z[:, 0] = out[:, L.O_AY]
            z[:, 1] = x[:, L.X_R]
            ekf_batch(xh, P, u, u, z, mu, p, q, rr, 0.01, innovation)
        return steps * n

    return _median_rate(run, repeats, min_time)


def single_env_rate(env_id: str, repeats: int, min_time: float, **kwargs: Any) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(2000)]

    def run() -> int:
        for a in actions:
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()
        return len(actions)

    rate = _median_rate(run, repeats, min_time)
    env.close()
    return rate


def vector_env_rate(env_id: str, n: int, repeats: int, min_time: float) -> float:
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = venv.action_space.shape
    if isinstance(venv.action_space, gym.spaces.MultiDiscrete):
        actions = [rng.integers(0, 2, size=shape) for _ in range(8)]
    else:
        actions = [rng.uniform(-1, 1, size=shape).astype(np.float32) for _ in range(8)]
    steps = max(4, 40_000 // n)

    def run() -> int:
        for k in range(steps):
            venv.step(actions[k % 8])
        return steps * n

    rate = _median_rate(run, repeats, min_time)
    venv.close()
    return rate


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--min-time", type=float, default=0.5, help="seconds per timed repeat")
    p.add_argument("--quick", action="store_true", help="repeats 2, min-time 0.2 (smoke test)")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws throughput") -> int:
    return run_main(build_parser, run, argv, prog)


def run(args: argparse.Namespace) -> int:
    if args.quick:
        args.repeats, args.min_time = 2, 0.2
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    r, t = args.repeats, args.min_time
    rows: list[tuple[str, str, float]] = []
    rows.append(("physics step + EKF, N = 1", "vehicle-steps/s", physics_rate(1, r, t)))
    rows.append(("physics step + EKF, N = 4096", "vehicle-steps/s", physics_rate(4096, r, t)))
    fourws = single_env_rate("FourWS-v0", r, t)
    rows.append(("FourWS-v0 (gym.make, single)", "steps/s", fourws))
    for n in (64, 1024, 4096):
        rows.append((f"FourWS-v0 vector env, N = {n}", "env-steps/s", vector_env_rate("FourWS-v0", n, r, t)))
    lk = single_env_rate("lane-keeping-v0", r, t)
    rows.append(("highway-env lane-keeping-v0 (single)", "steps/s", lk))
    cp = single_env_rate("CartPole-v1", r, t)
    rows.append(("Gymnasium CartPole-v1 (single)", "steps/s", cp))
    rows.append(
        ("Gymnasium CartPole-v1 vector env, N = 4096", "env-steps/s", vector_env_rate("CartPole-v1", 4096, r, t))
    )
    print(f"one CPU core, medians of {r} runs of >= {t} s")
    print(f"| {'what':44s} | {'unit':15s} | {'median':>12s} |")
    print(f"|{'-' * 46}|{'-' * 17}|{'-' * 14}|")
    for what, unit, rate in rows:
        print(f"| {what:44s} | {unit:15s} | {rate:12,.0f} |")
    print(f"\nFourWS-v0 single / lane-keeping-v0: {fourws / lk:.1f}x; / CartPole-v1: {fourws / cp:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.throughput"))
