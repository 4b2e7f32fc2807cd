"""The shared conventions of every ``fourws`` subcommand.

One spelling per flag: ``--out DIR`` (output folder, never a tracked one by default),
``--seeds N`` (noise seeds 0..N-1) or ``--seeds A:B`` (A..B-1), ``--seed S`` (one RNG seed),
``--agent PATH`` (repeatable), ``--vehicle NAME_OR_YAML`` (repeatable), ``--config YAML``,
``--resume RUN``. Every command's ``main(argv)`` returns an exit code: 0 on success, 2 with
``error: ...`` on stderr for bad input (a ``ValueError`` or ``OSError`` raised while reading
the arguments, configs or files), 1 for a check that ran and failed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = [
    "add_agent",
    "add_config",
    "add_out",
    "add_seeds",
    "add_vehicle",
    "parse_seeds",
    "parser",
    "run_main",
]


def parse_seeds(text: str) -> list[int]:
    """``"N"`` -> 0..N-1, ``"A:B"`` -> A..B-1 (a non-empty range of non-negative integers)."""
    try:
        if ":" in text:
            a, _, b = text.partition(":")
            lo, hi = int(a), int(b)
        else:
            lo, hi = 0, int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds={text!r} must be N (seeds 0..N-1) or A:B (A..B-1)") from None
    if lo < 0 or hi <= lo:
        raise argparse.ArgumentTypeError(f"--seeds={text!r} is an empty or negative range")
    return list(range(lo, hi))


def parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """A subcommand's parser: its module docstring as the description."""
    return argparse.ArgumentParser(
        prog=prog, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )


def add_out(p: argparse.ArgumentParser, default: str | None, what: str = "output folder") -> None:
    hint = f" (default {default})" if default else ""
    p.add_argument("--out", type=Path, default=None if default is None else Path(default), metavar="DIR",
                   help=f"{what}{hint}")


def add_seeds(p: argparse.ArgumentParser, default: str, what: str = "sensor-noise seeds") -> None:
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds(default), metavar="N|A:B",
                   help=f"{what}: N (0..N-1) or A:B (A..B-1); default {default}")


def add_agent(p: argparse.ArgumentParser, what: str = "a trained agent (run dir, best/ or final/, ES or SB3)") -> None:
    p.add_argument("--agent", type=Path, action="append", default=[], metavar="PATH", help=f"{what}; repeatable")


def add_vehicle(p: argparse.ArgumentParser, default: Sequence[str]) -> None:
    p.add_argument("--vehicle", action="append", default=[], metavar="NAME|YAML",
                   help=f"a vehicle preset name or YAML file; repeatable (default: {', '.join(default)})")


def add_config(p: argparse.ArgumentParser, required: bool, what: str = "config YAML") -> None:
    p.add_argument("--config", type=Path, required=required, metavar="YAML", help=what)


def run_main(
    build_parser: Callable[[str], argparse.ArgumentParser],
    run: Callable[[argparse.Namespace], int],
    argv: Sequence[str] | None,
    prog: str,
) -> int:
    """Parse ``argv`` with ``build_parser(prog)`` and run; bad input -> ``error: ...``, 2."""
    p = build_parser(prog)
    args = p.parse_args(None if argv is None else list(argv))
    try:
        return int(run(args))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
