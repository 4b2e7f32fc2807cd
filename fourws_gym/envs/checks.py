"""Argument checks shared by the Gymnasium adapters: actions, seeds, info rows."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from fourws_gym.spec import INFO_BOOL, INFO_NAMES

__all__ = ["MAX_SEED", "check_action", "check_seed", "check_seeds", "info_row_to_dict"]

MAX_SEED = 2**62  # seeds are in [0, MAX_SEED); the vector env's s + i must stay below it too


def check_action(action: Any, n_actions: int, batch: int | None, clip: bool = True) -> np.ndarray:
    """Validate an action (shape, real numbers, finiteness), then clip it to [-1, 1]
    (documented behaviour).

    :param action: the action (n_actions,) or the batch (batch, n_actions)
    :param n_actions: commanded actuators
    :param batch: number of sub-envs, or None for a single env
    :param clip: clip here (False: the caller's kernel clips)
    :return: the (clipped) float64 array
    """
    want = (n_actions,) if batch is None else (batch, n_actions)
    if isinstance(action, np.ndarray) and action.dtype.kind == "f" and action.shape == want:
        a = action.astype(np.float64)
        if math.isfinite(float(a.sum())):
            return np.clip(a, -1.0, 1.0) if clip else a
    if isinstance(action, str | bytes | dict):
        raise ValueError(f"action={action!r} must be an array of {want} real numbers in [-1, 1]")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action={action!r} is not an array of real numbers: {exc}") from exc
    if raw.dtype.kind not in "biuf":
        raise ValueError(
            f"action has dtype {raw.dtype}; expected real numbers of shape {want} in [-1, 1]"
        )
    a = raw.astype(np.float64)
    if a.shape != want:
        raise ValueError(f"action has shape {a.shape}, expected {want}")
    if not np.isfinite(a).all():
        bad = tuple(int(k) for k in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"action contains NaN or inf at index {bad}: {float(a[bad])!r}")
    return np.clip(a, -1.0, 1.0)


def check_seed(seed: object, name: str = "seed") -> int:
    """A seed: an integer in [0, 2**62) (not a bool)."""
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, numbers.Integral):
        raise ValueError(f"{name}={seed!r} must be an integer in [0, 2**62)")
    s = int(seed)
    if not (0 <= s < MAX_SEED):
        raise ValueError(f"{name}={seed!r} is out of range; allowed: 0 <= {name} < 2**62")
    return s


def check_seeds(seed: int | Sequence[int], n: int) -> np.ndarray:
    """The per-sub-env seed keys of a vector env: an int s (sub-env i gets s + i) or one
    seed per sub-env; every key in [0, 2**62)."""
    if isinstance(seed, Sequence) or isinstance(seed, np.ndarray):
        keys = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        if len(keys) != n:
            raise ValueError(f"seed list has {len(keys)} entries, expected {n}")
        return np.array(keys, dtype=np.int64)
    s = check_seed(seed)
    if s + n - 1 >= MAX_SEED:
        raise ValueError(f"seed={seed!r}: sub-env seeds seed + i must stay below 2**62 ({n} sub-envs)")
    return s + np.arange(n, dtype=np.int64)


def info_row_to_dict(info: np.ndarray, rew: np.ndarray, reward_names: Sequence[str]) -> dict[str, Any]:
    """Info dict of one env from its info and reward-term rows."""
    d: dict[str, Any] = dict(zip(INFO_NAMES, info.tolist()))
    for k in INFO_BOOL:
        d[k] = bool(d[k])
    d["reward_terms"] = dict(zip(reward_names, rew.tolist()))
    return d
