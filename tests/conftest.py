"""Shared fixtures of the physics-core tests: the two vehicle presets and small helpers."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

# With the strict IEEE kernels (the default) a kernel loaded from numba's on-disk cache gives
# the bits of one compiled in the process (tests/test_env.py checks it in subprocesses), so the
# suite uses the cache like a user's process: each kernel is compiled once, by whichever test
# (or subprocess) needs it first. With FOURWS_FASTMATH=1 the bits depend on the cache history,
# so this process then compiles every kernel itself (FOURWS_NUMBA_CACHE=0, read once at the
# first import and removed again, so that the subprocesses the tests start still use the cache).
_FASTMATH = os.environ.get("FOURWS_FASTMATH", "0") == "1"
if _FASTMATH:
    os.environ["FOURWS_NUMBA_CACHE"] = "0"
import fourws_gym  # noqa: E402
from fourws_gym.params import VehicleParams, load_vehicle  # noqa: E402

if _FASTMATH:
    del os.environ["FOURWS_NUMBA_CACHE"]
    assert not fourws_gym.physics._jit.CACHE, "fourws_gym was imported before tests/conftest.py"


@pytest.fixture(scope="session")
def sedan() -> VehicleParams:
    """The single-track brush-tire sedan preset."""
    return load_vehicle("sedan")


@pytest.fixture(scope="session")
def fourwdev() -> VehicleParams:
    """The two-track UniTire 4WDEV preset of seed 001 (Table I)."""
    return load_vehicle("4wdev")


@pytest.fixture(scope="session")
def linear_sedan(sedan: VehicleParams) -> VehicleParams:
    """The sedan with linear tires (F_y = -C alpha)."""
    return dataclasses.replace(sedan, tire=dataclasses.replace(sedan.tire, model="linear"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (each test gets a fresh one)."""
    return np.random.default_rng(20240611)
