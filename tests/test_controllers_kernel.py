"""The compiled kernel of the baseline controllers against their numpy implementation.

Every comparison is on the float64 actions before ``predict``'s float32 cast
(``action_values(obs)`` against ``action_values(obs, "numpy")``), absolute, to ``ATOL``; the
closed loop is compared bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from fourws_gym.controllers import AnalyticFourWS, AnalyticGains, DualSpeedFeedforward, PassiveFWS
from fourws_gym.controllers import kernel as K
from fourws_gym.envs import FourWSVectorEnv
from fourws_gym.evaluation import RECORD_KEYS, rollout
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.scenarios import EVALUATION_SCENARIOS
from fourws_gym.spec import FOURWS_OBS

ATOL = 1e-12
BENCHMARK = (*EVALUATION_SCENARIOS, "straight", "fmvss126_swd_5a")
SEEDS = (0, 1)
# a gain set with every blend strictly inside (0, 1) and every gate and deadband on
MIXED = dataclasses.replace(AnalyticGains(), ff_nonlinear=0.5, rear_release=0.5, front_gate=0.3, yaw_deadband=0.01)
GAIN_SETS = {"default": AnalyticGains(), "v1": AnalyticGains.v1(), "mixed": MIXED}
MODES = [("sedan", "rear"), ("sedan", "front_rear"), ("4wdev", "rear"), ("4wdev", "front_rear"),
         ("4wdev", "front_rear_yaw")]
IX = {name: FOURWS_OBS.index(name) for name in FOURWS_OBS.names}


def family(vehicle: str | VehicleParams, actuators: str) -> list[Any]:
    """Every controller the kernel implements, for one vehicle and actuator mode."""
    return [
        PassiveFWS(vehicle, actuators),
        DualSpeedFeedforward(vehicle, actuators),
        DualSpeedFeedforward(vehicle, actuators, threshold=0.2),
        *(AnalyticFourWS(vehicle, actuators, g) for g in GAIN_SETS.values()),
    ]


def max_difference(ctrl: Any, obs: np.ndarray) -> float:
    """Largest |kernel - numpy| over the actions of ``obs``."""
    k, n = ctrl.action_values(obs), ctrl.action_values(obs, "numpy")
    assert k.shape == n.shape == obs.shape[:-1] + (len(ctrl.action_index),)
    return float(np.max(np.abs(k - n), initial=0.0))


def assert_backends_agree(ctrls: Sequence[Any], obs: np.ndarray, atol: float = ATOL) -> float:
    worst = 0.0
    for ctrl in ctrls:
        d = max_difference(ctrl, obs)
        label = f"{type(ctrl).__name__}({ctrl.vehicle.name}, {ctrl.actuators})"
        assert d <= atol, f"{label}: kernel and numpy differ by {d:.3g} on {len(obs)} observations"
        worst = max(worst, d)
    return worst


class Reference:
    """A controller's numpy implementation behind the SB3 ``predict``."""

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.ctrl.predict_reference(obs), state


def benchmark_env(vehicle: str, actuators: str, innovation: bool = False,
                  names: Sequence[str] = BENCHMARK, seeds: Sequence[int] = SEEDS) -> tuple[FourWSVectorEnv, list[int]]:
    """A vector env with every maneuver of ``names`` once per noise seed, and the seeds to reset it with."""
    env = FourWSVectorEnv(len(names) * len(seeds), vehicle=vehicle, actuators=actuators,
                          scenario=list(names) * len(seeds), observe_innovation=innovation)
    return env, [s for s in seeds for _ in names]


def closed_loop_observations(vehicle: str, actuators: str, innovation: bool,
                             driver: Callable[[FourWSVectorEnv], Any], names: Sequence[str] = BENCHMARK) -> np.ndarray:
    """Every observation of one episode of each maneuver of ``names`` (and noise seed), the car
    driven by ``driver``'s numpy implementation: (steps, n_obs)."""
    env, seeds = benchmark_env(vehicle, actuators, innovation, names)
    ctrl = driver(env)
    obs, _ = env.reset(seed=seeds)
    rows = [obs]
    done = np.zeros(env.num_envs, dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, _ = env.step(ctrl.predict_reference(obs))
        rows.append(obs[~done])  # an episode's last observation, not the next one's first
        done |= terminated | truncated
    return np.concatenate(rows)


DRIVERS: dict[str, Callable[[FourWSVectorEnv], Any]] = {
    **{name: (lambda env, g=g: AnalyticFourWS.from_env(env, gains=g)) for name, g in GAIN_SETS.items()},
    "passive": lambda env: PassiveFWS.from_env(env),  # spins: the observations of deep saturation
}
# each mode with and without the innovation, the four drivers in turn (each drives both
# vehicles and both observation widths); the full product is the slow test below
COVER = [(veh, act, inn, list(DRIVERS)[(2 * i + int(inn)) % len(DRIVERS)])
         for i, (veh, act) in enumerate(MODES) for inn in (False, True)]


@pytest.mark.parametrize(("vehicle", "actuators", "innovation", "driver"), COVER)
def test_kernel_equals_numpy_on_every_observation_of_the_benchmark_maneuvers(
    vehicle: str, actuators: str, innovation: bool, driver: str
) -> None:
    """The 13 benchmark maneuvers (the evaluation suite, the straight road, FMVSS 126 at 5 A),
    two noise seeds, the closed loop of ``driver``: every controller's kernel equals its numpy
    law on every observation of the episodes (and on their first 16 components, when 17)."""
    obs = closed_loop_observations(vehicle, actuators, innovation, DRIVERS[driver])
    assert obs.shape[1] == (17 if innovation else 16) and len(obs) > 10_000
    ctrls = family(vehicle, actuators)
    assert_backends_agree(ctrls, obs)
    if innovation:
        assert_backends_agree(ctrls, obs[:, :16])


@pytest.mark.slow
@pytest.mark.parametrize("driver", list(DRIVERS))
@pytest.mark.parametrize("innovation", [False, True])
@pytest.mark.parametrize(("vehicle", "actuators"), MODES)
def test_kernel_equals_numpy_on_every_closed_loop(vehicle: str, actuators: str, innovation: bool, driver: str) -> None:
    """The full product of modes, observation widths and drivers."""
    obs = closed_loop_observations(vehicle, actuators, innovation, DRIVERS[driver])
    assert_backends_agree(family(vehicle, actuators), obs)


def _box_observations(width: int, dtype: type, n: int = 20_000, seed: int = 0) -> np.ndarray:
    """Observations over the whole box (-5..5), with speeds from 0 (below the model's minimum)
    to 40 m/s, friction from below 0 to 1.6, and rows with exact zeros."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-5.0, 5.0, (n, width))
    obs[:, IX["vx_hat"]] = rng.uniform(0.0, 1.0, n)
    obs[:, IX["mu_observed"]] = rng.uniform(-0.2, 1.6, n)
    obs[::50, IX["mu_observed"]] = 0.0
    obs[1::50, IX["ax_measured"]] = 0.0  # no longitudinal force: the drive split's edge
    obs[2::50, IX["yaw_rate_ref"]] = 0.0  # no yaw demand: no feedforward force
    obs[3::50, IX["vx_hat"]] = 0.0
    obs[4::50] = 0.0
    # a band of speeds inside the mode weight's fade for each vehicle (17-20 m/s)
    obs[5::10, IX["vx_hat"]] = rng.uniform(0.40, 0.52, len(obs[5::10]))
    return obs.astype(dtype)


BOX_VEHICLES = {
    "sedan": lambda: load_vehicle("sedan"),
    "4wdev": lambda: load_vehicle("4wdev"),
    "sedan_two_track": lambda: load_vehicle("sedan_two_track"),  # UniTire on the sedan
    "sedan_heavy_fore": lambda: load_vehicle("sedan_heavy_fore"),
    "sedan_linear_tire": lambda: load_vehicle("sedan").with_changes(tire={"model": "linear"}),
    "4wdev_curved_unitire": lambda: load_vehicle("4wdev").with_changes(tire={"curvature_factor": 0.6}),
}


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("width", [16, 17])
@pytest.mark.parametrize("vehicle", list(BOX_VEHICLES))
def test_kernel_equals_numpy_on_random_observations_over_the_box(vehicle: str, width: int, dtype: type) -> None:
    veh = BOX_VEHICLES[vehicle]()
    obs = _box_observations(width, dtype)
    for actuators in ("rear", "front_rear", "front_rear_yaw"):
        assert_backends_agree(family(veh, actuators), obs)


def _rear_saturation_ax(veh: VehicleParams, v: float, mu: float, r_des: float, lo: float, hi: float) -> float:
    """The a_x [m/s^2] in (lo, hi) at which the rear feedforward force of r_des at speed v
    equals the rear axle's capacity (bisection)."""
    from fourws_gym.physics.common import axle_loads_array, lateral_capacity_array

    a, b, h, m = veh.cg_to_front_axle, veh.cg_to_rear_axle, veh.cg_height, veh.mass
    fyr = m * v * r_des * a / veh.wheelbase

    def excess(ax: float) -> float:
        _, fzr = axle_loads_array(m, a, b, h, np.array([ax]))
        split = veh.drive_split_front if ax >= 0 else veh.brake_split_front
        return float(fyr / lateral_capacity_array(fzr, (1.0 - split) * m * np.array([ax]), np.array([mu]))[0]) - 1.0

    assert excess(lo) * excess(hi) < 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) * excess(lo) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_kernel_equals_numpy_where_the_brush_inverse_is_ill_conditioned(side: float) -> None:
    """Where the rear feedforward force reaches the rear capacity (q = |F| / D -> 1) the brush
    inverse 1 - (1 - q)^(1/3) has an unbounded slope, so one ulp of the capacity moves the rear
    command by up to ~1e-6: the kernel must compute the law's very bits there (it does: strict
    arithmetic, and the capacity's friction reduction with the flags of the numpy path's)."""
    ctrl = AnalyticFourWS("sedan", "rear")
    v, mu = 20.0, 1.0
    r_des = ctrl.gains.yaw_margin * mu * 9.81 / v
    ax0 = _rear_saturation_ax(ctrl.vehicle, v, mu, r_des, *((-9.0, -0.5) if side < 0 else (0.5, 9.0)))
    n = 20_000
    obs = np.zeros((n, 16))
    obs[:, IX["vx_hat"]] = v / 40.0
    obs[:, IX["mu_observed"]] = mu
    obs[:, IX["yaw_rate_ref"]] = 2.0  # r_des at its cap
    obs[:, IX["ay_measured"]] = 1.0  # 10 m/s^2: the a_y bound of the yaw target is not the one that binds
    obs[:, IX["yaw_rate_hat"]] = obs[:, IX["yaw_rate_measured"]] = r_des
    obs[:, IX["ax_measured"]] = (ax0 + np.linspace(-1e-10, 1e-10, n)) / 10.0
    ref = ctrl.action_values(obs, "numpy")[:, 0]
    # the law itself: unclipped here, and neighbouring rows (a_x a few ulps apart) differ by far
    # more than the tolerance
    assert -1.0 < ref.min() < ref.max() < 1.0
    assert np.max(np.abs(np.diff(ref))) > 1e-9
    assert_backends_agree([ctrl], obs)


# the row slots the kernel reads: a perturbation of any of them moves some action; the others
# (the plant's own parameters, v_low, the threshold) it never reads
READ = {
    L.P_M, L.P_IZ, L.P_A, L.P_B, L.P_H, L.P_CF, L.P_CR, L.P_E, L.P_SPLIT, L.P_BSPLIT, L.P_VMIN,
    K.C_LIM + L.A_OVERLAY, K.C_LIM + L.A_REAR, K.C_LIM + L.A_MZ, K.C_V0, K.C_DBELOW, K.C_DABOVE,
    K.C_GATE_DEN, *(K.C_GAINS + i for i, name in enumerate(K.GAIN_NAMES) if name != "threshold"),
}
DISCRETE = {L.P_MODEL, L.P_TIRE, K.C_KIND, K.C_NACT, K.C_ACT, K.C_ACT + 1, K.C_ACT + 2,
            K.C_HAS_OVERLAY, K.C_HAS_MZ, K.C_VHIGH}


def test_every_row_slot_the_kernel_reads_moves_the_actions_and_no_other_does() -> None:
    """The parameter row's layout, and the equality test's power: a relative perturbation of
    1e-7 of any slot the kernel reads changes the actions by more than 10 ATOL (so the
    comparisons above would fail), one of a slot it does not read changes nothing."""
    ctrls = [AnalyticFourWS(v, a, MIXED) for v, a in (("sedan", "rear"), ("sedan", "front_rear"),
                                                       ("4wdev", "front_rear_yaw"))]
    ctrls.append(DualSpeedFeedforward("sedan", "rear"))
    rng = np.random.default_rng(1)
    obs = rng.uniform(-0.3, 0.3, (4000, 16))  # mostly inside the limits, where every gain acts
    obs[:, IX["vx_hat"]] = rng.uniform(0.0, 1.0, len(obs))
    obs[:, IX["mu_observed"]] = rng.uniform(0.0, 1.2, len(obs))
    obs[:, IX["ax_measured"]] = rng.uniform(-0.8, 0.8, len(obs))
    base = [c.action_values(obs) for c in ctrls]
    for slot in sorted(set(range(K.NC)) - DISCRETE):
        moved = 0.0
        for ctrl, b in zip(ctrls, base):
            row = ctrl._kernel_row().copy()
            row[slot] += 1e-7 * max(abs(row[slot]), 1.0)
            out = np.empty_like(b)
            assert K.controller_actions(obs, row, out) == 0
            moved = max(moved, float(np.max(np.abs(out - b))))
        if slot in READ:
            assert moved > 10 * ATOL, f"slot {slot} is read but moves the actions by only {moved:.3g}"
        else:
            assert moved == 0.0, f"slot {slot} is not in READ but moves the actions by {moved:.3g}"


def test_the_comparison_fails_when_a_gain_in_the_kernel_row_is_perturbed() -> None:
    """The equality check can fail: k_yaw off by a relative 1e-9 in the kernel's row."""
    obs = closed_loop_observations("sedan", "front_rear", False, DRIVERS["default"], names=["seed000_wet"])
    ctrl = AnalyticFourWS("sedan", "front_rear")
    assert_backends_agree([ctrl], obs)
    ctrl._kernel_row()[K.G_K_YAW] *= 1.0 + 1e-9  # the row predict uses
    with pytest.raises(AssertionError, match="differ by"):
        assert_backends_agree([ctrl], obs)


def test_the_row_follows_a_replaced_gain_set_or_vehicle() -> None:
    ctrl = AnalyticFourWS("sedan", "front_rear")
    obs = _box_observations(16, np.float32, n=2000)
    ctrl.gains = MIXED
    assert_backends_agree([ctrl], obs)
    assert ctrl._kernel_row()[K.G_FF_NONLINEAR] == 0.5
    ctrl.vehicle = load_vehicle("sedan_heavy_fore")
    assert_backends_agree([ctrl], obs)


@pytest.mark.parametrize(("vehicle", "actuators", "maneuver"), [
    ("sedan", "front_rear", "seed000_wet"), ("4wdev", "front_rear_yaw", "fishhook_80"),
])
def test_closed_loop_with_the_kernel_is_bit_identical_to_numpy(vehicle: str, actuators: str, maneuver: str) -> None:
    """A rollout driven by the kernel (``predict``) and one driven by the numpy law
    (``predict_reference``) record the same bits. Why bit-identical and not merely close: the
    two give the same float64 actions up to a few ulps (the same operations; the saturation
    angles and the UniTire inverse differ in the last bits, see the kernel module), and the
    float32 cast maps values that close to the same float32 except within a few ulps of a
    rounding midpoint (about 1e-8 per action); the env is deterministic, so equal float32
    actions give equal trajectories. Measured: no difference over every benchmark maneuver,
    two noise seeds, both vehicles, every actuator mode and the three gain sets."""
    env, seeds = benchmark_env(vehicle, actuators, names=[maneuver], seeds=(0,))
    ctrl = AnalyticFourWS.from_env(env)
    kernel = rollout(ctrl, env, seed=seeds)
    numpy_ = rollout(Reference(ctrl), env, seed=seeds)
    assert np.array_equal(kernel.length, numpy_.length) and kernel.length[0] > 100
    for key in RECORD_KEYS:
        np.testing.assert_array_equal(kernel.data[key], numpy_.data[key], err_msg=key)
    np.testing.assert_array_equal(kernel.reward, numpy_.reward)


BAD = [
    (np.zeros(15), "expected"), (np.zeros((4, 18)), "expected"), (np.float64(1.0), "expected"),
    (np.zeros((3, 0)), "expected"),
]


@pytest.mark.parametrize("cls", [PassiveFWS, DualSpeedFeedforward, AnalyticFourWS])
def test_kernel_shapes_dtypes_and_errors_are_numpys(cls: type) -> None:
    ctrl = cls("4wdev", "front_rear_yaw")
    obs = _box_observations(17, np.float32, n=24)
    for x in (obs[0], obs[0, :16], obs, obs[:, :16], obs[::3], obs.reshape(2, 3, 4, 17), obs[:0],
              obs.astype(np.float64).tolist(), np.round(obs).astype(np.int64), np.asfortranarray(obs)):
        a, state = ctrl.predict(x, state="s")
        ref = ctrl.predict_reference(x)
        assert state == "s" and a.dtype == ref.dtype == np.float32 and a.shape == ref.shape
        np.testing.assert_allclose(a, ref, rtol=0, atol=1e-6)
    assert ctrl.predict(obs[0])[0].shape == (3,)
    bad_values = []
    for col, value in ((0, np.nan), (16, np.inf), (5, -np.inf)):
        x = obs.copy()
        x[7, col] = value
        bad_values.append((x, "NaN or inf"))
    for x, match in BAD + bad_values:
        with pytest.raises(ValueError, match=match) as kernel_error:
            ctrl.predict(x)
        with pytest.raises(ValueError) as numpy_error:
            ctrl.predict_reference(x)
        assert str(kernel_error.value) == str(numpy_error.value)
    with pytest.raises(ValueError, match="backend"):
        ctrl.action_values(obs, backend="cuda")
