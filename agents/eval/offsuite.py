"""``fourws offsuite``: an agent against AnalyticFourWS on harsh maneuvers outside the benchmark.

    fourws offsuite                                        # the shipped agent, 5 noise seeds
    fourws offsuite --agent runs/FourWS-v0__es__1__<time>/final --seeds 10
    fourws offsuite --vehicle sedan --vehicle my_car.yaml --out runs/offsuite

The benchmark's suite is what the goal criteria are judged on; this is the check beside it that
an agent is *never worse* than its baseline where nobody tuned it: maneuvers that are in no
training config, no benchmark case and no test, harsher than the standards (wet roads,
amplitudes beyond FMVSS 126's, higher speeds, braking in a turn, a friction rise, a wet
lane change), on the sedan, the 4WDEV (never trained on) and ``configs/vehicles/suv_like.yaml``
(a car not among the presets). Each maneuver is built for the vehicle from the public
maneuver API (:mod:`fourws_gym.maneuvers`, amplitudes in multiples of the vehicle's own
FMVSS 126 ``A``), and every run of the agent has its AnalyticFourWS twin on the same noise seed.

The figure of merit is the excess time outside S_c, agent minus baseline, in points of the
maneuver's duration (mean over the seeds): the agents issue's rule is "never worse than
AnalyticFourWS by more than 0.5 points on any maneuver outside the benchmark", so a row with
an excess above 0.5 is a **fail**; a spun-out run of the agent where the baseline holds is one
too. Writes ``<out>/offsuite.md`` and ``offsuite.json`` when ``--out`` is given.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agents.common.cli import add_agent, add_out, add_seeds, add_vehicle, parser, run_main
from agents.common.rundir import atomic_write_text

__all__ = ["MANEUVERS", "TOLERANCE_POINTS", "compare", "main"]

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_VEHICLES = ("sedan", "4wdev", str(ROOT / "configs" / "vehicles" / "suv_like.yaml"))
DEFAULT_AGENT = str(ROOT / "agents" / "pretrained" / "es_residual_multicar_sedan")
TOLERANCE_POINTS = 0.5  # the agents issue's "never worse by more than 0.5 points"
GRAVITY = 9.81


def _a_deg(vehicle: Any) -> float:
    from fourws_gym.scenarios import slowly_increasing_steer

    return float(slowly_increasing_steer(vehicle).a_deg)


def _swd(factor: float, mu: float, speed_kmh: float, name: str) -> Callable[[Any], Any]:
    def make(vehicle: Any) -> Any:
        import fourws_gym.maneuvers as M

        return M.Maneuver(
            M.sine_with_dwell(min(factor * _a_deg(vehicle), 540.0), 0.7, 0.5, t0=1.0),
            M.SpeedProfile.from_kmh(speed_kmh, coast_from=1.0), M.FrictionProfile(mu),
            duration=5.5, name=name,
        )

    return make


def _fishhook(factor: float, mu: float, speed_kmh: float, name: str) -> Callable[[Any], Any]:
    def make(vehicle: Any) -> Any:
        import fourws_gym.maneuvers as M

        return M.Maneuver(
            M.fishhook(min(factor * _a_deg(vehicle), 540.0), 720.0, 0.25, t0=0.5, hold_s=3.0),
            M.SpeedProfile.from_kmh(speed_kmh, coast_from=0.5), M.FrictionProfile(mu),
            duration=5.5, name=name,
        )

    return make


def _brake_in_turn(grip: float, decel: float, name: str) -> Callable[[Any], Any]:
    def make(vehicle: Any) -> Any:
        import fourws_gym.maneuvers as M
        from fourws_gym.scenarios import steer_for_lateral_accel_deg

        amp = steer_for_lateral_accel_deg(vehicle, 90.0, grip * 0.8 * GRAVITY)
        return M.Maneuver(
            M.step_steer(amp, 400.0, t0=0.5),
            M.SpeedProfile.from_kmh(90.0, accel=-decel, t_start=2.0, t_end=5.0),
            M.FrictionProfile(0.8), duration=6.0, name=name,
        )

    return make


def _mu_rise(steer_deg: float, name: str) -> Callable[[Any], Any]:
    def make(vehicle: Any) -> Any:
        import fourws_gym.maneuvers as M

        return M.Maneuver(
            M.step_steer(steer_deg, 400.0, t0=0.5), M.SpeedProfile.from_kmh(70.0),
            M.FrictionProfile(0.35, mu_after=1.0, t_jump=2.5), duration=6.0, name=name,
        )

    return make


def _wet_lane_change(vehicle: Any) -> Any:
    import fourws_gym.maneuvers as M

    x, y = M.iso3888_2_path(vehicle_width=max(vehicle.track + 0.3, 1.5))
    return M.Maneuver(
        M.path_following(x, y, preview_time_s=0.5, x0=-30.0), M.SpeedProfile.from_kmh(90.0),
        M.FrictionProfile(0.6), duration=5.5, name="wet_lane_change_90",
    )


def _wet_slalom(grip: float, name: str) -> Callable[[Any], Any]:
    def make(vehicle: Any) -> Any:
        import fourws_gym.maneuvers as M

        v, spacing = 60.0 / 3.6, 18.0
        amp = grip * 0.6 * GRAVITY / (v * v * (math.pi / spacing) ** 2)
        x, y = M.slalom_path(spacing, amp, n_cones=8, lead_in_m=20.0)
        return M.Maneuver(
            M.path_following(x, y, preview_time_s=0.5, x0=-20.0), M.SpeedProfile.from_kmh(60.0),
            M.FrictionProfile(0.6), duration=10.0, name=name,
        )

    return make


#: name -> builder(vehicle) of the maneuvers; none is a benchmark case or in a training config
MANEUVERS: dict[str, Callable[[Any], Any]] = {
    "wet_fishhook_56": _fishhook(6.5, 0.55, 56.0, "wet_fishhook_56"),
    "icy_fishhook_56": _fishhook(6.5, 0.35, 56.0, "icy_fishhook_56"),
    "wet_fishhook_80": _fishhook(6.5, 0.6, 80.0, "wet_fishhook_80"),
    "wet_swd_8a": _swd(8.0, 0.6, 80.0, "wet_swd_8a"),
    "swd_8a_100kmh": _swd(8.0, 1.0, 100.0, "swd_8a_100kmh"),
    "brake_in_turn": _brake_in_turn(0.6, 5.0, "brake_in_turn"),
    "hard_brake_in_turn": _brake_in_turn(0.8, 7.0, "hard_brake_in_turn"),
    "ice_to_dry_in_turn": _mu_rise(60.0, "ice_to_dry_in_turn"),
    "ice_to_dry_big_steer": _mu_rise(120.0, "ice_to_dry_big_steer"),
    "wet_lane_change_90": _wet_lane_change,
    "wet_slalom_60_over_grip": _wet_slalom(1.2, "wet_slalom_60_over_grip"),
}


def compare(agent_path: str | Path, vehicles: Sequence[str], seeds: Sequence[int],
            names: Sequence[str] = tuple(MANEUVERS)) -> list[dict[str, Any]]:
    """One row per (vehicle, maneuver): the agent's and AnalyticFourWS's time outside S_c,
    spin-outs and yaw RMSE over ``seeds``, and the excess in points."""
    from agents.loading import load_agent
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.evaluation import evaluate
    from fourws_gym.params import load_vehicle

    agent = load_agent(agent_path)
    actuators = "front_rear"
    if agent.config is not None:
        actuators = agent.config.env_kwargs.get("actuators", actuators)
    rows = []
    for vehicle in vehicles:
        veh = load_vehicle(vehicle)
        mans = [MANEUVERS[n](veh) for n in names]
        ours = evaluate(agent, veh, mans, actuators, seeds, make_env=agent.make_env)
        base = evaluate(AnalyticFourWS(veh, actuators), veh, mans, actuators, seeds)
        for n in names:
            a, b = ours[n].metrics, base[n].metrics
            excess = 100.0 * (a["time_outside"] - b["time_outside"])
            spun_a, spun_b = int(a["n_spun"]), int(b["n_spun"])
            rows.append({
                "vehicle": Path(vehicle).stem if vehicle.endswith(".yaml") else vehicle,
                "maneuver": n,
                "baseline_time_outside": b["time_outside"], "agent_time_outside": a["time_outside"],
                "excess_points": excess,
                "baseline_spun": spun_b, "agent_spun": spun_a,
                "baseline_yaw_rmse": b["yaw_rmse"], "agent_yaw_rmse": a["yaw_rmse"],
                "ok": excess <= TOLERANCE_POINTS and spun_a <= spun_b,
            })
    return rows


def _f3(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def markdown(rows: Sequence[dict[str, Any]], agent: str, seeds: Sequence[int], command: str) -> list[str]:
    worst = max(rows, key=lambda r: r["excess_points"])
    fails = [r for r in rows if not r["ok"]]
    lines = [
        f"# `{agent}` against AnalyticFourWS off the benchmark", "",
        f"`{command}`: {len(rows)} (vehicle, maneuver) pairs, noise seeds {list(seeds)}, each run of the agent "
        "paired with the baseline's on the same seed. Excess = agent - baseline time outside S_c, in "
        f"points of the maneuver's duration; **fail** above {TOLERANCE_POINTS} points or when the agent spins "
        "out more often.", "",
        f"Worst excess: {worst['excess_points']:+.2f} points ({worst['vehicle']}, {worst['maneuver']}); "
        f"{len(fails)} of {len(rows)} rows fail.", "",
        "| vehicle | maneuver | AnalyticFourWS outside S_c | agent outside S_c | excess [points] | spun (base / agent) "
        "| yaw RMSE base / agent [rad/s] | |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['vehicle']} | {r['maneuver']} | {100 * r['baseline_time_outside']:.1f} % | "
            f"{100 * r['agent_time_outside']:.1f} % | {r['excess_points']:+.2f} | {r['baseline_spun']} / "
            f"{r['agent_spun']} | {_f3(r['baseline_yaw_rmse'])} / {_f3(r['agent_yaw_rmse'])} | "
            f"{'ok' if r['ok'] else '**fail**'} |"
        )
    return lines


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_agent(p, what=f"the agent (default {DEFAULT_AGENT})")
    add_vehicle(p, default=["sedan", "4wdev", "configs/vehicles/suv_like.yaml"])
    add_seeds(p, default="5")
    p.add_argument("--maneuver", action="append", choices=sorted(MANEUVERS),
                   help="one of the maneuvers; repeatable (default: all)")
    add_out(p, default=None, what="folder for offsuite.md / offsuite.json (default: print only)")
    return p


def run(args: argparse.Namespace, command: str) -> int:
    if len(args.agent) > 1:
        raise ValueError(f"--agent: one agent, got {len(args.agent)}")
    agent = str(args.agent[0]) if args.agent else DEFAULT_AGENT
    names = args.maneuver or list(MANEUVERS)
    rows = compare(agent, args.vehicle or list(DEFAULT_VEHICLES), args.seeds, names)
    lines = markdown(rows, agent, args.seeds, command)
    print("\n".join(lines))
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "offsuite.md", "\n".join(lines) + "\n")
        atomic_write_text(out / "offsuite.json", json.dumps(
            {"command": command, "agent": agent, "seeds": list(args.seeds),
             "tolerance_points": TOLERANCE_POINTS, "rows": rows}, indent=1) + "\n")
    return 0 if all(r["ok"] for r in rows) else 1


def main(argv: Sequence[str] | None = None, prog: str = "fourws offsuite") -> int:
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *(argv or [])])), argv, prog)
