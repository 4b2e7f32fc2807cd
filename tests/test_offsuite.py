"""``fourws offsuite``: the off-benchmark maneuvers and the never-worse check."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.eval import offsuite
from fourws_gym.params import load_vehicle
from fourws_gym.scenarios import SCENARIOS, check_steering_reach

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = ("sedan", "4wdev", str(ROOT / "configs" / "vehicles" / "suv_like.yaml"))


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_every_maneuver_is_valid_and_off_the_benchmark(vehicle: str) -> None:
    veh = load_vehicle(vehicle)
    for name, make in offsuite.MANEUVERS.items():
        man = make(veh)
        assert man.name == name
        assert name not in SCENARIOS
        check_steering_reach(man, veh)  # raises past the rack's end stop


def test_rows_pair_the_agent_with_the_baseline_on_the_same_seeds() -> None:
    rows = offsuite.compare(offsuite.DEFAULT_AGENT, ["sedan"], [0, 1], ["wet_fishhook_80", "brake_in_turn"])
    assert [r["maneuver"] for r in rows] == ["wet_fishhook_80", "brake_in_turn"]
    for r in rows:
        assert r["excess_points"] == pytest.approx(100 * (r["agent_time_outside"] - r["baseline_time_outside"]))
        assert r["ok"] == (r["excess_points"] <= offsuite.TOLERANCE_POINTS and r["agent_spun"] <= r["baseline_spun"])
    # the wet fishhook at 80 km/h is a harsh case: the baseline leaves S_c
    assert rows[0]["baseline_time_outside"] > 0.02


def test_a_failing_row_fails_the_command(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    row = {"vehicle": "sedan", "maneuver": "wet_swd_8a", "baseline_time_outside": 0.10,
           "agent_time_outside": 0.11, "excess_points": 1.0, "baseline_spun": 0, "agent_spun": 0,
           "baseline_yaw_rmse": 0.05, "agent_yaw_rmse": None, "ok": False}
    monkeypatch.setattr(offsuite, "compare", lambda *a, **k: [row])
    assert offsuite.main(["--seeds", "1", "--out", str(tmp_path)]) == 1
    text = (tmp_path / "offsuite.md").read_text()
    assert "**fail**" in text and "1 of 1 rows fail" in text
    assert offsuite.main(["--agent", "a", "--agent", "b"]) == 2
    assert "one agent" in capsys.readouterr().err
