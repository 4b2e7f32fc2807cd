"""FourWSTrack-v0: our vehicle on highway-env's roads (env, vehicle class, route, baseline)."""

from __future__ import annotations

import ast
import copy
import dataclasses
import math
import pickle
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

import fourws_gym  # registers the envs
from fourws_gym import instrumented as V
from fourws_gym.config import read_yaml
from fourws_gym.controllers.track import TrackFollower, critical_speeds, rear_steer_law
from fourws_gym.envs import track as T
from fourws_gym.envs import track_env
from fourws_gym.params import EKFParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics.ekf import ekf_step_row
from fourws_gym.spec import INFO_NAMES as FOURWS_INFO_NAMES
from fourws_gym.spec import TRACK_OBS

REQUIRED_INFO = {
    "beta", "yaw_rate", "vx", "beta_hat", "yaw_rate_hat", "vx_hat", "delta_f", "delta_r",
    "yaw_rate_ref", "mu", "inside_envelope", "envelope_margin", "cost", "Fyf", "Fyr", "t",
    "lateral_error", "heading_error", "progress", "off_road", "reward_terms",
}


def make(config: dict | None = None, **kwargs: Any) -> gym.Env:
    return gym.make("FourWSTrack-v0", config=config or {}, **kwargs)


def raw(env: gym.Env) -> T.FourWSTrackEnv:
    """The FourWSTrackEnv under gym.make's wrappers."""
    u = env.unwrapped
    assert isinstance(u, T.FourWSTrackEnv)
    return u


def run_policy(env: gym.Env, policy: Callable[[np.ndarray], np.ndarray], seed: int = 0,
               max_steps: int = 5000) -> dict:
    """Run one episode; per-step arrays of a few info keys and the last info."""
    obs, info = env.reset(seed=seed)
    rows = []
    for _ in range(max_steps):
        action = policy(obs)
        obs, _, terminated, truncated, info = env.step(action)
        rows.append((info["lateral_error"], info["cost"], info["t"]))
        if terminated or truncated:
            break
    arr = np.array(rows)
    return {"ey": arr[:, 0], "cost": arr[:, 1], "t": arr[:, 2], "info": info}


@pytest.fixture(autouse=True)
def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    """No display on the test machines: SDL's off-screen driver for any window."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")


# ---- API and checkers ------------------------------------------------------------------------


def test_make_spaces_and_info_keys() -> None:
    env = make()
    obs, info = env.reset(seed=0)
    u = raw(env)
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (2,)
    assert len(u.obs_names) == obs.shape[0] == len(TRACK_OBS) + 4
    assert u.obs_names[: len(TRACK_OBS)] == TRACK_OBS.names
    assert REQUIRED_INFO <= set(info)
    assert set(FOURWS_INFO_NAMES) <= set(info)  # every FourWS-v0 column, then the track's
    assert isinstance(info["inside_envelope"], bool) and isinstance(info["off_road"], bool)
    assert set(info["reward_terms"]) == set(T.REWARD_NAMES)
    obs, reward, _, _, info = env.step(env.action_space.sample())
    assert REQUIRED_INFO <= set(info) and math.isfinite(float(reward))
    assert 0.0 <= info["cost"] <= 1.0
    # the highway-env world: a Road with its network, our Vehicle subclass on it
    assert isinstance(u.road, Road) and u.vehicle in u.road.vehicles
    assert isinstance(u.vehicle, Vehicle) and isinstance(u.vehicle, T.FourWSVehicle)
    np.testing.assert_allclose(u.vehicle.position, [info["x"], info["y"]])
    # the observation is the documented function of the info (spec.TRACK_OBS scales)
    for name in ("beta_hat", "ay_measured", "ax_measured", "lateral_error", "route_curvature"):
        j = TRACK_OBS.index(name)
        src = {"beta_hat": "beta_observed"}.get(name, name)
        assert obs[j] == pytest.approx(info[src] / TRACK_OBS.scales[j], abs=1e-6)
    assert obs[TRACK_OBS.index("mu_observed")] == pytest.approx(info["mu_observed"], abs=1e-6)


def test_shim_and_render_mode_are_kept() -> None:
    assert track_env.FourWSTrackEnv is T.FourWSTrackEnv
    for mode in (None, "rgb_array", "human"):
        assert raw(make(render_mode=mode)).render_mode == mode


@pytest.mark.parametrize(
    "config",
    [{}, {"scenario": "lane_change", "action": {"longitudinal": True}}],
    ids=["racetrack", "lane_change_longitudinal"],
)
def test_gymnasium_env_checker_without_warnings(config: dict) -> None:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(make(config).unwrapped)
        check_env(make(config, render_mode="rgb_array").unwrapped)


def test_sb3_env_checker_without_warnings() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(make().unwrapped, warn=True)
        check_env(make({"action": {"longitudinal": True}}).unwrapped, warn=True)


def test_action_validation_and_order() -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0], np.float32))
    # clipping: an out-of-range action equals the saturated one
    a = make()
    b = make()
    a.reset(seed=1)
    b.reset(seed=1)
    oa = a.step(np.array([5.0, -7.0], np.float32))[0]
    ob = b.step(np.array([1.0, -1.0], np.float32))[0]
    np.testing.assert_array_equal(oa, ob)
    # stepping an ended episode raises
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
        done = term or trunc
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(2, np.float32))


# ---- seeding --------------------------------------------------------------------------------


def test_seeding_determinism() -> None:
    acts = np.random.default_rng(3).uniform(-0.3, 0.3, (60, 2)).astype(np.float32)

    def trace(seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = make()
        obs, _ = env.reset(seed=seed)
        out, rews = [obs], []
        for act in acts:
            obs, r, term, trunc, _ = env.step(act)
            out.append(obs)
            rews.append(r)
            if term or trunc:
                break
        return np.array(out), np.array(rews)

    o1, r1 = trace(7)
    o2, r2 = trace(7)
    o3, _ = trace(8)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.array_equal(o1[0], o3[0])  # random start differs by seed
    # reset without a seed: next episode of the same stream (different, reproducible)
    e1, e2 = make(), make()
    e1.reset(seed=5)
    e2.reset(seed=5)
    n1, _ = e1.reset()
    n2, _ = e2.reset()
    np.testing.assert_array_equal(n1, n2)
    assert not np.array_equal(n1, e1.reset(seed=5)[0])


def test_sensor_noise_depends_on_seed_not_on_start() -> None:
    cfg = {"randomize_start": False}
    a, b = make(cfg), make(cfg)
    _, ia = a.reset(seed=1)
    _, ib = b.reset(seed=2)
    for k in ("x", "y", "psi", "vx", "beta", "yaw_rate", "beta_hat", "vx_hat"):
        assert ia[k] == ib[k], k  # same start
    assert ia["ay_measured"] != ib["ay_measured"]  # different sensor noise
    oa, ob = a.step(np.zeros(2, np.float32))[0], b.step(np.zeros(2, np.float32))[0]
    assert not np.array_equal(oa, ob)


# ---- configuration ----------------------------------------------------------------------------


def test_unknown_config_key_raises_listing_valid_keys() -> None:
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['speed_limitt'\].*valid keys"):
        make({"speed_limitt": 10.0})
    with pytest.raises(ValueError, match=r"action: unknown key\(s\) \['lateral'\]"):
        make({"action": {"lateral": True}})
    env = make()
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"config": {"durationn": 5.0}})
    with pytest.raises(ValueError, match=r"options: unknown key\(s\) \['cfg'\]"):
        env.reset(options={"cfg": {}})
    # highway-env users edit env.unwrapped.config in place: checked at the next reset
    raw(env).config["scalling"] = 3.0
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['scalling'\]"):
        env.reset()
    del raw(env).config["scalling"]
    raw(env).config["mu"] = -1.0
    with pytest.raises(ValueError, match="mu=-1.0 is out of range"):
        env.reset()
    with pytest.raises(ValueError, match="render_mode"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's own warning comes first
        make(render_mode="rgb")


@pytest.mark.parametrize(
    ("config", "fragment"),
    [
        ({"scenario": "oval"}, "scenario='oval'"),
        ({"vehicle": "tank"}, "vehicle='tank'"),
        ({"target_speed": 100.0}, "target_speed=100.0 is out of range"),
        ({"mu": 0.0}, "mu=0.0 is out of range"),
        ({"laps": 1.5}, "laps=1.5 must be an integer"),
        ({"policy_frequency": 30}, "policy_frequency=30 must divide"),
        ({"simulation_frequency": 50}, "simulation_frequency=50 is out of range"),
        ({"action": {"front_steer_max": 2.0}}, "config.action: front_steer_max=2.0"),
        ({"observation": {"preview_distances": []}}, "preview_distances"),
        ({"sensors": {"yaw_rate_noise_std": 9.0}}, "config.sensors: yaw_rate_noise_std=9.0"),
        ({"randomize_start": 1}, "randomize_start=1 must be true or false"),
        # types
        ({"mu": "0.8"}, "config.mu='0.8' must be a number"),
        ({"action": {"longitudinal": "yes"}}, "config.action.longitudinal='yes' must be true"),
        ({"observation": {"preview_distances": 5.0}}, "preview_distances=5.0 must be a list"),
        ({"action": 3}, "config.action=3 must be a mapping"),
        ({"screen_width": 640.5}, "screen_width=640.5 must be an integer"),
        # unknown nested keys
        ({"friction_estimator": {"lag": 0.1}}, "friction_estimator: unknown key(s) ['lag']"),
        ({"observation": {"preview": [5.0]}}, "observation: unknown key(s) ['preview']"),
        ({"ekf": {"Q": [1.0, 1.0, 1.0]}}, "ekf: unknown key(s) ['Q']"),
        # values of the nested groups
        ({"friction_estimator": {"mode": "guess"}}, "mode='guess' is not valid"),
        ({"friction_estimator": {"bias": 0.9}}, "bias=0.9 is out of range"),
    ],
)
def test_bad_config_values_raise(config: dict, fragment: str) -> None:
    with pytest.raises(ValueError, match=re.escape(fragment)):
        make(config)


def test_front_steer_limit_past_the_rack_is_refused() -> None:
    short = fourws_gym.load_vehicle("sedan").with_changes(road_wheel_angle_max=0.3)
    msg = "action.front_steer_max=0.5 rad is past the road_wheel_angle_max=0.3"
    with pytest.raises(ValueError, match=re.escape(msg)):
        make({"vehicle": short})
    make({"vehicle": short, "action": {"front_steer_max": 0.3}}).reset(seed=0)


def test_config_conventions_of_highway_env() -> None:
    default = T.FourWSTrackEnv.default_config()
    assert default["scenario"] == "racetrack" and default["action"]["longitudinal"] is False
    default["mu"] = 0.3  # a fresh dict each call
    assert T.FourWSTrackEnv.default_config()["mu"] == 1.0
    env = make({"target_speed": 9.0})
    _, info = env.reset(seed=0)
    assert info["vx"] == pytest.approx(9.0)
    # reset(options={"config": ...}) merges (nested dicts key by key) and persists
    _, info = env.reset(seed=0, options={"config": {"target_speed": 11.0,
                                                     "action": {"longitudinal": True}}})
    u = raw(env)
    assert info["vx"] == pytest.approx(11.0)
    assert env.action_space.shape == (3,)
    assert u.config["action"]["front_steer_max"] == 0.5  # merged, not replaced
    _, info = env.reset()
    assert info["vx"] == pytest.approx(11.0)
    # configure() applies at the next reset, as in highway-env
    u.configure({"scenario": "lane_change"})
    assert u.route.name == "racetrack"
    env.reset()
    assert u.route.name == "lane_change" and not u.route.closed
    assert u.metadata["render_fps"] == u.config["policy_frequency"]


def _documented_config() -> dict[str, str]:
    """The hand-written config table of the env docstring: key -> default cell."""
    doc = T.FourWSTrackEnv.__doc__ or ""
    section = doc.split("## Arguments")[1].split("## Version History")[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\s*\| ``([\w.]+)`` \| (.*?) \| (.+) \|\s*$", line)
        if m:
            assert m[1] not in rows, f"{m[1]} documented twice"
            rows[m[1]] = m[2]
    return rows


def test_every_config_key_is_documented_with_its_default() -> None:
    """The docstring's table is written text: it must name exactly the dataclass fields
    (nested ``action.*``, ``observation.*``) and give their defaults."""
    doc = _documented_config()
    nested = {"action": T.ActionConfig, "observation": T.ObservationConfig}
    fields: dict[str, dataclasses.Field] = {}
    for f in dataclasses.fields(T.TrackConfig):
        if f.name in nested:
            fields.update({f"{f.name}.{g.name}": g for g in dataclasses.fields(nested[f.name])})
        else:
            fields[f.name] = f
    assert set(doc) == set(fields), (sorted(set(fields) - set(doc)), sorted(set(doc) - set(fields)))
    defaults = T.FourWSTrackEnv.default_config()
    for key, cell in doc.items():
        want: Any = defaults
        for part in key.split("."):
            want = want[part]
        f = fields[key]
        if f.default_factory is not dataclasses.MISSING and isinstance(want, dict):
            assert cell == f"``{getattr(f.default_factory, '__name__', '?')}()``", key
        elif cell.startswith("``"):
            assert ast.literal_eval(cell.strip("`")) == want, key
        else:  # a formula such as radians(15)
            assert eval(cell, {"radians": math.radians}) == pytest.approx(want), key
    assert 'gym.make("FourWSTrack-v0"' in (T.FourWSTrackEnv.__doc__ or "")


def test_yaml_config_reads_exponents_as_numbers(tmp_path: Path) -> None:
    """PyYAML's YAML 1.1 reads 1e5 as a string; the project's loader reads it as a number."""
    import yaml

    path = tmp_path / "track.yaml"
    path.write_text("mu: 8e-1\ntermination_cost: 2.5e1\naction:\n  acceleration_max: 3e0\n"
                    "friction_estimator:\n  mode: nominal\n  nominal: 6e-1\n")
    assert yaml.safe_load(path.read_text())["mu"] == "8e-1"  # the pitfall
    data = read_yaml(path)
    env = make(data)
    c = raw(env).track_config
    assert (c.mu, c.termination_cost, c.action.acceleration_max) == (0.8, 25.0, 3.0)
    assert c.friction_estimator.nominal == 0.6
    assert raw(env).config["action"]["front_steer_max"] == 0.5  # merged with the defaults
    path.write_text("laps: 1e5\n")
    with pytest.raises(ValueError, match=r"laps=100000 is out of range"):
        make(read_yaml(path))


def test_none_group_means_defaults_and_partial_groups_merge() -> None:
    env = make({"sensors": {"yaw_rate_noise_std": 0.01}, "friction_estimator": {"mode": "true"}})
    u = raw(env)
    assert u.track_config.sensors.yaw_rate_noise_std == 0.01
    assert u.track_config.sensors.lateral_accel_noise_std == 0.1  # default kept
    env.reset(seed=0, options={"config": {"sensors": None}})
    assert u.track_config.sensors == type(u.track_config.sensors)()
    assert u.track_config.friction_estimator.mode == "true"


# ---- route and the world ----------------------------------------------------------------------


def test_route_is_fixed_not_the_nearest_lane() -> None:
    env = make({"randomize_start": False})
    env.reset(seed=0)
    u = raw(env)
    route = u.route
    assert route.closed and 355.0 < route.length < 365.0
    # the route is the road's centerline: 2.5 m left of lane 0 on the first straight
    q = route.at(40.0)
    lane0 = u.road.network.get_lane(("a", "b", 0))
    _, lat = lane0.local_coordinates(np.array([q["x"], q["y"]]))
    assert lat == pytest.approx(2.5, abs=0.05)
    # put the car 1.2 m left of the route: highway-env's nearest lane is lane 1, whose
    # centre is 1.3 m further left; our lateral error is against the route
    veh = u.vehicle
    veh.position = [q["x"] - 1.2 * math.sin(q["psi"]), q["y"] + 1.2 * math.cos(q["psi"])]
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert veh.lane_index == ("a", "b", 1)
    assert info["lateral_error"] == pytest.approx(1.2, abs=0.1)
    assert info["left_edge_distance"] == pytest.approx(5.0 - 1.2, abs=0.1)


def test_route_off_road_agrees_with_highway_env_lanes() -> None:
    env = make()
    env.reset(seed=0)
    u = raw(env)
    route, lanes = u.route, u.road.network.lanes_list()
    rng = np.random.default_rng(0)
    agree = n = 0
    for s in rng.uniform(0.0, route.length, 400):
        q = route.at(float(s))
        for off in rng.uniform(-7.0, 7.0, 3):
            if abs(abs(off) - 5.0) < 0.5:  # within 0.5 m of an edge: the lanes are ragged
                continue
            p = np.array([q["x"] - off * math.sin(q["psi"]), q["y"] + off * math.cos(q["psi"])])
            on_hw = any(lane.on_lane(p) for lane in lanes)
            on_ours = -q["edge_right"] <= off <= q["edge_left"]
            agree += on_hw == on_ours
            n += 1
    assert agree / n > 0.99


def test_vehicle_steps_inside_highway_env_road_like_the_env() -> None:
    env = make({"randomize_start": False})
    env.reset(seed=0)
    u = raw(env)
    twin = copy.deepcopy(u.vehicle)
    road = Road(network=u.road.network, vehicles=[twin])
    twin.road = road
    action = np.array([0.2, -0.5], np.float32)
    rmax = twin.params.actuators.rear_steer_max
    cmd = {"steering": float(action[0]) * 0.5, "rear_steering": float(action[1]) * rmax,
           "acceleration": None}
    twin.act(cmd)
    for _ in range(10):
        env.step(action)
        road.act()  # highway-env's machinery: act() keeps the stored commands
        road.step(1.0 / u.config["policy_frequency"])
    np.testing.assert_allclose(twin.x, u.vehicle.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(twin.xh, u.vehicle.xh, rtol=0, atol=1e-9)
    assert twin.rear_steering < 0.0 < twin.front_steering
    # a highway-env clock of 1/15 s keeps the simulated time to within one physics step
    for _ in range(15):
        road.step(1.0 / 15.0)
    assert twin.time == pytest.approx(0.5 + 1.0, abs=0.011)
    with pytest.raises(ValueError, match="unknown key"):
        twin.act({"steer": 0.1})


# ---- what the ECU knows ------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["true", "nominal", "estimate"])
def test_ecu_friction_comes_from_the_friction_estimator(mode: str) -> None:
    fe = {"mode": mode, "nominal": 0.55, "bias": 0.1, "lag_s": 0.2}
    env = make({"mu": 0.9, "friction_estimator": fe})
    j = TRACK_OBS.index("mu_observed")
    seen = set()
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        for _ in range(5):
            obs, *_, info = env.step(np.zeros(2, np.float32))
        assert info["mu"] == 0.9
        assert obs[j] == pytest.approx(info["mu_observed"], abs=1e-6)
        assert raw(env).vehicle.mu_observed == info["mu_observed"]
        seen.add(round(info["mu_observed"], 12))
    if mode == "true":
        assert seen == {0.9}
    elif mode == "nominal":
        assert seen == {0.55}
    else:  # a per-episode relative bias within +-bias of the road friction
        assert len(seen) == 4 and all(0.9 * 0.9 <= m <= 0.9 * 1.1 for m in seen)


def _replay_ekf(infos: list[dict[str, Any]], mu: float, p: np.ndarray, ekf: EKFParams,
                dt: float) -> np.ndarray:
    """The EKF run again from the info stream (inputs and measurements the env reports)."""
    xh = np.array([0.0, 0.0, infos[0]["vx"], 1.0])  # beta, r, v_x, stiffness scale theta
    P = ekf.P0.copy()
    q = np.ascontiguousarray(np.diag(ekf.Q))
    rr = np.square(ekf.measurement_noise_std)
    A, Pp, Tm = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    uprev = np.array([0.0, 0.0, 0.0, infos[0]["ax_measured"]])
    out = [xh[:3].copy()]
    for info in infos[1:]:
        unow = np.array([info["delta_f"], info["delta_r"], 0.0, info["ax_measured"]])
        ekf_step_row(xh, P, uprev, unow, info["ay_measured"], info["yaw_rate_measured"], mu, p,
                     q, rr, dt, A, Pp, Tm)
        uprev = unow
        out.append(xh[:3].copy())
    return np.array(out)


def test_ekf_and_estimated_envelope_get_the_nominal_vehicle_and_the_given_friction() -> None:
    """A perturbed plant on a 0.9 road; the ECU is told mu = 0.6 ("nominal" mode): the EKF
    (replayed from the reported inputs and measurements) and the estimated envelope must use
    the nominal vehicle and 0.6, as FourWS-v0's instrumented vehicle does, and neither the
    plant nor the road friction."""
    cfg = {"mu": 0.9, "simulation_frequency": 100, "policy_frequency": 100,
           "target_speed": 12.0, "friction_estimator": {"mode": "nominal", "nominal": 0.6}}
    env = make(cfg)
    u = raw(env)
    nominal = load_vehicle("sedan")
    plant = nominal.with_changes(
        mass=1.2 * nominal.mass, yaw_inertia=1.15 * nominal.yaw_inertia,
        tire={"cornering_stiffness_front": 0.8 * nominal.tire.cornering_stiffness_front},
    )
    c = u.track_config
    u.vehicle = T.FourWSVehicle(None, (0.0, 0.0), 0.0, 12.0, params=nominal, plant=plant,
                                sensors=c.sensors, ekf=c.ekf, friction_estimator=c.friction_estimator)
    _, info = env.reset(seed=3)
    infos = [info]
    for k in range(150):
        _, _, term, trunc, info = env.step(np.array([0.08 * math.sin(0.15 * k), 0.3], np.float32))
        infos.append(info)
        assert not (term or trunc)
    est = np.array([[i["beta_hat"], i["yaw_rate_hat"], i["vx_hat"]] for i in infos])
    assert np.ptp(est[:, 1]) > 0.1  # the car was steered
    pn, pp = nominal.to_array(), plant.to_array()
    ours = _replay_ekf(infos, 0.6, pn, c.ekf, 0.01)
    np.testing.assert_allclose(est, ours, rtol=0, atol=1e-10)
    # the replay can tell: the plant's parameters or the road's friction give other estimates
    assert np.max(np.abs(_replay_ekf(infos, 0.6, pp, c.ekf, 0.01) - est)) > 1e-4
    assert np.max(np.abs(_replay_ekf(infos, 0.9, pn, c.ekf, 0.01) - est)) > 1e-6
    # the estimated envelope: observed state, applied steer, given friction, measured a_x, pn
    for i in infos[1::10]:
        e = V.estimated_envelope_row(i["beta_hat"], i["yaw_rate_hat"], i["vx_hat"],
                                     i["delta_f"], i["delta_r"], 0.6, i["ax_measured"],
                                     i["ay_measured"], i["yaw_moment"], pn)
        got = (i["front_utilization_hat"], i["rear_utilization_hat"],
               i["yaw_utilization_hat"], i["envelope_margin_hat"])
        np.testing.assert_allclose(got, e[:4], rtol=0, atol=1e-12)
    # the true envelope and the plant outputs use the plant and the road
    assert u.vehicle.p[L.P_M] == plant.mass and u.vehicle.pn[L.P_M] == nominal.mass
    assert infos[-1]["yaw_rate_max"] == pytest.approx(0.9 * 9.81 / infos[-1]["vx"])


def test_track_vehicle_steps_like_the_shared_instrumented_vehicle() -> None:
    """One physics step of FourWSVehicle equals the front actuator followed by
    instrumented_step_row with the same arrays (nominal ECU vehicle, plant for the plant)."""
    env = make({"randomize_start": False})
    env.reset(seed=2)
    for _ in range(3):
        env.step(np.array([0.2, -0.4], np.float32))
    veh = raw(env).vehicle
    veh.p[L.P_CF] *= 0.85  # a perturbed plant
    twin = copy.deepcopy(veh)
    veh.step(0.01)
    # the same step by hand through the shared kernel
    a = twin.aux
    fa = twin.front
    dt = float(twin.vc[V.VC_DT])
    from fourws_gym.physics.vehicle import actuator_update

    df = actuator_update(a[T.kernel.VA_DF], a[T.kernel.VA_CMD_F], fa[T.kernel.FA_MAX],
                         fa[T.kernel.FA_RATE], 1.0 - math.exp(-dt / fa[T.kernel.FA_TAU]), dt)
    cmd = np.array([0.0, a[T.kernel.VA_CMD_R], 0.0])
    k = np.int64(a[T.kernel.VA_STEP] + 1)
    mu = a[T.kernel.VA_MU]
    V.instrumented_step_row(twin.x, twin.act_state, cmd, df, a[T.kernel.VA_VT], 0.0, mu, mu,
                            twin.p, twin.pn, twin.vc, twin.xh, twin.P, twin.ecu, twin.out,
                            twin.envelope, twin.noise_key, twin.noise_episode, k,
                            *V.instrumented_scratch(twin.vc))
    for name in ("x", "act_state", "xh", "P", "ecu", "out", "envelope"):
        np.testing.assert_array_equal(getattr(veh, name), getattr(twin, name), err_msg=name)


# ---- the baseline --------------------------------------------------------------------------------


def test_baseline_laps_the_racetrack_inside_sc_zero_policy_leaves_the_road() -> None:
    env = make({"target_speed": 10.0})
    policy = TrackFollower.from_env(env)
    res = run_policy(env, lambda o: policy.predict(o)[0])
    info = res["info"]
    assert info["is_success"] and not info["off_road"] and not info["spun_out"]
    assert info["laps_completed"] == 1
    assert info["progress"] >= raw(env).route.length - 1e-6
    assert np.max(np.abs(res["ey"])) < 1.0
    assert np.mean(res["cost"]) < 0.05  # mostly inside S_c
    zero = run_policy(make({"target_speed": 10.0}), lambda o: np.zeros(2, np.float32))
    assert zero["info"]["off_road"] and zero["info"]["t"] < 10.0
    assert zero["info"]["reward_terms"]["termination"] < 0.0


def test_baseline_lane_change_and_batch_predict() -> None:
    env = make({"scenario": "lane_change"})
    policy = TrackFollower.from_env(env)
    res = run_policy(env, lambda o: policy.predict(o)[0])
    info = res["info"]
    assert info["is_success"] and not info["off_road"]
    assert info["y"] == pytest.approx(4.0, abs=0.5)  # ends in lane 1
    obs = np.stack([env.reset(seed=s)[0] for s in range(3)])
    batch, state = policy.predict(obs, state=None, episode_start=np.ones(3, bool))
    assert batch.shape == (3, 2) and batch.dtype == np.float32 and state is None
    np.testing.assert_allclose(batch[1], policy.predict(obs[1])[0], atol=1e-6)


def test_rear_law_dual_critical_speeds() -> None:
    sedan = load_vehicle("sedan")
    v_low, v_high = critical_speeds(sedan)
    assert v_low < sedan.zero_sideslip_speed < v_high
    df = 0.05
    assert rear_steer_law(df, 0.5 * v_low, sedan, (v_low, v_high)) < 0.0  # counter-phase
    assert rear_steer_law(df, 1.2 * v_high, sedan, (v_low, v_high)) > 0.0  # in-phase
    assert rear_steer_law(df, 0.5 * (v_low + v_high), sedan, (v_low, v_high)) == pytest.approx(0)


# ---- rendering ----------------------------------------------------------------------------------


@pytest.mark.parametrize("driver", ["dummy", "offscreen"])
def test_rgb_array_frame_is_drawn_headless(monkeypatch: pytest.MonkeyPatch, driver: str) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", driver)  # highway-env's own viewer is black on dummy
    env = make({"target_speed": 10.0}, render_mode="rgb_array")
    obs, info0 = env.reset(seed=0)
    first = np.asarray(env.render())
    policy = TrackFollower.from_env(env)
    for _ in range(100):  # into the first corner: front and rear wheels steered
        obs, *_, info = env.step(policy.predict(obs)[0])
    frame = np.asarray(env.render())
    # the car moved 50 m and turned; the view followed it (the road under it changed)
    assert math.hypot(info["x"] - info0["x"], info["y"] - info0["y"]) > 40.0
    assert abs(info["psi"] - info0["psi"]) > 0.3
    assert abs(raw(env).vehicle.rear_steering) > 1e-3
    assert (np.abs(frame.astype(int) - first.astype(int)).sum(axis=2) > 30).mean() > 0.01
    assert frame.shape == (600, 600, 3) and frame.dtype == np.uint8
    assert frame.std() > 20.0
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    center = frame[250:350, 250:350].reshape(-1, 3).astype(int)
    car = (center[:, 1] > 150) & (center[:, 0] < 120) & (center[:, 2] < 120)
    assert car.sum() > 100  # the green car sits at the centering position
    inset = frame[10:200, 10:200].astype(int)
    assert (inset.mean(axis=2) > 200).mean() > 0.3  # the light phase-plane inset
    env.close()


def test_human_mode_headless() -> None:
    import pygame

    env = make(render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.step(np.zeros(2, np.float32))
    u = raw(env)
    screen = np.moveaxis(pygame.surfarray.array3d(u.viewer.screen), 0, 1)
    assert screen.std() > 20.0
    env.close()


# ---- copies ------------------------------------------------------------------------------------


def test_deepcopy_and_pickle_continue_identically() -> None:
    env = make(render_mode="rgb_array")
    env.reset(seed=4)
    for _ in range(5):
        env.step(np.array([0.05, 0.1], np.float32))
    env.render()  # a viewer with pygame surfaces exists now
    u = raw(env)
    copies = [copy.deepcopy(u), pickle.loads(pickle.dumps(u))]
    acts = np.random.default_rng(1).uniform(-0.2, 0.2, (20, 2)).astype(np.float32)
    ref = [u.step(a)[0] for a in acts]
    for c in copies:
        assert c.viewer is None and c.vehicle.road is c.road
        np.testing.assert_array_equal(np.array([c.step(a)[0] for a in acts]), np.array(ref))
        assert c.render().shape == (600, 600, 3)
    env.close()


# ---- learning and speed ------------------------------------------------------------------------


@pytest.mark.slow
def test_sb3_ppo_runs() -> None:
    torch = pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = make()
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


@pytest.mark.slow
def test_throughput_above_1000_steps_per_second() -> None:
    env = make()
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-0.2, 0.2, (3000, 2)).astype(np.float32)
    for a in acts[:200]:  # warm-up (numba dispatch)
        if any(env.step(a)[2:4]):
            env.reset()
    t0 = time.perf_counter()
    for a in acts:
        if any(env.step(a)[2:4]):
            env.reset()
    rate = len(acts) / (time.perf_counter() - t0)
    assert rate > 1000.0, rate
