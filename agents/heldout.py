"""A trained agent against AnalyticFourWS on held-out random training episodes, paired.

    python -m agents.heldout agents/pretrained/es_residual_gated_sedan [--episodes 256] [--vehicle sedan ...]

The training distribution's view of an agent (the benchmark is the evaluation suite's):
``--episodes`` random-curriculum episodes with plant randomization (seeds 30 000 + k, never
used by training, validation or tuning), the same episodes for the agent and the baseline,
so the per-episode reward differences are paired: reward per step, time outside S_c,
spin-out rate and yaw RMSE of each, and the mean reward difference with its standard error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HELDOUT_SEED = 30_000


def _metrics(roll: Any) -> tuple[dict[str, float], np.ndarray]:
    from agents.train import validation_metrics

    per_ep = roll.reward.sum(axis=0) / np.maximum(roll.length, 1)
    return validation_metrics(roll), per_ep


def compare(agent_path: str | Path, vehicle: str = "sedan", episodes: int = 256) -> dict[str, Any]:
    """Agent and AnalyticFourWS on the same held-out episodes of ``vehicle``."""
    from agents.policies import load_agent
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.envs.vector_env import FourWSVectorEnv
    from fourws_gym.evaluation import rollout

    agent = load_agent(agent_path)
    seeds = [HELDOUT_SEED + k for k in range(episodes)]
    actuators = "front_rear"
    if agent.config is not None:
        actuators = agent.config.env_kwargs.get("actuators", actuators)
    env = agent.make_env(episodes, vehicle=vehicle, scenario="random", randomize_vehicle=True, actuators=actuators)
    a, a_ep = _metrics(rollout(agent, env, seed=seeds))
    env.close()
    base_env = FourWSVectorEnv(
        episodes, vehicle=vehicle, scenario="random", randomize_vehicle=True, actuators=actuators
    )
    b, b_ep = _metrics(rollout(AnalyticFourWS(vehicle, actuators), base_env, seed=seeds))
    base_env.close()
    d = a_ep - b_ep
    return {
        "vehicle": vehicle,
        "episodes": episodes,
        "agent": a,
        "AnalyticFourWS": b,
        "reward_difference": float(d.mean()),
        "reward_difference_se": float(d.std(ddof=1) / np.sqrt(len(d))),
    }


def cell(m: dict[str, float]) -> str:
    return (
        f"{m['mean_reward']:.4f} / {100 * m['time_outside']:.1f} % / {100 * m['spin_rate']:.1f} % / "
        f"{m['yaw_rmse']:.4f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agent", type=Path)
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--vehicle", action="append", default=[])
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    out = [compare(args.agent, v, args.episodes) for v in (args.vehicle or ["sedan", "4wdev"])]
    print("| vehicle | agent: reward / outside / spins / yaw RMSE | AnalyticFourWS | reward difference |")
    print("|---|---|---|---|")
    for r in out:
        print(
            f"| {r['vehicle']} | {cell(r['agent'])} | {cell(r['AnalyticFourWS'])} | "
            f"{r['reward_difference']:+.4f} +- {r['reward_difference_se']:.4f} |"
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
