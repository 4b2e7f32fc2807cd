"""simulate(): trajectory consistency, equality with a hand-written vehicle.step loop, the
seed 000 demonstration case (60 km/h, 86 deg step, passive FWS), early stops, controllers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fourws_gym import maneuvers as M
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics import envelope as E
from fourws_gym.physics import layout as L
from fourws_gym.physics import vehicle as V
from fourws_gym.simulate import Trajectory, simulate

GRAVITY = 9.81


def seed000_case(mu: float, duration: float = 5.0) -> M.Maneuver:
    """Seed 000 §5: 60 km/h, 86 deg steering-wheel ramp-step (500 deg/s from t = 0.5 s)."""
    return M.Maneuver(
        M.step_steer(86.0), M.SpeedProfile.from_kmh(60.0), M.FrictionProfile(mu), duration
    )


def test_trajectory_arrays_consistent(sedan: VehicleParams) -> None:
    dt = 0.02
    man = M.Maneuver(
        M.step_steer(60.0, 300.0, 0.4), M.SpeedProfile.from_kmh(80.0), M.FrictionProfile(0.8), 3.0
    )
    tr = simulate(sedan, man, dt=dt)
    n = round(3.0 / dt) + 1
    for name, arr in tr.as_dict().items():
        assert arr.shape == (n,), name
        assert np.all(np.isfinite(arr)), name
    np.testing.assert_allclose(tr.t, dt * np.arange(n), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.diff(tr.t), dt, rtol=1e-9)
    assert tr.t[-1] == pytest.approx(3.0)
    # the driver's steer is the ramp-step over the steering ratio; passive FWS
    sw = np.radians(np.clip((tr.t - 0.4) * 300.0, 0.0, 60.0))
    np.testing.assert_allclose(tr.delta_f_driver, sw / sedan.steering_ratio, atol=1e-12)
    np.testing.assert_array_equal(tr.delta_f, tr.delta_f_driver)
    assert np.all(tr.delta_r == 0.0) and np.all(tr.yaw_moment == 0.0)
    np.testing.assert_array_equal(tr.mu, 0.8)
    # envelope columns agree with the envelope module on the recorded state
    np.testing.assert_allclose(tr.yaw_rate_max, 0.8 * GRAVITY / tr.vx, rtol=1e-12)
    a, b = sedan.cg_to_front_axle, sedan.cg_to_rear_axle
    args = (
        tr.beta,
        tr.r,
        tr.vx,
        tr.delta_f,
        tr.delta_r,
        tr.mu,
        tr.alpha_f_sat,
        tr.alpha_r_sat,
        a,
        b,
    )
    np.testing.assert_allclose(tr.envelope_margin, E.envelope_margin(*args), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        tr.envelope_margin_fws, E.envelope_margin(*args, mode="fws"), rtol=1e-9, atol=1e-12
    )
    # slip angles from the recorded state, loads sum to m g
    np.testing.assert_allclose(tr.alpha_f, tr.beta + a * tr.r / tr.vx - tr.delta_f, atol=1e-12)
    np.testing.assert_allclose(tr.alpha_r, tr.beta - b * tr.r / tr.vx - tr.delta_r, atol=1e-12)
    np.testing.assert_allclose(tr.Fzf + tr.Fzr, sedan.mass * GRAVITY, rtol=1e-12)
    # saturation angles never exceed the pure-lateral (kappa = 1) value for the axle load
    assert np.all(
        tr.alpha_f_sat <= np.arctan(3 * 0.8 * tr.Fzf / sedan.tire.cornering_stiffness_front) + 1e-15
    )
    # heading integrates the yaw rate (trapezoid, to O(dt^2))
    psi = np.concatenate([[0.0], np.cumsum(0.5 * dt * (tr.r[1:] + tr.r[:-1]))])
    np.testing.assert_allclose(tr.psi, psi, atol=1e-3)


@pytest.mark.parametrize("preset", ["sedan", "4wdev"])
def test_simulate_equals_step_loop(preset: str) -> None:
    """simulate() is the plant stepped with the profile's inputs (hand-written loop here)."""
    from fourws_gym.params import load_vehicle

    veh = load_vehicle(preset)
    dt, v0, mu = 0.01, 70.0 / 3.6, 0.7
    man = M.Maneuver(M.step_steer(70.0, 400.0, 0.3), M.SpeedProfile(v0), M.FrictionProfile(mu), 2.0)
    tr = simulate(veh, man, dt=dt, n_substeps=2)
    x = np.array([[v0, 0, 0, 0, 0, 0]], dtype=float)
    act = np.zeros((1, 3))
    for k in range(len(tr.t)):
        t = k * dt
        sw = math.radians(min(70.0, max(0.0, (t - 0.3) * 400.0)))
        assert tr.r[k] == pytest.approx(x[0, L.X_R], rel=1e-12, abs=1e-15)
        assert tr.vx[k] == pytest.approx(x[0, L.X_VX], rel=1e-12)
        assert tr.y[k] == pytest.approx(x[0, L.X_Y], rel=1e-12, abs=1e-12)
        x, act, _ = V.step(
            x,
            np.zeros(3),
            {"delta_f": sw / veh.steering_ratio, "v_target": v0, "mu": mu},
            veh,
            act,
            dt=dt,
            n_substeps=2,
        )


def test_seed000_case_passive_fws_leaves_envelope(sedan: VehicleParams) -> None:
    """60 km/h, 86 deg, mu = 0.5: passive FWS leaves S_c (min margin -0.864 measured; the
    rear-only FWS margin -0.744; |beta| peaks at 5.5 deg). At mu = 1.0 it stays inside
    (min margin +0.224 measured)."""
    low = simulate(sedan, seed000_case(0.5))
    high = simulate(sedan, seed000_case(1.0))
    assert low.envelope_margin.min() < 0.0
    assert low.envelope_margin_fws.min() < 0.0  # the rear saturates as well
    assert np.degrees(np.abs(low.beta).max()) > 3.0
    assert high.envelope_margin.min() > -0.05
    assert np.degrees(np.abs(high.beta).max()) < 1.5
    # the lower-friction car is the one far from the origin of the phase plane
    assert np.abs(low.beta).max() > 3 * np.abs(high.beta).max()
    # steady state of the mu = 1 run: yaw rate below the friction bound
    assert np.all(np.abs(high.r) <= high.yaw_rate_max)


def test_stops_below_min_speed(sedan: VehicleParams) -> None:
    """A braking maneuver (20 -> 5 m/s) on a vehicle with min_speed = 10 m/s stops at the
    first sample below 10 m/s."""
    veh = dataclasses.replace(sedan, min_speed=10.0)
    man = M.Maneuver(
        M.constant_steer(0.0),
        M.SpeedProfile(20.0, accel=-3.0, t_start=0.5, t_end=5.5),
        M.FrictionProfile(1.0),
        8.0,
    )
    tr = simulate(veh, man)
    assert len(tr.t) < round(8.0 / 0.01) + 1
    assert tr.vx[-1] < veh.min_speed
    assert np.all(tr.vx[:-1] >= veh.min_speed)
    # the plant tracked the demand: it crossed 10 m/s about (20 - 10)/3 s after the start
    assert tr.t[-1] == pytest.approx(0.5 + 10.0 / 3.0, abs=0.1)
    assert all(len(v) == len(tr.t) for v in tr.as_dict().values())


def test_stop_beta(sedan: VehicleParams) -> None:
    man = M.Maneuver(
        M.step_steer(200.0), M.SpeedProfile.from_kmh(100.0), M.FrictionProfile(0.3), 6.0
    )
    tr = simulate(sedan, man, stop_beta=math.radians(10.0))
    assert abs(tr.beta[-1]) > math.radians(10.0)
    assert np.all(np.abs(tr.beta[:-1]) <= math.radians(10.0))
    assert len(tr.t) < 601


def test_controller_interface(sedan: VehicleParams) -> None:
    """A controller's rear-steer command reaches the plant through the actuator lag; its
    state dict carries the documented keys; bad output raises."""
    seen: dict[str, float] = {}

    def ctrl(t: float, state: dict[str, float]) -> tuple[float, float, float]:
        seen.update(state)
        return 0.0, 0.02, 0.0

    man = M.Maneuver(M.constant_steer(0.0), M.SpeedProfile(20.0), M.FrictionProfile(1.0), 1.0)
    tr = simulate(sedan, man, controller=ctrl)
    keys = {
        "beta",
        "r",
        "vx",
        "ay",
        "delta_f_driver",
        "delta_f",
        "delta_r",
        "alpha_f",
        "alpha_r",
        "mu",
        "Fzf",
        "Fzr",
        "x",
        "y",
        "psi",
    }
    assert keys <= set(seen)
    tau = sedan.actuators.rear_steer_time_constant
    expect = 0.02 * (1 - np.exp(-tr.t / tau))
    # rate limit 0.52 rad/s is not reached by a 0.02 rad step with tau = 50 ms (0.4 rad/s)
    np.testing.assert_allclose(tr.delta_r, expect, rtol=1e-9, atol=1e-15)
    assert tr.r[-1] < 0  # rear steer left alone turns the car right
    with pytest.raises(ValueError, match="controller"):
        simulate(sedan, man, controller=lambda t, s: (0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="controller"):
        simulate(sedan, man, controller=lambda t, s: (0.0, 0.0))  # type: ignore[arg-type,return-value]


def test_simulate_bad_arguments(sedan: VehicleParams) -> None:
    man = seed000_case(1.0, 1.0)
    with pytest.raises(ValueError, match="dt"):
        simulate(sedan, man, dt=0.0)
    with pytest.raises(ValueError, match="n_substeps"):
        simulate(sedan, man, n_substeps=0)
    with pytest.raises(ValueError, match="maneuver"):
        simulate(sedan, "step")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="vehicle"):
        simulate("bus", man)
    assert isinstance(simulate("sedan", man), Trajectory)


# --------------------------------------------------------------------------------------
# past the limit: a coasting spin only dissipates energy; simulate stops at spin-out


def _kinetic_energy(tr: object, veh: object) -> np.ndarray:
    vy = tr.beta * np.maximum(tr.vx, veh.min_speed)  # type: ignore[attr-defined]
    return 0.5 * veh.mass * (tr.vx**2 + vy**2) + 0.5 * veh.yaw_inertia * tr.r**2  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["sedan", "4wdev"])
@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_a_coasting_spin_gains_no_energy(name: str, mu: float) -> None:
    """270 deg sine with dwell at 100 km/h, throttle released at the start of steer, no spin
    stop: the car spins (|beta| past 90 deg) and its kinetic energy never exceeds its start
    by more than 0.1 % (the model drops the steer drag F_y sin(delta), worth a few 100 J);
    the sign error of tan(alpha) past 90 deg used to feed it +15 %."""
    veh = load_vehicle(name)
    man = M.Maneuver(
        M.sine_with_dwell(270.0, 0.7, 0.5, t0=0.5), M.SpeedProfile.from_kmh(100.0, coast_from=0.5),
        M.FrictionProfile(mu), 8.0,
    )
    tr = simulate(veh, man, stop_beta=None)
    assert np.degrees(np.max(np.abs(tr.beta))) > 90.0
    ke = _kinetic_energy(tr, veh)
    assert ke.max() <= 1.001 * ke[0]
    assert ke[-1] < 0.9 * ke[0]  # and it dissipates (the run ends once v_x < min_speed)


def test_simulate_stops_at_spin_out_by_default() -> None:
    veh = load_vehicle("sedan")
    man = M.Maneuver(
        M.sine_with_dwell(270.0, 0.7, 0.5, t0=0.5), M.SpeedProfile.from_kmh(100.0), M.FrictionProfile(0.3), 8.0
    )
    tr = simulate(veh, man)
    assert len(tr.t) < 801 and abs(tr.beta[-1]) > math.radians(15.0) >= np.max(np.abs(tr.beta[:-1]))


def test_coasting_has_no_longitudinal_force() -> None:
    veh = load_vehicle("sedan")
    man = M.Maneuver(
        M.step_steer(30.0, t0=0.5), M.SpeedProfile.from_kmh(80.0, coast_from=1.0), M.FrictionProfile(1.0), 3.0
    )
    tr = simulate(veh, man)
    after = tr.t > 1.0
    # no drive or brake force: the axle loads are the static ones (no longitudinal transfer)
    np.testing.assert_allclose(tr.Fzf[after], veh.static_load_front, rtol=1e-12)
    assert tr.vx[-1] < tr.vx[np.searchsorted(tr.t, 1.0)]  # cornering slows the coasting car
