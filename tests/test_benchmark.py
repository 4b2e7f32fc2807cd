"""agents.eval.benchmark: a tiny suite, a user's car and maneuver, goal logic, FMVSS 126 criteria and
series, the baseline's goals over 10 seeds, shipped agents."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import fourws_gym as fw
from agents.eval.benchmark import PRETRAINED, main
from agents.eval.report import baseline_goals, criteria_met, evaluate_goals
from agents.loading import load_agent, load_policy
from fourws_gym.config import to_dict
from fourws_gym.envs import FourWSVectorEnv
from fourws_gym.evaluation import evaluate, evaluate_fmvss126_series, fmvss126_criteria, rollout
from fourws_gym.scenarios import EVALUATION_SCENARIOS, FRICTION_DROP_SCENARIOS, load_maneuver, slowly_increasing_steer


def test_tiny_benchmark_writes_report_results_and_figures(tmp_path: Path) -> None:
    import jsonschema

    out = tmp_path / "bench"
    rc = main(
        [
            "--out",
            str(out),
            "--seeds",
            "2",
            "--scenario",
            "iso7401_step",
            "--scenario",
            "fmvss126_swd",
            "--vehicle",
            "sedan",
            "--no-track",
            "--no-demo",
            "--no-series",
        ]
    )
    assert rc == 0
    results = json.loads((out / "results.json").read_text())
    jsonschema.validate(results, json.loads((out / "results.schema.json").read_text()))
    names = {c["name"] for c in results["controllers"]}
    assert {"PassiveFWS", "AnalyticFourWS", "AnalyticFourWS-v1"} <= names
    shipped = sorted(d.name for d in PRETRAINED.iterdir() if (d / "model.zip").exists() or (d / "policy.npz").exists())
    assert shipped and set(shipped) <= names  # the shipped agents load and run
    rows = {(r["controller"], r["scenario"]): r for r in results["results"]}
    assert rows[("AnalyticFourWS", "fmvss126_swd")]["fmvss126"] is not None
    assert rows[("AnalyticFourWS", "iso7401_step")]["metrics"]["fmvss126_pass"] is None
    assert rows[("AnalyticFourWS", "iso7401_step")]["metrics"]["n"] == 2
    assert "/work" not in (out / "results.json").read_text() and str(tmp_path) not in json.dumps(results["controllers"])
    for agent in shipped:
        assert set(results["goals"][agent]["sedan"]) == {
            "time_outside",
            "no_spin_out",
            "yaw_tracking",
            "steady_state_yaw",
            "max_sideslip",
            "straight_drift",
        }
    report = (out / "report.md").read_text()
    assert "## sedan (trained)" in report and "### fmvss126_swd" in report and "**" in report
    assert "A measured [deg]" in report
    pngs = list((out / "figures").glob("*.png"))
    assert len(pngs) == 2 * 3  # phase portrait + time history per maneuver (incl. straight)
    assert all(p.stat().st_size > 10_000 for p in pngs)


def test_benchmark_takes_a_users_vehicle_and_maneuver_files(tmp_path: Path) -> None:
    """`--vehicle my_car.yaml --scenario my_maneuver.csv` on a car the project does not ship."""
    car = fw.load_vehicle("sedan").with_changes(
        name="my_car",
        mass=1800.0,
        yaw_inertia=3100.0,
        cg_to_front_axle=1.35,
        cg_to_rear_axle=1.55,
        tire={"cornering_stiffness_front": 1.2e5, "cornering_stiffness_rear": 1.5e5},
    )
    (tmp_path / "my_car.yaml").write_text(yaml.safe_dump(to_dict(car)))
    t = np.linspace(0.0, 4.0, 81)
    steer = np.where(t < 0.5, 0.0, 90.0 * np.sin(2 * np.pi * 0.6 * (t - 0.5)) * (t < 0.5 + 1 / 0.6))
    (tmp_path / "my_maneuver.csv").write_text(
        "t_s,steering_wheel_deg,speed_kmh,mu\n" + "".join(f"{a:.3f},{b:.4f},90,0.8\n" for a, b in zip(t, steer))
    )
    (tmp_path / "dwell.yaml").write_text(
        "name: my_dwell\nduration: 5.0\nspeed_kmh: 70.0\ncoast_from: 0.5\nmu: 0.9\n"
        "steering: {kind: sine_with_dwell, amplitude_deg: 120.0, freq_hz: 0.7, dwell_s: 0.5, t0: 0.5}\n"
    )
    out = tmp_path / "bench"
    rc = main(
        [
            "--out",
            str(out),
            "--seeds",
            "2",
            "--vehicle",
            str(tmp_path / "my_car.yaml"),
            "--scenario",
            str(tmp_path / "my_maneuver.csv"),
            "--scenario",
            str(tmp_path / "dwell.yaml"),
            "--no-shipped",
            "--no-track",
            "--no-demo",
            "--no-figures",
        ]
    )
    assert rc == 0
    results = json.loads((out / "results.json").read_text())
    assert results["vehicles"] == {"my_car": "unseen"} and results["scenarios"] == ["my_maneuver", "my_dwell"]
    rows = {(r["controller"], r["scenario"]): r["metrics"] for r in results["results"]}
    assert rows[("AnalyticFourWS", "my_maneuver")]["n"] == 2
    assert rows[("AnalyticFourWS", "my_dwell")]["fmvss126_pass"] is not None  # a sine with dwell
    assert results["sis"]["my_car"]["a_deg"] > 0
    # and the same numbers come out of the public evaluation function
    res = evaluate(fw.AnalyticFourWS(car), car, [load_maneuver(tmp_path / "my_maneuver.csv")], seeds=range(2))
    assert res["my_maneuver"].metrics["time_outside"] == pytest.approx(
        rows[("AnalyticFourWS", "my_maneuver")]["time_outside"]
    )
    # bad input: a clear error, exit code 2
    assert main(["--out", str(out), "--vehicle", str(tmp_path / "nope.yaml"), "--no-shipped"]) == 2
    (tmp_path / "bad.yaml").write_text("duration: 5\nspeed_kmh: 80\nsteering: {kind: wiggle}\n")
    with pytest.raises(ValueError, match="steering must be a mapping with kind one of"):
        load_maneuver(tmp_path / "bad.yaml")


def test_measured_fmvss126_amplitude() -> None:
    """A from the slowly increasing steer test is larger than the linear model's (the tires'
    secant stiffness at 0.1-0.375 g is below C), the 12-19 % the standard's way gives."""
    for name in ("sedan", "4wdev"):
        sis = slowly_increasing_steer(fw.load_vehicle(name))
        assert 1.05 < sis.a_deg / sis.a_linear_deg < 1.25
        assert sis.a_left_deg == pytest.approx(sis.a_right_deg, rel=1e-6)  # symmetric car
        assert sis.max_ay_g >= 0.49


def _table(agent: dict, ref: dict) -> dict:  # type: ignore[type-arg]
    base = {
        "time_outside": 0.0,
        "n": 10,
        "n_spun": 0,
        "n_steady": 10,
        "yaw_rmse": 0.01,
        "max_abs_beta_deg": 1.0,
        "steady_state_yaw_error": 0.0,
        "yaw_drift_deg_s": 0.0,
    }
    t = {}
    for scen in ("a", "iso7401_step", "straight"):
        t[("AnalyticFourWS", "sedan", scen)] = {**base, **ref.get(scen, {})}
        t[("agent", "sedan", scen)] = {**base, **agent.get(scen, {})}
    return t


def test_goal_criteria_pass_and_fail_as_specified() -> None:
    suite = ("a", "iso7401_step")
    ok = evaluate_goals(
        "agent", "sedan", "trained", _table({"a": {"time_outside": 0.04}}, {"a": {"time_outside": 0.10}}), suite
    )
    assert all(c["pass"] for c in ok.values())
    bad = evaluate_goals(
        "agent",
        "sedan",
        "trained",
        _table(
            {
                "a": {"time_outside": 0.06, "yaw_rmse": 0.012, "max_abs_beta_deg": 2.5, "n_spun": 1},
                "iso7401_step": {"steady_state_yaw_error": -0.12},
                "straight": {"yaw_drift_deg_s": 0.3},
            },
            {"a": {"time_outside": 0.10}},
        ),
        suite,
    )
    assert not bad["time_outside"]["pass"]  # 6 % > 0.5 x 10 %
    assert not bad["yaw_tracking"]["pass"]  # 0.012 > 1.1 x 0.01
    assert not bad["max_sideslip"]["pass"]  # 2.5 > 1 + 1 deg
    assert not bad["steady_state_yaw"]["pass"]  # cancels 12 % of the driver's demand
    assert not bad["straight_drift"]["pass"]
    assert not bad["no_spin_out"]["pass"] and "a (1/10)" in bad["no_spin_out"]["detail"]
    unseen = evaluate_goals(
        "agent",
        "sedan",
        "unseen",
        _table(
            {"a": {"time_outside": 0.07, "max_abs_beta_deg": 2.4}, "straight": {"yaw_drift_deg_s": 0.25}},
            {"a": {"time_outside": 0.10}},
        ),
        suite,
    )
    assert unseen["time_outside"]["pass"] and unseen["max_sideslip"]["pass"] and unseen["straight_drift"]["pass"]
    assert criteria_met(ok) == (6, 6) and criteria_met(bad) == (0, 6)


def test_a_criterion_the_suite_cannot_judge_is_not_applicable() -> None:
    """Without ISO 7401 in the suite the steady-state criterion is n/a: neither met nor
    missed (a user's suite of their own maneuvers is judged on what it holds)."""
    table = _table({"a": {"time_outside": 0.04}}, {"a": {"time_outside": 0.10}})
    goals = evaluate_goals("agent", "sedan", "trained", table, ("a",))
    assert goals["steady_state_yaw"]["pass"] is None and "n/a" in goals["steady_state_yaw"]["detail"]
    assert criteria_met(goals) == (5, 5)


def test_honest_metrics_count_a_spin_as_outside_to_the_end() -> None:
    """The time outside S_c is a share of the whole maneuver: a run that spins out early
    cannot score better than one that survives."""
    from fourws_gym.evaluation import episode_metrics

    ep = {k: np.zeros(101) for k in ("yaw_rate", "yaw_rate_ref", "beta", "Fyr", "delta_r", "reward")}
    ep.update({"cost": np.r_[np.zeros(80), np.ones(21)], "alpha_r_sat": np.ones(101), "yaw_rate_max": np.ones(101)})
    spun = episode_metrics(ep, True, 0.01, duration_steps=500)
    assert spun.time_outside == pytest.approx((21 + 400) / 500)
    survived = episode_metrics(ep, False, 0.01, duration_steps=100)
    assert survived.time_outside == pytest.approx(21 / 100)


def test_fmvss126_criteria_on_synthetic_yaw_histories() -> None:
    t = np.arange(0, 5.0, 0.01)
    cos_t = 0.5 + 1 / 0.7 + 0.5
    peak_t = 0.5 + 1.2
    decay = np.where(t > cos_t, np.exp(-(t - cos_t) / 0.3), 1.0)
    r = np.where(t < peak_t, -0.4 * np.sin(np.pi * np.clip(t - 0.5, 0, None) / 1.2 * 0.5), -0.4) * decay
    ep = {"t": t, "yaw_rate": r, "y": np.where(t > 1.5, 2.0, 0.0)}
    good = fmvss126_criteria(ep, 0.5)
    assert good["pass"] and good["ratio_1_00"] < 0.35 and good["lateral_displacement_m"] == 2.0
    slow = {**ep, "yaw_rate": np.where(t < peak_t, r, -0.4)}  # yaw never decays: spin-like
    assert not fmvss126_criteria(slow, 0.5)["pass"]
    short = {**ep, "y": np.zeros_like(t)}
    assert not fmvss126_criteria(short, 0.5)["pass"]
    assert fmvss126_criteria(short, 0.5, responsiveness=False)["pass"]  # below 5 A
    mirrored = {"t": t, "yaw_rate": -r, "y": -ep["y"]}
    assert fmvss126_criteria(mirrored, 0.5, direction=-1.0)["pass"]  # right first
    assert math.isnan(fmvss126_criteria(ep, 0.5, terminated=True)["ratio_1_00"])


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["sedan", "4wdev"])
def test_analytic_baseline_goals_over_ten_seeds(vehicle: str) -> None:
    """AnalyticFourWS does not spin on any case of the suite over 10 seeds (the friction-drop
    cases included) and beats the first release on the friction drops (less time outside
    S_c); on the whole suite it is never worse than PassiveFWS on time outside S_c and max
    |beta| (ties within 2 % + 0.5 points / 0.05 deg); both vehicles pass the whole FMVSS 126
    series with overlay + rear steer, and the 4WDEV with its yaw moment too."""
    seeds = range(10)
    cases = [*EVALUATION_SCENARIOS, "straight"]
    table = {}
    for name, ctrl in (
        ("AnalyticFourWS", fw.AnalyticFourWS(vehicle)),
        ("PassiveFWS", fw.PassiveFWS(vehicle)),
        ("AnalyticFourWS-v1", fw.AnalyticFourWS(vehicle, gains=fw.AnalyticGains.v1())),
    ):
        for scen, r in evaluate(ctrl, vehicle, cases, seeds=seeds).items():
            table[(name, vehicle, scen)] = r.metrics
    for scen in cases:
        assert table[("AnalyticFourWS", vehicle, scen)]["n_spun"] == 0, scen
    goals = baseline_goals(vehicle, table, list(EVALUATION_SCENARIOS), FRICTION_DROP_SCENARIOS)
    for row in goals["rows"]:
        assert "PassiveFWS" not in row["detail"], row
        if row["scenario"] in FRICTION_DROP_SCENARIOS:
            assert row["better_than_v1"], row
    assert evaluate_fmvss126_series(fw.AnalyticFourWS(vehicle), vehicle)["pass"]
    if vehicle == "4wdev":
        ctrl = fw.AnalyticFourWS(vehicle, "front_rear_yaw")
        assert evaluate_fmvss126_series(ctrl, vehicle, actuators="front_rear_yaw")["pass"]


SHIPPED = sorted(d.name for d in PRETRAINED.iterdir() if (d / "model.zip").exists() or (d / "policy.npz").exists())


def test_an_agent_is_shipped() -> None:
    assert SHIPPED


@pytest.mark.parametrize("agent", SHIPPED)
def test_shipped_agent_loads_with_pinned_versions_and_runs(agent: str) -> None:
    d = PRETRAINED / agent
    assert (d / "model.zip").exists() or (d / "policy.npz").exists()
    for rel in ("config.yaml", "learning_curve.png", "README.md", "eval.csv"):
        assert (d / rel).exists(), rel
    readme = (d / "README.md").read_text()
    for what in ("fourws train --config", "Seed", "Wall-clock", "Versions", "numpy"):
        assert what in readme, what
    agent = load_agent(d)
    policy = load_policy(d)
    # the observation it was trained on (observe_innovation: 17 components)
    innovation = bool(agent.config.env_kwargs.get("observe_innovation", False)) if agent.config else False
    venv = FourWSVectorEnv(4, scenario="random", observe_innovation=innovation)
    roll = rollout(policy, venv, seed=0)
    assert np.all(np.isfinite(roll.reward))
    assert (roll.length > 100).all()
    # and through its own env stack, as the benchmark runs it
    roll = rollout(agent, agent.make_env(4, scenario="random"), seed=0)
    assert np.all(np.isfinite(roll.reward)) and (roll.length > 100).all()


def test_the_time_outside_limit_is_set_from_the_foresight_bound() -> None:
    """limit = baseline - share x (baseline - bound), share 0.5 on the trained car and 0.25 on
    an unseen one: with bound 0 it is today's 0.5 / 0.75 x the baseline."""
    from agents.eval.report import time_outside_limit

    assert time_outside_limit(0.2, 0.0, "trained") == pytest.approx(0.5 * 0.2)
    assert time_outside_limit(0.2, 0.0, "unseen") == pytest.approx(0.75 * 0.2)
    assert time_outside_limit(0.2, 0.11, "trained") == pytest.approx(0.155)
    assert time_outside_limit(0.2, 0.11, "unseen") == pytest.approx(0.1775)
    assert time_outside_limit(0.2, 0.3, "trained") == pytest.approx(0.2)  # a bound above the baseline: no room
    table = _table({"a": {"time_outside": 0.15}}, {"a": {"time_outside": 0.20}})
    assert not evaluate_goals("agent", "sedan", "trained", table, ("a",))["time_outside"]["pass"]  # > 0.1
    assert evaluate_goals("agent", "sedan", "trained", table, ("a",), {"a": 0.11})["time_outside"]["pass"]
    worse = _table({"a": {"time_outside": 0.16}}, {"a": {"time_outside": 0.20}})
    assert not evaluate_goals("agent", "sedan", "trained", worse, ("a",), {"a": 0.11})["time_outside"]["pass"]
    assert evaluate_goals("agent", "sedan", "unseen", worse, ("a",), {"a": 0.11})["time_outside"]["pass"]
