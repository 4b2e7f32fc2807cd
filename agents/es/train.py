"""Evolution strategies for a residual policy on AnalyticFourWS: the ``algo: es`` backend.

    fourws train --config configs/train/es_residual_multicar.yaml

Why ES and not PPO for the residual (measured; ``agents/results/recipes.md``): near
AnalyticFourWS the return differences a better residual makes are ~1e-3 per step, far below
the spread between random-curriculum episodes, and white Gaussian action noise at 100 Hz
through lagged actuators barely changes the return, so PPO's advantage estimates are noise
(residual PPO stays at the base or drifts below it). ES compares whole policies on the
*same* episodes: every member of a generation drives the same maneuvers, plants and sensor
noise (common random numbers) in one batched vector env, so the scenario spread cancels in
the fitness differences, and it needs no critic.

Method (OpenAI-ES, Salimans et al. 2017, "Evolution Strategies as a Scalable Alternative to
Reinforcement Learning"): ``pairs`` antithetic perturbations theta +- sigma eps plus the
centre, each driving the generation's ``episodes`` fresh training episodes (random
curriculum with plant randomization, seeds 5_000_000 + ...: never the validation seeds
20_000 + ... nor the benchmark's named maneuvers); fitness = the run's objective per
episode (:mod:`agents.common.objective`: reward per step - ``cost_weight`` x share of steps
outside S_c - ``spin_weight`` x spun), averaged over the episodes (or over the worst
``cvar_fraction`` of them, mixed with the mean by ``cvar_weight``); centered ranks; Adam
ascent on the rank-weighted sum of eps.

Policy: :mod:`agents.es.policy` (a mirror-symmetric tanh MLP, optionally gated).

The run directory is every backend's (:mod:`agents.common.rundir`): ``config.yaml``,
``tb/`` (TensorBoard: fitness, reward, time outside and spin rate of the centre and the
population, validation),
``eval.csv`` and ``learning_curve.png``, ``best/`` and ``final/`` (``policy.npz`` +
``config.yaml``, loadable by :func:`agents.loading.load_agent`), ``checkpoints/es_state.npz``
(theta, Adam moments, RNG state, counters; written atomically every ``resume_interval_s``;
``--resume`` continues exactly: the same final parameters as a run never stopped).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.config import ESConfig
from agents.common.objective import is_better
from agents.common.rundir import append_eval_row, atomic_path, plot_learning_curve, rewind_records
from agents.common.validation import check_env, make_env, validate_policy
from agents.es.fitness import (
    can_fork,
    centered_ranks,
    fitness_of_rollouts,
    forked_rollouts,
    member_fitness,
    population_fitness,
    population_fitness_forked,
)
from agents.es.policy import MLPResidual, gate_for, init_theta
from agents.es.pool import FitnessPool, default_workers
from agents.es.settings import ESSettings, settings
from fourws_gym.mirror import mirror_observation

__all__ = [
    "ESSettings", "can_fork", "centered_ranks", "check_config", "fitness_of_rollouts", "forked_rollouts",
    "member_fitness", "population_fitness", "population_fitness_forked", "settings", "train_es",
]

TRAIN_SEED = 5_000_000
STATS_SEED = 9_000_000
STATE_FILE = "es_state.npz"


def check_config(cfg: ESConfig, where: str) -> None:
    """The ES checks of a config beyond its schema: ``algo_kwargs`` (:class:`ESSettings`) and a
    curriculum over vehicles (every member drives each vehicle on the same episodes, so
    ``episodes`` is a multiple of their number, and the statistics see every one)."""
    s = settings(cfg.algo_kwargs, f"{where}: algo_kwargs")
    check_env(cfg, where)
    n = len(cfg.vehicles)
    if s.stats_episodes < n:
        raise ValueError(
            f"{where}: env_kwargs.vehicle lists {n} vehicles: algo_kwargs.stats_episodes={s.stats_episodes} "
            "must be at least that"
        )
    if s.episodes % n:
        raise ValueError(
            f"{where}: env_kwargs.vehicle lists {n} vehicles: algo_kwargs.episodes={s.episodes} must be "
            f"a multiple of {n} (every member drives each vehicle on the same episodes)"
        )


def observation_stats(cfg: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Observation mean and scale under the base controller (zero residual) on ``n``
    training episodes, mirror-augmented (odd components get mean 0, so the normalization
    commutes with the mirror)."""
    env = make_env(cfg, n)
    obs, _ = env.reset(seed=[STATS_SEED + k for k in range(n)])
    zero = np.zeros((n, env.single_action_space.shape[0]), dtype=np.float32)
    log = [obs.astype(np.float64)]
    done = np.zeros(n, dtype=bool)
    while not done.all():
        obs, _, term, trunc, _ = env.step(zero)
        done |= term | trunc
        log.append(obs[~done].astype(np.float64))
    env.close()
    o = np.concatenate(log)
    o = np.concatenate([o, mirror_observation(o)])
    return o.mean(axis=0), o.std(axis=0) + 1.0e-3


def _schedule(start: float, end: float | None, frac: float) -> float:
    return start if end is None else start + min(max(frac, 0.0), 1.0) * (end - start)


def _save_state(path: Path, state: dict[str, Any]) -> None:
    """Atomic: a kill during the write leaves the previous state file."""
    arrays: dict[str, Any] = {
        k: (np.asarray(json.dumps(v)) if isinstance(v, dict | list) else np.asarray(v)) for k, v in state.items()
    }
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)


def _load_state(path: Path) -> dict[str, Any]:
    try:
        z = np.load(path)
        out: dict[str, Any] = {k: z[k] for k in z.files}
    except Exception as exc:  # a damaged file must not silently restart the run
        raise ValueError(f"{path}: cannot read the ES state ({exc}); delete it to start the run over") from exc
    for k in ("rng", "best"):
        out[k] = json.loads(str(out[k]))
    return out


def train_es(cfg: ESConfig, run: Path, resume: bool = False, progress_bar: bool = True) -> Path:
    """Train (or continue) an ES residual into ``run``; returns the final policy directory.

    :param cfg: an ``algo: es`` config
    :param run: the run directory (holds config.yaml)
    :param resume: continue from ``checkpoints/es_state.npz`` when there is one
    :param progress_bar: tqdm bar over the env steps
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    s = settings(cfg.algo_kwargs)
    root = run / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    state_path = root / STATE_FILE
    env = make_env(cfg, s.population * s.episodes)
    n_act = int(env.single_action_space.shape[0])
    if resume and state_path.exists():
        st = _load_state(state_path)
        theta, m, v = st["theta"], st["adam_m"], st["adam_v"]
        mu, sd = st["mu"], st["sd"]
        gen, num_timesteps = int(st["generation"]), int(st["num_timesteps"])
        next_eval = int(st["next_eval"])
        rng = np.random.default_rng()
        rng.bit_generator.state = st["rng"]
        best = st["best"]
        rewind_records(run, num_timesteps)
        print(f"resuming {run} at generation {gen} ({num_timesteps} timesteps)", flush=True)
    else:
        rng = np.random.default_rng(cfg.seed)
        mu, sd = observation_stats(cfg, s.stats_episodes)
        if s.ignore_observations:
            from fourws_gym.spec import fourws_observation_spec

            try:
                spec = fourws_observation_spec(len(mu))
            except ValueError as exc:
                raise ValueError(f"algo_kwargs.ignore_observations: {exc} from the env stack") from exc
            for name in s.ignore_observations:
                sd[spec.index(name)] = np.inf
        theta = init_theta(rng, len(mu), s.hidden, n_act)
        m, v = np.zeros_like(theta), np.zeros_like(theta)
        gen, num_timesteps, next_eval = 0, 0, 0
        best = {"score": None}
    gate = gate_for(s.residual_gate, len(mu), s.innovation_gate, s.yaw_error_gate)
    # the members split over numba's thread count of processes (the same results for any count)
    workers = min(default_workers(), s.population) if can_fork(env) else 1
    pool = FitnessPool(cfg, s.population, s.episodes, workers) if workers > 1 else None
    serial = population_fitness_forked if can_fork(env) else population_fitness
    writer = SummaryWriter(str(run / "tb" / "es"))
    bar = tqdm(total=cfg.total_timesteps, initial=min(num_timesteps, cfg.total_timesteps), unit="step",
               unit_scale=True, disable=not progress_bar, desc="ES")
    last_save = time.monotonic()
    t0 = time.time()

    def evaluate() -> None:
        pol = MLPResidual(theta, s.hidden, mu, sd, n_act, gate)
        res = validate_policy(pol, cfg, symmetric=False)
        for k, val in res.items():
            writer.add_scalar(f"validation/{k}", val, num_timesteps)
        append_eval_row(run, num_timesteps, res)
        if is_better(res, best["score"]):
            best["score"] = res["objective"]
            pol.save(run / "best", {"generation": gen, "num_timesteps": num_timesteps})
            (run / "best" / "state.json").write_text(json.dumps({"num_timesteps": num_timesteps}))
            shutil.copy(run / "config.yaml", run / "best" / "config.yaml")

    try:
        while True:
            if num_timesteps >= next_eval:
                evaluate()
                while next_eval <= num_timesteps:
                    next_eval += cfg.eval_interval
            if num_timesteps >= cfg.total_timesteps:
                break
            if time.monotonic() - last_save >= cfg.resume_interval_s:
                _save_state(state_path, {
                    "theta": theta, "adam_m": m, "adam_v": v, "mu": mu, "sd": sd, "generation": gen,
                    "num_timesteps": num_timesteps, "next_eval": next_eval, "rng": rng.bit_generator.state,
                    "best": best,
                })
                last_save = time.monotonic()
            gen += 1
            frac = num_timesteps / cfg.total_timesteps
            lr = _schedule(s.lr, s.lr_end, frac)
            sigma = _schedule(s.sigma, s.sigma_end, frac)
            seeds = TRAIN_SEED + (cfg.seed * 1_000_000 + gen) * s.episodes + np.arange(s.episodes, dtype=np.int64)
            eps = rng.standard_normal((s.pairs, theta.size))
            thetas = np.concatenate([theta + sigma * eps, theta - sigma * eps, theta[None]])
            if pool is not None:
                res = pool(thetas, mu, sd, s, n_act, seeds, gate, cfg.objective)
            else:
                res = serial(env, thetas, mu, sd, s, n_act, seeds, gate, cfg.objective)
            w = centered_ranks(res["fitness"][:-1])
            grad = ((w[: s.pairs] - w[s.pairs :])[:, None] * eps).sum(axis=0) / (2 * s.pairs * sigma)
            m = 0.9 * m + 0.1 * grad
            v = 0.999 * v + 0.001 * grad**2
            step = lr * (m / (1 - 0.9**gen)) / (np.sqrt(v / (1 - 0.999**gen)) + 1e-8)
            theta = theta + step - lr * s.l2 * theta
            n = int(res["steps"].sum())
            num_timesteps += n
            bar.update(n)
            for k in ("fitness", "reward", "outside", "spin"):
                writer.add_scalar(f"es/centre_{k}", float(res[k][-1]), num_timesteps)
                writer.add_scalar(f"es/population_{k}_mean", float(res[k][:-1].mean()), num_timesteps)
            writer.add_scalar("es/population_fitness_spread", float(res["fitness"][:-1].std()), num_timesteps)
            writer.add_scalar("es/theta_norm", float(np.linalg.norm(theta)), num_timesteps)
            writer.add_scalar("es/lr", lr, num_timesteps)
            writer.add_scalar("es/sigma", sigma, num_timesteps)
            writer.add_scalar("time/wall_s", time.time() - t0, num_timesteps)
            writer.add_scalar("es/simulated_share", float(res["simulated"]) / max(n, 1), num_timesteps)
    finally:
        if pool is not None:
            pool.close()
    bar.close()
    writer.close()
    env.close()
    final = run / "final"
    MLPResidual(theta, s.hidden, mu, sd, n_act, gate).save(final, {"generation": gen, "num_timesteps": num_timesteps})
    shutil.copy(run / "config.yaml", final / "config.yaml")
    plot_learning_curve(run)
    (run / "done.json").write_text(json.dumps({"num_timesteps": num_timesteps, "generations": gen}))
    return final
