"""``fourws throughput``: steps per second of the physics, FourWS-v0, the baseline, the ES
training loop and SB3's PPO against reference environments, in one run.

    fourws throughput [--repeats 5] [--quick] [--out DIR]

One-core rows run pinned to one CPU core (os.sched_setaffinity) with one numba thread; the
"2 cores" rows on every core the process may use with numba's threads. Medians over
``--repeats`` timed runs; the ratios compare medians of this same run (machines here are
noisy):

* physics step (actuators + RK4 + tires, then sensors + EKF) for N = 1 and N = 4096 vehicles,
  through the batched numba kernels the envs use (no Python per vehicle);
* FourWS-v0 through ``gym.make`` (default wrappers; actions pre-sampled), single env;
* FourWS-v0's native vector env at N = 64, 1024, 4096 (env-steps/s = N x steps/s), and at
  N = 4096 on 2 cores;
* AnalyticFourWS on a batch of 2080 observations (the ES batch), the compiled kernel and the
  numpy law (``predict_reference``), observations/s;
* the ES training loop of the recommended recipe (``configs/train/es_residual_multicar.yaml``:
  65 members x 32 episodes, the shipped agent's parameters perturbed), member env-steps/s of a
  whole generation: on one core, on 2 cores with numba's threads, and on 2 cores with the
  members split over 2 processes (:class:`agents.es.pool.FitnessPool`, what ``fourws train``
  does);
* stable-baselines3 PPO (8 sub-envs, n_steps 256, 10 epochs) on FourWS-v0 and on Gymnasium's
  Pendulum-v1 with the same settings, env steps/s of ``learn``;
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

import fourws_gym  # (also registers the envs)
from agents.common.cli import add_out, parser, run_main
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


def analytic_rate(n: int, repeats: int, min_time: float, reference: bool = False) -> float:
    """Observations/s of AnalyticFourWS on a batch of ``n`` closed-loop observations (the
    compiled kernel, or with ``reference`` the numpy law)."""
    from fourws_gym.controllers import AnalyticFourWS

    env = fourws_gym.FourWSVectorEnv(n, scenario="random")
    ctrl = AnalyticFourWS("sedan")
    obs, _ = env.reset(seed=0)
    for _ in range(150):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    env.close()
    fn = ctrl.predict_reference if reference else (lambda o: ctrl.predict(o)[0])

    def run() -> int:
        fn(obs)
        return n

    return _median_rate(run, repeats, min_time)


def es_loop_rate(repeats: int, workers: int = 1) -> float | None:
    """Member env-steps/s of one generation of the recommended ES recipe (None without the
    checkout's configs/): in this process (``workers`` = 1, on numba's threads), or with the
    members split over ``workers`` processes (:class:`agents.es.pool.FitnessPool`, what
    ``fourws train`` does on several cores)."""
    from pathlib import Path

    from agents.common.validation import make_env
    from agents.es.fitness import population_fitness_forked
    from agents.es.policy import MLPResidual
    from agents.es.pool import FitnessPool
    from agents.es.settings import settings
    from agents.es.train import TRAIN_SEED
    from agents.loading import PRETRAINED
    from agents.train import load_config

    path = Path(__file__).resolve().parents[2] / "configs" / "train" / "es_residual_multicar.yaml"
    if not path.exists():
        return None
    cfg = load_config(path)
    s = settings(cfg.algo_kwargs)
    env = make_env(cfg, s.population * s.episodes)
    pol = MLPResidual.load(PRETRAINED / "es_residual_multicar_sedan")
    eps = np.random.default_rng(0).standard_normal((s.pairs, pol.theta.size))
    thetas = np.concatenate([pol.theta + s.sigma * eps, pol.theta - s.sigma * eps, pol.theta[None]])
    pool = FitnessPool(cfg, s.population, s.episodes, workers) if workers > 1 else None
    rates = []
    try:
        for k in range(repeats + (1 if pool else 0)):  # a pool's first generation starts its workers
            seeds = TRAIN_SEED + (100 + k) * s.episodes + np.arange(s.episodes)
            t0 = time.perf_counter()
            if pool is not None:
                res = pool(thetas, pol.mu, pol.sd, s, 2, seeds, pol.gate, cfg.objective)
            else:
                res = population_fitness_forked(env, thetas, pol.mu, pol.sd, s, 2, seeds, pol.gate, cfg.objective)
            if pool is None or k > 0:
                rates.append(float(res["steps"].sum()) / (time.perf_counter() - t0))
    finally:
        if pool is not None:
            pool.close()
        env.close()
    return statistics.median(rates)


def ppo_rate(env_id: str, steps: int, repeats: int) -> float:
    """Env steps/s of SB3 PPO's ``learn`` (8 sub-envs, n_steps 256, batch 256, 10 epochs)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    rates = []
    for k in range(repeats):
        venv = make_vec_env(env_id, n_envs=8, seed=k)
        model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=10, seed=k, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(steps)
        rates.append(steps / (time.perf_counter() - t0))
        venv.close()
    return statistics.median(rates)


def _one_core() -> None:
    import numba

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(_ALL_CORES)[0]})
    numba.set_num_threads(1)


def _all_cores() -> int:
    import numba

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, _ALL_CORES)
    numba.set_num_threads(min(len(_ALL_CORES), int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    return int(numba.get_num_threads())


_ALL_CORES: set[int] = set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else {0}


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--min-time", type=float, default=0.5, help="seconds per timed repeat")
    p.add_argument("--quick", action="store_true", help="repeats 2, min-time 0.2, no ES loop or PPO (smoke test)")
    add_out(p, None, "also write throughput.json into this folder")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws throughput") -> int:
    return run_main(build_parser, run, argv, prog)


def run(args: argparse.Namespace) -> int:
    if args.quick:
        args.repeats, args.min_time = 2, 0.2
    r, t = args.repeats, args.min_time
    rows: list[tuple[str, str, float]] = []
    _one_core()
    rows.append(("physics step + EKF, N = 1", "vehicle-steps/s", physics_rate(1, r, t)))
    rows.append(("physics step + EKF, N = 4096", "vehicle-steps/s", physics_rate(4096, r, t)))
    fourws = single_env_rate("FourWS-v0", r, t)
    rows.append(("FourWS-v0 (gym.make, single)", "steps/s", fourws))
    for n in (64, 1024, 4096):
        rows.append((f"FourWS-v0 vector env, N = {n}", "env-steps/s", vector_env_rate("FourWS-v0", n, r, t)))
    rows.append(("AnalyticFourWS, N = 2080, compiled", "observations/s", analytic_rate(2080, r, t)))
    rows.append(("AnalyticFourWS, N = 2080, numpy law", "observations/s", analytic_rate(2080, r, t, True)))
    if not args.quick:
        es1 = es_loop_rate(max(2, r // 2))
        if es1 is not None:
            rows.append(("ES training loop (recommended recipe)", "member env-steps/s", es1))
        rows.append(("SB3 PPO on FourWS-v0", "env-steps/s", ppo_rate("FourWS-v0", 8 * 256 * 4, max(2, r // 2))))
        rows.append(("SB3 PPO on Pendulum-v1", "env-steps/s", ppo_rate("Pendulum-v1", 8 * 256 * 4, max(2, r // 2))))
    lk = single_env_rate("lane-keeping-v0", r, t)
    rows.append(("highway-env lane-keeping-v0 (single)", "steps/s", lk))
    cp = single_env_rate("CartPole-v1", r, t)
    rows.append(("Gymnasium CartPole-v1 (single)", "steps/s", cp))
    rows.append(
        ("Gymnasium CartPole-v1 vector env, N = 4096", "env-steps/s", vector_env_rate("CartPole-v1", 4096, r, t))
    )
    cores = _all_cores()
    if cores > 1:
        rows.append((f"FourWS-v0 vector env, N = 4096, {cores} cores", "env-steps/s",
                     vector_env_rate("FourWS-v0", 4096, r, t)))
        if not args.quick:
            es2 = es_loop_rate(max(2, r // 2))
            if es2 is not None:
                rows.append((f"ES training loop, {cores} cores, numba threads", "member env-steps/s", es2))
            esp = es_loop_rate(max(2, r // 2), workers=cores)
            if esp is not None:
                rows.append((f"ES training loop, {cores} processes (fourws train)", "member env-steps/s", esp))
    print(f"medians of {r} runs of >= {t} s; one CPU core unless a row says otherwise")
    print(f"| {'what':52s} | {'unit':18s} | {'median':>12s} |")
    print(f"|{'-' * 54}|{'-' * 20}|{'-' * 14}|")
    for what, unit, rate in rows:
        print(f"| {what:52s} | {unit:18s} | {rate:12,.0f} |")
    med = {what: rate for what, _, rate in rows}
    print(f"\nFourWS-v0 single / lane-keeping-v0: {fourws / lk:.1f}x; / CartPole-v1: {fourws / cp:.2f}x")
    two = med.get(f"FourWS-v0 vector env, N = 4096, {cores} cores")
    if two:
        print(f"vector env N = 4096: {cores} cores / 1 core: {two / med['FourWS-v0 vector env, N = 4096']:.2f}x")
    if "SB3 PPO on FourWS-v0" in med:
        print(f"PPO fps FourWS-v0 / Pendulum-v1: {med['SB3 PPO on FourWS-v0'] / med['SB3 PPO on Pendulum-v1']:.2f}")
    if args.out is not None:
        import json
        import platform

        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "throughput.json").write_text(json.dumps(
            {"rows": [{"what": w, "unit": u, "median": m} for w, u, m in rows], "repeats": r,
             "machine": {"platform": platform.platform(), "cpus": os.cpu_count()}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.throughput"))
