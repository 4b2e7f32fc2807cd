"""agents.train: config validation, run directory, resume after kill -9."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.common.config import config_dict
from agents.loading import load_policy
from agents.sb3.checkpoint import KILL_IN_SAVE_ENV, latest_checkpoint, verify_checkpoint
from agents.train import load_config, main

ROOT = Path(__file__).resolve().parent.parent

TINY_PPO = {
    "env_id": "FourWS-v0",
    "algo": "ppo",
    "seed": 0,
    "n_envs": 2,
    "total_timesteps": 1536,
    "checkpoint_interval": 512,
    "eval_interval": 768,
    "eval_seeds": [0],
    "eval_episodes": 2,
    "env_kwargs": {"curriculum": {"episode_duration": 3.0}},
    "algo_kwargs": {"n_steps": 128, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16, 16]}},
}


def write(tmp: Path, cfg: dict, name: str = "cfg.yaml") -> Path:  # type: ignore[type-arg]
    p = tmp / name
    p.write_text(yaml.safe_dump(cfg))
    return p


SB3_AND_ES_CONFIGS = sorted(p.name for p in (ROOT / "configs" / "train").glob("*.yaml") if "rllib" not in p.name)


@pytest.mark.parametrize("name", SB3_AND_ES_CONFIGS)
def test_shipped_configs_validate(name: str) -> None:
    cfg = load_config(ROOT / "configs" / "train" / name)
    assert cfg.total_timesteps > 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"learning_rate": 3.0e-4}, r"unknown key\(s\) \['learning_rate'\]"),
        ({"algo": "dqn"}, "algo='dqn'"),
        ({"n_envs": 0}, "n_envs=0"),
        ({"algo_kwargs": {"n_step": 64}}, r"algo_kwargs: unknown key\(s\) \['n_step'\]"),
        ({"algo_kwargs": {"gamma": 1.5}}, r"gamma=1.5 is out of range"),
        ({"algo_kwargs": {"learning_rate": "fast"}}, r"learning_rate='fast' must be a positive number"),
        ({"algo_kwargs": {"learning_rate": -1}}, r"learning_rate=-1"),
        ({"algo_kwargs": {"n_steps": 0}}, r"n_steps=0 is out of range"),
        ({"algo_kwargs": {"n_steps": 2.5}}, r"n_steps=2.5 must be an integer"),
        ({"algo_kwargs": {"policy_kwargs": {"net_arch": "big"}}}, r"net_arch"),
        ({"algo_kwargs": {"policy_kwargs": {"activation_fn": "sigmoidal"}}}, r"activation_fn='sigmoidal'"),
        ({"algo_kwargs": {"n_steps": 128, "batch_size": 1024}}, r"batch_size=1024 is larger than the rollout"),
        ({"algo_kwargs": {"clip_range": 0}}, r"clip_range=0"),
        ({"algo_kwargs": {"normalize_advantage": "yes"}}, r"normalize_advantage='yes' must be true or false"),
        ({"env_kwargs": {"actuator": "rear"}}, "env_kwargs: .*unknown argument"),
        ({"env_kwargs": {"scenario": "nope"}}, "env_kwargs: scenario='nope'"),
        ({"total_timesteps": "many"}, "total_timesteps='many'"),
        ({"wrappers": [{"entry_point": "no_such_module:W"}]}, "no_such_module:W"),
        ({"reward": {"entry_point": "numpy"}}, "entry_point='numpy'"),
    ],
)
def test_bad_configs_fail_before_training_naming_the_key(tmp_path: Path, change: dict, message: str) -> None:  # type: ignore[type-arg]
    cfg = {**TINY_PPO, **change}
    path = write(tmp_path, cfg)
    with pytest.raises(ValueError, match=message):
        load_config(path)
    # the CLI reports it and exits 2 before creating a run directory
    assert main(["--config", str(path), "--out", str(tmp_path / "runs")]) == 2
    assert not (tmp_path / "runs").exists()


TINY_ES = {
    "algo": "es", "total_timesteps": 1000, "residual_scale": 0.5, "eval_seeds": [0], "eval_episodes": 2,
    "algo_kwargs": {"hidden": 2, "pairs": 1, "episodes": 2, "stats_episodes": 2},
}


@pytest.mark.parametrize("key", ["n_envs", "vec_normalize", "symmetric", "info_keys", "policy", "checkpoint_interval"])
def test_an_es_config_refuses_the_sb3_only_keys(tmp_path: Path, key: str) -> None:
    """The ES schema has no key it does not use (the batch is population x episodes)."""
    value = SB3_DEFAULTS[key]
    load_config(write(tmp_path, TINY_ES))
    with pytest.raises(ValueError, match=rf"unknown key\(s\) \['{key}'\].*for ESConfig"):
        load_config(write(tmp_path, {**TINY_ES, key: value}))


SB3_DEFAULTS = {"n_envs": 1, "vec_normalize": True, "symmetric": False, "info_keys": ["cost"], "policy": "MlpPolicy",
                "checkpoint_interval": 1000}


def test_a_variant_is_its_base_plus_the_keys_it_changes(tmp_path: Path) -> None:
    write(tmp_path, TINY_PPO, "base.yaml")
    (tmp_path / "variant.yaml").write_text("base: base.yaml\nseed: 3\nalgo_kwargs:\n  n_epochs: 2\n")
    cfg = load_config(tmp_path / "variant.yaml")
    assert cfg.seed == 3 and cfg.algo_kwargs["n_epochs"] == 2
    assert cfg.algo_kwargs["n_steps"] == 128 and cfg.n_envs == 2  # from the base, merged key by key
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ValueError, match="base: chain loops"):
        load_config(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: nowhere.yaml\n")
    with pytest.raises(ValueError, match=r"base='nowhere.yaml': .*does not exist"):
        load_config(tmp_path / "c.yaml")


def test_the_shipped_variants_resolve_through_their_bases() -> None:
    """configs/train variants list only what they change: the recommended recipe is the
    innovation recipe on four cars, with the shipped agent's seed."""
    multi = load_config(ROOT / "configs" / "train" / "es_residual_multicar.yaml")
    inno = load_config(ROOT / "configs" / "train" / "es_residual_innovation.yaml")
    assert multi.seed == 1 and len(multi.vehicles) == 4 and inno.vehicles == ["sedan"]
    assert multi.algo_kwargs == inno.algo_kwargs and multi.residual_scale == inno.residual_scale == 0.5
    shipped_dir = ROOT / "agents" / "pretrained" / "es_residual_multicar_sedan"
    shipped = yaml.safe_load((shipped_dir / "config.yaml").read_text())
    resolved = config_dict(multi)
    for key in ("seed", "algo_kwargs", "env_kwargs", "objective", "residual_scale", "total_timesteps"):
        assert resolved[key] == shipped[key], key


def test_training_config_loads_when_the_module_runs_as_main_under_cprofile(tmp_path: Path) -> None:
    """``python -m cProfile -m agents.train ...``: the config is read (here: an unknown key,
    reported as the error), not a NameError from the type hints of a __main__ module (cProfile
    swallows the exit code)."""
    bad = write(tmp_path, {**TINY_PPO, "learning_rat": 1.0})
    proc = subprocess.run(
        [sys.executable, "-m", "cProfile", "-o", str(tmp_path / "prof"), "-m", "agents.train", "--config", str(bad)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert "error: " in proc.stderr and "unknown key(s) ['learning_rat']" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and (tmp_path / "prof").exists()


def test_yaml_1e5_is_a_number(tmp_path: Path) -> None:
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(TINY_PPO).replace("total_timesteps: 1536", "total_timesteps: 1.5e3"))
    assert "1.5e3" in path.read_text()
    assert load_config(path).total_timesteps == 1500
    path.write_text(path.read_text().replace("total_timesteps: 1.5e3", "total_timesteps: 1e5"))
    assert load_config(path).total_timesteps == 100_000


def test_missing_key_is_an_error(tmp_path: Path) -> None:
    cfg = dict(TINY_PPO)
    del cfg["total_timesteps"]
    with pytest.raises(ValueError, match=r"missing key\(s\) \['total_timesteps'\]"):
        load_config(write(tmp_path, cfg))


def _train_cmd(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "agents.train", "--no-progress-bar", *args]


def _run_dir(runs: Path) -> Path:
    dirs = [d for d in runs.iterdir() if d.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_short_run_writes_a_run_directory_with_a_loadable_model(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, TINY_PPO)), "--out", str(runs), "--no-progress-bar"]) == 0
    run = _run_dir(runs)
    assert run.name.startswith("FourWS-v0__ppo__0__")
    for rel in (
        "config.yaml",
        "final/model.zip",
        "final/normalization.json",
        "best/model.zip",
        "eval.csv",
        "learning_curve.png",
        "done.json",
    ):
        assert (run / rel).exists(), rel
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    assert json.loads((run / "done.json").read_text())["num_timesteps"] == 1536
    assert yaml.safe_load((run / "config.yaml").read_text())["algo_kwargs"]["n_steps"] == 128
    policy = load_policy(run / "final")
    action, _ = policy.predict(np.zeros((3, 16), dtype=np.float32))
    assert action.shape == (3, 2) and np.all(np.abs(action) <= 1)


def _final_params(run: Path) -> dict[str, np.ndarray]:
    import zipfile

    import torch

    with zipfile.ZipFile(run / "final" / "model.zip") as zf:
        with zf.open("policy.pth") as fh:
            sd = torch.load(fh, map_location="cpu", weights_only=True)
    return {k: v.numpy() for k, v in sd.items()}


def _steps_of(ck: Path) -> int | None:
    """A live run's checkpoint step count (None if the run pruned it meanwhile)."""
    try:
        return int(json.loads((ck / "state.json").read_text())["num_timesteps"])
    except (OSError, ValueError):
        return None


def _kill_and_resume(path: Path, runs: Path, env: dict, kill: str, at: int) -> tuple[Path, int]:  # type: ignore[type-arg]
    """Start a run, SIGKILL it (``kill="timer"``: once a checkpoint past ``at`` steps exists;
    ``"save"``: inside the ``at``-th checkpoint save, by fault injection), resume it until
    done; returns (run dir, number of kills)."""
    runs.mkdir()
    kills = 0
    if kill == "save":
        proc = subprocess.run(
            _train_cmd(["--config", str(path), "--out", str(runs)]), cwd=ROOT,
            env={**env, KILL_IN_SAVE_ENV: str(at)}, timeout=600,
        )
        assert proc.returncode == -signal.SIGKILL
        kills += 1
        run = _run_dir(runs)
        assert any(d.name.startswith(".") for d in (run / "checkpoints").iterdir())  # the partial save is there
    else:
        proc = subprocess.Popen(_train_cmd(["--config", str(path), "--out", str(runs)]), cwd=ROOT, env=env)
        deadline = time.time() + 600
        while time.time() < deadline and proc.poll() is None:
            if any(runs.iterdir()):
                ck = latest_checkpoint(_run_dir(runs))
                if ck is not None and (_steps_of(ck) or 0) >= at:
                    time.sleep(0.3)  # land anywhere in the next rollout
                    os.kill(proc.pid, signal.SIGKILL)
                    kills += 1
                    break
            time.sleep(0.02)
        proc.wait(timeout=60)
        assert kills == 1, "the run ended before it could be killed"
        run = _run_dir(runs)
    assert not (run / "done.json").exists()
    out = subprocess.run(
        _train_cmd(["--resume", str(run)]), check=True, cwd=ROOT, env=env, timeout=600, capture_output=True, text=True
    )
    assert "resuming" in out.stdout
    return run, kills


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "kill"), [("ppo", "timer"), ("ppo", "save"), ("sac", "timer"), ("ppo_lagrangian", "timer")]
)
def test_killed_run_resumes_exactly(tmp_path: Path, algo: str, kill: str) -> None:
    """A run killed with SIGKILL (at a random time, or inside a checkpoint save) and resumed
    with --resume ends as the uninterrupted run: the same env steps, PPO updates, episodes
    started per sub-env (none driven twice) and the same final parameters, bit for bit."""
    if algo in ("ppo", "ppo_lagrangian"):
        cfg = {**TINY_PPO, "algo": algo, "total_timesteps": 4096, "eval_interval": 1024, "resume_interval_s": 0.0}
        if algo == "ppo_lagrangian":  # a limit below the cost: lambda moves at every rollout
            cfg["algo_kwargs"] = {**TINY_PPO["algo_kwargs"], "cost_limit": 0.0, "lambda_lr": 2.0}
    else:
        cfg = {
            **TINY_PPO,
            "algo": "sac",
            "total_timesteps": 2400,
            "eval_interval": 1000,
            "resume_interval_s": 0.0,
            "algo_kwargs": {
                "learning_starts": 200,
                "batch_size": 64,
                "buffer_size": 10_000,
                "train_freq": 8,
                "gradient_steps": 4,
                "policy_kwargs": {"net_arch": [16, 16]},
            },
        }
    path = write(tmp_path, cfg)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    ref = tmp_path / "ref"
    subprocess.run(
        _train_cmd(["--config", str(path), "--out", str(ref)]), check=True, cwd=ROOT, env=env, timeout=600
    )
    ref_run = _run_dir(ref)
    at = 3 if kill == "save" else cfg["total_timesteps"] // 3
    run, kills = _kill_and_resume(path, tmp_path / "runs", env, kill, at)
    assert kills == 1
    done, ref_done = (json.loads((r / "done.json").read_text()) for r in (run, ref_run))
    assert done == ref_done  # env steps, updates, episodes started per sub-env
    a, b = _final_params(run), _final_params(ref_run)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # the validation record has no duplicated evaluation
    rows = [r.split(",")[0] for r in (run / "eval.csv").read_text().splitlines()[1:]]
    assert rows == [r.split(",")[0] for r in (ref_run / "eval.csv").read_text().splitlines()[1:]]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("truncate_model", r"model.zip: damaged"),
        ("empty_vecnormalize", r"vecnormalize.pkl: damaged"),
        ("delete_vecnormalize", r"vecnormalize.pkl: missing"),
        ("garble_state", r"state.json: not valid JSON"),
    ],
)
def test_damaged_checkpoint_gives_a_clear_error(tmp_path: Path, damage: str, message: str) -> None:
    cfg = {**TINY_PPO, "total_timesteps": 1024, "eval_interval": 10_000, "resume_interval_s": 0.0}
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, cfg)), "--out", str(runs), "--no-progress-bar"]) == 0
    run = _run_dir(runs)
    (run / "done.json").unlink()
    ck = latest_checkpoint(run)
    assert ck is not None
    if damage == "truncate_model":
        data = (ck / "model.zip").read_bytes()
        (ck / "model.zip").write_bytes(data[: len(data) // 2])
    elif damage == "empty_vecnormalize":
        (ck / "vecnormalize.pkl").write_bytes(b"")
    elif damage == "delete_vecnormalize":
        (ck / "vecnormalize.pkl").unlink()
    else:
        (ck / "state.json").write_text('{"num_timesteps": 5')
    with pytest.raises(ValueError, match=message):
        verify_checkpoint(ck)
    if damage != "garble_state":  # a garbled state.json makes the directory not a checkpoint
        assert main(["--resume", str(run), "--no-progress-bar"]) == 2


USER_WRAPPER = """
import numpy as np
from gymnasium.vector import VectorWrapper


class CostReward(VectorWrapper):
    \"\"\"A user's reward: offset minus the envelope cost; recorded in info for the test.\"\"\"

    def __init__(self, env, offset=2.0):
        super().__init__(env)
        self.offset = offset

    def step(self, actions):
        obs, rew, term, trunc, info = self.env.step(actions)
        mine = self.offset - np.asarray(info["cost"], dtype=np.float64)
        info = dict(info)
        info["env_reward"] = np.asarray(rew, dtype=np.float64)
        info["user_reward"] = mine
        return obs, mine, term, trunc, info
"""


def test_user_reward_wrapper_is_what_ppo_trains_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """agents.train applies a Gymnasium wrapper from the config; the rewards PPO collects
    are the wrapper's, not the env's."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.sb3.train import train_sb3

    (tmp_path / "userwrap.py").write_text(USER_WRAPPER)
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg_d = {
        **TINY_PPO,
        "total_timesteps": 2048,
        "vec_normalize": False,
        "wrappers": [{"entry_point": "userwrap:CostReward", "kwargs": {"offset": 3.0}}],
        "info_keys": ["cost", "yaw_rate", "yaw_rate_ref", "yaw_rate_max", "beta", "user_reward", "env_reward"],
    }
    cfg = load_config(write(tmp_path, cfg_d))
    seen: list[tuple[np.ndarray, list[dict]]] = []  # type: ignore[type-arg]

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen.append((np.array(self.locals["rewards"]), list(self.locals["infos"])))
            return True

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump(config_dict(cfg)))
    train_sb3(cfg, run, progress_bar=False, callbacks=[Record()])
    assert len(seen) * cfg.n_envs >= 2048
    rewards = np.concatenate([r for r, _ in seen])
    user = np.array([i["user_reward"] for _, infos in seen for i in infos])
    env_r = np.array([i["env_reward"] for _, infos in seen for i in infos])
    cost = np.array([i["cost"] for _, infos in seen for i in infos])
    np.testing.assert_allclose(rewards, user, rtol=1e-6)
    np.testing.assert_allclose(rewards, 3.0 - cost, rtol=1e-6)
    assert np.abs(rewards - env_r).max() > 0.5  # and not the env's own reward
    # validation ran through the same stack (eval.csv exists, its reward is the wrapper's)
    rows = (run / "eval.csv").read_text().splitlines()
    assert len(rows) >= 2
    assert float(rows[1].split(",")[1]) > 2.0


def test_ppo_lagrangian_penalizes_the_cost_with_an_adapted_multiplier(tmp_path: Path) -> None:
    """algo: ppo_lagrangian: the reward PPO collects is r - lambda c with info["cost"], and
    lambda follows the projected dual step after every rollout (from 0, with a cost limit of 0
    it grows by lambda_lr x the rollout's mean cost)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.sb3.lagrangian import CostPenalty
    from agents.sb3.train import _layer, train_sb3

    cfg_d = {**TINY_PPO, "algo": "ppo_lagrangian", "total_timesteps": 1024, "vec_normalize": False,
             "eval_interval": 100_000,
             "env_kwargs": {"curriculum": {"episode_duration": 3.0, "steer_level": [3.0, 4.5]}},
             "algo_kwargs": {**TINY_PPO["algo_kwargs"], "cost_limit": 0.0, "lambda_lr": 3.0, "lambda_init": 0.0}}
    cfg = load_config(write(tmp_path, cfg_d))
    seen: list[tuple[float, np.ndarray, list[dict]]] = []  # type: ignore[type-arg]

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            lam = _layer(self.training_env, CostPenalty).lam
            seen.append((lam, np.array(self.locals["rewards"]), list(self.locals["infos"])))
            return True

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump(config_dict(cfg)))
    train_sb3(cfg, run, progress_bar=False, callbacks=[Record()])
    lams = [lam for lam, _, _ in seen]
    assert lams[0] == 0.0 and lams[-1] > 0.0  # the multiplier moved up (the car was outside S_c)
    n_steps, n_envs = cfg.algo_kwargs["n_steps"], cfg.n_envs
    first = seen[:n_steps]
    cost = np.array([[i["cost"] for i in infos] for _, _, infos in first])
    assert lams[n_steps] == pytest.approx(3.0 * cost.mean())  # one dual step after rollout 1
    for lam, rew, infos in seen:
        raw = np.array([i["unpenalized_reward"] for i in infos])
        c = np.array([i["cost"] for i in infos])
        np.testing.assert_allclose(rew, raw - lam * c, rtol=1e-6, atol=1e-6)
    assert n_envs == 2


def test_tqc_trains_and_loads(tmp_path: Path) -> None:
    cfg = {**TINY_PPO, "algo": "tqc", "total_timesteps": 600, "eval_interval": 100_000,
           "algo_kwargs": {"learning_starts": 200, "batch_size": 64, "buffer_size": 2000, "gradient_steps": 1,
                           "top_quantiles_to_drop_per_net": 2, "policy_kwargs": {"net_arch": [16, 16]}}}
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, cfg)), "--out", str(runs), "--no-progress-bar"]) == 0
    policy = load_policy(_run_dir(runs) / "final")
    action, _ = policy.predict(np.zeros((3, 16), dtype=np.float32))
    assert action.shape == (3, 2) and np.all(np.abs(action) <= 1)
