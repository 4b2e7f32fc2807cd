"""Run a vehicle through a maneuver (plant only, true state), with an optional controller.

Example::

    from fourws_gym import maneuvers as M
    from fourws_gym.params import load_vehicle
    from fourws_gym.simulate import simulate

    sedan = load_vehicle("sedan")
    man = M.Maneuver(M.step_steer(86.0), M.SpeedProfile.from_kmh(60.0), M.FrictionProfile(0.5), 5.0)
    traj = simulate(sedan, man)
    traj.beta.max(), traj.envelope_margin.min()
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

from fourws_gym import maneuvers as M
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics._jit import jit
from fourws_gym.physics.envelope import envelope_row
from fourws_gym.physics.vehicle import outputs_row, plant_step_row
from fourws_gym.scenarios import check_steering_reach

__all__ = ["SPIN_BETA", "Trajectory", "simulate"]

SPIN_BETA = math.radians(15.0)  # spin-out sideslip, as the envs' default spin_beta_limit [rad]

# controller(t [s], state dict) -> (front overlay [rad], rear steer [rad], yaw moment [N m])
Controller = Callable[[float, dict[str, float]], tuple[float, float, float]]


@dataclass(frozen=True)
class Trajectory:
    """Time histories of a simulation, SI units, one sample per control step (k = 0..n).

    ``envelope_margin`` is the signed margin of the true state in S_c (> 0 inside),
    ``envelope_margin_fws`` that of the rear-only FWS region.
    """

    t: np.ndarray
    beta: np.ndarray
    r: np.ndarray
    vx: np.ndarray
    ay: np.ndarray
    delta_f: np.ndarray
    delta_r: np.ndarray
    delta_f_driver: np.ndarray
    yaw_moment: np.ndarray
    alpha_f: np.ndarray
    alpha_r: np.ndarray
    Fyf: np.ndarray
    Fyr: np.ndarray
    Fzf: np.ndarray
    Fzr: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    mu: np.ndarray
    alpha_f_sat: np.ndarray
    alpha_r_sat: np.ndarray
    yaw_rate_max: np.ndarray
    envelope_margin: np.ndarray
    envelope_margin_fws: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        """The histories as a dict of arrays."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


_COLS = [f.name for f in fields(Trajectory)]


@jit
def _record(
    k: int, t: float, x: np.ndarray, act: np.ndarray, dfd: float, mu: float, out: np.ndarray,
    p: np.ndarray, rec: np.ndarray,
) -> None:
    df = dfd + act[L.A_OVERLAY]
    e = envelope_row(
        out[L.O_BETA], x[L.X_R], max(x[L.X_VX], p[L.P_VMIN]), df, act[L.A_REAR], mu,
        out[L.O_CAPF], out[L.O_CAPR], p[L.P_CF], p[L.P_CR], p[L.P_A], p[L.P_B],
    )
    vals = (
        t, out[L.O_BETA], x[L.X_R], x[L.X_VX], out[L.O_AY], df, act[L.A_REAR], dfd, out[L.O_MZ],
        out[L.O_ALPHA_F], out[L.O_ALPHA_R], out[L.O_FYF], out[L.O_FYR], out[L.O_FZF],
        out[L.O_FZR], x[L.X_X], x[L.X_Y], x[L.X_PSI], mu, e[5], e[6], e[7], e[3], e[4],
    )
    for j in range(len(vals)):
        rec[k, j] = vals[j]


def simulate(
    vehicle: str | VehicleParams,
    maneuver: M.Maneuver,
    controller: Controller | None = None,
    dt: float = 0.01,
    n_substeps: int = 1,
    stop_beta: float | None = SPIN_BETA,
) -> Trajectory:
    """Simulate the true plant through ``maneuver``.

    :param vehicle: preset name or ``VehicleParams``
    :param maneuver: steering, speed and friction profiles (path-following maneuvers use the
        preview driver model)
    :param controller: called at each control step with (t [s], state dict with keys
        ``beta, r, vx, ay, delta_f_driver, delta_f, delta_r, alpha_f, alpha_r, mu, Fzf, Fzr,
        x, y, psi``) and returns the actuator commands (front overlay [rad], rear steer [rad],
        yaw moment [N m]); ``None``: passive front-wheel steering
    :param dt: control step [s]
    :param n_substeps: RK4 substeps per control step
    :param stop_beta: stop early when |beta| exceeds this [rad] (spin-out), default 15 deg
        like the envs (the small-angle kinematics of the model are not meant for a spinning
        car; ``None`` runs on: the tires keep opposing the slip past 90 deg, so a spin only
        dissipates energy); the simulation always stops when v_x falls below the model's
        ``min_speed``
    :return: the time histories (shorter than the maneuver if it stopped early)
    """
    veh = load_vehicle(vehicle)
    if not isinstance(maneuver, M.Maneuver):
        raise ValueError(f"maneuver={maneuver!r} must be a Maneuver")
    if not (0.0 < dt <= 0.1):
        raise ValueError(f"dt={dt!r} s is out of range; allowed: 0 < dt <= 0.1")
    if not (isinstance(n_substeps, int) and 1 <= n_substeps <= 1000):
        raise ValueError(f"n_substeps={n_substeps!r} must be an integer in [1, 1000]")
    check_steering_reach(maneuver, veh, dt)
    p = veh.to_array()
    s, tab = maneuver.to_arrays()
    n = int(round(maneuver.duration / dt))
    rec = np.full((n + 1, len(_COLS)), np.nan)
    x = np.zeros(L.NX)
    x[L.X_VX] = s[M.S_V0]
    x[L.X_X] = s[M.S_X0]
    act = np.zeros(L.NA)
    cmd = np.zeros(L.NA)
    out = np.zeros(L.NO)
    k_last = n
    for k in range(n + 1):
        t = k * dt
        sw = M.driver_input(s, tab, x, t, p)
        dfd = sw / veh.steering_ratio
        vt, ap = M.speed_at(s, tab, t)
        mu = M.friction_at(s, tab, t)
        outputs_row(x, act, dfd, vt, ap, mu, p, out)
        _record(k, t, x, act, dfd, mu, out, p, rec)
        if (stop_beta is not None and abs(out[L.O_BETA]) > stop_beta) or x[L.X_VX] < veh.min_speed:
            k_last = k
            break
        if k == n:
            break
        if controller is not None:
            state = {
                "beta": out[L.O_BETA], "r": x[L.X_R], "vx": x[L.X_VX], "ay": out[L.O_AY],
                "delta_f_driver": dfd, "delta_f": dfd + act[L.A_OVERLAY],
                "delta_r": act[L.A_REAR], "alpha_f": out[L.O_ALPHA_F],
                "alpha_r": out[L.O_ALPHA_R], "mu": mu, "Fzf": out[L.O_FZF],
                "Fzr": out[L.O_FZR], "x": x[L.X_X], "y": x[L.X_Y], "psi": x[L.X_PSI],
            }
            c = np.asarray(controller(t, state), dtype=float)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f"controller returned {c!r}; expected 3 finite numbers")
            cmd[:] = c
        plant_step_row(x, act, cmd, dfd, vt, ap, mu, p, dt, n_substeps)
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"non-finite state {x!r} at t={t + dt}")
    rec = rec[: k_last + 1]
    return Trajectory(**{name: rec[:, j].copy() for j, name in enumerate(_COLS)})
