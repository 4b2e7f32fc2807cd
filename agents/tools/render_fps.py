"""Frames per second of ``rgb_array`` rendering (the figure quoted in the README).

Records the info dicts of one episode first, then times only the drawing: each run makes a
fresh :class:`fourws_gym.rendering.PhasePlaneRenderer` (so its first-frame set-up counts) and
draws every recorded step, as ``env.render()`` after every ``env.step()`` would. Prints the
median over the runs and their spread::

    fourws render-fps                     # 960x540, 5 runs of one seed000_wet episode
    fourws render-fps --size 1280 720 --runs 7
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import fourws_gym  # noqa: F401  (registers FourWS-v0)
from agents.common.cli import parser, run_main
from fourws_gym.rendering import PhasePlaneRenderer


def record_infos(scenario: str, max_steps: int, seed: int) -> tuple[Any, list[dict[str, Any]]]:
    """Run one episode with zero actions and keep its info dicts.

    :param scenario: scenario name of FourWS-v0
    :param max_steps: most steps recorded
    :param seed: reset seed
    :return: the env's vehicle and the info dicts (the reset one first)
    """
    env = gym.make("FourWS-v0", scenario=scenario)
    _, info = env.reset(seed=seed)
    infos = [info]
    shape = env.action_space.shape
    assert shape is not None
    zero = np.zeros(shape, np.float32)
    for _ in range(max_steps):
        _, _, terminated, truncated, info = env.step(zero)
        infos.append(info)
        if terminated or truncated:
            break
    vehicle = env.unwrapped.vehicle  # type: ignore[attr-defined]
    env.close()
    return vehicle, infos


def time_run(vehicle: Any, infos: list[dict[str, Any]], size: tuple[int, int]) -> float:
    """Frames per second of one run drawing every info with a fresh renderer.

    :param vehicle: VehicleParams drawn
    :param infos: info dicts, one per frame
    :param size: frame (width, height) [px]
    :return: frames per second [1/s]
    """
    renderer = PhasePlaneRenderer(vehicle, size, "rgb_array")
    renderer.reset()
    t0 = time.perf_counter()
    for info in infos:
        frame = renderer.draw(info)
    elapsed = time.perf_counter() - t0
    renderer.close()
    assert frame is not None and frame.shape == (size[1], size[0], 3)
    return len(infos) / elapsed


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--size", type=int, nargs=2, default=(960, 540), metavar=("W", "H"),
                   help="frame size [px] (default 960 540, the env's default)")
    p.add_argument("--runs", type=int, default=5, help="timed runs (default 5)")
    p.add_argument("--scenario", default="seed000_wet", help="scenario (default seed000_wet)")
    p.add_argument("--frames", type=int, default=500, help="most frames per run (default 500)")
    p.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws render-fps") -> int:
    return run_main(build_parser, run, argv, prog)


def run(args: argparse.Namespace) -> int:
    """Time the runs, print the result."""
    size = (int(args.size[0]), int(args.size[1]))
    vehicle, infos = record_infos(args.scenario, args.frames, args.seed)
    time_run(vehicle, infos[:20], size)  # warm-up: imports, font files, caches of the OS
    fps = [time_run(vehicle, infos, size) for _ in range(args.runs)]
    med = statistics.median(fps)
    print(
        f"rgb_array rendering {size[0]}x{size[1]}, {args.scenario}, {len(infos)} frames x "
        f"{args.runs} runs: median {med:.1f} frames/s (min {min(fps):.1f}, max {max(fps):.1f}; "
        f"{1000.0 / med:.2f} ms/frame)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.render_fps"))
