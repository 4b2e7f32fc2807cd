"""Load trained agents: their policy (SB3 ``predict`` interface) and the env stack they were
trained on.

    agent = load_agent("agents/pretrained/es_residual_multicar_sedan")  # policy + its env stack
    env = agent.make_env(64, vehicle="4wdev", scenario="fmvss126_swd")  # wrappers as trained
    rollout(agent.policy, env, seed=0)

    policy = load_policy("agents/pretrained/es_residual_multicar_sedan")  # on FourWS-v0's observation
    action, _ = policy.predict(obs)

An agent trained with Gymnasium wrappers (observation, reward, residual) acts on the
observations of its env stack: :func:`load_agent` rebuilds that stack (its ``make_env``)
from the training config, and the benchmark evaluates every agent through it.
:func:`load_policy` returns a policy on FourWS-v0's own observation (a residual agent is
composed with its AnalyticFourWS base by the same formula); it refuses agents whose
wrappers change the observation. Formats: an ES residual (``policy.npz``,
:mod:`agents.es.policy`), an SB3 model (``model.zip``, :mod:`agents.sb3.policy`), an RLlib
policy exported to a ``.pt`` file (:mod:`agents.ray.policy`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.common.envs import make_vec_env
from fourws_gym.mirror import MirrorSymmetricPolicy

__all__ = ["PRETRAINED", "Agent", "load_agent", "load_policy"]

PRETRAINED = Path(__file__).resolve().parent / "pretrained"
"""The shipped agents (package data: an installed ``agents`` has them too)."""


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
    from agents.common.config import parse_train_config

    return parse_train_config(config, where) if config else None


def load_agent(path: str | Path, symmetric: bool | None = None, name: str | None = None) -> Agent:
    """Load a trained agent (SB3 zip with its normalization and training config, an ES
    residual's ``policy.npz`` (:mod:`agents.es.policy`) with its config, or an exported RLlib
    ``.pt``) with the env stack it was trained on.

    :param path: directory or model file
    :param symmetric: wrap in :class:`~fourws_gym.mirror.MirrorSymmetricPolicy` (None: as
        the training config says)
    :param name: label (default: the directory name)
    """
    path = Path(path)
    from agents.ray.policy import is_rllib_agent

    if not (path / "model.zip").exists() and is_rllib_agent(path):
        from agents.ray.policy import load_rllib_policy

        policy: Any = load_rllib_policy(path)
        if symmetric:
            policy = MirrorSymmetricPolicy(policy)
        return Agent(name or path.stem, policy, None)
    from agents.es.policy import MLPResidual, find_es_policy

    es_dir = find_es_policy(path)
    if es_dir is not None:
        import yaml

        cfg_path = next((c for c in (es_dir / "config.yaml", es_dir.parent / "config.yaml") if c.exists()), None)
        if cfg_path is None:
            raise ValueError(f"{es_dir}: an ES policy needs its training config.yaml (residual scale and base)")
        config = yaml.safe_load(cfg_path.read_text()) or {}
        # mirror-symmetric by construction: no wrapper needed
        return Agent(name or es_dir.name, MLPResidual.load(es_dir), _train_config(config, str(es_dir)))
    from agents.sb3.policy import load_sb3_policy

    policy, config, label = load_sb3_policy(path, name)
    if symmetric if symmetric is not None else bool(config.get("symmetric", False)):
        policy = MirrorSymmetricPolicy(policy)
    return Agent(label, policy, _train_config(config, label))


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
            "load it with agents.loading.load_agent and evaluate it on agent.make_env(...)"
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
