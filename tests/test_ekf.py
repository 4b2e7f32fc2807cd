"""Extended Kalman Filter (seed 000 §2) with the adaptive cornering-stiffness scale theta:
accuracy on a noisy sine maneuver, equality with filterpy's ExtendedKalmanFilter on the same
model (4 states; and, with zero stiffness noise, with the fixed-stiffness 3-state filter),
model/Jacobian consistency incl. d/dtheta, theta's gate at the limit, covariance health over
many steps, bad input, and the beta error with the plant's stiffness +-20 % off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from fourws_gym import maneuvers as M
from fourws_gym.params import EKFParams, SensorParams, VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics import vehicle as V
from fourws_gym.physics.ekf import (
    GATE_HIGH,
    GATE_LOW,
    THETA_MAX,
    THETA_MIN,
    ekf_jacobians,
    ekf_step,
)

DT = 0.01


def sine_run(
    veh: VehicleParams,
    sw_deg: float,
    freq: float,
    kmh: float,
    mu: float,
    seconds: float,
    seed: int,
    sensors: SensorParams | None = None,
) -> dict[str, np.ndarray]:
    """True plant (vehicle.step) on a sine steer, with white sensor noise added here.

    Returns per step k = 1..n the true (beta, r, v_x), the measurements z = (a_y, r) and the
    EKF inputs u = (delta_f, delta_r, M_z, a_x,measured) that produced step k.
    """
    sensors = sensors or SensorParams()
    rng = np.random.default_rng(seed)
    man = M.Maneuver(
        M.sine_steer(sw_deg, freq, 0.5),
        M.SpeedProfile.from_kmh(kmh),
        M.FrictionProfile(mu),
        seconds,
    )
    s, tab = man.to_arrays()
    v0 = kmh / 3.6
    x = np.array([[v0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    act = np.zeros((1, 3))
    n = round(seconds / DT)
    truth, z, u = np.zeros((n, 3)), np.zeros((n, 2)), np.zeros((n, 4))
    for k in range(n):
        dfd = M.steering_wheel_at(s, tab, k * DT) / veh.steering_ratio
        x, act, out = V.step(x, np.zeros(3), {"delta_f": dfd, "v_target": v0, "mu": mu}, veh, act)
        truth[k] = out[0, L.O_BETA], x[0, L.X_R], x[0, L.X_VX]
        z[k] = (
            out[0, L.O_AY] + sensors.lateral_accel_noise_std * rng.standard_normal(),
            x[0, L.X_R] + sensors.yaw_rate_noise_std * rng.standard_normal(),
        )
        ax_m = out[0, L.O_AX] + sensors.longitudinal_accel_noise_std * rng.standard_normal()
        u[k] = dfd + act[0, L.A_OVERLAY], act[0, L.A_REAR], act[0, L.A_MZ], ax_m
    return {"truth": truth, "z": z, "u": u, "v0": np.array(v0)}


def run_package_ekf(
    run: dict[str, np.ndarray], veh: VehicleParams, mu: float, ekf: EKFParams, innovations: list[float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Filter as the env kernel does: predict with the previous step's inputs, update with
    the inputs that produced the measurement (start at theta = 1); the a_y innovations are
    appended to ``innovations`` if given."""
    xh = np.array([[0.0, 0.0, float(run["v0"]), 1.0]])
    P = ekf.P0[None]
    u_prev = np.array([[0.0, 0.0, 0.0, 0.0]])
    xs, Ps = [], []
    for k in range(len(run["z"])):
        u_now = run["u"][k][None]
        xh, P, nu = ekf_step(xh, P, u_prev, u_now, run["z"][k][None], mu, veh, ekf.Q, ekf.R, DT, return_innovation=True)
        if innovations is not None:
            innovations.append(float(nu[0]))
        u_prev = u_now
        xs.append(xh[0].copy())
        Ps.append(P[0].copy())
    return np.array(xs), np.array(Ps)


# --------------------------------------------------------------------------------------
# accuracy


@pytest.mark.parametrize(
    ("sw_deg", "freq", "kmh", "mu"),
    [
        (45.0, 0.5, 80.0, 1.0),  # linear range, beta ~ 1 deg
        (90.0, 0.5, 80.0, 1.0),  # into the nonlinear range, beta ~ 3.7 deg
        (60.0, 0.7, 60.0, 0.5),  # low friction
    ],
)
def test_ekf_sideslip_rmse_on_sine(
    sedan: VehicleParams, sw_deg: float, freq: float, kmh: float, mu: float
) -> None:
    """beta RMSE < 0.3 deg with default sensor noise and EKFParams defaults, nominal model =
    the plant's own parameters and true mu. Measured: 0.040, 0.067, 0.052 deg."""
    run = sine_run(sedan, sw_deg, freq, kmh, mu, seconds=8.0, seed=7)
    xs, _ = run_package_ekf(run, sedan, mu, EKFParams())
    err = xs[:, :3] - run["truth"]
    beta_rmse_deg = math.degrees(float(np.sqrt(np.mean(err[:, 0] ** 2))))
    assert beta_rmse_deg < 0.3
    # the estimate is informative: much better than guessing beta = 0
    assert beta_rmse_deg < 0.5 * math.degrees(float(np.sqrt(np.mean(run["truth"][:, 0] ** 2))))
    assert float(np.sqrt(np.mean(err[:, 1] ** 2))) < 0.005  # r [rad/s], below the gyro noise
    # v_x is only weakly observable: it drifts ~0.1-0.4 m/s over the 8 s (see the report)
    assert float(np.sqrt(np.mean(err[:, 2] ** 2))) < 0.5  # v_x [m/s]
    # theta (the plant is the nominal vehicle) stays near 1
    assert np.all(np.abs(xs[:, 3] - 1.0) < 0.15)


# --------------------------------------------------------------------------------------
# filterpy


class ModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the package's model as prediction: x <- x + dt f(x, u)."""

    fx = np.zeros(4)

    def predict_x(self, u: object = 0) -> None:
        self.x = self.x + DT * self.fx


def filterpy_run(
    run: dict[str, np.ndarray], veh: VehicleParams, mu: float, ekf: EKFParams, dim: int,
    innovations: list[float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """filterpy's EKF (Joseph-form update) on the package's model: ``dim`` = 4 states, or 3
    (the fixed-stiffness filter: the model's (beta, r, v_x) block at theta = 1). Returns the
    estimates, covariances and the largest axle utilization seen at each update; filterpy's
    residual of a_y (``kf.y[0]``) is appended to ``innovations`` if given."""
    kf = ModelEKF(dim_x=dim, dim_z=2)
    kf.x = np.array([0.0, 0.0, float(run["v0"]), 1.0])[:dim]
    kf.P = ekf.P0[:dim, :dim].copy()
    kf.Q = ekf.Q[:dim, :dim].copy()
    kf.R = ekf.R.copy()

    def model(x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        return ekf_jacobians(np.append(x, 1.0)[None, :4], u[None], mu, veh)

    u_prev = np.zeros(4)
    xs, Ps, us = [], [], []
    for k in range(len(run["z"])):
        u_now = run["u"][k]
        m = model(kf.x, u_prev)
        kf.fx = m["f"][0, :dim]
        kf.F = np.eye(dim) + DT * m["F"][0, :dim, :dim]
        kf.predict()
        us.append(float(model(kf.x, u_now)["utilization"][0]))

        def hjac(x: np.ndarray, u: np.ndarray = u_now) -> np.ndarray:
            return model(x, u)["H"][0][:, :dim]

        def hx(x: np.ndarray, u: np.ndarray = u_now) -> np.ndarray:
            return model(x, u)["h"][0]

        kf.update(run["z"][k], hjac, hx)
        if innovations is not None:
            innovations.append(float(kf.y[0]))
        u_prev = u_now
        xs.append(kf.x.copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps), np.array(us)


def test_ekf_equals_filterpy(sedan: VehicleParams) -> None:
    """Same estimates and covariances as filterpy (Joseph-form update, 4 states) to 1e-9 over
    400 steps of a noisy sine maneuver into the nonlinear tire range (F_discrete = I + dt F,
    x_pred = x + dt f). The run stays below the utilization where theta's gain is gated (the
    plain EKF update is what filterpy computes; the gate has its own test)."""
    mu = 0.8
    ekf = EKFParams()
    run = sine_run(sedan, 80.0, 0.6, 70.0, mu, seconds=4.0, seed=11)
    nu: list[float] = []
    fnu: list[float] = []
    xs, Ps = run_package_ekf(run, sedan, mu, ekf, nu)
    fx, fP, util = filterpy_run(run, sedan, mu, ekf, 4, fnu)
    # the a_y innovation (the ``ay_innovation`` observation's input) is filterpy's residual y
    assert np.abs(np.array(nu) - np.array(fnu)).max() < 1e-9 and np.std(nu) > 0.01
    dx = np.abs(fx - xs).max(axis=0)
    dp = max(float(np.abs(fP[k] - Ps[k]).max() / np.abs(fP[k]).max()) for k in range(len(fP)))
    assert dx[0] < 1e-9 and dx[1] < 1e-9  # beta [rad], r [rad/s]
    assert dx[2] < 1e-9 * float(run["v0"])  # v_x [m/s]
    assert dx[3] < 1e-9  # theta
    assert dp < 1e-9
    # the run did exercise the nonlinear tire range, below theta's gate, and theta moved
    assert np.abs(run["truth"][:, 0]).max() > math.radians(1.5)
    assert 0.5 < util.max() < GATE_LOW
    assert np.ptp(xs[:, 3]) > 1e-3


def test_zero_stiffness_noise_is_the_fixed_stiffness_filter(sedan: VehicleParams) -> None:
    """stiffness_process_noise_std = 0: theta stays exactly 1, its row and column of P
    exactly 0, and (beta, r, v_x, P) equal filterpy's 3-state EKF on the fixed-stiffness
    model to 1e-9, over a partly saturating run (where the adaptive filter differs)."""
    mu = 0.8
    ekf = EKFParams(stiffness_process_noise_std=0.0)
    assert ekf.P0[3, 3] == 0.0 and ekf.Q[3, 3] == 0.0
    run = sine_run(sedan, 120.0, 0.6, 70.0, mu, seconds=4.0, seed=11)
    xs, Ps = run_package_ekf(run, sedan, mu, ekf)
    assert np.all(xs[:, 3] == 1.0)
    assert np.all(Ps[:, 3, :] == 0.0) and np.all(Ps[:, :, 3] == 0.0)
    fx, fP, util = filterpy_run(run, sedan, mu, ekf, 3)
    dx = np.abs(fx - xs[:, :3]).max(axis=0)
    dp = max(float(np.abs(fP[k] - Ps[k, :3, :3]).max() / np.abs(fP[k]).max()) for k in range(len(fP)))
    assert dx[0] < 1e-9 and dx[1] < 1e-9 and dx[2] < 1e-9 * float(run["v0"])
    assert dp < 1e-9
    assert np.mean(util >= 1.0) > 0.1  # an axle saturated (where theta would be gated)
    adaptive, _ = run_package_ekf(run, sedan, mu, EKFParams())
    assert np.abs(adaptive[:, 0] - xs[:, 0]).max() > 1e-4


# --------------------------------------------------------------------------------------
# model and Jacobians


def test_ekf_model_equals_plant(sedan: VehicleParams) -> None:
    """For the single-track brush sedan with the plant's a_x as measured a_x, f equals the
    plant derivative in (beta, r, v_x) and h[0] the plant's a_y at theta = 1, and at theta
    the plant whose both cornering stiffnesses are x theta. beta' is seed 000's small-angle
    form v_y'/v_x = a_y/v_x - r (the term -beta v_x'/v_x is dropped)."""
    rng = np.random.default_rng(5)
    n = 50
    vx = rng.uniform(8.0, 40.0, n)
    beta = rng.uniform(-0.1, 0.1, n)
    r = rng.uniform(-0.6, 0.6, n)
    df = rng.uniform(-0.08, 0.08, n)
    dr = rng.uniform(-0.05, 0.05, n)
    state = np.column_stack([vx, beta * vx, r, np.zeros((n, 3))])
    act = np.column_stack([np.zeros(n), dr, np.zeros(n)])
    mu = rng.uniform(0.3, 1.2, n)
    vt = vx + rng.uniform(-2.0, 2.0, n)
    for theta in (1.0, 0.8, 1.3):
        t = sedan.tire
        plant = sedan.with_changes(tire={
            "cornering_stiffness_front": theta * t.cornering_stiffness_front,
            "cornering_stiffness_rear": theta * t.cornering_stiffness_rear,
        })
        dx, out = V.derivatives(state, {"delta_f": df, "mu": mu, "v_target": vt}, plant, act)
        u = np.column_stack([df, dr, np.zeros(n), out[:, L.O_AX]])
        m = ekf_jacobians(np.column_stack([beta, r, vx, np.full(n, theta)]), u, mu, sedan)
        # where a tire cannot deliver the demanded a_x (or the traction control caps the
        # drive force at half the driven axle's friction) the plant's loads follow the demand
        # while the filter's follow the measured a_x: compare only where it was delivered
        share = V.TRACTION_SHARE - 1e-3
        ok = (np.abs(out[:, L.O_FXF]) < 0.99 * mu * out[:, L.O_FZF]) & (
            np.abs(out[:, L.O_FXR]) < 0.99 * mu * out[:, L.O_FZR]
        ) & (out[:, L.O_FXF] < share * mu * out[:, L.O_FZF]) & (out[:, L.O_FXR] < share * mu * out[:, L.O_FZR])
        assert ok.sum() >= 30
        beta_dot = dx[:, 1] / vx
        np.testing.assert_allclose(m["f"][ok, 0], beta_dot[ok], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m["f"][ok, 1], dx[ok, 2], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m["f"][ok, 2], dx[ok, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(m["f"][:, 3], 0.0)
        np.testing.assert_allclose(m["h"][ok, 0], out[ok, L.O_AY], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m["h"][:, 1], r, rtol=0, atol=0)


@pytest.mark.parametrize("tire", ["brush", "linear"])
def test_ekf_jacobians_match_finite_differences(sedan: VehicleParams, tire: str) -> None:
    """F = df/dx and H = dh/dx (4 columns: beta, r, v_x, theta) against central differences;
    theta's row of F is 0."""
    import dataclasses

    veh = dataclasses.replace(sedan, tire=dataclasses.replace(sedan.tire, model=tire))
    rng = np.random.default_rng(9)
    n = 40
    # stay clear of the brush kinks (alpha = 0 and alpha = alpha_sat) by drawing moderate states
    x = np.column_stack(
        [
            rng.uniform(-0.04, 0.04, n),
            rng.uniform(-0.3, 0.3, n),
            rng.uniform(10.0, 35.0, n),
            rng.uniform(0.6, 1.4, n),
        ]
    )
    u = np.column_stack(
        [
            rng.uniform(-0.05, 0.05, n),
            rng.uniform(-0.02, 0.02, n),
            rng.uniform(-500, 500, n),
            rng.uniform(-3, 3, n),
        ]
    )
    mu = 0.9
    m = ekf_jacobians(x, u, mu, veh)
    sat = m["utilization"] >= 1.0
    assert sat.sum() <= n // 4  # mostly below the limit, where the theta column is not 0
    scale = np.array([1e-7, 1e-7, 1e-5, 1e-6])
    for j in range(4):
        e = np.zeros(4)
        e[j] = scale[j]
        mp = ekf_jacobians(x + e, u, mu, veh)
        mm = ekf_jacobians(x - e, u, mu, veh)
        fd_f = (mp["f"] - mm["f"]) / (2 * scale[j])
        fd_h = (mp["h"] - mm["h"]) / (2 * scale[j])
        np.testing.assert_allclose(m["F"][:, :, j], fd_f, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(m["H"][:, :, j], fd_h, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(m["F"][:, 3, :], 0.0)
    assert np.all(np.abs(m["H"][~sat, 0, 3]) > 0.0)


def test_theta_jacobian_brush_closed_form(sedan: VehicleParams) -> None:
    """dA_y/dtheta of the brush model below the limit: with u = |tan alpha| / z_sat per axle,
    dF/dtheta = -C tan(alpha) (1 - u)^2 (a pure-slip, zero-a_x straight-line case), and 0
    once the axle is saturated."""
    v = 20.0
    p = sedan
    t = p.tire
    m_ = p.mass
    for df in (0.002, 0.01, 0.03, 0.2):
        x = np.array([[0.0, 0.0, v, 1.1]])
        u = np.array([[df, 0.0, 0.0, 0.0]])
        res = ekf_jacobians(x, u, 1.0, p)
        fzf = p.mass * 9.81 * p.cg_to_rear_axle / p.wheelbase
        z = math.tan(-df)
        c = 1.1 * t.cornering_stiffness_front
        uf = abs(z) * c / (3.0 * fzf)
        expect = -t.cornering_stiffness_front * z * (1.0 - uf) ** 2 if uf < 1.0 else 0.0
        assert res["utilization"][0] == pytest.approx(min(uf, 1.0), rel=1e-9)
        assert res["H"][0, 0, 3] == pytest.approx(expect * math.cos(df) / m_, rel=1e-9, abs=1e-12)
    assert res["utilization"][0] == 1.0 and res["H"][0, 0, 3] == 0.0  # df = 0.2: saturated


def test_theta_is_not_updated_at_the_limit(sedan: VehicleParams) -> None:
    """With an axle saturated (utilization >= GATE_HIGH) theta's gain is 0: theta is kept
    exactly, its variance grows by its process noise only, the rest of the update is the
    ordinary one; below GATE_LOW it is updated."""
    ekf = EKFParams()
    P = np.diag([1e-4, 1e-4, 1e-2, 0.02]).copy()
    P[0, 3] = P[3, 0] = 5e-4  # correlated with beta: theta would move through beta's update
    x = np.array([[0.0, 0.0, 20.0, 1.0]])
    mu = 0.5
    for df, updated in ((0.15, False), (0.01, True)):
        u = np.array([[df, 0.0, 0.0, 0.0]])
        # the gate looks at the predicted state (one Euler step at this speed)
        xp = x + DT * ekf_jacobians(x, u, mu, sedan)["f"]
        pred = ekf_jacobians(xp, u, mu, sedan)
        util = pred["utilization"][0]
        z = np.array([[pred["h"][0, 0] + 1.0, 0.05]])  # a large innovation
        x1, P1 = ekf_step(x, P, u, u, z, mu, sedan, ekf.Q, ekf.R, DT)
        if updated:
            assert util < GATE_LOW
            assert abs(x1[0, 3] - 1.0) > 1e-4
            assert P1[0, 3, 3] < P[3, 3]
        else:
            assert util >= GATE_HIGH
            assert x1[0, 3] == 1.0
            assert P1[0, 3, 3] == pytest.approx(P[3, 3] + ekf.Q[3, 3], rel=1e-12)
            assert abs(x1[0, 0]) > 1e-4  # beta was updated
        assert np.all(np.linalg.eigvalsh(P1[0]) > 0)


# --------------------------------------------------------------------------------------
# covariance health


def covariance_soak(
    veh: VehicleParams, n_vehicles: int, n_steps: int, seed: int
) -> tuple[float, float, float]:
    """Run plant + EKF for a batch; assert P symmetric positive definite after every step.

    Random speeds, friction, plant cornering stiffness (x 0.7-1.3) and multi-sine steering
    (some runs saturate); a vehicle whose plant spins (|beta| > 0.2) or slows is put back on
    a straight line, which the filter sees as a jump in its measurements. Returns (min
    eigenvalue, max eigenvalue, max asymmetry).
    """
    rng = np.random.default_rng(seed)
    ekf, sens = EKFParams(), SensorParams()
    n = n_vehicles
    v0 = rng.uniform(8.0, 40.0, n)
    mu = rng.uniform(0.3, 1.1, n)
    amp = np.radians(rng.uniform(10.0, 150.0, (n, 3))) / veh.steering_ratio
    freq = rng.uniform(0.1, 1.5, (n, 3))
    phase = rng.uniform(0, 2 * np.pi, (n, 3))
    plant = np.repeat(veh.to_array()[None], n, axis=0)
    scale = rng.uniform(0.7, 1.3, n)
    plant[:, L.P_CF] *= scale
    plant[:, L.P_CR] *= scale
    x = np.zeros((n, 6))
    x[:, 0] = v0
    act = np.zeros((n, 3))
    xh = np.column_stack([np.zeros(n), np.zeros(n), v0, np.ones(n)])
    P = np.repeat(ekf.P0[None], n, axis=0)
    u_prev = np.zeros((n, 4))
    lo, hi, asym = np.inf, 0.0, 0.0
    for k in range(n_steps):
        t = k * DT
        df = np.sum(amp * np.sin(2 * np.pi * freq * t + phase), axis=1)
        x, act, out = V.step(x, np.zeros(3), {"delta_f": df, "v_target": v0, "mu": mu}, plant, act)
        z = np.column_stack(
            [
                out[:, L.O_AY] + sens.lateral_accel_noise_std * rng.standard_normal(n),
                x[:, L.X_R] + sens.yaw_rate_noise_std * rng.standard_normal(n),
            ]
        )
        u_now = np.column_stack(
            [df, act[:, 1], act[:, 2], out[:, L.O_AX] + 0.1 * rng.standard_normal(n)]
        )
        xh, P = ekf_step(xh, P, u_prev, u_now, z, mu, veh, ekf.Q, ekf.R, DT)
        u_prev = u_now
        a = float(np.abs(P - np.transpose(P, (0, 2, 1))).max() / np.abs(P).max())
        assert a <= 1e-12, (k, a)
        eig = np.linalg.eigvalsh(P)
        assert np.all(eig > 0.0), (k, eig.min())
        assert np.all(np.isfinite(xh)) and np.all(np.isfinite(P))
        assert np.all((xh[:, 3] >= THETA_MIN) & (xh[:, 3] <= THETA_MAX))
        lo, hi, asym = min(lo, float(eig.min())), max(hi, float(eig.max())), max(asym, a)
        bad = (np.abs(out[:, L.O_BETA]) > 0.2) | (x[:, L.X_VX] < 0.5 * v0)
        if np.any(bad):
            x[bad] = 0.0
            x[bad, 0] = v0[bad]
            act[bad] = 0.0
    return lo, hi, asym


def test_covariance_stays_spd_batched(sedan: VehicleParams) -> None:
    """10^5 vehicle-filter steps at least (200 vehicles x 600 steps): P exactly symmetric,
    positive definite and bounded after every step."""
    lo, hi, _ = covariance_soak(sedan, n_vehicles=200, n_steps=600, seed=1)
    assert lo > 1e-12
    assert hi < 10.0


@pytest.mark.slow
def test_covariance_stays_spd_long_horizon(sedan: VehicleParams) -> None:
    """10^5 consecutive steps (1000 s) per filter, 16 filters."""
    lo, hi, _ = covariance_soak(sedan, n_vehicles=16, n_steps=100_000, seed=2)
    assert lo > 1e-12
    assert hi < 10.0


def test_state_clamps(sedan: VehicleParams) -> None:
    """After the update v_x stays at or above min_speed, |beta| at or below 0.6 rad and theta
    inside [0.5, 1.5]."""
    ekf = EKFParams()
    # hard braking from min_speed over a long step would predict v_x = 2.1 m/s
    u = np.array([[0.0, 0.0, 0.0, -9.0]])
    x0 = np.array([[0.0, 0.0, sedan.min_speed, 1.0]])
    x, _ = ekf_step(x0, ekf.P0, u, u, np.zeros((1, 2)), 1.0, sedan, ekf.Q, ekf.R, 0.1)
    assert x[0, 2] == sedan.min_speed
    # an absurd lateral acceleration with a wide beta prior would push beta to ~ +-2.8 rad
    for z, sign in ((-500.0, 1.0), (500.0, -1.0)):
        x, P = ekf_step(
            np.array([[0.0, 0.0, 10.0, 1.0]]),
            np.diag([1.0, 1e-4, 1e-2, 1e-2]),
            np.zeros((1, 4)),
            np.zeros((1, 4)),
            np.array([[z, 0.0]]),
            1.0,
            sedan,
            ekf.Q,
            ekf.R,
            0.01,
        )
        assert x[0, 0] == sign * 0.6
        assert np.all(np.linalg.eigvalsh(P) > 0)
    # cornering in the linear range with a wide theta prior: a much larger or smaller a_y
    # than the model's would push theta past its range
    u = np.array([[0.01, 0.0, 0.0, 0.0]])
    xc = np.array([[0.0, 0.0, 20.0, 1.0]])
    ay = ekf_jacobians(xc, u, 1.0, sedan)["h"][0, 0]
    for factor, bound in ((4.0, THETA_MAX), (-2.0, THETA_MIN)):
        x, P = ekf_step(
            xc, np.diag([1e-8, 1e-8, 1e-4, 1.0]), u, u, np.array([[factor * ay, 0.0]]), 1.0,
            sedan, ekf.Q, ekf.R, 0.01,
        )
        assert x[0, 3] == bound
        assert np.all(np.linalg.eigvalsh(P) > 0)


# --------------------------------------------------------------------------------------
# bad input


def _good(sedan: VehicleParams) -> dict[str, object]:
    ekf = EKFParams()
    return {
        "x": np.array([[0.0, 0.0, 20.0, 1.0]]),
        "P": ekf.P0[None],
        "u_prev": np.zeros((1, 4)),
        "u_now": np.zeros((1, 4)),
        "z": np.zeros((1, 2)),
        "mu": 1.0,
        "params": sedan,
        "Q": ekf.Q,
        "R": ekf.R,
        "dt": 0.01,
    }


@pytest.mark.parametrize("name", ["x", "P", "u_prev", "u_now", "z", "mu"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_ekf_rejects_non_finite(sedan: VehicleParams, name: str, bad: float) -> None:
    args = _good(sedan)
    v = np.array(args[name], dtype=float)
    v.reshape(-1)[0] = bad
    args[name] = v
    with pytest.raises(ValueError, match=rf"\b{name}\b.*(NaN|inf)"):
        ekf_step(**args)  # type: ignore[arg-type]


def test_ekf_rejects_bad_params_and_settings(sedan: VehicleParams) -> None:
    args = _good(sedan)
    p = sedan.to_array()
    p[L.P_IZ] = math.nan
    with pytest.raises(ValueError, match=r"params.*(NaN|inf)"):
        ekf_step(**(args | {"params": p}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bQ\b"):
        ekf_step(**(args | {"Q": np.zeros((4, 4))}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bQ\b"):
        ekf_step(**(args | {"Q": np.diag([1e-4, 1e-4, 1e-4, -1e-6])}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bQ\b"):
        ekf_step(**(args | {"Q": np.eye(3)}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bx\b.*\(N, 4\)"):
        ekf_step(**(args | {"x": np.array([[0.0, 0.0, 20.0]])}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bP\b.*\(N, 4, 4\)"):
        ekf_step(**(args | {"P": np.eye(3)}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"theta.*> 0"):
        ekf_step(**(args | {"x": np.array([[0.0, 0.0, 20.0, 0.0]])}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bdt\b"):
        ekf_step(**(args | {"dt": math.nan}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bx\b.*(NaN|inf)"):
        ekf_jacobians(np.array([[math.nan, 0.0, 20.0, 1.0]]), np.zeros((1, 4)), 1.0, sedan)
    with pytest.raises(ValueError, match=r"\bu\b.*(NaN|inf)"):
        ekf_jacobians(np.array([[0.0, 0.0, 20.0, 1.0]]), np.array([[0, 0, math.inf, 0]]), 1.0, sedan)
    # a zero theta noise (the fixed-stiffness filter) is valid
    x, _ = ekf_step(**(args | {"Q": np.diag([1e-4, 1e-4, 1e-4, 0.0])}))  # type: ignore[arg-type]
    assert np.all(np.isfinite(x))


def test_ekf_params_matrices() -> None:
    ekf = EKFParams()
    s_theta = ekf.stiffness_initial_std
    np.testing.assert_array_equal(
        ekf.Q, np.diag(np.square([*ekf.process_noise_std, ekf.stiffness_process_noise_std]))
    )
    np.testing.assert_array_equal(ekf.R, np.diag(np.square(ekf.measurement_noise_std)))
    np.testing.assert_array_equal(ekf.P0, np.diag(np.square([*ekf.initial_std, s_theta])))
    assert ekf.adaptive_stiffness
    fixed = EKFParams(stiffness_process_noise_std=0.0)
    assert not fixed.adaptive_stiffness and fixed.P0[3, 3] == 0.0 and fixed.Q[3, 3] == 0.0
    # the default R matches the default sensors
    s = SensorParams()
    assert ekf.measurement_noise_std == (s.lateral_accel_noise_std, s.yaw_rate_noise_std)
    for field, bad in (("stiffness_process_noise_std", -1e-3), ("stiffness_initial_std", math.nan)):
        with pytest.raises(ValueError, match=field):
            EKFParams(**{field: bad})  # type: ignore[arg-type]


def test_ekf_works_for_the_4wdev_preset() -> None:
    """The 4WDEV (UniTire plant) filtered with the brush model: finite, covariance healthy."""
    veh = load_vehicle("4wdev")
    run = sine_run(veh, 45.0, 0.5, 60.0, 0.5, seconds=3.0, seed=3)
    xs, Ps = run_package_ekf(run, veh, 0.5, EKFParams())
    assert np.all(np.isfinite(xs))
    assert np.all(np.linalg.eigvalsh(Ps) > 0)


# --------------------------------------------------------------------------------------
# the plant's cornering stiffness +-20 % off (agents/ekf_mismatch.py)

SATURATING = ("fmvss126", "seed000_wet")


@pytest.mark.parametrize("friction", ["true", "estimate"])
def test_beta_error_with_the_plant_stiffness_off(sedan: VehicleParams, friction: str) -> None:
    """The sedan through the EKF's test set (agents.tools.ekf_mismatch) with both axles' cornering
    stiffness x 0.8, 1.0, 1.2 and the nominal EKF: beta RMSE <= 0.5 deg on every maneuver,
    and, given the true friction, <= 0.1 deg with the nominal plant on the sines, the step
    and the lane change. With
    the friction estimator's value (0.3 s lag, +-5 % bias drawn per episode) the two
    saturating maneuvers (FMVSS 126 at 5 A, the wet seed 000 step) are dominated by the
    friction error and vary from 0.1 to 4 deg with the bias drawn: there the mean over the
    seeds must not be worse than the fixed-stiffness filter of the previous defaults
    (process noise (2e-3, 5e-3, 2e-2)). Measured (4 seeds): true friction worst 0.24 deg
    (FMVSS, x1.0), non-saturating worst 0.12 deg; estimate: non-saturating worst 0.22 deg
    (lane change), FMVSS 0.4-0.6 (before 1.0-1.8), wet 1.0-1.1 (before 1.6-2.4)."""
    from agents.tools.ekf_mismatch import FACTORS, PREVIOUS, beta_rmse

    seeds = range(4)
    before = PREVIOUS
    for f in FACTORS:
        got = beta_rmse(sedan, f, seeds, EKFParams(), friction)
        ref = beta_rmse(sedan, f, seeds, before, friction) if friction == "estimate" else {}
        assert len(got) == 10
        for name, rmse in got.items():
            saturating = any(s in name for s in SATURATING)
            if friction == "estimate" and saturating:
                assert rmse <= ref[name], (f, name, rmse, ref[name])
            else:
                assert rmse <= 0.5, (f, name, rmse)
            nominal_bound = friction == "true" and f == 1.0 and not saturating
            if nominal_bound and "seed000" not in name and "low_mu" not in name:
                assert rmse <= 0.1, (name, rmse)


# ---- issue 21: every tuning EKFParams accepts keeps the filter finite --------------------------

# two tunings the fuzz drew on cc5dd6b (seed 2, configurations 24 and 149): the accelerometer
# trusted to 1e-6 m/s^2 (1e-7 there) while the sensor's noise is 3 m/s^2 and, in the second, a
# sideslip process noise of 100 rad per step; the filter chased the noise (r_hat ~ 1e3 rad/s,
# vx_hat ~ 1e127 m/s) until its covariance overflowed: FloatingPointError from the env's step
MISTUNED = {
    "chases_ay_noise": (
        {"process_noise_std": [6.6e-4, 3.27, 0.0658], "measurement_noise_std": [1e-6, 13.67],
         "initial_std": [0.735, 3.05e-4, 1e-7], "stiffness_process_noise_std": 3.35e-3, "stiffness_initial_std": 0.607},
        {"lateral_accel_noise_std": 3.18, "yaw_rate_noise_std": 0.388, "longitudinal_accel_noise_std": 5.0,
         "gyro_bias_std": 0.016},
        0.005,
    ),
    "huge_sideslip_noise": (
        {"process_noise_std": [100.0, 2.9e-6, 10.0], "measurement_noise_std": [6.3e-6, 7.59],
         "initial_std": [1.8e-4, 2.5e-5, 0.102], "stiffness_process_noise_std": 4.2e-3, "stiffness_initial_std": 0.746},
        {"lateral_accel_noise_std": 2.73, "yaw_rate_noise_std": 0.0328, "longitudinal_accel_noise_std": 0.86,
         "gyro_bias_std": 0.0375},
        0.01,
    ),
}


@pytest.mark.parametrize("case", sorted(MISTUNED))
def test_mistuned_filter_stays_finite(case: str) -> None:
    """A tuning that disagrees with the sensors by seven orders of magnitude gives a useless
    estimate, but a finite one inside the filter's domain (|r| <= 10 rad/s, v_x <= 100 m/s, each
    variance at most the square of its range): the env never raises on a setting it accepted."""
    import fourws_gym as fw
    from fourws_gym.physics import ekf as E

    ceiling = np.array([0.6**2, 10.0**2, 100.0**2, 1.0])  # the documented clamps, squared
    ekf, sensors, dt = MISTUNED[case]
    env = fw.FourWSVectorEnv(64, ekf=ekf, sensors=sensors, dt=dt, actuators="rear",
                             curriculum={"steer_level": (1.0, 6.0)})
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    peak_r = peak_v = 0.0
    peak_var = np.zeros(4)
    for _ in range(int(3.0 / dt)):
        obs, r, *_ = env.step(rng.uniform(-1, 1, (64, 1)))  # cc5dd6b: FloatingPointError
        assert env.observation_space.contains(obs) and np.isfinite(r).all()
        xh, P = env.core.xh, env.core.P
        assert np.all(np.isfinite(P))
        peak_r, peak_v = max(peak_r, float(np.abs(xh[:, 1]).max())), max(peak_v, float(xh[:, 2].max()))
        peak_var = np.maximum(peak_var, np.diagonal(P, axis1=1, axis2=2).max(axis=0))
    assert peak_r <= 10.0 and peak_v <= 100.0
    assert np.all(peak_var <= ceiling * (1 + 1e-12))
    assert (E.YAW_RATE_CLAMP, E.SPEED_CLAMP) == (10.0, 100.0) and np.array_equal(E.VARIANCE_CEILING, ceiling)


def test_measurement_noise_below_the_resolvable_bound_is_refused() -> None:
    """1e-7 m/s^2 (a variance of 1e-14, below double precision next to the predicted measurement
    covariance) was accepted; it is refused when the env is built, naming the field and bound,
    and the public ekf_step refuses an R below 1e-12."""
    import fourws_gym as fw
    from fourws_gym.physics.ekf import ekf_step

    with pytest.raises(ValueError, match=r"ekf: measurement_noise_std\[0\]=1e-07 is out of range; allowed: 1e-06 <="):
        fw.FourWSVectorEnv(2, ekf={"measurement_noise_std": [1e-7, 0.005]})
    sedan = load_vehicle("sedan")
    ekf = EKFParams()
    x0 = np.array([[0.0, 0.0, 20.0, 1.0]])
    with pytest.raises(ValueError, match=r"R's at least 1e-12"):
        ekf_step(x0, ekf.P0, np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 2)), 1.0, sedan, ekf.Q,
                 np.diag([1e-14, 1e-4]), 0.01)
