"""The benchmark's goal criteria and its markdown report (used by :mod:`agents.eval.benchmark`).

Every table cell says over how many runs it was taken: time outside S_c and max |beta| over
all noise seeds (a spun-out run counts the rest of its maneuver as outside), tracking metrics
over the runs that did not spin out (``k/n spun`` beside them); a steady-state yaw error is
never computed from a spun-out run.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

HEADROOM_RECORD = Path(__file__).resolve().parents[1] / "results" / "headroom.json"
"""The foresight bounds of the time-outside criterion (``fourws headroom --out agents/results``)."""
REFERENCE = "AnalyticFourWS"
PASSIVE = "PassiveFWS"
V1 = "AnalyticFourWS-v1"
WITH_MZ = "AnalyticFourWS+Mz"  # AnalyticFourWS with the yaw-moment actuator (front_rear_yaw), a reference
METRICS = (
    # key, header, unit scale, format, better ("min" / "max" / "absmin" / None)
    ("time_outside", "time outside S_c [%]", 100.0, "{:.1f}", "min"),
    ("max_abs_beta_deg", "max abs(beta) [deg]", 1.0, "{:.2f}", "min"),
    ("yaw_rmse", "yaw RMSE [rad/s]", 1.0, "{:.4f}", "min"),
    ("steady_state_yaw_error", "steady-state yaw error [%]", 100.0, "{:+.1f}", "absmin"),
    ("peak_rear_fy", "peak rear F_y [N]", 1.0, "{:.0f}", "min"),
    ("rear_steer_activity", "rear-steer activity [deg/s]", math.degrees(1.0), "{:.2f}", "min"),
    ("mean_reward", "mean reward", 1.0, "{:.4f}", "max"),
)
# "never worse than PassiveFWS": a difference within this tolerance is a tie (noise)
TIE_REL = 0.02
TIE_ABS = {"time_outside": 0.005, "max_abs_beta_deg": 0.05}

Table = dict[tuple[str, str, str], dict[str, Any]]


def _m(table: Table, ctrl: str, veh: str, scen: str) -> dict[str, Any]:
    return table[(ctrl, veh, scen)]


def worse(a: float, b: float, key: str) -> bool:
    """Whether ``a`` is worse than ``b`` beyond the tie tolerance (lower is better)."""
    return a > b * (1.0 + TIE_REL) + TIE_ABS.get(key, 0.0)


def tolerance_factor(role: str) -> float:
    """How much wider every goal tolerance is on a vehicle of ``role`` ("trained" or
    "unseen"): 1 or 1.5."""
    return 1.0 if role == "trained" else 1.5


def read_bounds(path: Path = HEADROOM_RECORD) -> dict[str, dict[str, float]]:
    """vehicle -> case -> foresight bound of a headroom record
    (:func:`agents.tools.headroom.bounds_record`); {} if there is none."""
    if not path.exists():
        return {}
    record = json.loads(path.read_text())
    return {veh: {sc: float(c["bound"]) for sc, c in cases.items()} for veh, cases in record["bounds"].items()}


def headroom_share(role: str) -> float:
    """The share of the headroom below AnalyticFourWS an agent must take on a case where the
    baseline is outside S_c more than 5 %: 0.5 on the vehicle it was trained on, 0.25 on an
    unseen one."""
    return 0.5 if role == "trained" else 0.25


def time_outside_limit(baseline: float, bound: float, role: str) -> float:
    """The time-outside limit on a case where the baseline is outside more than 5 %:
    baseline - share x (baseline - bound), with ``bound`` the least time outside the
    foresight search reaches there (``agents/results/headroom.json``; 0 without a record,
    which gives 0.5 / 0.75 x the baseline).

    :param baseline: AnalyticFourWS's time outside S_c on the case [-]
    :param bound: the foresight bound [-]
    :param role: "trained" or "unseen"
    """
    return baseline - headroom_share(role) * (baseline - min(bound, baseline))


def evaluate_goals(
    agent: str, vehicle: str, role: str, table: Table, suite: Sequence[str],
    bounds: Mapping[str, float] | None = None,
) -> dict[str, dict[str, Any]]:
    """The agents' goal criteria against AnalyticFourWS on ``vehicle`` (on an unseen vehicle
    every tolerance is 1.5x wider).

    :param bounds: case -> the foresight bound of its time outside S_c on this vehicle (a case
        without one takes 0)
    """
    f = tolerance_factor(role)
    share = headroom_share(role)
    bounds = bounds or {}
    out: dict[str, dict[str, Any]] = {}
    fails = []
    for s in suite:
        a, b = _m(table, agent, vehicle, s)["time_outside"], _m(table, REFERENCE, vehicle, s)["time_outside"]
        limit = time_outside_limit(b, bounds.get(s, 0.0), role) if b > 0.05 else f * b
        if a > limit + 1e-12:
            fails.append(f"{s}: {100 * a:.1f} % vs limit {100 * limit:.1f} % (AnalyticFourWS {100 * b:.1f} %)")
    out["time_outside"] = {
        "pass": not fails,
        "criterion": f"takes >= {share:g} of the headroom to the foresight bound where AnalyticFourWS exceeds "
        f"5 %, never above {f:g} x it",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    spins = [
        f"{s} ({_m(table, agent, vehicle, s)['n_spun']}/{_m(table, agent, vehicle, s)['n']})"
        for s in [*suite, "straight"]
        if _m(table, agent, vehicle, s)["n_spun"]
    ]
    out["no_spin_out"] = {
        "pass": not spins,
        "criterion": "no spin-out on any maneuver or seed",
        "detail": ", ".join(spins) or "none",
    }
    fails = []
    for s in suite:
        a, b = _m(table, agent, vehicle, s)["yaw_rmse"], _m(table, REFERENCE, vehicle, s)["yaw_rmse"]
        if a is None or (b is not None and a > 1.1 * f * b):
            fails.append(f"{s}: {'spun out' if a is None else f'{a:.4f}'} vs {1.1 * f * b:.4f}" if b else f"{s}")
    out["yaw_tracking"] = {
        "pass": not fails,
        "criterion": f"yaw RMSE (runs that did not spin) <= {1.1 * f:.2f} x AnalyticFourWS",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    row = _m(table, agent, vehicle, "iso7401_step") if "iso7401_step" in suite else None
    sse = None if row is None else row["steady_state_yaw_error"]
    out["steady_state_yaw"] = {
        "pass": None if row is None else (sse is not None and abs(sse) <= 0.10 * f),
        "criterion": f"steady-state yaw rate within {10 * f:g} % of r_ref (ISO 7401, linear range)",
        "detail": "n/a (no ISO 7401 in the suite)"
        if row is None
        else ("every run spun out" if sse is None else f"{100 * sse:+.1f} % (over {row['n_steady']} runs)"),
    }
    fails = []
    for s in suite:
        a, b = _m(table, agent, vehicle, s)["max_abs_beta_deg"], _m(table, REFERENCE, vehicle, s)["max_abs_beta_deg"]
        if a > b + 1.0 * f:
            fails.append(f"{s}: {a:.2f} vs {b + f:.2f} deg")
    out["max_sideslip"] = {
        "pass": not fails,
        "criterion": f"max abs(beta) <= AnalyticFourWS + {f:g} deg",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    drift = _m(table, agent, vehicle, "straight")["yaw_drift_deg_s"]
    out["straight_drift"] = {
        "pass": drift is not None and drift < 0.2 * f,
        "criterion": f"yaw drift < {0.2 * f:g} deg/s on a straight road",
        "detail": "spun out" if drift is None else f"{drift:.3f} deg/s",
    }
    return out


def criteria_met(goals: dict[str, dict[str, Any]]) -> tuple[int, int]:
    """(criteria met, criteria the suite could judge) of :func:`evaluate_goals`' result: a
    criterion whose case is not in the suite ("pass" None) is n/a, neither met nor missed."""
    judged = [c["pass"] for c in goals.values() if c["pass"] is not None]
    return sum(judged), len(judged)


def baseline_goals(vehicle: str, table: Table, suite: Sequence[str], friction_drop: Sequence[str]) -> dict[str, Any]:
    """The baseline issue's goals for AnalyticFourWS on ``vehicle``: no spin-out on any case and
    seed; never worse than PassiveFWS on time outside S_c and max |beta| (ties within 2 % +
    0.5 percentage points / 0.05 deg); better than the first release (AnalyticFourWS-v1) on
    the friction-drop cases (less time outside)."""
    rows = []
    for s in [*suite, "straight"]:
        a, p = _m(table, REFERENCE, vehicle, s), _m(table, PASSIVE, vehicle, s)
        v1 = table.get((V1, vehicle, s))
        bad = []
        if a["n_spun"]:
            bad.append(f"spins {a['n_spun']}/{a['n']}")
        for key in ("time_outside", "max_abs_beta_deg"):
            if worse(a[key], p[key], key):
                bad.append(f"{key} {a[key]:.3g} > PassiveFWS {p[key]:.3g}")
        better_v1 = None
        if s in friction_drop and v1 is not None:
            better_v1 = a["time_outside"] < v1["time_outside"]
            if not better_v1:
                bad.append(f"time outside {a['time_outside']:.3g} not below v1's {v1['time_outside']:.3g}")
        rows.append({"scenario": s, "pass": not bad, "detail": "; ".join(bad) or "met", "better_than_v1": better_v1})
    return {"pass": all(r["pass"] for r in rows), "rows": rows}


def _verdict(passed: bool | None) -> str:
    return "n/a" if passed is None else ("yes" if passed else "**no**")


def _fmt(v: Any, scale: float, fmt: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return fmt.format(v * scale)


def _best(rows: list[tuple[str, dict[str, Any]]], key: str, better: str | None) -> set[str]:
    vals = [(n, r[key]) for n, r in rows if r.get(key) is not None and not isinstance(r.get(key), bool)]
    if not vals or better is None:
        return set()
    if better == "absmin":
        target = min(abs(v) for _, v in vals)
        return {n for n, v in vals if abs(v) == target}
    target = min(v for _, v in vals) if better == "min" else max(v for _, v in vals)
    return {n for n, v in vals if v == target}


def worse_than_reference(agent: str, vehicle: str, table: Table, suite: Sequence[str]) -> list[str]:
    """Plain statements of every maneuver and metric where ``agent`` is worse than
    AnalyticFourWS."""
    out = []
    for s in [*suite, "straight"]:
        a, b = _m(table, agent, vehicle, s), _m(table, REFERENCE, vehicle, s)
        bits = []
        for key, header, scale, fmt, better in METRICS:
            if better is None or a.get(key) is None or b.get(key) is None:
                continue
            av, bv = a[key], b[key]
            if (
                (better == "min" and av > bv * 1.02 + 1e-9)
                or (better == "max" and av < bv - 1e-4)
                or (better == "absmin" and abs(av) > abs(bv) * 1.02 + 1e-9)
            ):
                bits.append(f"{header} {_fmt(av, scale, fmt)} vs {_fmt(bv, scale, fmt)}")
        if a["n_spun"] > b["n_spun"]:
            bits.append(f"spins out in {a['n_spun']}/{a['n']} runs (AnalyticFourWS {b['n_spun']})")
        if bits:
            out.append(f"{s}: " + "; ".join(bits))
    return out


def _case_table(rows: list[tuple[str, dict[str, Any]]], scen: str) -> list[str]:
    head = "| controller | spun | " + " | ".join(h for _, h, *_ in METRICS)
    extra = " FMVSS 126 |" if scen.startswith("fmvss126") else (" yaw drift [deg/s] |" if scen == "straight" else "")
    head += " |" + extra
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    best = {key: _best(rows, key, better) for key, _, _, _, better in METRICS}
    for name, r in rows:
        cells = [f"{r['n_spun']}/{r['n']}"]
        for key, _, scale, fmt, _ in METRICS:
            s = _fmt(r.get(key), scale, fmt)
            if key == "steady_state_yaw_error" and r.get(key) is not None and r["n_steady"] < r["n"]:
                s += f" ({r['n_steady']})"
            cells.append(f"**{s}**" if name in best[key] and len(rows) > 1 else s)
        line = f"| {name} | " + " | ".join(cells) + " |"
        if scen.startswith("fmvss126"):
            line += f" {'pass' if r.get('fmvss126_pass') else 'fail'} |"
        elif scen == "straight":
            line += f" {_fmt(r.get('yaw_drift_deg_s'), 1.0, '{:.3f}')} |"
        lines.append(line)
    return lines


def discriminating_cases(table: Table, vehicles: Sequence[str], suite: Sequence[str]) -> list[str]:
    """The cases where AnalyticFourWS is outside S_c more than 5 % of the time on some vehicle:
    where a controller can differ from it on time outside (the criterion's own threshold)."""
    return [s for s in suite if any(table[(REFERENCE, v, s)]["time_outside"] > 0.05 for v in vehicles)]


def summary_table(results: dict[str, Any], table: Table) -> list[str]:
    """The report's summary: every controller on every vehicle, in one table (markdown lines):
    goal criteria met (agents), spun runs over the suite, whether the FMVSS 126 series passes,
    and the time outside S_c on each discriminating case (:func:`discriminating_cases`) and
    averaged over the suite."""
    vehicles = list(results["vehicles"])
    suite = results["scenarios"]
    cases = discriminating_cases(table, vehicles, suite)
    series = {(s["controller"], s["vehicle"]): s["pass"] for s in results["fmvss126_series"]}
    head = ["controller", "vehicle", "goal criteria met", "spun runs", "FMVSS 126 series"]
    head += [f"outside S_c: {c}" for c in cases] + ["outside S_c: suite mean"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * (len(head) - 2)]
    for c in results["controllers"]:
        name = c["name"]
        for veh in vehicles:
            if (name, veh, suite[0]) not in table:
                continue
            rows = [table[(name, veh, s)] for s in [*suite, "straight"]]
            spun, n = sum(r["n_spun"] for r in rows), sum(r["n"] for r in rows)
            goals = results["goals"].get(name, {}).get(veh)
            met = "{}/{}".format(*criteria_met(goals)) if goals else "-"
            passed = series.get((name, veh))
            cells = [
                f"`{name}`" if c["kind"] == "agent" else name,
                f"{veh} ({results['vehicles'][veh]})",
                met,
                f"{spun}/{n}",
                "-" if passed is None else ("pass" if passed else "**fail**"),
            ]
            cells += [f"{100 * table[(name, veh, s)]['time_outside']:.1f} %" for s in cases]
            cells.append(f"{100 * sum(table[(name, veh, s)]['time_outside'] for s in suite) / len(suite):.1f} %")
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def headroom_section(results: dict[str, Any], table: Table) -> list[str]:
    """Per case where the baseline is outside S_c more than 5 %, vehicle and agent: baseline /
    agent / foresight bound / the share of the headroom the agent takes (the restated
    time-outside criterion's figures)."""
    agents = [c["name"] for c in results["controllers"] if c["kind"] == "agent"]
    bounds = results.get("bounds", {})
    rows = []
    for veh, role in results["vehicles"].items():
        for s in results["scenarios"]:
            b = table[(REFERENCE, veh, s)]["time_outside"]
            if b <= 0.05:
                continue
            bound = bounds.get(veh, {}).get(s)
            for a in agents:
                t = table[(a, veh, s)]["time_outside"]
                lo = 0.0 if bound is None else min(bound, b)
                taken = (b - t) / (b - lo) if b > lo else float("nan")
                limit = time_outside_limit(b, lo, role)
                rows.append(
                    f"| {veh} ({role}) | {s} | `{a}` | {100 * b:.1f} % | {100 * t:.1f} % | "
                    + ("0 (no record)" if bound is None else f"{100 * lo:.1f} %")
                    + f" | {100 * taken:.0f} % (needs {100 * headroom_share(role):.0f} %) | {100 * limit:.1f} % |"
                )
    if not rows:
        return []
    return [
        "## Headroom: the share of the room below the baseline each agent takes",
        "",
        "Where AnalyticFourWS is outside S_c more than 5 % of the time, the time-outside criterion asks an "
        "agent to take at least half (a quarter on an unseen vehicle) of the headroom down to the foresight "
        "bound, the least time outside an open-loop search with foresight of the maneuver reaches within the "
        "yaw criterion (`fourws headroom`, `agents/results/headroom.json`; a case without a record takes 0).",
        "",
        "| vehicle | case | agent | AnalyticFourWS | agent | foresight bound | headroom taken | limit |",
        "|---|---|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
    ]


def write_report(
    out: Path,
    results: dict[str, Any],
    table: Table,
    figures: dict[tuple[str, str], list[str]],
    demo_md: str | None,
    track_md: str | None,
) -> Path:
    """report.md from the results (see the module docstring)."""
    ctrls = [c["name"] for c in results["controllers"]]
    agents = [c["name"] for c in results["controllers"] if c["kind"] == "agent"]
    suite = results["scenarios"]
    n = len(results["seeds"])
    lines = [
        "# fourws-gym benchmark",
        "",
        f"Generated {results['generated']} by `{results['command']}` in {results['wall_clock_s']:.0f} s. "
        f"{n} sensor-noise seeds per maneuver ({results['seeds'][0]}..{results['seeds'][-1]}). Time outside S_c "
        "is a share of each maneuver's full duration (a spun-out run counts the rest as outside) and, with max "
        "abs(beta), a mean over all runs; yaw RMSE, steady-state yaw error (its run count in brackets when "
        "smaller), peak rear force, rear-steer activity and reward are means over the runs that did not spin "
        "out; `spun` counts the runs that did. Best per column in **bold**. Vehicles: "
        + ", ".join(f"`{v}` ({role})" for v, role in results["vehicles"].items())
        + ": the agents were trained on the sedan with plant randomization. Every controller commands the "
        f"front overlay and the rear steer; `{WITH_MZ}` also uses the 4WDEV's yaw moment and "
        "`AnalyticFourWS-v1` is the first release's law (both references, not part of the goals). Schema: "
        "`results.schema.json`; metrics: `fourws_gym/evaluation.py`.",
        "",
        "## Summary",
        "",
        *summary_table(results, table),
        "",
        f"{n} noise seeds per case; agents meet a goal criterion against AnalyticFourWS on each vehicle "
        "(the criteria below). `-`: not an agent / not run. Cases listed: those where AnalyticFourWS is "
        "outside S_c more than 5 % of the time on a vehicle.",
        "",
        "## Goal criteria for the agents",
        "",
    ]
    if not agents:
        lines += ["No agent evaluated (no agents/pretrained/ directory and no --agent).", ""]
    for agent in agents:
        lines += [f"### {agent}", "", "| vehicle | criterion | pass | detail |", "|---|---|---|---|"]
        for veh, role in results["vehicles"].items():
            for crit in results["goals"][agent][veh].values():
                lines.append(
                    f"| {veh} ({role}) | {crit['criterion']} | {_verdict(crit['pass'])} | "
                    f"{crit['detail']} |"
                )
        lines.append("")
        for veh in results["vehicles"]:
            bad = worse_than_reference(agent, veh, table, suite)
            lines.append(
                f"Where {agent} is worse than AnalyticFourWS on the {veh}:"
                if bad
                else f"{agent} is nowhere worse than AnalyticFourWS on the {veh}."
            )
            lines += [f"- {w}" for w in bad]
            lines.append("")
    lines += headroom_section(results, table)
    lines += [
        "## The baseline: AnalyticFourWS against PassiveFWS and the first release",
        "",
        "Goal: no spin-out on any maneuver and seed; never worse than PassiveFWS on time outside S_c "
        "and max abs(beta) (ties within 2 % + 0.5 points / 0.05 deg); less time outside than "
        "AnalyticFourWS-v1 on the friction-drop cases.",
        "",
    ]
    for veh in results["vehicles"]:
        bg = results["baseline_goals"][veh]
        lines += [
            f"**{veh}**: {'met on every case' if bg['pass'] else 'not met'}",
            "",
            "| case | met | detail |",
            "|---|---|---|",
        ]
        lines += [f"| {r['scenario']} | {'yes' if r['pass'] else '**no**'} | {r['detail']} |" for r in bg["rows"]]
        lines.append("")
    lines += [
        "## FMVSS 126 as the standard runs it",
        "",
        "A is measured with the slowly increasing steer test (80 km/h, 13.5 deg/s, the steering-wheel angle at "
        "0.3 g from a linear fit between 0.1 and 0.375 g, both directions, the conventional car); the sine "
        "with dwell runs at 80 km/h with the throttle released at the beginning of steer, at 1.5 A, 2 A, ... "
        "up to max(6.5 A, 270 deg) (at most 300 deg), left and right first; pass: every run laterally stable "
        "(yaw rate 1.00 s / 1.75 s after COS <= 35 % / 20 % of its peak) and every run at 5 A and above "
        "responsive (lateral displacement >= 1.83 m 1.07 s after BOS).",
        "",
        "| vehicle | A measured [deg] | A linear model [deg] | final amplitude [deg] |",
        "|---|---|---|---|",
    ]
    for veh, sis in results["sis"].items():
        lines.append(f"| {veh} | {sis['a_deg']:.1f} | {sis['a_linear_deg']:.1f} | {sis['final_deg']:.0f} |")
    lines += [
        "",
        "| vehicle | controller | pass | failed runs | spun | worst ratio / limit | min displacement [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in results["fmvss126_series"]:
        lines.append(
            f"| {s['vehicle']} | {s['controller']} | {'pass' if s['pass'] else '**fail**'} | "
            f"{s['n_failed']}/{s['n_runs']} | "
            f"{s['n_spun']} | {_fmt(s['worst_ratio_share'], 1.0, '{:.2f}')} | "
            f"{_fmt(s['min_lateral_displacement_m'], 1.0, '{:.2f}')} |"
        )
    lines.append("")
    for veh, role in results["vehicles"].items():
        lines += [f"## {veh} ({role})", ""]
        for scen in [*suite, "straight"]:
            rows = [(c, table[(c, veh, scen)]) for c in ctrls if (c, veh, scen) in table]
            lines += [f"### {scen}", "", *_case_table(rows, scen), ""]
            lines += [f"![{veh} {scen}]({fig})" for fig in figures.get((veh, scen), [])]
            lines.append("")
    if demo_md:
        lines += [demo_md, ""]
    if track_md:
        lines += [track_md, ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
