"""The benchmark report: trained agents and analytic baselines side by side (the main job).

    python -m agents.benchmark                      # shipped agents + baselines, full suite
    python -m agents.benchmark --agent runs/X/best  # add any SB3 model (or an RLlib export)
    python -m agents.benchmark --quick              # one seed, no track section (smoke test)

Evaluates PassiveFWS, AnalyticFourWS and every agent in agents/pretrained/ (plus ``--agent``
paths) on the fixed evaluation suite (fourws_gym.scenarios.EVALUATION_SCENARIOS: the seed 000
case on a dry and a wet road, ISO 7401 step steer, FMVSS 126 sine with dwell at its largest
amplitude, ISO 3888-2 lane change with the preview driver, low-friction sine) and the
straight-road drift check, each with several sensor-noise seeds, on the sedan the agents were
trained on and on the 4WDEV of seed 001 they never saw (front overlay + rear steer for every
controller; AnalyticFourWS with the 4WDEV's yaw moment is added as a reference row). All
episodes of a controller on a vehicle run in one batched vector env.

Writes into ``--out`` (default ``runs/benchmark/``, untracked: running the benchmark never
changes the checkout; ``--out reports/benchmark`` regenerates the committed report on
purpose): ``report.md`` (tables per maneuver, best
marked, figures, goal summary, plain statements where an agent is worse than
AnalyticFourWS), ``results.json`` (schema: ``results.schema.json``, written alongside),
PNG phase portraits and time histories, the seed 000 demonstration and, when available, the
FourWSTrack-v0 section.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fourws_gym.controllers import AnalyticFourWS, PassiveFWS
from fourws_gym.envs.vector_env import FourWSVectorEnv
from fourws_gym.evaluation import episode_metrics, fmvss126_criteria, rollout
from fourws_gym.params import load_vehicle
from fourws_gym.scenarios import EVALUATION_SCENARIOS, make_scenario

PRETRAINED = Path(__file__).resolve().parent / "pretrained"
VEHICLES = {"sedan": "trained", "4wdev": "unseen"}
BASELINES = ("PassiveFWS", "AnalyticFourWS")
REFERENCE = "AnalyticFourWS"
METRICS = (
    # key, header, unit scale, format, better ("min" / "max" / None)
    ("time_outside", "time outside S_c [%]", 100.0, "{:.1f}", "min"),
    ("max_abs_beta_deg", "max abs(beta) [deg]", 1.0, "{:.2f}", "min"),
    ("yaw_rmse", "yaw RMSE [rad/s]", 1.0, "{:.4f}", "min"),
    ("steady_state_yaw_error", "steady-state yaw error [%]", 100.0, "{:+.1f}", "absmin"),
    ("peak_rear_fy", "peak rear F_y [N]", 1.0, "{:.0f}", "min"),
    ("rear_steer_activity", "rear-steer activity [deg/s]", math.degrees(1.0), "{:.2f}", "min"),
    ("spin_out", "spin-out", 1.0, "{}", None),
    ("mean_reward", "mean reward", 1.0, "{:.4f}", "max"),
)

SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "fourws-gym benchmark results",
    "type": "object",
    "required": [
        "schema_version",
        "generated",
        "command",
        "seeds",
        "versions",
        "controllers",
        "vehicles",
        "scenarios",
        "results",
        "goals",
        "wall_clock_s",
    ],
    "properties": {
        "schema_version": {"const": 1},
        "generated": {"type": "string", "description": "UTC time of the run"},
        "command": {"type": "string"},
        "seeds": {"type": "array", "items": {"type": "integer"}, "description": "sensor-noise seeds"},
        "versions": {"type": "object", "additionalProperties": {"type": "string"}},
        "controllers": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["name", "kind"],
                "properties": {
                    "name": {"type": "string"},
                    "kind": {"enum": ["baseline", "agent", "reference"]},
                    "path": {"type": ["string", "null"]},
                },
            },
        },
        "vehicles": {"type": "object", "additionalProperties": {"enum": ["trained", "unseen"]}},
        "scenarios": {"type": "array", "items": {"type": "string"}},
        "results": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["controller", "vehicle", "scenario", "actuators", "metrics", "per_seed", "fmvss126"],
                "properties": {
                    "controller": {"type": "string"},
                    "vehicle": {"type": "string"},
                    "scenario": {"type": "string"},
                    "actuators": {"type": "string"},
                    "metrics": {
                        "type": "object",
                        "description": "mean over the noise seeds (spin_out: any seed)",
                        "required": [
                            "time_outside",
                            "max_abs_beta_deg",
                            "yaw_rmse",
                            "steady_state_yaw_error",
                            "peak_rear_fy",
                            "rear_steer_activity",
                            "spin_out",
                            "mean_reward",
                            "yaw_drift_deg_s",
                            "fmvss126_pass",
                        ],
                        "properties": {
                            "time_outside": {
                                "type": "number",
                                "minimum": 0,
                                "maximum": 1,
                                "description": "share of steps outside S_c",
                            },
                            "max_abs_beta_deg": {"type": "number", "description": "deg"},
                            "yaw_rmse": {"type": "number", "description": "RMS(r - r_ref), rad/s"},
                            "steady_state_yaw_error": {
                                "type": ["number", "null"],
                                "description": "(r - r_ref)/|r_ref| over the last second; "
                                "null without a steady yaw demand",
                            },
                            "peak_rear_fy": {"type": "number", "description": "N"},
                            "rear_steer_activity": {"type": "number", "description": "mean |d delta_r/dt|, rad/s"},
                            "spin_out": {"type": "boolean"},
                            "mean_reward": {"type": "number"},
                            "yaw_drift_deg_s": {"type": "number", "description": "mean |r| over the last half, deg/s"},
                            "fmvss126_pass": {
                                "type": ["boolean", "null"],
                                "description": "all seeds pass; null if not FMVSS 126",
                            },
                        },
                    },
                    "per_seed": {"type": "array", "items": {"type": "object"}},
                    "fmvss126": {"type": ["array", "null"]},
                },
            },
        },
        "goals": {"type": "object", "description": "agent -> vehicle -> criterion -> {pass, detail}"},
        "demo_seed000": {"type": ["object", "null"]},
        "track": {"type": ["object", "null"]},
        "wall_clock_s": {"type": "number"},
    },
}


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for mod in ("fourws_gym", "numpy", "numba", "gymnasium", "stable_baselines3", "torch"):
        try:
            m = __import__(mod)
            out[mod] = str(getattr(m, "__version__", "?"))
        except ImportError:
            out[mod] = "not installed"
    return out


def portable_path(path: Path) -> str:
    """``path`` as written in reports: relative to the working directory when inside it (the
    checkout), else its last two parts; never a machine's absolute path."""
    p = Path(path).resolve()
    try:
        return p.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return Path(*p.parts[-2:]).as_posix()


def discover_agents(extra: Sequence[str], include_shipped: bool) -> dict[str, Path]:
    agents: dict[str, Path] = {}
    if include_shipped and PRETRAINED.exists():
        for d in sorted(PRETRAINED.iterdir()):
            if d.is_dir() and ((d / "model.zip").exists() or any(d.glob("*.pt"))):
                agents[d.name] = d
    for p in extra:
        path = Path(p)
        name = path.name if path.is_dir() else (
            path.parent.name if path.stem in ("policy", "model") else path.parent.name + "/" + path.stem
        )
        agents[name] = path
    return agents


class EvalController:
    """A controller of the benchmark: its policy for a vehicle and the env it runs in (an
    agent's env stack carries its training wrappers and residual base)."""

    def __init__(self, name: str, path: Path | None = None) -> None:
        self.name = name
        self.agent: Any = None
        if name not in ("PassiveFWS",) and not name.startswith("AnalyticFourWS"):
            from agents.policies import load_agent

            assert path is not None
            self.agent = load_agent(path, name=name)

    def policy(self, vehicle: Any, actuators: str) -> Any:
        if self.agent is not None:
            return self.agent.policy
        if self.name == "PassiveFWS":
            return PassiveFWS(vehicle, actuators)
        return AnalyticFourWS(vehicle, actuators)

    def make_env(self, num_envs: int, **env_kwargs: Any) -> Any:
        if self.agent is not None:
            return self.agent.make_env(num_envs, **env_kwargs)
        return FourWSVectorEnv(num_envs, **env_kwargs)


def run_controller(
    ctrl: EvalController,
    vehicle: str,
    actuators: str,
    scenarios: Sequence[str],
    seeds: Sequence[int],
) -> tuple[list[dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
    """All (scenario, seed) episodes of one controller on one vehicle, in one vector env."""
    names = [s for s in scenarios for _ in seeds]
    keys = [int(sd) for _ in scenarios for sd in seeds]
    env = ctrl.make_env(len(names), vehicle=vehicle, scenario=names, actuators=actuators)
    roll = rollout(ctrl.policy(vehicle, actuators), env, seed=keys)
    veh = load_vehicle(vehicle)
    rows = []
    first: dict[str, dict[str, np.ndarray]] = {}
    for scen in scenarios:
        idx = [i for i, n in enumerate(names) if n == scen]
        per_seed = []
        fm = []
        for i in idx:
            ep = roll.episode(i)
            m = episode_metrics(ep, bool(roll.terminated[i]), roll.dt).as_dict()
            per_seed.append({"seed": keys[i], **_clean(m)})
            if scen.startswith("fmvss126"):
                man = make_scenario(scen, veh)
                fm.append(
                    fmvss126_criteria(
                        ep, man.steering.t0, man.steering.freq, man.steering.dwell, bool(roll.terminated[i])
                    )
                )
        first[scen] = roll.episode(idx[0])
        mean = _mean_metrics(per_seed)
        mean["fmvss126_pass"] = all(f["pass"] for f in fm) if fm else None
        rows.append(
            {
                "vehicle": vehicle,
                "scenario": scen,
                "actuators": actuators,
                "metrics": mean,
                "per_seed": per_seed,
                "fmvss126": [_clean(f) for f in fm] if fm else None,
            }
        )
    return rows, first


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _clean(v)
        elif isinstance(v, float | np.floating) and not math.isfinite(float(v)):
            out[k] = None
        elif isinstance(v, np.bool_ | bool):
            out[k] = bool(v)
        elif isinstance(v, np.floating | np.integer):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def _mean_metrics(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    keys = [k for k in per_seed[0] if k != "seed"]
    out: dict[str, Any] = {}
    for k in keys:
        vals = [p[k] for p in per_seed]
        if isinstance(vals[0], bool):
            out[k] = any(vals)
        else:
            nums = [v for v in vals if v is not None]
            out[k] = float(np.mean(nums)) if nums else None
    return out


# ---- goals ---------------------------------------------------------------------------------


def evaluate_goals(
    agent: str,
    vehicle: str,
    role: str,
    table: dict[tuple[str, str, str], dict[str, Any]],
    suite: Sequence[str],
) -> dict[str, dict[str, Any]]:
    """The issue's goal criteria for ``agent`` against AnalyticFourWS on ``vehicle`` (on the
    unseen vehicle every tolerance is 1.5x wider)."""
    f = 1.0 if role == "trained" else 1.5

    def m(ctrl: str, scen: str) -> dict[str, Any]:
        return table[(ctrl, vehicle, scen)]

    out: dict[str, dict[str, Any]] = {}
    fails = []
    for s in suite:
        a, b = m(agent, s)["time_outside"], m(REFERENCE, s)["time_outside"]
        limit = (0.5 * f) * b if b > 0.05 else f * b
        if a > limit + 1e-12:
            fails.append(f"{s}: {100 * a:.1f} % vs limit {100 * limit:.1f} % (AnalyticFourWS {100 * b:.1f} %)")
    out["time_outside"] = {
        "pass": not fails,
        "criterion": f"<= {0.5 * f:g} x AnalyticFourWS where it exceeds 5 %, never above {f:g} x it",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    spins = [s for s in [*suite, "straight"] if m(agent, s)["spin_out"]]
    out["no_spin_out"] = {
        "pass": not spins,
        "criterion": "no spin-out on any maneuver or seed",
        "detail": ", ".join(spins) or "none",
    }
    fails = []
    for s in suite:
        a, b = m(agent, s)["yaw_rmse"], m(REFERENCE, s)["yaw_rmse"]
        if a > 1.1 * f * b:
            fails.append(f"{s}: {a:.4f} vs {1.1 * f * b:.4f}")
    out["yaw_tracking"] = {
        "pass": not fails,
        "criterion": f"yaw RMSE <= {1.1 * f:.2f} x AnalyticFourWS",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    sse = m(agent, "iso7401_step")["steady_state_yaw_error"] if "iso7401_step" in suite else None
    ok = sse is not None and abs(sse) <= 0.10 * f
    out["steady_state_yaw"] = {
        "pass": bool(ok),
        "criterion": f"steady-state yaw rate within {10 * f:g} % of r_ref (ISO 7401, linear range)",
        "detail": "n/a" if sse is None else f"{100 * sse:+.1f} %",
    }
    fails = []
    for s in suite:
        a, b = m(agent, s)["max_abs_beta_deg"], m(REFERENCE, s)["max_abs_beta_deg"]
        if a > b + 1.0 * f:
            fails.append(f"{s}: {a:.2f} vs {b + f:.2f} deg")
    out["max_sideslip"] = {
        "pass": not fails,
        "criterion": f"max abs(beta) <= AnalyticFourWS + {f:g} deg",
        "detail": "; ".join(fails) or "met on every maneuver",
    }
    drift = m(agent, "straight")["yaw_drift_deg_s"]
    out["straight_drift"] = {
        "pass": drift < 0.2 * f,
        "criterion": f"yaw drift < {0.2 * f:g} deg/s on a straight road",
        "detail": f"{drift:.3f} deg/s",
    }
    return out


# ---- report --------------------------------------------------------------------------------


def _fmt(key: str, v: Any, scale: float, fmt: str) -> str:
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


def worse_than_reference(
    agent: str, vehicle: str, table: dict[tuple[str, str, str], dict[str, Any]], suite: Sequence[str]
) -> list[str]:
    """Plain statements of every maneuver and metric where ``agent`` is worse than
    AnalyticFourWS."""
    out = []
    for s in [*suite, "straight"]:
        a, b = table[(agent, vehicle, s)], table[(REFERENCE, vehicle, s)]
        bits = []
        for key, header, scale, fmt, better in METRICS:
            if better is None or a.get(key) is None or b.get(key) is None:
                continue
            av, bv = a[key], b[key]
            worse = (
                (better == "min" and av > bv * 1.02 + 1e-9)
                or (better == "max" and av < bv - 1e-4)
                or (better == "absmin" and abs(av) > abs(bv) * 1.02 + 1e-9)
            )
            if worse:
                bits.append(f"{header} {_fmt(key, av, scale, fmt)} vs {_fmt(key, bv, scale, fmt)}")
        if a["spin_out"] and not b["spin_out"]:
            bits.append("spins out where AnalyticFourWS does not")
        if bits:
            out.append(f"{s}: " + "; ".join(bits))
    return out


def write_report(
    out: Path,
    results: dict[str, Any],
    table: dict[tuple[str, str, str], dict[str, Any]],
    figures: dict[tuple[str, str], list[str]],
    demo_md: str | None,
    track_md: str | None,
) -> Path:
    ctrls = [c["name"] for c in results["controllers"]]
    agents = [c["name"] for c in results["controllers"] if c["kind"] == "agent"]
    suite = results["scenarios"]
    lines = [
        "# fourws-gym benchmark",
        "",
        f"Generated {results['generated']} by `{results['command']}` in {results['wall_clock_s']:.0f} s. "
        f"Sensor-noise seeds {results['seeds']}; every number is the mean over the seeds (spin-out: any seed). "
        "Best per column in **bold**. Vehicles: `sedan` (the agents' training vehicle, with plant "
        "randomization) and `4wdev` (seed 001's EV, never seen in training). Every controller "
        "commands the front overlay and the rear steer; `AnalyticFourWS+Mz` also uses the 4WDEV's "
        "yaw moment (a reference, not part of the goal comparison). The metrics and the "
        "`results.json` schema are documented in `results.schema.json` and "
        "`fourws_gym/evaluation.py`.",
        "",
        "## Summary: goal criteria for the agents",
        "",
    ]
    if not agents:
        lines += ["No agent evaluated (no agents/pretrained/ directory and no --agent).", ""]
    for agent in agents:
        lines += [f"### {agent}", "", "| vehicle | criterion | pass | detail |", "|---|---|---|---|"]
        for veh, role in results["vehicles"].items():
            for crit in results["goals"][agent][veh].values():
                lines.append(
                    f"| {veh} ({role}) | {crit['criterion']} | {'yes' if crit['pass'] else '**no**'} | "
                    f"{crit['detail']} |"
                )
        lines.append("")
        for veh in results["vehicles"]:
            worse = worse_than_reference(agent, veh, table, suite)
            if worse:
                lines.append(f"Where {agent} is worse than AnalyticFourWS on the {veh}:")
                lines += [f"- {w}" for w in worse]
            else:
                lines.append(f"{agent} is nowhere worse than AnalyticFourWS on the {veh}.")
            lines.append("")
    for veh, role in results["vehicles"].items():
        lines += [f"## {veh} ({role})", ""]
        for scen in [*suite, "straight"]:
            rows = [(c, table[(c, veh, scen)]) for c in ctrls if (c, veh, scen) in table]
            lines += [f"### {scen}", ""]
            head = "| controller | " + " | ".join(h for _, h, *_ in METRICS)
            if scen.startswith("fmvss126"):
                head += " | FMVSS 126 |"
            else:
                head += " |"
            if scen == "straight":
                head = head[:-1] + "| yaw drift [deg/s] |"
            lines += [head, "|" + "---|" * (head.count("|") - 1)]
            best = {key: _best(rows, key, better) for key, _, _, _, better in METRICS}
            for name, r in rows:
                cells = []
                for key, _, scale, fmt, _ in METRICS:
                    s = _fmt(key, r.get(key), scale, fmt)
                    cells.append(f"**{s}**" if name in best[key] and len(rows) > 1 else s)
                line = f"| {name} | " + " | ".join(cells)
                if scen.startswith("fmvss126"):
                    line += f" | {'pass' if r.get('fmvss126_pass') else 'fail'} |"
                elif scen == "straight":
                    line += f" | {r['yaw_drift_deg_s']:.3f} |"
                else:
                    line += " |"
                lines.append(line)
            lines.append("")
            for fig in figures.get((veh, scen), []):
                lines.append(f"![{veh} {scen}]({fig})")
            lines.append("")
    if demo_md:
        lines += [demo_md.replace("## Seed 000", "## Seed 000", 1), ""]
    if track_md:
        lines += [track_md, ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", action="append", default=[], help="SB3 model dir/zip or RLlib export (.pt); repeatable")
    ap.add_argument("--no-shipped", action="store_true", help="skip agents/pretrained/")
    ap.add_argument(
        "--out", type=Path, default=Path("runs/benchmark"),
        help="output directory (default runs/benchmark, untracked; reports/benchmark is the committed report)",
    )
    ap.add_argument("--seeds", type=int, default=3, help="sensor-noise seeds per maneuver")
    ap.add_argument("--scenarios", nargs="+", default=list(EVALUATION_SCENARIOS))
    ap.add_argument("--vehicles", nargs="+", default=list(VEHICLES), choices=list(VEHICLES))
    ap.add_argument("--no-track", action="store_true", help="skip the FourWSTrack-v0 section")
    ap.add_argument("--no-demo", action="store_true", help="skip the seed 000 demonstration")
    ap.add_argument("--quick", action="store_true", help="one seed, no track/demo, no figures")
    args = ap.parse_args(argv)
    from tqdm import tqdm

    from agents.plots import phase_portrait, time_histories

    t0 = time.time()
    if args.quick:
        args.seeds, args.no_track, args.no_demo = 1, True, True
    seeds = list(range(args.seeds))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        agents = discover_agents(args.agent, not args.no_shipped)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scenarios = [s for s in args.scenarios if s != "straight"]
    all_scen = [*scenarios, "straight"]
    controllers = [{"name": n, "kind": "baseline", "path": None} for n in BASELINES]
    controllers += [{"name": n, "kind": "agent", "path": portable_path(p)} for n, p in agents.items()]
    tasks: list[tuple[str, str, str, Path | None]] = []
    for veh in args.vehicles:
        for c in controllers:
            tasks.append((c["name"], veh, "front_rear", agents.get(c["name"])))
        if load_vehicle(veh).has_yaw_moment:
            tasks.append(("AnalyticFourWS+Mz", veh, "front_rear_yaw", None))
    if any(t[0] == "AnalyticFourWS+Mz" for t in tasks):
        controllers.append({"name": "AnalyticFourWS+Mz", "kind": "reference", "path": None})
    rows: list[dict[str, Any]] = []
    table: dict[tuple[str, str, str], dict[str, Any]] = {}
    episodes: dict[tuple[str, str], dict[str, dict[str, np.ndarray]]] = {}
    ctrls: dict[str, EvalController] = {}
    for name, veh, act, path in tqdm(tasks, desc="benchmark", unit="controller x vehicle"):
        if name not in ctrls:
            try:
                ctrls[name] = EvalController(name, path)
            except (ValueError, OSError) as exc:
                print(f"error: cannot load agent {name} from {path}: {exc}", file=sys.stderr)
                return 2
        res, first = run_controller(ctrls[name], veh, act, all_scen, seeds)
        for r in res:
            rows.append({"controller": name, **r})
            table[(name, veh, r["scenario"])] = r["metrics"]
            episodes.setdefault((veh, r["scenario"]), {})[name] = first[r["scenario"]]
    figures: dict[tuple[str, str], list[str]] = {}
    if not args.quick:
        fig_dir = out / "figures"
        fig_dir.mkdir(exist_ok=True)
        for (veh, scen), eps in tqdm(episodes.items(), desc="figures", unit="maneuver"):
            vehicle = load_vehicle(veh)
            p1 = phase_portrait(
                fig_dir / f"phase_{veh}_{scen}.png",
                eps,
                vehicle,
                f"{veh}, {scen} (noise seed {seeds[0]}; S_c at the AnalyticFourWS end state)",
                envelope_from=REFERENCE,
            )
            p2 = time_histories(fig_dir / f"history_{veh}_{scen}.png", eps, f"{veh}, {scen}")
            figures[(veh, scen)] = [f"figures/{p1.name}", f"figures/{p2.name}"]
    goals = {a: {veh: evaluate_goals(a, veh, VEHICLES[veh], table, scenarios) for veh in args.vehicles} for a in agents}
    demo = demo_md = None
    if not args.no_demo:
        from agents.demo_seed000 import markdown, run_demo

        demo = run_demo(out / "seed000")
        demo_md = markdown(demo, fig_prefix="seed000/")
    track = track_md = None
    if not args.no_track:
        if importlib.util.find_spec("agents.track_benchmark") is not None:
            from agents.track_benchmark import run_track_benchmark

            track = run_track_benchmark(out / "track")
            md = out / "track" / "track.md"
            track_md = md.read_text().replace("](", "](track/") if md.exists() else None
        else:
            track_md = "## FourWSTrack-v0\n\nagents/track_benchmark.py is not available in this checkout."
    results = {
        "schema_version": 1,
        "generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "command": "python -m agents.benchmark " + " ".join(argv if argv is not None else sys.argv[1:]),
        "seeds": seeds,
        "versions": _versions(),
        "controllers": controllers,
        "vehicles": {v: VEHICLES[v] for v in args.vehicles},
        "scenarios": scenarios,
        "results": rows,
        "goals": goals,
        "demo_seed000": demo,
        "track": _clean(track) if isinstance(track, dict) else None,
        "wall_clock_s": round(time.time() - t0, 1),
    }
    (out / "results.schema.json").write_text(json.dumps(SCHEMA, indent=1))
    (out / "results.json").write_text(json.dumps(results, indent=1, default=_json_default))
    report = write_report(out, results, table, figures, demo_md, track_md)
    print(f"wrote {report} and {out / 'results.json'} in {time.time() - t0:.0f} s")
    for a, per_veh in goals.items():
        for veh, crits in per_veh.items():
            met = sum(c["pass"] for c in crits.values())
            print(f"  {a} on {veh}: {met}/{len(crits)} goal criteria met")
    return 0


def _json_default(o: Any) -> Any:
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.floating | np.integer):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"not JSON serializable: {type(o)}")


if __name__ == "__main__":
    sys.exit(main())
