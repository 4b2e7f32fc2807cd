"""Left-right mirror symmetry of FourWS-v0: maps for observations and actions, and a wrapper
that makes any policy mirror-symmetric.

Mirroring the world about the vehicle's x axis flips the sign of every lateral quantity
(beta, r, a_y, steer angles, yaw moment, r_ref, signed utilizations) and keeps speed,
friction, margin and a_x. A correct stability controller commutes with the mirror:
pi(M_o o) = M_a pi(o). A policy that does not yaws the car on a straight road, where the
observation is (up to noise) its own mirror image.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fourws_gym.spec import FOURWS_OBS, FOURWS_OBS_INNOVATION

OBS_MIRROR = FOURWS_OBS.mirror_signs  # -1: flips under the mirror, +1: kept
OBS_MIRROR_INNOVATION = FOURWS_OBS_INNOVATION.mirror_signs  # the same with observe_innovation=True

__all__ = ["MirrorSymmetricPolicy", "mirror_action", "mirror_observation"]


def mirror_observation(obs: np.ndarray) -> np.ndarray:
    """The mirror image of FourWS-v0 observations, shape (..., 16), or (..., 17) with
    ``observe_innovation=True``."""
    obs = np.asarray(obs)
    signs = OBS_MIRROR_INNOVATION if obs.shape[-1:] == (len(OBS_MIRROR_INNOVATION),) else OBS_MIRROR
    return (obs * signs.astype(obs.dtype)).astype(obs.dtype, copy=False)


def mirror_action(action: np.ndarray) -> np.ndarray:
    """The mirror image of actions: every actuator (overlay, rear steer, yaw moment) flips."""
    return -np.asarray(action)


class MirrorSymmetricPolicy:
    """Wrap a policy with the SB3 ``predict`` interface so that it is exactly mirror-symmetric:
    a(o) = (pi(o) + M_a pi(M_o o)) / 2 = (pi(o) - pi(M_o o)) / 2.

    Deterministic policies only (stochastic samples would not cancel); recurrent state is
    not supported.

    :param policy: any object with ``predict(obs, state=None, episode_start=None,
        deterministic=True) -> (action, state)``
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if not deterministic:
            raise ValueError("MirrorSymmetricPolicy needs deterministic=True")
        obs = np.asarray(observation)
        batch = obs.ndim == 2
        both = np.concatenate([obs, mirror_observation(obs)]) if batch else np.stack(
            [obs, mirror_observation(obs)]
        )
        act, _ = self.policy.predict(both, state=None, episode_start=None, deterministic=True)
        act = np.asarray(act)
        n = obs.shape[0] if batch else 1
        a = 0.5 * (act[:n] + mirror_action(act[n:]))
        return (a if batch else a[0]), state
