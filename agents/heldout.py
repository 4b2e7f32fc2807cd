"""A trained agent against AnalyticFourWS on held-out random training episodes, paired.

    python -m agents.heldout agents/pretrained/es_residual_gated_sedan [--episodes 256] [--vehicle sedan ...]

The training distribution's view of an agent (the benchmark is the evaluation suite's):
``--episodes`` random-curriculum episodes with plant randomization (seeds 30 000 + k, never
used by training, validation or tuning), the same episodes for the agent and the baseline,
so the per-episode reward differences are paired: reward per step, time outside S_c,
spin-out rate and yaw RMSE of each, and the mean reward difference with its standard error.
Each also gets the *training objective*, the ES fitness's own terms averaged over the
episodes: reward per step - ``cost_weight`` x the share of the episode's steps outside S_c -
``spin_weight`` x spun (:mod:`agents.es`; 2 and 1 as in the shipped recipe).

    python -m agents.heldout --select RUN_A/final RUN_B/final ... \
        --vehicle sedan --vehicle configs/vehicles/suv_like.yaml

ranks several agents (the seeds of one recipe, say) by that objective averaged over the
vehicles, best first: the rule that picks the shipped seed of ``es_residual_innovation_sedan``
on training-distribution episodes only, never on the benchmark's maneuvers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HELDOUT_SEED = 30_000
COST_WEIGHT = 2.0  # the shipped recipe's algo_kwargs.cost_weight
SPIN_WEIGHT = 1.0  # and spin_weight


def episode_objective(roll: Any, cost_weight: float = COST_WEIGHT, spin_weight: float = SPIN_WEIGHT) -> np.ndarray:
    """Per episode: reward per step - ``cost_weight`` x share of its steps outside S_c -
    ``spin_weight`` x (1 if it spun out), the ES fitness's terms (:mod:`agents.es`)."""
    mask = np.arange(roll.reward.shape[0])[:, None] <= roll.length[None, :]
    mask[0] = False
    steps = np.maximum(mask.sum(axis=0), 1)
    outside = (roll.data["cost"] * mask).sum(axis=0) / steps
    per_step = roll.reward.sum(axis=0) / np.maximum(roll.length, 1)
    return per_step - cost_weight * outside - spin_weight * roll.terminated.astype(np.float64)


def _metrics(roll: Any) -> tuple[dict[str, float], np.ndarray]:
    from agents.train import validation_metrics

    per_ep = roll.reward.sum(axis=0) / np.maximum(roll.length, 1)
    return {**validation_metrics(roll), "objective": float(episode_objective(roll).mean())}, per_ep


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
        f"{m['yaw_rmse']:.4f} / {m['objective']:.4f}"
    )


def select(agents: list[str | Path], vehicles: list[str], episodes: int = 256) -> list[dict[str, Any]]:
    """Each agent's training objective on the held-out episodes of each vehicle and its mean
    over the vehicles, best first (ties: the earlier agent). The baseline's is the same for
    every agent on a vehicle; it is reported under ``AnalyticFourWS``."""
    rows: list[dict[str, Any]] = []
    for k, path in enumerate(agents):
        per = [compare(path, v, episodes) for v in vehicles]
        rows.append({
            "agent": str(path),
            "objective": {r["vehicle"]: r["agent"]["objective"] for r in per},
            "AnalyticFourWS": {r["vehicle"]: r["AnalyticFourWS"]["objective"] for r in per},
            "mean_objective": float(np.mean([r["agent"]["objective"] for r in per])),
            "order": k,
        })
    rows.sort(key=lambda r: (-r["mean_objective"], r["order"]))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("agent", type=Path, nargs="?")
    ap.add_argument("--select", type=Path, nargs="+", metavar="AGENT",
                    help="rank these agents by the held-out training objective (mean over --vehicle)")
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--vehicle", action="append", default=[])
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    vehicles = args.vehicle or ["sedan", "4wdev"]
    if (args.agent is None) == (args.select is None):
        ap.error("give one agent, or --select with several")
    if args.select is not None:
        ranked = select(args.select, vehicles, args.episodes)
        print("| rank | agent | " + " | ".join(f"objective, {v}" for v in vehicles) + " | mean |")
        print("|---:|---|" + "---:|" * (len(vehicles) + 1))
        base = ranked[0]["AnalyticFourWS"]
        print("| - | AnalyticFourWS | " + " | ".join(f"{base[v]:.4f}" for v in vehicles)
              + f" | {np.mean([base[v] for v in vehicles]):.4f} |")
        for i, r in enumerate(ranked, 1):
            print(f"| {i} | {r['agent']} | " + " | ".join(f"{r['objective'][v]:.4f}" for v in vehicles)
                  + f" | {r['mean_objective']:.4f} |")
        if args.json:
            args.json.write_text(json.dumps(ranked, indent=1))
        return 0
    out = [compare(args.agent, v, args.episodes) for v in vehicles]
    print("| vehicle | agent: reward / outside / spins / yaw RMSE / objective | AnalyticFourWS | reward difference |")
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
