"""Tire force models: linear, brush (Fiala) with friction reduction, UniTire combined slip.

Sign convention (DESIGN.md): slip angle alpha as in seed 000 (alpha_f = beta + a r / v_x -
delta_f), positive cornering stiffness C, lateral force F_y = -C alpha in the linear range.
UniTire's longitudinal slip follows seed 001 eq. 1, S_x = (V_x - omega R) / (omega R):
positive when braking, where the longitudinal force is negative (x forward).

The ``_scalar`` functions are numba-compiled and used inside the vehicle kernels; the public
functions broadcast numpy arrays over them (one code path for one tire or millions).

Brush model (Fiala, pure lateral slip with available friction D = mu F_z kappa)::

    z = tan(alpha),  z_sat = 3 D / C,  alpha_sat = arctan(3 mu F_z kappa / C)
    F_y = -C z + C^2 |z| z / (3 D) - C^3 z^3 / (27 D^2)      for |z| < z_sat
    F_y = -D sign(alpha)                                       beyond
    kappa = sqrt(1 - (F_x / (mu F_z))^2)                       (seed 000 §3)

At alpha_sat the force equals -D with zero slope: continuous, constant beyond.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fourws_gym.physics._jit import jit

# |F_x| / (mu F_z) is capped at KAPPA_MIN_RATIO: the tire cannot transmit more longitudinal
# force than friction allows, and kappa stays >= sqrt(1 - 0.995^2) ~= 0.0999.
from fourws_gym.physics.common import KAPPA_MIN_RATIO
from fourws_gym.physics.common import friction_reduction as _kappa

__all__ = [
    "KAPPA_MIN_RATIO",
    "brush_lateral_force",
    "brush_lateral_force_derivative",
    "brush_saturation_angle",
    "brush_slip_for_force",
    "brush_slip_for_force_scalar",
    "friction_reduction",
    "linear_lateral_force",
    "unitire_forces",
    "unitire_slip_for_force",
]

# below this available friction force [N] a tire transmits nothing (avoids 0/0 and underflow)
_TINY_FORCE = 1.0e-9
_HALF_PI = 0.5 * math.pi
_ALPHA_TAN_MAX = _HALF_PI - 1.0e-3  # tan = 1000: deep in saturation for any stiffness


@jit(inline="always")
def friction_reduction_scalar(fx: float, fz: float, mu: float) -> float:
    """kappa = sqrt(1 - (F_x/(mu F_z))^2) with |F_x| capped at 0.995 mu F_z (0 without load):
    :func:`fourws_gym.physics.common.friction_reduction`."""
    if mu * fz <= 0.0:
        return 0.0
    return _kappa(fx, fz, mu)


@jit(inline="always")
def brush_fy_scalar(alpha: float, fz: float, mu: float, c: float, kappa: float) -> float:
    """Brush (Fiala) lateral force [N] for available friction mu F_z kappa; a tire sliding
    past |alpha| = 90 deg keeps its saturated force against the slip (no sign change)."""
    d = mu * fz * kappa
    if d <= _TINY_FORCE:
        return 0.0
    if abs(alpha) >= _HALF_PI:
        return -d if alpha > 0.0 else d
    z = math.tan(alpha)
    zs = 3.0 * d / c
    if z >= zs:
        return -d
    if z <= -zs:
        return d
    az = abs(z)
    return -c * z + c * c * az * z / (3.0 * d) - c * c * c * z * z * z / (27.0 * d * d)


@jit(inline="always")
def brush_dfy_scalar(alpha: float, fz: float, mu: float, c: float, kappa: float) -> float:
    """d F_y / d alpha of the brush model [N/rad] (-C at zero slip, 0 when sliding)."""
    d = mu * fz * kappa
    if d <= _TINY_FORCE or abs(alpha) >= _HALF_PI:
        return 0.0
    z = math.tan(alpha)
    zs = 3.0 * d / c
    az = abs(z)
    if az >= zs:
        return 0.0
    dfdz = -c + 2.0 * c * c * az / (3.0 * d) - c * c * c * z * z / (9.0 * d * d)
    return dfdz * (1.0 + z * z)


@jit(inline="always")
def brush_fy_dfy_scalar(
    alpha: float, fz: float, mu: float, c: float, kappa: float
) -> tuple[float, float]:
    """(F_y, dF_y/dalpha) of the brush model in one evaluation (the EKF needs both)."""
    d = mu * fz * kappa
    if d <= _TINY_FORCE:
        return 0.0, 0.0
    if abs(alpha) >= _HALF_PI:
        return (-d if alpha > 0.0 else d), 0.0
    z = math.tan(alpha)
    zs = 3.0 * d / c
    if z >= zs:
        return -d, 0.0
    if z <= -zs:
        return d, 0.0
    az = abs(z)
    q = c / (3.0 * d)
    # F = -c z (1 - q|z| + q^2 z^2 / 3), dF/dz = -c (1 - 2 q |z| + q^2 z^2)
    fy = -c * z * (1.0 - q * az + q * q * z * z / 3.0)
    dfdz = -c * (1.0 - 2.0 * q * az + q * q * z * z)
    return fy, dfdz * (1.0 + z * z)


@jit(inline="always")
def brush_alpha_sat_scalar(fz: float, mu: float, c: float, kappa: float) -> float:
    """alpha_sat = arctan(3 mu F_z kappa / C) [rad]."""
    return math.atan(3.0 * mu * fz * kappa / c)


@jit(inline="always")
def _unitire_fbar_over_phi(phi: float, e: float) -> float:
    """F(phi)/phi with F = 1 - exp(-phi - E phi^2 - (E^2 + 1/12) phi^3); -> 1 as phi -> 0."""
    if phi < 1.0e-12:
        return 1.0
    u = phi + e * phi * phi + (e * e + 1.0 / 12.0) * phi * phi * phi
    return -math.expm1(-u) / phi


@jit(inline="always")
def unitire_scalar(
    sx: float, alpha: float, fz: float, mu: float, kx: float, ky: float, e: float
) -> tuple[float, float]:
    """UniTire combined-slip forces (F_x, F_y) [N], seed 001 eqs. 1-6."""
    fmax = mu * fz
    if fmax <= _TINY_FORCE:
        return 0.0, 0.0
    # |alpha| is kept below 90 deg for tan: past it the tire slides fully saturated, the
    # force keeps opposing the slip instead of changing sign with tan
    ac = min(max(alpha, -_ALPHA_TAN_MAX), _ALPHA_TAN_MAX)
    sy = (1.0 + sx) * math.tan(ac)
    phix = kx * sx / fmax
    phiy = ky * sy / fmax
    phi = math.sqrt(phix * phix + phiy * phiy)
    ratio = _unitire_fbar_over_phi(phi, e)
    return -fmax * ratio * phix, -fmax * ratio * phiy


@jit(inline="always")
def unitire_slip_scalar(fx: float, fz: float, mu: float, kx: float, e: float) -> float:
    """Longitudinal slip S_x giving the pure-slip force ``fx`` (|fx| capped at 0.995 mu F_z).

    Inverts F_x = -mu F_z F(phi_x) at alpha = 0: solve phi + E phi^2 + (E^2+1/12) phi^3 =
    -ln(1 - |F_x|/(mu F_z)) for phi >= 0 by Newton's method (the left side is strictly
    increasing for every E), then S_x = -sign(F_x) phi mu F_z / k_x.
    """
    fmax = mu * fz
    if fmax <= _TINY_FORCE or fx == 0.0:
        return 0.0
    q = abs(fx) / fmax
    if q > KAPPA_MIN_RATIO:
        q = KAPPA_MIN_RATIO
    target = -math.log1p(-q)
    c3 = e * e + 1.0 / 12.0
    # start from the cubic-only root (an upper bound when E >= 0) or the linear one
    phi = min(target, (target / c3) ** (1.0 / 3.0))
    for _ in range(30):
        g = phi + e * phi * phi + c3 * phi * phi * phi - target
        dg = 1.0 + 2.0 * e * phi + 3.0 * c3 * phi * phi
        step = g / dg
        phi -= step
        if phi < 0.0:
            phi = 0.0
        if abs(step) < 1.0e-13 * (1.0 + phi):
            break
    s = phi * fmax / kx
    return -s if fx > 0.0 else s


@jit(inline="always")
def brush_slip_for_force_scalar(fy: float, capacity: float, c: float) -> float:
    """The slip angle [rad] at which a brush tire (or axle) of lateral capacity ``capacity``
    = mu F_z kappa [N] and cornering stiffness ``c`` [N/rad] gives the lateral force ``fy``
    [N]: the scalar kernel of :func:`brush_slip_for_force` (the same operations in the same
    order), -sign(F_y) arctan(z_s (1 - (1 - min(|F_y| / D, 1))^(1/3))), z_s = 3 D / C,
    D = max(capacity, 1e-9)."""
    d = max(capacity, 1.0e-9)
    zs = 3.0 * d / c
    q = min(abs(fy) / d, 1.0)
    sign = 1.0 if fy > 0.0 else (-1.0 if fy < 0.0 else 0.0)
    return -sign * np.arctan(zs * (1.0 - np.cbrt(1.0 - q)))


# --------------------------------------------------------------------------------------
# numpy-facing wrappers (broadcasting)


@jit
def _brush_fy_arr(alpha, fz, mu, c, kappa, out):
    for i in range(out.size):
        out.flat[i] = brush_fy_scalar(alpha.flat[i], fz.flat[i], mu.flat[i], c.flat[i], kappa.flat[i])


@jit
def _brush_dfy_arr(alpha, fz, mu, c, kappa, out):
    for i in range(out.size):
        out.flat[i] = brush_dfy_scalar(alpha.flat[i], fz.flat[i], mu.flat[i], c.flat[i], kappa.flat[i])


@jit
def _unitire_arr(sx, alpha, fz, mu, kx, ky, e, outx, outy):
    for i in range(outx.size):
        fx, fy = unitire_scalar(
            sx.flat[i], alpha.flat[i], fz.flat[i], mu.flat[i], kx.flat[i], ky.flat[i], e.flat[i]
        )
        outx.flat[i] = fx
        outy.flat[i] = fy


@jit
def _brush_slip_arr(fy, capacity, c, out):
    for i in range(out.size):
        out.flat[i] = brush_slip_for_force_scalar(fy.flat[i], capacity.flat[i], c.flat[i])


@jit
def _unitire_slip_arr(fx, fz, mu, kx, e, out):
    for i in range(out.size):
        out.flat[i] = unitire_slip_scalar(fx.flat[i], fz.flat[i], mu.flat[i], kx.flat[i], e.flat[i])


def _prepare(names: tuple[str, ...], *arrays: object) -> list[np.ndarray]:
    """Validated, broadcast, contiguous (at least 1-d) float64 copies; see ``_shape``."""
    arrs = [np.asarray(a, dtype=np.float64) for a in arrays]
    for name, a in zip(names, arrs):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf: {a!r}")
    return [np.atleast_1d(np.array(a, dtype=np.float64, copy=True, order="C")) for a in np.broadcast_arrays(*arrs)]


def _shape(*arrays: Any) -> tuple[int, ...]:
    """The broadcast shape of the inputs (``()`` for scalars): results are reshaped to it."""
    return np.broadcast_shapes(*(np.shape(a) for a in arrays))


def _check_load(fz: np.ndarray, mu: np.ndarray, c: np.ndarray, c_name: str) -> None:
    if np.any(fz < 0.0):
        raise ValueError(f"Fz must be >= 0 N, got min {fz.min()!r}")
    if np.any(mu <= 0.0) or np.any(mu > 3.0):
        raise ValueError(f"mu must be in (0, 3], got {mu.min()!r}..{mu.max()!r}")
    if np.any(c <= 0.0):
        raise ValueError(f"{c_name} must be > 0, got min {c.min()!r}")


def linear_lateral_force(alpha: np.ndarray | float, c: np.ndarray | float) -> np.ndarray:
    """Linear tire, F_y = -C alpha [N].

    :param alpha: slip angle [rad]
    :param c: cornering stiffness [N/rad], positive
    """
    a, cc = _prepare(("alpha", "C"), alpha, c)
    return (-cc * a).reshape(_shape(alpha, c))


def friction_reduction(
    fx: np.ndarray | float, fz: np.ndarray | float, mu: np.ndarray | float
) -> np.ndarray:
    """kappa = sqrt(1 - (F_x / (mu F_z))^2), |F_x| capped at 0.995 mu F_z [-].

    :param fx: longitudinal force [N]
    :param fz: vertical load [N]
    :param mu: friction coefficient [-]
    """
    fx_, fz_, mu_ = _prepare(("Fx", "Fz", "mu"), fx, fz, mu)
    fmax = mu_ * fz_
    q = np.minimum(np.abs(fx_) / np.where(fmax > 0, fmax, 1.0), KAPPA_MIN_RATIO)
    return np.where(fmax > 0, np.sqrt(1.0 - q * q), 0.0).reshape(_shape(fx, fz, mu))


def brush_lateral_force(
    alpha: np.ndarray | float,
    fz: np.ndarray | float,
    mu: np.ndarray | float,
    c: np.ndarray | float,
    fx: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Brush (Fiala) lateral force with friction reduction from F_x [N].

    :param alpha: slip angle [rad]
    :param fz: vertical load [N]
    :param mu: friction coefficient [-]
    :param c: cornering stiffness [N/rad], positive
    :param fx: longitudinal force on the same tire [N]
    """
    a, fz_, mu_, c_, fx_ = _prepare(("alpha", "Fz", "mu", "C", "Fx"), alpha, fz, mu, c, fx)
    _check_load(fz_, mu_, c_, "C")
    kappa = friction_reduction(fx_, fz_, mu_)
    out = np.empty_like(a)
    _brush_fy_arr(a, fz_, mu_, c_, kappa, out)
    return out.reshape(_shape(alpha, fz, mu, c, fx))


def brush_lateral_force_derivative(
    alpha: np.ndarray | float,
    fz: np.ndarray | float,
    mu: np.ndarray | float,
    c: np.ndarray | float,
    fx: np.ndarray | float = 0.0,
) -> np.ndarray:
    """d F_y / d alpha of :func:`brush_lateral_force` [N/rad]."""
    a, fz_, mu_, c_, fx_ = _prepare(("alpha", "Fz", "mu", "C", "Fx"), alpha, fz, mu, c, fx)
    _check_load(fz_, mu_, c_, "C")
    kappa = friction_reduction(fx_, fz_, mu_)
    out = np.empty_like(a)
    _brush_dfy_arr(a, fz_, mu_, c_, kappa, out)
    return out.reshape(_shape(alpha, fz, mu, c, fx))


def brush_saturation_angle(
    fz: np.ndarray | float,
    mu: np.ndarray | float,
    c: np.ndarray | float,
    fx: np.ndarray | float = 0.0,
) -> np.ndarray:
    """alpha_sat = arctan(3 mu F_z kappa / C) [rad] (seed 000 §3).

    :param fz: vertical load [N]
    :param mu: friction coefficient [-]
    :param c: cornering stiffness [N/rad]
    :param fx: longitudinal force [N] (reduces kappa)
    """
    fz_, mu_, c_, fx_ = _prepare(("Fz", "mu", "C", "Fx"), fz, mu, c, fx)
    _check_load(fz_, mu_, c_, "C")
    sat = np.arctan(3.0 * mu_ * fz_ * friction_reduction(fx_, fz_, mu_) / c_)
    return sat.reshape(_shape(fz, mu, c, fx))


def brush_slip_for_force(
    fy: np.ndarray | float, capacity: np.ndarray | float, c: np.ndarray | float
) -> np.ndarray:
    """The slip angle [rad] at which a brush tire (or axle) of lateral capacity
    ``capacity`` = mu F_z kappa [N] and cornering stiffness ``c`` [N/rad] gives the lateral
    force ``fy`` [N]: the inverse of the Fiala model, which with z_s = 3 D / C reads
    F_y = -D sign(z) (1 - (1 - |z| / z_s)^3) for |z| < z_s, so
    |z| = z_s (1 - (1 - |F_y| / D)^(1/3)) and alpha = -sign(F_y) arctan|z|. A force at or
    beyond the capacity gives the saturation angle alpha_sat = arctan(z_s).

    :param fy: lateral force [N]
    :param capacity: mu F_z kappa [N], > 0
    :param c: cornering stiffness [N/rad], > 0
    """
    # through the scalar kernel (libm's cbrt and atan), not numpy's ufuncs: on CPUs with
    # AVX-512 numpy's SIMD cbrt/arctan differ from libm in the last bit, and the compiled
    # baselines call the scalar kernel
    fy_, cap_, c_ = _prepare(("Fy", "capacity", "C"), fy, capacity, c)
    out = np.empty_like(fy_)
    _brush_slip_arr(fy_, cap_, c_, out)
    return out.reshape(_shape(fy, capacity, c))


def unitire_forces(
    sx: np.ndarray | float,
    alpha: np.ndarray | float,
    fz: np.ndarray | float,
    mu: np.ndarray | float,
    kx: np.ndarray | float,
    ky: np.ndarray | float,
    e: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """UniTire combined-slip forces (seed 001 eqs. 1-6) [N].

    S_y = (1 + S_x) tan(alpha), phi_x = k_x S_x / (mu F_z), phi_y = k_y S_y / (mu F_z),
    phi = |(phi_x, phi_y)|, F = 1 - exp(-phi - E phi^2 - (E^2 + 1/12) phi^3),
    F_x = -mu F_z F phi_x / phi, F_y = -mu F_z F phi_y / phi.

    :param sx: longitudinal slip, (V_x - omega R)/(omega R), > -1 (positive = braking)
    :param alpha: slip angle [rad]
    :param fz: vertical load [N]
    :param mu: friction coefficient [-]
    :param kx: longitudinal slip stiffness [N per unit slip]
    :param ky: cornering stiffness [N/rad]
    :param e: curvature factor E [-]
    :return: (F_x, F_y)
    """
    s, a, fz_, mu_, kx_, ky_, e_ = _prepare(
        ("Sx", "alpha", "Fz", "mu", "kx", "ky", "E"), sx, alpha, fz, mu, kx, ky, e
    )
    _check_load(fz_, mu_, ky_, "ky")
    if np.any(kx_ <= 0.0):
        raise ValueError(f"kx must be > 0, got min {kx_.min()!r}")
    if np.any(s <= -1.0):
        raise ValueError(f"Sx must be > -1, got min {s.min()!r}")
    fx = np.empty_like(s)
    fy = np.empty_like(s)
    _unitire_arr(s, a, fz_, mu_, kx_, ky_, e_, fx, fy)
    shape = _shape(sx, alpha, fz, mu, kx, ky, e)
    return fx.reshape(shape), fy.reshape(shape)


def unitire_slip_for_force(
    fx: np.ndarray | float,
    fz: np.ndarray | float,
    mu: np.ndarray | float,
    kx: np.ndarray | float,
    e: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Quasi-static wheel slip that produces the longitudinal force ``fx`` in pure slip.

    The vehicle model sets each wheel's slip this way from its drive-force demand (no wheel
    rotational states); the combined-slip forces then follow from :func:`unitire_forces`.

    :param fx: demanded longitudinal force [N] (capped at 0.995 mu F_z)
    :param fz: vertical load [N]
    :param mu: friction coefficient [-]
    :param kx: longitudinal slip stiffness [N per unit slip]
    :param e: curvature factor E [-]
    """
    fx_, fz_, mu_, kx_, e_ = _prepare(("Fx", "Fz", "mu", "kx", "E"), fx, fz, mu, kx, e)
    _check_load(fz_, mu_, kx_, "kx")
    out = np.empty_like(fx_)
    _unitire_slip_arr(fx_, fz_, mu_, kx_, e_, out)
    return out.reshape(_shape(fx, fz, mu, kx, e))
