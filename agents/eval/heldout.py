"""``fourws heldout``: a trained agent against AnalyticFourWS on held-out training episodes, paired.

    fourws heldout --agent agents/pretrained/es_residual_multicar_sedan [--episodes 256] [--vehicle sedan ...]
    fourws heldout --select --agent RUN_A/final --agent RUN_B/final \\
        --vehicle sedan --vehicle configs/vehicles/suv_like.yaml

The training distribution's view of an agent (the benchmark is the evaluation suite's):
``--episodes`` random-curriculum episodes with plant randomization (seeds 30 000 + k, never
used by training, validation or tuning), the same episodes for the agent and the baseline,
so the per-episode reward differences are paired: reward per step, time outside S_c,
spin-out rate and yaw RMSE of each, and the mean reward difference with its standard error.
Each also gets the *objective* (:mod:`agents.common.objective`, with the weights of the
agent's training config): the training objective, the same figure the ES fitness and the
validation's ``best/`` use.

``--select`` ranks several agents (the seeds of one recipe, say) by that objective averaged
over the vehicles, best first: the rule that picks a shipped seed on training-distribution
episodes only, never on the benchmark's maneuvers (the agents must share one objective).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import add_agent, add_out, add_vehicle, parser, run_main
from agents.common.objective import Objective, episode_stats, validation_metrics
from agents.loading import Agent, load_agent

__all__ = ["HELDOUT_SEED", "compare", "figures", "heldout_figures", "objective_of", "select"]

HELDOUT_SEED = 30_000
DEFAULT_VEHICLES = ("sedan", "4wdev")


def objective_of(agent: Agent) -> Objective:
    """The objective an agent was trained on (the default one for an agent without a config)."""
    return agent.config.objective if agent.config is not None else Objective()


def figures(roll: Any, objective: Objective) -> tuple[dict[str, float], np.ndarray]:
    """A rollout's figures (:func:`~agents.common.objective.validation_metrics`, the mean
    per-episode ``objective`` among them) and each episode's reward per step."""
    return validation_metrics(roll, objective), episode_stats(roll).reward_per_step


def heldout_figures(
    policy: Any, make_env: Any, vehicle: str, episodes: int, actuators: str, objective: Objective
) -> tuple[dict[str, float], np.ndarray]:
    """``policy`` on the held-out episodes (seeds 30 000 + k) of ``vehicle`` in
    ``make_env(n, vehicle=..., scenario="random", randomize_vehicle=True, actuators=...)``:
    its figures and each episode's reward per step."""
    from fourws_gym.evaluation import rollout

    seeds = [HELDOUT_SEED + k for k in range(episodes)]
    env = make_env(episodes, vehicle=vehicle, scenario="random", randomize_vehicle=True, actuators=actuators)
    try:
        return figures(rollout(policy, env, seed=seeds), objective)
    finally:
        env.close()


def compare(agent_path: str | Path, vehicle: str = "sedan", episodes: int = 256) -> dict[str, Any]:
    """Agent and AnalyticFourWS on the same held-out episodes of ``vehicle``."""
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.envs import FourWSVectorEnv

    agent = load_agent(agent_path)
    objective = objective_of(agent)
    actuators = "front_rear"
    if agent.config is not None:
        actuators = agent.config.env_kwargs.get("actuators", actuators)
    a, a_ep = heldout_figures(agent, agent.make_env, vehicle, episodes, actuators, objective)
    base = AnalyticFourWS(vehicle, actuators)
    b, b_ep = heldout_figures(base, FourWSVectorEnv, vehicle, episodes, actuators, objective)
    d = a_ep - b_ep
    return {
        "vehicle": vehicle,
        "episodes": episodes,
        "objective_weights": {"cost_weight": objective.cost_weight, "spin_weight": objective.spin_weight},
        "agent": a,
        "AnalyticFourWS": b,
        "reward_difference": float(d.mean()),
        "reward_difference_se": float(d.std(ddof=1) / np.sqrt(len(d))),
    }


def cell(m: dict[str, float]) -> str:
    """reward / outside / spins / yaw RMSE / objective of one side of :func:`compare`."""
    return (
        f"{m['mean_reward']:.4f} / {100 * m['time_outside']:.1f} % / {100 * m['spin_rate']:.1f} % / "
        f"{m['yaw_rmse']:.4f} / {m['objective']:.4f}"
    )


def select(agents: Sequence[str | Path], vehicles: Sequence[str], episodes: int = 256) -> list[dict[str, Any]]:
    """Each agent's objective on the held-out episodes of each vehicle and its mean over the
    vehicles, best first (ties: the earlier agent). The baseline's is the same for every
    agent on a vehicle; it is reported under ``AnalyticFourWS``."""
    weights = {str(p): objective_of(load_agent(p)) for p in agents}
    if len(set(weights.values())) > 1:
        raise ValueError(
            "--select ranks agents by one objective, but they were trained on different ones: "
            + ", ".join(f"{p}: {w}" for p, w in weights.items())
        )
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


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_agent(p)
    p.add_argument("--select", action="store_true", help="rank the --agent list by the held-out objective")
    p.add_argument("--episodes", type=int, default=256, help="held-out episodes per vehicle (default 256)")
    add_vehicle(p, DEFAULT_VEHICLES)
    add_out(p, None, "also write heldout.json into this folder")
    return p


def run(args: argparse.Namespace) -> int:
    vehicles = args.vehicle or list(DEFAULT_VEHICLES)
    if not args.agent:
        raise ValueError("give --agent PATH (repeat it with --select)")
    if args.episodes < 2:
        raise ValueError(f"--episodes={args.episodes} must be >= 2 (the paired standard error needs two)")
    if args.select:
        out: Any = select(args.agent, vehicles, args.episodes)
        print("| rank | agent | " + " | ".join(f"objective, {v}" for v in vehicles) + " | mean |")
        print("|---:|---|" + "---:|" * (len(vehicles) + 1))
        base = out[0]["AnalyticFourWS"]
        print("| - | AnalyticFourWS | " + " | ".join(f"{base[v]:.4f}" for v in vehicles)
              + f" | {np.mean([base[v] for v in vehicles]):.4f} |")
        for i, r in enumerate(out, 1):
            print(f"| {i} | {r['agent']} | " + " | ".join(f"{r['objective'][v]:.4f}" for v in vehicles)
                  + f" | {r['mean_objective']:.4f} |")
    else:
        if len(args.agent) != 1:
            raise ValueError(f"{len(args.agent)} --agent given: compare one, or rank several with --select")
        out = [compare(args.agent[0], v, args.episodes) for v in vehicles]
        print("| vehicle | agent: reward / outside / spins / yaw RMSE / objective | AnalyticFourWS "
              "| reward difference |")
        print("|---|---|---|---|")
        for r in out:
            print(
                f"| {r['vehicle']} | {cell(r['agent'])} | {cell(r['AnalyticFourWS'])} | "
                f"{r['reward_difference']:+.4f} +- {r['reward_difference_se']:.4f} |"
            )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "heldout.json").write_text(json.dumps(out, indent=1))
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws heldout") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.eval.heldout"))
