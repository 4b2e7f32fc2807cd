"""agents.tools.headroom: the open-loop search starts exactly at AnalyticFourWS's run."""

from __future__ import annotations

import numpy as np
import pytest

from agents.tools.headroom import _metrics, _OpenLoop, _Recorder, search
from fourws_gym.controllers import AnalyticFourWS


def test_replaying_the_baseline_actions_reproduces_its_run() -> None:
    """The search's zero correction is the baseline: replaying its recorded actions open loop
    on the same noise seed gives the same metrics, bit for bit, in every sub-env."""
    rec = _Recorder(AnalyticFourWS("4wdev", "front_rear"))
    base = _metrics(rec, "4wdev", "fmvss126_swd", 3, 1)[0][0]
    actions = np.repeat(np.stack(rec.actions), 3, axis=1)
    replay, _ = _metrics(_OpenLoop(actions), "4wdev", "fmvss126_swd", 3, 3)
    assert base.time_outside > 0.05  # a case with something to improve
    assert all(m == base for m in replay)


def test_search_finds_less_time_outside_on_a_friction_drop() -> None:
    """Acting only from the drop on, with foresight of it, five generations already cut the baseline's time outside."""
    r = search("sedan", "friction_drop", population=32, elite=4, generations=5)
    assert r["baseline"]["time_outside"] > 0.03
    assert r["best"]["time_outside"] < 0.8 * r["baseline"]["time_outside"]
    assert not r["best"]["spin_out"]
    # the correction it reports starts at the drop and is not zero
    t, d = np.array(r["knot_t_s"]), np.array(r["best_correction"])
    assert d.shape == (len(t), 2) and t[0] == r["correction_from_s"] > 0 and np.abs(d).max() > 0.0


def test_the_bounds_record_is_the_least_of_its_searches_per_seed(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """fourws headroom --quick writes a record: per vehicle, case and seed the baseline's own
    figures and the least time outside of the portfolio's searches (within the yaw
    criterion), the case's bound their mean; read_bounds gives vehicle -> case -> bound."""
    import json

    from agents.eval.report import read_bounds
    from agents.tools.headroom import main

    assert main(["--quick", "--vehicle", "sedan", "--scenario", "friction_drop", "--seeds", "2",
                 "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "headroom.json").read_text())
    case = record["bounds"]["sedan"]["friction_drop"]
    assert [p["seed"] for p in case["per_seed"]] == [0, 1] and case["yaw_ratio"] == 1.1
    for p in case["per_seed"]:
        assert p["bound"] == min(p["searches"]) <= p["baseline_time_outside"]
    assert case["bound"] == np.mean([p["bound"] for p in case["per_seed"]])
    assert read_bounds(tmp_path / "headroom.json") == {"sedan": {"friction_drop": case["bound"]}}
    assert read_bounds(tmp_path / "none.json") == {}


def test_the_committed_bounds_record_matches_the_current_baseline() -> None:
    """agents/results/headroom.json stores AnalyticFourWS's own time outside and yaw RMSE of
    every (vehicle, case, noise seed) it searched: the current plant, envelope and baseline
    must give them again, else the record is stale (rerun the command it names)."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "agents" / "results" / "headroom.json"
    record = json.loads(path.read_text())
    checked = 0
    for veh, cases in record["bounds"].items():
        for case, c in cases.items():
            for p in c["per_seed"]:
                base = search(veh, case, p["seed"], population=2, elite=1, generations=0)["baseline"]
                stale = f"{veh} {case} seed {p['seed']}: rerun `{record['command']}`"
                assert base["time_outside"] == pytest.approx(p["baseline_time_outside"], abs=1e-12), stale
                assert base["yaw_rmse"] == pytest.approx(p["baseline_yaw_rmse"], rel=1e-9), stale
                assert p["bound"] <= p["baseline_time_outside"]
                checked += 1
    assert checked >= 6
