"""An ES generation on every core: the population split into slices of members, each slice
driven by its own process with its own vector env.

numba's threads run the task kernel in parallel, but the rest of a generation (the
residual MLP, the AnalyticFourWS base, the fork bookkeeping) runs on one Python thread, so
on 2 cores a threaded generation runs ~1.4x as fast as on one. A slice of the members is
a complete generation of its own: every member's rows depend on its parameters and the
episodes only (:func:`agents.es.fitness.forked_rollouts`), so the slices, each on one core
with one numba thread, give every member's rows bit for bit what one process gives, and the
training the same parameters whatever the number of processes.

The workers are forked from the training process at the first generation (its kernels are
compiled by then, so a worker compiles nothing) and end when it closes the pool or dies (a
worker waiting for work sees the pipe close).
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from agents.common.config import TrainConfig
from agents.common.objective import Objective
from agents.es.policy import Gate
from agents.es.settings import ESSettings

__all__ = ["FitnessPool", "default_workers", "member_slices"]


def default_workers() -> int:
    """The processes an ES generation uses by default: numba's thread count (``NUMBA_NUM_THREADS``
    or ``numba.set_num_threads``; the usable cores unless set), so one setting chooses how many
    cores every part of the package uses."""
    import numba

    return int(numba.get_num_threads())


def member_slices(population: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous member ranges [lo, hi) of near-equal size, at most one per member."""
    w = max(1, min(int(workers), population))
    edges = [round(k * population / w) for k in range(w + 1)]
    return [(edges[k], edges[k + 1]) for k in range(w)]


def _worker(conn: Connection, cfg: TrainConfig, num_envs: int) -> None:
    """A worker's loop: build the slice's env stack, then drive one generation per request."""
    import numba

    from agents.common.validation import make_env
    from agents.es.fitness import forked_rollouts

    numba.set_num_threads(1)
    env = None
    try:
        while True:
            try:
                job = conn.recv()
            except (EOFError, OSError):  # the training process closed the pool or died
                return
            if job is None:
                return
            try:
                if env is None:
                    env = make_env(cfg, num_envs)
                conn.send(("ok", forked_rollouts(env, *job)))
            except Exception as exc:  # reported to the training process
                conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    finally:
        if env is not None:
            env.close()
        conn.close()


class FitnessPool:
    """:func:`~agents.es.fitness.population_fitness_forked` with the members split over
    ``workers`` processes (the calling process drives the first slice): the same results bit
    for bit, whatever ``workers`` is.

    :param cfg: the run's config (an ``algo: es`` one; its env stack must allow
        :func:`~agents.es.fitness.can_fork`)
    :param population: members per generation
    :param episodes: episodes per member and generation
    :param workers: processes, the calling one included (at most ``population``)
    """

    def __init__(self, cfg: TrainConfig, population: int, episodes: int, workers: int) -> None:
        from agents.common.validation import make_env

        if workers < 1:
            raise ValueError(f"workers={workers} must be at least 1")
        self.cfg = cfg
        self.population = population
        self.episodes = episodes
        self.slices = member_slices(population, workers)
        lo, hi = self.slices[0]
        self.env: Any = make_env(cfg, (hi - lo) * episodes)
        self._conns: list[Connection] = []
        self._procs: list[Any] = []

    @property
    def workers(self) -> int:
        return len(self.slices)

    def _start(self) -> None:
        ctx = mp.get_context("fork")
        for lo, hi in self.slices[1:]:
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker, args=(child, self.cfg, (hi - lo) * self.episodes), daemon=True,
                name=f"fourws-es-worker-{lo}-{hi}",
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def __call__(
        self, thetas: np.ndarray, mu: np.ndarray, sd: np.ndarray, s: ESSettings, n_act: int, seeds: np.ndarray,
        gate: Gate | None = None, objective: Objective | None = None,
    ) -> dict[str, np.ndarray]:
        """One generation's fitness (:func:`~agents.es.fitness.population_fitness_forked`)."""
        import numba

        from agents.es.fitness import fitness_of_rollouts, forked_rollouts

        if len(thetas) != self.population or len(seeds) != self.episodes:
            raise ValueError(
                f"this pool drives {self.population} members x {self.episodes} episodes, got "
                f"{len(thetas)} x {len(seeds)}"
            )
        if self.workers > 1 and not self._procs:
            self._start()
        for k, (conn, (lo, hi)) in enumerate(zip(self._conns, self.slices[1:])):
            try:
                conn.send((thetas[lo:hi], mu, sd, s, n_act, seeds, gate))
            except OSError as exc:
                raise self._died(k) from exc
        lo, hi = self.slices[0]
        threads = numba.get_num_threads()
        numba.set_num_threads(1)  # the other cores run the other slices
        try:
            parts = [forked_rollouts(self.env, thetas[lo:hi], mu, sd, s, n_act, seeds, gate)]
        finally:
            numba.set_num_threads(threads)
        for k, conn in enumerate(self._conns):
            try:
                status, value = conn.recv()
            except (EOFError, OSError) as exc:
                raise self._died(k) from exc
            if status != "ok":
                raise RuntimeError(f"ES worker {k + 1} (members {self.slices[k + 1]}) failed: {value}")
            parts.append(value)
        rows: dict[str, Any] = {k: np.concatenate([p[k] for p in parts]) for k in ("rew", "cost", "steps", "spin")}
        rows["simulated"] = sum(float(part["simulated"]) for part in parts)
        return fitness_of_rollouts(rows, self.population, self.episodes, s, objective)

    def _died(self, k: int) -> RuntimeError:
        proc = self._procs[k]
        proc.join(timeout=5)
        return RuntimeError(
            f"ES worker {k + 1} (members {self.slices[k + 1]}) died (exit code {proc.exitcode}); "
            "resume the run from its last checkpoint"
        )

    @property
    def processes(self) -> list[Any]:
        """The worker processes (started at the first generation; the calling process not included)."""
        return list(self._procs)

    def close(self) -> None:
        """Stop the workers and close the envs (idempotent)."""
        for conn in self._conns:
            try:
                conn.send(None)
            except OSError:
                pass
            conn.close()
        for proc in self._procs:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.kill()
        self._conns, self._procs = [], []
        if self.env is not None:
            self.env.close()
            self.env = None

    def __enter__(self) -> FitnessPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
