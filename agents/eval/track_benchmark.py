"""Benchmark of FourWSTrack-v0: the analytic path followers (and any SB3 agent) on the track.

    fourws track-benchmark                       # -> runs/benchmark/track/
    fourws track-benchmark --agent runs/ppo_track/model.zip --algo ppo
    fourws track-benchmark --out /tmp/track --seeds 3

Controllers: ``preview_4ws`` (:class:`fourws_gym.controllers.track.TrackFollower`: preview
front steer plus AnalyticFourWS's rear-steer law) and ``preview_fws`` (the
same front steer, rear wheels straight), plus the agents given. Scenarios (FourWSTrack-v0's
defaults unless noted): ``racetrack`` (one lap at 12 m/s), ``racetrack_limit`` (one lap at
12.6 m/s, where the steady cornering reaches 0.93 g on the 17.5 m bends) and ``lane_change``
(one lane change over 40 m at 25 m/s). Each controller drives every scenario once per seed
(the seed sets the random start and the sensor noise).

Metrics per controller and scenario, over the seeds: lap / segment time [s] (mean over the
finished runs; ``nan`` if none finished), max |lateral error| [m] (worst run), RMS lateral
error [m] (mean), time outside S_c (share of the simulated time, mean), max |beta| [deg]
(worst run), whether any run left the road or spun out. Writes ``track.md`` (a markdown
section for the benchmark report), ``track.png`` and ``track.json`` into the output folder.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import fourws_gym  # noqa: F401  (registers FourWSTrack-v0)
from agents.common.cli import add_agent, add_out, add_seeds, parser, run_main
from fourws_gym.controllers.track import TrackFollower
from fourws_gym.envs.track import FourWSTrackEnv

__all__ = ["SCENARIOS", "run_track_benchmark"]

DEFAULT_OUT = Path("runs/benchmark/track")
SCENARIOS: dict[str, dict[str, Any]] = {
    "racetrack": {"scenario": "racetrack"},
    "racetrack_limit": {"scenario": "racetrack", "target_speed": 12.6},
    "lane_change": {"scenario": "lane_change"},
}
DEFAULT_SEEDS = (0, 1, 2)


def _baselines(env: gym.Env) -> dict[str, Any]:
    return {
        "preview_4ws": TrackFollower.from_env(env, rear=True),
        "preview_fws": TrackFollower.from_env(env, rear=False),
    }


def _episode(env: gym.Env, policy: Any, seed: int) -> dict[str, Any]:
    """One episode; the per-step traces and the summary."""
    obs, info = env.reset(seed=seed)
    keys = ("t", "x", "y", "progress", "lateral_error", "beta", "cost", "delta_f", "delta_r")
    trace: dict[str, list[float]] = {k: [float(info[k])] for k in keys}
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        for k in keys:
            trace[k].append(float(info[k]))
    arr = {k: np.asarray(v) for k, v in trace.items()}
    ey = arr["lateral_error"][1:]
    dt = np.diff(arr["t"])
    return {
        "trace": arr,
        "time": float(info["t"]) if info["is_success"] else math.nan,
        "finished": bool(info["is_success"]),
        "max_lateral_error": float(np.max(np.abs(ey))),
        "rms_lateral_error": float(np.sqrt(np.mean(ey**2))),
        "time_outside": float(np.sum(arr["cost"][1:] * dt) / max(float(np.sum(dt)), 1e-9)),
        "max_beta_deg": float(np.degrees(np.max(np.abs(arr["beta"])))),
        "off_road": bool(info["off_road"]),
        "spun_out": bool(info["spun_out"]),
    }


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    times = [r["time"] for r in runs if r["finished"]]
    return {
        "time": float(np.mean(times)) if times else math.nan,
        "finished": f"{len(times)}/{len(runs)}",
        "max_lateral_error": max(r["max_lateral_error"] for r in runs),
        "rms_lateral_error": float(np.mean([r["rms_lateral_error"] for r in runs])),
        "time_outside": float(np.mean([r["time_outside"] for r in runs])),
        "max_beta_deg": max(r["max_beta_deg"] for r in runs),
        "off_road": any(r["off_road"] for r in runs),
        "spun_out": any(r["spun_out"] for r in runs),
    }


def run_track_benchmark(
    out_dir: Path, agents: dict[str, object] | None = None, seeds: Sequence[int] = DEFAULT_SEEDS
) -> dict:
    """Run the baselines (and ``agents``) on the track scenarios; write the report files.

    :param out_dir: output folder (created)
    :param agents: extra controllers by name, each with the SB3 ``predict`` interface and
        trained for FourWSTrack-v0's default observation and action configuration
    :param seeds: reset seeds, one episode each
    :return: ``{controller: {scenario: metrics}}`` with the metrics of the module docstring
        (``time`` [s], ``max_lateral_error`` [m], ``rms_lateral_error`` [m],
        ``time_outside`` [-], ``max_beta_deg``, ``off_road``, ``spun_out``, ``finished``)
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict[str, dict[str, Any]] = {}
    traces: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    routes: dict[str, np.ndarray] = {}
    for scen, cfg in SCENARIOS.items():
        env = gym.make("FourWSTrack-v0", config=cfg)
        env.reset(seed=0)
        controllers: dict[str, Any] = {**_baselines(env), **(agents or {})}
        u = env.unwrapped
        assert isinstance(u, FourWSTrackEnv)
        routes[scen] = u.route.points.copy()
        for name, ctrl in controllers.items():
            runs = [_episode(env, ctrl, s) for s in seeds]
            results.setdefault(name, {})[scen] = _summary(runs)
            traces[(name, scen)] = runs[0]["trace"]
        env.close()
    elapsed = time.perf_counter() - t0
    _write_markdown(out_dir / "track.md", results, seeds, elapsed)
    _plot(out_dir / "track.png", traces, routes)
    with (out_dir / "track.json").open("w") as fh:
        json.dump({"seeds": list(seeds), "scenarios": SCENARIOS, "results": results}, fh,
                  indent=2, default=str)
    return results


def _fmt(v: float, digits: int = 2) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}f}"


def _write_markdown(path: Path, results: dict[str, dict[str, Any]], seeds: Sequence[int],
                    elapsed: float) -> None:
    lines = [
        "## FourWSTrack-v0: path following on highway-env's roads",
        "",
        "Our sedan (brush tires, +-5 deg rear steer) on highway-env's racetrack (one lap, "
        "360 m along the centerline, bends down to 17.5 m radius) and on a straight two-lane "
        "road with one 4 m lane change over 40 m at 25 m/s. `preview_4ws`: preview front steer "
        "(curvature feedforward + look-ahead correction + yaw damping) with AnalyticFourWS's "
        "rear-steer law (`TrackFollower`, `rear_law=\"analytic\"`: zero-sideslip feedforward "
        "of the route's yaw target with AnalyticFourWS's bounds and rear limits); "
        "`preview_fws`: the same front steer, rear wheels "
        f"straight. Seeds {list(seeds)} (random start +-0.5 m / +-0.05 rad, sensor noise): "
        "time is the mean over the finished runs, max |e_y| and max |beta| the worst run, "
        "RMS e_y and the time outside S_c the mean.",
        "",
        "| controller | scenario | lap / segment time [s] | finished | max abs(e_y) [m] | "
        "RMS e_y [m] | time outside S_c | max abs(beta) [deg] | off road | spun out |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, per in results.items():
        for scen, m in per.items():
            lines.append(
                f"| {name} | {scen} | {_fmt(m['time'])} | {m['finished']} | "
                f"{_fmt(m['max_lateral_error'])} | {_fmt(m['rms_lateral_error'], 3)} | "
                f"{100 * m['time_outside']:.1f} % | {_fmt(m['max_beta_deg'])} | "
                f"{'yes' if m['off_road'] else 'no'} | {'yes' if m['spun_out'] else 'no'} |"
            )
    lines += [
        "",
        "![FourWSTrack-v0 benchmark](track.png)",
        "",
        f"Generated by `fourws track-benchmark` in {elapsed:.1f} s.",
        "",
    ]
    path.write_text("\n".join(lines))


def _plot(path: Path, traces: dict[tuple[str, str], dict[str, np.ndarray]],
          routes: dict[str, np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({n for n, _ in traces})
    colors = {n: f"C{i}" for i, n in enumerate(names)}
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0, 0]
    r = routes["racetrack"]
    ax.plot(r[:, 0], r[:, 1], color="0.6", lw=6, alpha=0.4, label="route")
    for n in names:
        tr = traces[(n, "racetrack_limit")]
        ax.plot(tr["x"], tr["y"], lw=1.2, color=colors[n], label=n)
    ax.set_aspect("equal")
    ax.set_title("racetrack_limit (12.6 m/s): path (world frame, y up)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for scen, ls in (("racetrack", "-"), ("racetrack_limit", "--")):
        for n in names:
            tr = traces[(n, scen)]
            ax.plot(tr["progress"], tr["lateral_error"], ls, lw=1, color=colors[n],
                    label=f"{n} / {scen}")
    ax.set_title("racetrack: lateral error (left positive) over one lap")
    ax.set_xlabel("distance along the route from the start [m]")
    ax.set_ylabel("e_y [m]")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    rl = routes["lane_change"]
    ax.plot(rl[:, 0], rl[:, 1], color="0.5", lw=1, ls=":", label="route")
    for n in names:
        tr = traces[(n, "lane_change")]
        ax.plot(tr["x"], tr["y"], lw=1.2, color=colors[n], label=n)
    ax.set_xlim(rl[0, 0] + 60, rl[0, 0] + 180)
    ax.set_title("lane_change (25 m/s): path")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for n in names:
        tr = traces[(n, "lane_change")]
        ax.plot(tr["t"], np.degrees(tr["beta"]), lw=1.4, color=colors[n], label=f"{n}: beta")
        ax.plot(tr["t"], np.degrees(tr["delta_r"]), lw=0.9, ls="--", color=colors[n],
                label=f"{n}: delta_r")
    ax.set_title("lane_change: sideslip (solid) and rear steer (dashed)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[deg]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _load_agent(path: Path, algo: str) -> Any:
    from agents.sb3.args import algo_class

    return algo_class(algo).load(path, device="cpu")


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_out(p, str(DEFAULT_OUT))
    add_agent(p, "an SB3 model zip trained on FourWSTrack-v0's defaults")
    p.add_argument("--algo", default="ppo", help="SB3 algorithm of the --agent models (default ppo)")
    add_seeds(p, str(len(DEFAULT_SEEDS)), "seeds (random start and sensor noise)")
    return p


def run(args: argparse.Namespace) -> int:
    agents = {Path(p).stem: _load_agent(p, args.algo) for p in args.agent}
    run_track_benchmark(args.out, agents, args.seeds)
    print((args.out / "track.md").read_text())
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws track-benchmark") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.eval.track_benchmark"))
