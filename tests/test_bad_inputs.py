"""Every bad input gets a clear error naming the argument, the value and what is allowed; every
accepted setting integrates stably or is refused at construction (the hardening issue)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import fourws_gym as fw
from fourws_gym import maneuvers as M

SEDAN = fw.load_vehicle("sedan")


def _step_with(action: Any) -> None:
    env = fw.FourWSEnv()
    env.reset(seed=0)
    env.step(action)


def _vector_reset(seed: Any, n: int = 2) -> None:
    fw.FourWSVectorEnv(n).reset(seed=seed)


CASES: list[tuple[str, Callable[[], Any], str]] = [
    (
        "observe_innovation=1",
        lambda: fw.FourWSVectorEnv(2, observe_innovation=1),
        r"observe_innovation=1 must be True or False",
    ),
    (
        "observe_true_state='no'",
        lambda: fw.FourWSEnv(observe_true_state="no"),
        r"observe_true_state='no' must be True or False",
    ),
    (
        "randomize_vehicle='false'",
        lambda: fw.FourWSEnv(randomize_vehicle="false"),
        r"randomize_vehicle='false' must be True or False",
    ),
    (
        "vehicle={'mass': 1500}",
        lambda: fw.FourWSEnv(vehicle={"mass": 1500}),
        r"vehicle=\{'mass': 1500\} must be a preset name",
    ),
    ("vehicle=42", lambda: fw.FourWSEnv(vehicle=42), r"vehicle=42 must be a preset name"),
    (
        "vehicle='no_such_car'",
        lambda: fw.FourWSEnv(vehicle="no_such_car"),
        r"vehicle='no_such_car' is not a preset; available: \['4wdev', 'sedan',",
    ),
    (
        "curriculum={'speed_kmh': 50}",
        lambda: fw.FourWSEnv(curriculum={"speed_kmh": 50}),
        r"curriculum.speed_kmh=50 must be a list",
    ),
    (
        "curriculum={'speed_kmh': [200, 30]}",
        lambda: fw.FourWSEnv(curriculum={"speed_kmh": [200, 30]}),
        r"speed_kmh=\(200.0, 30.0\) must be \(low, high\) with low <= high",
    ),
    (
        "sensors={'yaw_rate_noise_std': '0.1'}",
        lambda: fw.FourWSEnv(sensors={"yaw_rate_noise_std": "0.1"}),
        r"sensors.yaw_rate_noise_std='0.1' must be a number",
    ),
    (
        "ekf={'process_noise_std': 0.1}",
        lambda: fw.FourWSEnv(ekf={"process_noise_std": 0.1}),
        r"ekf.process_noise_std=0.1 must be a list",
    ),
    ("render_size='big'", lambda: fw.FourWSEnv(render_size="big"), r"render_size='big' must be \(width, height\)"),
    ("dt=0.5", lambda: fw.FourWSEnv(dt=0.5), r"dt=0.5 is out of range; allowed: 0.001 <= dt <= 0.1"),
    ("dt='0.01'", lambda: fw.FourWSEnv(dt="0.01"), r"dt='0.01' must be a number"),
    ("substeps=0", lambda: fw.FourWSEnv(substeps=0), r"substeps=0 is out of range"),
    ("num_envs=True", lambda: fw.FourWSVectorEnv(True), r"num_envs=True must be an integer"),
    ("num_envs=0", lambda: fw.FourWSVectorEnv(0), r"num_envs=0 is out of range"),
    (
        "actuators='all'",
        lambda: fw.FourWSEnv(actuators="all"),
        r"actuators='all' is not valid; valid: \['rear', 'front_rear', 'front_rear_yaw'\]",
    ),
    ("action 'left'", lambda: _step_with("left"), r"action='left' must be an array"),
    ("action {'rear': 1}", lambda: _step_with({"rear": 1.0}), r"action=\{'rear': 1.0\} must be an array"),
    ("action [1j, 0]", lambda: _step_with(np.array([1j, 0])), r"action has dtype complex128"),
    ("action [nan, 0]", lambda: _step_with(np.array([math.nan, 0.0])), r"action contains NaN or inf at index \(0,\)"),
    ("action shape (3,)", lambda: _step_with(np.zeros(3)), r"action has shape \(3,\), expected \(2,\)"),
    ("reset(seed=2**64)", lambda: fw.FourWSEnv().reset(seed=2**64), r"seed=18446744073709551616 is out of range"),
    ("reset(seed=-1)", lambda: fw.FourWSEnv().reset(seed=-1), r"seed=-1 is out of range"),
    ("reset(seed=1.5)", lambda: fw.FourWSEnv().reset(seed=1.5), r"seed=1.5 must be an integer"),
    ("vector reset(seed=-1)", lambda: _vector_reset(-1), r"seed=-1 is out of range"),
    (
        "vector reset(seed=2**62 - 1)",
        lambda: _vector_reset(2**62 - 1),
        r"sub-env seeds seed \+ i must stay below 2\*\*62",
    ),
    ("vector reset(seed=[0, 'a'])", lambda: _vector_reset([0, "a"]), r"seed\[1\]='a' must be an integer"),
    (
        "table_steer(dt=0)",
        lambda: M.table_steer([0.0, 1.0], [0.0, 10.0], dt=0.0),
        r"steering.dt=0.0 is out of range; allowed: 0.0001 <= steering.dt <= 1.0",
    ),
    ("table_steer(t not increasing)", lambda: M.table_steer([0.0, 0.0], [0.0, 10.0]), r"t must be strictly increasing"),
    ("with_changes(mass=-1)", lambda: SEDAN.with_changes(mass=-1.0), r"mass=-1.0 is out of range"),
    ("with_changes(mas=1)", lambda: SEDAN.with_changes(mas=1.0), r"unknown field\(s\) \['mas'\]"),
    (
        "with_changes(tire={'cornering_stiffness_rear': 1})",
        lambda: SEDAN.with_changes(tire={"cornering_stiffness_rear": 1.0}),
        r"cornering_stiffness_rear=1.0 is out of range",
    ),
    (
        "friction_estimator={'mode': 'magic'}",
        lambda: fw.FourWSEnv(friction_estimator={"mode": "magic"}),
        r"mode='magic' is not valid",
    ),
    (
        "reward_weights={'tracking': -1}",
        lambda: fw.FourWSEnv(reward_weights={"tracking": -1.0}),
        r"tracking=-1.0 is out of range",
    ),
    (
        "curriculum randomize_cg past an axle",
        lambda: fw.FourWSEnv(vehicle=SEDAN.with_changes(cg_to_rear_axle=0.08)),
        r"randomize_cg=0.1 m would move the CoG",
    ),
    ("unknown env argument", lambda: fw.FourWSEnv(actuator="rear"), r"unknown argument\(s\) \['actuator'\]"),
    # issue 21: a time series accepted strings (speed_kmh='80' ran at 80 km/h)
    (
        "time series speed_kmh='80'",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": [0.0, 10.0], "speed_kmh": "80"}),
        r"scenario: speed_kmh='80' must be a number or a 1-D array of numbers",
    ),
    (
        "time series mu='0.5'",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": [0.0, 10.0], "mu": "0.5"}),
        r"scenario: mu='0.5' must be a number",
    ),
    (
        "time series steering_wheel_deg=['0', '10']",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": ["0", "10"]}),
        r"scenario: steering_wheel_deg=\['0', '10'\] must be a 1-D array of numbers",
    ),
    (
        "time series speed_kmh=[80, '90']",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": [0.0, 10.0], "speed_kmh": [80, "90"]}),
        r"scenario: speed_kmh=\[80, '90'\] must be a number",
    ),
    (
        "time series t_s=True",
        lambda: fw.FourWSEnv(scenario={"t_s": True, "steering_wheel_deg": [0.0, 10.0]}),
        r"scenario: t_s=True must be a 1-D array of numbers",
    ),
    (
        "time series duration='5'",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": [0.0, 10.0], "duration": "5"}),
        r"scenario: duration='5' must be a number",
    ),
    (
        "time series coast_from='1'",
        lambda: fw.FourWSEnv(scenario={"t_s": [0.0, 1.0], "steering_wheel_deg": [0.0, 10.0], "coast_from": "1"}),
        r"scenario: coast_from='1' must be a number",
    ),
    (
        "with_changes(road_wheel_angle_max=2)",
        lambda: SEDAN.with_changes(road_wheel_angle_max=2.0),
        r"road_wheel_angle_max=2.0 is out of range; allowed: 0.0872\d* <= road_wheel_angle_max <= 1.047",
    ),
]


@pytest.mark.parametrize(("what", "call", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_gets_a_clear_error(what: str, call: Callable[[], Any], message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        call()


def test_numpy_scalars_are_numbers() -> None:
    env = fw.FourWSEnv(dt=np.float32(0.01), substeps=np.int64(2), spin_beta_limit=np.float64(0.3))
    assert env.core.dt == pytest.approx(0.01, rel=1e-6)
    env.reset(seed=np.int64(3))
    obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert np.isfinite(obs).all()


def test_vector_and_single_env_accept_the_same_seeds() -> None:
    for seed in (0, 7, 2**62 - 8):
        fw.FourWSEnv().reset(seed=seed)
        fw.FourWSVectorEnv(4).reset(seed=seed)  # the largest keeps s + i below 2**62


def test_csv_row_with_a_missing_field(tmp_path: Path) -> None:
    path = tmp_path / "steer.csv"
    path.write_text("t_s,steering_wheel_deg\n0,0\n0.5,\n1.0,20\n")
    with pytest.raises(ValueError, match=r"steer.csv: line 3: field 'steering_wheel_deg' is missing"):
        M.table_steer_from_csv(path)


def test_named_scenario_that_cannot_be_built_says_which_and_why() -> None:
    soft = SEDAN.with_changes(tire={"cornering_stiffness_front": 1.0e3, "cornering_stiffness_rear": 2.0e6})
    with pytest.raises(
        ValueError,
        match=r"scenario 'iso7401_step' cannot be built for vehicle 'sedan': steering-wheel amplitude 3237.2 deg "
        r"is out of range",
    ):
        fw.FourWSEnv(vehicle=soft, scenario="iso7401_step")


def test_analytic_controller_on_a_rear_heavy_car() -> None:
    """a = 4.9 m, b = 0.05 m: the zero-sideslip ratio never reaches -0.05, so there is no
    counter-phase range (v_low = 0) instead of a math domain error."""
    car = SEDAN.with_changes(cg_to_front_axle=4.9, cg_to_rear_axle=0.05)
    env = fw.FourWSEnv(vehicle=car, scenario="seed000_dry")
    ctrl = fw.AnalyticFourWS.from_env(env)
    assert ctrl.v_low == 0.0
    obs, _ = env.reset(seed=0)
    a, _ = ctrl.predict(obs)
    assert np.isfinite(a).all()


def test_load_vehicle_notices_a_changed_file(tmp_path: Path) -> None:
    import yaml

    from fourws_gym.config import to_dict

    path = tmp_path / "car.yaml"
    path.write_text(yaml.safe_dump(to_dict(SEDAN)))
    assert fw.load_vehicle(path).mass == SEDAN.mass
    path.write_text(yaml.safe_dump(to_dict(SEDAN.with_changes(mass=1700.0))) + "\n")
    assert fw.load_vehicle(path).mass == 1700.0


# ---- numerics: accepted settings integrate stably, or are refused ------------------------


@pytest.mark.parametrize(
    ("changes", "dt"),
    [
        ({"mass": 50.0, "yaw_inertia": 5.0}, 0.01),
        ({}, 0.1),
        ({"mass": 1.0e4, "yaw_inertia": 5.0}, 0.01),
        ({"mass": 200.0, "yaw_inertia": 40.0}, 0.05),
    ],
)
def test_extreme_vehicles_integrate_stably(changes: dict, dt: float) -> None:  # type: ignore[type-arg]
    veh = SEDAN.with_changes(**changes)
    env = fw.FourWSVectorEnv(4, vehicle=veh, scenario=["seed000_dry", "fmvss126_swd", "low_mu_sine", "straight"], dt=dt)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(int(4.0 / dt)):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (4, 2)))
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        assert np.all(np.abs(info["vx"]) < 100.0)  # no blow-up (v_x started at 60-100 km/h)


def test_unintegrable_vehicle_is_refused_naming_the_parameters() -> None:
    veh = SEDAN.with_changes(mass=50.0, yaw_inertia=5.0, min_speed=0.5)
    with pytest.raises(ValueError, match=r"cannot be integrated stably: .*mass=50.0, yaw_inertia=5.0.*dt=0.01"):
        fw.FourWSEnv(vehicle=veh, scenario="seed000_dry")


def test_non_finite_results_raise_naming_the_sub_env() -> None:
    def nan_reward(info, action, prev, terminated):  # type: ignore[no-untyped-def]
        out = np.zeros_like(info["beta"])
        out[1] = math.nan
        return {"x": out}

    env = fw.FourWSVectorEnv(3, reward=nan_reward)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"reward term 'x' is nan in sub-env 1"):
        env.step(np.zeros((3, 2)))


def test_gym_make_checker_passes() -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make("FourWS-v0").unwrapped, skip_render_check=True)


def test_short_fuzz_finds_no_failure() -> None:
    """A short run of ``fourws fuzz`` (the full one drives >= 5 M env steps, see
    docs/robustness.md): settings drawn over every validated range, both autoreset modes,
    ``observation_space.contains`` and reward = sum of its terms checked on every step."""
    from agents.tools.fuzz import fuzz

    rep = fuzz(40_000, seed=11, time_limit_s=300.0)
    assert rep["configurations_run"] >= 3 and rep["env_steps"] >= 40_000
    assert set(rep["autoreset_modes"]) == {"next_step", "same_step"}, rep["autoreset_modes"]
    assert rep["failures_total"] == 0, rep["failures"][:2]
    assert rep["exceptions"] == rep["floating_point_errors"] == 0
    assert rep["observations_outside_space"] == rep["reward_sum_mismatches"] == rep["non_finite"] == 0


def test_fuzz_checks_do_flag_what_they_look_for() -> None:
    """The fuzz's checks are not vacuous: a reward off its terms' sum by more than 1e-12
    relative is counted (per sub-env, in the rows asked about), one within it is not; refusal
    messages group without their numbers and names."""
    from agents.tools.fuzz import _reward_mismatch, refusal_kind

    terms = {"a": np.array([1.0, 2.0, 3.0]), "_a": np.ones(3, bool), "b": np.array([0.5, -1.0, 0.0])}
    rows = np.ones(3, dtype=bool)
    assert _reward_mismatch(np.array([1.5, 1.0, 3.0]), terms, rows) == 0
    assert _reward_mismatch(np.array([1.5, 1.0 + 1e-9, 3.0 + 1e-15]), terms, rows) == 1
    assert _reward_mismatch(np.array([0.0, 0.0, 0.0]), terms, np.array([False, True, False])) == 1
    assert refusal_kind("vehicle 'a' mass=12.5 at dt=0.01") == refusal_kind("vehicle 'b' mass=3e+02 at dt=0.1")


# ---- issue 21: refused at construction exactly what cannot run ------------------------------

TWO_TRACK_RATIO_1 = SEDAN.with_changes(model="two_track", tire={"model": "unitire"}, steering_ratio=1.0)


def test_steering_past_the_rack_is_refused_at_construction() -> None:
    """The fuzz's crash: a two-track car with steering ratio 1.0 driven through 540 deg at the
    wheel turned the road wheels to 540 deg, and the yaw-moment split divided by
    cos(delta_f) + cos(delta_r) = 0 (ZeroDivisionError from step). Now the maneuver is refused
    when the env is built, naming the steering ratio, the peak and the bound."""
    series = {"t_s": [0.0, 0.5, 1.5, 4.0], "steering_wheel_deg": [0.0, 0.0, -540.0, -540.0]}
    with pytest.raises(
        ValueError,
        match=r"scenario 'time_series' turns the steering wheel to 540.0 deg \(at t=1.50 s\): with steering_ratio=1.0 "
        r"of vehicle 'sedan' that is a front road-wheel angle of 540.0 deg, past its road_wheel_angle_max=45.0 deg "
        r"\(allowed: \|steering-wheel angle\| <= steering_ratio x road_wheel_angle_max = 45.0 deg\)",
    ):
        fw.FourWSVectorEnv(4, vehicle=TWO_TRACK_RATIO_1, actuators="rear", scenario=series)
    # the same steer is fine where the rack allows it (ratio 16: 33.75 deg at the road wheels)
    env = fw.FourWSVectorEnv(4, vehicle=SEDAN.with_changes(model="two_track"), actuators="rear", scenario=series)
    env.reset(seed=0)
    for _ in range(300):
        obs, *_ = env.step(np.zeros((4, 1)))
        assert np.isfinite(obs).all()


@pytest.mark.parametrize(("name", "ratio"), [("fmvss126_swd", 1.5), ("seed000_dry", 1.5), ("seed000_wet", 1.0)])
def test_named_scenarios_past_the_rack_are_refused(name: str, ratio: float) -> None:
    car = SEDAN.with_changes(steering_ratio=ratio)
    with pytest.raises(ValueError, match=rf"scenario '{name}.*steering_ratio={ratio} .*past its road_wheel_angle_max"):
        fw.FourWSEnv(vehicle=car, scenario=name)


def test_a_maneuver_that_reaches_the_end_stop_exactly_is_accepted() -> None:
    """low_mu_sine steers 45 deg at the wheel: exactly the end stop of ratio 1.0 x 45 deg."""
    env = fw.FourWSEnv(vehicle=SEDAN.with_changes(steering_ratio=1.0), scenario="low_mu_sine")
    env.reset(seed=0)
    peak = 0.0
    for _ in range(300):
        _, _, te, tr, info = env.step(np.zeros(2))
        peak = max(peak, abs(info["delta_f_driver"]))
        if te or tr:
            break
    assert peak == pytest.approx(math.radians(45.0), rel=1e-6)


def test_a_separate_plant_is_checked_against_the_rack_too() -> None:
    plant = SEDAN.with_changes(name="short_rack", road_wheel_angle_max=math.radians(5.0))
    with pytest.raises(ValueError, match=r"of plant 'short_rack' .*past its road_wheel_angle_max=5.0 deg"):
        fw.FourWSEnv(scenario="seed000_dry", plant=plant)


def test_slowly_increasing_steer_stops_at_the_end_stop() -> None:
    """FMVSS 126's slowly increasing steer turned the wheel to 720 deg whatever the ratio: on a
    car with steering ratio 1.25 the road wheels passed 90 deg and the simulation went NaN
    (FloatingPointError while building fmvss126_swd_5a, found by the fuzz on cc5dd6b). The
    ramp now stops at the end stop; this car, whose tires give nothing at that angle, is
    refused with a ValueError saying so."""
    import json

    from fourws_gym.config import from_dict

    car = from_dict(fw.VehicleParams, json.loads(_CFG2_CAR))
    with pytest.raises(ValueError, match=r"does not reach 0.375 g .*steering wheel up to 56 deg"):
        fw.FourWSVectorEnv(2, vehicle=car, scenario=["fmvss126_swd_5a", "straight"])


_CFG2_CAR = (
    '{"name": "fuzz", "model": "two_track", "mass": 139.85192055246893, "yaw_inertia": 914.9713048629964, '
    '"cg_to_front_axle": 2.6410019006048535, "cg_to_rear_axle": 0.49023141921904634, "cg_height": 1.9638853862534125, '
    '"track": 1.842768121230591, "steering_ratio": 1.2499464239080966, "drive_split_front": 0.7726492012253886, '
    '"brake_split_front": 0.9782657138401457, "roll_stiffness_front_share": 0.5898700283209505, '
    '"min_speed": 6.733791907511967, "tire": {"model": "linear", "cornering_stiffness_front": 480334.206650023, '
    '"cornering_stiffness_rear": 160222.2999301322, "longitudinal_stiffness_front": 6817961.226955167, '
    '"longitudinal_stiffness_rear": 5044966.756874674, "curvature_factor": 0.9929940132070163}, "actuators": '
    '{"rear_steer_max": 0.30044146946326267, "rear_steer_rate_max": 2.4789959358178537, '
    '"rear_steer_time_constant": 0.2833518672451622, "front_overlay_max": 0.23389570925095485, '
    '"front_overlay_rate_max": 7.14903918118098, "front_overlay_time_constant": 0.3349388046357621, '
    '"yaw_moment_max": 7911.14546209752, "yaw_moment_rate_max": 910255.8559602886, '
    '"yaw_moment_time_constant": 1.1232401343328957}}'
)


def test_randomize_cg_is_checked_only_when_the_plant_is_randomized() -> None:
    """cc5dd6b refused "randomize_cg would move the centre of gravity past an axle" with
    randomize_vehicle=False too, where no shift is applied; likewise the integrability check
    counted the curriculum's mass/inertia/stiffness perturbations that were not applied."""
    rear_heavy = SEDAN.with_changes(cg_to_rear_axle=0.08)
    with pytest.raises(ValueError, match=r"randomize_cg=0.1 m would move the CoG"):
        fw.FourWSEnv(vehicle=rear_heavy)  # scenario='random' randomizes by default
    env = fw.FourWSEnv(vehicle=rear_heavy, randomize_vehicle=False)
    env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(np.zeros(2))
        assert np.isfinite(obs).all()
    # integrable as it is, not with the curriculum's -50 % inertia and +50 % stiffness
    cu = {"randomize_inertia": 0.5, "randomize_stiffness": 0.5, "randomize_mass": 0.5}
    edge = SEDAN.with_changes(mass=60.0, yaw_inertia=12.0, min_speed=2.0)
    with pytest.raises(ValueError, match=r"cannot be integrated stably"):
        fw.FourWSEnv(vehicle=edge, curriculum=cu, dt=0.05)
    fw.FourWSEnv(vehicle=edge, curriculum=cu, dt=0.05, randomize_vehicle=False).reset(seed=0)
