"""Shared fixtures of the physics-core tests: the two vehicle presets and small helpers."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

# This process compiles every kernel itself (none from numba's on-disk cache), so that kernels
# compared in-process were compiled alike (fourws_gym/physics/_jit.py, CACHE). The variable is
# read once, at the first import, and removed again so that the subprocesses the tests start
# use the cache as a user's process does.
os.environ["FOURWS_NUMBA_CACHE"] = "0"
import fourws_gym
from fourws_gym.params import VehicleParams, load_vehicle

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
