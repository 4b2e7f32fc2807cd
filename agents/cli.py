"""``fourws``: the project's one command (``python -m agents`` is the same).

    fourws <command> [options]        # fourws <command> --help for each

Every subcommand follows :mod:`agents.common.cli`'s conventions (``--out DIR``, ``--seeds
N|A:B``, repeatable ``--agent`` and ``--vehicle``, ``--config``; exit code 0, or 2 with
``error: ...`` for bad input).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

__all__ = ["COMMANDS", "main"]

# name -> (module with main(argv, prog), one line of help); grouped as the README lists them
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("agents.train", "train an agent from a config (ES, PPO, SAC), or --resume a run"),
    "benchmark": ("agents.eval.benchmark", "the benchmark report: agents and baselines on the evaluation suite"),
    "heldout": ("agents.eval.heldout", "an agent against AnalyticFourWS on held-out training episodes"),
    "offsuite": ("agents.eval.offsuite", "an agent against AnalyticFourWS on harsh maneuvers outside the benchmark"),
    "leaderboard": ("agents.eval.leaderboard", "standard algorithms and the baselines on FourWS-v0, several seeds"),
    "ship": ("agents.eval.ship", "copy a finished run into a shipped agent with its record"),
    "demo": ("agents.eval.demo", "seed 000's FWS vs 4WS demonstration (60 km/h, 86 deg step)"),
    "track-benchmark": ("agents.eval.track_benchmark", "the FourWSTrack-v0 benchmark of the path followers"),
    "headroom": ("agents.tools.headroom", "foresight search: how far below AnalyticFourWS the time outside can go"),
    "tune-analytic": ("agents.tools.tune_analytic", "tune AnalyticFourWS's gains on the training distribution"),
    "ekf-mismatch": ("agents.tools.ekf_mismatch", "the EKF's sideslip error under plant/model mismatch"),
    "fuzz": ("agents.tools.fuzz", "fuzz the vector env over the whole validated range of its settings"),
    "throughput": ("agents.tools.throughput", "env and physics steps per second against reference envs"),
    "throughput-track": ("agents.tools.throughput_track", "FourWSTrack-v0 steps per second against highway-env"),
    "render-fps": ("agents.tools.render_fps", "frames per second of rgb_array rendering"),
    "rllib": ("agents.ray.train", "train PPO / SAC on Ray RLlib (needs the ray extra), or --resume a run"),
    "sweep": ("agents.ray.sweep", "a Ray Tune sweep over reward weights and hyperparameters"),
    "rllib-policy": ("agents.ray.policy", "export an RLlib policy to a ray-free .pt file, or describe one"),
    "throughput-rllib": ("agents.ray.throughput", "env steps per second sampled by RLlib env runners"),
}


def usage() -> str:
    width = max(len(n) for n in COMMANDS)
    lines = [(__doc__ or "").split("\n\n")[0], "", "usage: fourws <command> [options]", "", "commands:"]
    lines += [f"  {name:{width}s}  {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "fourws <command> --help shows each command's options."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else 2
    if args[0] == "--version":
        from fourws_gym import __version__

        print(f"fourws {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"error: unknown command {name!r}; valid: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest, prog=f"fourws {name}"))


if __name__ == "__main__":
    sys.exit(main())
