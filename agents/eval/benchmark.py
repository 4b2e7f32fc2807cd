"""The benchmark report: trained agents and analytic baselines side by side (the main job).

    fourws benchmark                               # shipped agents + baselines
    fourws benchmark --agent runs/X/best           # add any trained agent (SB3, ES, RLlib export)
    fourws benchmark --vehicle my_car.yaml --scenario my_maneuver.csv   # your car, maneuver
    fourws benchmark --out reports/benchmark       # regenerate the committed report
    fourws benchmark --quick                       # one seed, no figures/track/demo

Evaluates PassiveFWS, AnalyticFourWS (and, as references, the first release's
AnalyticFourWS-v1 and, with a yaw-moment actuator, AnalyticFourWS+Mz) and every agent in
agents/pretrained/ (plus ``--agent`` paths, each through the env stack it was trained on) on
the evaluation suite (:data:`fourws_gym.scenarios.EVALUATION_SCENARIOS`: seed 000's case on a
dry and a wet road, ISO 7401 step steer, FMVSS 126 sine with dwell at its final amplitude,
the NHTSA fishhook at 56 and 80 km/h, ISO 3888-2 lane change, a low-friction sine, two
friction drops, a slalom near the grip limit; the straight-road drift check) with 10 sensor-
noise seeds each, and the whole FMVSS 126 series (A from the slowly increasing steer test), on
the sedan the agents were trained on and the 4WDEV of seed 001 they never saw (or the
``--vehicle`` list: preset names or YAML files; ``--scenario``: named scenarios or maneuver
files, CSV or YAML, replacing the suite). All episodes of a controller on a vehicle run in one
batched vector env.

Writes into ``--out`` (default ``runs/benchmark/``, untracked: running the benchmark never
changes the checkout; ``--out reports/benchmark`` regenerates the committed report on
purpose): ``report.md`` (goal summaries, the baseline check, FMVSS 126, tables per maneuver
with the best marked, figures), ``results.json`` (schema: ``results.schema.json``, written
alongside; paths relative to the working directory), PNG phase portraits and time
histories, the seed 000 demonstration and the FourWSTrack-v0 section.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import add_agent, add_out, add_seeds, add_vehicle, parser, run_main
from agents.common.rundir import versions
from agents.eval.report import (
    PASSIVE,
    REFERENCE,
    V1,
    WITH_MZ,
    baseline_goals,
    criteria_met,
    evaluate_goals,
    read_bounds,
    write_report,
)
from agents.loading import PRETRAINED
from fourws_gym import maneuvers as M
from fourws_gym.controllers import AnalyticFourWS, AnalyticGains, PassiveFWS
from fourws_gym.envs.vector_env import FourWSVectorEnv
from fourws_gym.evaluation import evaluate, evaluate_fmvss126_series
from fourws_gym.params import VehicleParams, available_vehicles, load_vehicle
from fourws_gym.scenarios import (
    EVALUATION_SCENARIOS,
    FRICTION_DROP_SCENARIOS,
    fmvss126_amplitude_deg,
    load_maneuver,
    slowly_increasing_steer,
)

TRAINED_VEHICLE = "sedan"
DEFAULT_VEHICLES = ("sedan", "4wdev")
BASELINES = (PASSIVE, REFERENCE)

_METRIC_PROPS = {
    "time_outside": {
        "type": "number",
        "minimum": 0,
        "maximum": 1,
        "description": "share of the full maneuver outside S_c (spun runs: rest counted outside), mean",
    },
    "max_abs_beta_deg": {"type": "number", "description": "deg, mean over all runs"},
    "yaw_rmse": {"type": ["number", "null"], "description": "RMS(r - r_ref) rad/s, runs that did not spin"},
    "steady_state_yaw_error": {
        "type": ["number", "null"],
        "description": "(r - r_ref)/|r_ref| over the last second; n_steady runs",
    },
    "peak_rear_fy": {"type": ["number", "null"], "description": "N"},
    "rear_steer_activity": {"type": ["number", "null"], "description": "mean |d delta_r/dt|, rad/s"},
    "mean_reward": {"type": ["number", "null"]},
    "yaw_drift_deg_s": {"type": ["number", "null"], "description": "mean |r| over the last half, deg/s"},
    "n": {"type": "integer"},
    "n_spun": {"type": "integer"},
    "n_steady": {"type": "integer"},
    "spin_out": {"type": "boolean", "description": "any run spun out"},
    "fmvss126_pass": {"type": ["boolean", "null"], "description": "all seeds pass; null if not FMVSS 126"},
}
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
        "baseline_goals",
        "sis",
        "fmvss126_series",
        "wall_clock_s",
    ],
    "properties": {
        "schema_version": {"const": 2},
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
                    "metrics": {"type": "object", "required": list(_METRIC_PROPS), "properties": _METRIC_PROPS},
                    "per_seed": {"type": "array", "items": {"type": "object"}},
                    "fmvss126": {"type": ["array", "null"]},
                },
            },
        },
        "goals": {"type": "object", "description": "agent -> vehicle -> criterion -> {pass, detail}"},
        "bounds": {"type": "object", "description": "vehicle -> case -> foresight bound of the time outside S_c"},
        "baseline_goals": {"type": "object", "description": "vehicle -> {pass, rows}"},
        "sis": {"type": "object", "description": "vehicle -> measured A (FMVSS 126) and the linear one"},
        "fmvss126_series": {"type": "array", "description": "the whole series per controller and vehicle"},
        "demo_seed000": {"type": ["object", "null"]},
        "track": {"type": ["object", "null"]},
        "wall_clock_s": {"type": "number"},
    },
}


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
            if d.is_dir() and ((d / "model.zip").exists() or (d / "policy.npz").exists() or any(d.glob("*.pt"))):
                agents[d.name] = d
    for p in extra:
        path = Path(p)
        name = (
            path.name
            if path.is_dir()
            else (path.parent.name if path.stem in ("policy", "model") else path.parent.name + "/" + path.stem)
        )
        agents[name] = path
    return agents


class EvalController:
    """A controller of the benchmark: its policy for a vehicle and the env it runs in (an
    agent's env stack carries its training wrappers and residual base)."""

    def __init__(self, name: str, path: Path | None = None) -> None:
        self.name = name
        self.agent: Any = None
        if name not in (PASSIVE, REFERENCE, V1, WITH_MZ):
            from agents.loading import load_agent

            assert path is not None
            self.agent = load_agent(path, name=name)

    def policy(self, vehicle: Any, actuators: str) -> Any:
        if self.agent is not None:
            return self.agent.policy
        if self.name == PASSIVE:
            return PassiveFWS(vehicle, actuators)
        if self.name == V1:
            return AnalyticFourWS(vehicle, actuators, AnalyticGains.v1())
        return AnalyticFourWS(vehicle, actuators)

    def make_env(self, num_envs: int, **env_kwargs: Any) -> Any:
        if self.agent is not None:
            return self.agent.make_env(num_envs, **env_kwargs)
        return FourWSVectorEnv(num_envs, **env_kwargs)


def _clean(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _clean(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_clean(v) for v in d]
    if isinstance(d, float | np.floating) and not math.isfinite(float(d)):
        return None
    if isinstance(d, np.bool_ | bool):
        return bool(d)
    if isinstance(d, np.floating | np.integer):
        return d.item()
    return d


def resolve_vehicles(specs: Sequence[str]) -> dict[str, tuple[VehicleParams, str]]:
    """label -> (vehicle, role) for preset names and YAML paths (label: the preset name, or the
    file's stem); the agents' training vehicle is "trained", every other "unseen"."""
    out: dict[str, tuple[VehicleParams, str]] = {}
    for s in specs:
        label = s if s in available_vehicles() else Path(s).stem
        if label in out:
            raise ValueError(f"--vehicle {s!r}: a vehicle labelled {label!r} is already in the list")
        out[label] = (load_vehicle(s), "trained" if label == TRAINED_VEHICLE else "unseen")
    return out


def resolve_scenarios(specs: Sequence[str]) -> list[str | M.Maneuver]:
    """Named scenarios and maneuver files (CSV/YAML), in order."""
    out: list[str | M.Maneuver] = []
    for s in specs:
        if Path(s).suffix.lower() in (".csv", ".yaml", ".yml"):
            out.append(load_maneuver(s))
        else:
            out.append(s)
    return out


def _label(s: str | M.Maneuver) -> str:
    return s if isinstance(s, str) else s.name


def run_all(
    controllers: list[dict[str, Any]],
    agents: dict[str, Path],
    vehicles: dict[str, tuple[VehicleParams, str]],
    scenarios: list[str | M.Maneuver],
    seeds: list[int],
    series: bool,
    progress: Any = None,
) -> tuple[
    list[dict[str, Any]],
    dict[tuple[str, str, str], dict[str, Any]],
    dict[tuple[str, str], Any],
    dict[tuple[str, str], Any],
]:
    """Every controller on every vehicle: (result rows, table, first episodes, FMVSS series)."""
    rows: list[dict[str, Any]] = []
    table: dict[tuple[str, str, str], dict[str, Any]] = {}
    episodes: dict[tuple[str, str], dict[str, dict[str, np.ndarray]]] = {}
    series_res: dict[tuple[str, str], Any] = {}
    ctrls: dict[str, EvalController] = {}
    tasks = []
    for label, (veh, _) in vehicles.items():
        for c in controllers:
            act = "front_rear_yaw" if c["name"] == WITH_MZ else "front_rear"
            if act == "front_rear_yaw" and not veh.has_yaw_moment:
                continue
            tasks.append((c["name"], label, veh, act))
    for name, label, veh, act in tasks:
        if name not in ctrls:
            ctrls[name] = EvalController(name, agents.get(name))
        ctrl = ctrls[name]
        res = evaluate(ctrl.policy(veh, act), veh, [*scenarios, "straight"], act, seeds, make_env=ctrl.make_env)
        for scen, r in res.items():
            rows.append(
                {
                    "controller": name,
                    "vehicle": label,
                    "scenario": scen,
                    "actuators": act,
                    "metrics": _clean(r.metrics),
                    "per_seed": [{"seed": s, **_clean(m.as_dict())} for s, m in zip(r.seeds, r.per_seed)],
                    "fmvss126": _clean(r.fmvss126),
                }
            )
            table[(name, label, scen)] = _clean(r.metrics)
            episodes.setdefault((label, scen), {})[name] = r.first
        if series:
            series_res[(name, label)] = _clean(
                evaluate_fmvss126_series(ctrl.policy(veh, act), veh, act, seeds[:1], make_env=ctrl.make_env)
            )
        if progress is not None:
            progress.update(1)
    return rows, table, episodes, series_res


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_agent(p, "a trained agent (SB3 dir/zip, ES dir, RLlib .pt) besides the shipped ones")
    p.add_argument("--no-shipped", action="store_true", help="skip agents/pretrained/")
    add_out(p, "runs/benchmark", "output folder (reports/benchmark is the committed report)")
    add_seeds(p, "10", "sensor-noise seeds per maneuver")
    p.add_argument("--scenario", action="append", default=[], metavar="NAME|FILE",
                   help="a named scenario or a maneuver file (CSV/YAML); repeatable; replaces the suite")
    add_vehicle(p, DEFAULT_VEHICLES)
    p.add_argument("--no-series", action="store_true", help="skip the whole FMVSS 126 series")
    p.add_argument("--no-track", action="store_true", help="skip the FourWSTrack-v0 section")
    p.add_argument("--no-demo", action="store_true", help="skip the seed 000 demonstration")
    p.add_argument("--no-figures", action="store_true", help="no PNG figures")
    p.add_argument("--quick", action="store_true", help="one seed, no series, track, demo or figures")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws benchmark") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


def run(args: argparse.Namespace, command: str) -> int:
    from tqdm import tqdm

    t0 = time.time()
    if args.quick:
        args.seeds, args.no_track, args.no_demo, args.no_figures, args.no_series = [0], True, True, True, True
    seeds = list(args.seeds)
    out: Path = args.out
    agents = discover_agents([str(a) for a in args.agent], not args.no_shipped)
    vehicles = resolve_vehicles(args.vehicle or DEFAULT_VEHICLES)
    scenarios = resolve_scenarios(args.scenario or [s for s in EVALUATION_SCENARIOS])
    scenarios = [s for s in scenarios if s != "straight"]
    labels = [_label(s) for s in scenarios]
    if len(set(labels)) != len(labels):
        raise ValueError(f"scenario names must be unique, got {labels}")
    out.mkdir(parents=True, exist_ok=True)
    controllers = [{"name": n, "kind": "baseline", "path": None} for n in BASELINES]
    controllers += [{"name": n, "kind": "agent", "path": portable_path(p)} for n, p in agents.items()]
    controllers.append({"name": V1, "kind": "reference", "path": None})
    if any(v.has_yaw_moment for v, _ in vehicles.values()):
        controllers.append({"name": WITH_MZ, "kind": "reference", "path": None})
    n_tasks = sum(
        1 for c in controllers for v, _ in vehicles.values() if c["name"] != WITH_MZ or v.has_yaw_moment
    )
    bar = tqdm(total=n_tasks, desc="benchmark", unit="controller x vehicle")
    try:
        rows, table, episodes, series = run_all(
            controllers, agents, vehicles, scenarios, seeds, not args.no_series, bar
        )
    finally:
        bar.close()
    roles = {label: role for label, (_, role) in vehicles.items()}
    figures = {} if args.no_figures else _figures(out, episodes, vehicles, seeds)
    agent_names = list(agents)
    bounds = read_bounds()
    goals = {
        a: {veh: evaluate_goals(a, veh, roles[veh], table, labels, bounds.get(veh, {})) for veh in vehicles}
        for a in agent_names
    }
    drops = [s for s in labels if s in FRICTION_DROP_SCENARIOS]
    bgoals = {veh: baseline_goals(veh, table, labels, drops) for veh in vehicles}
    sis: dict[str, dict[str, Any]] = {}
    for label, (veh, _) in vehicles.items():
        try:
            r = slowly_increasing_steer(veh)
            sis[label] = {"a_deg": r.a_deg, "a_linear_deg": r.a_linear_deg, "final_deg": fmvss126_amplitude_deg(veh)}
        except ValueError as exc:
            sis[label] = {"a_deg": math.nan, "a_linear_deg": math.nan, "final_deg": math.nan, "error": str(exc)}
    demo = demo_md = track = track_md = None
    if not args.no_demo:
        from agents.eval.demo import markdown, run_demo

        demo = run_demo(out / "seed000")
        demo_md = markdown(demo, fig_prefix="seed000/")
    if not args.no_track:
        if importlib.util.find_spec("agents.eval.track_benchmark") is not None:
            from agents.eval.track_benchmark import run_track_benchmark

            track = run_track_benchmark(out / "track")
            md = out / "track" / "track.md"
            track_md = md.read_text().replace("](", "](track/") if md.exists() else None
    results = {
        "schema_version": 2,
        "generated": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "command": command,
        "seeds": seeds,
        "versions": versions(),
        "controllers": controllers,
        "vehicles": roles,
        "scenarios": labels,
        "results": rows,
        "goals": goals,
        "bounds": {veh: {sc: b for sc, b in bounds.get(veh, {}).items() if sc in labels} for veh in vehicles},
        "baseline_goals": bgoals,
        "sis": _clean(sis),
        "fmvss126_series": [
            {"controller": c, "vehicle": v, **{k: s[k] for k in s if k != "runs"}, "runs": s["runs"]}
            for (c, v), s in series.items()
        ],
        "demo_seed000": demo,
        "track": _clean(track) if isinstance(track, dict) else None,
        "wall_clock_s": round(time.time() - t0, 1),
    }
    (out / "results.schema.json").write_text(json.dumps(SCHEMA, indent=1))
    (out / "results.json").write_text(json.dumps(_clean(results), indent=1, default=_json_default))
    report = write_report(out, results, table, figures, demo_md, track_md)
    print(f"wrote {report} and {out / 'results.json'} in {time.time() - t0:.0f} s")
    for vname, bg in bgoals.items():
        print(
            f"  AnalyticFourWS on {vname}: baseline goals {'met' if bg['pass'] else 'not met'} "
            f"({sum(r['pass'] for r in bg['rows'])}/{len(bg['rows'])} cases)"
        )
    for a, per_veh in goals.items():
        for vname, crits in per_veh.items():
            met, judged = criteria_met(crits)
            print(f"  {a} on {vname}: {met}/{judged} goal criteria met")
    return 0


def _figures(
    out: Path,
    episodes: dict[tuple[str, str], dict[str, dict[str, np.ndarray]]],
    vehicles: dict[str, tuple[VehicleParams, str]],
    seeds: list[int],
) -> dict[tuple[str, str], list[str]]:
    from agents.eval.plots import phase_portrait, time_histories

    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    figures: dict[tuple[str, str], list[str]] = {}
    for (label, scen), eps in episodes.items():
        eps = {k: v for k, v in eps.items() if k != V1}
        vehicle = vehicles[label][0]
        fname = scen.replace(" ", "_").replace("/", "_")
        p1 = phase_portrait(
            fig_dir / f"phase_{label}_{fname}.png",
            eps,
            vehicle,
            f"{label}, {scen} (noise seed {seeds[0]}; S_c at the AnalyticFourWS end state)",
            envelope_from=REFERENCE,
        )
        p2 = time_histories(fig_dir / f"history_{label}_{fname}.png", eps, f"{label}, {scen}")
        figures[(label, scen)] = [f"figures/{p1.name}", f"figures/{p2.name}"]
    return figures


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
    sys.exit(main(prog="python -m agents.eval.benchmark"))
