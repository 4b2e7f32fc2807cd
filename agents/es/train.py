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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.config import ESConfig
from agents.common.objective import EpisodeStats, Objective, is_better
from agents.common.rundir import append_eval_row, atomic_path, plot_learning_curve, rewind_records
from agents.common.validation import check_env, make_env, validate_policy
from agents.es.policy import Gate, MLPResidual, gate_for, gate_values, init_theta, population_residual
from fourws_gym.config import check_int, check_range, from_dict
from fourws_gym.mirror import mirror_observation

__all__ = ["ESSettings", "check_config", "member_fitness", "population_fitness", "settings", "train_es"]

TRAIN_SEED = 5_000_000
STATS_SEED = 9_000_000
STATE_FILE = "es_state.npz"


@dataclass(frozen=True)
class ESSettings:
    """ES settings: the ``algo_kwargs`` of an ``algo: es`` config.

    :param hidden: hidden tanh units of the residual MLP (0: a linear residual)
    :param pairs: antithetic pairs per generation (population 2 pairs + 1)
    :param episodes: training episodes every member drives per generation
    :param sigma: perturbation scale at the start (parameter units)
    :param sigma_end: linear decay of sigma to this at total_timesteps (None: constant)
    :param lr: Adam step size at the start
    :param lr_end: linear decay of lr to this at total_timesteps (None: constant)
    :param l2: decoupled weight decay on theta per generation (times lr)
    :param stats_episodes: base-controller episodes for the observation statistics
    :param cvar_fraction: a member's fitness is the mean over its worst ``cvar_fraction`` of
        the generation's episodes (conditional value at risk; 1: the mean over all), so that
        the search weighs the episodes where the car is near losing it
    :param ignore_observations: FourWS-v0 observation names (:data:`fourws_gym.spec.FOURWS_OBS`)
        the residual does not see: their scale is set to infinity, so their normalized input
        is exactly 0 (e.g. ``[beta_hat]``: the EKF's sideslip, which a friction drop throws off
        while the friction estimate lags)
    :param cvar_weight: weight of the worst-``cvar_fraction`` mean in a member's fitness, the
        rest on the mean over all episodes (1: CVaR alone), so that the search still sees the
        easy episodes, where the residual should leave the base alone
    :param residual_gate: (margin_full, margin_off): the residual is multiplied by
        clip((margin_off - m) / (margin_off - margin_full), 0, 1) of the observed envelope
        margin m (``envelope_margin_hat``, 1 - the largest estimated utilization): off far
        inside S_c (m >= margin_off), whole near its edge (m <= margin_full); None: no gate.
        Even in the mirror, so the residual stays mirror-symmetric
    :param innovation_gate: (innovation_off, innovation_full) [m/s^2], with ``residual_gate``:
        the gate also opens on the ECU's low-passed a_y innovation nu (``ay_innovation``),
        gate = max(margin gate, clip((abs(nu) - innovation_off) / (innovation_full -
        innovation_off), 0, 1)), so that right after a friction drop, while the friction
        estimate still lags and the observed margin even grows (the EKF explains the lost grip
        by a wrong sideslip), the residual acts; None: the margin gate alone
    """

    hidden: int = 16
    pairs: int = 32
    episodes: int = 32
    sigma: float = 0.05
    sigma_end: float | None = None
    lr: float = 0.02
    lr_end: float | None = None
    l2: float = 0.0
    stats_episodes: int = 256
    cvar_fraction: float = 1.0
    ignore_observations: tuple[str, ...] = ()
    cvar_weight: float = 1.0
    residual_gate: tuple[float, float] | None = None
    innovation_gate: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        from fourws_gym.spec import FOURWS_OBS_INNOVATION

        for name in self.ignore_observations:
            if name not in FOURWS_OBS_INNOVATION.names:
                raise ValueError(
                    f"ignore_observations: {name!r} is not an observation; valid: {list(FOURWS_OBS_INNOVATION.names)}"
                )
        check_int("hidden", self.hidden, 0, 1024)
        check_int("pairs", self.pairs, 1, 4096)
        check_int("episodes", self.episodes, 1, 4096)
        check_range("sigma", self.sigma, 0.0, 10.0, low_inclusive=False)
        check_range("lr", self.lr, 0.0, 10.0, low_inclusive=False)
        if self.sigma_end is not None:
            check_range("sigma_end", self.sigma_end, 0.0, 10.0, low_inclusive=False)
        if self.lr_end is not None:
            check_range("lr_end", self.lr_end, 0.0, 10.0)
        check_range("l2", self.l2, 0.0, 1.0)
        check_int("stats_episodes", self.stats_episodes, 1, 1 << 16)
        check_range("cvar_fraction", self.cvar_fraction, 0.0, 1.0, low_inclusive=False)
        check_range("cvar_weight", self.cvar_weight, 0.0, 1.0)
        if self.residual_gate is not None:
            if len(self.residual_gate) != 2:
                raise ValueError(f"residual_gate={self.residual_gate!r} must be (margin_full, margin_off)")
            check_range("residual_gate[0]", self.residual_gate[0], -1.0, 1.0)
            check_range("residual_gate[1]", self.residual_gate[1], -1.0, 1.0)
            if not self.residual_gate[0] < self.residual_gate[1]:
                raise ValueError(
                    f"residual_gate={tuple(self.residual_gate)!r} must be (margin_full, margin_off) "
                    "with margin_full < margin_off"
                )
        if self.innovation_gate is not None:
            if self.residual_gate is None:
                raise ValueError("innovation_gate needs residual_gate (it widens the margin gate)")
            if len(self.innovation_gate) != 2:
                raise ValueError(
                    f"innovation_gate={self.innovation_gate!r} must be (innovation_off, innovation_full) [m/s^2]"
                )
            check_range("innovation_gate[0]", self.innovation_gate[0], 0.0, 10.0)
            check_range("innovation_gate[1]", self.innovation_gate[1], 0.0, 10.0)
            if not self.innovation_gate[0] < self.innovation_gate[1]:
                raise ValueError(
                    f"innovation_gate={tuple(self.innovation_gate)!r} must be (innovation_off, "
                    "innovation_full) with innovation_off < innovation_full"
                )

    @property
    def population(self) -> int:
        return 2 * self.pairs + 1


def settings(algo_kwargs: dict[str, Any], where: str = "algo_kwargs") -> ESSettings:
    """The validated :class:`ESSettings` of a config's ``algo_kwargs`` (unknown keys raise)."""
    return from_dict(ESSettings, algo_kwargs, where)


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


def population_fitness(
    env: Any, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray, s: ESSettings, n_act: int, seeds: np.ndarray,
    gate: Gate | None = None, objective: Objective | None = None,
) -> dict[str, np.ndarray]:
    """Every member drives the same episodes ``seeds`` in one batched env of P x E sub-envs;
    each episode is scored by ``objective`` (default :class:`~agents.common.objective.Objective`).

    :return: per member: ``fitness``, ``reward`` (per step), ``outside`` (share of steps),
        ``spin`` (share of episodes) and ``steps`` (env steps driven)
    """
    P, E = len(thetas), len(seeds)
    N = P * E
    obs, _ = env.reset(seed=np.tile(seeds, P))
    done = np.zeros(N, dtype=bool)
    rew = np.zeros(N)
    cost = np.zeros(N)
    steps = np.zeros(N)
    spin = np.zeros(N, dtype=bool)
    while not done.all():
        a = population_residual(thetas, obs.reshape(P, E, -1), mu, sd, s.hidden, n_act, gate)
        obs, r, term, trunc, info = env.step(a.reshape(N, n_act).astype(np.float32))
        live = ~done
        rew += np.where(live, r, 0.0)
        cost += np.where(live, info["cost"], 0.0)
        steps += live
        spin |= live & term
        done |= term | trunc
    return _fitness_of(rew, cost, steps, spin, P, E, s, objective, simulated=float(steps.sum()))


def _fitness_of(
    rew: np.ndarray, cost: np.ndarray, steps: np.ndarray, spin: np.ndarray, P: int, E: int, s: ESSettings,
    objective: Objective | None, simulated: float,
) -> dict[str, np.ndarray]:
    stats = EpisodeStats(reward=rew, cost_steps=cost, steps=steps, spun=spin.astype(np.float64),
                         yaw_sq_err=np.full(P * E, np.nan))
    fit = (objective or Objective()).per_episode(stats).reshape(P, E)
    return {
        "fitness": member_fitness(fit, s.cvar_fraction, s.cvar_weight),
        "reward": stats.reward_per_step.reshape(P, E).mean(axis=1),
        "outside": cost.reshape(P, E).sum(axis=1) / steps.reshape(P, E).sum(axis=1),
        "spin": spin.reshape(P, E).mean(axis=1),
        "steps": steps.reshape(P, E).sum(axis=1),
        "simulated": np.array(simulated),
    }


def can_fork(env: Any) -> bool:
    """Whether :func:`population_fitness_forked` applies: the run's env stack is the residual
    wrapper directly on FourWS-v0's vector env with its built-in reward (no user wrappers)."""
    from fourws_gym.envs import FourWSVectorEnv
    from fourws_gym.wrappers import ResidualAction

    return isinstance(env, ResidualAction) and isinstance(env.env, FourWSVectorEnv) and env.env.builtin_reward


def population_fitness_forked(
    env: Any, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray, s: ESSettings, n_act: int, seeds: np.ndarray,
    gate: Gate | None = None, objective: Objective | None = None,
) -> dict[str, np.ndarray]:
    """:func:`population_fitness`, bit for bit, simulating each episode once until the
    residual's gate first opens on it.

    Every member drives the same episodes with the same noise (common random numbers), and
    while the gate is 0 the residual is exactly 0: until then all members' states are the
    same. So member 0's sub-env of each episode runs alone (the trunk), and at the first step
    where the gate opens on it, its state is copied into every other member's sub-env of that
    episode (:meth:`~fourws_gym.envs.FourWSVectorEnv.copy_rows`), which from then on run on
    their own (:meth:`~fourws_gym.envs.FourWSVectorEnv.step_active`). An episode that ends
    before its gate opens is driven once for all members. The steps counted (``steps``) are
    the members' steps, as in :func:`population_fitness`; ``simulated`` is what ran.

    :param env: the run's env stack: :class:`~fourws_gym.wrappers.ResidualAction` on a
        :class:`~fourws_gym.envs.FourWSVectorEnv` of P x E sub-envs (:func:`can_fork`)
    """
    from fourws_gym.controllers import GroupedPolicy
    from fourws_gym.controllers.residual import compose_residual

    raw, base, scale = env.env, env.base, env.scale
    P, E = len(thetas), len(seeds)
    N = P * E
    obs, _ = env.reset(seed=np.tile(seeds, P))
    obs = np.array(obs)
    gate_row = np.zeros(0) if gate is None else np.asarray(gate, dtype=np.float64)
    forked = np.zeros(E, dtype=bool)
    active = np.zeros(N, dtype=bool)
    active[:E] = True
    done = np.zeros(N, dtype=bool)
    rew = np.zeros(N)
    cost = np.zeros(N)
    steps = np.zeros(N)
    spin = np.zeros(N, dtype=bool)
    members = np.arange(1, P) * E
    applied = np.zeros((N, n_act), dtype=np.float32)
    simulated = 0.0
    while not done.all():
        # fork the episodes whose gate opens now (on the trunk's observation)
        g = gate_values(obs[:E], gate_row)
        fork = (g > 0.0) & ~forked & ~done[:E]
        if fork.any():
            src = np.repeat(np.flatnonzero(fork), P - 1)
            dst = (members[None, :] + np.flatnonzero(fork)[:, None]).ravel()
            src = np.tile(np.flatnonzero(fork), P - 1)
            dst = (members[:, None] + np.flatnonzero(fork)[None, :]).ravel()
            raw.copy_rows(src, dst)
            obs[dst] = obs[src]
            for arr in (rew, cost, steps):
                arr[dst] = arr[src]
            active[dst] = True
            forked |= fork
        rows = np.flatnonzero(active)
        res = population_residual(thetas, obs.reshape(P, E, -1), mu, sd, s.hidden, n_act, gate)
        a = res.reshape(N, n_act).astype(np.float32)
        if isinstance(base, GroupedPolicy):
            b = base.predict_rows(obs[rows], rows)
        else:
            b, _ = base.predict(obs[rows])
        applied[rows] = compose_residual(b, np.asarray(a[rows], dtype=np.float64), scale)
        obs, r, term, trunc, info = raw.step_active(applied, active)
        simulated += rows.size
        rew[rows] += r[rows]
        cost[rows] += info["cost"][rows]
        steps[rows] += 1.0
        spin[rows] |= term[rows]
        ended = rows[(term | trunc)[rows]]
        done[ended] = True
        active[ended] = False
        # an episode that ended before its gate opened: every member's is the trunk's
        trunk_end = ended[(ended < E) & ~forked[ended % E]]
        if trunk_end.size:
            dst = (members[:, None] + trunk_end[None, :]).ravel()
            src = np.tile(trunk_end, P - 1)
            for arr in (rew, cost, steps, spin, done):
                arr[dst] = arr[src]
    return _fitness_of(rew, cost, steps, spin, P, E, s, objective, simulated)


def member_fitness(episode_fitness: np.ndarray, cvar_fraction: float = 1.0, cvar_weight: float = 1.0) -> np.ndarray:
    """Each member's fitness from its episodes': ``cvar_weight`` x the mean over its worst
    ``cvar_fraction`` of them (at least one) + (1 - ``cvar_weight``) x the mean over all.

    :param episode_fitness: (P, E) per-member, per-episode fitness
    :param cvar_fraction: share of the worst episodes averaged, (0, 1]
    :param cvar_weight: weight of that worst-share mean, [0, 1]
    :return: (P,)
    """
    worst = max(1, int(np.ceil(cvar_fraction * episode_fitness.shape[1])))
    cvar = np.sort(episode_fitness, axis=1)[:, :worst].mean(axis=1)
    if cvar_weight >= 1.0:
        return cvar
    return cvar_weight * cvar + (1.0 - cvar_weight) * episode_fitness.mean(axis=1)


def centered_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5] (ties broken by order)."""
    r = np.empty(len(x))
    r[np.argsort(x, kind="stable")] = np.arange(len(x))
    return r / max(len(x) - 1, 1) - 0.5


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
    gate = gate_for(s.residual_gate, len(mu), s.innovation_gate)
    fitness = population_fitness_forked if can_fork(env) else population_fitness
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
        res = fitness(env, thetas, mu, sd, s, n_act, seeds, gate, cfg.objective)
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
    bar.close()
    writer.close()
    env.close()
    final = run / "final"
    MLPResidual(theta, s.hidden, mu, sd, n_act, gate).save(final, {"generation": gen, "num_timesteps": num_timesteps})
    shutil.copy(run / "config.yaml", final / "config.yaml")
    plot_learning_curve(run)
    (run / "done.json").write_text(json.dumps({"num_timesteps": num_timesteps, "generations": gen}))
    return final
