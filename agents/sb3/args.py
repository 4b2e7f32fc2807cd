"""Typed, validated stable-baselines3 constructor arguments for training configs.

``algo_kwargs`` of a training config is read into :class:`PPOArgs` or :class:`SACArgs` by the
project's strict loader (:mod:`fourws_gym.config`) before anything is created: unknown
names, wrong types and out-of-range values fail naming the key (``algo_kwargs.gamma=1.5 is
out of range; allowed: 0.0 < algo_kwargs.gamma <= 1.0``). A field left out (None) takes
SB3's default. Learning rates are a positive number or ``"linear:<lr>"`` (linear decay from
lr to 0 over training, SB3's progress-remaining schedule).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from fourws_gym.config import check_choice, check_int, check_range, from_dict

__all__ = [
    "ACTIVATIONS", "ALGORITHMS", "ON_POLICY", "PPOArgs", "PPOLagrangianArgs", "PolicyKwargs", "SACArgs", "TQCArgs",
    "algo_class", "parse_algo_kwargs",
]

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")


def _lr(value: float | str, name: str = "learning_rate") -> Any:
    """A positive learning rate, or "linear:<lr>" (a linear schedule from lr to 0)."""
    if isinstance(value, str):
        kind, _, num = value.partition(":")
        if kind != "linear" or not num:
            raise ValueError(f"{name}={value!r} must be a positive number or 'linear:<lr>' (e.g. 'linear:3e-4')")
        try:
            lr0 = float(num)
        except ValueError:
            raise ValueError(f"{name}={value!r}: {num!r} is not a number") from None
        check_range(name, lr0, 0.0, 1.0, low_inclusive=False)
        return lr0
    return check_range(name, value, 0.0, 1.0, low_inclusive=False)


def _schedule(value: float | str) -> Any:
    if isinstance(value, str):
        lr0 = _lr(value)

        def linear(progress_remaining: float) -> float:
            return progress_remaining * lr0

        return linear
    return float(value)


@dataclass(frozen=True)
class PolicyKwargs:
    """``policy_kwargs`` of SB3's MlpPolicy.

    :param net_arch: hidden layer sizes shared by actor and critic (a list), or separate
        ``{"pi": [...], "vf": [...]}`` (PPO) / ``{"pi": [...], "qf": [...]}`` (SAC)
    :param activation_fn: one of :data:`ACTIVATIONS`
    :param log_std_init: initial log standard deviation of the Gaussian policy
    :param ortho_init: orthogonal initialization (PPO)
    """

    net_arch: list[int] | dict[str, list[int]] | None = None
    activation_fn: str | None = None
    log_std_init: float | None = None
    ortho_init: bool | None = None

    def __post_init__(self) -> None:
        arch = self.net_arch
        layers = arch.values() if isinstance(arch, dict) else [arch] if arch is not None else []
        if isinstance(arch, dict):
            for k in arch:
                check_choice("policy_kwargs.net_arch key", k, ("pi", "vf", "qf"))
        for lay in layers:
            if not isinstance(lay, list) or not lay:
                raise ValueError(f"policy_kwargs.net_arch={arch!r} must be a list of layer sizes or a dict of them")
            for i, size in enumerate(lay):
                check_int(f"policy_kwargs.net_arch[{i}]", size, 1, 4096)
        if self.activation_fn is not None:
            check_choice("policy_kwargs.activation_fn", self.activation_fn, ACTIVATIONS)
        if self.log_std_init is not None:
            check_range("policy_kwargs.log_std_init", self.log_std_init, -10.0, 2.0)

    def to_sb3(self) -> dict[str, Any]:
        import torch.nn as nn

        acts = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "silu": nn.SiLU,
                "gelu": nn.GELU}
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = acts[v] if f.name == "activation_fn" else v
        return out


@dataclass(frozen=True)
class _Common:
    learning_rate: float | str | None = None
    gamma: float | None = None
    use_sde: bool | None = None
    sde_sample_freq: int | None = None
    stats_window_size: int | None = None
    policy_kwargs: PolicyKwargs | None = None

    def _check_common(self) -> None:
        if self.learning_rate is not None:
            _lr(self.learning_rate)
        if self.gamma is not None:
            check_range("gamma", self.gamma, 0.0, 1.0, low_inclusive=False)
        if self.sde_sample_freq is not None:
            check_int("sde_sample_freq", self.sde_sample_freq, -1, 10**9)
        if self.stats_window_size is not None:
            check_int("stats_window_size", self.stats_window_size, 1, 10**6)

    def to_sb3(self) -> dict[str, Any]:
        """The SB3 constructor keyword arguments (SB3 defaults for fields left out)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name == "learning_rate":
                v = _schedule(v)
            elif f.name == "policy_kwargs":
                v = v.to_sb3()
            out[f.name] = v
        return out


@dataclass(frozen=True)
class PPOArgs(_Common):
    """stable-baselines3 PPO arguments (their exact names; see SB3's PPO docs).

    :param n_steps: steps per sub-env per rollout, >= 1
    :param batch_size: minibatch size, in [1, n_steps x n_envs]
    :param n_epochs: epochs per update, >= 1
    :param gae_lambda: GAE lambda in [0, 1]
    :param clip_range: PPO clip range, > 0
    :param clip_range_vf: value clip range, > 0 (None: no value clipping)
    :param normalize_advantage: normalize advantages per minibatch
    :param ent_coef: entropy coefficient, >= 0
    :param vf_coef: value loss coefficient, >= 0
    :param max_grad_norm: gradient clipping norm, > 0
    :param target_kl: stop an update's epochs early beyond this KL, > 0 (None: never)
    """

    n_steps: int | None = None
    batch_size: int | None = None
    n_epochs: int | None = None
    gae_lambda: float | None = None
    clip_range: float | None = None
    clip_range_vf: float | None = None
    normalize_advantage: bool | None = None
    ent_coef: float | None = None
    vf_coef: float | None = None
    max_grad_norm: float | None = None
    target_kl: float | None = None

    def __post_init__(self) -> None:
        self._check_common()
        for name, lo, hi in (("n_steps", 1, 10**7), ("batch_size", 1, 10**8), ("n_epochs", 1, 10**4)):
            if getattr(self, name) is not None:
                check_int(name, getattr(self, name), lo, hi)
        if self.gae_lambda is not None:
            check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        for name in ("clip_range", "clip_range_vf", "max_grad_norm", "target_kl"):
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), 0.0, 1.0e6, low_inclusive=False)
        for name in ("ent_coef", "vf_coef"):
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), 0.0, 1.0e6)

    def check_with(self, n_envs: int) -> None:
        """Cross-checks with the number of sub-envs."""
        n_steps = self.n_steps or 2048
        rollout = n_steps * n_envs
        if rollout < 2:
            raise ValueError(f"n_steps x n_envs = {rollout}: a PPO rollout needs at least 2 steps")
        bs = self.batch_size or 64
        if bs > rollout:
            raise ValueError(
                f"batch_size={bs} is larger than the rollout n_steps x n_envs = {n_steps} x {n_envs} = {rollout}"
            )


@dataclass(frozen=True)
class SACArgs(_Common):
    """stable-baselines3 SAC arguments (their exact names; see SB3's SAC docs).

    :param buffer_size: replay buffer size, >= 1
    :param learning_starts: steps before learning, >= 0
    :param batch_size: minibatch size, >= 1
    :param tau: target smoothing coefficient in (0, 1]
    :param train_freq: update every this many steps (an int), or [n, "step" | "episode"]
    :param gradient_steps: gradient steps per update (>= 1, or -1: as many as env steps)
    :param ent_coef: entropy coefficient > 0, "auto" or "auto_<initial value>"
    :param target_update_interval: target network update interval, >= 1
    :param target_entropy: target entropy (a number) or "auto"
    :param use_sde_at_warmup: gSDE during the warm-up
    :param optimize_memory_usage: SB3's memory-efficient replay buffer
    :param n_steps: n-step returns, >= 1
    """

    buffer_size: int | None = None
    learning_starts: int | None = None
    batch_size: int | None = None
    tau: float | None = None
    train_freq: int | list[Any] | None = None
    gradient_steps: int | None = None
    ent_coef: float | str | None = None
    target_update_interval: int | None = None
    target_entropy: float | str | None = None
    use_sde_at_warmup: bool | None = None
    optimize_memory_usage: bool | None = None
    n_steps: int | None = None

    def __post_init__(self) -> None:
        self._check_common()
        for name, lo in (("buffer_size", 1), ("learning_starts", 0), ("batch_size", 1),
                         ("target_update_interval", 1), ("n_steps", 1)):
            if getattr(self, name) is not None:
                check_int(name, getattr(self, name), lo, 10**9)
        if self.tau is not None:
            check_range("tau", self.tau, 0.0, 1.0, low_inclusive=False)
        tf = self.train_freq
        if isinstance(tf, list):
            if len(tf) != 2:
                raise ValueError(f"train_freq={tf!r} must be an int or [n, 'step' | 'episode']")
            check_int("train_freq[0]", tf[0], 1, 10**9)
            check_choice("train_freq[1]", tf[1], ("step", "episode"))
        elif tf is not None:
            check_int("train_freq", tf, 1, 10**9)
        if self.gradient_steps is not None and self.gradient_steps != -1:
            check_int("gradient_steps", self.gradient_steps, 1, 10**6)
        ec = self.ent_coef
        if isinstance(ec, str):
            if not (ec == "auto" or ec.startswith("auto_")):
                raise ValueError(f"ent_coef={ec!r} must be a number > 0, 'auto' or 'auto_<initial value>'")
            if ec.startswith("auto_"):
                try:
                    v = float(ec[5:])
                except ValueError:
                    raise ValueError(f"ent_coef={ec!r}: {ec[5:]!r} is not a number") from None
                check_range("ent_coef", v, 0.0, 1.0e6, low_inclusive=False)
        elif ec is not None:
            check_range("ent_coef", ec, 0.0, 1.0e6, low_inclusive=False)
        if isinstance(self.target_entropy, str):
            check_choice("target_entropy", self.target_entropy, ("auto",))

    def check_with(self, n_envs: int) -> None:
        """Cross-checks with the number of sub-envs (none for SAC)."""

    def to_sb3(self) -> dict[str, Any]:
        out = super().to_sb3()
        if isinstance(out.get("train_freq"), list):
            out["train_freq"] = tuple(out["train_freq"])
        return out


@dataclass(frozen=True)
class PPOLagrangianArgs(PPOArgs):
    """PPO-Lagrangian (:mod:`agents.sb3.lagrangian`): PPO's arguments plus the cost constraint
    on ``info["cost"]`` (1 outside S_c). The reward PPO sees is r - lambda c; after every
    rollout lambda <- max(0, lambda + lambda_lr (mean cost per step - cost_limit)).

    :param cost_limit: the allowed share of steps outside S_c [-]
    :param lambda_lr: the multiplier's step size per rollout [reward per unit of cost]
    :param lambda_init: the multiplier at the start [reward per unit of cost]
    """

    cost_limit: float = 0.04
    lambda_lr: float = 0.5
    lambda_init: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("cost_limit", self.cost_limit, 0.0, 1.0)
        check_range("lambda_lr", self.lambda_lr, 0.0, 1.0e3)
        check_range("lambda_init", self.lambda_init, 0.0, 1.0e3)

    def to_sb3(self) -> dict[str, Any]:
        out = super().to_sb3()
        for name in ("cost_limit", "lambda_lr", "lambda_init"):
            out.pop(name)
        return out


@dataclass(frozen=True)
class TQCArgs(SACArgs):
    """sb3-contrib TQC arguments: SAC's plus the truncation of the critics' quantiles.

    :param top_quantiles_to_drop_per_net: quantiles dropped per critic, >= 0
    """

    top_quantiles_to_drop_per_net: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.top_quantiles_to_drop_per_net is not None:
            check_int("top_quantiles_to_drop_per_net", self.top_quantiles_to_drop_per_net, 0, 100)


AlgoArgs = PPOArgs | SACArgs
ALGORITHMS: dict[str, tuple[str, type[AlgoArgs]]] = {
    "ppo": ("stable_baselines3:PPO", PPOArgs),
    "sac": ("stable_baselines3:SAC", SACArgs),
    "tqc": ("sb3_contrib:TQC", TQCArgs),
    "ppo_lagrangian": ("stable_baselines3:PPO", PPOLagrangianArgs),
}
"""The SB3 algorithms a config may name: ``algo`` -> (entry point of the class, its arguments)."""
ON_POLICY = ("ppo", "ppo_lagrangian")


def algo_class(algo: str) -> Any:
    """The SB3 algorithm class of ``algo`` (imported)."""
    from agents.common.config import resolve

    check_choice("algo", algo, ALGORITHMS)
    return resolve(ALGORITHMS[algo][0])


def parse_algo_kwargs(algo: str, data: dict[str, Any], n_envs: int, where: str) -> AlgoArgs:
    """Validate ``algo_kwargs`` of ``algo`` (a key of :data:`ALGORITHMS`); ``ValueError``
    naming the key."""
    check_choice("algo", algo, ALGORITHMS)
    cls = ALGORITHMS[algo][1]
    args: AlgoArgs = from_dict(cls, data, f"{where}: algo_kwargs")
    try:
        args.check_with(n_envs)
    except ValueError as exc:
        raise ValueError(f"{where}: algo_kwargs: {exc}") from exc
    return args
