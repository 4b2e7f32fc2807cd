"""Stability envelope S_c (seed 000 §4-5): hand-checked points, the literal set formula on
random points, the FWS region, polygon vertices, instability zones, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fourws_gym.params import VehicleParams
from fourws_gym.physics import envelope as E

GRAVITY = 9.81


def literal_lines(r, vx, df, dr, afs, ars, a, b):  # type: ignore[no-untyped-def]
    """L3-L6 of seed 000 §4, written out here."""
    return (
        afs - a * r / vx + df,  # L3
        -afs - a * r / vx + df,  # L4
        -ars + b * r / vx + dr,  # L5
        ars + b * r / vx + dr,  # L6
    )


def literal_sc(beta, r, vx, df, dr, mu, afs, ars, a, b):  # type: ignore[no-untyped-def]
    """S_c = {-r_max <= r <= r_max, max(L4, L5) <= beta <= min(L3, L6)}, r_max = mu g / v_x."""
    l3, l4, l5, l6 = literal_lines(r, vx, df, dr, afs, ars, a, b)
    rmax = mu * GRAVITY / vx
    return (np.abs(r) <= rmax) & (np.maximum(l4, l5) <= beta) & (beta <= np.minimum(l3, l6))


def literal_fws(beta, r, vx, mu, ars, b):  # type: ignore[no-untyped-def]
    """FWS region: |r| <= r_max, L8 <= beta <= L7 (rear lines with delta_r = 0)."""
    l7 = ars + b * r / vx
    l8 = -ars + b * r / vx
    return (np.abs(r) <= mu * GRAVITY / vx) & (l8 <= beta) & (beta <= l7)


@pytest.fixture
def case(sedan: VehicleParams) -> dict[str, float]:
    """The sedan at 20 m/s, mu = 1, front steer 0.02 rad, static loads, no F_x."""
    a, b = sedan.cg_to_front_axle, sedan.cg_to_rear_axle
    afs, ars = E.saturation_angles(
        sedan.static_load_front,
        sedan.static_load_rear,
        1.0,
        sedan.tire.cornering_stiffness_front,
        sedan.tire.cornering_stiffness_rear,
    )
    return {
        "vx": 20.0,
        "df": 0.02,
        "dr": 0.0,
        "mu": 1.0,
        "afs": float(afs),
        "ars": float(ars),
        "a": a,
        "b": b,
    }


def margin(
    beta: float | np.ndarray, r: float | np.ndarray, c: dict[str, float], mode: str = "4ws"
) -> np.ndarray:
    return E.envelope_margin(
        beta, r, c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"], mode=mode
    )


def test_saturation_angles_formula(sedan: VehicleParams) -> None:
    """alpha_sat = arctan(3 mu F_z kappa / C) per axle, kappa from the axle F_x."""
    fzf, fzr, cf, cr = 8000.0, 7000.0, 1.4e5, 1.2e5
    for mu, fxf, fxr in ((1.0, 0.0, 0.0), (0.5, 1500.0, -2500.0)):
        afs, ars = E.saturation_angles(fzf, fzr, mu, cf, cr, fxf, fxr)
        kf = math.sqrt(1 - (fxf / (mu * fzf)) ** 2)
        kr = math.sqrt(1 - (fxr / (mu * fzr)) ** 2)
        assert float(afs) == pytest.approx(math.atan(3 * mu * fzf * kf / cf), rel=1e-13)
        assert float(ars) == pytest.approx(math.atan(3 * mu * fzr * kr / cr), rel=1e-13)


def test_hand_checked_points(case: dict[str, float]) -> None:
    c = case
    rmax = c["mu"] * GRAVITY / c["vx"]
    # origin inside, with margin = 1 - max(|df|/afs, 0, 0)
    m0 = float(margin(0.0, 0.0, c))
    assert m0 == pytest.approx(1.0 - c["df"] / c["afs"], rel=1e-12)
    assert m0 > 0.5
    # yaw-rate bound: beta = 0 at r = 1.01 r_max is within all four beta lines, but outside
    r_out = 1.01 * rmax
    l3, l4, l5, l6 = literal_lines(
        r_out, c["vx"], c["df"], c["dr"], c["afs"], c["ars"], c["a"], c["b"]
    )
    assert max(l4, l5) < 0.0 < min(l3, l6)
    assert not E.in_envelope(
        0.0, r_out, c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"]
    )
    assert not E.in_envelope(
        0.0, -r_out, c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"]
    )
    assert float(margin(0.0, r_out, c)) == pytest.approx(-0.01, rel=1e-9)
    assert float(margin(0.0, 0.99 * rmax, c)) > 0.0
    # a large sideslip at zero yaw rate is out
    assert float(margin(math.radians(15.0), 0.0, c)) < 0.0
    assert float(margin(-math.radians(15.0), 0.0, c)) < 0.0


@pytest.mark.parametrize("line", ["L3", "L4", "L5", "L6"])
def test_each_line_binds_somewhere(case: dict[str, float], line: str) -> None:
    """For each of L3-L6 there is a yaw rate where it alone is the active beta bound: just
    inside it the state is in S_c, just across it out, and the margin crosses zero there."""
    c = case
    rmax = c["mu"] * GRAVITY / c["vx"]
    rs = np.linspace(-0.98 * rmax, 0.98 * rmax, 981)
    l3, l4, l5, l6 = literal_lines(
        rs, c["vx"], c["df"], c["dr"], c["afs"], c["ars"], c["a"], c["b"]
    )
    lines = {"L3": l3, "L4": l4, "L5": l5, "L6": l6}
    upper = line in ("L3", "L6")
    other = {"L3": l6, "L6": l3, "L4": l5, "L5": l4}[line]
    here = lines[line]
    # the line binds where it is the tighter one of its pair, with room to spare
    binding = (here < other - 1e-3) if upper else (here > other + 1e-3)
    binding &= np.minimum(l3, l6) - np.maximum(l4, l5) > 1e-2  # region not pinched
    assert binding.any(), f"{line} never binds"
    i = int(np.flatnonzero(binding)[len(np.flatnonzero(binding)) // 2])
    r, beta_line = rs[i], here[i]
    eps = 1e-6
    inside = beta_line - eps if upper else beta_line + eps
    outside = beta_line + eps if upper else beta_line - eps
    args = (r, c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"])
    assert E.in_envelope(inside, *args)
    assert not E.in_envelope(outside, *args)
    assert abs(float(E.envelope_margin(beta_line, *args))) < 1e-9
    # the other lines are far: only this line's utilization is at 1
    lines_now = E.envelope_lines(r, c["vx"], c["df"], c["dr"], c["afs"], c["ars"], c["a"], c["b"])
    assert float(lines_now[line]) == pytest.approx(beta_line, rel=1e-12, abs=1e-15)


def random_cases(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    vx = rng.uniform(3.0, 50.0, n)
    mu = rng.uniform(0.1, 1.3, n)
    rmax = mu * GRAVITY / vx
    afs = rng.uniform(0.02, 0.3, n)
    ars = rng.uniform(0.02, 0.3, n)
    return {
        "beta": rng.uniform(-0.4, 0.4, n),
        "r": rng.uniform(-1.5, 1.5, n) * rmax,
        "vx": vx,
        "df": rng.uniform(-0.2, 0.2, n),
        "dr": rng.uniform(-0.08, 0.08, n),
        "mu": mu,
        "afs": afs,
        "ars": ars,
        "a": 1.3,
        "b": 1.5,
    }


def test_membership_equals_literal_set(rng: np.random.Generator) -> None:
    """in_envelope == the set formula of seed 000 on 20000 random points (and parameters),
    and the margin's sign agrees."""
    c = random_cases(rng, 20000)
    got = E.in_envelope(**c)
    expect = literal_sc(**c)
    np.testing.assert_array_equal(got, expect)
    assert 0.1 < expect.mean() < 0.9  # both outcomes well represented
    m = E.envelope_margin(**c)
    assert np.all((m >= 0) == expect)
    assert np.all(m <= 1.0)


def test_margin_is_normalized_utilization(rng: np.random.Generator) -> None:
    """margin = 1 - max(|alpha_f|/alpha_f,sat, |alpha_r|/alpha_r,sat, |r|/r_max)."""
    c = random_cases(rng, 2000)
    af = c["beta"] + c["a"] * c["r"] / c["vx"] - c["df"]
    ar = c["beta"] - c["b"] * c["r"] / c["vx"] - c["dr"]
    rmax = c["mu"] * GRAVITY / c["vx"]
    expect = 1 - np.maximum.reduce(
        [np.abs(af) / c["afs"], np.abs(ar) / c["ars"], np.abs(c["r"]) / rmax]
    )
    np.testing.assert_allclose(E.envelope_margin(**c), expect, rtol=1e-12, atol=1e-12)


def test_fws_region_uses_l7_l8(rng: np.random.Generator) -> None:
    """mode="fws": |r| <= r_max and L8 <= beta <= L7, independent of both steer angles."""
    c = random_cases(rng, 20000)
    got = E.in_envelope(**c, mode="fws")
    np.testing.assert_array_equal(
        got, literal_fws(c["beta"], c["r"], c["vx"], c["mu"], c["ars"], c["b"])
    )
    other = c | {"df": -c["df"] + 0.1, "dr": 0.5 * rng.standard_normal(20000)}
    np.testing.assert_array_equal(
        E.envelope_margin(**other, mode="fws"), E.envelope_margin(**c, mode="fws")
    )
    lines = E.envelope_lines(c["r"], c["vx"], c["df"], c["dr"], c["afs"], c["ars"], c["a"], c["b"])
    np.testing.assert_allclose(lines["L7"], lines["L6"] - c["dr"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(lines["L8"], lines["L5"] - c["dr"], rtol=1e-12, atol=1e-15)
    # S_c with delta_r = 0 is a subset of the FWS region (it adds the front lines)
    c0 = c | {"dr": 0.0}
    assert np.all(~E.in_envelope(**c0) | E.in_envelope(**c0, mode="fws"))
    with pytest.raises(ValueError, match="mode"):
        E.envelope_margin(**c, mode="rws")


def polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("mode", ["4ws", "fws"])
@pytest.mark.parametrize("seed", range(6))
def test_polygon_vertices(mode: str, seed: int) -> None:
    """Vertices satisfy every constraint, lie on the boundary, run counter-clockwise, the
    polygon is convex, and its area equals the Monte-Carlo area of the membership test."""
    rng = np.random.default_rng(100 + seed)
    c = {
        k: (float(v[0]) if isinstance(v, np.ndarray) else v)
        for k, v in random_cases(rng, 1).items()
    }
    c["vx"] = float(rng.uniform(8.0, 40.0))
    del c["beta"], c["r"]
    poly = E.envelope_polygon(
        c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"], mode=mode
    )
    if poly.shape[0] == 0:
        pytest.skip("empty region for this draw")  # the empty case has its own test
    assert poly.shape[1] == 2 and poly.shape[0] >= 3
    beta, r = poly[:, 0], poly[:, 1]
    args = (c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"])
    m = E.envelope_margin(beta, r, *args, mode=mode)
    np.testing.assert_allclose(m, 0.0, atol=1e-9)  # on the boundary (margin 0), none outside
    rmax = c["mu"] * GRAVITY / c["vx"]
    assert np.all(np.abs(r) <= rmax * (1 + 1e-12))
    l3, l4, l5, l6 = literal_lines(
        r, c["vx"], c["df"], c["dr"] if mode == "4ws" else 0.0, c["afs"], c["ars"], c["a"], c["b"]
    )
    tol = 1e-12
    assert np.all(beta <= l6 + tol) and np.all(beta >= l5 - tol)
    if mode == "4ws":
        assert np.all(beta <= l3 + tol) and np.all(beta >= l4 - tol)
    area = polygon_area(poly)
    assert area > 0  # counter-clockwise
    edges = np.roll(poly, -1, axis=0) - poly
    cross = (
        edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
        - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    )
    assert np.all(cross >= -1e-12 * np.abs(cross).max())  # convex
    # Monte-Carlo area over the bounding box (40000 points: ~1 % standard error)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    pts = rng.uniform(lo, hi, size=(40000, 2))
    frac = E.in_envelope(pts[:, 0], pts[:, 1], *args, mode=mode).mean()
    box = float(np.prod(hi - lo))
    assert frac * box == pytest.approx(area, rel=0.05)


def test_polygon_empty_and_seed_rectangle() -> None:
    """No overlap of the front and rear bands -> empty (0, 2). With df = dr = 0 and a = b the
    4WS polygon is symmetric about the origin."""
    empty = E.envelope_polygon(20.0, 0.6, 0.0, 1.0, 0.05, 0.05, 1.3, 1.5)
    assert empty.shape == (0, 2)
    poly = E.envelope_polygon(20.0, 0.0, 0.0, 1.0, 0.1, 0.1, 1.4, 1.4)
    assert poly.shape[0] >= 4
    mirrored = -poly
    # every mirrored vertex is a vertex
    for v in mirrored:
        assert np.min(np.hypot(*(poly - v).T)) < 1e-12


# --------------------------------------------------------------------------------------
# instability zones (envelope.py: the parts of the rear-only region that the front lines
# exclude: upper right L3 < beta <= L6 (r <= r_max), lower left L5 <= beta < L4 (r >= -r_max))


def literal_zone(beta, r, vx, df, dr, mu, afs, ars, a, b):  # type: ignore[no-untyped-def]
    l3, l4, l5, l6 = literal_lines(r, vx, df, dr, afs, ars, a, b)
    rmax = mu * GRAVITY / vx
    rear = (l5 <= beta) & (beta <= l6) & (np.abs(r) <= rmax)
    return np.where(rear & (beta > l3), 1, np.where(rear & (beta < l4), -1, 0))


def test_instability_zone_hand_points(case: dict[str, float]) -> None:
    c = case
    rmax = c["mu"] * GRAVITY / c["vx"]
    args = (c["vx"], c["df"], c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"])
    # upper right: high yaw rate, between L3 (front saturated) and L6
    r = 0.95 * rmax
    l3, _l4, l5, l6 = literal_lines(
        r, c["vx"], c["df"], c["dr"], c["afs"], c["ars"], c["a"], c["b"]
    )
    assert l3 < l6 and l5 < l3
    beta = 0.5 * (l3 + l6)
    assert int(E.instability_zone(beta, r, *args)) == 1
    assert not E.in_envelope(beta, r, *args)
    assert E.in_envelope(beta, r, *args, mode="fws")  # FWS would call it stable
    # lower left: the mirror image (negated steer)
    margs = (c["vx"], -c["df"], -c["dr"], c["mu"], c["afs"], c["ars"], c["a"], c["b"])
    assert int(E.instability_zone(-beta, -r, *margs)) == -1
    # origin, and a point beyond the rear line, are in no zone
    assert int(E.instability_zone(0.0, 0.0, *args)) == 0
    assert int(E.instability_zone(l6 + 0.01, r, *args)) == 0


def test_instability_zone_random(rng: np.random.Generator) -> None:
    """Within |r| <= r_max the zones equal rear-only-region minus S_c split by the violated
    front line; a zone point is never in S_c; zones are mirror images of each other."""
    c = random_cases(rng, 20000)
    z = E.instability_zone(**c)
    rmax = c["mu"] * GRAVITY / c["vx"]
    inside_r = np.abs(c["r"]) <= rmax
    np.testing.assert_array_equal(z[inside_r], literal_zone(**c)[inside_r])
    assert (z == 1).sum() > 100 and (z == -1).sum() > 100
    assert not np.any(E.in_envelope(**c)[z != 0])
    mirrored = c | {"beta": -c["beta"], "r": -c["r"], "df": -c["df"], "dr": -c["dr"]}
    np.testing.assert_array_equal(E.instability_zone(**mirrored), -z)


def test_instability_zones_lie_within_yaw_bounds(rng: np.random.Generator) -> None:
    """envelope.py: the zones are "the parts of the rear-only region that the front lines
    exclude", so a zone point satisfies |r| <= r_max (L1/L2) as well as L5 <= beta <= L6.

    Minimal case: v_x = 20, mu = 1 (r_max = 0.49), df = -0.2, afs = ars = 0.1: at r = -0.6,
    beta = 0 (L3 = -0.061 < 0 <= L6 = 0.055) lies below L2 but is reported as zone +1.
    """
    assert int(E.instability_zone(0.0, -0.6, 20.0, -0.2, 0.0, 1.0, 0.1, 0.1, 1.3, 1.5)) == 0
    c = random_cases(rng, 20000)
    z = E.instability_zone(**c)
    rmax = np.broadcast_to(c["mu"] * GRAVITY / c["vx"], z.shape)
    assert np.all(np.abs(np.broadcast_to(c["r"], z.shape)[z != 0]) <= rmax[z != 0])


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("name", ["beta", "r", "vx", "df", "dr", "mu", "afs", "ars"])
def test_margin_rejects_non_finite(case: dict[str, float], name: str) -> None:
    args = {"beta": 0.0, "r": 0.0} | case | {name: math.nan}
    with pytest.raises(ValueError, match=rf"\b{name}\b.*(NaN|inf)"):
        E.envelope_margin(**args)


@pytest.mark.parametrize("name", ["vx", "df", "dr", "mu", "afs", "ars"])
def test_polygon_rejects_non_finite(case: dict[str, float], name: str) -> None:
    args = case | {name: math.inf}
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        E.envelope_polygon(**args)


def test_envelope_rejects_nonpositive_speed_and_friction(case: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=r"\bvx\b"):
        E.envelope_margin(0.0, 0.0, **(case | {"vx": 0.0}))
    with pytest.raises(ValueError, match=r"\bvx\b"):
        E.envelope_polygon(**(case | {"vx": -1.0}))
    with pytest.raises(ValueError, match=r"\bmu\b"):
        E.saturation_angles(8000.0, 7000.0, 0.0, 1e5, 1e5)
    with pytest.raises(ValueError, match=r"\bfzf\b"):
        E.saturation_angles(math.nan, 7000.0, 1.0, 1e5, 1e5)


# --------------------------------------------------------------------------------------
# the yaw moment's per-wheel longitudinal forces shrink the saturation angles


def test_yaw_moment_per_wheel_forces_shrink_the_axle_capacity() -> None:
    """4WDEV (two-track): at full yaw moment the left/right drive-force difference reduces
    each axle's lateral capacity sum(mu F_z kappa) and so alpha_sat; the plant's capacity from
    its actual wheel forces equals the ECU's formula (common.axle_capacities_row) fed with the
    same axle forces, lateral acceleration v_x r and yaw moment (with brush tires, which
    deliver each wheel's demanded F_x exactly; UniTire's combined slip delivers a little
    less, so there the ECU's capacity is up to a few % conservative)."""
    import fourws_gym as fw
    from fourws_gym.physics import layout as L
    from fourws_gym.physics import vehicle as V
    from fourws_gym.physics.common import alpha_sat_capacity, axle_capacities_row

    veh = fw.load_vehicle("4wdev").with_changes(tire={"model": "brush"})
    p = veh.to_array()
    n = 40
    rng = np.random.default_rng(3)
    vx = rng.uniform(12.0, 30.0, n)
    r = rng.uniform(-4.0, 4.0, n) / vx  # |v_x r| <= 4 m/s^2: no wheel is lifted to its floor
    state = np.column_stack([vx, rng.uniform(-0.02, 0.02, n) * vx, r, np.zeros((n, 3))])
    sats = {}
    for mz in (0.0, veh.actuators.yaw_moment_max):
        act = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, mz)])
        _, out = V.derivatives(state, {"delta_f": 0.01, "mu": 0.8}, veh, act)
        for i in range(n):
            ecu = axle_capacities_row(p, out[i, L.O_FZF], out[i, L.O_FZR], out[i, L.O_FXF], out[i, L.O_FXR],
                                      vx[i] * r[i], mz, math.cos(0.01), 1.0, 0.8)
            np.testing.assert_allclose(ecu, (out[i, L.O_CAPF], out[i, L.O_CAPR]), rtol=1e-9)
        sats[mz] = alpha_sat_capacity.py_func(out[:, L.O_CAPF], veh.tire.cornering_stiffness_front)
    shrink = 1.0 - sats[veh.actuators.yaw_moment_max] / sats[0.0]
    assert np.all(shrink > 0.0) and np.median(shrink) > 0.01
