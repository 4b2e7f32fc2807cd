"""Trained stable-baselines3 agents as policies: the model plus the observation normalization
it was trained with, behind the SB3 ``predict`` interface."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.rundir import atomic_write_text
from agents.sb3.args import ALGORITHMS, algo_class

__all__ = ["NormalizedPolicy", "find_model", "load_sb3_policy", "save_normalization"]


def save_normalization(vecnormalize: Any, path: Path) -> None:
    """Write a VecNormalize's observation statistics as plain JSON (version-robust)."""
    rms = vecnormalize.obs_rms
    atomic_write_text(
        path,
        json.dumps(
            {
                "mean": np.asarray(rms.mean).tolist(),
                "var": np.asarray(rms.var).tolist(),
                "clip_obs": float(vecnormalize.clip_obs),
                "epsilon": float(vecnormalize.epsilon),
            }
        ),
    )


class NormalizedPolicy:
    """An SB3 model plus the observation normalization it was trained with.

    :param model: an SB3 algorithm (``predict``)
    :param normalization: dict with mean, var, clip_obs, epsilon, or None
    :param name: label for reports
    """

    def __init__(self, model: Any, normalization: dict[str, Any] | None, name: str = "agent") -> None:
        self.model = model
        self.name = name
        self._mean: np.ndarray | None
        if normalization is not None:
            self._mean = np.asarray(normalization["mean"], dtype=np.float32)
            self._std = np.sqrt(np.asarray(normalization["var"], dtype=np.float32) + normalization["epsilon"])
            self._clip = float(normalization["clip_obs"])
        else:
            self._mean = None

    @classmethod
    def from_vec_normalize(cls, model: Any, env: Any) -> NormalizedPolicy:
        """The model with the statistics of the training env's VecNormalize (if it has one)."""
        from stable_baselines3.common.vec_env import VecNormalize

        norm = None
        if isinstance(env, VecNormalize):
            rms: Any = env.obs_rms  # a RunningMeanStd (a dict only for Dict observation spaces)
            norm = {"mean": rms.mean, "var": rms.var, "clip_obs": env.clip_obs, "epsilon": env.epsilon}
        return cls(model, norm)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self._mean is None:
            return obs
        return np.clip((obs - self._mean) / self._std, -self._clip, self._clip).astype(np.float32)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = self.normalize(np.asarray(observation, dtype=np.float32))
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32), state


def find_model(path: Path) -> tuple[Path, Path | None, str, dict[str, Any]]:
    """(model file, normalization json or None, algo, training config) for a run or agent
    directory (``model.zip``, ``best/`` or ``final/``) or a model file."""
    import yaml

    if path.is_dir():
        for cand in (path / "model.zip", path / "best" / "model.zip", path / "final" / "model.zip"):
            if cand.exists():
                path = cand
                break
        else:
            raise ValueError(f"{path}: no model.zip (nor best/ or final/model.zip) in it")
    if not path.exists():
        raise ValueError(f"agent {path} does not exist")
    norm = path.parent / "normalization.json"
    algo = None
    config: dict[str, Any] = {}
    for cfg in (path.parent / "config.yaml", path.parent.parent / "config.yaml"):
        if cfg.exists():
            config = yaml.safe_load(cfg.read_text()) or {}
            algo = str(config.get("algo", "")).lower()
            break
    if algo not in ALGORITHMS:
        algo = _sniff_algo(path)
    return path, (norm if norm.exists() else None), algo, config


def _sniff_algo(path: Path) -> str:
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    policy_class = str(data.get("policy_class", {}).get(":serialized:", "")) + json.dumps(data.get("policy_class"))
    policy_class = policy_class.lower()
    return "tqc" if "tqc" in policy_class else ("sac" if "sac" in policy_class else "ppo")


def load_sb3_policy(path: Path, name: str | None = None) -> tuple[NormalizedPolicy, dict[str, Any], str]:
    """(policy, its training config as a mapping, its label) of an SB3 agent at ``path``."""
    model_path, norm_path, algo, config = find_model(path)
    model = algo_class(algo).load(model_path, device="cpu")
    norm = json.loads(norm_path.read_text()) if norm_path else None
    label = name or model_path.parent.name
    return NormalizedPolicy(model, norm, label), config, label
