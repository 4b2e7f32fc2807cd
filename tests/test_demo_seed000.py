"""The seed 000 §5 demonstration: the article's lessons with numbers."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.eval.demo import FOURWS, FWS, run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:  # type: ignore[type-arg]
    out = tmp_path_factory.mktemp("seed000")
    return run_demo(out), out


@pytest.mark.parametrize("case", ["sedan_wet", "4wdev_mu0.5"])
def test_4ws_at_the_limit_smaller_sideslip_more_margin_lower_rear_force(demo: tuple[dict, Path], case: str) -> None:  # type: ignore[type-arg]
    """Where the driver's steer saturates the front axle (mu 0.5): the 4WS operating point has
    a smaller sideslip and a larger S_c margin (the seed's reading of lesson 1), and 4WS needs
    less peak rear lateral force (lesson 2), stays inside S_c, does not spin."""
    res = demo[0][case]["controllers"]
    assert abs(res[FOURWS]["operating_point_beta_deg"]) < abs(res[FWS]["operating_point_beta_deg"])
    assert res[FOURWS]["operating_point_margin"] > res[FWS]["operating_point_margin"]
    assert res[FOURWS]["peak_rear_fy"] < res[FWS]["peak_rear_fy"]  # lesson 2
    assert res[FOURWS]["time_outside"] < 0.05 < res[FWS]["time_outside"]
    assert not res[FOURWS]["spin_out"]


def test_lesson_1_distance_holds_for_the_4wdev(demo: tuple[dict, Path]) -> None:  # type: ignore[type-arg]
    res = demo[0]["4wdev_mu0.5"]["controllers"]
    assert res[FOURWS]["distance_from_origin"] < res[FWS]["distance_from_origin"]


def test_report_states_every_lesson_outcome_plainly(demo: tuple[dict, Path]) -> None:  # type: ignore[type-arg]
    """The report says for every case whether each lesson holds, consistent with its
    numbers (on the dry road the 4WS controller tracks the driver's larger yaw demand, so the
    seed's claims need not hold there: the report must say so, not hide it)."""
    results, out = demo
    md = (out / "seed000.md").read_text()
    for case, res in results.items():
        c = res["controllers"]
        l1 = c[FOURWS]["distance_from_origin"] < c[FWS]["distance_from_origin"]
        l2 = c[FOURWS]["peak_rear_fy"] < c[FWS]["peak_rear_fy"]
        assert res["lesson1_4ws_closer_to_origin"] == l1
        assert res["lesson2_lower_rear_peak_force"] == l2
        section = md.split(f"### {case}")[1].split("### ")[0]
        assert ("Lesson 1 (4WS operating point closer to the origin) holds" in section) == l1
        assert ("Lesson 2 (lower rear peak lateral force) holds" in section) == l2
        if not l2:
            assert "does NOT hold" in section
        for fig in res["figures"]:
            assert (out / fig).stat().st_size > 10_000
