"""FourWS-v0 and its native vector env: API compliance, determinism, task, bad input."""

from __future__ import annotations

import copy
import inspect
import math
import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import fourws_gym
from fourws_gym.envs import FourWSEnv, FourWSVectorEnv
from fourws_gym.mirror import OBS_MIRROR, MirrorSymmetricPolicy, mirror_action, mirror_observation
from fourws_gym.spec import FOURWS_OBS, INFO_NAMES

NOBS = len(FOURWS_OBS)

DESIGN_INFO_KEYS = (
    "beta", "yaw_rate", "vx", "beta_hat", "yaw_rate_hat", "vx_hat", "delta_f", "delta_r",
    "yaw_rate_ref", "mu", "inside_envelope", "envelope_margin", "cost", "Fyf", "Fyr", "t",
    "reward_terms",
)
MODES = ("rear", "front_rear", "front_rear_yaw")


def zeros(env: gym.Env) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=np.float32)


@pytest.mark.parametrize("actuators", MODES)
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(actuators: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("FourWS-v0", actuators=actuators, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_make_without_importing_the_package() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'fourws_gym' not in sys.modules\n"
        "env = gym.make('fourws_gym:FourWS-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f"({len(FOURWS_OBS)},)" in out.stdout


def test_registered_ids_and_make_vec_returns_native_vector_env() -> None:
    assert "FourWS-v0" in gym.registry and "FourWSTrack-v0" in gym.registry
    venv = gym.make_vec("FourWS-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, FourWSVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, NOBS) and obs.dtype == np.float32
    for key in DESIGN_INFO_KEYS:
        assert key in info
        assert "_" + key in info
    assert info["beta"].shape == (3,)
    assert info["inside_envelope"].dtype == np.bool_


def test_info_carries_design_keys_in_si() -> None:
    env = gym.make("FourWS-v0", scenario="seed000_dry")
    obs, info = env.reset(seed=0)
    for _ in range(120):
        obs, _, _, _, info = env.step(zeros(env))
    for key in DESIGN_INFO_KEYS:
        assert key in info, key
    assert isinstance(info["inside_envelope"], bool)
    assert info["vx"] == pytest.approx(60 / 3.6, rel=0.02)  # m/s, not km/h
    assert info["t"] == pytest.approx(1.2)
    # 86 deg steering wheel / ratio 16 = 5.375 deg road wheel, in rad
    assert info["delta_f"] == pytest.approx(math.radians(86 / 16), rel=1e-6)
    assert set(info["reward_terms"]) >= {"inside", "violation", "tracking", "sideslip", "effort", "rate"}
    assert sum(info["reward_terms"].values()) == pytest.approx(env.unwrapped.core.reward[0])


def test_same_seed_same_actions_identical_trajectories() -> None:
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (400, 2)).astype(np.float32)

    def run() -> np.ndarray:
        env = gym.make("FourWS-v0")
        obs, _ = env.reset(seed=42)
        out = [obs]
        for a in actions:
            obs, r, te, tr, info = env.step(a)
            out.append(np.append(obs, [r, info["beta"], info["yaw_rate"]]))
            if te or tr:
                obs, _ = env.reset()
        return np.concatenate([np.ravel(o) for o in out])

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    # different seeds draw different episodes (the first observation may coincide)
    env = gym.make("FourWS-v0")
    env.reset(seed=43)
    r43 = [env.step(actions[k])[1] for k in range(50)]
    env.reset(seed=42)
    r42 = [env.step(actions[k])[1] for k in range(50)]
    assert r42 != r43


@pytest.mark.parametrize(("scenario", "innovation"), [("random", False), ("fmvss126_swd", False), ("random", True)])
def test_vector_env_equals_single_envs_seeded_s_plus_i(scenario: str, innovation: bool) -> None:
    """Sub-env i of the vector env seeded s follows the single env seeded s + i, across
    autoresets (NEXT_STEP), to 1e-9 (also with the innovation observation)."""
    n, s, steps = 4, 7, 900
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    venv = gym.make_vec(
        "FourWS-v0", num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario,
        curriculum={"episode_duration": 3.0}, observe_innovation=innovation,
    )
    vobs, _ = venv.reset(seed=s)
    v_hist = [vobs.copy()]
    v_beta = []
    v_done = []
    for k in range(steps):
        vobs, vr, vte, vtr, vinfo = venv.step(actions[k])
        v_hist.append(vobs.copy())
        v_beta.append(vinfo["beta"].copy())
        v_done.append(vte | vtr)
    resets = 0
    for i in range(n):
        env = gym.make(
            "FourWS-v0", scenario=scenario, curriculum={"episode_duration": 3.0}, observe_innovation=innovation
        )
        obs, _ = env.reset(seed=s + i)
        np.testing.assert_allclose(obs, v_hist[0][i], atol=1e-9, rtol=0)
        need_reset = False
        for k in range(steps):
            if need_reset:  # NEXT_STEP: the vector env resets on this step, ignoring the action
                obs, _ = env.reset()
                need_reset = False
                resets += 1
                np.testing.assert_allclose(obs, v_hist[k + 1][i], atol=1e-6, rtol=0)
                continue
            obs, r, te, tr, info = env.step(actions[k, i])
            np.testing.assert_allclose(obs, v_hist[k + 1][i], atol=1e-6, rtol=0)
            assert abs(info["beta"] - v_beta[k][i]) <= 1e-9
            assert (te or tr) == bool(v_done[k][i])
            need_reset = te or tr
    assert resets >= n  # the comparison covered autoresets
    assert v_hist[0].shape[1] == (17 if innovation else 16)


def test_pickle_and_deepcopy() -> None:
    env = gym.make("FourWS-v0", scenario="seed000_wet")
    env.reset(seed=1)
    for _ in range(30):
        env.step(zeros(env))
    clone = copy.deepcopy(env)
    loaded = pickle.loads(pickle.dumps(env))
    a = np.array([0.2, -0.4], dtype=np.float32)
    results = [e.step(a) for e in (env, clone, loaded)]
    for res in results[1:]:
        np.testing.assert_array_equal(res[0], results[0][0])
        assert res[1] == results[0][1]
    venv = FourWSVectorEnv(3)
    venv.reset(seed=0)
    v2 = pickle.loads(pickle.dumps(venv))
    acts = np.zeros((3, 2), dtype=np.float32)
    np.testing.assert_array_equal(venv.step(acts)[0], v2.step(acts)[0])


def test_subproc_vec_env_works() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # worker processes start fresh (forkserver): the "module:id" form imports the package there
    venv = make_vec_env("fourws_gym:FourWS-v0", n_envs=2, vec_env_cls=SubprocVecEnv, seed=0)
    try:
        obs = venv.reset()
        assert obs.shape == (2, NOBS)
        for _ in range(5):
            obs, rew, done, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
        assert np.all(np.isfinite(rew))
        assert "beta" in infos[0]
    finally:
        venv.close()


def test_zero_actuators_leave_the_envelope_on_the_seed_case_at_low_friction() -> None:
    env = gym.make("FourWS-v0", scenario="seed000_wet")
    env.reset(seed=0)
    costs = []
    while True:
        _, _, te, tr, info = env.step(zeros(env))
        costs.append(info["cost"])
        if te or tr:
            break
    assert np.mean(costs) > 0.3  # the task is not trivial: passive FWS spends >30 % outside


def _run_policy(env: gym.Env, policy) -> float:  # type: ignore[no-untyped-def]
    obs, info = env.reset(seed=0)
    total = 0.0
    while True:
        obs, r, te, tr, info = env.step(policy(obs, info))
        total += r
        if te or tr:
            return total


def test_cancelling_the_driver_scores_below_following() -> None:
    """A policy that takes the driver's steer back (overlay against it, in-phase rear steer to
    kill the yaw) stays near the origin but must score below one that follows the driver."""
    env = gym.make("FourWS-v0", scenario="iso7401_step")
    follow = _run_policy(env, lambda o, i: np.zeros(2, np.float32))

    def cancel(obs, info):  # type: ignore[no-untyped-def]
        s = np.sign(info["delta_f_driver"]) if abs(info["delta_f_driver"]) > 1e-4 else 0.0
        return np.array([-s, s], dtype=np.float32)

    cancelled = _run_policy(env, cancel)
    assert cancelled < follow - 20.0


def test_actions_are_clipped_nan_raises_and_shape_is_checked() -> None:
    env = gym.make("FourWS-v0", scenario="seed000_dry")
    env.reset(seed=0)
    clone = copy.deepcopy(env)
    o1 = env.step(np.array([5.0, -7.0], dtype=np.float32))[0]
    o2 = clone.step(np.array([1.0, -1.0], dtype=np.float32))[0]
    np.testing.assert_array_equal(o1, o2)  # documented: clipped to [-1, 1]
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, np.inf], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    venv = FourWSVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.array([[0, 0], [np.nan, 0]], dtype=np.float32))


def test_unknown_arguments_scenarios_and_modes_list_the_valid_ones() -> None:
    with pytest.raises(TypeError, match="valid: .*actuators"):
        gym.make("FourWS-v0", actuator="rear")
    with pytest.raises(ValueError, match="valid: .*seed000_wet"):
        gym.make("FourWS-v0", scenario="seed000_damp")
    with pytest.raises(ValueError, match="valid: .*front_rear_yaw"):
        gym.make("FourWS-v0", actuators="all")
    with pytest.raises(ValueError, match="reward_weights: unknown key"):
        gym.make("FourWS-v0", reward_weights={"tracking": 1.0, "trackin": 2.0})
    with pytest.raises(ValueError, match="yaw-moment actuator"):
        gym.make("FourWS-v0", vehicle="sedan", actuators="front_rear_yaw")
    with pytest.raises(ValueError, match="dt"):
        gym.make("FourWS-v0", dt=0.0)
    with pytest.raises(ValueError, match="render_mode"):
        FourWSEnv(render_mode="ascii")
    with pytest.raises(ValueError, match="options"):
        gym.make("FourWS-v0").reset(options={"scenario": "x"})


def test_step_before_reset_and_after_end_raise() -> None:
    env = FourWSEnv(scenario="iso7401_step")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    while True:
        *_, te, tr, _ = env.step(np.zeros(2, np.float32))
        if te or tr:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))


def test_user_time_series_scenario() -> None:
    t = np.linspace(0, 3, 31)
    sw = np.where(t > 0.5, 40.0, 0.0)
    env = gym.make(
        "FourWS-v0", scenario={"t_s": t, "steering_wheel_deg": sw, "speed_kmh": 70.0, "mu": 0.8}
    )
    env.reset(seed=0)
    steps = 0
    while True:
        *_, te, tr, info = env.step(zeros(env))
        steps += 1
        if te or tr:
            break
    assert steps == 300
    assert info["steering_wheel"] == pytest.approx(math.radians(40.0))
    assert info["mu"] == pytest.approx(0.8)
    with pytest.raises(ValueError, match="unknown key"):
        gym.make("FourWS-v0", scenario={"t_s": t, "steering_deg": sw})


def test_mirror_maps_and_symmetric_policy_has_no_yaw_drift() -> None:
    env = gym.make("FourWS-v0", scenario="straight")
    obs, _ = env.reset(seed=0)
    m = mirror_observation(obs)
    np.testing.assert_array_equal(mirror_observation(m), obs)
    assert np.array_equal(m[OBS_MIRROR > 0], obs[OBS_MIRROR > 0])
    np.testing.assert_array_equal(mirror_action(np.array([0.3, -0.2])), [-0.3, 0.2])

    class Biased:
        def predict(self, o, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
            o = np.atleast_2d(o)
            a = np.tile([0.0, 0.3], (o.shape[0], 1)) + 0.1 * o[:, [1, 1]]
            return (a if np.ndim(o) == 2 else a[0]).astype(np.float32), state

    def drift(policy) -> float:  # type: ignore[no-untyped-def]
        obs, _ = env.reset(seed=0)
        rs = []
        while True:
            a, _ = policy.predict(obs[None])
            obs, _, te, tr, info = env.step(a[0])
            rs.append(info["yaw_rate"])
            if te or tr:
                return float(np.degrees(np.mean(np.abs(rs[len(rs) // 2 :]))))

    assert drift(Biased()) > 1.0  # an unsymmetric policy yaws the car on a straight road
    assert drift(MirrorSymmetricPolicy(Biased())) < 0.2


def test_docstring_follows_gymnasium_sections() -> None:
    doc = inspect.getdoc(FourWSEnv) or ""
    for section in (
        "## Description", "## Action Space", "## Observation Space", "## Rewards",
        "## Starting State", "## Episode End", "## Arguments", "## Version History",
    ):
        assert section in doc, section
    assert "| Num | Observation" in doc  # the observation table
    assert fourws_gym.__version__


def test_info_names_cover_design() -> None:
    for key in DESIGN_INFO_KEYS[:-1]:
        assert key in INFO_NAMES


def test_ay_innovation_is_the_low_passed_ekf_innovation_and_flags_a_friction_drop() -> None:
    """The ``ay_innovation`` observation is the EKF's a_y innovation (``ay_innovation_raw``:
    measured - predicted before the update) through a first-order low-pass of
    INNOVATION_TAU_S, exactly; on ``mu_jump`` (1.0 -> 0.4 mid-corner) it rises well above
    anything it shows before the jump, which the lagged friction estimate does not."""
    from fourws_gym.controllers import AnalyticFourWS
    from fourws_gym.instrumented import INNOVATION_TAU_S
    from fourws_gym.params import load_vehicle
    from fourws_gym.scenarios import make_scenario
    from fourws_gym.spec import FOURWS_OBS_INNOVATION

    assert FourWSVectorEnv(2).single_observation_space.shape == (len(FOURWS_OBS),)  # opt-in
    env = FourWSVectorEnv(4, vehicle="sedan", scenario="mu_jump", observe_innovation=True)
    assert env.single_observation_space.shape == (len(FOURWS_OBS_INNOVATION),)
    base = AnalyticFourWS("sedan")
    obs, info = env.reset(seed=7)
    j = FOURWS_OBS_INNOVATION.index("ay_innovation")
    np.testing.assert_array_equal(mirror_observation(obs)[:, j], -obs[:, j])
    t_jump = make_scenario("mu_jump", load_vehicle("sedan")).friction.t_jump
    raw, filt, seen, t = [info["ay_innovation_raw"].copy()], [info["ay_innovation"].copy()], [obs[:, j].copy()], [0.0]
    for _ in range(400):
        obs, _, term, trunc, info = env.step(base.predict(obs)[0])
        raw.append(info["ay_innovation_raw"].copy())
        filt.append(info["ay_innovation"].copy())
        seen.append(obs[:, j].copy())
        t.append(float(info["t"][0]))
    raw_a, filt_a, t_a = np.array(raw), np.array(filt), np.array(t)
    np.testing.assert_allclose(np.array(seen), np.clip(filt_a, -5.0, 5.0), rtol=1e-6, atol=1e-7)
    assert np.all(filt_a[0] == 0.0)
    a = 1.0 - math.exp(-(t_a[1] - t_a[0]) / INNOVATION_TAU_S)
    np.testing.assert_allclose(filt_a[1:], filt_a[:-1] + a * (raw_a[1:] - filt_a[:-1]), rtol=1e-9, atol=1e-12)
    before = np.abs(filt_a[(t_a > 0.5) & (t_a < t_jump)]).max(axis=0)
    after = np.abs(filt_a[(t_a >= t_jump) & (t_a < t_jump + 0.2)]).max(axis=0)
    assert np.all(after > 3.0 * before), (before, after)


def test_filter_state_is_a_copy_of_the_ekf_estimate_matching_the_observation() -> None:
    """``FourWSVectorEnv.filter_state``: (N, 4) [beta_hat, r_hat, v_x_hat, theta_hat]; its beta_hat
    and r_hat are the observation's, v_x_hat is info's, theta_hat stays in the filter's range, and writing to
    the copy changes nothing in the env."""
    from fourws_gym.params import load_vehicle
    from fourws_gym.physics.ekf import THETA_MAX, THETA_MIN
    from fourws_gym.spec import decode_observation

    env = FourWSVectorEnv(3, vehicle="sedan", scenario="iso7401_step")
    obs, _ = env.reset(seed=4)
    for _ in range(150):
        obs, _, _, _, info = env.step(np.zeros((3, 2)))
    xh = env.filter_state
    assert xh.shape == (3, 4)
    dec = decode_observation(obs, load_vehicle("sedan"))
    np.testing.assert_allclose(xh[:, 0], dec["beta_hat"], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(xh[:, 1], dec["yaw_rate_hat"], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(xh[:, 2], info["vx_hat"], rtol=1e-12)
    assert np.all(xh[:, 2] > 10.0) and np.all((xh[:, 3] >= THETA_MIN) & (xh[:, 3] <= THETA_MAX))
    xh[:] = np.nan
    assert np.all(np.isfinite(env.filter_state))


# ---- issue 21: every observation lies in the declared observation space ---------------------

# vehicles across the range (built inside the tests): the presets, two-track cars whose
# yaw-moment limit is tiny next to the moment their unequal drive forces exert (the body moment
# M_D of the 4WDEV reaches ~1 kN m without any yaw-moment command: 500 x a 2 N m limit), short
# and long steering ratios, a small rack, each tire model, a light car with a tiny yaw inertia
RANGE_VEHICLES: dict[str, tuple[str, dict]] = {  # type: ignore[type-arg]
    "4wdev": ("4wdev", {}),
    "4wdev_tiny_yaw_limit": ("4wdev", {"actuators": {"yaw_moment_max": 2.0}}),
    "two_track_brush_ratio_1": (
        "4wdev",
        {"steering_ratio": 1.0, "tire": {"model": "brush"}, "actuators": {"yaw_moment_max": 50.0}, "cg_height": 1.2},
    ),
    "two_track_linear_ratio_40": ("4wdev", {"steering_ratio": 40.0, "tire": {"model": "linear"}}),
    "two_track_light": (
        "4wdev", {"mass": 300.0, "yaw_inertia": 60.0, "road_wheel_angle_max": math.radians(10.0),
                  "actuators": {"yaw_moment_max": 20.0}},
    ),
    "sedan": ("sedan", {}),
    "sedan_ratio_1": ("sedan", {"steering_ratio": 1.0}),
}


def _range_vehicle(name: str) -> fourws_gym.VehicleParams:
    preset, changes = RANGE_VEHICLES[name]
    return fourws_gym.load_vehicle(preset).with_changes(**changes)


@pytest.mark.parametrize("name", sorted(RANGE_VEHICLES))
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_observation_space_contains_every_observation(name: str, mode: AutoresetMode) -> None:
    """Over the full action range (uniform, bang-bang, far out of range), the strongest
    curriculum steer (steer_level up to 10: the wheels to the rack) on dry and icy roads, with
    and without the innovation component: ``observation_space.contains`` holds on every step,
    for the batch and for every final observation. cc5dd6b left the yaw-moment component
    unclipped: the two-track body moment over the actuator limit reached > 10."""
    veh = _range_vehicle(name)
    actuators = "front_rear_yaw" if veh.has_yaw_moment else "front_rear"
    n = 16
    for innovation in (False, True):
        env = FourWSVectorEnv(
            n, vehicle=veh, actuators=actuators, observe_innovation=innovation, autoreset_mode=mode, dt=0.02,
            curriculum={"steer_level": (0.5, 10.0), "mu": (0.1, 1.5), "speed_kmh": (20.0, 200.0)},
        )
        obs, _ = env.reset(seed=11)
        assert env.observation_space.contains(obs)
        rng = np.random.default_rng(5)
        shape = env.action_space.shape
        for k in range(450):
            kind = (k // 150) % 3
            a = (rng.uniform(-1, 1, shape), np.sign(rng.uniform(-1, 1, shape)), rng.uniform(-40, 40, shape))[kind]
            obs, _, te, tr, info = env.step(a)
            assert env.observation_space.contains(obs), (name, k, obs.min(axis=0), obs.max(axis=0))
            if mode == AutoresetMode.SAME_STEP:
                for i in np.flatnonzero(te | tr):
                    assert env.single_observation_space.contains(info["final_obs"][i])


def test_yaw_moment_observation_is_the_actuator_output() -> None:
    """Observation 8 is the yaw-moment actuator's output over its limit (info
    ``yaw_moment_actuator``, in [-1, 1]); info ``yaw_moment`` stays the moment the tires deliver
    to the body (two-track M_D), which with unequal wheel loads differs from the actuator's and
    may exceed its limit: the ECU does not know it and does not observe it."""
    veh = _range_vehicle("4wdev_tiny_yaw_limit")
    env = FourWSVectorEnv(8, vehicle=veh, actuators="front_rear_yaw", curriculum={"steer_level": (1.0, 4.0)})
    env.reset(seed=3)
    j = FOURWS_OBS.index("yaw_moment")
    rng = np.random.default_rng(0)
    beyond = 0
    for _ in range(400):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, (8, 3)))
        lim = veh.actuators.yaw_moment_max
        np.testing.assert_allclose(obs[:, j], info["yaw_moment_actuator"] / lim, rtol=1e-6, atol=1e-7)
        assert np.all(np.abs(info["yaw_moment_actuator"]) <= lim)
        beyond += int(np.count_nonzero(np.abs(info["yaw_moment"]) > 5.0 * lim))
    assert beyond > 0  # the body moment M_D does leave the actuator's range here


def test_the_parallel_step_gives_the_same_trajectories_with_one_or_two_threads() -> None:
    """From PARALLEL_MIN_ENVS sub-envs on, the vector env steps on numba's threads in blocks of
    rows: observations, rewards, infos and autoresets are bit for bit those of one thread
    (and of the serial kernel below the threshold, sub-env by sub-env).

    Both kernels compiled in this process (tests/conftest.py): with FOURWS_FASTMATH=1, a
    process that loaded some of their callees from numba's cache and compiled others can
    round one sub-env in a few hundred differently in the last bit (docs/performance.md)."""
    import numba

    from fourws_gym.task.core import PARALLEL_MIN_ENVS

    n = PARALLEL_MIN_ENVS + 37  # not a multiple of the block size
    rng = np.random.default_rng(4)
    actions = rng.uniform(-1.2, 1.2, (700, n, 3)).astype(np.float32)

    def run(threads: int, num_envs: int) -> list[np.ndarray]:
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            env = FourWSVectorEnv(num_envs, scenario="random", actuators="front_rear_yaw")
            obs, _ = env.reset(seed=9)
            rows = [obs]
            for a in actions[:, :num_envs]:
                obs, rew, term, trunc, info = env.step(a)
                rows += [obs, rew, term, trunc, info["beta"], info["envelope_margin"]]
            env.close()
            return rows
        finally:
            numba.set_num_threads(before)

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here")
    one, two = run(1, n), run(2, n)
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    assert any(r.dtype == np.bool_ and r.any() for r in one)  # episodes ended and restarted
    small = run(2, 40)  # the serial kernel, the first 40 sub-envs (seeded 9 + i, as above)
    assert all(np.array_equal(a[:40], b) for a, b in zip(one, small))


def test_step_active_and_copy_rows_continue_a_sub_env_exactly() -> None:
    """copy_rows(src, dst) puts sub-env src's whole state into dst, so that dst continues
    exactly as src does; step_active advances only the active sub-envs (the others keep
    their state and observation, report reward 0 and no termination)."""
    env = FourWSVectorEnv(4, scenario="random")
    obs, _ = env.reset(seed=[21, 22, 23, 24])
    rng = np.random.default_rng(1)
    for _ in range(50):
        obs, *_ = env.step(rng.uniform(-1, 1, (4, 2)).astype(np.float32))
    env.copy_rows([0], [3])
    np.testing.assert_array_equal(env.step_active(np.zeros((4, 2), np.float32), np.zeros(4, bool))[0][3], obs[0])
    a = rng.uniform(-1, 1, (4, 2)).astype(np.float32)
    a[3] = a[0]
    frozen = obs[2].copy()
    active = np.array([True, True, False, True])
    for _ in range(30):
        o, r, term, trunc, info = env.step_active(a, active)
        np.testing.assert_array_equal(o[3], o[0])
        assert r[3] == r[0] and info["cost"][3] == info["cost"][0] and r[2] == 0.0
        np.testing.assert_array_equal(o[2], frozen)  # idle: untouched
    with pytest.raises(ValueError, match="active has shape"):
        env.step_active(a, np.ones(3, bool))
    with pytest.raises(ValueError, match="info_keys"):
        env.step_active(a, active, info_keys=("nope",))
    with pytest.raises(ValueError, match=r"dst indices must be in \[0, 4\)"):
        env.copy_rows([0], [4])


_HASH_RUN = """
import hashlib, numpy as np
from fourws_gym.envs.vector_env import FourWSVectorEnv
h = hashlib.sha256()
for veh in ("sedan", "4wdev"):
    env = FourWSVectorEnv(300, vehicle=veh, scenario="random", randomize_vehicle=True, actuators="front_rear")
    env.reset(seed=1000)
    rng = np.random.default_rng(0)
    for k in range(40):
        obs, rew, *_ = env.step(rng.uniform(-1, 1, (300, 2)).astype(np.float32))
        h.update(obs.tobytes()); h.update(rew.tobytes())
print(h.hexdigest())
"""


@pytest.mark.slow
def test_a_process_gives_the_same_bits_with_its_kernels_compiled_or_loaded_from_the_cache(tmp_path: Path) -> None:
    """Strict IEEE kernels: a run of the parallel vector env hashes the same in a process that
    compiles every kernel (FOURWS_NUMBA_CACHE=0) as in one that loads them from numba's on-disk
    cache, and on one numba thread. (With the former fast-math default the cached process's EKF
    observations differed in the last bit: docs/performance.md.)"""
    env = {k: v for k, v in os.environ.items() if k not in ("FOURWS_NUMBA_CACHE", "NUMBA_NUM_THREADS")}

    def run(**extra: str) -> str:
        out = subprocess.run([sys.executable, "-c", _HASH_RUN], env={**env, **extra}, cwd=tmp_path,
                             capture_output=True, text=True, timeout=600, check=True)
        return out.stdout.strip()

    first = run()  # loads the kernels from the cache, or compiles them into it
    fresh = run(FOURWS_NUMBA_CACHE="0")
    cached_one_thread = run(NUMBA_NUM_THREADS="1")  # loads them
    assert first == fresh == cached_one_thread

