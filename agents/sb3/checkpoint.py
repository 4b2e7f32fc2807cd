"""Checkpoints that resume a training run exactly as if it had never stopped.

A checkpoint is written between two updates (at the start of a rollout) and holds everything
the run needs to continue: the model (policy, optimizer, SB3's counters and last observation),
VecNormalize's statistics and running returns, VecMonitor's episode counters, the complete
state of every env layer that can give one (``get_state``/``set_state``: FourWS-v0's vector
env and its task core, :class:`fourws_gym.wrappers.ResidualAction`; any other Gymnasium
wrapper's attributes by pickle), the RNG states (torch, numpy, Python), the callbacks' state
and, for SAC, the replay buffer. Counter-based noise makes the env part small: the sensors'
and the curriculum's random numbers are functions of (seed, episode, step).

Atomic: each checkpoint is written into a temporary directory, every file is checksummed in
its ``state.json``, and the directory is renamed into place in one ``os.rename``; a kill at
any instant leaves the newest complete checkpoint usable (:func:`latest_checkpoint` ignores
partial ones). A damaged file gives a ``ValueError`` naming it and saying what to do.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import random
import shutil
import signal
from pathlib import Path
from typing import Any

import numpy as np

from agents.sb3.policy import save_normalization

__all__ = [
    "CheckpointError", "env_state", "latest_checkpoint", "load_checkpoint", "save_checkpoint", "verify_checkpoint",
]

STATE = "state.json"
FORMAT = 2
# fault injection for the tests: kill this process with SIGKILL in the middle of the k-th
# checkpoint save (after its model file is written, before the directory is renamed)
KILL_IN_SAVE_ENV = "FOURWS_TEST_KILL_IN_SAVE"
_saves = 0


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (missing or damaged file)."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _chain(env: Any) -> list[Any]:
    """The SB3 wrappers (VecNormalize, VecMonitor, the adapter) and then the Gymnasium layers
    of a training env, outermost first."""
    out = []
    e = env
    while e is not None:
        out.append(e)
        nxt = getattr(e, "venv", None)
        e = nxt if nxt is not None else getattr(e, "env", None)
    return out


_SKIP = {"env", "venv", "observation_space", "action_space", "single_observation_space",
         "single_action_space", "metadata", "spec", "_metadata", "class_attributes"}


def env_state(env: Any) -> tuple[list[Any], bool]:
    """(per-layer states, exact): each layer's ``get_state()``, or for a plain wrapper its
    picklable attributes; ``exact`` is False when a layer's state could not be captured."""
    from gymnasium.vector import SyncVectorEnv
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    states: list[Any] = []
    exact = True
    for layer in _chain(env):
        if isinstance(layer, VecNormalize):
            # statistics are saved with VecNormalize.save; its load (set_venv) zeroes the
            # running discounted returns, so they are kept here
            states.append({"returns": layer.returns.copy()})
        elif isinstance(layer, VecMonitor):
            states.append({k: getattr(layer, k) for k in ("episode_returns", "episode_lengths", "episode_count")})
        elif hasattr(layer, "get_state"):
            states.append(layer.get_state())
        elif isinstance(layer, SyncVectorEnv):
            states.append(None)
            exact = False
        else:
            attrs = {}
            for k, v in vars(layer).items():
                if k in _SKIP:
                    continue
                try:
                    pickle.dumps(v)
                except Exception:
                    exact = False
                    continue
                attrs[k] = v
            states.append({"__attrs__": attrs})
    return states, exact


def restore_env_state(env: Any, states: list[Any]) -> None:
    """Apply :func:`env_state`'s result to an env stack built the same way."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    layers = _chain(env)
    if len(layers) != len(states):
        raise CheckpointError(
            f"the checkpoint's env has {len(states)} layers, this run's {len(layers)}: the run's wrappers changed"
        )
    for layer, st in zip(layers, states):
        if st is None:
            continue
        if isinstance(layer, VecMonitor | VecNormalize):
            for k, v in st.items():
                setattr(layer, k, v)
        elif hasattr(layer, "set_state"):
            layer.set_state(st)
        elif isinstance(st, dict) and "__attrs__" in st:
            for k, v in st["__attrs__"].items():
                setattr(layer, k, v)


def save_checkpoint(
    model: Any, env: Any, target: Path, *, with_buffer: bool, callbacks: dict[str, Any] | None = None,
    keep: int | None = None,
) -> Path:
    """Write the run's full state into ``target`` atomically.

    :param model: the SB3 algorithm
    :param env: its (VecNormalize-wrapped) training env
    :param target: the checkpoint directory to create (replaced if it exists)
    :param with_buffer: also save SAC's replay buffer
    :param callbacks: the callbacks' state (JSON-serializable)
    :param keep: prune sibling checkpoints with the same name prefix to the newest ``keep``
    """
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    global _saves
    _saves += 1
    target = Path(target)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    model.save(tmp / "model.zip")
    if os.environ.get(KILL_IN_SAVE_ENV) == str(_saves):
        os.kill(os.getpid(), signal.SIGKILL)
    vn = env if isinstance(env, VecNormalize) else None
    if vn is not None:
        vn.save(str(tmp / "vecnormalize.pkl"))
        save_normalization(vn, tmp / "normalization.json")
    if with_buffer and getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(tmp / "replay_buffer.pkl")
    states, exact = env_state(env)
    # SB3 draws minibatch permutations from numpy's global generator, actions from torch's
    rng = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}  # noqa: NPY002
    with (tmp / "env_state.pkl").open("wb") as fh:
        pickle.dump({"env": states, "rng": rng}, fh)
    files = {p.name: _sha256(p) for p in sorted(tmp.iterdir())}
    state = {
        "format": FORMAT,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "exact": exact,
        "callbacks": callbacks or {},
        "files": files,
    }
    (tmp / STATE).write_text(json.dumps(state, indent=1))
    with (tmp / STATE).open("rb") as fh:
        os.fsync(fh.fileno())
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        target.rename(old)
    tmp.rename(target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    if keep is not None:
        prefix = target.name.rsplit("_", 1)[0] + "_"
        mine = sorted(
            (n, d) for d in target.parent.iterdir()
            if d.is_dir() and d.name.startswith(prefix) and (n := _timesteps(d)) is not None
        )
        for _, d in mine[:-keep]:
            shutil.rmtree(d, ignore_errors=True)
    return target


def _timesteps(d: Path) -> int | None:
    """The checkpoint's step count; None if it is incomplete or was pruned meanwhile."""
    try:
        state = json.loads((d / STATE).read_text())
        return int(state["num_timesteps"]) if isinstance(state, dict) and "files" in state else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def latest_checkpoint(run: Path) -> Path | None:
    """The complete checkpoint with the most timesteps in ``run/checkpoints`` (temporary and
    partial directories of a kill during a save are ignored, and so is a checkpoint that a
    running training prunes while this looks: safe to call on a live run)."""
    root = Path(run) / "checkpoints"
    try:
        dirs = [d for d in root.iterdir() if d.is_dir() and not d.name.startswith(".")]
    except OSError:
        return None
    steps = [(n, d) for d in dirs if (n := _timesteps(d)) is not None]
    return max(steps, key=lambda x: x[0])[1] if steps else None


def verify_checkpoint(ckpt: Path) -> dict[str, Any]:
    """The checkpoint's state after checking every file against its checksum; a
    :class:`CheckpointError` naming the damaged file and what to do otherwise."""
    what = "delete this checkpoint directory to resume from the one before it, or start the run again"
    try:
        state = json.loads((ckpt / STATE).read_text())
    except OSError as exc:
        raise CheckpointError(f"{ckpt / STATE}: cannot be read ({exc}); {what}") from exc
    except ValueError as exc:
        raise CheckpointError(f"{ckpt / STATE}: not valid JSON ({exc}); {what}") from exc
    if not isinstance(state, dict) or "files" not in state or "num_timesteps" not in state:
        raise CheckpointError(f"{ckpt / STATE}: not a checkpoint state file; {what}")
    for name, digest in state["files"].items():
        path = ckpt / name
        if not path.exists():
            raise CheckpointError(f"{path}: missing; {what}")
        if path.stat().st_size == 0 or _sha256(path) != digest:
            raise CheckpointError(f"{path}: damaged (empty, truncated or changed since it was written); {what}")
    return state


def load_checkpoint(ckpt: Path, cls: Any, env: Any, **load_kwargs: Any) -> tuple[Any, Any, dict[str, Any]]:
    """(model, env, state) from a checkpoint: the VecNormalize statistics are loaded onto
    ``env``'s inner env, the model onto it, then the env layers' states and the RNG states are
    restored (after SB3's load, which reseeds). ``state`` holds the callbacks' state.

    :param ckpt: the checkpoint directory
    :param cls: the SB3 algorithm class
    :param env: a freshly built training env of the same config
    """
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    state = verify_checkpoint(ckpt)
    if isinstance(env, VecNormalize):
        path = ckpt / "vecnormalize.pkl"
        if not path.exists():
            raise CheckpointError(f"{path}: missing (the run normalizes observations); start the run again")
        try:
            env = VecNormalize.load(str(path), env.venv)
        except Exception as exc:
            raise CheckpointError(f"{path}: cannot be loaded ({exc}); start the run again") from exc
    try:
        model = cls.load(ckpt / "model.zip", env=env, device="cpu", force_reset=False, **load_kwargs)
    except Exception as exc:
        raise CheckpointError(
            f"{ckpt / 'model.zip'}: cannot be loaded ({exc}); delete {ckpt} to resume from an earlier checkpoint"
        ) from exc
    if (ckpt / "replay_buffer.pkl").exists():
        model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    with (ckpt / "env_state.pkl").open("rb") as fh:
        extra = pickle.load(fh)
    restore_env_state(env, extra["env"])
    rng = extra["rng"]
    torch.set_rng_state(rng["torch"])
    np.random.set_state(rng["numpy"])  # noqa: NPY002
    random.setstate(rng["python"])
    return model, env, state
