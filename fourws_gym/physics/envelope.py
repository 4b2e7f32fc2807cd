"""Phase-plane stability envelope S_c in (beta, r) (seed 000 §4).

Lines (beta as a function of r)::

    L1, L2:  r = +-r_max,  r_max = mu g / v_x
    L3: beta =  alpha_f,sat - a r / v_x + delta_f     L4: beta = -alpha_f,sat - a r / v_x + delta_f
    L5: beta = -alpha_r,sat + b r / v_x + delta_r     L6: beta =  alpha_r,sat + b r / v_x + delta_r
    L7, L8: L6, L5 with delta_r = 0 (the FWS rear-only lines)

    S_c = { -r_max <= r <= r_max,  max(L4, L5) <= beta <= min(L3, L6) }

with alpha_sat = arctan(3 mu F_z kappa / C) per axle (brush model, axle loads and
longitudinal forces; for a two-track vehicle mu F_z kappa is the sum over the axle's
wheels, so the left/right force difference of an active yaw moment shrinks it). Since
beta <= L3 is alpha_f <= alpha_f,sat (and so on), S_c is exactly
{|alpha_f| <= alpha_f,sat, |alpha_r| <= alpha_r,sat, |r| <= r_max}, which gives a signed,
normalized margin::

    margin = 1 - max(|alpha_f| / alpha_f,sat, |alpha_r| / alpha_r,sat, |r| / r_max)

(> 0 inside, 0 on the boundary, -1 at twice a saturation limit). The FWS region uses the rear
lines with delta_r = 0 and the yaw bounds. The two triangular instability zones of seed 000
§5 are the parts of the rear-only region that the front lines exclude: upper right
L3 < beta <= L6 (front saturated to the right), lower left L5 <= beta < L4, both within the
yaw bounds |r| <= r_max. Seed 000 writes them as "beta > L6 and beta > L3"; taken literally that
set is not a triangle and lies outside the rear lines as well, so we implement the triangles
its figure and text describe ("regions defined as unstable due to front-wheel saturation").
"""

from __future__ import annotations

import math

import numpy as np

from fourws_gym.physics._jit import jit
from fourws_gym.physics.common import GRAVITY, alpha_sat_array, alpha_sat_capacity

__all__ = [
    "envelope_lines",
    "envelope_margin",
    "envelope_polygon",
    "in_envelope",
    "instability_zone",
    "saturation_angles",
]

@jit(inline="always")
def envelope_row(
    beta: float,
    r: float,
    vx: float,
    df: float,
    dr: float,
    mu: float,
    capf: float,
    capr: float,
    cf: float,
    cr: float,
    a: float,
    b: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Envelope quantities of one state, with the axles' lateral capacities ``capf``,
    ``capr`` [N] (mu F_z kappa summed over each axle's wheels,
    :func:`~fourws_gym.physics.common.axle_capacities_row`): alpha_sat = arctan(3 cap / C).

    :return: (u_f, u_r, u_yaw, margin_4ws, margin_fws, alpha_f,sat, alpha_r,sat, r_max) where
        u_f = alpha_f / alpha_f,sat, u_r = alpha_r / alpha_r,sat, u_yaw = r / r_max (signed
        utilizations, |u| <= 1 inside)
    """
    afs = alpha_sat_capacity(capf, cf)
    ars = alpha_sat_capacity(capr, cr)
    rmax = mu * GRAVITY / vx
    af = beta + a * r / vx - df
    ar = beta - b * r / vx - dr
    ar_fws = beta - b * r / vx
    uf = af / afs
    ur = ar / ars
    uy = r / rmax
    m4 = 1.0 - max(abs(uf), max(abs(ur), abs(uy)))
    mfws = 1.0 - max(abs(ar_fws / ars), abs(uy))
    return uf, ur, uy, m4, mfws, afs, ars, rmax


# --------------------------------------------------------------------------------------
# numpy API


def _arr(name: str, v: object) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf: {a!r}")
    return a


def saturation_angles(
    fzf: object, fzr: object, mu: object, cf: object, cr: object, fxf: object = 0.0, fxr: object = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(alpha_f,sat, alpha_r,sat) [rad] from axle loads [N], friction, stiffness [N/rad] and
    axle longitudinal forces [N]."""
    fzf_, fzr_, mu_, cf_, cr_, fxf_, fxr_ = (
        _arr(n, v)
        for n, v in (
            ("fzf", fzf), ("fzr", fzr), ("mu", mu), ("cf", cf), ("cr", cr), ("fxf", fxf), ("fxr", fxr)
        )
    )
    if np.any(mu_ <= 0):
        raise ValueError(f"mu must be > 0, got {mu_!r}")

    return alpha_sat_array(fzf_, fxf_, mu_, cf_), alpha_sat_array(fzr_, fxr_, mu_, cr_)


def envelope_lines(
    r: object, vx: object, df: object, dr: object, afs: object, ars: object, a: float, b: float
) -> dict[str, np.ndarray]:
    """beta of the lines L3-L8 at yaw rate ``r`` [rad/s] (and r_max needs mu: see
    :func:`envelope_margin`).

    :param r: yaw rate [rad/s]
    :param vx: speed [m/s]
    :param df: front road-wheel angle [rad]
    :param dr: rear road-wheel angle [rad]
    :param afs: front saturation slip angle [rad]
    :param ars: rear saturation slip angle [rad]
    :param a: CoG to front axle [m]
    :param b: CoG to rear axle [m]
    """
    r_, vx_, df_, dr_, afs_, ars_ = (
        _arr(n, v) for n, v in (("r", r), ("vx", vx), ("df", df), ("dr", dr), ("afs", afs), ("ars", ars))
    )
    return {
        "L3": afs_ - a * r_ / vx_ + df_,
        "L4": -afs_ - a * r_ / vx_ + df_,
        "L5": -ars_ + b * r_ / vx_ + dr_,
        "L6": ars_ + b * r_ / vx_ + dr_,
        "L7": ars_ + b * r_ / vx_,
        "L8": -ars_ + b * r_ / vx_,
    }


def envelope_margin(
    beta: object,
    r: object,
    vx: object,
    df: object,
    dr: object,
    mu: object,
    afs: object,
    ars: object,
    a: float,
    b: float,
    mode: str = "4ws",
) -> np.ndarray:
    """Signed normalized margin, > 0 inside S_c (``mode="4ws"``) or the FWS region
    (``mode="fws"``: L7/L8 and L1/L2).

    :param beta: sideslip [rad]
    :param r: yaw rate [rad/s]
    :param vx: speed [m/s], > 0
    :param df: front road-wheel angle [rad]
    :param dr: rear road-wheel angle [rad] (ignored for ``"fws"``)
    :param mu: friction coefficient [-]
    :param afs: front saturation slip angle [rad]
    :param ars: rear saturation slip angle [rad]
    :param a: CoG to front axle [m]
    :param b: CoG to rear axle [m]
    :param mode: ``"4ws"`` or ``"fws"``
    """
    if mode not in ("4ws", "fws"):
        raise ValueError(f"mode={mode!r} is not one of ['4ws', 'fws']")
    beta_, r_, vx_, df_, dr_, mu_, afs_, ars_ = (
        _arr(n, v)
        for n, v in (
            ("beta", beta), ("r", r), ("vx", vx), ("df", df), ("dr", dr), ("mu", mu),
            ("afs", afs), ("ars", ars),
        )
    )
    if np.any(vx_ <= 0):
        raise ValueError(f"vx must be > 0 m/s, got {vx_!r}")
    rmax = mu_ * GRAVITY / vx_
    uy = np.abs(r_) / rmax
    if mode == "fws":
        ur = np.abs(beta_ - b * r_ / vx_) / ars_
        return 1.0 - np.maximum(ur, uy)
    uf = np.abs(beta_ + a * r_ / vx_ - df_) / afs_
    ur = np.abs(beta_ - b * r_ / vx_ - dr_) / ars_
    return 1.0 - np.maximum(np.maximum(uf, ur), uy)


def in_envelope(*args: object, **kwargs: object) -> np.ndarray:
    """Membership (margin >= 0), same arguments as :func:`envelope_margin`."""
    return envelope_margin(*args, **kwargs) >= 0.0  # type: ignore[arg-type]


def instability_zone(
    beta: object, r: object, vx: object, df: object, dr: object, mu: object,
    afs: object, ars: object, a: float, b: float,
) -> np.ndarray:
    """+1 in the upper-right triangle (L3 < beta <= L6), -1 in the lower-left triangle
    (L5 <= beta < L4), both within |r| <= r_max; 0 elsewhere. Arguments as
    :func:`envelope_margin`."""
    beta_, r_, mu_, vx_ = _arr("beta", beta), _arr("r", r), _arr("mu", mu), _arr("vx", vx)
    lines = envelope_lines(r_, vx_, df, dr, afs, ars, a, b)
    rmax = mu_ * GRAVITY / vx_
    band = np.abs(r_) <= rmax
    upper = (beta_ > lines["L3"]) & (beta_ <= lines["L6"]) & band & (beta_ >= lines["L5"])
    lower = (beta_ < lines["L4"]) & (beta_ >= lines["L5"]) & band & (beta_ <= lines["L6"])
    return np.where(upper, 1, np.where(lower, -1, 0))


def _clip_halfplane(poly: list[tuple[float, float]], c0: float, cb: float, cr: float) -> list[tuple[float, float]]:
    """Keep the part of ``poly`` where c0 + cb beta + cr r >= 0 (Sutherland-Hodgman)."""
    out: list[tuple[float, float]] = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        fp = c0 + cb * p[0] + cr * p[1]
        fq = c0 + cb * q[0] + cr * q[1]
        if fp >= 0:
            out.append(p)
        if (fp >= 0) != (fq >= 0):
            t = fp / (fp - fq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def envelope_polygon(
    vx: float, df: float, dr: float, mu: float, afs: float, ars: float, a: float, b: float,
    mode: str = "4ws",
) -> np.ndarray:
    """Vertices (K, 2) of the envelope polygon, columns (beta [rad], r [rad/s]), counter-
    clockwise; empty (0, 2) when the region is empty. ``mode`` as :func:`envelope_margin`."""
    for name, v in (("vx", vx), ("df", df), ("dr", dr), ("mu", mu), ("afs", afs), ("ars", ars)):
        if not math.isfinite(v):
            raise ValueError(f"{name}={v!r} must be finite")
    if vx <= 0:
        raise ValueError(f"vx={vx!r} must be > 0 m/s")
    rmax = mu * GRAVITY / vx
    big = 10.0
    poly = [(-big, -rmax), (big, -rmax), (big, rmax), (-big, rmax)]
    # beta <= ars + b r / vx + dr  ->  (ars + dr) - beta + (b/vx) r >= 0
    dr_eff = dr if mode == "4ws" else 0.0
    planes = [(ars + dr_eff, -1.0, b / vx), (ars - dr_eff, 1.0, -b / vx)]
    if mode == "4ws":
        planes += [(afs + df, -1.0, -a / vx), (afs - df, 1.0, a / vx)]
    elif mode != "fws":
        raise ValueError(f"mode={mode!r} is not one of ['4ws', 'fws']")
    for c0, cb, cr in planes:
        poly = _clip_halfplane(poly, c0, cb, cr)
        if not poly:
            return np.zeros((0, 2))
    return np.array(poly)
