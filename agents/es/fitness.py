"""One ES generation's fitness: every member drives the same episodes in one batched env
(:func:`population_fitness`), or each episode is simulated once until the residual's gate
opens on it and then forked into every member (:func:`population_fitness_forked`, the
same results bit for bit); :func:`member_fitness` and :func:`centered_ranks` turn episodes'
scores into the ES update's weights."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.common.objective import EpisodeStats, Objective
from agents.es.policy import Gate, gate_values, population_residual
from agents.es.settings import ESSettings

__all__ = [
    "can_fork", "centered_ranks", "fitness_of_rollouts", "forked_rollouts", "member_fitness", "population_fitness",
    "population_fitness_forked",
]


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


def forked_rollouts(
    env: Any, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray, s: ESSettings, n_act: int, seeds: np.ndarray,
    gate: Gate | None = None,
) -> dict[str, Any]:
    """The rollouts of :func:`population_fitness_forked`, before scoring: per sub-env (member p's
    episode e in row p x E + e) ``rew``, ``cost``, ``steps``, ``spin``, and ``simulated`` (the
    steps that ran). Each member's rows depend on its own parameters and the episodes only, so
    a population split into slices of members (:class:`agents.es.pool.FitnessPool`) gives the
    same rows bit for bit.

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
    return {"rew": rew, "cost": cost, "steps": steps, "spin": spin, "simulated": simulated}


def population_fitness_forked(
    env: Any, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray, s: ESSettings, n_act: int, seeds: np.ndarray,
    gate: Gate | None = None, objective: Objective | None = None,
) -> dict[str, np.ndarray]:
    """:func:`population_fitness`, bit for bit, simulating each episode once until the
    residual's gate first opens on it (:func:`forked_rollouts`)."""
    r = forked_rollouts(env, thetas, mu, sd, s, n_act, seeds, gate)
    return fitness_of_rollouts(r, len(thetas), len(seeds), s, objective)


def fitness_of_rollouts(
    r: dict[str, Any], P: int, E: int, s: ESSettings, objective: Objective | None
) -> dict[str, np.ndarray]:
    """Score :func:`forked_rollouts`' rows of P members x E episodes."""
    return _fitness_of(r["rew"], r["cost"], r["steps"], r["spin"], P, E, s, objective, float(r["simulated"]))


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
