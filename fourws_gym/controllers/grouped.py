"""One stateless controller per group of sub-envs, behind one SB3 ``predict``.

A vector env whose sub-envs drive different nominal vehicles (``FourWSVectorEnv(vehicle=[...])``)
needs each sub-env's baseline built for its own vehicle: :class:`GroupedPolicy` sends sub-env
i's observation to ``policies[groups[i]]`` and puts the actions back in sub-env order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["GroupedPolicy"]


class GroupedPolicy:
    """Sub-env i is driven by ``policies[groups[i]]``.

    Only for stateless policies (the baselines of :mod:`fourws_gym.controllers`): each is
    called on its own sub-envs' observations with ``state=None``.

    :param policies: controllers with the SB3 ``predict`` interface
    :param groups: for every sub-env, the index of its policy, shape (N,)
    """

    def __init__(self, policies: Sequence[Any], groups: Sequence[int] | np.ndarray) -> None:
        self.policies = list(policies)
        if not self.policies:
            raise ValueError("policies is empty: give at least one controller")
        g = np.asarray(groups)
        if g.ndim != 1 or g.size == 0 or not np.issubdtype(g.dtype, np.integer):
            raise ValueError(f"groups={groups!r} must be a non-empty 1-D sequence of integers")
        if g.min() < 0 or g.max() >= len(self.policies):
            raise ValueError(
                f"groups has entries {sorted(set(g.tolist()))}, allowed 0..{len(self.policies) - 1} "
                f"(one per policy)"
            )
        self.groups = g.astype(np.int64)
        self._index = [np.flatnonzero(self.groups == k) for k in range(len(self.policies))]

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3 interface on a batch (N, n_obs), N = ``len(groups)``."""
        obs = np.asarray(observation)
        if obs.ndim != 2 or obs.shape[0] != len(self.groups):
            raise ValueError(
                f"observation has shape {obs.shape}, expected ({len(self.groups)}, n_obs): one row per sub-env"
            )
        out: np.ndarray | None = None
        for pol, idx in zip(self.policies, self._index):
            if idx.size == 0:
                continue
            a, _ = pol.predict(obs[idx], deterministic=deterministic)
            a = np.asarray(a)
            if out is None:
                out = np.zeros((obs.shape[0],) + a.shape[1:], dtype=a.dtype)
            out[idx] = a
        assert out is not None  # groups is non-empty
        return out, state

    def predict_rows(self, observation: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The actions of the sub-envs ``rows`` only, from their observations
        ``observation`` (len(rows), n_obs), each by its own group's policy."""
        obs = np.asarray(observation)
        r = np.asarray(rows, dtype=np.intp)
        if obs.ndim != 2 or obs.shape[0] != r.shape[0]:
            raise ValueError(f"observation has shape {obs.shape}, expected ({r.shape[0]}, n_obs): one row per row")
        g = self.groups[r]
        out: np.ndarray | None = None
        for k, pol in enumerate(self.policies):
            sel = np.flatnonzero(g == k)
            if sel.size == 0:
                continue
            a = np.asarray(pol.predict(obs[sel])[0])
            if out is None:
                out = np.zeros((obs.shape[0],) + a.shape[1:], dtype=a.dtype)
            out[sel] = a
        if out is None:
            return np.zeros((0, 0), dtype=np.float32)
        return out

