"""The training curriculum's draws: the steering amplitude (``Curriculum.steer_level``) and the
shares of the driver-input kinds (``Curriculum.profile_shares``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fourws_gym import maneuvers as M
from fourws_gym.curriculum import CU_PROFILE, DEFAULT_PROFILE_SHARES, PROFILES, Curriculum, sample_scenario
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


# ---- the shares of the driver-input kinds ----------------------------------------------------

_KIND_OF = {  # PROFILES order; the two ramp kinds share K_RAMP_STEP and differ by their rate
    "straight": M.K_CONST, "sine": M.K_SINE, "sine_with_dwell": M.K_SWD, "single_sine": M.K_SINGLE_SINE,
    "multisine": M.K_MULTISINE,
}


def _kind_shares(cu: Curriculum, n: int = 4000) -> dict[str, float]:
    row, pn = cu.to_array(False), SEDAN.to_array()
    s = np.zeros(M.NSC)
    names = []
    for ep in range(n):
        sample_scenario(np.int64(11), np.int64(ep), row, pn, s)
        kind = int(s[M.S_KIND])
        if kind == M.K_RAMP_STEP:
            names.append("fast_ramp" if s[M.S_RATE] >= math.radians(200.0) - 1e-12 else "slow_ramp")
        else:
            names.append(next(k for k, v in _KIND_OF.items() if v == kind))
    return {name: names.count(name) / n for name in PROFILES}


def test_profile_shares_default_is_the_documented_mix() -> None:
    got = _kind_shares(Curriculum())
    for name, want in zip(PROFILES, DEFAULT_PROFILE_SHARES):
        assert abs(got[name] - want) < 3.0 * math.sqrt(want * (1.0 - want) / 4000) + 1e-9, (name, got[name], want)


def test_profile_shares_choose_the_kinds() -> None:
    swd = Curriculum(profile_shares=(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0))
    assert _kind_shares(swd, 500)["sine_with_dwell"] == 1.0
    mix = _kind_shares(Curriculum(profile_shares=(0.0, 0.5, 0.0, 0.0, 0.5, 0.0, 0.0)))
    assert abs(mix["fast_ramp"] - 0.5) < 0.03 and abs(mix["sine_with_dwell"] - 0.5) < 0.03
    assert mix["straight"] == mix["multisine"] == 0.0


def test_the_default_shares_keep_the_draws_of_the_fixed_thresholds() -> None:
    """The kernel's thresholds for the default shares are the literals the draw used before the
    knob (0.05, 0.25, 0.35, 0.5, 0.65, 0.8), so every default episode is drawn as before."""
    row = Curriculum().to_array(False)
    assert row[CU_PROFILE : CU_PROFILE + 6].tolist() == [0.05, 0.25, 0.35, 0.5, 0.65, 0.8]


@pytest.mark.parametrize(
    ("shares", "match"),
    [
        ((0.5, 0.5), "must list 7 shares"),
        ((0.2, 0.2, 0.2, 0.2, 0.2, 0.2, -0.2), r"profile_shares\[multisine\]"),
        ((0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2), "must sum to 1"),
    ],
)
def test_bad_profile_shares_are_a_clear_error(shares: tuple, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=match):
        Curriculum(profile_shares=shares)


# ---- issue 21: the driver's steer never passes the steering wheel's end stop -----------------

SEDAN = load_vehicle("sedan")
# an oversteering car (K = -0.44 s^2/m^2) whose critical speed sqrt(-1/K) = 1.5 m/s lies below
# every curriculum speed: there 1 + K v^2 < 0, the linear steer for mu g has the wrong sign, and
# min(level x sw_lim, 540 deg) did not bound its magnitude (thousands of degrees at the wheel)
OVERSTEER = SEDAN.with_changes(
    mass=9877.0, yaw_inertia=5.0, cg_to_front_axle=4.63, cg_to_rear_axle=2.11, min_speed=3.0, steering_ratio=2.0,
    tire={"model": "linear", "cornering_stiffness_front": 1.69e3, "cornering_stiffness_rear": 1.42e3},
)


@pytest.mark.parametrize("case", ["ratio_1", "ratio_4_rack_30", "oversteer", "oversteer_ratio_16", "sedan"])
def test_curriculum_amplitude_stays_within_540_deg_and_the_end_stop(case: str) -> None:
    veh = {
        "ratio_1": SEDAN.with_changes(steering_ratio=1.0), "oversteer": OVERSTEER, "sedan": SEDAN,
        "oversteer_ratio_16": OVERSTEER.with_changes(steering_ratio=16.0),  # end stop 720 deg: 540 caps
    }.get(case)
    if veh is None:
        veh = SEDAN.with_changes(steering_ratio=4.0, road_wheel_angle_max=math.radians(30.0))
    rack = getattr(veh, "road_wheel_angle_max", math.radians(45.0))
    cu = Curriculum(steer_level=(0.0, 10.0), speed_kmh=(20.0, 200.0), mu=(0.1, 1.5))
    row, pn = cu.to_array(True), veh.to_array()
    stop = min(math.radians(540.0), veh.steering_ratio * rack)
    s = np.zeros(M.NSC)
    amps = []
    for ep in range(3000):
        sample_scenario(np.int64(3), np.int64(ep), row, pn, s)
        amps.append(abs(s[M.S_AMP]))
    amps_ = np.asarray(amps)
    assert amps_.max() <= stop * (1.0 + 1e-12)
    assert amps_.max() >= 0.99 * stop  # the cap is reached (steer_level up to 10)


@pytest.mark.parametrize("case", ["ratio_1", "oversteer"])
def test_random_curriculum_road_wheel_angles_stay_at_the_rack(case: str) -> None:
    """Issue 21's crash: a two-track car with steering ratio 1.0 turned the curriculum's 540 deg
    into a 540 deg road-wheel angle, cos(delta_f) + cos(delta_r) = 0 and the yaw-moment split
    divided by zero. Every step's driver road-wheel angle stays within road_wheel_angle_max
    (multisines included: the steering wheel stops at its end stop) and nothing raises."""
    import fourws_gym as fw

    veh = SEDAN.with_changes(model="two_track", steering_ratio=1.0) if case == "ratio_1" else OVERSTEER
    env = fw.FourWSVectorEnv(16, vehicle=veh, actuators="rear", curriculum={"steer_level": (2.0, 10.0)}, dt=0.02)
    env.reset(seed=0)
    rack = math.radians(45.0)  # the default road_wheel_angle_max
    peak = 0.0
    for _ in range(600):
        _, _, _, _, info = env.step(np.zeros((16, 1)))
        assert np.all(np.abs(info["delta_f_driver"]) <= rack * (1.0 + 1e-12))
        assert np.all(np.abs(info["steering_wheel"]) <= veh.steering_ratio * rack * (1.0 + 1e-12))
        peak = max(peak, float(np.abs(info["delta_f_driver"]).max()))
    assert peak >= 0.99 * rack  # the episodes do steer to the stop
