"""Extended Kalman Filter (seed 000 §2): accuracy on a noisy sine maneuver, equality with
filterpy's ExtendedKalmanFilter on the same model, model/Jacobian consistency, covariance
health over many steps, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from fourws_gym import maneuvers as M
from fourws_gym.params import EKFParams, SensorParams, VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics import vehicle as V
from fourws_gym.physics.ekf import ekf_jacobians, ekf_step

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
    run: dict[str, np.ndarray], veh: VehicleParams, mu: float, ekf: EKFParams
) -> tuple[np.ndarray, np.ndarray]:
    """Filter as the env kernel does: predict with the previous step's inputs, update with
    the inputs that produced the measurement."""
    xh = np.array([[0.0, 0.0, float(run["v0"])]])
    P = ekf.P0[None]
    u_prev = np.array([[0.0, 0.0, 0.0, 0.0]])
    xs, Ps = [], []
    for k in range(len(run["z"])):
        u_now = run["u"][k][None]
        xh, P = ekf_step(xh, P, u_prev, u_now, run["z"][k][None], mu, veh, ekf.Q, ekf.R, DT)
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
    err = xs - run["truth"]
    beta_rmse_deg = math.degrees(float(np.sqrt(np.mean(err[:, 0] ** 2))))
    assert beta_rmse_deg < 0.3
    # the estimate is informative: much better than guessing beta = 0
    assert beta_rmse_deg < 0.5 * math.degrees(float(np.sqrt(np.mean(run["truth"][:, 0] ** 2))))
    assert float(np.sqrt(np.mean(err[:, 1] ** 2))) < 0.005  # r [rad/s], below the gyro noise
    # v_x is only weakly observable: it drifts ~0.1-0.4 m/s over the 8 s (see the report)
    assert float(np.sqrt(np.mean(err[:, 2] ** 2))) < 0.5  # v_x [m/s]


# --------------------------------------------------------------------------------------
# filterpy


class ModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the package's model as prediction: x <- x + dt f(x, u)."""

    fx = np.zeros(3)

    def predict_x(self, u: object = 0) -> None:
        self.x = self.x + DT * self.fx


def test_ekf_equals_filterpy(sedan: VehicleParams) -> None:
    """Same estimates and covariances as filterpy (Joseph-form update) to 1e-9 over 400 steps
    of a noisy, partly saturating sine maneuver (F_discrete = I + dt F, x_pred = x + dt f)."""
    mu = 0.8
    ekf = EKFParams()
    run = sine_run(sedan, 100.0, 0.6, 70.0, mu, seconds=4.0, seed=11)
    xs, Ps = run_package_ekf(run, sedan, mu, ekf)

    kf = ModelEKF(dim_x=3, dim_z=2)
    kf.x = np.array([0.0, 0.0, float(run["v0"])])
    kf.P = ekf.P0.copy()
    kf.Q = ekf.Q.copy()
    kf.R = ekf.R.copy()
    u_prev = np.zeros(4)
    max_dx = np.zeros(3)
    max_dp = 0.0
    for k in range(len(run["z"])):
        u_now = run["u"][k]
        model = ekf_jacobians(kf.x[None], u_prev[None], mu, sedan)
        kf.fx = model["f"][0]
        kf.F = np.eye(3) + DT * model["F"][0]
        kf.predict()

        def hjac(x: np.ndarray, u: np.ndarray = u_now) -> np.ndarray:
            return ekf_jacobians(x[None], u[None], mu, sedan)["H"][0]

        def hx(x: np.ndarray, u: np.ndarray = u_now) -> np.ndarray:
            return ekf_jacobians(x[None], u[None], mu, sedan)["h"][0]

        kf.update(run["z"][k], hjac, hx)
        u_prev = u_now
        max_dx = np.maximum(max_dx, np.abs(kf.x - xs[k]))
        max_dp = max(max_dp, float(np.abs(kf.P - Ps[k]).max() / np.abs(kf.P).max()))
    assert max_dx[0] < 1e-9 and max_dx[1] < 1e-9  # beta [rad], r [rad/s]
    assert max_dx[2] < 1e-9 * float(run["v0"])  # v_x [m/s]
    assert max_dp < 1e-9
    # the run did exercise the nonlinear tire range
    assert np.abs(run["truth"][:, 0]).max() > math.radians(2.0)


# --------------------------------------------------------------------------------------
# model and Jacobians


def test_ekf_model_equals_plant(sedan: VehicleParams) -> None:
    """For the single-track brush sedan with the plant's a_x as measured a_x, f equals the
    plant derivative in (beta, r, v_x) and h[0] the plant's a_y. beta' is seed 000's
    small-angle form v_y'/v_x = a_y/v_x - r (the term -beta v_x'/v_x is dropped)."""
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
    dx, out = V.derivatives(state, {"delta_f": df, "mu": mu, "v_target": vt}, sedan, act)
    u = np.column_stack([df, dr, np.zeros(n), out[:, L.O_AX]])
    m = ekf_jacobians(np.column_stack([beta, r, vx]), u, mu, sedan)
    # where a tire cannot deliver the demanded a_x (or the traction control caps the drive
    # force at half the driven axle's friction) the plant's loads follow the demand while
    # the filter's follow the measured a_x: compare only where the demand was delivered
    share = V.TRACTION_SHARE - 1e-3
    ok = (np.abs(out[:, L.O_FXF]) < 0.99 * mu * out[:, L.O_FZF]) & (
        np.abs(out[:, L.O_FXR]) < 0.99 * mu * out[:, L.O_FZR]
    ) & (out[:, L.O_FXF] < share * mu * out[:, L.O_FZF]) & (out[:, L.O_FXR] < share * mu * out[:, L.O_FZR])
    assert ok.sum() >= 30
    beta_dot = dx[:, 1] / vx
    np.testing.assert_allclose(m["f"][ok, 0], beta_dot[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m["f"][ok, 1], dx[ok, 2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m["f"][ok, 2], dx[ok, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m["h"][ok, 0], out[ok, L.O_AY], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m["h"][:, 1], r, rtol=0, atol=0)


@pytest.mark.parametrize("tire", ["brush", "linear"])
def test_ekf_jacobians_match_finite_differences(sedan: VehicleParams, tire: str) -> None:
    import dataclasses

    veh = dataclasses.replace(sedan, tire=dataclasses.replace(sedan.tire, model=tire))
    rng = np.random.default_rng(9)
    n = 40
    # stay clear of the brush kinks (alpha = 0 and alpha = alpha_sat) by drawing moderate states
    x = np.column_stack(
        [rng.uniform(-0.04, 0.04, n), rng.uniform(-0.3, 0.3, n), rng.uniform(10.0, 35.0, n)]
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
    scale = np.array([1e-7, 1e-7, 1e-5])
    for j in range(3):
        e = np.zeros(3)
        e[j] = scale[j]
        mp = ekf_jacobians(x + e, u, mu, veh)
        mm = ekf_jacobians(x - e, u, mu, veh)
        fd_f = (mp["f"] - mm["f"]) / (2 * scale[j])
        fd_h = (mp["h"] - mm["h"]) / (2 * scale[j])
        np.testing.assert_allclose(m["F"][:, :, j], fd_f, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(m["H"][:, :, j], fd_h, rtol=1e-5, atol=1e-6)


# --------------------------------------------------------------------------------------
# covariance health


def covariance_soak(
    veh: VehicleParams, n_vehicles: int, n_steps: int, seed: int
) -> tuple[float, float, float]:
    """Run plant + EKF for a batch; assert P symmetric positive definite after every step.

    Random speeds, friction and multi-sine steering (some runs saturate); a vehicle whose
    plant spins (|beta| > 0.2) or slows is put back on a straight line, which the filter sees
    as a jump in its measurements. Returns (min eigenvalue, max eigenvalue, max asymmetry).
    """
    rng = np.random.default_rng(seed)
    ekf, sens = EKFParams(), SensorParams()
    n = n_vehicles
    v0 = rng.uniform(8.0, 40.0, n)
    mu = rng.uniform(0.3, 1.1, n)
    amp = np.radians(rng.uniform(10.0, 150.0, (n, 3))) / veh.steering_ratio
    freq = rng.uniform(0.1, 1.5, (n, 3))
    phase = rng.uniform(0, 2 * np.pi, (n, 3))
    x = np.zeros((n, 6))
    x[:, 0] = v0
    act = np.zeros((n, 3))
    xh = np.column_stack([np.zeros(n), np.zeros(n), v0])
    P = np.repeat(ekf.P0[None], n, axis=0)
    u_prev = np.zeros((n, 4))
    lo, hi, asym = np.inf, 0.0, 0.0
    for k in range(n_steps):
        t = k * DT
        df = np.sum(amp * np.sin(2 * np.pi * freq * t + phase), axis=1)
        x, act, out = V.step(x, np.zeros(3), {"delta_f": df, "v_target": v0, "mu": mu}, veh, act)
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
    """After the update v_x stays at or above min_speed and |beta| at or below 0.6 rad."""
    ekf = EKFParams()
    # hard braking from min_speed over a long step would predict v_x = 2.1 m/s
    u = np.array([[0.0, 0.0, 0.0, -9.0]])
    x0 = np.array([[0.0, 0.0, sedan.min_speed]])
    x, _ = ekf_step(x0, ekf.P0, u, u, np.zeros((1, 2)), 1.0, sedan, ekf.Q, ekf.R, 0.1)
    assert x[0, 2] == sedan.min_speed
    # an absurd lateral acceleration with a wide beta prior would push beta to ~ +-2.8 rad
    for z, sign in ((-500.0, 1.0), (500.0, -1.0)):
        x, P = ekf_step(
            np.array([[0.0, 0.0, 10.0]]),
            np.diag([1.0, 1e-4, 1e-2]),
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


# --------------------------------------------------------------------------------------
# bad input


def _good(sedan: VehicleParams) -> dict[str, object]:
    ekf = EKFParams()
    return {
        "x": np.array([[0.0, 0.0, 20.0]]),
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
        ekf_step(**(args | {"Q": np.zeros((3, 3))}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bdt\b"):
        ekf_step(**(args | {"dt": math.nan}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\bx\b.*(NaN|inf)"):
        ekf_jacobians(np.array([[math.nan, 0.0, 20.0]]), np.zeros((1, 4)), 1.0, sedan)
    with pytest.raises(ValueError, match=r"\bu\b.*(NaN|inf)"):
        ekf_jacobians(np.array([[0.0, 0.0, 20.0]]), np.array([[0, 0, math.inf, 0]]), 1.0, sedan)


def test_ekf_params_matrices() -> None:
    ekf = EKFParams()
    np.testing.assert_array_equal(ekf.Q, np.diag(np.square(ekf.process_noise_std)))
    np.testing.assert_array_equal(ekf.R, np.diag(np.square(ekf.measurement_noise_std)))
    np.testing.assert_array_equal(ekf.P0, np.diag(np.square(ekf.initial_std)))
    # the default R matches the default sensors
    s = SensorParams()
    assert ekf.measurement_noise_std == (s.lateral_accel_noise_std, s.yaw_rate_noise_std)


def test_ekf_works_for_the_4wdev_preset() -> None:
    """The 4WDEV (UniTire plant) filtered with the brush model: finite, covariance healthy."""
    veh = load_vehicle("4wdev")
    run = sine_run(veh, 45.0, 0.5, 60.0, 0.5, seconds=3.0, seed=3)
    xs, Ps = run_package_ekf(run, veh, 0.5, EKFParams())
    assert np.all(np.isfinite(xs))
    assert np.all(np.linalg.eigvalsh(Ps) > 0)
