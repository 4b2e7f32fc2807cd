"""The training curriculum's steering-amplitude draw (``Curriculum.steer_level``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fourws_gym import maneuvers as M
from fourws_gym.curriculum import Curriculum, sample_scenario
from fourws_gym.params import load_vehicle
from fourws_gym.physics.common import GRAVITY
from fourws_gym.scenarios import steer_for_lateral_accel_deg


def _levels(cu: Curriculum, n: int = 2000) -> np.ndarray:
    """|amplitude| / the linear steer for mu g of n drawn episodes (sine-like kinds only: the
    multisine splits its amplitude, a straight has none), with the 540 deg cap excluded."""
    veh = load_vehicle("sedan")
    row, pn = cu.to_array(False), veh.to_array()
    s = np.zeros(M.NSC)
    out = []
    for ep in range(n):
        sample_scenario(np.int64(7), np.int64(ep), row, pn, s)
        if s[M.S_KIND] in (M.K_CONST, M.K_MULTISINE) or abs(s[M.S_AMP]) >= math.radians(540.0) - 1e-9:
            continue
        sw_lim = steer_for_lateral_accel_deg(veh, s[M.S_V0] * 3.6, s[M.S_MU0] * GRAVITY)
        out.append(math.degrees(abs(s[M.S_AMP])) / sw_lim)
    return np.asarray(out)


def test_default_amplitudes_are_the_documented_skewed_draw() -> None:
    lv = _levels(Curriculum())
    assert lv.min() >= 0.2 - 1e-9 and lv.max() <= 4.5 + 1e-9
    # 0.2 + 4.3 u^2: median 0.2 + 4.3 / 4 = 1.275; share above 3.5x = 1 - sqrt(3.3 / 4.3) = 0.124
    assert abs(np.median(lv) - 1.275) < 0.1
    assert abs(np.mean(lv > 3.5) - 0.124) < 0.03


def test_steer_level_range_and_skew() -> None:
    lv = _levels(Curriculum(steer_level=(2.5, 4.5), steer_level_skew=1.0))
    assert lv.min() >= 2.5 - 1e-9 and lv.max() <= 4.5 + 1e-9
    assert abs(np.median(lv) - 3.5) < 0.1  # uniform


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steer_level": (3.0, 1.0)}, "steer_level"),
        ({"steer_level": (-1.0, 1.0)}, r"steer_level\[0\]"),
        ({"steer_level_skew": 0.0}, "steer_level_skew"),
    ],
)
def test_bad_steer_level_is_a_clear_error(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Curriculum(**kwargs)
