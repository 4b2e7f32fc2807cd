"""Run directories and their records, shared by every training backend.

``runs/<env>__<algo>__<seed>__<time>/`` holds ``config.yaml`` (the resolved config),
``meta.json`` (:class:`SessionRecord`: command, wall-clock, versions and machine of every
session), ``eval.csv`` (one validation per row), ``learning_curve.png``, ``best/``,
``final/`` and ``checkpoints/``. Every file that a kill could leave half-written is written
through :func:`atomic_path`.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import platform
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "SessionRecord",
    "append_eval_row",
    "atomic_path",
    "atomic_write_text",
    "new_run_dir",
    "plot_learning_curve",
    "rewind_records",
    "versions",
]

VERSIONED = ("fourws-gym", "numpy", "numba", "gymnasium", "torch", "stable-baselines3", "sb3-contrib", "ray")


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; moved onto ``path`` in one
    ``os.replace`` when the block ends without an error (a kill leaves the old file). The
    temporary name keeps ``path``'s suffix (``np.savez`` appends ``.npz`` otherwise)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def new_run_dir(root: Path, env_id: str, algo: str, seed: int) -> Path:
    """A new ``root/<env_id>__<algo>__<seed>__<time>[-k]`` with its ``checkpoints/``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = Path(root) / f"{env_id}__{algo}__{seed}__{stamp}"
    k = 1
    while run.exists():
        run = Path(root) / f"{env_id}__{algo}__{seed}__{stamp}-{k}"
        k += 1
    (run / "checkpoints").mkdir(parents=True)
    return run


def cpu_model() -> str:
    """The CPU's model name (Linux: ``/proc/cpuinfo``; elsewhere ``platform.processor()``), or
    "unknown"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, Any]:
    """The machine a session runs on: platform, usable CPUs and the CPU's model."""
    return {"platform": platform.platform(), "cpus": os.cpu_count(), "cpu": cpu_model()}


def versions() -> dict[str, str]:
    """Versions of Python and of the distributions a run depends on (by distribution name)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in VERSIONED:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "not installed"
    return out


def append_eval_row(run: Path, timesteps: int, res: dict[str, float]) -> None:
    """One validation's row in ``run/eval.csv`` (the header with the first row)."""
    path = run / "eval.csv"
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["timesteps", *res])
        if new:
            w.writeheader()
        w.writerow({"timesteps": timesteps, **res})


def rewind_records(run: Path, num_timesteps: int) -> None:
    """Before a resume: drop what the killed process recorded after the checkpoint (the
    resumed run redoes it identically): ``eval.csv`` rows past it and a newer ``best/``."""
    path = run / "eval.csv"
    if path.exists():
        with path.open() as fh:
            rows = list(csv.DictReader(fh))
        if rows:
            keep = [r for r in rows if int(r["timesteps"]) <= num_timesteps]
            with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(keep)
    best = run / "best" / "state.json"
    if best.exists() and int(json.loads(best.read_text())["num_timesteps"]) > num_timesteps:
        shutil.rmtree(run / "best")


def plot_learning_curve(run: Path) -> Path | None:
    """``learning_curve.png`` from ``eval.csv`` (validation reward and time outside S_c)."""
    path = run / "eval.csv"
    if not path.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return None
    t = [int(r["timesteps"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(t, [float(r["mean_reward"]) for r in rows], marker="o")
    ax[0].set_xlabel("timesteps")
    ax[0].set_ylabel("validation mean reward per step")
    ax[1].plot(t, [100 * float(r["time_outside"]) for r in rows], marker="o", color="C3")
    ax[1].set_xlabel("timesteps")
    ax[1].set_ylabel("validation time outside S_c [%]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(run.name, fontsize=9)
    fig.tight_layout()
    out = run / "learning_curve.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


class SessionRecord:
    """This process's entry in ``run/meta.json`` (one entry per session: the first run and each
    resume): command, start time, wall-clock, versions, machine and whether it ended.

    The entry is written when the session starts and its wall-clock is brought up to date every
    ``heartbeat_s`` seconds by a daemon thread (atomic replace), so a session killed with
    SIGKILL keeps its record, with ``"ended": false`` and its wall-clock to within
    ``heartbeat_s``.

    :param run: the run directory
    :param command: the command line of this session
    :param heartbeat_s: seconds between updates of the wall-clock [s]
    """

    def __init__(self, run: Path, command: str, heartbeat_s: float = 30.0) -> None:
        self.run, self.t0 = run, time.time()
        self.path = run / "meta.json"
        meta = json.loads(self.path.read_text()) if self.path.exists() else {"sessions": []}
        self.index = len(meta["sessions"])
        meta["sessions"].append({
            "command": command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "wall_clock_s": 0.0,
            "ended": False,
            "versions": versions(),
            "machine": machine(),
        })
        self._lock = threading.Lock()
        self._write(meta)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, args=(heartbeat_s,), daemon=True)
        self._thread.start()

    def _write(self, meta: dict[str, Any]) -> None:
        meta["wall_clock_s"] = round(sum(s["wall_clock_s"] for s in meta["sessions"]), 1)
        atomic_write_text(self.path, json.dumps(meta, indent=1))

    def _update(self, ended: bool) -> None:
        with self._lock:
            meta = json.loads(self.path.read_text())
            entry = meta["sessions"][self.index]
            entry["wall_clock_s"] = round(time.time() - self.t0, 1)
            entry["ended"] = ended
            self._write(meta)

    def _beat(self, heartbeat_s: float) -> None:
        while not self._stop.wait(heartbeat_s):
            self._update(ended=False)

    def close(self) -> None:
        """Stop the heartbeat and record the session as ended."""
        self._stop.set()
        self._thread.join()
        self._update(ended=True)
