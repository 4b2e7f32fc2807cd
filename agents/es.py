"""Evolution strategies for a residual policy on AnalyticFourWS (``algo: es`` in agents.train).

    python -m agents.train --config configs/train/es_residual.yaml [--seed 1]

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
20_000 + ... nor the benchmark's named maneuvers); fitness = the per-step reward of each
episode - ``cost_weight`` x its share of steps outside S_c - ``spin_weight`` x spun, averaged
over the episodes (or over the worst ``cvar_fraction`` of them, mixed with the mean by
``cvar_weight``); centered ranks; Adam ascent on the rank-weighted sum of eps.

Policy (:class:`MLPResidual`, numpy, mirror-symmetric by construction)::

    x = clip((o - mu) / sd, -10, 10)          # mu, sd from base rollouts, mirror-augmented
    f(x) = tanh(W2 tanh(W1 x + b1) + b2)      # W2 = b2 = 0 at the start: exactly the base
    residual(o) = (f(x) - f(M x)) / 2         # M: the observation mirror, so residual(M o) = -residual(o)

optionally times a gate in [0, 1] on the observed envelope margin (``residual_gate``: the
residual acts only near the edge of S_c), and the env applies
clip(AnalyticFourWS(o) + residual_scale x residual(o), -1, 1) through
:class:`fourws_gym.wrappers.ResidualAction`, like every residual agent here.

The run directory is agents.train's: ``config.yaml``, ``tb/`` (TensorBoard: fitness,
reward, time outside and spin rate of the centre and the population, validation),
``eval.csv`` and ``learning_curve.png``, ``best/`` and ``final/`` (``policy.npz`` +
``config.yaml``, loadable by :func:`agents.policies.load_agent`), ``checkpoints/es_state.npz``
(theta, Adam moments, RNG state, counters; written atomically every ``resume_interval_s``;
``--resume`` continues exactly: the same final parameters as a run never stopped).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fourws_gym.config import check_int, check_range, from_dict
from fourws_gym.mirror import mirror_observation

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
    :param cost_weight: fitness weight of the share of steps outside S_c [per step]
    :param spin_weight: fitness penalty per spun-out episode [reward per step]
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
    cost_weight: float = 0.0
    spin_weight: float = 0.0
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
        check_range("cost_weight", self.cost_weight, 0.0, 100.0)
        check_range("spin_weight", self.spin_weight, 0.0, 100.0)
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


# ---- the policy --------------------------------------------------------------------------------


def _parts(n_obs: int, hidden: int, n_act: int) -> list[tuple[str, tuple[int, ...]]]:
    if hidden > 0:
        return [("W1", (hidden, n_obs)), ("b1", (hidden,)), ("W2", (n_act, hidden)), ("b2", (n_act,))]
    return [("W2", (n_act, n_obs)), ("b2", (n_act,))]


def n_params(n_obs: int, hidden: int, n_act: int) -> int:
    """Length of the flat parameter vector theta."""
    return int(sum(np.prod(s) for _, s in _parts(n_obs, hidden, n_act)))


def unpack(theta: np.ndarray, n_obs: int, hidden: int, n_act: int) -> dict[str, np.ndarray]:
    """Flat parameters (..., D) -> arrays (..., *shape) (views)."""
    out, i = {}, 0
    lead = theta.shape[:-1]
    for name, shp in _parts(n_obs, hidden, n_act):
        n = int(np.prod(shp))
        out[name] = theta[..., i : i + n].reshape(*lead, *shp)
        i += n
    return out


def init_theta(rng: np.random.Generator, n_obs: int, hidden: int, n_act: int) -> np.ndarray:
    """Random hidden layer (1 / sqrt(n_obs)), zero output layer: the residual starts at 0."""
    theta = np.zeros(n_params(n_obs, hidden, n_act))
    if hidden > 0:
        p = unpack(theta, n_obs, hidden, n_act)
        p["W1"][...] = rng.standard_normal((hidden, n_obs)) / np.sqrt(n_obs)
    return theta


def _forward(p: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """Members (P leading axis in every array of p) on x (P, E, n_obs) -> (P, E, n_act)."""
    h = np.tanh(np.einsum("peo,pho->peh", x, p["W1"]) + p["b1"][:, None, :]) if "W1" in p else x
    return np.tanh(np.einsum("peh,pah->pea", h, p["W2"]) + p["b2"][:, None, :])


Gate = tuple[float, ...]
"""(index of ``envelope_margin_hat``, margin_full, margin_off), optionally followed by (index of
``ay_innovation``, innovation_off, innovation_full [m/s^2])."""


def gate_for(
    residual_gate: tuple[float, float] | None, n_obs: int, innovation_gate: tuple[float, float] | None = None
) -> Gate | None:
    """The gate of :attr:`ESSettings.residual_gate` (and :attr:`ESSettings.innovation_gate`)
    on FourWS-v0's observation layout."""
    if residual_gate is None:
        return None
    from fourws_gym.spec import fourws_observation_spec

    try:
        spec = fourws_observation_spec(n_obs)
    except ValueError as exc:
        raise ValueError(f"algo_kwargs.residual_gate needs FourWS-v0's observation: {exc}") from exc
    gate: Gate = (spec.index("envelope_margin_hat"), float(residual_gate[0]), float(residual_gate[1]))
    if innovation_gate is not None:
        if "ay_innovation" not in spec.names:
            raise ValueError(
                "algo_kwargs.innovation_gate needs the a_y innovation in the observation: set "
                "env_kwargs observe_innovation: true"
            )
        gate += (spec.index("ay_innovation"), float(innovation_gate[0]), float(innovation_gate[1]))
    return gate


def gate_factor(obs: np.ndarray, gate: Gate | None) -> np.ndarray | float:
    """The residual's gate (..., 1) in [0, 1] on raw observations (1 when there is no gate)."""
    if gate is None:
        return 1.0
    i, full, off = int(gate[0]), gate[1], gate[2]
    g = np.clip((off - obs[..., i : i + 1]) / (off - full), 0.0, 1.0)
    if len(gate) == 6:
        j, n_off, n_full = int(gate[3]), gate[4], gate[5]
        g = np.maximum(g, np.clip((np.abs(obs[..., j : j + 1]) - n_off) / (n_full - n_off), 0.0, 1.0))
    return g


def population_residual(
    thetas: np.ndarray, obs: np.ndarray, mu: np.ndarray, sd: np.ndarray, hidden: int, n_act: int,
    gate: Gate | None = None,
) -> np.ndarray:
    """Mirror-symmetric residuals of P members on their own E observations each.

    :param thetas: (P, D) parameters
    :param obs: (P, E, n_obs) FourWS-v0 observations
    :param mu: observation mean (mirror-odd components 0), (n_obs,)
    :param sd: observation scale, (n_obs,)
    :param gate: :func:`gate_for`'s gate on the envelope margin, or None
    :return: (P, E, n_act) residual actions in [-1, 1]
    """
    p = unpack(thetas, obs.shape[-1], hidden, n_act)
    x = np.clip((obs - mu) / sd, -10.0, 10.0)
    return 0.5 * (_forward(p, x) - _forward(p, mirror_observation(x))) * gate_factor(obs, gate)


class MLPResidual:
    """A trained ES residual behind the SB3 ``predict`` interface: the *residual* action
    (the env stack's :class:`~fourws_gym.wrappers.ResidualAction` adds the base), batch or
    single observation. Mirror-symmetric: ``predict(M o) = -predict(o)``.

    :param theta: flat parameters
    :param hidden: hidden units (0: linear)
    :param mu: observation mean
    :param sd: observation scale
    :param n_act: action dimension
    :param gate: :func:`gate_for`'s gate on the envelope margin, or None
    """

    def __init__(
        self, theta: np.ndarray, hidden: int, mu: np.ndarray, sd: np.ndarray, n_act: int, gate: Gate | None = None
    ) -> None:
        self.theta = np.asarray(theta, dtype=np.float64)
        if gate is not None and len(gate) not in (3, 6):
            raise ValueError(f"gate={gate!r} must have 3 entries (margin) or 6 (margin and innovation)")
        self.gate: Gate | None = None if gate is None else tuple(float(g) for g in gate)
        self.hidden, self.n_act = int(hidden), int(n_act)
        self.mu, self.sd = np.asarray(mu, dtype=np.float64), np.asarray(sd, dtype=np.float64)
        if self.theta.shape != (n_params(len(self.mu), self.hidden, self.n_act),):
            raise ValueError(
                f"theta has {self.theta.size} parameters; hidden={hidden}, {len(self.mu)} observations "
                f"and {n_act} actions need {n_params(len(self.mu), self.hidden, self.n_act)}"
            )

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        o = np.asarray(observation, dtype=np.float64)
        single = o.ndim == 1
        o2 = o[None] if single else o
        if o2.shape[-1] != len(self.mu):
            raise ValueError(
                f"observation has {o2.shape[-1]} components; this policy was trained on {len(self.mu)} "
                "(FourWS-v0: 16, 17 with env_kwargs observe_innovation: true)"
            )
        res = population_residual(self.theta[None], o2[None], self.mu, self.sd, self.hidden, self.n_act, self.gate)[0]
        a = res.astype(np.float32)
        return (a[0] if single else a), state

    def save(self, directory: Path, extra: dict[str, Any] | None = None) -> None:
        """``policy.npz`` (theta, mu, sd, hidden, n_act, gate) in ``directory``."""
        directory.mkdir(parents=True, exist_ok=True)
        tmp = directory / "policy.tmp.npz"
        gate = np.zeros(0) if self.gate is None else np.asarray(self.gate, dtype=np.float64)
        np.savez(tmp, theta=self.theta, mu=self.mu, sd=self.sd, hidden=self.hidden, n_act=self.n_act,
                 gate=gate, extra=json.dumps(extra or {}))
        os.replace(tmp, directory / "policy.npz")

    @classmethod
    def load(cls, path: str | Path) -> MLPResidual:
        """From a ``policy.npz`` file or a directory holding one."""
        path = Path(path)
        if path.is_dir():
            path = path / "policy.npz"
        if not path.exists():
            raise ValueError(f"{path} does not exist")
        z = np.load(path)
        g = z["gate"] if "gate" in z.files else np.zeros(0)  # policies saved before the gate have none
        gate = None if g.size == 0 else tuple(float(v) for v in g)
        return cls(z["theta"], int(z["hidden"]), z["mu"], z["sd"], int(z["n_act"]), gate)


# ---- training ----------------------------------------------------------------------------------


def observation_stats(cfg: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Observation mean and scale under the base controller (zero residual) on ``n``
    training episodes, mirror-augmented (odd components get mean 0, so the normalization
    commutes with the mirror)."""
    from agents.train import make_env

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
    gate: Gate | None = None,
) -> dict[str, np.ndarray]:
    """Every member drives the same episodes ``seeds`` in one batched env of P x E sub-envs.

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
        a = population_residual(thetas, obs.reshape(P, E, -1).astype(np.float64), mu, sd, s.hidden, n_act, gate)
        obs, r, term, trunc, info = env.step(a.reshape(N, n_act).astype(np.float32))
        live = ~done
        rew += np.where(live, r, 0.0)
        cost += np.where(live, info["cost"], 0.0)
        steps += live
        spin |= live & term
        done |= term | trunc
    per_step = rew / np.maximum(steps, 1)
    outside = cost / np.maximum(steps, 1)
    fit = (per_step - s.cost_weight * outside - s.spin_weight * spin).reshape(P, E)
    return {
        "fitness": member_fitness(fit, s.cvar_fraction, s.cvar_weight),
        "reward": per_step.reshape(P, E).mean(axis=1),
        "outside": cost.reshape(P, E).sum(axis=1) / steps.reshape(P, E).sum(axis=1),
        "spin": spin.reshape(P, E).mean(axis=1),
        "steps": steps.reshape(P, E).sum(axis=1),
    }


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
    tmp = path.with_name("es_state.tmp.npz")
    arrays: dict[str, Any] = {
        k: (np.asarray(json.dumps(v)) if isinstance(v, dict | list) else np.asarray(v)) for k, v in state.items()
    }
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def _load_state(path: Path) -> dict[str, Any]:
    try:
        z = np.load(path)
        out: dict[str, Any] = {k: z[k] for k in z.files}
    except Exception as exc:  # a damaged file must not silently restart the run
        raise ValueError(f"{path}: cannot read the ES state ({exc}); delete it to start the run over") from exc
    for k in ("rng", "best"):
        out[k] = json.loads(str(out[k]))
    return out


def _rewind_eval(run: Path, num_timesteps: int) -> None:
    from agents.train import _rewind_records

    _rewind_records(run, num_timesteps)


def train_es(cfg: Any, run: Path, resume: bool = False, progress_bar: bool = True) -> Path:
    """Train (or continue) an ES residual into ``run``; returns the final policy directory.

    :param cfg: an ``algo: es`` :class:`agents.train.TrainConfig` with ``residual_scale`` > 0
    :param run: the run directory (holds config.yaml)
    :param resume: continue from ``checkpoints/es_state.npz`` when there is one
    :param progress_bar: tqdm bar over the env steps
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    from agents.train import append_eval_row, make_env, plot_learning_curve, validate_policy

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
        _rewind_eval(run, num_timesteps)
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
    writer = SummaryWriter(str(run / "tb" / "es"))
    bar = tqdm(total=cfg.total_timesteps, initial=min(num_timesteps, cfg.total_timesteps), unit="step",
               unit_scale=True, disable=not progress_bar, desc="ES")
    last_save = time.monotonic()
    t0 = time.time()

    def score(res: dict[str, float]) -> float:
        return res["mean_reward"] - s.cost_weight * res["time_outside"] - s.spin_weight * res["spin_rate"]

    def evaluate() -> None:
        pol = MLPResidual(theta, s.hidden, mu, sd, n_act, gate)
        res = validate_policy(pol, cfg, symmetric=False)
        for k, val in res.items():
            writer.add_scalar(f"validation/{k}", val, num_timesteps)
        append_eval_row(run, num_timesteps, res)
        sc = score(res)
        if best["score"] is None or sc > best["score"]:
            best["score"] = sc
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
        res = population_fitness(env, thetas, mu, sd, s, n_act, seeds, gate)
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
    bar.close()
    writer.close()
    env.close()
    final = run / "final"
    MLPResidual(theta, s.hidden, mu, sd, n_act, gate).save(final, {"generation": gen, "num_timesteps": num_timesteps})
    shutil.copy(run / "config.yaml", final / "config.yaml")
    plot_learning_curve(run)
    (run / "done.json").write_text(json.dumps({"num_timesteps": num_timesteps, "generations": gen}))
    return final
