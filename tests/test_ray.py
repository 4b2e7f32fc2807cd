"""Ray RLlib / Tune integration (agents.ray.train, agents.ray.sweep, agents.ray.policy).

Runs in its own virtual environment with the ``ray`` extra (``bash .ci/run_ray.sh``): the
extra pins gymnasium to RLlib's version, so the main test environment stays as it is. On a
local Ray instance with 2 CPUs: one PPO iteration (checkpoint, restore, export), one SAC
iteration (export), a two-trial Tune sweep, and the CLI joining a running cluster through
``--address``. Tiny batches: the whole file takes about two minutes on 2 cores.
"""

from __future__ import annotations

import csv
import importlib.metadata
import inspect
import json
import os
import re
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

ray = pytest.importorskip(
    "ray",
    reason="ray[rllib] is not installed here: tests/test_ray.py runs in .venv-ray "
    "(bash .ci/run_ray.sh, i.e. pip install -e '.[ray,train,dev]')",
)
pytest.importorskip("ray.rllib", reason="ray is installed without RLlib (ray[rllib])")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import fourws_gym  # noqa: E402, F401
from agents.ray import policy as rllib_policy  # noqa: E402
from agents.ray import sweep as tune_sweep  # noqa: E402
from agents.ray import train as train_rllib  # noqa: E402
from fourws_gym.config import read_yaml  # noqa: E402
from fourws_gym.envs import FourWSEnv  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PPO_YAML = ROOT / "configs" / "train" / "rllib_ppo.yaml"
SAC_YAML = ROOT / "configs" / "train" / "rllib_sac.yaml"
SWEEP_YAML = ROOT / "configs" / "train" / "rllib_sweep.yaml"

TINY = {
    "num_env_runners": 1,
    "num_envs_per_env_runner": 16,
    "rollout_fragment_length": 32,
    "total_timesteps": 0,
    "stop_iters": 1,
    "checkpoint_interval": 0,
}
TINY_PPO_ALGO = {"train_batch_size_per_learner": 512, "minibatch_size": 256, "num_epochs": 1}


def _yaml(path: Path) -> dict:
    return read_yaml(path)


def _tiny_ppo(**over: object) -> train_rllib.RLlibTrainConfig:
    d = _yaml(PPO_YAML)
    d.update(TINY)
    d["algo_kwargs"] = {**d["algo_kwargs"], **TINY_PPO_ALGO}
    d.update(over)
    return train_rllib.config_from_dict(d, "<tiny ppo>")


# ------------------------------------------------------------------------------------------
# gymnasium pinned by the extra
# ------------------------------------------------------------------------------------------
def _rllib_gymnasium_pin() -> str:
    reqs = importlib.metadata.requires("ray") or []
    pins = [m.group(1) for r in reqs
            if (m := re.match(r"gymnasium\s*==\s*([\w.]+).*extra\s*==\s*['\"]rllib['\"]", r))]
    assert pins, f"ray {ray.__version__} declares no gymnasium pin for its rllib extra: {reqs}"
    return pins[0]


def test_gymnasium_is_rllibs_pin_and_env_checker_passes() -> None:
    pin = _rllib_gymnasium_pin()
    assert gym.__version__ == pin, f"gymnasium {gym.__version__} installed, ray[rllib] pins {pin}"
    assert pin == "1.2.2", f"ray[rllib] now pins gymnasium {pin}: update docs/ray.md and this test"
    for actuators in ("rear", "front_rear", "front_rear_yaw"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(gym.make("FourWS-v0", actuators=actuators).unwrapped, skip_render_check=False)
        msgs = [str(w.message) for w in caught if "gymnasium" in (w.filename or "")]
        assert not msgs, f"env checker warnings under gymnasium {pin} ({actuators}): {msgs}"
    env = gym.make_vec("fourws_gym:FourWS-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 16) and obs.dtype == np.float32
    obs, rew, _, _, info = env.step(env.action_space.sample())
    assert rew.shape == (3,) and info["beta"].shape == (3,)
    env.close()


# ------------------------------------------------------------------------------------------
# config validation and env glue (no Ray instance)
# ------------------------------------------------------------------------------------------
def test_shipped_configs_validate() -> None:
    for path in (PPO_YAML, SAC_YAML):
        cfg = train_rllib.load_config(path)
        assert cfg.env_id == "FourWS-v0"
    sweep = tune_sweep.load_sweep_config(SWEEP_YAML)
    assert sweep.metric == "score" and sweep.search_space
    assert not ray.is_initialized()


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"num_env_runner": 2}, "unknown key"),
        ({"algo": "dqn"}, "algo="),
        ({"algo_kwargs": {"learning_rate": 1.0e-3}}, "algo_kwargs: unknown key"),
        ({"env_kwargs": {"actuator": "rear"}}, "env_kwargs"),
        ({"env_kwargs": {"reward_weights": {"inside": -1.0}}}, "inside"),
        ({"model": {"use_lstm": True}}, "model: unknown key"),
        ({"rollout_fragment_length": "long"}, "rollout_fragment_length"),
        ({"total_timesteps": "1e5"}, "total_timesteps"),
        # through fourws_gym.config: nested unknown keys, bools are not ints, ranges
        ({"env_kwargs": {"reward_weights": {"trackin": 0.5}}}, "trackin"),
        ({"env_kwargs": {"curriculum": {"speed_kph": [30.0, 90.0]}}}, "speed_kph"),
        ({"num_env_runners": True}, r"num_env_runners=True must be an integer"),
        ({"num_envs_per_env_runner": 0}, r"num_envs_per_env_runner=0 is out of range"),
        ({"obs_normalization": 1}, r"obs_normalization=1 must be true or false"),
        ({"num_cpus_per_env_runner": "one"}, r"num_cpus_per_env_runner='one' must be a number"),
        ({"model": {"fcnet_hiddens": [64, True]}}, r"fcnet_hiddens\[1\]=True"),
        ({"algo_kwargs": {"lr": "3e-4"}}, r"algo_kwargs.lr='3e-4' is a string"),
        ({"env_kwargs": {"num_envs": 4}}, "set by the trainer"),
        ({"total_timesteps": 0, "stop_iters": 0}, "no end"),
    ],
)
def test_config_errors_before_ray_starts(patch: dict, message: str) -> None:
    d = _yaml(PPO_YAML)
    d.update(patch)
    with pytest.raises(ValueError, match=message):
        train_rllib.config_from_dict(d, "<test>")
    assert not ray.is_initialized()


def test_config_is_frozen_and_round_trips() -> None:
    import dataclasses

    cfg = train_rllib.load_config(PPO_YAML)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 1  # type: ignore[misc]
    again = train_rllib.config_from_dict(yaml.safe_load(yaml.safe_dump(cfg.as_dict())), "<dump>")
    assert again == cfg
    # defaults honoured: a config of one key is complete
    small = train_rllib.config_from_dict({"stop_iters": 1}, "<small>")
    assert small.algo == "ppo" and small.num_envs_per_env_runner == 256
    # a changed copy is checked again
    with pytest.raises(ValueError, match="num_env_runners"):
        dataclasses.replace(cfg, num_env_runners=-1)
    # a caller's dicts are copied, numpy scalars (Tune samples) become Python numbers
    kw = {"reward_weights": {"tracking": np.float64(0.4)}}
    c = train_rllib.config_from_dict({"stop_iters": 1, "env_kwargs": kw}, "<np>")
    kw["reward_weights"]["tracking"] = 9.0
    assert type(c.env_kwargs["reward_weights"]["tracking"]) is float
    assert c.env_kwargs["reward_weights"]["tracking"] == 0.4


def test_yaml_numbers_without_a_dot_are_numbers(tmp_path: Path) -> None:
    text = PPO_YAML.read_text().replace("total_timesteps: 5000000", "total_timesteps: 1e5")
    text = text.replace("lr: 3.0e-4", "lr: 3e-4")
    assert "total_timesteps: 1e5" in text and "lr: 3e-4" in text
    path = tmp_path / "ppo.yaml"
    path.write_text(text)
    cfg = train_rllib.load_config(path)
    assert cfg.total_timesteps == 100_000 and isinstance(cfg.total_timesteps, int)
    assert cfg.algo_kwargs["lr"] == pytest.approx(3.0e-4) and isinstance(cfg.algo_kwargs["lr"], float)
    # the CLI reads the file the same way, with its overrides on top
    args = train_rllib.build_parser("fourws rllib").parse_args(["--config", str(path), "--stop-iters", "2"])
    over = train_rllib.config_with_overrides(args, path)
    assert over.stop_iters == 2 and over.total_timesteps == 0 and over.algo_kwargs["lr"] == cfg.algo_kwargs["lr"]
    # and the sweep loader: samplers' arguments written 1e-4
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SWEEP_YAML.read_text().replace("[1.0e-4, 1.0e-3]", "[1e-4, 1e-3]"))
    assert "[1e-4, 1e-3]" in sweep.read_text()
    s = tune_sweep.load_sweep_config(sweep)
    assert s.search_space["algo_kwargs.lr"] == {"loguniform": [1.0e-4, 1.0e-3]}


def _sweep_data(**over: object) -> dict:
    data = read_yaml(SWEEP_YAML)
    data.update(over)
    return data


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"num_sample": 4}, r"unknown key\(s\) \['num_sample'\]"),
        ({"sb3": {"n_env": 4}}, r"sb3: unknown key\(s\) \['n_env'\]"),
        ({"sb3": {"n_envs": True}}, r"sb3.n_envs=True must be an integer"),
        ({"sb3": {"vec_normalize": "yes"}}, r"vec_normalize='yes' must be true or false"),
        ({"num_samples": True}, r"num_samples=True must be an integer"),
        ({"num_samples": 0}, r"num_samples=0 is out of range"),
        ({"mode": "maximum"}, r"mode='maximum'"),
        ({"scheduler": "pbt"}, r"scheduler='pbt'"),
        ({"metric": "scor"}, r"metric='scor' is not valid"),
        ({"base": "configs/train/nope.yaml"}, r"base='configs/train/nope.yaml': no such file"),
        ({"search_space": {}}, "search_space is empty"),
        ({"search_space": {"lr": {"uniform": [0.1, 0.2]}}}, "must start with one of"),
        ({"search_space": {"algo_kwargs.lr": {"uniform": [1.0, 0.1]}}}, "low < high"),
        ({"search_space": {"algo_kwargs.lr": {"normal": [1.0, 0.1]}}}, "sampler in"),
        ({"search_space": {"algo_kwargs.learning_rate": {"uniform": [0.1, 0.2]}}},
         "algo_kwargs: unknown key"),
        ({"search_space": {"env_kwargs.reward_weights.trackin": {"uniform": [0.1, 0.2]}}},
         "trackin"),
        ({"overrides": {"num_env_runners": True}}, r"num_env_runners=True must be an integer"),
        ({"overrides": {"seed": 2**31}}, r"seed=2147483648 is out of range"),
    ],
)
def test_sweep_config_errors_before_ray_starts(patch: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        tune_sweep.sweep_config_from_dict(_sweep_data(**patch), "<sweep>", ROOT)
    assert not ray.is_initialized()


def test_sweep_config_defaults_and_trial_dicts() -> None:
    data = _sweep_data()
    for key in ("num_samples", "mode", "rank_last_n", "grace_period", "sb3", "output_dir",
                "max_concurrent_trials", "metric", "scheduler"):
        del data[key]
    sweep = tune_sweep.sweep_config_from_dict(data, "<sweep>", ROOT)
    assert (sweep.num_samples, sweep.mode, sweep.scheduler, sweep.metric) == (8, "max", "fifo", "score")
    assert sweep.sb3 == tune_sweep.SB3Settings() and sweep.base_path.samefile(PPO_YAML)
    d = sweep.trial_dict({"env_kwargs.reward_weights.tracking": 0.9, "algo_kwargs.lr": 1.0e-3})
    # base + overrides (nested mappings merged) + the sample at its path; the base is untouched
    assert d["env_kwargs"]["reward_weights"]["tracking"] == 0.9
    assert d["env_kwargs"]["reward_weights"]["inside"] == 0.2
    assert d["algo_kwargs"]["minibatch_size"] == 2048 and d["algo_kwargs"]["lr"] == 1.0e-3
    assert d["algo_kwargs"]["num_epochs"] == 10 and d["stop_iters"] == 30
    assert sweep.base_config["env_kwargs"]["reward_weights"]["tracking"] == 0.5
    assert sweep.base_config["algo_kwargs"]["minibatch_size"] == 4096
    # the SB3 config of a trial is what fourws train's config schema takes
    from agents.common.config import parse_train_config

    sb3, _ = tune_sweep.to_sb3_config(sweep.trial_config({}), sweep.sb3)
    assert list(sb3) == list(tune_sweep.SB3_KEYS)
    parse_train_config(sb3, "<sb3>")


def test_cli_rejects_bad_config_before_ray(tmp_path: Path) -> None:
    d = _yaml(PPO_YAML)
    d["lr"] = 1.0e-3
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d))
    assert train_rllib.main(["--config", str(bad), "--out", str(tmp_path)]) == 2
    assert not ray.is_initialized() and not list(tmp_path.glob("FourWS-v0__*"))


def test_seeds_are_disjoint_between_runners_and_reproducible() -> None:
    a, b = train_rllib.spread_seed(1, 512), train_rllib.spread_seed(2, 512)
    assert not set(a.tolist()) & set(b.tolist())
    np.testing.assert_array_equal(a, train_rllib.spread_seed(1, 512))
    env = train_rllib.RLlibFourWSVectorEnv(4)
    o1, info = env.reset(seed=7)
    assert info == {}
    o2, _ = env.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    for _ in range(5):
        env.step(np.zeros((4, 2), np.float32))
    stats = env.stats.pop()
    assert stats["steps"] == 20 and 0.0 <= stats["outside_steps"] <= 20
    # 20 car-steps of the random curriculum's 6 s episodes at dt = 0.01 s
    assert stats["episode_lengths"] == pytest.approx(20 / 600)
    assert 0.0 <= stats["tracking_sum"] <= 20 and 0.0 <= stats["sideslip_sum"] <= 20


# ------------------------------------------------------------------------------------------
# on a local Ray instance with 2 CPUs
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_ray():
    train_rllib.init_ray(num_cpus=2)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def ppo_run(local_ray, tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "ppo"
    run.mkdir()
    cfg = _tiny_ppo(obs_normalization=True)
    out = train_rllib.train(cfg, run, log=lambda *_: None)
    return run, out


def test_ppo_one_iteration_writes_run_dir(ppo_run) -> None:
    run, out = ppo_run
    assert (run / "config.yaml").is_file()
    assert train_rllib.config_from_dict(_yaml(run / "config.yaml")).obs_normalization
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert len(rows) == 1
    row = rows[0]
    assert int(float(row["iteration"])) == 1 and float(row["env_steps"]) >= 512
    assert float(row["env_steps_per_s"]) > 0
    assert 0.0 <= float(row["time_outside"]) <= 1.0
    assert 0.0 <= float(row["tracking_error"]) <= 1.0
    assert (out["checkpoint"] / "rllib_checkpoint.json").is_file()
    assert out["policy"] == run / "policy.pt" and out["policy"].is_file()


def test_checkpoint_restores_and_trains_on(ppo_run) -> None:
    import torch
    from ray.rllib.algorithms.algorithm import Algorithm
    from ray.rllib.core.columns import Columns

    _, out = ppo_run
    policy = rllib_policy.load_rllib_policy(out["checkpoint"])
    algo = Algorithm.from_checkpoint(str(out["checkpoint"]))
    try:
        assert algo.iteration == 1
        module = algo.get_module()
        assert module is not None
        obs = np.random.default_rng(1).uniform(-1, 1, (32, 16)).astype(np.float32)
        with torch.no_grad():
            mean = module.forward_inference({Columns.OBS: torch.as_tensor(policy.filter(obs))})
        mean = mean[Columns.ACTION_DIST_INPUTS][:, :2].numpy()
        np.testing.assert_allclose(policy.predict(obs)[0], np.clip(mean, -1, 1), atol=1e-6)
        result = algo.train()
        assert result["training_iteration"] == 2
    finally:
        algo.stop()


def test_policy_round_trip_and_export(ppo_run, tmp_path: Path) -> None:
    run, out = ppo_run
    from_ckpt = rllib_policy.load_rllib_policy(run)  # run dir -> its policy.pt
    assert isinstance(from_ckpt, rllib_policy.MLPPolicy)
    module_policy = rllib_policy.load_rllib_policy(out["checkpoint"])
    assert isinstance(module_policy, rllib_policy.RLModulePolicy)
    assert module_policy.obs_mean is not None, "MeanStdFilter state not read from checkpoint"
    exported = rllib_policy.export_policy(out["checkpoint"], tmp_path / "p.pt")
    mlp = rllib_policy.load_rllib_policy(exported)
    assert mlp.actuators == "front_rear" and mlp.env_kwargs["vehicle"] == "sedan"
    env = gym.make_vec("FourWS-v0", num_envs=8, vectorization_mode="vector_entry_point",
                       **mlp.env_kwargs)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        a_mod, state = module_policy.predict(obs, deterministic=True)
        a_mlp, _ = mlp.predict(obs, state=None, episode_start=np.ones(8, bool))
        assert state is None and a_mlp.shape == (8, 2) and a_mlp.dtype == np.float32
        np.testing.assert_allclose(a_mlp, a_mod, atol=1e-5)
        obs, *_ = env.step(a_mlp)
    single, _ = mlp.predict(obs[0])
    assert single.shape == (2,)
    np.testing.assert_allclose(single, mlp.predict(obs)[0][0], atol=1e-6)
    stoch, _ = mlp.predict(obs, deterministic=False)
    assert stoch.shape == (8, 2) and np.all(np.abs(stoch) <= 1.0)
    assert rllib_policy.is_rllib_agent(exported) and rllib_policy.is_rllib_agent(run)
    assert not rllib_policy.is_rllib_agent(tmp_path)
    # the exported file loads and acts with Ray unimportable (the main test environment)
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "import numpy as np\n"
        "from agents.ray.policy import load_rllib_policy\n"
        f"p = load_rllib_policy({str(exported)!r})\n"
        "a, _ = p.predict(np.zeros((4, 16), np.float32))\n"
        "assert a.shape == (4, 2)\n"
        "print('ok', 'ray' in sys.modules and sys.modules['ray'] is not None)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok False"


def test_sac_one_iteration_exports_tanh_policy(local_ray, tmp_path: Path) -> None:
    d = _yaml(SAC_YAML)
    d.update({**TINY, "num_env_runners": 0, "rollout_fragment_length": 4})
    d["algo_kwargs"] = {**d["algo_kwargs"], "num_steps_sampled_before_learning_starts": 64,
                        "train_batch_size_per_learner": 64}
    d["model"] = {"fcnet_hiddens": [32, 32], "fcnet_activation": "relu"}
    cfg = train_rllib.config_from_dict(d, "<tiny sac>")
    out = train_rllib.train(cfg, tmp_path, log=lambda *_: None)
    mlp = rllib_policy.load_rllib_policy(out["policy"])
    assert isinstance(mlp, rllib_policy.MLPPolicy) and mlp.squash == "tanh"
    module_policy = rllib_policy.load_rllib_policy(out["checkpoint"])
    obs = np.random.default_rng(2).uniform(-2, 2, (64, 16)).astype(np.float32)
    np.testing.assert_allclose(mlp.predict(obs)[0], module_policy.predict(obs)[0], atol=1e-5)


def test_tune_sweep_two_trials_writes_sb3_best_config(local_ray, tmp_path: Path) -> None:
    data = {
        "base": str(PPO_YAML),
        "overrides": {**TINY, "num_env_runners": 0, "export_policy": False,
                      "algo_kwargs": TINY_PPO_ALGO},
        "search_space": {
            "env_kwargs.reward_weights.tracking": {"uniform": [0.2, 1.0]},
            "algo_kwargs.lr": {"loguniform": [1.0e-4, 1.0e-3]},
            "algo_kwargs.clip_param": {"choice": [0.1, 0.3]},
        },
        "num_samples": 2,
        "output_dir": str(tmp_path),
        "name": "sweep",
    }
    sweep = tune_sweep.sweep_config_from_dict(data, "<test sweep>", ROOT)
    res = tune_sweep.run_sweep(sweep, log=lambda *_: None)
    out = tmp_path / "sweep"
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 2 and all(r["status"] == "OK" for r in rows)
    assert "| trial |" in (out / "results.md").read_text()
    best = yaml.safe_load((out / "best_config.yaml").read_text())
    # exactly the SB3 training-config keys, in order, with SB3 / FourWSEnv argument names
    assert list(best) == list(tune_sweep.SB3_KEYS)
    assert best["algo"] == "ppo" and best["env_id"] == "FourWS-v0"
    sb3_ppo = pytest.importorskip("stable_baselines3").PPO
    assert set(best["algo_kwargs"]) <= set(inspect.signature(sb3_ppo.__init__).parameters)
    assert set(best["env_kwargs"]) <= set(inspect.signature(FourWSEnv.__init__).parameters)
    FourWSEnv(**best["env_kwargs"]).close()
    for key in ("learning_rate", "gamma", "gae_lambda", "clip_range", "ent_coef"):
        assert isinstance(best["algo_kwargs"][key], float), (key, best["algo_kwargs"][key])
    for key in ("n_steps", "batch_size", "n_epochs"):
        assert isinstance(best["algo_kwargs"][key], int), key
    assert best["algo_kwargs"]["n_steps"] == TINY["rollout_fragment_length"]
    params = res["best_params"]
    assert best["algo_kwargs"]["learning_rate"] == pytest.approx(params["algo_kwargs.lr"])
    assert best["algo_kwargs"]["clip_range"] == pytest.approx(params["algo_kwargs.clip_param"])
    assert best["env_kwargs"]["reward_weights"]["tracking"] == pytest.approx(
        params["env_kwargs.reward_weights.tracking"])
    # the SB3 pipeline's own strict loader (keys, types, SB3 argument names, the env stack)
    from agents.train import load_config as sb3_load_config

    sb3_cfg = sb3_load_config(out / "best_config.yaml")
    assert sb3_cfg.algo == "ppo" and sb3_cfg.n_envs == tune_sweep.SB3Settings().n_envs
    assert sb3_cfg.algo_kwargs["learning_rate"] == pytest.approx(params["algo_kwargs.lr"])
    rl = train_rllib.load_config(out / "best_rllib_config.yaml")
    assert rl.algo_kwargs["lr"] == pytest.approx(params["algo_kwargs.lr"])
    assert rllib_policy.load_rllib_policy(out / "best_policy.pt").action_dim == 2


def test_a_killed_run_resumes_from_its_newest_checkpoint(local_ray, tmp_path: Path) -> None:
    """``fourws rllib --resume``: a run whose process died after its iteration-2 checkpoint
    (its final checkpoint missing, progress.csv one row ahead) continues from that checkpoint:
    the algorithm's state is restored (its env-step counter goes on from the checkpoint's),
    the rows after it are redone, and the run ends with its final checkpoint."""
    cfg = _tiny_ppo(stop_iters=3, checkpoint_interval=1, keep_checkpoints=3, export_policy=False)
    run = tmp_path / "run"
    run.mkdir()
    train_rllib.train(cfg, run, log=lambda *_: None)
    full = list(csv.DictReader((run / "progress.csv").open()))
    assert [int(float(r["iteration"])) for r in full] == [1, 2, 3]
    import shutil

    shutil.rmtree(run / "checkpoints" / "final")  # killed before it: iter_000002 is the newest
    assert train_rllib.latest_checkpoint(run).name == "iter_000002"
    logs: list[str] = []
    out = train_rllib.train(cfg, run, log=logs.append, resume=True)
    assert any("resuming" in line and "iteration 2" in line for line in logs), logs
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert [int(float(r["iteration"])) for r in rows] == [1, 2, 3]
    assert rows[:2] == full[:2]  # kept as written
    assert float(rows[2]["env_steps"]) > float(rows[1]["env_steps"]) >= 2 * 512  # the counter went on
    assert json.loads((out["checkpoint"] / train_rllib.ITER_FILE).read_text())["iteration"] == 3
    # a finished run resumed does nothing more
    again = train_rllib.train(cfg, run, log=lambda *_: None, resume=True)
    assert again["checkpoint"] == out["checkpoint"] and len(list(csv.DictReader((run / "progress.csv").open()))) == 3


# ------------------------------------------------------------------------------------------
# joining a running cluster (ray start --head) through --address
# ------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_cli_joins_running_cluster_with_address(tmp_path: Path) -> None:
    if ray.is_initialized():
        ray.shutdown()  # this process leaves the local instance of the tests above
    ray_bin = Path(sys.executable).parent / "ray"
    port = _free_port()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen(
        [str(ray_bin), "start", "--head", "--block", "--num-cpus", "2", "--port", str(port),
         "--node-ip-address", "127.0.0.1", "--include-dashboard", "false",
         "--disable-usage-stats"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
    )
    try:
        d = _yaml(PPO_YAML)
        d.update(TINY)
        d["algo_kwargs"] = {**d["algo_kwargs"], **TINY_PPO_ALGO}
        d["export_policy"] = False
        cfg_path = tmp_path / "tiny.yaml"
        cfg_path.write_text(yaml.safe_dump(d))
        cmd = [sys.executable, "-m", "agents.ray.train", "--config", str(cfg_path),
               "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "runs")]
        deadline = time.monotonic() + 60
        while True:  # the head needs a few seconds before it accepts drivers
            res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240,
                                 env=env)
            if res.returncode == 0 or time.monotonic() > deadline or "iter" in res.stdout:
                break
            time.sleep(3)
        assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
        assert "Started a local Ray instance" not in res.stderr
        runs = list((tmp_path / "runs").glob("FourWS-v0__rllib-ppo__0__*"))
        assert len(runs) == 1 and (runs[0] / "checkpoints" / "final").is_dir()
        assert len(list(csv.DictReader((runs[0] / "progress.csv").open()))) == 1
    finally:
        head.terminate()
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
