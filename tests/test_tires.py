"""Tire models: linear, brush (Fiala) with friction reduction kappa, UniTire combined slip.

Oracles are written here from the equations of DESIGN.md / seed 000 §3 / seed 001 eqs. 1-6,
not taken from ``fourws_gym.physics.tires``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourws_gym.physics import tires as T

GRAVITY = 9.81

# Seed 001, Table I (the 4WDEV): m, b, l and the per-tire front stiffness 70000 N/rad.
TABLE_I_MASS = 1022.0
TABLE_I_A = 1.197
TABLE_I_B = 1.203
TABLE_I_MU = 0.5
TABLE_I_KY_FRONT = 70000.0  # cornering stiffness, per tire (seed writes -70000)
TABLE_I_KX_FRONT = 70000.0  # "front sliding stiffness", per tire
FZ_FRONT_TIRE = TABLE_I_MASS * GRAVITY * TABLE_I_B / (TABLE_I_A + TABLE_I_B) / 2.0  # ~2512.7 N

# sedan-like axle values for the brush tests
C_AXLE = 1.4e5
FZ_AXLE = 8600.0


def scalar(x: object) -> float:
    """A Python float from a scalar or a one-element array (the tire functions return
    shape (1,) for scalar inputs)."""
    return np.asarray(x, dtype=float).reshape(-1)[0].item()


def fiala_oracle(alpha: np.ndarray, d: float, c: float) -> np.ndarray:
    """Fiala brush lateral force for available friction d = mu Fz kappa (own implementation)."""
    z = np.tan(alpha)
    theta = c / (3.0 * d)
    zs = 1.0 / theta
    inner = -c * z * (1.0 - theta * np.abs(z) + theta**2 * z**2 / 3.0)
    return np.where(np.abs(z) >= zs, -d * np.sign(z), inner)


def unitire_pure_oracle(alpha: np.ndarray, fz: float, mu: float, ky: float, e: float) -> np.ndarray:
    """UniTire lateral force in pure side slip (S_x = 0), own implementation of eqs. 1-6."""
    phi_y = ky * np.tan(alpha) / (mu * fz)
    phi = np.abs(phi_y)
    fbar = 1.0 - np.exp(-phi - e * phi**2 - (e**2 + 1.0 / 12.0) * phi**3)
    return -mu * fz * fbar * np.sign(phi_y)


# --------------------------------------------------------------------------------------
# linear


def test_linear_tire_is_minus_c_alpha() -> None:
    alpha = np.linspace(-0.3, 0.3, 61)
    np.testing.assert_allclose(
        T.linear_lateral_force(alpha, C_AXLE), -C_AXLE * alpha, rtol=0, atol=1e-9
    )


# --------------------------------------------------------------------------------------
# brush


@pytest.mark.parametrize("mu", [0.3, 0.5, 1.0])
@pytest.mark.parametrize("fx", [0.0, 2000.0, -3500.0])
def test_brush_slope_at_zero_slip_is_minus_c(mu: float, fx: float) -> None:
    h = 1e-7
    f_plus = T.brush_lateral_force(h, FZ_AXLE, mu, C_AXLE, fx)
    f_minus = T.brush_lateral_force(-h, FZ_AXLE, mu, C_AXLE, fx)
    slope_fd = scalar((f_plus - f_minus) / (2 * h))
    # the |z| z term makes the central difference exact to O(C h / D) ~ 1e-6 relative
    assert slope_fd == pytest.approx(-C_AXLE, rel=1e-4)
    assert scalar(T.brush_lateral_force_derivative(0.0, FZ_AXLE, mu, C_AXLE, fx)) == pytest.approx(
        -C_AXLE, rel=1e-12
    )


@pytest.mark.parametrize("fx", [0.0, 3000.0])
def test_brush_is_odd(fx: float) -> None:
    alpha = np.linspace(0.0, 1.2, 241)
    fp = T.brush_lateral_force(alpha, FZ_AXLE, 0.8, C_AXLE, fx)
    fm = T.brush_lateral_force(-alpha, FZ_AXLE, 0.8, C_AXLE, fx)
    np.testing.assert_allclose(fm, -fp, rtol=1e-13, atol=1e-9)
    # and F_x enters only through |F_x| (kappa): braking and driving act alike
    np.testing.assert_allclose(
        T.brush_lateral_force(alpha, FZ_AXLE, 0.8, C_AXLE, -fx), fp, rtol=1e-13, atol=1e-9
    )


@pytest.mark.parametrize("mu", [0.2, 0.5, 1.0, 1.3])
@pytest.mark.parametrize("fx_ratio", [0.0, 0.3, -0.7])
def test_brush_matches_fiala_oracle(mu: float, fx_ratio: float) -> None:
    fx = fx_ratio * mu * FZ_AXLE
    kappa = math.sqrt(1.0 - fx_ratio**2)
    alpha = np.linspace(-1.0, 1.0, 2001)
    got = T.brush_lateral_force(alpha, FZ_AXLE, mu, C_AXLE, fx)
    np.testing.assert_allclose(
        got, fiala_oracle(alpha, mu * FZ_AXLE * kappa, C_AXLE), rtol=1e-10, atol=1e-7
    )


@pytest.mark.parametrize("mu", [0.3, 1.0])
@pytest.mark.parametrize("fx", [0.0, 2500.0])
def test_brush_saturation_point(mu: float, fx: float) -> None:
    """At alpha_sat the force reaches mu Fz kappa with zero slope, continuously, then stays."""
    kappa = math.sqrt(1.0 - (fx / (mu * FZ_AXLE)) ** 2)
    d = mu * FZ_AXLE * kappa
    a_sat = math.atan(3.0 * d / C_AXLE)
    assert scalar(T.brush_saturation_angle(FZ_AXLE, mu, C_AXLE, fx)) == pytest.approx(
        a_sat, rel=1e-13
    )

    def f(a: float | np.ndarray) -> np.ndarray:
        return T.brush_lateral_force(a, FZ_AXLE, mu, C_AXLE, fx)

    assert scalar(f(a_sat)) == pytest.approx(-d, rel=1e-12)
    # continuous: one micro-radian either side changes the force by < 1e-6 of D
    assert abs(scalar(f(a_sat - 1e-6)) + d) < 1e-6 * d
    assert abs(scalar(f(a_sat + 1e-6)) + d) < 1e-12 * d
    # zero slope: the left difference quotient vanishes like h^2 (the cubic touches -D)
    h = 1e-3 * a_sat
    assert abs(scalar((f(a_sat) - f(a_sat - h)) / h)) < 1e-5 * C_AXLE
    assert scalar(
        T.brush_lateral_force_derivative(a_sat, FZ_AXLE, mu, C_AXLE, fx)
    ) == pytest.approx(0.0, abs=1e-6 * C_AXLE)
    # constant beyond
    beyond = np.linspace(a_sat, 1.5, 200)
    np.testing.assert_allclose(f(beyond), -d, rtol=1e-12)
    np.testing.assert_allclose(
        T.brush_lateral_force_derivative(beyond[1:], FZ_AXLE, mu, C_AXLE, fx), 0.0, atol=0.0
    )
    # and monotone up to it (the magnitude never overshoots mu Fz kappa)
    below = np.linspace(0.0, a_sat, 500)
    mag = -f(below)
    assert np.all(np.diff(mag) >= -1e-9)
    assert mag.max() <= d * (1 + 1e-12)


def test_brush_derivative_matches_finite_differences() -> None:
    alpha = np.linspace(-0.4, 0.4, 401) + 1e-4  # avoid the kink-free but |z|-switching origin
    h = 1e-7
    fd = (
        T.brush_lateral_force(alpha + h, FZ_AXLE, 0.7, C_AXLE, 1000.0)
        - T.brush_lateral_force(alpha - h, FZ_AXLE, 0.7, C_AXLE, 1000.0)
    ) / (2 * h)
    an = T.brush_lateral_force_derivative(alpha, FZ_AXLE, 0.7, C_AXLE, 1000.0)
    np.testing.assert_allclose(an, fd, rtol=1e-5, atol=1e-4 * C_AXLE)


@pytest.mark.parametrize("mu", [0.4, 1.0])
def test_kappa_reduces_saturation_angle(mu: float) -> None:
    """alpha_sat = arctan(3 mu Fz kappa / C), kappa = sqrt(1 - (Fx/(mu Fz))^2) (seed 000 §3)."""
    ratios = np.array([0.0, 0.2, 0.5, 0.8, 0.95])
    fx = ratios * mu * FZ_AXLE
    kappa = np.sqrt(1.0 - ratios**2)
    np.testing.assert_allclose(T.friction_reduction(fx, FZ_AXLE, mu), kappa, rtol=1e-13)
    expect = np.arctan(3.0 * mu * FZ_AXLE * kappa / C_AXLE)
    got = T.brush_saturation_angle(FZ_AXLE, mu, C_AXLE, fx)
    np.testing.assert_allclose(got, expect, rtol=1e-13)
    assert np.all(np.diff(got) < 0.0)  # more longitudinal force, earlier saturation
    # the lateral force saturates at exactly that angle, at mu Fz kappa
    np.testing.assert_allclose(
        T.brush_lateral_force(got, FZ_AXLE, mu, C_AXLE, fx), -mu * FZ_AXLE * kappa, rtol=1e-12
    )


def test_kappa_is_capped_at_full_longitudinal_use() -> None:
    """|F_x| beyond mu Fz is capped at 0.995 mu Fz: kappa stays ~0.0999, never NaN."""
    k = T.friction_reduction([1.0e4, -5.0e4], 8000.0, 1.0)
    np.testing.assert_allclose(k, math.sqrt(1.0 - 0.995**2), rtol=1e-13)


# --------------------------------------------------------------------------------------
# UniTire


def saturation_angle_deg(sx: float, e: float = 0.0) -> tuple[float, float]:
    """(slip angle where |F_y| first reaches 95 % of its max over 0..45 deg [deg], that max [N])
    for the Table I front tire at static load."""
    alpha = np.radians(np.linspace(0.0, 45.0, 45001))
    _, fy = T.unitire_forces(
        sx, alpha, FZ_FRONT_TIRE, TABLE_I_MU, TABLE_I_KX_FRONT, TABLE_I_KY_FRONT, e
    )
    mag = np.abs(fy)
    fmax = scalar(mag.max())
    return scalar(np.degrees(alpha[np.argmax(mag >= 0.95 * fmax)])), fmax


def test_unitire_fig1_fig2_of_seed_001() -> None:
    """Seed 001 Figs. 1-2: the force saturates near mu Fz; at 20 % longitudinal slip the slip
    angle of saturation grows several-fold while the saturation force barely changes.

    Measured with Table I (per tire ky = kx = 70000, Fz = 2512.7 N, mu = 0.5, E = 0):
    pure slip 2.22 deg / 1256.4 N, Sx = 0.2: 24.11 deg / 1239.3 N (seed: ~8 deg / 2437 N and
    ~27 deg / 2442 N; its forces imply mu ~ 1, not Table I's 0.5).
    """
    mufz = TABLE_I_MU * FZ_FRONT_TIRE
    a0, f0 = saturation_angle_deg(0.0)
    a20, f20 = saturation_angle_deg(0.2)
    for f in (f0, f20):
        assert 0.97 * mufz <= f <= mufz * (1 + 1e-12)
    assert a20 >= 3.0 * a0
    assert abs(f20 - f0) / f0 < 0.03
    # the linear-range angle mu Fz / ky is ~1 deg: pure-slip saturation lies a little above it
    assert math.degrees(mufz / TABLE_I_KY_FRONT) < a0 < 5.0


@pytest.mark.parametrize("e", [-1.0, 0.0, 0.5])
@pytest.mark.parametrize("sx", [0.0, 0.1, -0.1])
def test_unitire_small_slip_slope(e: float, sx: float) -> None:
    """dF_y/dalpha at alpha = 0 is -ky (1 + Sx) F(phi_x)/phi_x: -ky in pure side slip."""
    h = 1e-8
    args = (FZ_FRONT_TIRE, TABLE_I_MU, TABLE_I_KX_FRONT, TABLE_I_KY_FRONT, e)
    _, fp = T.unitire_forces(sx, h, *args)
    _, fm = T.unitire_forces(sx, -h, *args)
    slope = scalar((fp - fm) / (2 * h))
    phix = abs(TABLE_I_KX_FRONT * sx / (TABLE_I_MU * FZ_FRONT_TIRE))
    if phix == 0.0:
        ratio = 1.0
    else:
        u = phix + e * phix**2 + (e**2 + 1.0 / 12.0) * phix**3
        ratio = (1.0 - math.exp(-u)) / phix
    expect = -TABLE_I_KY_FRONT * (1.0 + sx) * ratio
    assert slope == pytest.approx(expect, rel=1e-6)
    if sx == 0.0:
        assert slope == pytest.approx(-TABLE_I_KY_FRONT, rel=1e-6)


@pytest.mark.parametrize("e", [-1.5, -0.5, 0.0, 0.7, 2.0])
def test_unitire_pure_side_slip_matches_oracle(e: float) -> None:
    alpha = np.radians(np.linspace(-40.0, 40.0, 801))
    fx, fy = T.unitire_forces(
        0.0, alpha, FZ_FRONT_TIRE, TABLE_I_MU, TABLE_I_KX_FRONT, TABLE_I_KY_FRONT, e
    )
    np.testing.assert_allclose(fx, 0.0, atol=1e-9)
    np.testing.assert_allclose(
        fy,
        unitire_pure_oracle(alpha, FZ_FRONT_TIRE, TABLE_I_MU, TABLE_I_KY_FRONT, e),
        rtol=1e-11,
        atol=1e-8,
    )


def test_unitire_combined_slip_direction_and_signs() -> None:
    """F is shared in the ratio phi_x : phi_y (eq. 6); braking (S_x > 0) gives F_x < 0."""
    sx = np.array([0.05, 0.2, -0.1, 0.5])
    alpha = np.radians(np.array([3.0, 10.0, -5.0, 20.0]))
    kx, ky = 1.2e5, 8.0e4
    fx, fy = T.unitire_forces(sx, alpha, 4000.0, 0.9, kx, ky, 0.2)
    phix = kx * sx
    phiy = ky * (1.0 + sx) * np.tan(alpha)
    np.testing.assert_allclose(fx / fy, phix / phiy, rtol=1e-12)
    assert np.all(np.sign(fx) == -np.sign(sx))
    assert np.all(np.sign(fy) == -np.sign(alpha))


@pytest.mark.parametrize("e", [-1.0, 0.0, 0.8])
def test_unitire_slip_for_force_inverts_pure_slip(e: float) -> None:
    fz, mu, kx = 3000.0, 0.8, 9.0e4
    fx = np.linspace(-0.99, 0.99, 199) * mu * fz
    sx = T.unitire_slip_for_force(fx, fz, mu, kx, e)
    assert np.all(np.sign(sx) == -np.sign(fx))  # seed 001 eq. 1: braking = positive slip
    fx_back, fy_back = T.unitire_forces(sx, 0.0, fz, mu, kx, 7.0e4, e)
    np.testing.assert_allclose(fx_back, fx, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(fy_back, 0.0, atol=1e-12)
    assert scalar(T.unitire_slip_for_force(0.0, fz, mu, kx, e)) == 0.0


# --------------------------------------------------------------------------------------
# property tests

finite_alpha = st.floats(-1.5, 1.5, allow_nan=False)
# physical loads: zero (a lifted wheel) or at least a milli-newton. Sub-1e-150 N loads make
# (mu Fz)^2 underflow inside the kernels (see the report; not a physical case).
loads = st.one_of(st.just(0.0), st.floats(1.0e-3, 3.0e4, allow_nan=False))
frictions = st.floats(0.01, 3.0, allow_nan=False)
stiffness = st.floats(1.0e3, 2.0e6, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(alpha=finite_alpha, fz=loads, mu=frictions, c=stiffness, fx_ratio=st.floats(-2.0, 2.0))
def test_brush_force_bounded_by_friction(
    alpha: float, fz: float, mu: float, c: float, fx_ratio: float
) -> None:
    fx = fx_ratio * mu * fz
    fy = scalar(T.brush_lateral_force(alpha, fz, mu, c, fx))
    dfy = scalar(T.brush_lateral_force_derivative(alpha, fz, mu, c, fx))
    assert math.isfinite(fy) and math.isfinite(dfy)
    assert abs(fy) <= mu * fz * (1 + 1e-12) + 1e-9
    assert fy * alpha <= 1e-9  # the force opposes the slip
    assert dfy <= 1e-9  # never a positive slope


@settings(max_examples=300, deadline=None)
@given(
    sx=st.floats(-0.95, 5.0),
    alpha=finite_alpha,
    fz=loads,
    mu=frictions,
    kx=stiffness,
    ky=stiffness,
    e=st.floats(-2.0, 2.0),
)
def test_unitire_force_bounded_by_friction(
    sx: float, alpha: float, fz: float, mu: float, kx: float, ky: float, e: float
) -> None:
    fx, fy = (scalar(v) for v in T.unitire_forces(sx, alpha, fz, mu, kx, ky, e))
    assert math.isfinite(fx) and math.isfinite(fy)
    assert abs(fy) <= mu * fz * (1 + 1e-12) + 1e-9
    assert math.hypot(fx, fy) <= mu * fz * (1 + 1e-12) + 1e-9


@settings(max_examples=200, deadline=None)
@given(
    fx_ratio=st.floats(-1.5, 1.5),
    fz=st.floats(1.0, 3.0e4),
    mu=frictions,
    kx=stiffness,
    e=st.floats(-2.0, 2.0),
)
def test_unitire_slip_for_force_finite_and_consistent(
    fx_ratio: float, fz: float, mu: float, kx: float, e: float
) -> None:
    fx = fx_ratio * mu * fz
    sx = scalar(T.unitire_slip_for_force(fx, fz, mu, kx, e))
    assert math.isfinite(sx)
    # demands beyond 0.995 mu Fz are capped there
    target = math.copysign(min(abs(fx), 0.995 * mu * fz), fx)
    if sx > -1.0:
        fx_back = scalar(T.unitire_forces(sx, 0.0, fz, mu, kx, 1.0e5, e)[0])
        assert fx_back == pytest.approx(target, rel=1e-8, abs=1e-6 * mu * fz)


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"alpha": math.nan}, "alpha"),
        ({"fz": math.inf}, "Fz"),
        ({"mu": math.nan}, "mu"),
        ({"c": -math.inf}, "C"),
        ({"fx": math.nan}, "Fx"),
    ],
)
def test_brush_rejects_non_finite(kwargs: dict[str, float], name: str) -> None:
    args = {"alpha": 0.1, "fz": 5000.0, "mu": 1.0, "c": 1.0e5, "fx": 0.0} | kwargs
    with pytest.raises(ValueError, match=rf"\b{name}\b.*(NaN|inf)"):
        T.brush_lateral_force(**args)
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        T.brush_lateral_force_derivative(**args)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"sx": math.nan}, "Sx"),
        ({"alpha": math.inf}, "alpha"),
        ({"fz": math.nan}, "Fz"),
        ({"mu": math.inf}, "mu"),
        ({"kx": math.nan}, "kx"),
        ({"ky": math.nan}, "ky"),
        ({"e": math.nan}, "E"),
    ],
)
def test_unitire_rejects_non_finite(kwargs: dict[str, float], name: str) -> None:
    args = {
        "sx": 0.1,
        "alpha": 0.1,
        "fz": 3000.0,
        "mu": 1.0,
        "kx": 1e5,
        "ky": 1e5,
        "e": 0.0,
    } | kwargs
    with pytest.raises(ValueError, match=rf"\b{name}\b.*(NaN|inf)"):
        T.unitire_forces(**args)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: T.brush_lateral_force(0.1, -1.0, 1.0, 1e5), "Fz"),
        (lambda: T.brush_lateral_force(0.1, 1000.0, 0.0, 1e5), "mu"),
        (lambda: T.brush_lateral_force(0.1, 1000.0, 1.0, 0.0), "C"),
        (lambda: T.unitire_forces(-1.0, 0.1, 1000.0, 1.0, 1e5, 1e5), "Sx"),
        (lambda: T.unitire_forces(0.1, 0.1, 1000.0, 1.0, 0.0, 1e5), "kx"),
        (lambda: T.unitire_slip_for_force(100.0, 1000.0, 5.0, 1e5), "mu"),
    ],
)
def test_tires_reject_out_of_range(call, name: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()


# --------------------------------------------------------------------------------------
# past the limit: a sliding tire past 90 deg keeps opposing the slip


@pytest.mark.parametrize("alpha_deg", [60.0, 89.0, 90.0, 91.0, 120.0, 179.0, 200.0, 400.0])
def test_brush_force_opposes_the_slip_at_any_slip_angle(alpha_deg: float) -> None:
    """Beyond alpha_sat the brush tire slides: |F_y| = mu F_z kappa and F_y has the sign of
    -alpha (small-angle kinematics: alpha is the lateral slip ratio, its sign the direction
    of the slip velocity); tan(alpha) would flip the sign past 90 deg."""
    fz, mu, c = 4000.0, 0.8, 7.0e4
    for sign in (1.0, -1.0):
        a = sign * math.radians(alpha_deg)
        f = float(T.brush_lateral_force(a, fz, mu, c))
        assert f == pytest.approx(-sign * mu * fz, rel=1e-12)
        assert float(T.brush_lateral_force_derivative(a, fz, mu, c)) == 0.0


@pytest.mark.parametrize("alpha_deg", [60.0, 89.9, 90.0, 95.0, 150.0, 270.0])
def test_unitire_force_opposes_the_slip_at_any_slip_angle(alpha_deg: float) -> None:
    fz, mu = 2500.0, 0.5
    for sign in (1.0, -1.0):
        fx, fy = T.unitire_forces(0.0, sign * math.radians(alpha_deg), fz, mu, 5.0e4, 7.0e4, 0.0)
        assert -sign * float(fy) > 0.99 * mu * fz  # saturated, against the slip
        assert float(np.hypot(fx, fy)) <= mu * fz * (1.0 + 1e-12)


def test_brush_slip_for_force_scalar_is_the_array_inverse_bit_for_bit() -> None:
    """The scalar kernel of brush_slip_for_force (the compiled baselines' feedforward), compiled
    strict, gives the array function's bits (zero force, forces beyond the capacity, a tiny
    capacity); both equal the closed form evaluated in numpy to a few ulp (numpy's SIMD
    cbrt/arctan on AVX-512 CPUs differ from libm's in the last bit, so not bit for bit); and the
    result inverts the brush force below the capacity."""
    from fourws_gym.physics._jit import jit

    @jit(strict=True)
    def scalar(fy: np.ndarray, cap: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
        for i in range(fy.size):
            out[i] = T.brush_slip_for_force_scalar(fy[i], cap[i], c[i])

    rng = np.random.default_rng(0)
    n = 100_000
    cap = rng.uniform(10.0, 2.0e4, n)
    cap[:10] = 0.0
    fy = rng.uniform(-1.3, 1.3, n) * cap
    fy[10:20] = 0.0
    c = rng.uniform(2.0e4, 2.0e5, n)
    out = np.empty(n)
    scalar(fy, cap, c, out)
    arr = T.brush_slip_for_force(fy, cap, c)
    np.testing.assert_array_equal(out, arr)
    assert T.brush_slip_for_force(fy[5:6].reshape(1, 1), cap[5], c[5]).shape == (1, 1)
    assert float(T.brush_slip_for_force(float(fy[30]), float(cap[30]), float(c[30]))) == out[30]
    d = np.maximum(cap, 1.0e-9)
    closed = -np.sign(fy) * np.arctan(3.0 * d / c * (1.0 - np.cbrt(1.0 - np.minimum(np.abs(fy) / d, 1.0))))
    # a last-bit difference in cbrt is amplified by 1 - cbrt(1 - q) for small q: bound the
    # difference by a few ulp of z_s (|d arctan / dz| <= 1) and of the result
    eps = np.finfo(float).eps
    assert np.all(np.abs(out - closed) <= 4.0 * eps * (3.0 * d / c + np.abs(closed)))
    assert np.all(out[10:20] == 0.0)
    beyond = (np.abs(fy) >= cap) & (fy != 0.0)
    np.testing.assert_allclose(np.abs(out[beyond]), np.arctan(3.0 * d[beyond] / c[beyond]), rtol=2.0 * eps, atol=0.0)
    inside = np.abs(fy) < 0.999 * cap
    # F(alpha(F)) = F below the capacity, with the capacity as mu F_z (kappa = 1)
    back = T.brush_lateral_force(out[inside], cap[inside], 1.0, c[inside])
    np.testing.assert_allclose(back, fy[inside], rtol=1e-9, atol=1e-6)
