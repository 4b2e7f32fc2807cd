"""3-DOF vehicle model: linear-range steady state against closed forms solved here, zero-
sideslip rear-steer feedforward, RK4 convergence, symmetry, batching, bad input and
hypothesis property tests of ``fourws_gym.physics.vehicle.step``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourws_gym import maneuvers as M
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics import reference
from fourws_gym.physics import vehicle as V
from fourws_gym.simulate import simulate

GRAVITY = 9.81
SPEEDS = [5.0, 10.0, 20.0, 30.0, 40.0, 50.0]  # [m/s]
DELTA_F = 0.01  # [rad] road-wheel angle, linear range


def geometry(veh: VehicleParams) -> tuple[float, float, float, float, float, float]:
    t = veh.tire
    return (
        veh.mass,
        veh.yaw_inertia,
        veh.cg_to_front_axle,
        veh.cg_to_rear_axle,
        t.cornering_stiffness_front,
        t.cornering_stiffness_rear,
    )


def linear_steady_state(veh: VehicleParams, v: float, df: float, dr: float) -> tuple[float, float]:
    """(beta, r) where the linear single-track model is at rest, solved with numpy.

    With F_yf = -C_f (beta + a r/v - df), F_yr = -C_r (beta - b r/v - dr) and v constant:
    0 = (F_yf cos df + F_yr cos dr)/(m v) - r,   0 = a F_yf cos df - b F_yr cos dr.
    """
    m, _, a, b, cf, cr = geometry(veh)
    cdf, cdr = math.cos(df), math.cos(dr)
    # coefficients of (beta, r) and the constant term of each equation
    mat = np.array(
        [
            [-(cf * cdf + cr * cdr) / (m * v), -(a * cf * cdf - b * cr * cdr) / (m * v * v) - 1.0],
            [-(a * cf * cdf - b * cr * cdr), -(a * a * cf * cdf + b * b * cr * cdr) / v],
        ]
    )
    rhs = -np.array(
        [(cf * cdf * df + cr * cdr * dr) / (m * v), a * cf * cdf * df - b * cr * cdr * dr]
    )
    beta, r = np.linalg.solve(mat, rhs)
    return float(beta), float(r)


def closed_form_gains(veh: VehicleParams, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state r/df and beta/df with dr = 0 (small angles).

    From F_yf + F_yr = m v r and a F_yf = b F_yr: F_yf = m v r b/l, F_yr = m v r a/l, so
    beta = dr + b r/v - a m v r/(l C_r) = df - a r/v - b m v r/(l C_f). With dr = 0:
    r/df = v / (l (1 + K v^2)), K = m/l^2 (b/C_f - a/C_r), and
    beta/df = (b - a m v^2/(C_r l)) / (l (1 + K v^2)).
    """
    m, _, a, b, cf, cr = geometry(veh)
    ll = a + b
    k = m / ll**2 * (b / cf - a / cr)
    yaw = v / (ll * (1.0 + k * v * v))
    beta = (b - a * m * v * v / (cr * ll)) / (ll * (1.0 + k * v * v))
    return yaw, beta


def zero_sideslip_ratio_oracle(veh: VehicleParams, v: float) -> float:
    """dr/df with beta = 0 in both steady-state expressions of beta above:
    df = r (a/v + b m v/(l C_f)), dr = r (-b/v + a m v/(l C_r))."""
    m, _, a, b, cf, cr = geometry(veh)
    ll = a + b
    return (-b / v + a * m * v / (ll * cr)) / (a / v + b * m * v / (ll * cf))


def hold(
    veh: VehicleParams,
    speeds: np.ndarray,
    df: float,
    rear_cmd: np.ndarray | float = 0.0,
    seconds: float = 10.0,
    mu: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive N vehicles (one per speed) with held inputs until steady; (state, act, outputs)."""
    n = len(speeds)
    x = np.zeros((n, 6))
    x[:, L.X_VX] = speeds
    act = np.zeros((n, 3))
    cmd = np.zeros((n, 3))
    cmd[:, L.A_REAR] = rear_cmd
    inputs = {"delta_f": df, "v_target": speeds, "mu": mu}
    out = np.zeros((n, L.NO))
    for _ in range(round(seconds / 0.01)):
        x, act, out = V.step(x, cmd, inputs, veh, act)
    return x, act, out


def with_linear_tires(veh: VehicleParams) -> VehicleParams:
    return dataclasses.replace(veh, tire=dataclasses.replace(veh.tire, model="linear"))


# --------------------------------------------------------------------------------------
# linear range


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("preset", ["sedan", "4wdev"])
def test_linear_steady_state_gains(preset: str, speed: float) -> None:
    """Linear tires, delta_r = 0, delta_f = 0.01 rad held 10 s: r/df = v/(l(1+K v^2)) within
    1 %, beta/df the closed form within 1 % (beta changes sign near the tangent speed
    v = sqrt(b l C_r/(a m)) ~ 18 m/s, so the tolerance has a floor of 5 % of the kinematic
    gain l/v x yaw gain), and (beta, r) equal the linear system's rest point solved with
    numpy to 1e-6 relative (that one keeps the cos(delta) factors the closed forms drop)."""
    veh = with_linear_tires(load_vehicle(preset))
    speeds = np.array([speed])
    x, _, out = hold(veh, speeds, DELTA_F)
    r = float(x[0, L.X_R])
    beta = float(out[0, L.O_BETA])
    yaw_gain, beta_gain = (float(g[0]) for g in closed_form_gains(veh, speeds))
    assert r / DELTA_F == pytest.approx(yaw_gain, rel=0.01)
    scale = max(abs(beta_gain), 0.05 * abs(yaw_gain) * veh.wheelbase / speed)
    assert abs(beta / DELTA_F - beta_gain) <= 0.01 * scale
    b_ss, r_ss = linear_steady_state(veh, speed, DELTA_F, 0.0)
    assert beta == pytest.approx(b_ss, rel=1e-6, abs=1e-9)
    assert r == pytest.approx(r_ss, rel=1e-6)
    # speed held (the speed controller compensates -r v_y), lateral acceleration = v r
    assert x[0, L.X_VX] == pytest.approx(speed, rel=1e-9)
    assert out[0, L.O_AY] == pytest.approx(speed * r, rel=1e-6)


def test_linear_rest_point_has_zero_derivative(linear_sedan: VehicleParams) -> None:
    """The numpy-solved rest point is a rest point of ``derivatives`` (body states)."""
    for v in SPEEDS:
        beta, r = linear_steady_state(linear_sedan, v, DELTA_F, 0.004)
        x = np.array([v, beta * v, r, 0.0, 0.0, 0.0])
        dx, _ = V.derivatives(
            x, {"delta_f": DELTA_F, "mu": 1.0}, linear_sedan, np.array([0.0, 0.004, 0.0])
        )
        np.testing.assert_allclose(dx[0, :3], 0.0, atol=1e-12)


@pytest.mark.parametrize("preset", ["sedan", "4wdev"])
def test_zero_sideslip_feedforward(preset: str) -> None:
    """delta_r = k(v) delta_f held (k derived here) gives |beta_ss| < 0.01 deg, linear range;
    the yaw rate is then df / (a/v + b m v/(l C_f))."""
    veh = with_linear_tires(load_vehicle(preset))
    speeds = np.array([8.0, 15.0, 25.0, 35.0])
    k = np.array([zero_sideslip_ratio_oracle(veh, float(v)) for v in speeds])
    assert np.all(np.abs(k * DELTA_F) < veh.actuators.rear_steer_max)
    # counter-phase below v_0, in phase above
    v0 = math.sqrt(
        veh.tire.cornering_stiffness_rear
        * veh.cg_to_rear_axle
        * veh.wheelbase
        / (veh.cg_to_front_axle * veh.mass)
    )
    assert np.all(np.sign(k) == np.sign(speeds - v0))
    x, act, out = hold(veh, speeds, DELTA_F, rear_cmd=k * DELTA_F)
    np.testing.assert_allclose(act[:, L.A_REAR], k * DELTA_F, rtol=1e-9)
    assert np.all(np.degrees(np.abs(out[:, L.O_BETA])) < 0.01)
    m, _, a, b, cf, _ = geometry(veh)
    r_expect = DELTA_F / (a / speeds + b * m * speeds / (veh.wheelbase * cf))
    np.testing.assert_allclose(x[:, L.X_R], r_expect, rtol=1e-3)


def test_reference_model_matches_linearized_plant(linear_sedan: VehicleParams) -> None:
    """reference.linear_2dof_matrices equals the Jacobian of ``derivatives`` (linear tires) in
    (beta, r) at straight running, and its closed forms equal the oracles of this file."""
    for v in (10.0, 30.0):

        def body(beta: float, r: float, df: float, dr: float, v: float = v) -> np.ndarray:
            x = np.array([v, beta * v, r, 0.0, 0.0, 0.0])
            dx, _ = V.derivatives(
                x, {"delta_f": df, "mu": 1.0}, linear_sedan, np.array([0.0, dr, 0.0])
            )
            return np.array([dx[0, 1] / v, dx[0, 2]])  # (beta', r') at constant v

        h = 1e-6
        cols = []
        for i in range(4):
            e = np.zeros(4)
            e[i] = h
            cols.append((body(*e) - body(*(-e))) / (2 * h))
        jac = np.array(cols).T
        A, B = reference.linear_2dof_matrices(linear_sedan, v)
        np.testing.assert_allclose(A, jac[:, :2], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(B, jac[:, 2:], rtol=1e-6, atol=1e-9)
    speeds = np.array(SPEEDS)
    yaw, beta = closed_form_gains(linear_sedan, speeds)
    np.testing.assert_allclose(
        reference.steady_state_yaw_gain(linear_sedan, speeds), yaw, rtol=1e-12
    )
    np.testing.assert_allclose(
        reference.steady_state_sideslip_gain(linear_sedan, speeds), beta, rtol=1e-12
    )
    k = [zero_sideslip_ratio_oracle(linear_sedan, v) for v in SPEEDS]
    np.testing.assert_allclose(reference.zero_sideslip_ratio(linear_sedan, speeds), k, rtol=1e-12)


# --------------------------------------------------------------------------------------
# RK4

RK4_CASES = [
    # (preset, steering-wheel amplitude [deg], speed [km/h], mu): linear-ish, saturating
    # (the seed 000 case, passive FWS leaves S_c), two-track UniTire saturating
    ("sedan", 30.0, 80.0, 1.0),
    ("sedan", 86.0, 60.0, 0.5),
    ("4wdev", 90.0, 60.0, 0.5),
]


@pytest.mark.parametrize(("preset", "sw_deg", "kmh", "mu"), RK4_CASES)
def test_rk4_step_halving(preset: str, sw_deg: float, kmh: float, mu: float) -> None:
    """Halving the RK4 step (n_substeps 1->2->4->8 at dt = 0.01 s) changes beta and r by less
    than 1e-4 relative (max deviation / max |value|) on a ramp-step steer, and the first
    halving shrinks the change by at least 8x (fourth order: ~16x).

    Measured: 1->2 changes 1.0e-6 / 2.3e-7 / 3.4e-7 relative (sedan linear-ish / sedan
    saturating / 4wdev), halving ratios ~16.
    """
    veh = load_vehicle(preset)
    man = M.Maneuver(M.step_steer(sw_deg), M.SpeedProfile.from_kmh(kmh), M.FrictionProfile(mu), 4.0)
    trajs = {n: simulate(veh, man, n_substeps=n) for n in (1, 2, 4, 8)}
    ref = trajs[8]
    diffs = {}
    for n in (1, 2, 4):
        a, b = trajs[n], trajs[2 * n]
        assert len(a.t) == len(b.t) == len(ref.t)
        db = np.abs(a.beta - b.beta).max() / np.abs(ref.beta).max()
        dr = np.abs(a.r - b.r).max() / np.abs(ref.r).max()
        assert db < 1e-4 and dr < 1e-4, (n, db, dr)
        diffs[n] = (db, dr)
    assert diffs[1][0] > 8.0 * diffs[2][0]
    assert diffs[1][1] > 8.0 * diffs[2][1]


def test_rk4_saturating_case_saturates(sedan: VehicleParams) -> None:
    """The 'saturating' RK4 case really is beyond the limit: the rear tire passes alpha_sat."""
    man = M.Maneuver(M.step_steer(86.0), M.SpeedProfile.from_kmh(60.0), M.FrictionProfile(0.5), 4.0)
    tr = simulate(sedan, man)
    assert np.max(np.abs(tr.alpha_r) / tr.alpha_r_sat) > 1.0


# --------------------------------------------------------------------------------------
# structure: purity, batching, symmetry, kinematics


def test_step_is_pure_and_batch_equals_single(
    sedan: VehicleParams, fourwdev: VehicleParams
) -> None:
    rng = np.random.default_rng(3)
    for veh in (sedan, fourwdev):
        n = 5
        x = np.column_stack(
            [
                rng.uniform(10, 30, n),
                rng.uniform(-1, 1, n),
                rng.uniform(-0.5, 0.5, n),
                rng.normal(size=(n, 3)),
            ]
        )
        act = np.column_stack(
            [rng.uniform(-0.02, 0.02, n), rng.uniform(-0.05, 0.05, n), np.zeros(n)]
        )
        cmd = np.column_stack(
            [rng.uniform(-0.05, 0.05, n), rng.uniform(-0.1, 0.1, n), rng.uniform(-1e3, 1e3, n)]
        )
        df = rng.uniform(-0.1, 0.1, n)
        mu = rng.uniform(0.3, 1.0, n)
        vt = rng.uniform(10, 30, n)
        copies = [a.copy() for a in (x, act, cmd, df, mu, vt)]
        inputs = {"delta_f": df, "mu": mu, "v_target": vt, "a_profile": 0.3}
        xb, ab, ob = V.step(x, cmd, inputs, veh, act, dt=0.01, n_substeps=2)
        for a, c in zip((x, act, cmd, df, mu, vt), copies, strict=True):
            np.testing.assert_array_equal(a, c)
        for i in range(n):
            inp = {"delta_f": df[i], "mu": mu[i], "v_target": vt[i], "a_profile": 0.3}
            xi, ai, oi = V.step(x[i], cmd[i], inp, veh, act[i], dt=0.01, n_substeps=2)
            np.testing.assert_array_equal(xi[0], xb[i])
            np.testing.assert_array_equal(ai[0], ab[i])
            np.testing.assert_array_equal(oi[0], ob[i])
        # packed parameter rows work as well as the dataclass
        xp, _, _ = V.step(
            x, cmd, inputs, np.tile(veh.to_array(), (n, 1)), act, dt=0.01, n_substeps=2
        )
        np.testing.assert_array_equal(xp, xb)


@pytest.mark.parametrize("preset", ["sedan", "4wdev"])
def test_mirror_symmetry(preset: str) -> None:
    """Mirroring left/right (v_y, r, Y, psi, steer and yaw moment negated) mirrors the motion."""
    veh = load_vehicle(preset)
    x = np.array([18.0, 0.8, 0.35, 1.0, 2.0, 0.3])
    act = np.array([0.01, -0.02, 300.0])
    cmd = np.array([0.02, 0.03, -500.0])
    inputs = {"delta_f": 0.07, "mu": 0.6, "v_target": 19.0, "a_profile": -0.5}
    flip = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
    xa, aa, oa = V.step(x, cmd, inputs, veh, act, n_substeps=3)
    xm, am, om = V.step(x * flip, -cmd, inputs | {"delta_f": -0.07}, veh, -act, n_substeps=3)
    np.testing.assert_allclose(xm[0], xa[0] * flip, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(am[0], -aa[0], rtol=1e-12, atol=1e-12)
    odd = [L.O_AY, L.O_ALPHA_F, L.O_ALPHA_R, L.O_FYF, L.O_FYR, L.O_MZ, L.O_BETA]
    even = [L.O_AX, L.O_FZF, L.O_FZR, L.O_FXF, L.O_FXR]
    np.testing.assert_allclose(om[0, odd], -oa[0, odd], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(om[0, even], oa[0, even], rtol=1e-12, atol=1e-9)


def test_derivatives_equations_of_motion(sedan: VehicleParams) -> None:
    """dx/dt follows the body equations of DESIGN.md from the reported forces."""
    x = np.array([[20.0, 0.6, 0.3, 5.0, -2.0, 0.4]])
    act = np.array([[0.01, -0.015, 0.0]])
    dfd = 0.05
    dx, out = V.derivatives(x, {"delta_f": dfd, "mu": 0.9, "v_target": 21.0}, sedan, act)
    o = out[0]
    vx, vy, r, _, _, psi = x[0]
    df, dr = dfd + act[0, 0], act[0, 1]
    m, iz, a, b = sedan.mass, sedan.yaw_inertia, sedan.cg_to_front_axle, sedan.cg_to_rear_axle
    ay = (o[L.O_FYF] * math.cos(df) + o[L.O_FYR] * math.cos(dr)) / m
    assert o[L.O_AY] == pytest.approx(ay, rel=1e-12)
    assert o[L.O_AX] == pytest.approx((o[L.O_FXF] + o[L.O_FXR]) / m, rel=1e-12)
    assert dx[0, 0] == pytest.approx(r * vy + o[L.O_AX], rel=1e-12)
    assert dx[0, 1] == pytest.approx(-r * vx + ay, rel=1e-12)
    rdot = (a * o[L.O_FYF] * math.cos(df) - b * o[L.O_FYR] * math.cos(dr)) / iz
    assert dx[0, 2] == pytest.approx(rdot, rel=1e-12)
    assert dx[0, 3] == pytest.approx(vx * math.cos(psi) - vy * math.sin(psi), rel=1e-12)
    assert dx[0, 4] == pytest.approx(vx * math.sin(psi) + vy * math.cos(psi), rel=1e-12)
    assert dx[0, 5] == r
    # slip angles (seed 000 §3) and loads (seed 000 §3 with the demanded a_x)
    assert o[L.O_ALPHA_F] == pytest.approx(vy / vx + a * r / vx - df, rel=1e-12)
    assert o[L.O_ALPHA_R] == pytest.approx(vy / vx - b * r / vx - dr, rel=1e-12)
    assert o[L.O_FZF] + o[L.O_FZR] == pytest.approx(m * GRAVITY, rel=1e-12)


def test_straight_running_kinematics(sedan: VehicleParams) -> None:
    """No steer: v_x held, no lateral motion, X = v t along the heading psi_0."""
    psi0 = 0.7
    x = np.array([[25.0, 0.0, 0.0, 0.0, 0.0, psi0]])
    for _ in range(200):
        x, _, out = V.step(x, np.zeros(3), {"delta_f": 0.0, "mu": 1.0}, sedan)
    np.testing.assert_allclose(x[0, [L.X_VY, L.X_R]], 0.0, atol=1e-15)
    assert x[0, L.X_X] == pytest.approx(25.0 * 2.0 * math.cos(psi0), rel=1e-12)
    assert x[0, L.X_Y] == pytest.approx(25.0 * 2.0 * math.sin(psi0), rel=1e-12)
    assert out[0, L.O_FYF] == 0.0 and out[0, L.O_FYR] == 0.0


def test_steady_turn_heading_and_circle(linear_sedan: VehicleParams) -> None:
    """In a steady turn psi grows at r and the path is a circle of radius v/r."""
    x, _, _ = hold(linear_sedan, np.array([15.0]), 0.02, seconds=6.0)
    r = x[0, L.X_R]
    state = x.copy()
    state[:, 3:] = 0.0
    pts = []
    for _ in range(300):
        state, _, _ = V.step(state, np.zeros(3), {"delta_f": 0.02, "v_target": 15.0}, linear_sedan)
        pts.append(state[0, [L.X_X, L.X_Y]])
    assert state[0, L.X_PSI] == pytest.approx(3.0 * r, rel=1e-6)
    pts = np.array(pts)
    speed = math.hypot(15.0, x[0, L.X_VY])
    radius = speed / r
    # the centre lies at distance R from every point (fit from three points)
    p1, p2, p3 = pts[0], pts[150], pts[-1]
    d = 2 * (p1[0] * (p2[1] - p3[1]) + p2[0] * (p3[1] - p1[1]) + p3[0] * (p1[1] - p2[1]))
    ux = (
        (p1 @ p1) * (p2[1] - p3[1]) + (p2 @ p2) * (p3[1] - p1[1]) + (p3 @ p3) * (p1[1] - p2[1])
    ) / d
    uy = (
        (p1 @ p1) * (p3[0] - p2[0]) + (p2 @ p2) * (p1[0] - p3[0]) + (p3 @ p3) * (p2[0] - p1[0])
    ) / d
    dist = np.hypot(pts[:, 0] - ux, pts[:, 1] - uy)
    np.testing.assert_allclose(dist, radius, rtol=1e-5)


def test_actuators_lag_rate_and_limit(sedan: VehicleParams) -> None:
    """Rear steer follows a first-order lag, rate-limited, clipped at its maximum."""
    act = sedan.actuators
    x = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    a = np.zeros(3)
    # a small command: pure lag, exact solution 1 - exp(-t/tau)
    cmd = np.array([0.0, 0.001, 0.0])
    for _ in range(10):
        x, a, _ = V.step(x, cmd, {"delta_f": 0.0}, sedan, a)
    expect = 0.001 * (1 - math.exp(-0.1 / act.rear_steer_time_constant))
    assert a[0, L.A_REAR] == pytest.approx(expect, rel=1e-9)
    # a large command: rate-limited ramp, then clipped at rear_steer_max
    a = np.zeros((1, 3))
    cmd = np.array([0.0, 1.0, 0.0])
    x = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    x, a, _ = V.step(x, cmd, {"delta_f": 0.0}, sedan, a, dt=0.05, n_substeps=5)
    assert a[0, L.A_REAR] == pytest.approx(act.rear_steer_rate_max * 0.05, rel=1e-12)
    for _ in range(40):
        x, a, _ = V.step(x, cmd, {"delta_f": 0.0}, sedan, a, dt=0.05, n_substeps=5)
    assert a[0, L.A_REAR] == pytest.approx(act.rear_steer_max, rel=1e-12)
    # the sedan has no yaw-moment actuator: a command does nothing
    x, a, out = V.step(x, np.array([0.0, 0.0, 5000.0]), {"delta_f": 0.0}, sedan, a)
    assert a[0, L.A_MZ] == 0.0 and out[0, L.O_MZ] == 0.0


def test_two_track_yaw_moment(fourwdev: VehicleParams) -> None:
    """A yaw-moment command on the 4WDEV becomes a left/right drive-force difference whose
    moment (seed 001 eq. 8) the body feels, at straight running with no lateral force."""
    x = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    act = np.array([0.0, 0.0, 800.0])
    dx, out = V.derivatives(x, {"delta_f": 0.0, "mu": 1.0}, fourwdev, act)
    assert out[0, L.O_MZ] == pytest.approx(800.0, rel=1e-6)
    assert dx[0, 2] == pytest.approx(800.0 / fourwdev.yaw_inertia, rel=1e-6)
    assert out[0, L.O_FXF] + out[0, L.O_FXR] == pytest.approx(0.0, abs=1e-6)


# --------------------------------------------------------------------------------------
# bad input

GOOD_STATE = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("i", range(6))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_state_raises(sedan: VehicleParams, i: int, bad: float) -> None:
    x = GOOD_STATE.copy()
    x[i] = bad
    with pytest.raises(ValueError, match=r"state.*(NaN|inf)"):
        V.step(x, np.zeros(3), {"delta_f": 0.0}, sedan)
    with pytest.raises(ValueError, match=r"state.*(NaN|inf)"):
        V.derivatives(x, {"delta_f": 0.0}, sedan)


@pytest.mark.parametrize("key", ["delta_f", "v_target", "a_profile", "mu"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_raises(sedan: VehicleParams, key: str, bad: float) -> None:
    inputs = {"delta_f": 0.0, "mu": 1.0, key: bad}
    with pytest.raises(ValueError, match=rf"{key}.*(NaN|inf)"):
        V.step(GOOD_STATE, np.zeros(3), inputs, sedan)
    with pytest.raises(ValueError, match=rf"{key}.*(NaN|inf)"):
        V.derivatives(GOOD_STATE, inputs, sedan)


def test_non_finite_commands_actuators_params_dt_raise(sedan: VehicleParams) -> None:
    with pytest.raises(ValueError, match=r"commands.*(NaN|inf)"):
        V.step(GOOD_STATE, np.array([0.0, math.nan, 0.0]), {}, sedan)
    with pytest.raises(ValueError, match=r"actuators.*(NaN|inf)"):
        V.step(GOOD_STATE, np.zeros(3), {}, sedan, np.array([math.inf, 0.0, 0.0]))
    p = sedan.to_array()
    p[L.P_CR] = math.nan
    with pytest.raises(ValueError, match=r"params.*(NaN|inf)"):
        V.step(GOOD_STATE, np.zeros(3), {}, p)
    with pytest.raises(ValueError, match=r"params.*(NaN|inf)"):
        V.derivatives(GOOD_STATE, {}, p)
    with pytest.raises(ValueError, match=r"dt"):
        V.step(GOOD_STATE, np.zeros(3), {}, sedan, dt=math.nan)
    with pytest.raises(ValueError, match=r"n_substeps"):
        V.step(GOOD_STATE, np.zeros(3), {}, sedan, n_substeps=0)
    with pytest.raises(ValueError, match=r"unknown key"):
        V.step(GOOD_STATE, np.zeros(3), {"delta_r": 0.1}, sedan)
    with pytest.raises(ValueError, match=r"\bmu\b"):
        V.step(GOOD_STATE, np.zeros(3), {"mu": 0.0}, sedan)


@pytest.mark.parametrize("preset", ["sedan", "4wdev"])
def test_below_min_speed_raises(preset: str) -> None:
    veh = load_vehicle(preset)
    x = np.array([[20.0, 0, 0, 0, 0, 0], [0.99 * veh.min_speed, 0, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"min_speed") as exc:
        V.step(x, np.zeros(3), {}, veh)
    assert "vehicle 1" in str(exc.value)
    with pytest.raises(ValueError, match=r"min_speed"):
        V.derivatives(x, {}, veh)
    # exactly at min_speed is allowed
    x[1, 0] = veh.min_speed
    V.derivatives(x, {}, veh)


# --------------------------------------------------------------------------------------
# property tests


@st.composite
def vehicles(draw: st.DrawFn, chassis: str) -> VehicleParams:
    """Random but valid vehicles (dataclass ranges), any tire model."""
    base = load_vehicle(draw(st.sampled_from(["sedan", "4wdev"])))
    tire = dataclasses.replace(
        base.tire,
        model=draw(st.sampled_from(["linear", "brush", "unitire"])),
        cornering_stiffness_front=draw(st.floats(2.0e4, 4.0e5)),
        cornering_stiffness_rear=draw(st.floats(2.0e4, 4.0e5)),
        longitudinal_stiffness_front=draw(st.floats(2.0e4, 1.0e6)),
        longitudinal_stiffness_rear=draw(st.floats(2.0e4, 1.0e6)),
        curvature_factor=draw(st.floats(-2.0, 2.0)),
    )
    return dataclasses.replace(
        base,
        model=chassis,
        mass=draw(st.floats(300.0, 4000.0)),
        yaw_inertia=draw(st.floats(200.0, 8000.0)),
        cg_to_front_axle=draw(st.floats(0.6, 2.0)),
        cg_to_rear_axle=draw(st.floats(0.6, 2.0)),
        cg_height=draw(st.floats(0.2, 1.0)),
        track=draw(st.floats(1.0, 2.0)),
        drive_split_front=draw(st.floats(0.0, 1.0)),
        brake_split_front=draw(st.floats(0.0, 1.0)),
        roll_stiffness_front_share=draw(st.floats(0.0, 1.0)),
        tire=tire,
    )


@pytest.mark.parametrize("chassis", ["single_track", "two_track"])
@settings(max_examples=300, deadline=None)
@given(
    data=st.data(),
    vx=st.floats(0.0, 50.0),
    beta=st.floats(-0.4, 0.4),
    r=st.floats(-1.5, 1.5),
    df=st.floats(-0.6, 0.6),
    mu=st.floats(0.1, 1.5),
    v_target=st.floats(3.0, 60.0),
    a_profile=st.floats(-8.0, 8.0),
    cmd=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    n_sub=st.integers(1, 4),
)
def test_step_finite_and_axle_forces_bounded(
    chassis: str,
    data: st.DataObject,
    vx: float,
    beta: float,
    r: float,
    df: float,
    mu: float,
    v_target: float,
    a_profile: float,
    cmd: tuple[float, float, float],
    n_sub: int,
) -> None:
    """Outputs finite; brush/UniTire axle lateral force |F_y| <= mu F_z of that axle (sum of
    the wheels of a two-track axle) and |F_x| <= mu F_z. States cover spins (|r| up to
    1.5 rad/s, |beta| up to 23 deg)."""
    veh = data.draw(vehicles(chassis))
    vx = veh.min_speed + vx
    x = np.array([vx, beta * vx, r, 0.0, 0.0, 0.0])
    act = veh.actuators
    command = np.array([cmd[0] * act.front_overlay_max, cmd[1] * act.rear_steer_max, cmd[2] * 2e3])
    inputs = {"delta_f": df, "mu": mu, "v_target": v_target, "a_profile": a_profile}
    xn, an, out = V.step(x, command, inputs, veh, dt=0.01, n_substeps=n_sub)
    assert np.all(np.isfinite(xn)) and np.all(np.isfinite(an)) and np.all(np.isfinite(out))
    _, out0 = V.derivatives(x, inputs, veh)
    for o in (out[0], out0[0]):
        assert o[L.O_FZF] > 0 and o[L.O_FZR] > 0
        if veh.tire.model == "linear":
            continue
        tol = 1e-9
        assert abs(o[L.O_FYF]) <= mu * o[L.O_FZF] * (1 + tol), (
            "front",
            o[L.O_FYF],
            mu * o[L.O_FZF],
        )
        assert abs(o[L.O_FYR]) <= mu * o[L.O_FZR] * (1 + tol), ("rear", o[L.O_FYR], mu * o[L.O_FZR])
        assert abs(o[L.O_FXF]) <= mu * o[L.O_FZF] * (1 + tol)
        assert abs(o[L.O_FXR]) <= mu * o[L.O_FZR] * (1 + tol)


def test_two_track_axle_force_bounded_in_a_spin(fourwdev: VehicleParams) -> None:
    """Minimal case of the property above: 4WDEV spinning at v_x = 20 m/s, r = 1.5 rad/s.
    The rear axle lateral force must not exceed mu x (rear axle load)."""
    x = np.array([20.0, 0.0, 1.5, 0.0, 0.0, 0.0])
    _, out = V.derivatives(x, {"delta_f": 0.1, "mu": 1.0}, fourwdev)
    assert abs(out[0, L.O_FYR]) <= 1.0 * out[0, L.O_FZR] * (1 + 1e-9)


def test_traction_control_caps_the_drive_force_of_the_driven_axle() -> None:
    """The rear-drive sedan asked to accelerate hard in a turn: the rear axle's drive force
    stays at TRACTION_SHARE mu F_zr, so its friction reduction kappa stays >= 0.86."""
    sedan = load_vehicle("sedan")
    state = np.array([[20.0, 0.0, 0.3, 0.0, 0.0, 0.0]])
    _, out = V.derivatives(state, {"delta_f": 0.02, "mu": 0.6, "v_target": 40.0}, sedan)
    fxr, fzr = out[0, L.O_FXR], out[0, L.O_FZR]
    assert fxr == pytest.approx(V.TRACTION_SHARE * 0.6 * fzr, rel=1e-9)
    assert math.sqrt(1.0 - (fxr / (0.6 * fzr)) ** 2) > 0.86
    assert out[0, L.O_FXF] == 0.0  # rear drive


# --------------------------------------------------------------------------------------
# issue 21: the two-track yaw-moment split and the steering rack


def test_yaw_split_never_divides_by_a_vanishing_sum() -> None:
    """D = 2 M_z / (d (cos delta_f + cos delta_r)) divided by zero at cos delta_f + cos delta_r
    = 0 (a 540 deg road-wheel angle: ZeroDivisionError from the vector env's step). The sum is
    floored, and the floor never acts inside the validated angles (front road wheels <= 60 deg
    plus a 20 deg overlay, rear <= 20 deg), where D is seed 001 eq. 8 exactly."""
    from fourws_gym.physics import common as C

    mz, d = 1000.0, 1.5
    sums = [(0.0, 0.0), (-1.0, 1.0), (math.cos(math.radians(540.0)), 1.0), (-1.0, -1.0), (1e-300, 0.0)]
    diffs = [C.yaw_force_difference(mz, d, cdf, cdr) for cdf, cdr in sums]
    floor = C.YAW_SPLIT_COS_FLOOR
    for diff in diffs:
        assert math.isfinite(diff) and diff == pytest.approx(2.0 * mz / (d * floor), rel=1e-12)
    worst = math.cos(math.radians(60.0 + 20.0)) + math.cos(math.radians(20.0))
    assert worst > floor
    for cdf, cdr in [(1.0, 1.0), (math.cos(math.radians(80.0)), math.cos(math.radians(20.0))), (0.9, 0.95)]:
        assert C.yaw_force_difference(mz, d, cdf, cdr) == 2.0 * mz / (d * (cdf + cdr))


def test_road_wheel_angle_past_the_rack_is_refused(fourwdev: VehicleParams) -> None:
    """The public physics functions took any front road-wheel angle (3 pi rad: a division by
    zero in the two-track split); now one past ``road_wheel_angle_max`` is a ValueError naming
    both, and the rack's own angle is fine."""
    x = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for df in (3.0 * math.pi, -math.radians(46.0)):
        with pytest.raises(ValueError, match=r"delta_f=.* past its road_wheel_angle_max=0.785"):
            V.derivatives(x, {"delta_f": df}, fourwdev, np.array([0.0, 0.0, 500.0]))
        with pytest.raises(ValueError, match=r"delta_f=.* past its road_wheel_angle_max"):
            V.step(x, np.zeros(3), {"delta_f": df}, fourwdev)
    dx, out = V.derivatives(x, {"delta_f": fourwdev.road_wheel_angle_max}, fourwdev, np.array([0.0, 0.0, 500.0]))
    assert np.isfinite(dx).all() and np.isfinite(out).all()
