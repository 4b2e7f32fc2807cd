"""``fourws train``: train an agent on FourWS-v0 from a config, or resume a run.

    fourws train --config configs/train/es_residual_multicar.yaml      # the recommended recipe
    fourws train --config configs/train/ppo.yaml --seed 2 --out runs
    fourws train --resume runs/FourWS-v0__es__1__20261222-101500       # after a kill -9

The config (``configs/train/README.md`` lists them) is validated completely before anything
runs: its schema (:mod:`agents.common.config`), the backend's arguments, the env stack built
once. Each run gets ``<out>/<env>__<algo>__<seed>__<time>/`` (:mod:`agents.common.rundir`)
and trains with its backend: :mod:`agents.es.train` (``algo: es``) or
:mod:`agents.sb3.train` (``ppo``, ``sac``). ``--resume`` continues a killed run exactly: it
ends with the same parameters, bit for bit, as a run never stopped. Ray RLlib runs are
``fourws rllib``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from agents.common.cli import add_config, add_out, parser, run_main
from agents.common.config import TrainConfig, config_dict, parse_train_config, read_config_file
from agents.common.rundir import SessionRecord, atomic_write_text, new_run_dir
from fourws_gym.config import merge, to_dict

__all__ = ["load_config", "main", "parse_config", "train"]


def parse_config(data: Any, where: str) -> TrainConfig:
    """A config mapping, fully validated: its schema, then the backend's checks (arguments,
    the env stack built once)."""
    cfg = parse_train_config(data, where)
    if cfg.algo == "es":
        from agents.es.train import check_config as check_es

        check_es(cfg, where)  # type: ignore[arg-type]
    else:
        from agents.sb3.train import check_config as check_sb3

        check_sb3(cfg, where)  # type: ignore[arg-type]
    return cfg


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Load and fully validate a training config file (its ``base:`` chain applied).

    :param path: the YAML file
    :param overrides: values replacing the file's (None values are ignored; nested dicts merge)
    """
    data = read_config_file(path)
    data = merge(data, {k: v for k, v in (overrides or {}).items() if v is not None})
    return parse_config(data, str(path))


def train(cfg: TrainConfig, run: Path, resume: bool = False, progress_bar: bool = True) -> Path:
    """Train ``cfg`` into the run directory ``run`` with its backend (``resume``: from the
    run's newest checkpoint, if any); returns the final policy directory."""
    if cfg.algo == "es":
        from agents.es.train import train_es

        return train_es(cfg, run, resume=resume, progress_bar=progress_bar)  # type: ignore[arg-type]
    from agents.sb3.checkpoint import latest_checkpoint, verify_checkpoint
    from agents.sb3.train import train_sb3

    ckpt = latest_checkpoint(run) if resume else None
    if ckpt is not None:
        verify_checkpoint(ckpt)
    return train_sb3(cfg, run, ckpt, progress_bar=progress_bar)  # type: ignore[arg-type]


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_config(p, required=False, what="training config YAML (configs/train/)")
    p.add_argument("--resume", type=Path, metavar="RUN", help="run directory to continue from its last checkpoint")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--total-timesteps", type=int, help="override the config's total_timesteps")
    add_out(p, "runs", "parent folder of the run directory")
    p.add_argument("--no-progress-bar", action="store_true")
    return p


def run(args: argparse.Namespace, command: str = "fourws train") -> int:
    overrides = {"seed": args.seed, "total_timesteps": args.total_timesteps}
    if args.resume is not None:
        if args.config is not None:
            raise ValueError("--resume takes the run directory's own config; drop --config")
        run_dir = args.resume
        if not (run_dir / "config.yaml").exists():
            raise ValueError(f"{run_dir}: not a run directory (no config.yaml)")
        cfg = load_config(run_dir / "config.yaml", overrides)
    elif args.config is not None:
        cfg = load_config(args.config, overrides)
        if cfg.residual_scale > 0 and cfg.residual_gains is None:
            from fourws_gym.controllers import AnalyticGains

            cfg = dataclasses.replace(cfg, residual_gains=to_dict(AnalyticGains()))
        run_dir = new_run_dir(args.out, cfg.env_id, cfg.algo, cfg.seed)
        atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(config_dict(cfg), sort_keys=False))
    else:
        raise ValueError("give --config CONFIG or --resume RUN_DIR")
    threads = getattr(cfg, "torch_threads", 1)
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    print(f"run directory: {run_dir}", flush=True)
    session = SessionRecord(run_dir, command)
    final = train(cfg, run_dir, resume=args.resume is not None, progress_bar=not args.no_progress_bar)
    session.close()
    print(f"done in {time.time() - session.t0:.0f} s: {final}", flush=True)
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws train") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="fourws train"))
