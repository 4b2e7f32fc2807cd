"""The ES residual policy: a mirror-symmetric tanh MLP on FourWS-v0's observation (numpy).

::

    x = clip((o - mu) / sd, -10, 10)          # mu, sd from base rollouts, mirror-augmented
    f(x) = tanh(W2 tanh(W1 x + b1) + b2)      # W2 = b2 = 0 at the start: exactly the base
    residual(o) = (f(x) - f(M x)) / 2         # M: the observation mirror, so residual(M o) = -residual(o)

optionally times a gate in [0, 1] on the observed envelope margin (and the a_y innovation):
the residual acts only near the edge of S_c. The env applies clip(AnalyticFourWS(o) +
residual_scale x residual(o), -1, 1) through :class:`fourws_gym.wrappers.ResidualAction`.
:func:`population_residual` evaluates a whole ES population in one call; :class:`MLPResidual`
is one trained member behind the SB3 ``predict`` interface.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from agents.common.rundir import atomic_path
from fourws_gym.mirror import OBS_MIRROR, OBS_MIRROR_INNOVATION, mirror_observation

__all__ = [
    "Gate", "MLPResidual", "find_es_policy", "gate_factor", "gate_for", "gate_values", "init_theta", "n_params",
    "population_residual", "population_residual_reference", "unpack",
]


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
    residual_gate: tuple[float, float] | None, n_obs: int, innovation_gate: tuple[float, float] | None = None,
    yaw_error_gate: tuple[float, float] | None = None,
) -> Gate | None:
    """The gate of :attr:`ESSettings.residual_gate` (and :attr:`ESSettings.innovation_gate`,
    :attr:`ESSettings.yaw_error_gate`) on FourWS-v0's observation layout: (margin index, full,
    off), then (innovation index or -1, off, full), then (r_ref index, r index, their scale
    [rad/s per unit], off, full)."""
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
    if yaw_error_gate is not None:
        if innovation_gate is None:
            gate += (-1.0, 0.0, 1.0)
        i_ref, i_r = spec.index("yaw_rate_ref"), spec.index("yaw_rate_hat")
        scale = spec.scales[i_r]
        if scale is None or spec.scales[i_ref] != scale:
            raise ValueError("yaw_error_gate: r_ref and r must share their observation scale")
        gate += (i_ref, i_r, float(scale), float(yaw_error_gate[0]), float(yaw_error_gate[1]))
    return gate


def gate_factor(obs: np.ndarray, gate: Gate | None) -> np.ndarray | float:
    """The residual's gate (..., 1) in [0, 1] on raw observations (1 when there is no gate)."""
    if gate is None:
        return 1.0
    i, full, off = int(gate[0]), gate[1], gate[2]
    g = np.clip((off - obs[..., i : i + 1]) / (off - full), 0.0, 1.0)
    if len(gate) >= 6 and gate[3] >= 0:
        j, n_off, n_full = int(gate[3]), gate[4], gate[5]
        g = np.maximum(g, np.clip((np.abs(obs[..., j : j + 1]) - n_off) / (n_full - n_off), 0.0, 1.0))
    if len(gate) == 11:
        k_ref, k_r, scale, e_off, e_full = int(gate[6]), int(gate[7]), gate[8], gate[9], gate[10]
        err = np.abs(obs[..., k_ref : k_ref + 1] - obs[..., k_r : k_r + 1]) * scale
        g = np.maximum(g, np.clip((err - e_off) / (e_full - e_off), 0.0, 1.0))
    return g


def population_residual_reference(
    thetas: np.ndarray, obs: np.ndarray, mu: np.ndarray, sd: np.ndarray, hidden: int, n_act: int,
    gate: Gate | None = None,
) -> np.ndarray:
    """:func:`population_residual` in numpy (the definition; the tests compare the kernel with
    it)."""
    p = unpack(thetas, obs.shape[-1], hidden, n_act)
    x = np.clip((obs - mu) / sd, -10.0, 10.0)
    return 0.5 * (_forward(p, x) - _forward(p, mirror_observation(x))) * gate_factor(obs, gate)


@njit(cache=True, inline="always")
def _tanh(v: float) -> float:
    """tanh through one exp: (1 - e^(-2|v|)) / (1 + e^(-2|v|)) with v's sign (absolute error
    below 1e-15; a third of math.tanh's cost here)."""
    t = math.exp(-2.0 * abs(v))
    y = (1.0 - t) / (1.0 + t)
    return y if v >= 0.0 else -y


@njit(cache=True, inline="always")
def _gate(obs: np.ndarray, i: int, gate: np.ndarray) -> float:
    """Row i's gate factor in [0, 1] (1 without a gate; see :func:`_residual_rows`)."""
    g = 1.0
    if gate.shape[0] >= 3:
        g = min(max((gate[2] - obs[i, int(gate[0])]) / (gate[2] - gate[1]), 0.0), 1.0)
        if gate.shape[0] >= 6 and gate[3] >= 0.0:
            gi = min(max((abs(obs[i, int(gate[3])]) - gate[4]) / (gate[5] - gate[4]), 0.0), 1.0)
            g = max(g, gi)
        if gate.shape[0] == 11:
            err = abs(obs[i, int(gate[6])] - obs[i, int(gate[7])]) * gate[8]
            g = max(g, min(max((err - gate[9]) / (gate[10] - gate[9]), 0.0), 1.0))
    return g


@njit(cache=True)
def _gate_rows(obs: np.ndarray, gate: np.ndarray, out: np.ndarray) -> None:
    for i in range(obs.shape[0]):
        out[i] = _gate(obs, i, gate)


def gate_values(obs: np.ndarray, gate: np.ndarray) -> np.ndarray:
    """The gate factor of every row of ``obs`` (N, n_obs), exactly as :func:`population_residual`
    computes it (``gate``: :func:`_gate_row`'s array; empty: no gate, all 1)."""
    out = np.empty(obs.shape[0])
    _gate_rows(obs, np.asarray(gate, dtype=np.float64), out)
    return out


@njit(cache=True)
def _residual_rows(
    w1t: np.ndarray, rest: np.ndarray, obs: np.ndarray, episodes: int, mu: np.ndarray, sd: np.ndarray,
    odd: np.ndarray, hidden: int, n_act: int, gate: np.ndarray, out: np.ndarray,
) -> None:
    """Row i = p x episodes + e of ``obs`` (N, n_obs) gets member p's mirror-symmetric,
    gated residual 0.5 (f(x) - f(M x)) g in ``out`` (N, n_act).

    ``w1t`` (P, n_obs, hidden): each member's W1 transposed; ``rest`` (P, *): b1, W2 (n_act,
    n_in), b2; ``odd``: 1 for the components the mirror flips. The hidden pre-activations of x
    and of M x share their even and odd partial sums, so one pass over W1 serves both. A row
    whose gate g is 0 gets 0 without evaluating the MLP. ``gate``: [] (none), [i, full, off]
    or [i, full, off, j, innovation_off, innovation_full]."""
    n, n_obs = obs.shape
    n_in = hidden if hidden > 0 else n_obs
    even_acc = np.empty(n_in)
    odd_acc = np.empty(n_in)
    h = np.empty(n_in)
    hm = np.empty(n_in)
    for i in range(n):
        g = _gate(obs, i, gate)
        if g == 0.0:
            for a in range(n_act):
                out[i, a] = 0.0
            continue
        p = i // episodes
        for k in range(n_in):
            even_acc[k] = 0.0
            odd_acc[k] = 0.0
        if hidden > 0:
            for j in range(n_obs):
                v = min(max((obs[i, j] - mu[j]) / sd[j], -10.0), 10.0)
                if odd[j]:
                    for k in range(hidden):
                        odd_acc[k] += w1t[p, j, k] * v
                else:
                    for k in range(hidden):
                        even_acc[k] += w1t[p, j, k] * v
            for k in range(hidden):
                h[k] = _tanh(even_acc[k] + odd_acc[k] + rest[p, k])
                hm[k] = _tanh(even_acc[k] - odd_acc[k] + rest[p, k])
            w2 = hidden
        else:
            for j in range(n_obs):
                v = min(max((obs[i, j] - mu[j]) / sd[j], -10.0), 10.0)
                h[j] = v
                hm[j] = -v if odd[j] else v
            w2 = 0
        b2 = w2 + n_act * n_in
        for a in range(n_act):
            acc = 0.0
            accm = 0.0
            base = w2 + a * n_in
            for k in range(n_in):
                acc += rest[p, base + k] * h[k]
                accm += rest[p, base + k] * hm[k]
            out[i, a] = 0.5 * (_tanh(acc + rest[p, b2 + a]) - _tanh(accm + rest[p, b2 + a])) * g


def _gate_row(gate: Gate | None) -> np.ndarray:
    return np.zeros(0) if gate is None else np.asarray(gate, dtype=np.float64)


def population_residual(
    thetas: np.ndarray, obs: np.ndarray, mu: np.ndarray, sd: np.ndarray, hidden: int, n_act: int,
    gate: Gate | None = None, out: np.ndarray | None = None,
) -> np.ndarray:
    """Mirror-symmetric residuals of P members on their own E observations each, in one
    compiled pass over the rows (normalization, both MLP passes, mirror, gate).

    :param thetas: (P, D) parameters
    :param obs: (P, E, n_obs) FourWS-v0 observations (float32 or float64)
    :param mu: observation mean (mirror-odd components 0), (n_obs,)
    :param sd: observation scale, (n_obs,)
    :param gate: :func:`gate_for`'s gate on the envelope margin, or None
    :param out: optional (P, E, n_act) float64 output array (reused between calls)
    :return: (P, E, n_act) residual actions in [-1, 1]
    """
    P, E, n_obs = obs.shape
    signs = OBS_MIRROR_INNOVATION if n_obs == len(OBS_MIRROR_INNOVATION) else OBS_MIRROR
    thetas = np.asarray(thetas, dtype=np.float64)
    if hidden > 0:
        w1t = np.ascontiguousarray(thetas[:, : hidden * n_obs].reshape(P, hidden, n_obs).transpose(0, 2, 1))
        rest = np.ascontiguousarray(thetas[:, hidden * n_obs :])
    else:
        w1t = np.zeros((P, n_obs, 0))
        rest = np.ascontiguousarray(thetas)
    if out is None:
        out = np.empty((P, E, n_act))
    _residual_rows(
        w1t, rest, obs.reshape(P * E, n_obs), E, np.asarray(mu, dtype=np.float64),
        np.asarray(sd, dtype=np.float64), (signs < 0).astype(np.bool_), int(hidden), int(n_act),
        _gate_row(gate), out.reshape(P * E, n_act),
    )
    return out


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
        if gate is not None and len(gate) not in (3, 6, 11):
            raise ValueError(
                f"gate={gate!r} must have 3 entries (margin), 6 (and innovation) or 11 (and yaw error): gate_for"
            )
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
        gate = np.zeros(0) if self.gate is None else np.asarray(self.gate, dtype=np.float64)
        with atomic_path(directory / "policy.npz") as tmp:
            np.savez(tmp, theta=self.theta, mu=self.mu, sd=self.sd, hidden=self.hidden, n_act=self.n_act,
                     gate=gate, extra=json.dumps(extra or {}))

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




def find_es_policy(path: Path) -> Path | None:
    """The directory of an ES policy (``policy.npz``) at ``path`` (itself, ``best/`` or
    ``final/`` of a run), or None."""
    path = Path(path)
    if path.is_file():
        return path.parent if path.name == "policy.npz" else None
    for cand in (path, path / "best", path / "final"):
        if (cand / "policy.npz").exists() and not (cand / "model.zip").exists():
            return cand
    return None
