"""Seed 000 §5 demonstration: FWS against 4WS at 60 km/h with an 86 deg steering-wheel step.

    fourws demo [--out runs/seed000]

Cases: the sedan on a dry (mu 1.0) and a wet (mu 0.5) road, and the seed 001 4WDEV at mu 0.5
(its Table I friction). Controllers: PassiveFWS (FWS), AnalyticFourWS (the project's 4WS
controller) and, to show what the feedforward alone does, DualSpeedFeedforward (the
dual-critical-speed zero-sideslip rear steer). Noise seed 0, EKF in the loop.

The article's lessons, checked with numbers (tests/test_demo_seed000.py asserts 1 and 2 where
they hold and this report says plainly where they do not):

1. the 4WS operating point lies closer to the phase-plane origin than the FWS one
   (normalized distance sqrt((beta / alpha_r,sat)^2 + (r / r_max)^2), mean over the last 0.5 s;
   the report also gives the sideslip and the S_c margin there, the seed's own reading of the
   lesson: "a smaller vehicle slip angle", further from the stability limit);
2. the rear axle's peak lateral force is lower with 4WS;
3. the 4WS envelope (L1-L6 with the two triangular front-saturation zones) against the FWS
   rear-only lines L7/L8: the phase portraits.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import add_out, parser, run_main
from fourws_gym.controllers import AnalyticFourWS, DualSpeedFeedforward, PassiveFWS
from fourws_gym.envs.vector_env import FourWSVectorEnv
from fourws_gym.evaluation import episode_metrics, rollout
from fourws_gym.params import load_vehicle

CASES = (
    ("sedan_dry", "sedan", "seed000_dry"),
    ("sedan_wet", "sedan", "seed000_wet"),
    ("4wdev_mu0.5", "4wdev", "seed000_wet"),
)
CONTROLLERS: dict[str, Any] = {"FWS (PassiveFWS)": PassiveFWS, "4WS (AnalyticFourWS)": AnalyticFourWS,
               "4WS feedforward only (DualSpeedFeedforward)": DualSpeedFeedforward}
FWS, FOURWS = "FWS (PassiveFWS)", "4WS (AnalyticFourWS)"


def _operating_point(ep: dict[str, np.ndarray], dt: float) -> dict[str, float]:
    n = max(1, int(round(0.5 / dt)))
    beta = float(np.mean(ep["beta"][-n:]))
    r = float(np.mean(ep["yaw_rate"][-n:]))
    ars = float(np.mean(ep["alpha_r_sat"][-n:]))
    rmax = float(np.mean(ep["yaw_rate_max"][-n:]))
    return {
        "beta_deg": float(np.degrees(beta)),
        "r": r,
        "distance": float(np.hypot(beta / ars, r / rmax)),
        "margin": float(np.mean(ep["envelope_margin"][-n:])),
    }


def run_demo(out: Path, seed: int = 0) -> dict[str, Any]:
    """Run the cases, write PNGs and seed000.md into ``out``, return the numbers."""
    from agents.eval.plots import phase_portrait, time_histories

    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {}
    for case, veh_name, scenario in CASES:
        vehicle = load_vehicle(veh_name)
        eps: dict[str, dict[str, np.ndarray]] = {}
        rows: dict[str, Any] = {}
        for label, cls in CONTROLLERS.items():
            env = FourWSVectorEnv(1, vehicle=veh_name, scenario=scenario, actuators="front_rear")
            roll = rollout(cls.from_env(env), env, seed=seed)
            ep = roll.episode(0)
            m = episode_metrics(ep, bool(roll.terminated[0]), roll.dt)
            op = _operating_point(ep, roll.dt)
            eps[label] = ep
            rows[label] = {
                "operating_point_beta_deg": op["beta_deg"],
                "operating_point_r": op["r"],
                "distance_from_origin": op["distance"],
                "operating_point_margin": op["margin"],
                "peak_rear_fy": m.peak_rear_fy,
                "time_outside": m.time_outside,
                "max_abs_beta_deg": m.max_abs_beta_deg,
                "spin_out": m.spin_out,
            }
        lesson1 = rows[FOURWS]["distance_from_origin"] < rows[FWS]["distance_from_origin"]
        lesson2 = rows[FOURWS]["peak_rear_fy"] < rows[FWS]["peak_rear_fy"]
        phase = phase_portrait(
            out / f"phase_{case}.png", eps, vehicle,
            f"{case}: 60 km/h, 86 deg step (envelope at the 4WS end state)",
            envelope_from=FOURWS,
        )
        hist = time_histories(out / f"history_{case}.png", eps, f"{case}: 60 km/h, 86 deg step")
        results[case] = {
            "vehicle": veh_name, "scenario": scenario, "controllers": rows,
            "lesson1_4ws_closer_to_origin": bool(lesson1),
            "lesson2_lower_rear_peak_force": bool(lesson2),
            "figures": [phase.name, hist.name],
        }
    (out / "seed000.json").write_text(json.dumps(results, indent=1))
    (out / "seed000.md").write_text(markdown(results))
    return results


def markdown(results: dict[str, Any], fig_prefix: str = "") -> str:
    """The demonstration's report section."""
    lines = [
        "## Seed 000 demonstration: 60 km/h, 86 deg steering-wheel step",
        "",
        "FWS = PassiveFWS, 4WS = AnalyticFourWS (front overlay + rear steer), with the EKF and "
        "sensor noise in the loop (noise seed 0). Operating point: mean of the last 0.5 s; "
        "distance from the origin normalized by the rear saturation angle and the yaw bound "
        "mu g / v_x. `fourws demo` regenerates it.",
        "",
    ]
    for case, res in results.items():
        lines += [f"### {case}", "",
                  "| controller | operating point beta [deg] | r [rad/s] | distance from origin | "
                  "S_c margin there | peak rear F_y [N] | time outside S_c | max abs(beta) [deg] | spin-out |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for label, row in res["controllers"].items():
            lines.append(
                f"| {label} | {row['operating_point_beta_deg']:.2f} | {row['operating_point_r']:.3f} | "
                f"{row['distance_from_origin']:.3f} | {row['operating_point_margin']:+.2f} | "
                f"{row['peak_rear_fy']:.0f} | "
                f"{100 * row['time_outside']:.1f} % | {row['max_abs_beta_deg']:.2f} | "
                f"{'yes' if row['spin_out'] else 'no'} |"
            )
        f4, ff = res["controllers"][FOURWS], res["controllers"][FWS]
        ffo = res["controllers"]["4WS feedforward only (DualSpeedFeedforward)"]
        l1 = "holds" if res["lesson1_4ws_closer_to_origin"] else "does NOT hold"
        l2 = "holds" if res["lesson2_lower_rear_peak_force"] else "does NOT hold"
        lines += [
            "",
            f"* Lesson 1 (4WS operating point closer to the origin) {l1}: "
            f"{f4['distance_from_origin']:.3f} vs {ff['distance_from_origin']:.3f}"
            + (
                "." if res["lesson1_4ws_closer_to_origin"] else
                f" - the 4WS car delivers more of the driver's yaw demand (r {f4['operating_point_r']:.3f} "
                f"vs {ff['operating_point_r']:.3f} rad/s), which moves its point up the r axis; its sideslip "
                f"is {abs(f4['operating_point_beta_deg']):.2f} vs {abs(ff['operating_point_beta_deg']):.2f} deg "
                f"and its S_c margin {f4['operating_point_margin']:+.2f} vs {ff['operating_point_margin']:+.2f}"
                " (the seed's reading, 'a smaller slip angle, further from the stability limit', "
                + ("holds" if abs(f4["operating_point_beta_deg"]) < abs(ff["operating_point_beta_deg"])
                   and f4["operating_point_margin"] > ff["operating_point_margin"] else "does not hold either")
                + ")."
            ),
            f"* Lesson 2 (lower rear peak lateral force) {l2}: {f4['peak_rear_fy']:.0f} N vs "
            f"{ff['peak_rear_fy']:.0f} N"
            + (
                "" if res["lesson2_lower_rear_peak_force"] else
                " - here the 4WS controller tracks the driver's yaw demand more closely than the "
                "understeering FWS car, and a higher lateral acceleration needs more rear force "
                "(in steady state F_yr = m a_y a / l whatever the steering)"
            ) + ".",
            f"* The feedforward alone (dual-critical-speed zero-sideslip rear steer) ends "
            f"{'in a spin-out' if ffo['spin_out'] else 'without a spin-out'}, "
            f"{100 * ffo['time_outside']:.0f} % of the time outside S_c, max abs(beta) "
            f"{ffo['max_abs_beta_deg']:.1f} deg"
            + (
                ": worse than FWS. At 60 km/h it steers counter-phase and drives the saturated "
                "front further past its limit."
                if ffo["spin_out"]
                or ffo["time_outside"] > ff["time_outside"] + 0.02
                or ffo["max_abs_beta_deg"] > ff["max_abs_beta_deg"] + 0.5
                else "."
            ),
            "",
        ]
        for fig in res["figures"]:
            lines.append(f"![{case}]({fig_prefix}{fig})")
        lines.append("")
    return "\n".join(lines)


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_out(p, "runs/seed000")
    p.add_argument("--seed", type=int, default=0, help="the sensor-noise seed (default 0)")
    return p


def run(args: argparse.Namespace) -> int:
    res = run_demo(args.out, args.seed)
    for case, r in res.items():
        print(case, "lesson1", r["lesson1_4ws_closer_to_origin"], "lesson2", r["lesson2_lower_rear_peak_force"])
    print(f"wrote {args.out / 'seed000.md'}")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws demo") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.eval.demo"))
