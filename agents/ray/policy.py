"""RLlib-trained FourWS policies behind the stable-baselines3 policy interface.

    policy = load_rllib_policy("runs/FourWS-v0__rllib-ppo__0__.../")   # needs ray
    policy = load_rllib_policy("runs/FourWS-v0__rllib-ppo__0__.../policy.pt")  # no ray
    action, _ = policy.predict(obs, deterministic=True)

    fourws rllib-policy export CHECKPOINT OUT.pt
    fourws rllib-policy info PATH

``load_rllib_policy`` accepts

* an RLlib checkpoint directory (``algo.save_to_path``; it holds ``rllib_checkpoint.json``)
  or a run directory of :mod:`agents.ray.train` (its ``checkpoints/final``): the policy is
  RLlib's own ``RLModule`` (``forward_inference`` and the module's action distribution) after
  the checkpoint's observation filter; Ray is imported only here;
* an exported file (``.pt``, written by :func:`export_policy`): the actor MLP's weights, its
  activations, the observation filter's mean / std / clip and the action squashing, run in
  numpy; loading needs only torch (to read the file), not Ray.

Both give ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action,
None)`` for one observation ``(16,)`` or a batch ``(N, 16)`` (FourWS-v0's observation,
:data:`fourws_gym.spec.FOURWS_OBS`); actions are float32 in [-1, 1]. Deterministic actions
are the Gaussian mean (PPO, as RLlib's ``explore=False``) or ``tanh`` of it (SAC, as SB3;
RLlib 2.60's ``explore=False`` SAC action is the unsquashed mean clipped to [-1, 1], which is
not what the policy was trained to output).
:func:`export_policy` checks that the exported file reproduces the RLModule's deterministic
actions before it writes the file.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from agents.common.cli import parser, run_main
from fourws_gym.spec import FOURWS_OBS, FOURWS_OBS_INNOVATION, OBS_LIMIT, fourws_observation_spec

__all__ = [
    "FORMAT",
    "MLPPolicy",
    "RLModulePolicy",
    "export_policy",
    "find_checkpoint",
    "is_rllib_agent",
    "load_rllib_policy",
]

FORMAT = "fourws-rllib-policy"
VERSION = 1
# keys of the RLlib env config that are trainer settings, not FourWSEnv kwargs
_TRAINER_ENV_KEYS = ("env_infos", "torch_threads", "num_envs")
_SMALL_NUMBER = 1e-6  # ray.rllib.utils.numpy.SMALL_NUMBER, used by MeanStdFilter
_SAC_LOG_STD = (-5.0, 2.0)  # MIN/MAX_LOG_NN_OUTPUT of RLlib's squashed Gaussian


def _act(name: str, x: np.ndarray) -> np.ndarray:
    if name == "tanh":
        return np.tanh(x)
    if name == "relu":
        return np.maximum(x, 0.0)
    if name in ("silu", "swish"):
        return x / (1.0 + np.exp(-x))
    if name == "elu":
        return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))
    if name == "linear":
        return x
    raise ValueError(f"unknown activation {name!r}")


class _SB3Interface:
    """Shape handling shared by both policies."""

    action_dim: int
    obs_dim: int
    env_kwargs: dict[str, Any]

    def _actions(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        raise NotImplementedError

    def predict(
        self,
        obs: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Action(s) for one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if single:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise ValueError(
                f"observation has shape {np.shape(obs)}, expected ({self.obs_dim},) or "
                f"(N, {self.obs_dim})"
            )
        a = np.clip(self._actions(x, deterministic), -1.0, 1.0).astype(np.float32)
        return (a[0] if single else a), None

    @property
    def actuators(self) -> str | None:
        """The ``actuators`` the policy was trained with (FourWSEnv's default if unset)."""
        return self.env_kwargs.get("actuators", "front_rear") if self.env_kwargs else None

    @property
    def observation_space(self) -> Any:
        from gymnasium import spaces

        return spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.obs_dim,), dtype=np.float32)

    @property
    def action_space(self) -> Any:
        from gymnasium import spaces

        return spaces.Box(-1.0, 1.0, (self.action_dim,), dtype=np.float32)


class MLPPolicy(_SB3Interface):
    """The actor of an RLlib PPO / SAC module as numpy arrays (no torch, no Ray at run time).

    :param layers: ``(weight (out, in), bias (out,), activation)`` in forward order
    :param action_dim: action components; the last layer gives the mean in its first
        ``action_dim`` outputs and (without ``log_std``) the log std in the next ones
    :param squash: ``"tanh"`` (SAC: action = tanh(mean)) or ``"none"`` (PPO)
    :param obs_mean: observation filter mean (None: no filter)
    :param obs_std: observation filter std
    :param obs_clip: filtered observations clipped to +-obs_clip (None: no clip)
    :param log_std: state-independent log std (``free_log_std``), else None
    :param meta: provenance (algo, source checkpoint, ray version, env kwargs)
    """

    def __init__(
        self,
        layers: list[tuple[np.ndarray, np.ndarray, str]],
        action_dim: int,
        squash: str = "none",
        obs_mean: np.ndarray | None = None,
        obs_std: np.ndarray | None = None,
        obs_clip: float | None = None,
        log_std: np.ndarray | None = None,
        meta: dict[str, Any] | None = None,
    ) -> None:
        if squash not in ("none", "tanh"):
            raise ValueError(f"squash={squash!r}; valid: 'none', 'tanh'")
        self.layers = [
            (np.asarray(w, np.float64), np.asarray(b, np.float64), a) for w, b, a in layers
        ]
        self.action_dim = int(action_dim)
        self.obs_dim = int(self.layers[0][0].shape[1])
        self.squash = squash
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, np.float64)
        self.obs_std = None if obs_std is None else np.asarray(obs_std, np.float64)
        self.obs_clip = obs_clip
        self.log_std = None if log_std is None else np.asarray(log_std, np.float64)
        self.meta = dict(meta or {})
        self.env_kwargs = dict(self.meta.get("env_kwargs") or {})
        self._rng = np.random.default_rng()
        out = self.layers[-1][0].shape[0]
        want = self.action_dim if self.log_std is not None else 2 * self.action_dim
        if out != want:
            raise ValueError(f"last layer has {out} outputs, expected {want}")

    def filter(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float64)
        if self.obs_mean is not None and self.obs_std is not None:
            x = (x - self.obs_mean) / (self.obs_std + _SMALL_NUMBER)
        if self.obs_clip is not None:
            x = np.clip(x, -self.obs_clip, self.obs_clip)
        return x

    def dist_inputs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean, log_std) of the action Gaussian before any squashing."""
        x = self.filter(obs)
        for w, b, act in self.layers:
            x = _act(act, x @ w.T + b)
        mean = x[:, : self.action_dim]
        log_std = (
            np.broadcast_to(self.log_std, mean.shape) if self.log_std is not None
            else x[:, self.action_dim : 2 * self.action_dim]
        )
        return mean, log_std

    def _actions(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        mean, log_std = self.dist_inputs(obs)
        if deterministic:
            z = mean
        else:
            if self.squash == "tanh":
                log_std = np.clip(log_std, *_SAC_LOG_STD)
            z = mean + np.exp(log_std) * self._rng.standard_normal(mean.shape)
        return np.tanh(z) if self.squash == "tanh" else z

    def to_file(self, path: str | Path) -> Path:
        """Write the ``.pt`` file (tensors, strings and numbers only: ``weights_only`` loads)."""
        import torch

        def t(a: np.ndarray) -> Any:
            return torch.as_tensor(np.asarray(a, np.float32))

        data: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "layers": [{"weight": t(w), "bias": t(b), "activation": a} for w, b, a in self.layers],
            "action_dim": self.action_dim,
            "squash": self.squash,
            "obs_mean": None if self.obs_mean is None else t(self.obs_mean),
            "obs_std": None if self.obs_std is None else t(self.obs_std),
            "obs_clip": None if self.obs_clip is None else float(self.obs_clip),
            "log_std": None if self.log_std is None else t(self.log_std),
            "meta_json": json.dumps(self.meta, default=str),
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(data, path)
        return path

    @classmethod
    def from_file(cls, path: str | Path) -> MLPPolicy:
        import torch

        data = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"{path}: not an exported RLlib policy (format {FORMAT!r})")
        if int(data.get("version", 0)) > VERSION:
            raise ValueError(f"{path}: format version {data['version']} is newer than {VERSION}")

        def n(x: Any) -> np.ndarray | None:
            return None if x is None else x.detach().cpu().numpy()

        def a(x: Any) -> np.ndarray:
            return np.asarray(x.detach().cpu().numpy())

        layers = [(a(d["weight"]), a(d["bias"]), str(d["activation"])) for d in data["layers"]]
        return cls(
            layers, int(data["action_dim"]), str(data["squash"]), n(data["obs_mean"]),
            n(data["obs_std"]), data["obs_clip"], n(data["log_std"]),
            json.loads(data.get("meta_json") or "{}"),
        )


class RLModulePolicy(_SB3Interface):
    """An RLlib checkpoint's RLModule (torch) behind the SB3 ``predict`` interface.

    :param checkpoint: algorithm checkpoint directory (``rllib_checkpoint.json`` inside)
    """

    def __init__(self, checkpoint: str | Path) -> None:
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.checkpoint = Path(checkpoint)
        mod_dir = self.checkpoint / "learner_group" / "learner" / "rl_module" / "default_policy"
        if not mod_dir.is_dir():
            raise FileNotFoundError(f"{checkpoint}: no RLModule at {mod_dir}")
        self.module: Any = cast(Any, RLModule.from_checkpoint(str(mod_dir)))
        self.module.eval()
        self.algo, self.env_kwargs, self.meta = _checkpoint_meta(self.checkpoint)
        self.obs_mean, self.obs_std, self.obs_clip = _checkpoint_obs_filter(self.checkpoint)
        space = self.module.observation_space
        self.obs_dim = int(np.prod(space.shape))
        self.action_dim = int(np.prod(self.module.action_space.shape))
        self._dist_cls: Any = self.module.get_inference_action_dist_cls()
        self._torch = torch

    def filter(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float32)
        if self.obs_mean is not None and self.obs_std is not None:
            x = ((x - self.obs_mean) / (self.obs_std + _SMALL_NUMBER)).astype(np.float32)
        if self.obs_clip is not None:
            x = np.clip(x, -self.obs_clip, self.obs_clip)
        return x

    def _actions(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        from ray.rllib.core.columns import Columns

        torch = self._torch
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.as_tensor(self.filter(obs))})
            dist: Any = self._dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
            if deterministic and hasattr(dist, "_squash"):
                # squashed Gaussian (SAC): tanh(mean). RLlib 2.60's to_deterministic() drops
                # the tanh (its explore=False action is clip(mean, -1, 1)); SB3 uses tanh(mean)
                return np.asarray(dist._squash(dist.loc).cpu().numpy())
            if deterministic:
                dist = dist.to_deterministic()
            return np.asarray(dist.sample().cpu().numpy())

    def to_mlp(self) -> MLPPolicy:
        """The actor as an :class:`MLPPolicy` (raises if the module is not a plain MLP)."""
        import torch

        m: Any = self.module
        if self.algo == "sac" or hasattr(m, "pi_encoder"):
            parts = [m.pi_encoder, m.pi]
            squash = "tanh"
        else:
            enc = m.encoder
            parts = [getattr(enc, "actor_encoder", None) or enc.encoder, m.pi]
            squash = "none"
        acts = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu", torch.nn.SiLU: "silu",
                torch.nn.ELU: "elu", torch.nn.Identity: "linear"}
        layers: list[list[Any]] = []
        for part in parts:
            for sub in part.modules():
                if isinstance(sub, torch.nn.Linear):
                    b = sub.bias if sub.bias is not None else torch.zeros(sub.out_features)
                    layers.append([sub.weight.detach().cpu().numpy(), b.detach().cpu().numpy(),
                                   "linear"])
                elif type(sub) in acts:
                    if not layers or layers[-1][2] != "linear":
                        raise NotImplementedError(f"unexpected activation placement in {part}")
                    layers[-1][2] = acts[type(sub)]
                elif not list(sub.children()):  # a leaf that is neither
                    raise NotImplementedError(f"cannot export layer {type(sub).__name__}")
        log_std = None
        out = layers[-1][0].shape[0]
        if out == self.action_dim:  # free_log_std: a state-independent parameter
            cand = [p for n, p in m.named_parameters() if "log_std" in n]
            if len(cand) != 1:
                raise NotImplementedError("free_log_std module without one log_std parameter")
            log_std = cand[0].detach().cpu().numpy()
        meta = {**self.meta, "algo": self.algo, "source": str(self.checkpoint),
                "env_kwargs": self.env_kwargs}
        if self.obs_dim in (len(FOURWS_OBS), len(FOURWS_OBS_INNOVATION)):  # the layout it was trained on
            meta["observation"] = list(fourws_observation_spec(self.obs_dim).names)
        return MLPPolicy([(w, b, a) for w, b, a in layers], self.action_dim, squash,
                         self.obs_mean, self.obs_std, self.obs_clip, log_std, meta)


def _checkpoint_meta(ckpt: Path) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """(algo, FourWSEnv kwargs, provenance) of an algorithm checkpoint."""
    import pickle

    algo = "ppo"
    env_kwargs: dict[str, Any] = {}
    meta: dict[str, Any] = {}
    try:
        meta = json.loads((ckpt / "rllib_checkpoint.json").read_text())
    except (OSError, ValueError):
        pass
    try:
        with open(ckpt / "class_and_ctor_args.pkl", "rb") as f:
            data = pickle.load(f)
        cls = data["class"]
        algo = getattr(cls, "__name__", str(cls)).lower()
        args = data["ctor_args_and_kwargs"][0]
        conf = args[0] if args else {}
        env_config = conf.get("env_config", {}) if isinstance(conf, dict) else conf.env_config
        env_kwargs = {k: v for k, v in dict(env_config).items() if k not in _TRAINER_ENV_KEYS}
    except (OSError, KeyError, IndexError, AttributeError, pickle.UnpicklingError):
        pass
    return algo, env_kwargs, {"ray_version": meta.get("ray_version")}


def _checkpoint_obs_filter(ckpt: Path) -> tuple[Any, Any, Any]:
    """(mean, std, clip) of the checkpoint's MeanStdFilter, or (None, None, None)."""
    import pickle

    conn = ckpt / "env_runner" / "env_to_module_connector"
    if not conn.is_dir():
        return None, None, None
    pieces = [p.name for p in conn.iterdir() if p.is_dir()]
    unknown = [p for p in pieces if p != "MeanStdFilter"]
    if unknown:
        raise NotImplementedError(f"{ckpt}: env-to-module connector(s) {unknown} not supported")
    if not pieces:
        return None, None, None
    from ray.rllib.utils.filter import RunningStat

    with open(conn / "MeanStdFilter" / "state.pkl", "rb") as f:
        state = pickle.load(f)
    if len(state) != 1:
        raise NotImplementedError(f"{ckpt}: multi-agent MeanStdFilter state")
    agent = next(iter(state.values()))
    stats = agent["running_stats"]
    if len(stats) != 1:
        raise NotImplementedError(f"{ckpt}: MeanStdFilter over a nested observation")
    rs = RunningStat.from_state(stats[0])
    mean = np.asarray(rs.mean, np.float32) if agent.get("de_mean_to_zero", True) else None
    std = np.asarray(rs.std, np.float32) if agent.get("de_std_to_one", True) else None
    if mean is None and std is not None:
        mean = np.zeros_like(std)
    if std is None and mean is not None:
        std = np.full_like(mean, 1.0 - _SMALL_NUMBER)
    clip = agent.get("clip_by_value")
    return mean, std, (None if clip is None else float(clip))


def find_checkpoint(path: str | Path) -> Path:
    """The algorithm checkpoint behind ``path`` (itself, or a run dir's ``checkpoints/final``,
    or else its newest ``checkpoints/iter_*``)."""
    p = Path(path)
    if (p / "rllib_checkpoint.json").is_file():
        return p
    final = p / "checkpoints" / "final"
    if (final / "rllib_checkpoint.json").is_file():
        return final
    iters = sorted((p / "checkpoints").glob("iter_*")) if (p / "checkpoints").is_dir() else []
    iters = [c for c in iters if (c / "rllib_checkpoint.json").is_file()]
    if iters:
        return iters[-1]
    raise FileNotFoundError(f"{path}: no RLlib checkpoint (rllib_checkpoint.json) found")


def is_rllib_agent(path: str | Path) -> bool:
    """Whether ``path`` is something :func:`load_rllib_policy` loads (cheap, no Ray)."""
    p = Path(path)
    if p.is_dir():
        try:
            find_checkpoint(p)
            return True
        except FileNotFoundError:
            return False
    if p.is_file() and p.suffix == ".pt":
        try:
            import torch

            data = torch.load(p, map_location="cpu", weights_only=True)
        except Exception:
            return False
        return isinstance(data, dict) and data.get("format") == FORMAT
    return False


def load_rllib_policy(path: str | Path) -> MLPPolicy | RLModulePolicy:
    """A policy with SB3's ``predict``.

    :param path: an exported ``.pt`` file (no Ray); a run dir of :mod:`agents.ray.train`
        (its ``policy.pt`` if there, else its newest checkpoint); an algorithm checkpoint dir
        (RLlib's RLModule: imports Ray)
    """
    p = Path(path)
    if p.is_file():
        return MLPPolicy.from_file(p)
    if p.is_dir():
        if not (p / "rllib_checkpoint.json").is_file() and (p / "policy.pt").is_file():
            return MLPPolicy.from_file(p / "policy.pt")  # a run dir: its exported policy
        return RLModulePolicy(find_checkpoint(p))
    raise FileNotFoundError(f"{path}: no such file or directory")


def export_policy(checkpoint: str | Path, out: str | Path, check: bool = True) -> Path:
    """Export the actor of ``checkpoint`` to ``out`` (``.pt``), loadable without Ray.

    With ``check`` the exported policy must reproduce the RLModule's deterministic actions
    (max abs difference < 1e-4) on random and on real FourWS-v0 observations.
    """
    src = RLModulePolicy(find_checkpoint(checkpoint))
    mlp = src.to_mlp()
    if check:
        rng = np.random.default_rng(0)
        obs = [rng.uniform(-2.0, 2.0, (256, src.obs_dim)).astype(np.float32)]
        try:
            from fourws_gym.envs import FourWSVectorEnv

            env = FourWSVectorEnv(64, **src.env_kwargs)
            o, _ = env.reset(seed=0)
            for _ in range(50):
                obs.append(o)
                o, *_ = env.step(src.predict(o)[0])
        except (TypeError, ValueError):
            pass  # env kwargs not those of FourWS-v0: random observations only
        x = np.concatenate(obs)
        diff = float(np.max(np.abs(src.predict(x)[0] - mlp.predict(x)[0])))
        if not diff < 1e-4:
            raise RuntimeError(f"exported policy differs from the RLModule by {diff:.3g}")
        mlp.meta["export_check_max_abs_diff"] = diff
    return mlp.to_file(out)


def _describe(policy: MLPPolicy | RLModulePolicy) -> dict[str, Any]:
    d: dict[str, Any] = {
        "type": type(policy).__name__, "obs_dim": policy.obs_dim,
        "action_dim": policy.action_dim, "env_kwargs": policy.env_kwargs,
        "obs_filter": policy.obs_mean is not None,
    }
    if isinstance(policy, MLPPolicy):
        d["layers"] = [f"{w.shape[1]}->{w.shape[0]} {a}" for w, _, a in policy.layers]
        d["squash"] = policy.squash
        d["meta"] = policy.meta
    else:
        d["algo"] = policy.algo
        d["checkpoint"] = str(policy.checkpoint)
    return d


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, "Export an RLlib FourWS policy to a ray-free .pt file, or describe one.")
    p.add_argument("--checkpoint", metavar="PATH",
                   help="export this RLlib checkpoint (or run dir) to --out FILE.pt")
    p.add_argument("--out", type=Path, metavar="FILE", help="the exported .pt file")
    p.add_argument("--no-check", action="store_true", help="skip the RLModule comparison")
    p.add_argument("--info", metavar="PATH", help="describe a checkpoint, run dir or exported file instead")
    return p


def run(args: argparse.Namespace) -> int:
    if args.info is not None:
        print(json.dumps(_describe(load_rllib_policy(args.info)), indent=2, default=str))
        return 0
    if args.checkpoint is None or args.out is None:
        raise ValueError("give --checkpoint CKPT --out FILE.pt to export, or --info PATH")
    out = export_policy(args.checkpoint, args.out, check=not args.no_check)
    print(f"wrote {out}")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "fourws rllib-policy") -> int:
    return run_main(build_parser, run, argv, prog)


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.ray.policy"))
