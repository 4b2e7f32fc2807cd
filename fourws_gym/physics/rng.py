"""Counter-based random numbers for the kernels.

Every random number is a pure function of (key, episode, step, channel): a splitmix64 hash
of the four integers. Sub-env i of a vector env seeded s draws exactly what a single env
seeded s + i draws, without a Python loop over environments and without shared state.
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics._jit import jit

__all__ = ["EPISODE_DRAW", "hash_normal", "hash_normal_pair", "hash_uniform"]

# the "step" index of per-episode draws (distinct from any step counter); channels: the
# curriculum sampler uses 0-39, the instrumented vehicle 40-49
EPISODE_DRAW = 1 << 50

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_K1 = np.uint64(0xD6E8FEB86659FD93)
_K2 = np.uint64(0xA0761D6478BD642F)
_K3 = np.uint64(0xE7037ED1A0B428DB)
_INV53 = 1.0 / 9007199254740992.0


@jit(inline="always")
def _mix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def hash_uniform(key: np.int64, episode: np.int64, step: np.int64, channel: np.int64) -> float:
    """Uniform number in (0, 1) determined by the four integers."""
    z = _mix(np.uint64(key) + _GOLD)
    z = _mix(z ^ (np.uint64(episode) * _K1))
    z = _mix(z ^ (np.uint64(step) * _K2))
    z = _mix(z ^ (np.uint64(channel) * _K3))
    return (float(z >> _S11) + 0.5) * _INV53


@jit
def hash_normal(key: np.int64, episode: np.int64, step: np.int64, channel: np.int64) -> float:
    """Standard normal number (Box-Muller on two hashed uniforms)."""
    u1 = hash_uniform(key, episode, step, 2 * channel)
    u2 = hash_uniform(key, episode, step, 2 * channel + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@jit
def hash_normal_pair(
    key: np.int64, episode: np.int64, step: np.int64, channel: np.int64
) -> tuple[float, float]:
    """Two independent standard normals (both Box-Muller outputs of one uniform pair)."""
    u1 = hash_uniform(key, episode, step, 2 * channel)
    u2 = hash_uniform(key, episode, step, 2 * channel + 1)
    rad = math.sqrt(-2.0 * math.log(u1))
    ang = 2.0 * math.pi * u2
    return rad * math.cos(ang), rad * math.sin(ang)
