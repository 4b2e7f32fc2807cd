"""FourWS-v0's reward: named terms, replaceable.

The reward is a :class:`RewardFunction`: named terms computed from the step's info (the same
columns the env reports in ``info``), the action and the previous action, and the
termination flags; the env's reward is their sum, and every term is reported in
``info["reward_terms"]``. The default, :class:`StabilityReward`, runs inside the compiled
task kernel (its weights in :class:`RewardWeights`); any other reward runs in Python on the
batch after the kernel, in training as well (``agents.train`` passes ``env_kwargs["reward"]``
through, and reward wrappers work too)::

    class StayInside(RewardFunction):
        names = ("inside", "tracking")

        def terms(self, info, action, previous_action, terminated):
            err = (info["yaw_rate"] - info["yaw_rate_ref"]) / info["yaw_rate_max"]
            return {"inside": 1.0 - info["cost"], "tracking": -np.minimum(err**2, 1.0)}

    env = gym.make("FourWS-v0", reward=StayInside())

``terms`` receives arrays with one entry per sub-env (shape (N,); N = 1 for the single env);
it may call numba-compiled functions of its own. A plain function with the same signature
returning a dict works too (its term names are fixed by its first call).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fourws_gym.config import check_range
from fourws_gym.physics._jit import jit
from fourws_gym.spec import INFO_NAMES

__all__ = ["STABILITY_TERMS", "RewardFunction", "RewardWeights", "StabilityReward", "as_reward"]

_I = {name: j for j, name in enumerate(INFO_NAMES)}
I_INSIDE = _I["inside_envelope"]
I_MARGIN = _I["envelope_margin"]
I_R = _I["yaw_rate"]
I_RREF = _I["yaw_rate_ref"]
I_RMAX = _I["yaw_rate_max"]
I_BETA = _I["beta"]

STABILITY_TERMS = ("alive", "inside", "violation", "tracking", "sideslip", "effort", "rate", "termination")

# ---- weight row (RewardWeights.to_array) ---------------------------------------------------
W_INSIDE = 0
W_VIOL = 1
W_TRACK = 2
W_BETA = 3
W_EFFORT = 4
W_RATE = 5
W_TERM = 6
W_DEPTH_CLIP = 7
W_BETA_SCALE = 8
W_TRACK_SCALE = 9
NW = 10


@dataclass(frozen=True)
class RewardWeights:
    """Weights of :class:`StabilityReward`'s terms.

    reward = alive + inside + violation + tracking + sideslip + effort + rate (+ termination),
    with alive = violation + tracking + sideslip + effort + rate weights, so that every
    step's reward lies in [0, alive + inside] and ending an episode early never pays.

    :param inside: bonus while the true state is inside S_c
    :param violation: penalty weight on the clipped violation depth min(-margin, clip) / clip
    :param tracking: penalty weight on min(((r - r_ref) / (tracking_scale r_max))^2, 1)
    :param sideslip: penalty weight on min((beta / sideslip_scale)^2, 1)
    :param effort: penalty weight on the mean squared action
    :param rate: penalty weight on the mean squared half action change
    :param termination: one-off penalty on spin-out / stall
    :param violation_depth_clip: depth (in margin units) where the violation penalty saturates
    :param sideslip_scale: sideslip normalization [rad]
    :param tracking_scale: yaw error (as a share of the yaw bound r_max = mu g / v_x) where the
        tracking penalty saturates; small enough that cancelling part of the driver's demand
        costs more than it saves elsewhere
    """

    inside: float = 0.2
    violation: float = 0.3
    tracking: float = 0.5
    sideslip: float = 0.1
    effort: float = 0.02
    rate: float = 0.05
    termination: float = 10.0
    violation_depth_clip: float = 1.0
    sideslip_scale: float = math.radians(5.0)
    tracking_scale: float = 0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            check_range(f.name, getattr(self, f.name), 0.0, 1000.0)
        for name in ("violation_depth_clip", "sideslip_scale", "tracking_scale"):
            check_range(name, getattr(self, name), 0.0, 1000.0, low_inclusive=False)

    def to_array(self) -> np.ndarray:
        """The weight row the kernel reads (layout ``W_*``)."""
        w = np.zeros(NW)
        w[W_INSIDE] = self.inside
        w[W_VIOL] = self.violation
        w[W_TRACK] = self.tracking
        w[W_BETA] = self.sideslip
        w[W_EFFORT] = self.effort
        w[W_RATE] = self.rate
        w[W_TERM] = self.termination
        w[W_DEPTH_CLIP] = self.violation_depth_clip
        w[W_BETA_SCALE] = self.sideslip_scale
        w[W_TRACK_SCALE] = self.tracking_scale
        return w


@jit(inline="always")
def stability_reward_row(
    info: np.ndarray, action: np.ndarray, prev: np.ndarray, n_used: float, terminated: bool,
    w: np.ndarray, terms: np.ndarray,
) -> float:
    """:class:`StabilityReward`'s terms of one env into ``terms`` (order
    :data:`STABILITY_TERMS`); returns their sum.

    :param info: the env's info row (columns :data:`~fourws_gym.spec.INFO_NAMES`)
    :param action: this step's action (3,) in actuator order, zero where not commanded
    :param prev: the previous step's action (3,)
    :param n_used: number of commanded actuators
    :param terminated: whether the step ended the episode (spin-out or stall)
    :param w: the weight row
    """
    clip = w[W_DEPTH_CLIP]
    depth = min(max(-info[I_MARGIN], 0.0), clip) / clip
    err = (info[I_R] - info[I_RREF]) / (w[W_TRACK_SCALE] * info[I_RMAX])
    bn = info[I_BETA] / w[W_BETA_SCALE]
    eff = 0.0
    rate = 0.0
    for j in range(3):
        eff += action[j] * action[j]
        da = 0.5 * (action[j] - prev[j])
        rate += da * da
    if n_used > 0:
        eff /= n_used
        rate /= n_used
    terms[0] = w[W_VIOL] + w[W_TRACK] + w[W_BETA] + w[W_EFFORT] + w[W_RATE]
    terms[1] = w[W_INSIDE] * info[I_INSIDE]
    terms[2] = -w[W_VIOL] * depth
    terms[3] = -w[W_TRACK] * min(err * err, 1.0)
    terms[4] = -w[W_BETA] * min(bn * bn, 1.0)
    terms[5] = -w[W_EFFORT] * eff
    terms[6] = -w[W_RATE] * rate
    terms[7] = -w[W_TERM] if terminated else 0.0
    tot = 0.0
    for j in range(8):
        tot += terms[j]
    return tot


@jit
def _stability_reward_batch(info, action, prev, n_used, terminated, w, terms, out):
    for i in range(info.shape[0]):
        out[i] = stability_reward_row(info[i], action[i], prev[i], n_used, terminated[i], w, terms[i])


class RewardFunction:
    """Base class of a reward: named terms whose sum is the reward.

    Subclasses set :attr:`names` and implement :meth:`terms`. Every term is reported in
    ``info["reward_terms"]``.
    """

    names: tuple[str, ...] = ()
    #: True only for rewards the task kernel computes itself (:class:`StabilityReward`)
    builtin: bool = False

    def terms(
        self, info: Mapping[str, np.ndarray], action: np.ndarray, previous_action: np.ndarray,
        terminated: np.ndarray,
    ) -> Mapping[str, np.ndarray]:
        """The reward terms of one step of N envs.

        :param info: info columns by name (the env's ``info`` keys), arrays of shape (N,)
        :param action: the applied actions (N, 3) in actuator order (overlay, rear steer, yaw
            moment), in [-1, 1], zero for actuators the agent does not command
        :param previous_action: the previous step's actions (N, 3) (zero after a reset)
        :param terminated: (N,) whether the step ended the episode (spin-out or stall)
        :return: term name -> array (N,), the keys :attr:`names`
        """
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A plain description for run directories and reports."""
        return {"class": f"{type(self).__module__}.{type(self).__qualname__}", "names": list(self.names)}


class StabilityReward(RewardFunction):
    """The default reward of FourWS-v0 (formula in :class:`~fourws_gym.envs.FourWSEnv`'s
    docstring and :class:`RewardWeights`); computed inside the task kernel.

    :param weights: the weights (a :class:`RewardWeights` or a dict of its fields)
    """

    names = STABILITY_TERMS
    builtin = True

    def __init__(self, weights: RewardWeights | Mapping[str, float] | None = None) -> None:
        from fourws_gym.config import build

        self.weights = build(RewardWeights, weights, "reward_weights")
        self.weight_row = self.weights.to_array()
        self.n_used = 3.0

    def terms(
        self, info: Mapping[str, np.ndarray], action: np.ndarray, previous_action: np.ndarray,
        terminated: np.ndarray,
    ) -> Mapping[str, np.ndarray]:
        rows = np.ascontiguousarray(np.stack([np.asarray(info[n], dtype=np.float64) for n in INFO_NAMES], axis=1))
        n = rows.shape[0]
        terms = np.zeros((n, len(self.names)))
        out = np.zeros(n)
        used = float(np.count_nonzero(np.any(np.asarray(action) != 0.0, axis=0))) or self.n_used
        _stability_reward_batch(
            rows, np.ascontiguousarray(action, dtype=np.float64),
            np.ascontiguousarray(previous_action, dtype=np.float64), used,
            np.asarray(terminated, dtype=np.bool_), self.weight_row, terms, out,
        )
        return {name: terms[:, j] for j, name in enumerate(self.names)}

    def describe(self) -> dict[str, Any]:
        from fourws_gym.config import to_dict

        return {**super().describe(), "weights": to_dict(self.weights)}


class _CallableReward(RewardFunction):
    def __init__(self, fn: Callable[..., Mapping[str, np.ndarray]]) -> None:
        self.fn = fn
        self.names = ()

    def terms(
        self, info: Mapping[str, np.ndarray], action: np.ndarray, previous_action: np.ndarray,
        terminated: np.ndarray,
    ) -> Mapping[str, np.ndarray]:
        out = self.fn(info, action, previous_action, terminated)
        if not self.names and isinstance(out, Mapping):
            self.names = tuple(out)
        return out

    def describe(self) -> dict[str, Any]:
        fn = self.fn
        return {"function": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"}


def as_reward(
    reward: RewardFunction | Callable[..., Mapping[str, np.ndarray]] | None,
    weights: RewardWeights | Mapping[str, float] | None,
) -> RewardFunction:
    """The env's reward from its ``reward`` and ``reward_weights`` arguments.

    :param reward: a :class:`RewardFunction`, a function with the signature of
        :meth:`RewardFunction.terms`, or None (:class:`StabilityReward`)
    :param weights: weights of the default reward (only without ``reward``)
    """
    if reward is None:
        return StabilityReward(weights)
    if weights is not None:
        raise ValueError(
            "reward_weights configure the default StabilityReward; with reward=... pass the "
            "weights to your reward instead"
        )
    if isinstance(reward, RewardFunction):
        return reward
    if callable(reward):
        return _CallableReward(reward)
    raise ValueError(
        f"reward={reward!r} must be a RewardFunction, a callable (info, action, previous_action, "
        f"terminated) -> dict of terms, or None"
    )
