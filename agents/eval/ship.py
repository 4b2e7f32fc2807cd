"""``fourws ship``: copy a finished training run into ``<out>/<name>/`` with its record.

    fourws ship --run runs/FourWS-v0__es__1__<time> --name es_residual_multicar_sedan \
        --out agents/pretrained [--which final] [--also runs/FourWS-v0__es__0__<time>]

Copies the policy (``final/`` or ``best/``: ``policy.npz``, or ``model.zip`` with
``normalization.json``), the resolved ``config.yaml``, ``eval.csv``, ``learning_curve.png``
and ``meta.json`` (command, wall-clock, versions, machine of every session), and writes a
``README.md`` with the command, seed, steps, wall-clock, versions, the validation table, the
paired comparison with AnalyticFourWS on held-out training episodes (:mod:`agents.eval.heldout`)
and, with ``--also``, the same recipe's other seeds (mean and spread of their final
validation).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from agents.common.cli import add_out, parser, run_main
from agents.eval.heldout import cell, compare
from agents.loading import PRETRAINED

KEYS = ("mean_reward", "time_outside", "spin_rate", "yaw_rmse")


def _rows(run: Path) -> list[dict[str, float]]:
    with (run / "eval.csv").open() as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def _cell(r: dict[str, float]) -> str:
    return (
        f"{r['mean_reward']:.4f} | {100 * r['time_outside']:.2f} % | {100 * r['spin_rate']:.1f} % | "
        f"{r['yaw_rmse']:.4f}"
    )


def _config_arg(command: str) -> str:
    """The ``--config`` path of a recorded training command (``CONFIG`` if it has none)."""
    parts = command.split()
    return parts[parts.index("--config") + 1] if "--config" in parts[:-1] else "CONFIG"


def _meta(run: Path) -> dict[str, Any]:
    path = run / "meta.json"
    if not path.exists():
        raise ValueError(f"{run}: no meta.json (runs of agents.train record it when they finish)")
    return json.loads(path.read_text())


def ship(
    run: Path, name: str, which: str = "final", also: list[Path] | None = None, heldout: int = 256,
    out: Path = PRETRAINED,
) -> Path:
    """Copy ``run`` into ``out/name``; returns the directory."""
    src = run / which
    if not src.is_dir():
        raise ValueError(f"{src} does not exist")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    meta = _meta(run)
    done = json.loads((run / "done.json").read_text())
    rows = _rows(run)
    dst = Path(out) / name
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for f in ("policy.npz", "model.zip", "normalization.json"):
        if (src / f).exists():
            shutil.copy(src / f, dst / f)
    for f in ("config.yaml", "eval.csv", "learning_curve.png", "meta.json"):
        shutil.copy(run / f, dst / f)
    first = meta["sessions"][0]
    if which == "final":
        shipped = rows[-1]
    else:
        at = int(json.loads((src / "state.json").read_text())["num_timesteps"])
        shipped = next(r for r in rows if int(r["timesteps"]) == at)
    veh_cfg = cfg["env_kwargs"].get("vehicle", "sedan")
    trained = [str(v) for v in veh_cfg] if isinstance(veh_cfg, list) else [str(veh_cfg)]
    lines = [
        f"# {name}",
        "",
        f"`{cfg['algo']}` on FourWS-v0 ({', '.join(trained)}, "
        f"{cfg['env_kwargs'].get('actuators', 'front_rear')}, random curriculum with plant randomization)"
        + (f", a residual on AnalyticFourWS: applied action = clip(analytic + {cfg['residual_scale']} x agent, -1, 1)"
           if cfg.get("residual_scale", 0) > 0 else "")
        + ". Loaded by `agents.loading.load_agent` / `load_policy` (the base is rebuilt for the vehicle "
        "it is evaluated on, with the gains recorded in `config.yaml`).",
        "",
        f"* Train it again: `fourws train --config {_config_arg(first['command'])} --seed {cfg['seed']}`",
        "",
        f"* Recorded command: `{first['command']}`",
        f"* Seed: {cfg['seed']}",
        f"* Wall-clock: {meta['wall_clock_s']:.0f} s for {done['num_timesteps']:,} env steps "
        f"({len(meta['sessions'])} session(s); machine: {first['machine']['cpus']} CPUs, "
        f"{first['machine']['platform']}; shared with other jobs, so this is an upper bound)",
        "* Versions: " + ", ".join(f"{k} {v}" for k, v in first["versions"].items()),
        f"* Shipped: `{which}/` of the run, validation (64 fixed random-curriculum episodes, seeds 20000+, "
        f"never the benchmark suite): reward per step {shipped['mean_reward']:.4f}, "
        f"{100 * shipped['time_outside']:.2f} % of the steps outside S_c, spin-out rate "
        f"{100 * shipped['spin_rate']:.1f} %, yaw RMSE {shipped['yaw_rmse']:.4f} rad/s",
        "",
        "## Validation during training (`eval.csv`)",
        "",
        "| env steps | reward per step | time outside S_c | spin-outs | yaw RMSE [rad/s] |",
        "|---:|---:|---:|---:|---:|",
    ]
    step = max(1, len(rows) // 12)
    picked = rows[::step] + ([rows[-1]] if (len(rows) - 1) % step else [])
    lines += [f"| {int(r['timesteps']):,} | {_cell(r)} |" for r in picked]
    if also:
        lines += [
            "",
            "## Other seeds of the same recipe",
            "",
            "Final validation (the 64 episodes above) of each seed:",
            "",
            "| run | seed | env steps | wall-clock [s] | reward per step | time outside S_c | spin-outs "
            "| yaw RMSE [rad/s] |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        finals = [rows[-1]]
        lines.append(
            f"| shipped | {cfg['seed']} | {done['num_timesteps']:,} | {meta['wall_clock_s']:.0f} | {_cell(rows[-1])} |"
        )
        for other in also:
            ocfg = yaml.safe_load((other / "config.yaml").read_text())
            odone = json.loads((other / "done.json").read_text())
            orows = _rows(other)
            finals.append(orows[-1])
            lines.append(
                f"| `{other.name}` | {ocfg['seed']} | {odone['num_timesteps']:,} | "
                f"{_meta(other)['wall_clock_s']:.0f} | {_cell(orows[-1])} |"
            )
        lines += ["", "Mean and spread (population std) over the seeds' final validation:", ""]
        for k in KEYS:
            vals = [f[k] for f in finals]
            lines.append(f"* {k}: {statistics.mean(vals):.4f} +- {statistics.pstdev(vals):.4f}")
    if heldout:
        obj = {"cost_weight": 2.0, "spin_weight": 1.0, **(cfg.get("objective") or {})}
        lines += [
            "",
            f"## Held-out training episodes (`fourws heldout --agent agents/pretrained/{name}`)",
            "",
            f"{heldout} random-curriculum episodes with plant randomization (seeds 30000+), the same for the agent "
            "and AnalyticFourWS; reward / time outside S_c / spin-outs / yaw RMSE / training objective "
            f"(reward - {obj['cost_weight']:g} x share outside - {obj['spin_weight']:g} x spun, per episode: "
            "`agents.common.objective`):",
            "",
            "| vehicle | agent | AnalyticFourWS | reward difference (paired) |",
            "|---|---|---|---|",
        ]
        for veh in ("sedan", "4wdev"):
            r = compare(dst, veh, heldout)
            lines.append(
                f"| {veh}{'' if veh in trained else ' (never trained on)'} | "
                f"{cell(r['agent'])} | {cell(r['AnalyticFourWS'])} | "
                f"{r['reward_difference']:+.4f} +- {r['reward_difference_se']:.4f} |"
            )
    lines += ["", "![learning curve](learning_curve.png)", ""]
    (dst / "README.md").write_text("\n".join(lines))
    return dst


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--run", type=Path, required=True, metavar="RUN", help="the finished training run directory")
    p.add_argument("--name", required=True, help="the agent's name (its folder under --out)")
    p.add_argument("--which", choices=("final", "best"), default="final", help="which policy of the run")
    p.add_argument("--also", type=Path, action="append", default=[], metavar="RUN",
                   help="another seed's run of the same recipe to report beside it; repeatable")
    p.add_argument("--heldout", type=int, default=256, help="held-out episodes per vehicle in the README (0: none)")
    add_out(p, "runs/pretrained", "parent folder of the agent (agents/pretrained ships it)")
    return p


def run(args: argparse.Namespace) -> int:
    print(ship(args.run, args.name, args.which, args.also, args.heldout, args.out))
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws ship") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.eval.ship"))
