"""Analytic baselines: safety of their actions, batch use, and their standing against FWS."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fourws_gym  # noqa: F401
from fourws_gym.controllers import (
    AnalyticFourWS,
    AnalyticGains,
    DualSpeedFeedforward,
    PassiveFWS,
    critical_speeds,
)
from fourws_gym.envs import FourWSVectorEnv
from fourws_gym.evaluation import evaluate_policy
from fourws_gym.mirror import mirror_action, mirror_observation
from fourws_gym.params import load_vehicle
from fourws_gym.scenarios import EVALUATION_SCENARIOS

ROOT = Path(__file__).resolve().parent.parent
CONTROLLERS = (PassiveFWS, DualSpeedFeedforward, AnalyticFourWS)


def test_default_gains_are_the_recorded_tuning_result() -> None:
    """AnalyticGains' defaults come from agents/tools/tune_analytic.py on the training
    distribution; the record and the code must agree."""
    record = json.loads((ROOT / "agents" / "results" / "analytic_tuning.json").read_text())
    assert record["best"]["gains"] == dataclasses.asdict(AnalyticGains())
    assert "random training episodes" in record["objective"]


@pytest.mark.parametrize("vehicle", ["sedan", "4wdev"])
def test_critical_speeds_bracket_the_sign_change(vehicle: str) -> None:
    veh = load_vehicle(vehicle)
    v_low, v_high = critical_speeds(veh)
    assert v_low < veh.zero_sideslip_speed < v_high
    from fourws_gym.physics.reference import zero_sideslip_ratio

    assert zero_sideslip_ratio(veh, v_low) == pytest.approx(-0.05, abs=1e-9)
    assert zero_sideslip_ratio(veh, v_high) == pytest.approx(0.05, abs=1e-9)


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("actuators", ["rear", "front_rear", "front_rear_yaw"])
def test_actions_finite_and_in_range_on_random_observations(cls: type, actuators: str) -> None:
    vehicle = "4wdev" if actuators == "front_rear_yaw" else "sedan"
    ctrl = cls(vehicle, actuators)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-5, 5, (5000, 16)).astype(np.float32)
    obs[:, 2] = rng.uniform(0.0, 1.0, 5000)  # speed, including below the model's minimum
    obs[:, 14] = rng.uniform(0.0, 1.2, 5000)  # friction, including 0
    act, _ = ctrl.predict(obs)
    assert act.shape == (5000, len(gym.make("FourWS-v0", actuators=actuators, vehicle=vehicle).action_space.low))
    # finite (the encoder clips to [-1, 1], so a range check would be vacuous); and the
    # controllers that act use their actuators on these observations
    assert np.all(np.isfinite(act))
    if cls is not PassiveFWS:
        rear = list(ctrl.action_index).index(1)  # the rear-steer column
        assert np.std(act[:, rear]) > 0.05


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_edges_of_the_training_distribution(cls: type) -> None:
    """30 km/h, mu 0.3, full steer (720 deg at the steering wheel): finite, bounded actions."""
    spec = {"t_s": [0.0, 0.5, 1.0, 3.0], "steering_wheel_deg": [0.0, 720.0, 720.0, -720.0],
            "speed_kmh": 30.0, "mu": 0.3}
    env = gym.make("FourWS-v0", scenario=spec)
    ctrl = cls.from_env(env)
    obs, _ = env.reset(seed=0)
    while True:
        a, _ = ctrl.predict(obs)
        assert np.all(np.isfinite(a))
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            break


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_batch_prediction_equals_single_and_commutes_with_the_mirror(cls: type) -> None:
    venv = FourWSVectorEnv(6, scenario="random")
    obs, _ = venv.reset(seed=3)
    ctrl = cls.from_env(venv)
    for _ in range(80):
        batch, _ = ctrl.predict(obs)
        single = np.stack([ctrl.predict(o)[0] for o in obs])
        np.testing.assert_array_equal(batch, single)
        mirrored, _ = ctrl.predict(mirror_observation(obs))
        np.testing.assert_allclose(mirrored, mirror_action(batch), atol=1e-6)
        obs, *_ = venv.step(batch)


def _aggregate(res: dict[str, list]) -> dict[str, float]:  # type: ignore[type-arg]
    keys = ("time_outside", "max_abs_beta_deg", "yaw_rmse")
    return {k: float(np.mean([getattr(m, k) for ms in res.values() for m in ms])) for k in keys}


@pytest.mark.parametrize(("vehicle", "actuators"), [("sedan", "front_rear"), ("4wdev", "front_rear_yaw")])
def test_analytic_beats_passive_fws_on_the_evaluation_scenarios(vehicle: str, actuators: str) -> None:
    """Over the fixed evaluation suite: less time outside S_c and lower max |beta| than
    PassiveFWS, yaw tracking of r_ref no worse by more than 10 % (means over maneuvers and
    seeds); and on no single maneuver more time outside than PassiveFWS."""
    kw = {"vehicle": vehicle, "actuators": actuators, "seeds": (0, 1)}
    passive = evaluate_policy(PassiveFWS(vehicle, actuators), EVALUATION_SCENARIOS, **kw)
    analytic = evaluate_policy(AnalyticFourWS(vehicle, actuators), EVALUATION_SCENARIOS, **kw)
    p, a = _aggregate(passive), _aggregate(analytic)
    assert a["time_outside"] < p["time_outside"], (a, p)
    assert a["max_abs_beta_deg"] < p["max_abs_beta_deg"], (a, p)
    assert a["yaw_rmse"] <= 1.1 * p["yaw_rmse"], (a, p)
    for scen in EVALUATION_SCENARIOS:
        ta = np.mean([m.time_outside for m in analytic[scen]])
        tp = np.mean([m.time_outside for m in passive[scen]])
        assert ta <= tp + 0.01, (scen, ta, tp)


def test_feedforward_alone_makes_the_hard_case_worse_and_analytic_handles_it() -> None:
    """Seed 000 case at mu 0.5: the driver's steer saturates the front axle. The zero-sideslip
    feedforward alone steers counter-phase at 60 km/h and does worse than FWS; AnalyticFourWS
    keeps the car inside S_c nearly all the time."""
    kw = {"vehicle": "sedan", "actuators": "front_rear", "seeds": (0, 1)}
    ff = evaluate_policy(DualSpeedFeedforward("sedan"), ["seed000_wet"], **kw)["seed000_wet"]
    fws = evaluate_policy(PassiveFWS("sedan"), ["seed000_wet"], **kw)["seed000_wet"]
    an = evaluate_policy(AnalyticFourWS("sedan"), ["seed000_wet"], **kw)["seed000_wet"]
    assert np.mean([m.max_abs_beta_deg for m in ff]) > np.mean([m.max_abs_beta_deg for m in fws])
    assert np.mean([m.time_outside for m in an]) < 0.05 < np.mean([m.time_outside for m in fws])
    assert not any(m.spin_out for m in an)


def test_deadband_is_zero_inside_continuous_and_exact_beyond_twice_its_width() -> None:
    from fourws_gym.controllers.baselines import deadband

    e = np.linspace(-0.03, 0.03, 6001)
    out = deadband(e, 0.005)
    assert np.all(out[np.abs(e) <= 0.005] == 0.0)
    assert np.array_equal(out[np.abs(e) >= 0.01], e[np.abs(e) >= 0.01])
    assert np.array_equal(out, -deadband(-e, 0.005))  # odd
    assert np.max(np.abs(np.diff(out))) <= 3.0 * (e[1] - e[0]) + 1e-12  # continuous: slope at most 3 (at 2 w)
    assert np.array_equal(deadband(e, 0.0), e)


@pytest.mark.parametrize("vehicle", ["sedan", "4wdev"])
def test_yaw_deadband_keeps_the_estimate_noise_from_steering_a_straight_road(vehicle: str) -> None:
    """Without the deadband the yaw-rate feedback acts on the estimate's noise and the car
    yaws on a straight road (measured: 0.21 deg/s on the sedan, 0.28 on the 4WDEV, over the
    benchmark's 10 noise seeds); with it the drift is about half and below the agents' 0.2 deg/s
    criterion."""
    from fourws_gym.evaluation import evaluate

    drift = {}
    for w in (0.0, AnalyticGains().yaw_deadband):
        ctrl = AnalyticFourWS(vehicle, gains=dataclasses.replace(AnalyticGains(), yaw_deadband=w))
        drift[w] = evaluate(ctrl, vehicle, ["straight"])["straight"].metrics["yaw_drift_deg_s"]
    assert drift[0.0] > 0.2
    assert drift[AnalyticGains().yaw_deadband] < 0.6 * drift[0.0]
    assert drift[AnalyticGains().yaw_deadband] < 0.2


def test_tune_analytic_amend_records_a_setting_before_and_after(tmp_path: Path) -> None:
    from agents.tools import tune_analytic

    out = tmp_path / "tuning.json"
    base = {k: v for k, v in dataclasses.asdict(AnalyticGains()).items() if k != "yaw_deadband"}
    out.write_text(json.dumps({
        "best": {"gains": base}, "episodes_per_configuration": 4, "limit_episodes_per_configuration": 0,
    }))
    assert tune_analytic.main(["--record", str(out), "--amend", "yaw_deadband=0.01"]) == 0
    record = json.loads(out.read_text())
    (am,) = record["amendments"]
    assert am["before"]["gains"]["yaw_deadband"] == 0.0  # the record predates the gain
    assert am["after"]["gains"]["yaw_deadband"] == 0.01 == record["best"]["gains"]["yaw_deadband"]
    assert am["improvement"] == pytest.approx(am["after"]["objective"] - am["before"]["objective"])
    for bad, message in (("no_such_gain=1", "no_such_gain"), ("k_yaw=abc", "not a number")):
        with pytest.raises(ValueError, match=message):
            tune_analytic.amend(out, [bad], [])
        assert tune_analytic.main(["--record", str(out), "--amend", bad]) == 2
    # --amend changes a record in place: only the one named
    assert tune_analytic.main(["--amend", "yaw_deadband=0.01"]) == 2


def test_a_recorded_gain_set_that_predates_a_gain_keeps_the_law_it_was_made_with(tmp_path: Path) -> None:
    """A shipped agent's config.yaml written before yaw_deadband existed is read with the
    deadband off (its base as trained), a new record with its own value, a bad key is an error."""
    from fourws_gym.controllers import recorded_gains

    old = {k: v for k, v in dataclasses.asdict(AnalyticGains()).items() if k != "yaw_deadband"}
    assert recorded_gains(old).yaw_deadband == 0.0
    assert recorded_gains({**old, "yaw_deadband": 0.01}).yaw_deadband == 0.01
    assert recorded_gains(None) == AnalyticGains()
    with pytest.raises(ValueError, match="k_yawww"):
        recorded_gains({"k_yawww": 1.0}, "residual_gains")
    import shutil

    import yaml

    from agents.loading import load_policy

    # the shipped agent's record, as it would read had it been trained before the deadband
    agent = tmp_path / "agent"
    shutil.copytree(ROOT / "agents" / "pretrained" / "es_residual_multicar_sedan", agent)
    cfg = yaml.safe_load((agent / "config.yaml").read_text())
    del cfg["residual_gains"]["yaw_deadband"]
    (agent / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert load_policy(agent).base.gains.yaw_deadband == 0.0
    assert load_policy(ROOT / "agents" / "pretrained" / "es_residual_multicar_sedan").base.gains.yaw_deadband == 0.005


def test_grouped_policy_sends_each_sub_env_to_its_own_controller() -> None:
    """GroupedPolicy: row i gets policies[groups[i]]'s action on row i, whatever the others
    are; bad groups and a wrong batch size are refused."""
    from fourws_gym.controllers import GroupedPolicy

    sedan, ev = AnalyticFourWS("sedan"), AnalyticFourWS("4wdev")
    env = FourWSVectorEnv(6, vehicle="sedan", scenario="random")
    obs, _ = env.reset(seed=3)
    for _ in range(120):
        obs, *_ = env.step(sedan.predict(obs)[0])
    groups = [1, 0, 0, 1, 1, 0]
    a, _ = GroupedPolicy([sedan, ev], groups).predict(obs)
    want = np.where(np.array(groups)[:, None] == 0, sedan.predict(obs)[0], ev.predict(obs)[0])
    np.testing.assert_array_equal(a, want)
    assert not np.array_equal(sedan.predict(obs)[0], ev.predict(obs)[0])  # the two differ here
    with pytest.raises(ValueError, match="allowed 0..1"):
        GroupedPolicy([sedan, ev], [0, 2])
    with pytest.raises(ValueError, match="non-empty"):
        GroupedPolicy([sedan], [])
    with pytest.raises(ValueError, match="one row per sub-env"):
        GroupedPolicy([sedan, ev], groups).predict(obs[:4])
