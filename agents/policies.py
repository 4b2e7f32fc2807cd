"""Load trained agents as policies with the SB3 ``predict`` interface (observation in, action
out), including the observation normalization they were trained with.

    policy = load_policy("agents/pretrained/es_residual_gated_sedan") # a run/agent directory
    policy = load_policy("runs/.../best/model.zip")           # or a model file next to its stats
    action, _ = policy.predict(obs)

    agent = load_agent("agents/pretrained/es_residual_gated_sedan") # policy + its env stack
    env = agent.make_env(64, vehicle="4wdev", scenario="fmvss126_swd")  # wrappers as trained
    rollout(agent.policy, env, seed=0)

An agent trained with Gymnasium wrappers (observation, reward, residual) acts on the
observations of its env stack: :func:`load_agent` rebuilds that stack (its ``make_env``)
from the training config, and the benchmark evaluates every agent through it.
:func:`load_policy` returns a policy on FourWS-v0's own observation (a residual agent is
composed with its AnalyticFourWS base by the same formula); it refuses agents whose
wrappers change the observation.

A directory or model file of an RLlib agent exported with ``python -m agents.rllib_policy
export`` (a ``.pt`` file) is loaded through :mod:`agents.rllib_policy`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from fourws_gym.mirror import MirrorSymmetricPolicy

__all__ = ["Agent", "NormalizedPolicy", "load_agent", "load_policy", "save_normalization"]

ALGOS = ("ppo", "sac")


def save_normalization(vecnormalize: Any, path: Path) -> None:
    """Write a VecNormalize's observation statistics as plain JSON (version-robust)."""
    rms = vecnormalize.obs_rms
    path.write_text(
        json.dumps(
            {
                "mean": np.asarray(rms.mean).tolist(),
                "var": np.asarray(rms.var).tolist(),
                "clip_obs": float(vecnormalize.clip_obs),
                "epsilon": float(vecnormalize.epsilon),
            }
        )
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


def _find_model(path: Path) -> tuple[Path, Path | None, str, dict[str, Any]]:
    """(model file, normalization json or None, algo, training config) for a directory or
    model file."""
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
            import yaml

            config = yaml.safe_load(cfg.read_text()) or {}
            algo = str(config.get("algo", "")).lower()
            break
    if algo not in ALGOS:
        algo = _sniff_algo(path)
    return path, (norm if norm.exists() else None), algo, config


def _find_es_policy(path: Path) -> Path | None:
    """The directory of an ES policy (``policy.npz``; :mod:`agents.es`) at ``path``, or None."""
    if path.is_file():
        return path.parent if path.name == "policy.npz" else None
    for cand in (path, path / "best", path / "final"):
        if (cand / "policy.npz").exists() and not (cand / "model.zip").exists():
            return cand
    return None


def _sniff_algo(path: Path) -> str:
    import zipfile

    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    policy_class = str(data.get("policy_class", {}).get(":serialized:", "")) + json.dumps(data.get("policy_class"))
    return "sac" if "sac" in policy_class.lower() else "ppo"


class Agent:
    """A trained agent: its policy and the env stack it was trained on.

    :param name: label for reports
    :param policy: the policy (SB3 ``predict``) on the observations of :meth:`make_env`'s env
        (mirror-symmetric when the training config says so)
    :param config: the training config (``None`` for an agent without one: no wrappers)
    """

    def __init__(self, name: str, policy: Any, config: Any) -> None:
        self.name = name
        self.policy = policy
        self.config = config

    def make_env(self, num_envs: int, autoreset_mode: Any = None, **env_kwargs: Any) -> Any:
        """An evaluation vector env (NEXT_STEP autoreset by default) with the agent's reward,
        wrappers and residual base, for the FourWS-v0 arguments ``env_kwargs`` (vehicle,
        scenario lists, actuators...; the rest of the training ``env_kwargs`` apply: sensors,
        EKF, friction estimator, ...)."""
        from gymnasium.vector import AutoresetMode

        from agents.envs import make_vec_env

        mode = AutoresetMode.NEXT_STEP if autoreset_mode is None else autoreset_mode
        if self.config is None:
            return make_vec_env(num_envs, env_kwargs, autoreset_mode=mode)
        drop = ("scenario", "randomize_vehicle", "curriculum")
        base = {k: v for k, v in self.config.env_kwargs.items() if k not in drop}
        return make_vec_env(
            num_envs, {**base, **env_kwargs}, self.config.wrappers, self.config.reward,
            self.config.residual_scale, mode, residual_gains=self.config.residual_gains,
        )

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)


def _train_config(config: dict[str, Any], where: str) -> Any:
    from agents.train import TrainConfig
    from fourws_gym.config import from_dict

    return from_dict(TrainConfig, config, where) if config else None


def load_agent(path: str | Path, symmetric: bool | None = None, name: str | None = None) -> Agent:
    """Load a trained agent (SB3 zip with its normalization and training config, an ES
    residual's ``policy.npz`` (:mod:`agents.es`) with its config, or an exported RLlib
    ``.pt``) with the env stack it was trained on.

    :param path: directory or model file
    :param symmetric: wrap in :class:`~fourws_gym.mirror.MirrorSymmetricPolicy` (None: as
        the training config says)
    :param name: label (default: the directory name)
    """
    path = Path(path)
    from agents.rllib_policy import is_rllib_agent

    if not (path / "model.zip").exists() and is_rllib_agent(path):
        from agents.rllib_policy import load_rllib_policy

        policy: Any = load_rllib_policy(path)
        if symmetric:
            policy = MirrorSymmetricPolicy(policy)
        return Agent(name or path.stem, policy, None)
    es_dir = _find_es_policy(path)
    if es_dir is not None:
        import yaml

        from agents.es import MLPResidual

        cfg_path = next((c for c in (es_dir / "config.yaml", es_dir.parent / "config.yaml") if c.exists()), None)
        if cfg_path is None:
            raise ValueError(f"{es_dir}: an ES policy needs its training config.yaml (residual scale and base)")
        config = yaml.safe_load(cfg_path.read_text()) or {}
        # mirror-symmetric by construction: no wrapper needed
        return Agent(name or es_dir.name, MLPResidual.load(es_dir), _train_config(config, str(es_dir)))
    from stable_baselines3 import PPO, SAC

    model_path, norm_path, algo, config = _find_model(path)
    cls: Any = {"ppo": PPO, "sac": SAC}[algo]
    model = cls.load(model_path, device="cpu")
    norm = json.loads(norm_path.read_text()) if norm_path else None
    policy = NormalizedPolicy(model, norm, name or model_path.parent.name)
    if symmetric if symmetric is not None else bool(config.get("symmetric", False)):
        policy = MirrorSymmetricPolicy(policy)
    return Agent(name or model_path.parent.name, policy, _train_config(config, str(model_path.parent)))


def load_policy(
    path: str | Path, symmetric: bool | None = None, name: str | None = None,
    vehicle: str | None = None, actuators: str | None = None,
) -> Any:
    """Load an agent as a policy on FourWS-v0's own observation, as it was trained and
    validated: mirror-symmetric and/or residual on AnalyticFourWS as its ``config.yaml``
    says (agents with observation-changing wrappers: use :func:`load_agent`; agents trained
    with ``env_kwargs.observe_innovation: true`` need an env made with it, or
    ``load_agent(path).make_env(...)``).

    :param path: directory or model file
    :param symmetric: wrap in :class:`~fourws_gym.mirror.MirrorSymmetricPolicy` (None: as
        the training config says)
    :param name: label (default: the directory name)
    :param vehicle: residual agents: the vehicle their AnalyticFourWS base is built for
        (default: the training vehicle; the first of them for a curriculum over vehicles)
    :param actuators: residual agents: the actuator mode of that base (default: training's)
    """
    agent = load_agent(path, symmetric, name)
    cfg = agent.config
    if cfg is None:
        return agent.policy
    if cfg.wrappers:
        raise ValueError(
            f"{path}: the agent was trained with wrappers {[w.entry_point for w in cfg.wrappers]}; "
            "load it with agents.policies.load_agent and evaluate it on agent.make_env(...)"
        )
    if cfg.residual_scale > 0:
        from fourws_gym.controllers import AnalyticFourWS, recorded_gains
        from fourws_gym.controllers.residual import ResidualPolicy

        trained = cfg.env_kwargs.get("vehicle") or "sedan"
        if isinstance(trained, list):  # a curriculum over nominal vehicles: the first is the default
            trained = trained[0]
        base = AnalyticFourWS(
            vehicle or trained,
            actuators or cfg.env_kwargs.get("actuators", "front_rear"),
            recorded_gains(cfg.residual_gains, "residual_gains"),
        )
        return ResidualPolicy(base, agent.policy, cfg.residual_scale)
    return agent.policy
