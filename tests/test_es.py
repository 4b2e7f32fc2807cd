"""agents.es: the ES residual recipe (policy symmetry, start at the base, config errors,
exact resume after SIGKILL, loading through agents.loading)."""

from __future__ import annotations

import itertools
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
from agents.common.validation import make_env
from agents.es.fitness import member_fitness
from agents.es.policy import MLPResidual, gate_for, init_theta, n_params
from agents.es.settings import settings
from agents.loading import load_agent
from agents.train import load_config, main
from fourws_gym.controllers import AnalyticFourWS
from fourws_gym.envs.vector_env import FourWSVectorEnv
from fourws_gym.mirror import mirror_observation
from fourws_gym.spec import FOURWS_OBS

ROOT = Path(__file__).resolve().parent.parent

TINY_ES = {
    "env_id": "FourWS-v0",
    "algo": "es",
    "seed": 0,
    "residual_scale": 0.5,
    "total_timesteps": 40_000,
    "eval_interval": 15_000,
    "eval_seeds": [0],
    "eval_episodes": 3,
    "resume_interval_s": 0.0,
    "env_kwargs": {"vehicle": "sedan", "actuators": "front_rear", "scenario": "random", "randomize_vehicle": True},
    "algo_kwargs": {"hidden": 4, "pairs": 2, "episodes": 2, "sigma": 0.1, "lr": 0.05, "stats_episodes": 4},
}


def write(tmp: Path, cfg: dict, name: str = "cfg.yaml") -> Path:  # type: ignore[type-arg]
    p = tmp / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def _run_dir(runs: Path) -> Path:
    dirs = [d for d in runs.iterdir() if d.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_shipped_es_config_validates() -> None:
    cfg = load_config(ROOT / "configs" / "train" / "es_residual.yaml")
    assert cfg.algo == "es" and cfg.residual_scale > 0
    settings(cfg.algo_kwargs)


def test_residual_is_mirror_symmetric() -> None:
    from fourws_gym.spec import FOURWS_OBS

    rng = np.random.default_rng(3)
    n_obs, hidden, n_act = len(FOURWS_OBS), 8, 2
    theta = rng.standard_normal(n_params(n_obs, hidden, n_act))
    env = FourWSVectorEnv(6, vehicle="sedan", scenario="random")
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(env.action_space.sample())
    mu = rng.standard_normal(n_obs) * 0.1
    from fourws_gym.mirror import OBS_MIRROR

    mu = np.where(OBS_MIRROR < 0, 0.0, mu)  # as observation_stats gives (mirror-augmented)
    pol = MLPResidual(theta, hidden, mu, np.ones(n_obs), n_act)
    a, _ = pol.predict(obs)
    b, _ = pol.predict(mirror_observation(obs))
    np.testing.assert_allclose(b, -a, atol=1e-6)
    assert np.abs(a).max() > 1e-3  # not trivially zero


def test_initial_policy_is_exactly_the_base(tmp_path: Path) -> None:
    """Zero output layer: the agent's applied actions equal AnalyticFourWS's."""
    cfg = load_config(write(tmp_path, TINY_ES))
    n_obs, hidden = len(FOURWS_OBS), 4
    theta = init_theta(np.random.default_rng(0), n_obs, hidden, 2)
    pol = MLPResidual(theta, hidden, np.zeros(n_obs), np.ones(n_obs), 2)
    env = make_env(cfg, 4)
    obs, _ = env.reset(seed=5)
    base = AnalyticFourWS("sedan", "front_rear")
    for _ in range(30):
        a, _ = pol.predict(obs)
        np.testing.assert_array_equal(a, 0.0)
        applied, base_a = env.compose(obs, a)
        np.testing.assert_allclose(applied, np.clip(base.predict(obs)[0], -1, 1), atol=1e-6)
        obs, *_ = env.step(a)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"algo_kwargs": {**TINY_ES["algo_kwargs"], "hiden": 4}}, r"hiden"),
        ({"algo_kwargs": {**TINY_ES["algo_kwargs"], "sigma": -1.0}}, r"sigma"),
        ({"algo_kwargs": {**TINY_ES["algo_kwargs"], "pairs": 0}}, r"pairs"),
        (
            {"algo_kwargs": {**TINY_ES["algo_kwargs"], "sigma": -1.0}},
            r"algo_kwargs: sigma=-1.0 is out of range; allowed: 0.0 < sigma <= 10.0",
        ),
        ({"algo_kwargs": {**TINY_ES["algo_kwargs"], "ignore_observations": ["beta"]}}, r"'beta' is not an observation"),
        ({"residual_scale": 0.0}, r"residual_scale"),
    ],
)
def test_bad_es_config_names_the_field(tmp_path: Path, change: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=message):
        load_config(write(tmp_path, {**TINY_ES, **change}))


def _cmd(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "agents.train", "--no-progress-bar", *args]


@pytest.mark.slow
def test_es_run_killed_and_resumed_ends_bit_for_bit(tmp_path: Path) -> None:
    """SIGKILL once the ES state has been checkpointed, then --resume: the final parameters,
    the validation record and the step count equal an uninterrupted run's."""
    path = write(tmp_path, TINY_ES)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    ref = tmp_path / "ref"
    subprocess.run(_cmd(["--config", str(path), "--out", str(ref)]), check=True, cwd=ROOT, env=env, timeout=600)
    ref_run = _run_dir(ref)
    runs = tmp_path / "runs"
    runs.mkdir()
    proc = subprocess.Popen(_cmd(["--config", str(path), "--out", str(runs)]), cwd=ROOT, env=env)
    killed = False
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        dirs = list(runs.iterdir())
        if dirs:
            st = dirs[0] / "checkpoints" / "es_state.npz"
            if st.exists() and int(np.load(st)["generation"]) >= 2:
                os.kill(proc.pid, signal.SIGKILL)
                killed = True
                break
        time.sleep(0.01)
    proc.wait(timeout=60)
    assert killed, "the run ended before it could be killed"
    run = _run_dir(runs)
    assert not (run / "done.json").exists()
    out = subprocess.run(_cmd(["--resume", str(run)]), check=True, cwd=ROOT, env=env, timeout=600,
                         capture_output=True, text=True)
    assert "resuming" in out.stdout
    assert (run / "done.json").read_text() == (ref_run / "done.json").read_text()
    a, b = np.load(run / "final" / "policy.npz"), np.load(ref_run / "final" / "policy.npz")
    for k in ("theta", "mu", "sd"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert (run / "eval.csv").read_text() == (ref_run / "eval.csv").read_text()
    # the killed session keeps its record in meta.json (written at its start), the resume adds one
    meta = json.loads((run / "meta.json").read_text())
    assert [s["ended"] for s in meta["sessions"]] == [False, True]
    assert "--config" in meta["sessions"][0]["command"] and "--resume" in meta["sessions"][1]["command"]
    assert meta["sessions"][1]["wall_clock_s"] > 0
    assert meta["wall_clock_s"] == pytest.approx(sum(s["wall_clock_s"] for s in meta["sessions"]), abs=0.11)
    assert json.loads((ref_run / "meta.json").read_text())["sessions"][0]["ended"] is True


def test_trained_es_agent_loads_and_evaluates(tmp_path: Path) -> None:
    """A short run's final/ loads with load_agent, its env stack adds the base, and the
    benchmark's evaluation runs it on the vehicle it never saw."""
    cfg = {**TINY_ES, "total_timesteps": 8_000, "eval_interval": 100_000}
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, cfg)), "--out", str(runs), "--no-progress-bar"]) == 0
    run = _run_dir(runs)
    for f in ("config.yaml", "eval.csv", "learning_curve.png", "done.json", "final/policy.npz", "best/policy.npz"):
        assert (run / f).exists(), f
    assert list((run / "tb").rglob("events.out.tfevents.*"))
    agent = load_agent(run / "final")
    assert isinstance(agent.policy, MLPResidual) and agent.config.residual_scale == 0.5
    from fourws_gym.evaluation import evaluate

    res = evaluate(agent, vehicle="4wdev", scenarios=["iso7401_step"], seeds=[0], make_env=agent.make_env)
    assert np.isfinite(res["iso7401_step"].metrics["max_abs_beta_deg"])


def test_heldout_comparison_is_paired(tmp_path: Path) -> None:
    """agents.heldout drives the agent and AnalyticFourWS on the same episodes: an agent with
    a zero residual (the initial ES policy) scores exactly the baseline's figures."""
    from agents.eval.heldout import compare

    cfg = load_config(write(tmp_path, TINY_ES))
    d = tmp_path / "agent"
    d.mkdir()
    (d / "config.yaml").write_text(yaml.safe_dump(config_dict(cfg)))
    MLPResidual(init_theta(np.random.default_rng(1), 16, 4, 2), 4, np.zeros(16), np.ones(16), 2).save(d)
    r = compare(d, "sedan", episodes=6)
    assert r["reward_difference"] == 0.0
    assert r["agent"] == r["AnalyticFourWS"]


def test_heldout_select_ranks_by_the_training_objective(tmp_path: Path) -> None:
    """agents.heldout --select: each agent's objective per vehicle is compare()'s, the mean
    over the vehicles orders them best first, and the zero residual scores the baseline's
    objective exactly."""
    from agents.eval.heldout import compare, select
    from agents.eval.heldout import main as heldout_main

    cfg = load_config(write(tmp_path, TINY_ES))
    dirs = []
    for name, scale in (("zero", 0.0), ("random", 1.0)):
        d = tmp_path / name
        d.mkdir()
        (d / "config.yaml").write_text(yaml.safe_dump(config_dict(cfg)))
        theta = init_theta(np.random.default_rng(1), 16, 4, 2)
        theta = theta + scale * np.random.default_rng(2).standard_normal(theta.shape)
        MLPResidual(theta, 4, np.zeros(16), np.ones(16), 2).save(d)
        dirs.append(d)
    vehicles = ["sedan", "4wdev"]
    ranked = select(dirs, vehicles, episodes=8)
    by_name = {Path(r["agent"]).name: r for r in ranked}
    for d in dirs:
        for v in vehicles:
            assert by_name[d.name]["objective"][v] == compare(d, v, episodes=8)["agent"]["objective"]
        assert by_name[d.name]["mean_objective"] == pytest.approx(np.mean(list(by_name[d.name]["objective"].values())))
    assert by_name["zero"]["objective"] == by_name["zero"]["AnalyticFourWS"]
    assert by_name["random"]["objective"] != by_name["zero"]["objective"]  # the residual acts
    assert ranked[0]["mean_objective"] > ranked[1]["mean_objective"]
    assert heldout_main(["--select", *[f"--agent={d}" for d in dirs], "--episodes", "8", "--vehicle", "sedan",
                         "--vehicle", "4wdev", "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "heldout.json").read_text())[0]["agent"] == ranked[0]["agent"]
    assert heldout_main(["--episodes", "8"]) == 2  # no agent: a clear error


def test_ignored_observation_does_not_reach_the_residual(tmp_path: Path) -> None:
    """``ignore_observations: [beta_hat]``: the trained residual is the same whatever beta_hat
    is, and still depends on the observations it sees."""
    from fourws_gym.spec import FOURWS_OBS

    cfg = {**TINY_ES, "total_timesteps": 8_000, "eval_interval": 100_000,
           "algo_kwargs": {**TINY_ES["algo_kwargs"], "ignore_observations": ["beta_hat"]}}
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, cfg)), "--out", str(runs), "--no-progress-bar"]) == 0
    policy = MLPResidual.load(_run_dir(runs) / "final")
    env = FourWSVectorEnv(8, vehicle="sedan", scenario="random")
    obs, _ = env.reset(seed=3)
    for _ in range(80):
        obs, *_ = env.step(AnalyticFourWS("sedan").predict(obs)[0])
    i, j = FOURWS_OBS.names.index("beta_hat"), FOURWS_OBS.names.index("yaw_rate_hat")
    a = policy.predict(obs)[0]
    changed = obs.copy()
    changed[:, i] = np.linspace(-3.0, 3.0, len(obs))
    np.testing.assert_array_equal(policy.predict(changed)[0], a)
    other = obs.copy()
    other[:, j] += 0.5
    assert np.abs(policy.predict(other)[0] - a).max() > 1e-6


def test_cvar_fitness_averages_each_members_worst_episodes() -> None:
    fit = np.array([[1.0, 5.0, 2.0, 9.0, 3.0, 7.0, 4.0, 8.0], [0.0, 0.0, 0.0, 0.0, 10.0, 10.0, 10.0, 10.0]])
    np.testing.assert_allclose(member_fitness(fit), [4.875, 5.0])
    np.testing.assert_allclose(member_fitness(fit, 0.25), [1.5, 0.0])  # the worst 2 of 8
    np.testing.assert_allclose(member_fitness(fit, 0.01), [1.0, 0.0])  # at least one episode
    with pytest.raises(ValueError, match="cvar_fraction"):
        settings({"cvar_fraction": 0.0})
    # mixed with the mean: 0.5 x worst quarter + 0.5 x all
    np.testing.assert_allclose(member_fitness(fit, 0.25, 0.5), [0.5 * 1.5 + 0.5 * 4.875, 2.5])
    with pytest.raises(ValueError, match="cvar_weight"):
        settings({"cvar_weight": 1.5})


def test_gated_residual_acts_only_near_the_envelope_edge(tmp_path: Path) -> None:
    """``residual_gate: [0.3, 0.5]``: the residual is exactly 0 where the observed envelope
    margin is >= 0.5, unscaled where it is <= 0.3, linear between; still mirror-symmetric;
    the gate survives save and load."""
    from fourws_gym.spec import FOURWS_OBS

    rng = np.random.default_rng(0)
    n_obs, n_act = len(FOURWS_OBS.names), 2
    theta = rng.standard_normal(n_params(n_obs, 8, n_act))
    mu, sd = np.zeros(n_obs), np.ones(n_obs)
    plain = MLPResidual(theta, 8, mu, sd, n_act)
    gated = MLPResidual(theta, 8, mu, sd, n_act, gate_for((0.3, 0.5), n_obs))
    obs = rng.uniform(-1.0, 1.0, (64, n_obs))
    k = FOURWS_OBS.names.index("envelope_margin_hat")
    obs[:, k] = np.linspace(-0.2, 1.0, 64)
    a, g = plain.predict(obs)[0], gated.predict(obs)[0]
    factor = np.clip((0.5 - obs[:, k]) / 0.2, 0.0, 1.0)
    np.testing.assert_allclose(g, a * factor[:, None], rtol=1e-6, atol=1e-7)
    assert np.all(g[obs[:, k] >= 0.5] == 0.0) and np.abs(a[obs[:, k] >= 0.5]).max() > 1e-3
    np.testing.assert_allclose(gated.predict(mirror_observation(obs))[0], -g, atol=1e-7)
    gated.save(tmp_path / "p")
    np.testing.assert_array_equal(MLPResidual.load(tmp_path / "p").predict(obs)[0], g)
    plain.save(tmp_path / "q")
    assert MLPResidual.load(tmp_path / "q").gate is None
    with pytest.raises(ValueError, match="residual_gate"):
        settings({"residual_gate": [0.5, 0.3]})
    with pytest.raises(ValueError, match="residual_gate"):
        gate_for((0.3, 0.5), n_obs + 2)


def test_innovation_gate_opens_the_residual_on_a_large_innovation(tmp_path: Path) -> None:
    """``innovation_gate: [0.08, 0.2]``: gate = max(margin gate, clip((|nu| - 0.08) / 0.12, 0, 1))
    of the observed a_y innovation nu; far inside S_c a large innovation alone opens it; mirror
    symmetric; it survives save and load; it needs the margin gate, an increasing range and the
    innovation in the observation."""
    from fourws_gym.spec import FOURWS_OBS_INNOVATION

    rng = np.random.default_rng(4)
    n_obs, n_act = len(FOURWS_OBS_INNOVATION), 2
    theta = rng.standard_normal(n_params(n_obs, 8, n_act))
    mu, sd = np.zeros(n_obs), np.ones(n_obs)
    plain = MLPResidual(theta, 8, mu, sd, n_act)
    gated = MLPResidual(theta, 8, mu, sd, n_act, gate_for((0.3, 0.5), n_obs, (0.08, 0.2)))
    obs = rng.uniform(-1.0, 1.0, (64, n_obs))
    k, j = FOURWS_OBS_INNOVATION.index("envelope_margin_hat"), FOURWS_OBS_INNOVATION.index("ay_innovation")
    obs[:, k] = np.where(np.arange(64) % 2 == 0, 0.9, 0.4)  # far inside (gate 0) / near the edge (0.5)
    obs[:, j] = np.linspace(-0.3, 0.3, 64)
    a, g = plain.predict(obs)[0], gated.predict(obs)[0]
    margin_gate = np.clip((0.5 - obs[:, k]) / 0.2, 0.0, 1.0)
    factor = np.maximum(margin_gate, np.clip((np.abs(obs[:, j]) - 0.08) / 0.12, 0.0, 1.0))
    np.testing.assert_allclose(g, a * factor[:, None], rtol=1e-6, atol=1e-7)
    quiet = (obs[:, k] > 0.5) & (np.abs(obs[:, j]) <= 0.08)
    loud = (obs[:, k] > 0.5) & (np.abs(obs[:, j]) >= 0.2)
    assert np.all(g[quiet] == 0.0) and quiet.any()
    np.testing.assert_allclose(g[loud], a[loud], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(gated.predict(mirror_observation(obs))[0], -g, atol=1e-7)
    gated.save(tmp_path)
    np.testing.assert_array_equal(MLPResidual.load(tmp_path).predict(obs)[0], g)
    with pytest.raises(ValueError, match="innovation_gate needs residual_gate"):
        settings({"innovation_gate": [0.08, 0.2]})
    with pytest.raises(ValueError, match="innovation_off < innovation_full"):
        settings({"residual_gate": [0.3, 0.5], "innovation_gate": [0.2, 0.08]})
    with pytest.raises(ValueError, match="observe_innovation: true"):
        gate_for((0.3, 0.5), len(FOURWS_OBS), (0.08, 0.2))


def test_yaw_error_gate_opens_the_residual_while_the_car_lags_the_driver(tmp_path: Path) -> None:
    """``yaw_error_gate: [0.1, 0.25]``: gate = max(margin gate, innovation gate, clip((|r_ref -
    r| - 0.1) / 0.15, 0, 1)) of the observed yaw-rate reference and estimate; far inside S_c a
    large gap alone opens it (a steering reversal the car has not followed yet); without the
    innovation gate the innovation plays no part; mirror symmetric; saved and loaded; it needs
    the margin gate and an increasing range."""
    from fourws_gym.spec import FOURWS_OBS_INNOVATION as SPEC

    rng = np.random.default_rng(5)
    n_obs, n_act = len(SPEC), 2
    theta = rng.standard_normal(n_params(n_obs, 8, n_act))
    mu, sd = np.zeros(n_obs), np.ones(n_obs)
    plain = MLPResidual(theta, 8, mu, sd, n_act)
    gated = MLPResidual(theta, 8, mu, sd, n_act, gate_for((0.3, 0.5), n_obs, None, (0.1, 0.25)))
    obs = rng.uniform(-1.0, 1.0, (64, n_obs))
    k, j = SPEC.index("envelope_margin_hat"), SPEC.index("ay_innovation")
    i_ref, i_r = SPEC.index("yaw_rate_ref"), SPEC.index("yaw_rate_hat")
    obs[:, k] = np.where(np.arange(64) % 2 == 0, 0.9, 0.4)
    obs[:, j] = 5.0  # a huge innovation: no gate of its own here
    obs[:, i_r] = 0.2
    obs[:, i_ref] = 0.2 + np.linspace(-0.4, 0.4, 64) / SPEC.scales[i_ref]
    a, g = plain.predict(obs)[0], gated.predict(obs)[0]
    err = np.abs(obs[:, i_ref] - obs[:, i_r]) * SPEC.scales[i_r]
    factor = np.maximum(np.clip((0.5 - obs[:, k]) / 0.2, 0.0, 1.0), np.clip((err - 0.1) / 0.15, 0.0, 1.0))
    np.testing.assert_allclose(g, a * factor[:, None], rtol=1e-6, atol=1e-7)
    far = obs[:, k] > 0.5
    assert np.all(g[far & (err <= 0.1)] == 0.0) and (far & (err <= 0.1)).any()
    np.testing.assert_allclose(g[far & (err >= 0.25)], a[far & (err >= 0.25)], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(gated.predict(mirror_observation(obs))[0], -g, atol=1e-7)
    gated.save(tmp_path)
    np.testing.assert_array_equal(MLPResidual.load(tmp_path).predict(obs)[0], g)
    with pytest.raises(ValueError, match="yaw_error_gate needs residual_gate"):
        settings({"yaw_error_gate": [0.1, 0.25]})
    with pytest.raises(ValueError, match="error_off < error_full"):
        settings({"residual_gate": [0.3, 0.5], "yaw_error_gate": [0.25, 0.1]})
    s = settings({"residual_gate": [0.3, 0.5], "yaw_error_gate": [0.1, 0.25]})
    assert len(gate_for(s.residual_gate, n_obs, s.innovation_gate, s.yaw_error_gate) or ()) == 11


def test_es_trains_on_the_innovation_observation(tmp_path: Path) -> None:
    """``env_kwargs.observe_innovation: true`` with the innovation gate: the run's policy reads 17
    components, and a policy of the wrong width is a clear error, not a broadcast."""
    cfg = {**TINY_ES, "total_timesteps": 8_000, "eval_interval": 100_000,
           "env_kwargs": {**TINY_ES["env_kwargs"], "observe_innovation": True},
           "algo_kwargs": {**TINY_ES["algo_kwargs"], "residual_gate": [0.3, 0.5], "innovation_gate": [0.08, 0.2]}}
    runs = tmp_path / "runs"
    assert main(["--config", str(write(tmp_path, cfg)), "--out", str(runs), "--no-progress-bar"]) == 0
    policy = MLPResidual.load(_run_dir(runs) / "final")
    assert policy.gate is not None and len(policy.gate) == 6 and len(policy.mu) == 17
    with pytest.raises(ValueError, match="trained on 17"):
        policy.predict(np.zeros((2, 16), np.float32))


def test_vehicle_list_is_cycled_and_each_sub_env_drives_its_own_base(tmp_path: Path) -> None:
    """env_kwargs.vehicle as a list: sub-env i drives vehicle[i % len] with AnalyticFourWS built
    for that vehicle, so a zero residual on sub-env 1 (the 4WDEV) is exactly AnalyticFourWS on
    the 4WDEV's own env with the same seed."""
    from fourws_gym.evaluation import rollout

    env_kwargs = {**TINY_ES["env_kwargs"], "vehicle": ["sedan", "4wdev"]}
    cfg = load_config(write(tmp_path, {**TINY_ES, "env_kwargs": env_kwargs}))
    env = make_env(cfg, 4)
    seeds = [11, 12, 13, 14]
    obs, _ = env.reset(seed=seeds)
    beta = []
    for _ in range(400):
        obs, _, term, trunc, info = env.step(np.zeros((4, 2), dtype=np.float32))
        beta.append(info["beta"].copy())
        if (term | trunc).any():
            break
    beta = np.array(beta)
    for i, veh in ((1, "4wdev"), (2, "sedan")):
        ref_env = FourWSVectorEnv(1, vehicle=veh, scenario="random", randomize_vehicle=True, observe_innovation=True)
        roll = rollout(AnalyticFourWS(veh, "front_rear"), ref_env, seed=[seeds[i]])
        ref = roll.data["beta"][1 : len(beta) + 1, 0]
        np.testing.assert_array_equal(beta[: len(ref), i], ref)


@pytest.mark.parametrize(
    ("vehicle", "episodes", "top", "match"),
    [
        ([], 2, {}, "empty list"),
        (["sedan", "no_such_car.yaml"], 2, {}, r"vehicle\[1\]"),
        (["sedan", "4wdev", "sedan"], 2, {}, "multiple of 3"),
        (["sedan", "4wdev", "sedan", "4wdev"], 4, {}, r"3 validation episodes must be at least"),
        (["sedan", "4wdev", "sedan", "4wdev", "sedan"], 5, {"eval_episodes": 5}, "stats_episodes=4 must be at least"),
    ],
)
def test_vehicle_list_errors(tmp_path: Path, vehicle: list, episodes: int, top: dict, match: str) -> None:  # type: ignore[type-arg]
    cfg = {**TINY_ES, **top, "env_kwargs": {**TINY_ES["env_kwargs"], "vehicle": vehicle},
           "algo_kwargs": {**TINY_ES["algo_kwargs"], "episodes": episodes}}
    with pytest.raises(ValueError, match=match):
        load_config(write(tmp_path, cfg))


def test_vehicle_list_longer_than_the_sub_envs_is_refused() -> None:
    from agents.common.envs import make_vec_env

    with pytest.raises(ValueError, match="3 vehicles for 2 sub-envs"):
        make_vec_env(2, {"vehicle": ["sedan", "4wdev", "sedan"]})


@pytest.mark.parametrize("hidden", [0, 4, 16])
@pytest.mark.parametrize(
    "gate_kind", ["none", "margin", "margin+innovation", "margin+yaw_error", "margin+innovation+yaw_error"]
)
def test_compiled_population_residual_equals_the_numpy_definition(hidden: int, gate_kind: str) -> None:
    """The ES batch's compiled forward pass (one pass over the rows: normalization, both MLP
    passes sharing W1's even and odd partial sums, the mirror, the gate, rows gated to 0
    skipped) equals population_residual_reference to 1e-12, on the innovation observation,
    an ignored input (sd inf) and rows far inside S_c (gate 0)."""
    from agents.es.policy import population_residual, population_residual_reference
    from fourws_gym.spec import FOURWS_OBS_INNOVATION

    rng = np.random.default_rng(hidden)
    P, E, n_obs, n_act = 5, 7, len(FOURWS_OBS_INNOVATION), 2
    thetas = 0.5 * rng.standard_normal((P, n_params(n_obs, hidden, n_act)))
    obs = rng.uniform(-3.0, 3.0, (P, E, n_obs)).astype(np.float32)
    k = FOURWS_OBS_INNOVATION.index("envelope_margin_hat")
    obs[:, ::2, k] = 0.9  # far inside: the margin gate is 0 there
    mu, sd = 0.1 * rng.standard_normal(n_obs), 0.5 + np.abs(rng.standard_normal(n_obs))
    mu[FOURWS_OBS_INNOVATION.mirror_signs < 0] = 0.0
    sd[0] = np.inf
    gate = {"none": None, "margin": gate_for((0.15, 0.35), n_obs),
            "margin+innovation": gate_for((0.15, 0.35), n_obs, (0.08, 0.2)),
            "margin+yaw_error": gate_for((0.15, 0.35), n_obs, None, (0.1, 0.25)),
            "margin+innovation+yaw_error": gate_for((0.15, 0.35), n_obs, (0.08, 0.2), (0.1, 0.25))}[gate_kind]
    got = population_residual(thetas, obs, mu, sd, hidden, n_act, gate)
    want = population_residual_reference(thetas, obs.astype(np.float64), mu, sd, hidden, n_act, gate)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
    assert np.abs(want).max() > 0.05  # the residual acts
    if gate is not None:
        assert (want[:, ::2] == 0.0).all() or gate_kind != "margin"


@pytest.mark.parametrize(
    ("gates", "vehicle"),
    [
        ({}, "sedan"),
        ({"residual_gate": [0.15, 0.35], "innovation_gate": [0.08, 0.2]}, "sedan"),
        ({"residual_gate": [0.15, 0.35]}, ["sedan", "sedan_two_track"]),
    ],
)
def test_forked_population_fitness_is_the_full_one_bit_for_bit(tmp_path: Path, gates: dict, vehicle: object) -> None:  # type: ignore[type-arg]
    """Members simulated once per episode until the gate opens, then forked: the fitness, reward,
    time outside, spins and steps equal population_fitness's exactly, with fewer steps run."""
    from agents.es.fitness import can_fork, population_fitness, population_fitness_forked

    env_kwargs = {**TINY_ES["env_kwargs"], "vehicle": vehicle,
                  "observe_innovation": "innovation_gate" in gates}
    cfg = load_config(write(tmp_path, {**TINY_ES, "env_kwargs": env_kwargs,
                                       "algo_kwargs": {**TINY_ES["algo_kwargs"], **gates}}))
    s = settings(cfg.algo_kwargs)
    P, E, hidden = 5, 4, 4
    n_obs = 17 if "innovation_gate" in gates else 16
    rng = np.random.default_rng(7)
    thetas = 0.8 * rng.standard_normal((P, n_params(n_obs, hidden, 2)))
    mu, sd = np.zeros(n_obs), np.ones(n_obs)
    gate = gate_for(tuple(gates["residual_gate"]), n_obs, tuple(gates.get("innovation_gate") or ()) or None) \
        if gates else None
    seeds = np.array([5_000_011, 5_000_012, 5_000_013, 5_000_014])
    s = settings({**cfg.algo_kwargs, "hidden": hidden})
    env = make_env(cfg, P * E)
    assert can_fork(env)
    full = population_fitness(env, thetas, mu, sd, s, 2, seeds, gate, cfg.objective)
    forked = population_fitness_forked(env, thetas, mu, sd, s, 2, seeds, gate, cfg.objective)
    for key in ("fitness", "reward", "outside", "spin", "steps"):
        np.testing.assert_array_equal(forked[key], full[key], err_msg=key)
    assert len(set(full["fitness"].tolist())) > 1  # the members differ
    if gates:
        assert float(forked["simulated"]) < float(full["simulated"])  # and fewer steps ran


def test_member_slices_cover_the_population_once() -> None:
    from agents.es.pool import member_slices

    for population, workers in ((65, 2), (65, 3), (5, 8), (1, 2), (7, 1)):
        sl = member_slices(population, workers)
        assert len(sl) == min(workers, population)
        assert sl[0][0] == 0 and sl[-1][1] == population
        assert all(a[1] == b[0] for a, b in itertools.pairwise(sl))
        assert all(hi > lo for lo, hi in sl)
        assert max(hi - lo for lo, hi in sl) - min(hi - lo for lo, hi in sl) <= 1


@pytest.mark.parametrize("workers", [2, 3])
def test_population_split_over_processes_is_the_one_process_fitness_bit_for_bit(tmp_path: Path, workers: int) -> None:
    """FitnessPool: the members in slices, each driven by its own forked process with one numba
    thread, give population_fitness_forked's fitness, reward, time outside, spins and steps
    exactly (on a two-vehicle curriculum with both gates, so the slices fork their own trunks)."""
    from agents.es.fitness import population_fitness_forked
    from agents.es.pool import FitnessPool

    gates = {"residual_gate": [0.15, 0.35], "innovation_gate": [0.08, 0.2]}
    env_kwargs = {**TINY_ES["env_kwargs"], "vehicle": ["sedan", "sedan_two_track"], "observe_innovation": True}
    cfg = load_config(write(tmp_path, {**TINY_ES, "env_kwargs": env_kwargs,
                                       "algo_kwargs": {**TINY_ES["algo_kwargs"], **gates}}))
    P, E, hidden = 7, 4, 4
    s = settings({**cfg.algo_kwargs, "hidden": hidden, "pairs": 3, "episodes": E})
    rng = np.random.default_rng(3)
    thetas = 0.8 * rng.standard_normal((P, n_params(17, hidden, 2)))
    mu, sd = np.zeros(17), np.ones(17)
    gate = gate_for((0.15, 0.35), 17, (0.08, 0.2))
    env = make_env(cfg, P * E)
    with FitnessPool(cfg, P, E, workers) as pool:
        assert pool.workers == workers
        for g in range(2):  # the workers keep their envs between generations
            seeds = np.arange(E) + 5_000_100 + 10 * g
            want = population_fitness_forked(env, thetas, mu, sd, s, 2, seeds, gate, cfg.objective)
            got = pool(thetas, mu, sd, s, 2, seeds, gate, cfg.objective)
            for key in ("fitness", "reward", "outside", "spin", "steps"):
                np.testing.assert_array_equal(got[key], want[key], err_msg=key)
            assert len(set(want["fitness"].tolist())) > 1
        procs = pool.processes
        assert len(procs) == workers - 1 and all(p.is_alive() for p in procs)
    assert all(not p.is_alive() for p in procs)  # closed with the pool
    env.close()


def test_a_dead_es_worker_is_a_clear_error(tmp_path: Path) -> None:
    from agents.es.pool import FitnessPool

    cfg = load_config(write(tmp_path, TINY_ES))
    s = settings(cfg.algo_kwargs)
    P, E = s.population, s.episodes
    thetas = np.zeros((P, n_params(16, s.hidden, 2)))
    args = (np.zeros(16), np.ones(16), s, 2, np.arange(E) + 5_000_000)
    with FitnessPool(cfg, P, E, 2) as pool:
        pool(thetas, *args)
        pool.processes[0].kill()
        pool.processes[0].join()
        with pytest.raises(RuntimeError, match="ES worker 1 .* died"):
            pool(thetas, *args)
