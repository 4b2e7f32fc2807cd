"""The task in parts: replaceable reward, SAME_STEP autoreset, residual wrapper, friction
estimator setting, and the public namespace."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import fourws_gym as fw
from fourws_gym.controllers.residual import ResidualPolicy
from fourws_gym.spec import FOURWS_OBS, INFO_NAMES
from fourws_gym.task import STABILITY_TERMS, RewardFunction, StabilityReward


class InsideOnly(RewardFunction):
    names = ("inside", "tracking")

    def terms(self, info, action, previous_action, terminated):  # type: ignore[no-untyped-def]
        err = (info["yaw_rate"] - info["yaw_rate_ref"]) / info["yaw_rate_max"]
        return {"inside": 1.0 - info["cost"], "tracking": -np.minimum(err**2, 1.0)}


def _drive(env: gym.Env, steps: int, seed: int = 3) -> list[tuple[float, dict]]:  # type: ignore[type-arg]
    env.reset(seed=seed)
    out = []
    rng = np.random.default_rng(0)
    for _ in range(steps):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append((r, info))
        if term or trunc:
            break
    return out


def test_custom_reward_replaces_the_default_and_reports_its_terms() -> None:
    env = fw.FourWSEnv(scenario="seed000_wet", reward=InsideOnly())
    base = fw.FourWSEnv(scenario="seed000_wet")
    for (r, info), (_r0, info0) in zip(_drive(env, 200), _drive(base, 200)):
        assert set(info["reward_terms"]) == {"inside", "tracking"}
        err = (info["yaw_rate"] - info["yaw_rate_ref"]) / info["yaw_rate_max"]
        assert r == pytest.approx(1.0 - info["cost"] - min(err**2, 1.0), abs=1e-12)
        # the dynamics do not depend on the reward
        assert info["beta"] == info0["beta"] and info["yaw_rate"] == info0["yaw_rate"]
        assert set(info0["reward_terms"]) == set(STABILITY_TERMS)


def test_plain_function_reward_and_vector_env() -> None:
    def fn(info, action, previous_action, terminated):  # type: ignore[no-untyped-def]
        return {"minus_beta_sq": -(info["beta"] ** 2), "actuation": -np.sum(action**2, axis=1)}

    venv = fw.FourWSVectorEnv(4, reward=fn)
    venv.reset(seed=0)
    a = np.full((4, 2), 0.5)
    _, r, _, _, info = venv.step(a)
    np.testing.assert_allclose(r, -(info["beta"] ** 2) - 0.5, rtol=1e-12)
    assert set(info["reward_terms"]) == {"minus_beta_sq", "_minus_beta_sq", "actuation", "_actuation"}


def test_builtin_reward_equals_its_python_terms() -> None:
    """StabilityReward runs in the kernel; its terms() over the info row gives the same."""
    venv = fw.FourWSVectorEnv(8, reward_weights={"tracking": 0.7})
    venv.reset(seed=5)
    rng = np.random.default_rng(1)
    prev = np.zeros((8, 3))
    for _ in range(150):
        a = rng.uniform(-1, 1, (8, 2))
        _, r, term, _, info = venv.step(a)
        full = np.zeros((8, 3))
        full[:, :2] = a
        rew = StabilityReward({"tracking": 0.7})
        rew.n_used = 2.0
        t = rew.terms(info, full, prev, term)
        np.testing.assert_allclose(sum(t.values()), r, rtol=1e-12, atol=1e-12)
        for name in STABILITY_TERMS:
            np.testing.assert_allclose(t[name], info["reward_terms"][name], rtol=1e-12, atol=1e-12)
        prev = full
        if term.any():
            break


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"reward": 3}, "reward=3"),
        ({"reward": InsideOnly(), "reward_weights": {"tracking": 1.0}}, "reward_weights"),
        ({"reward_weights": {"trackng": 1.0}}, "trackng"),
    ],
)
def test_reward_argument_errors(kwargs: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=message):
        fw.FourWSEnv(**kwargs)


def test_reward_returning_wrong_terms_is_an_error() -> None:
    class Bad(RewardFunction):
        names = ("a",)

        def terms(self, info, action, previous_action, terminated):  # type: ignore[no-untyped-def]
            return {"b": info["beta"]}

    env = fw.FourWSEnv(reward=Bad())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"returned \['b'\], expected the terms \['a'\]"):
        env.step(np.zeros(2))


def _episodes(env: fw.FourWSVectorEnv, steps: int) -> list[list[tuple[int, float, float]]]:
    """Per sub-env, the completed episodes' (length, return, final beta) under a fixed
    deterministic linear policy of the observation."""
    w = np.random.default_rng(4).uniform(-0.3, 0.3, (len(FOURWS_OBS), 2))
    n = env.num_envs
    obs, _ = env.reset(seed=11)
    eps: list[list[tuple[int, float, float]]] = [[] for _ in range(n)]
    ret, length = np.zeros(n), np.zeros(n, dtype=int)
    same = env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    skip = np.zeros(n, dtype=bool)
    for _ in range(steps):
        obs, r, te, tr, info = env.step(np.clip(obs @ w, -1, 1))
        live = ~skip  # NEXT_STEP: the step after an end only resets
        ret[live] += r[live]
        length[live] += 1
        done = (te | tr) & live
        for i in np.flatnonzero(done):
            beta = info["final_info"]["beta"][i] if same else info["beta"][i]
            eps[i].append((int(length[i]), float(ret[i]), float(beta)))
            ret[i], length[i] = 0.0, 0
        skip = done if not same else np.zeros(n, dtype=bool)
    return eps


def test_same_step_autoreset_drives_the_same_episodes_as_next_step() -> None:
    kw = {"curriculum": {"episode_duration": 2.5}}
    nxt = _episodes(fw.FourWSVectorEnv(3, autoreset_mode=AutoresetMode.NEXT_STEP, **kw), 800)
    same_env = fw.FourWSVectorEnv(3, autoreset_mode="same_step", **kw)
    assert same_env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    same = _episodes(same_env, 800)
    for a, b in zip(nxt, same):
        k = min(len(a), len(b))
        assert k >= 2
        assert a[:k] == b[:k]


def test_same_step_final_obs_is_the_last_observation() -> None:
    env = fw.FourWSVectorEnv(2, scenario="seed000_dry", autoreset_mode=AutoresetMode.SAME_STEP)
    ref = fw.FourWSEnv(scenario="seed000_dry")
    env.reset(seed=0)
    o_ref, _ = ref.reset(seed=0)
    for _ in range(1000):
        o, _, te, tr, info = env.step(np.zeros((2, 2)))
        o_ref, _, te_r, tr_r, _ = ref.step(np.zeros(2))
        if te_r or tr_r:
            assert (te | tr)[0] and info["_final_obs"][0]
            np.testing.assert_array_equal(info["final_obs"][0], o_ref)
            o_new, _ = ref.reset()
            np.testing.assert_array_equal(o[0], o_new)  # the next episode's first observation
            return
        assert not info.get("_final_obs", np.zeros(2, bool))[0]
    pytest.fail("the episode did not end")


def test_residual_wrapper_is_the_residual_policy() -> None:
    venv = fw.FourWSVectorEnv(4, scenario="fmvss126_swd")
    wrapped = fw.ResidualAction(venv, scale=0.3)
    ref = fw.FourWSVectorEnv(4, scenario="fmvss126_swd")
    obs_w, _ = wrapped.reset(seed=0)
    obs_r, _ = ref.reset(seed=0)
    agent = fw.PassiveFWS("sedan")  # a stand-in "agent": constant residual below
    policy = ResidualPolicy(fw.AnalyticFourWS("sedan"), _Const(0.4), 0.3)
    for _ in range(200):
        res = np.full((4, 2), 0.4, dtype=np.float32)
        obs_w, _, _, _, info = wrapped.step(res)
        a, _ = policy.predict(obs_r)
        obs_r, *_ = ref.step(a)
        np.testing.assert_array_equal(obs_w, obs_r)
        assert info["residual_base_action"].shape == (4, 2)
    del agent


class _Const:
    def __init__(self, v: float) -> None:
        self.v = v

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
        return np.full((len(obs), 2), self.v, dtype=np.float32), state


@pytest.mark.parametrize("mode", ["true", "nominal", "estimate"])
def test_friction_estimator_setting(mode: str) -> None:
    env = fw.FourWSEnv(
        scenario="mu_jump", friction_estimator={"mode": mode, "lag_s": 0.05, "bias": 0.0, "nominal": 0.8}
    )
    env.reset(seed=0)
    seen = []
    for _ in range(400):
        _, _, term, trunc, info = env.step(np.zeros(2))
        seen.append((info["t"], info["mu"], info["mu_observed"]))
        if term or trunc:
            break
    t, mu, mu_obs = (np.array(c) for c in zip(*seen))
    if mode == "true":
        np.testing.assert_array_equal(mu_obs, mu)
    elif mode == "nominal":
        assert np.all(mu_obs == 0.8)
    else:  # 50 ms lag, no bias: within 1 % of the true value 0.3 s after the jump at 2.5 s
        assert np.all(np.abs(mu_obs[t > 2.8] - mu[t > 2.8]) < 0.01 * mu[t > 2.8])
        assert mu_obs[np.searchsorted(t, 2.5) + 1] > 0.5  # still lagging right after it


def test_friction_estimator_conflicting_arguments() -> None:
    with pytest.raises(ValueError, match="not both"):
        fw.FourWSEnv(friction_estimator={"mode": "true"}, mu_observation="nominal")
    with pytest.raises(ValueError, match="lag_s"):
        fw.FourWSEnv(friction_estimator={"lag_s": 0.0})


def test_observation_is_a_function_of_the_info_row() -> None:
    """The observation piece reads only the info row: rebuild it from the info by the spec."""
    env = fw.FourWSEnv(scenario="iso3888_2_lane_change")
    obs, info = env.reset(seed=1)
    lim = fw.spec.action_limits(env.unwrapped.vehicle) if hasattr(fw, "spec") else None
    from fourws_gym.spec import action_limits

    lim = action_limits(env.vehicle)
    for _ in range(100):
        obs, _, _, _, info = env.step(np.array([0.3, -0.6]))
    src = {
        "beta_hat": info["beta_observed"], "yaw_rate_hat": info["yaw_rate_observed"], "vx_hat": info["vx_observed"],
        "ay_measured": info["ay_measured"], "yaw_rate_measured": info["yaw_rate_measured"],
        "delta_f_driver": info["delta_f_driver"], "delta_r": info["delta_r"], "front_overlay": info["front_overlay"],
        "yaw_moment": info["yaw_moment"], "yaw_rate_ref": info["yaw_rate_ref_observed"],
        "front_utilization": info["front_utilization_hat"], "rear_utilization": info["rear_utilization_hat"],
        "yaw_utilization": info["yaw_utilization_hat"], "envelope_margin_hat": info["envelope_margin_hat"],
        "mu_observed": info["mu_observed"], "ax_measured": info["ax_measured"],
    }
    scale = {"delta_r": lim[1], "front_overlay": lim[0], "yaw_moment": 1.0}
    for j, name in enumerate(FOURWS_OBS.names):
        s = FOURWS_OBS.scales[j] or scale[name]
        assert obs[j] == pytest.approx(np.clip(src[name] / s, -5, 5), rel=1e-6, abs=1e-6), name
    assert len(INFO_NAMES) == len(set(INFO_NAMES))


def test_public_namespace() -> None:
    for name in ("FourWSEnv", "FourWSVectorEnv", "VehicleParams", "RewardWeights", "Curriculum", "FrictionEstimator",
                 "AnalyticFourWS", "PassiveFWS", "step_steer", "sine_with_dwell", "Maneuver", "simulate",
                 "load_vehicle", "RewardFunction", "ResidualAction"):
        assert hasattr(fw, name), name
    man = fw.Maneuver(fw.step_steer(86.0), fw.SpeedProfile.from_kmh(60.0), fw.FrictionProfile(0.5), 2.0)
    traj = fw.simulate(fw.load_vehicle("sedan"), man)
    assert traj.beta.shape[0] == 201
