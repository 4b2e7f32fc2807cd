"""Env steps per second sampled by RLlib env runners on FourWS-v0, for 1 and 2 runners.

    fourws throughput-rllib [--runners 1 2] [--num-envs-per-env-runner 256]
        [--rollout-fragment-length 64] [--repeats 5] [--num-cpus N | --address ADDR]
        [--out agents/results/throughput_rllib.json]

One PPO algorithm with max(--runners) remote env runners is built (the runners exactly as
``agents.ray.train`` builds them: native vector env, ``vector_entry_point``); every runner
samples once to warm up (numba compilation, first reset). Then, ``--repeats`` times, for each
K in --runners the first K runners call ``sample()`` at once: a round's throughput is the env
steps they sampled divided by its wall time. K = 1 and K = 2 rounds alternate, so both see
the same machine load; the table shows medians. Only the
step counts travel back to the driver, so this is the runners' sampling rate (policy
inference with exploration included, learning and episode transfer excluded). For
reference it also times the bare vector env (random actions, no RLlib) with the same number
of cars in this process.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from agents.common.cli import add_out, parser, run_main
from agents.ray.train import RLlibTrainConfig, build_algo_config, config_from_dict, init_ray

__all__ = ["bare_env_throughput", "main", "runner_throughput"]


def bare_env_throughput(num_envs: int, steps: int = 200, **env_kwargs: Any) -> float:
    """Env steps/s of ``FourWSVectorEnv`` alone (random actions), in this process."""
    from fourws_gym.envs import FourWSVectorEnv

    env = FourWSVectorEnv(num_envs, **env_kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n_act = int(np.prod(env.single_action_space.shape or ()))
    acts = rng.uniform(-1, 1, (steps, num_envs, n_act))
    acts = acts.astype(np.float32)
    for a in acts[:10]:
        env.step(a)
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    return steps * num_envs / (time.perf_counter() - t)


def _sample_count(runner: Any) -> int:
    return int(sum(len(e) for e in runner.sample()))


def runner_throughput(cfg: RLlibTrainConfig, runners: list[int], repeats: int
                      ) -> list[dict[str, Any]]:
    """Median env steps/s of k runners sampling together, for each k in ``runners``.

    One algorithm with ``max(runners)`` remote env runners; each round samples once on the
    first k runners for every k in turn, so all counts share the same processes and the
    same moments of machine load (interleaved rounds, medians).
    """
    algo = build_algo_config(replace(cfg, num_env_runners=max(runners))).build_algo()
    rates: dict[int, list[float]] = {k: [] for k in runners}
    steps: dict[int, list[int]] = {k: [] for k in runners}
    try:
        group = algo.env_runner_group
        ids = sorted(group.healthy_env_runner_ids())
        group.foreach_env_runner(_sample_count, local_env_runner=False)  # warm-up
        for _ in range(repeats):
            for k in runners:
                t = time.perf_counter()
                counts = group.foreach_env_runner(_sample_count, local_env_runner=False,
                                                  remote_worker_ids=ids[:k])
                dt = time.perf_counter() - t
                steps[k].append(int(sum(counts)))
                rates[k].append(steps[k][-1] / dt)
    finally:
        algo.stop()
    return [
        {
            "num_env_runners": k,
            "num_envs_per_env_runner": cfg.num_envs_per_env_runner,
            "rollout_fragment_length": cfg.rollout_fragment_length,
            "steps_per_round": int(statistics.median(steps[k])),
            "rounds": rates[k],
            "median_steps_per_s": statistics.median(rates[k]),
        }
        for k in runners
    ]


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    p.add_argument("--runners", type=int, nargs="+", default=[1, 2])
    p.add_argument("--num-envs-per-env-runner", type=int, default=256)
    p.add_argument("--rollout-fragment-length", type=int, default=64)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance")
    p.add_argument("--address", default=None, help="existing Ray cluster (HOST:PORT or auto)")
    add_out(p, None, "also write throughput_rllib.json into this folder")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws throughput-rllib") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(build_parser, lambda a: run(a, " ".join([prog, *argv])), argv, prog)


def run(args: argparse.Namespace, command: str) -> int:
    base = config_from_dict({
        "algo": "ppo",
        "num_envs_per_env_runner": args.num_envs_per_env_runner,
        "rollout_fragment_length": args.rollout_fragment_length,
        # the driver only coordinates here: leave every CPU to the runners
        "num_cpus_for_main_process": 0.0,
        "env_kwargs": {"actuators": "front_rear"},
    }, "<throughput>")
    init_ray(args.address, args.num_cpus)
    import ray

    try:
        bare = bare_env_throughput(args.num_envs_per_env_runner, **base.env_kwargs)
        batch = max(args.runners) * args.num_envs_per_env_runner * args.rollout_fragment_length
        cfg = replace(base, algo_kwargs={"train_batch_size_per_learner": batch})
        results = runner_throughput(cfg, sorted(set(args.runners)), args.repeats)
        for r in results:
            print(f"{r['num_env_runners']} env runner(s): {r['median_steps_per_s']:,.0f} env "
                  f"steps/s (median of {args.repeats}; rounds "
                  f"{[round(x) for x in r['rounds']]})", flush=True)
        cluster = ray.cluster_resources()
    finally:
        ray.shutdown()
    one = next((r for r in results if r["num_env_runners"] == 1), None)
    print()
    print("| env runners | cars per runner | env steps/s sampled (median) | vs 1 runner |")
    print("|---:|---:|---:|---:|")
    for r in results:
        rel = r["median_steps_per_s"] / one["median_steps_per_s"] if one else float("nan")
        print(f"| {r['num_env_runners']} | {r['num_envs_per_env_runner']} | "
              f"{r['median_steps_per_s']:,.0f} | {rel:.2f}x |")
    print(f"\nbare FourWSVectorEnv ({args.num_envs_per_env_runner} cars, random actions, "
          f"no RLlib): {bare:,.0f} env steps/s")
    if args.out:
        import ray as _ray

        out = {
            "command": command,
            "ray_version": _ray.__version__,
            "machine": {"cpus": cluster.get("CPU"), "platform": platform.platform(),
                        "processor": platform.processor()},
            "bare_env_steps_per_s": bare,
            "results": results,
        }
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "throughput_rllib.json").write_text(json.dumps(out, indent=2))
        print(f"wrote {args.out / 'throughput_rllib.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.ray.throughput"))
