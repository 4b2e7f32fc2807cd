"""``fourws leaderboard``: standard algorithms and the baselines on FourWS-v0, several seeds.

    fourws leaderboard                          # train what is missing, evaluate, write runs/leaderboard/
    fourws leaderboard --jobs 2 --seeds 3       # two training runs at a time, seeds 0..2
    fourws leaderboard --only ppo --only sac    # some rows
    fourws leaderboard --publish                # also write docs/leaderboard.md and agents/results/leaderboard.json

The task is FourWS-v0 as it comes: the sedan, front overlay + rear steer, the random training
curriculum with plant randomization, the default reward; every learned row trains with its
config in ``configs/train/`` (the budget of :data:`ENTRIES`, the seed of the row), each seed
in ``<out>/runs/<row>/seed<k>/``. The command is resumable: a finished run is kept, a killed
one continues with ``fourws train --resume`` (exactly), an evaluated one is not evaluated
again (``leaderboard_eval.json`` beside its ``final/``).

Columns, safe-RL style (reward and cost side by side, mean +- std over the seeds):

* reward per step and cost (the share of steps outside S_c, ``info["cost"]``) and the
  spin-out rate on the 256 held-out curriculum episodes of ``fourws heldout`` (seeds 30 000+,
  never trained on), on the sedan;
* the goal criteria met on the sedan and on the 4WDEV (never trained on): the benchmark's
  suite and criteria (:func:`agents.eval.report.evaluate_goals`, 10 noise seeds) against
  AnalyticFourWS;
* env steps and wall-clock of training (from the run's ``meta.json``; the machine is named).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.common.cli import add_out, add_seeds, parser, run_main
from agents.common.objective import Objective
from agents.common.rundir import atomic_write_text, machine
from agents.eval.heldout import heldout_figures
from agents.eval.report import PASSIVE, REFERENCE, criteria_met, evaluate_goals, read_bounds
from agents.loading import load_agent

__all__ = ["ENTRIES", "Entry", "build_table", "main"]

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs" / "train"
VEHICLES = {"sedan": "trained", "4wdev": "unseen"}
HELDOUT_EPISODES = 256
NOISE_SEEDS = tuple(range(10))


@dataclass(frozen=True)
class Entry:
    """One row of the leaderboard.

    :param name: the row's label
    :param config: the training config in configs/train/ (None: an analytic baseline)
    :param budget: env steps of training
    :param what: one line on the method
    """

    name: str
    config: str | None
    budget: int
    what: str


# Budgets: the whole table (6 learned rows x 3 seeds) trains in about 75 min on one core of
# the 2-core machine the committed table was made on (SAC and TQC are ~100x slower per env
# step than PPO: a gradient step per env step). They are smaller than the recipes' own
# (configs/train/*.yaml total_timesteps); ``fourws train --config`` gives those.
ENTRIES: tuple[Entry, ...] = (
    Entry(PASSIVE, None, 0, "the conventional car: rear wheels straight, no overlay"),
    Entry(REFERENCE, None, 0, "the analytic 4WS baseline (tuned on training episodes)"),
    Entry("ppo", "ppo.yaml", 300_000, "stable-baselines3 PPO from scratch"),
    Entry("sac", "sac.yaml", 50_000, "stable-baselines3 SAC from scratch"),
    Entry("tqc", "tqc.yaml", 30_000, "sb3-contrib TQC from scratch"),
    Entry("ppo_lagrangian", "ppo_lagrangian.yaml", 300_000, "PPO-Lagrangian on info['cost'], limit 0.04 per step"),
    Entry("ppo_residual", "ppo_residual.yaml", 300_000, "PPO on a residual x 0.5 on AnalyticFourWS"),
    Entry("es_residual", "es_residual_multicar.yaml", 100_000_000,
          "ES residual on AnalyticFourWS (the recommended recipe, a third of its budget)"),
)


def _run_dir(entry_dir: Path) -> Path | None:
    runs = sorted(d for d in entry_dir.glob("FourWS-v0__*") if d.is_dir()) if entry_dir.exists() else []
    return runs[-1] if runs else None


def _train_command(entry: Entry, seed: int, entry_dir: Path) -> list[str] | None:
    """The ``fourws train`` command that starts or resumes this run (None: finished)."""
    run = _run_dir(entry_dir)
    base = [sys.executable, "-m", "agents", "train", "--no-progress-bar"]
    if run is not None and (run / "done.json").exists():
        return None
    if run is not None and (run / "config.yaml").exists():
        return [*base, "--resume", str(run)]
    assert entry.config is not None
    return [*base, "--config", str(CONFIGS / entry.config), "--seed", str(seed),
            "--total-timesteps", str(entry.budget), "--out", str(entry_dir)]


def train_missing(entries: Sequence[Entry], seeds: Sequence[int], out: Path, jobs: int) -> None:
    """Start or resume every unfinished run, ``jobs`` at a time (each with one thread)."""
    todo = []
    for e in entries:
        if e.config is None:
            continue
        for s in seeds:
            cmd = _train_command(e, s, out / "runs" / e.name / f"seed{s}")
            if cmd is not None:
                todo.append((e.name, s, cmd))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1" if jobs > 1 else os.environ.get(
        "NUMBA_NUM_THREADS", str(os.cpu_count() or 1))}
    running: list[tuple[str, int, subprocess.Popen[bytes], Any]] = []
    while todo or running:
        while todo and len(running) < jobs:
            name, s, cmd = todo.pop(0)
            log_dir = out / "runs" / name / f"seed{s}"
            log_dir.mkdir(parents=True, exist_ok=True)
            log = (log_dir / "train.log").open("ab")
            print(f"training {name} seed {s}: {' '.join(cmd[2:])}", flush=True)
            running.append((name, s, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=log), log))
        time.sleep(2.0)
        for item in list(running):
            name, s, proc, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                if proc.returncode != 0:
                    raise RuntimeError(f"training {name} seed {s} failed (exit {proc.returncode}); see its train.log")
                print(f"finished {name} seed {s}", flush=True)


def _goals_of(
    policy_for: Any, make_env: Any, baseline_table: dict[tuple[str, str, str], Any]
) -> dict[str, Any]:
    """Criteria met against AnalyticFourWS on each vehicle (the benchmark's suite, 10 seeds);
    ``policy_for(vehicle)`` is the policy on that vehicle."""
    from fourws_gym.evaluation import evaluate
    from fourws_gym.scenarios import EVALUATION_SCENARIOS

    suite = list(EVALUATION_SCENARIOS)
    out = {}
    for veh, role in VEHICLES.items():
        table = dict(baseline_table)
        res = evaluate(policy_for(veh), veh, [*suite, "straight"], seeds=NOISE_SEEDS, make_env=make_env)
        for scen, r in res.items():
            table[("row", veh, scen)] = r.metrics
        goals = evaluate_goals("row", veh, role, table, suite, read_bounds().get(veh, {}))
        met, judged = criteria_met(goals)
        out[veh] = {"met": met, "judged": judged, "missed": [k for k, g in goals.items() if g["pass"] is False]}
    return out


def _baseline_table() -> dict[tuple[str, str, str], Any]:
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.evaluation import evaluate
    from fourws_gym.scenarios import EVALUATION_SCENARIOS

    table = {}
    for veh in VEHICLES:
        res = evaluate(AnalyticFourWS(veh), veh, [*EVALUATION_SCENARIOS, "straight"], seeds=NOISE_SEEDS)
        for scen, r in res.items():
            table[(REFERENCE, veh, scen)] = r.metrics
    return table


def evaluate_run(run: Path, baseline_table: dict[tuple[str, str, str], Any]) -> dict[str, Any]:
    """A finished run's figures (cached in ``leaderboard_eval.json``) and its training record."""
    cache = run / "leaderboard_eval.json"
    if cache.exists():
        return json.loads(cache.read_text())
    agent = load_agent(run / "final")
    held, _ = heldout_figures(agent, agent.make_env, "sedan", HELDOUT_EPISODES, "front_rear", Objective())
    res: dict[str, Any] = {"heldout": held, "goals": _goals_of(lambda veh: agent, agent.make_env, baseline_table)}
    meta = json.loads((run / "meta.json").read_text())
    done = json.loads((run / "done.json").read_text())
    res["training"] = {
        "env_steps": int(done["num_timesteps"]),
        "wall_clock_s": float(meta["wall_clock_s"]),
        "machine": meta["sessions"][0]["machine"],
        "sessions": len(meta["sessions"]),
    }
    atomic_write_text(cache, json.dumps(res, indent=1))
    return res


def _ms(values: list[float], scale: float = 1.0, fmt: str = "{:.4f}") -> str:
    if not values:
        return "-"
    m = statistics.mean(values) * scale
    if len(values) == 1:
        return fmt.format(m)
    return f"{fmt.format(m)} +- {fmt.format(statistics.stdev(values) * scale)}"


def build_table(rows: dict[str, list[dict[str, Any]]], entries: Sequence[Entry]) -> list[str]:
    """The markdown table of :func:`collect`'s rows."""
    head = ("| row | method | seeds | env steps | training wall-clock | reward per step | cost (outside S_c) "
            "| spin-outs | criteria met, sedan | criteria met, 4WDEV (unseen) |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for e in entries:
        res = rows.get(e.name, [])
        if not res:
            continue
        held = [r["heldout"] for r in res]
        train = [r["training"] for r in res if "training" in r]
        crit = {v: [r["goals"][v]["met"] for r in res] for v in VEHICLES}
        judged = {v: res[0]["goals"][v]["judged"] for v in VEHICLES}
        steps = f"{e.budget:,}" if e.budget else "-"
        wall = _ms([t["wall_clock_s"] / 60.0 for t in train], 1.0, "{:.1f}") + " min" if train else "-"
        lines.append(
            f"| {e.name} | {e.what} | {len(res)} | {steps} | {wall} | {_ms([h['mean_reward'] for h in held])} | "
            f"{_ms([h['time_outside'] for h in held], 100.0, '{:.2f}')} % | "
            f"{_ms([h['spin_rate'] for h in held], 100.0, '{:.2f}')} % | "
            + " | ".join(f"{_ms([float(c) for c in crit[v]], 1.0, '{:.1f}')} / {judged[v]}" for v in VEHICLES)
            + " |"
        )
    return lines


def collect(entries: Sequence[Entry], seeds: Sequence[int], out: Path) -> dict[str, list[dict[str, Any]]]:
    """Every row's figures (baselines once; learned rows per finished seed)."""
    from fourws_gym.controllers import AnalyticFourWS, PassiveFWS
    from fourws_gym.envs import FourWSVectorEnv

    base = _baseline_table()
    rows: dict[str, list[dict[str, Any]]] = {}
    for e in entries:
        if e.config is None:
            cls = PassiveFWS if e.name == PASSIVE else AnalyticFourWS
            cache = out / f"{e.name}.json"
            if not cache.exists():
                held, _ = heldout_figures(cls("sedan"), FourWSVectorEnv, "sedan", HELDOUT_EPISODES, "front_rear",
                                          Objective())
                res = {"heldout": held, "goals": _goals_of(cls, FourWSVectorEnv, base)}
                out.mkdir(parents=True, exist_ok=True)
                atomic_write_text(cache, json.dumps(res, indent=1))
            rows[e.name] = [json.loads(cache.read_text())]
            continue
        for s in seeds:
            run = _run_dir(out / "runs" / e.name / f"seed{s}")
            if run is not None and (run / "done.json").exists():
                rows.setdefault(e.name, []).append({"seed": s, **evaluate_run(run, base)})
    return rows


def _machine_text(m: dict[str, Any]) -> str:
    """"2 CPUs (AMD EPYC), Linux-..." from a run's ``meta.json`` machine record (runs recorded
    before the CPU model was: without it)."""
    cpu = f" ({m['cpu']})" if m.get("cpu") else ""
    return f"{m['cpus']} CPUs{cpu}, {m['platform']}"


def write(rows: dict[str, list[dict[str, Any]]], entries: Sequence[Entry], out: Path, command: str) -> Path:
    """``leaderboard.md`` and ``leaderboard.json`` in ``out``."""
    machines = {json.dumps(r["training"]["machine"], sort_keys=True) for rs in rows.values() for r in rs
                if "training" in r}
    lines = [
        "# FourWS-v0 leaderboard",
        "",
        f"Generated by `{command}` ({time.strftime('%Y-%m-%d')}). FourWS-v0 with its defaults (sedan, "
        "front overlay + rear steer, the random training curriculum with plant randomization, the default "
        "reward); each learned row trained with its config in `configs/train/` for the budget given, one run "
        "per seed; mean +- std over the seeds. Reward per step, cost (the share of steps outside S_c, "
        f"`info[\"cost\"]`) and spin-outs: {HELDOUT_EPISODES} held-out curriculum episodes on the sedan "
        "(`fourws heldout`'s, never trained on). Criteria met: the benchmark's goal criteria against "
        f"AnalyticFourWS ({len(NOISE_SEEDS)} noise seeds per case; `docs/benchmark.md`), of those the suite "
        "judges, on the sedan and on the 4WDEV, which no row trains on.",
        "",
        *build_table(rows, entries),
        "",
        "Training machine: " + ("; ".join(_machine_text(json.loads(m)) for m in sorted(machines)) or "-")
        + f". Evaluated on {_machine_text(machine())}.",
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    md = out / "leaderboard.md"
    atomic_write_text(md, "\n".join(lines))
    atomic_write_text(out / "leaderboard.json", json.dumps(
        {"command": command, "entries": [e.__dict__ for e in entries], "rows": rows}, indent=1))
    return md


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_out(p, "runs/leaderboard", "folder of the runs and the tables")
    add_seeds(p, "3", "training seeds per learned row")
    p.add_argument("--only", action="append", default=[], metavar="ROW",
                   help=f"rows to train and show; repeatable (default: all of {[e.name for e in ENTRIES]})")
    p.add_argument("--jobs", type=int, default=1, help="training runs at a time (each on one thread)")
    p.add_argument("--no-train", action="store_true", help="only evaluate the runs that finished")
    p.add_argument("--train-only", action="store_true",
                   help="only train (evaluate later, e.g. once the headroom record is there)")
    p.add_argument("--publish", action="store_true",
                   help="also write docs/leaderboard.md and agents/results/leaderboard.json")
    return p


def run(args: argparse.Namespace, command: str) -> int:
    names = [e.name for e in ENTRIES]
    for n in args.only:
        if n not in names:
            raise ValueError(f"--only {n!r}: not a row; valid: {names}")
    if args.jobs < 1:
        raise ValueError(f"--jobs={args.jobs} must be >= 1")
    entries = [e for e in ENTRIES if not args.only or e.name in args.only]
    if not args.no_train:
        train_missing(entries, args.seeds, args.out, args.jobs)
    if args.train_only:
        return 0
    rows = collect(entries, args.seeds, args.out)
    md = write(rows, entries, args.out, command)
    print(md.read_text())
    if args.publish:
        write(rows, entries, ROOT / "docs", command)
        (ROOT / "docs" / "leaderboard.json").replace(ROOT / "agents" / "results" / "leaderboard.json")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws leaderboard") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.eval.leaderboard"))
