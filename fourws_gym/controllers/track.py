"""Analytic path-following baseline of FourWSTrack-v0, with the stable-baselines3 interface.

:class:`TrackFollower` reads only FourWSTrack-v0's observation (plus design-time knowledge of
the nominal vehicle and of the env's action scaling and preview distances) and returns the
action. Front steer: curvature feedforward from the route preview plus a look-ahead
(pure-pursuit-like) correction of the lateral and course errors and a yaw-rate damping term,
all in terms of the *effective* steer delta_f - delta_r (the linear single-track model's yaw
response depends on the difference), so the front loop accounts for whatever the rear axle
does. Rear steer: :func:`rear_steer_law`, the zero-sideslip feedforward with the
dual-critical-speed blending; it is the one place to swap in another rear law (e.g. the
rear part of :class:`fourws_gym.controllers.AnalyticFourWS`).

Example::

    import gymnasium as gym
    import fourws_gym  # noqa: F401
    from fourws_gym.controllers.track import TrackFollower

    env = gym.make("FourWSTrack-v0", config={"target_speed": 10.0})
    policy = TrackFollower.from_env(env)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fourws_gym.config import check_choice, check_range
from fourws_gym.controllers.baselines import AnalyticFourWS, AnalyticGains, critical_speeds, mode_weight
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics.reference import zero_sideslip_ratio
from fourws_gym.spec import TRACK_OBS

__all__ = ["TrackFollower", "TrackGains", "critical_speeds", "mode_weight", "rear_steer_law"]


def _column(name: str) -> tuple[int, float]:
    """Index and SI scale of a FourWSTrack-v0 observation component (spec.TRACK_OBS)."""
    j = TRACK_OBS.index(name)
    scale = TRACK_OBS.scales[j]
    return j, 1.0 if scale is None else float(scale)


_BETA = _column("beta_hat")
_R = _column("yaw_rate_hat")
_VX = _column("vx_hat")
_DR = TRACK_OBS.index("delta_r")  # scale: the vehicle's rear steer limit
_VT = _column("target_speed")
_EY = _column("lateral_error")
_EPSI = _column("heading_error")
_KAPPA = _column("route_curvature")  # the preview components follow the base ones
_AY = _column("ay_measured")
_RM = _column("yaw_rate_measured")
_AX = _column("ax_measured")
_MU = _column("mu_observed")


def rear_steer_law(
    delta_f: np.ndarray | float,
    v_mps: np.ndarray | float,
    vehicle: VehicleParams,
    speeds: tuple[float, float],
) -> np.ndarray:
    """Rear road-wheel angle command [rad] for the front angle ``delta_f`` [rad] at speed
    ``v_mps`` [m/s]: delta_r = w(v_mps) k(v_mps) delta_f, with k the linear zero-sideslip ratio
    (:func:`fourws_gym.physics.reference.zero_sideslip_ratio`: counter-phase below
    ``vehicle.zero_sideslip_speed``, in-phase above) and w the dual-critical-speed mode weight
    (:func:`mode_weight` of ``speeds`` = (v_low, v_high)). Not yet clipped to the actuator.
    The first release's rear law of :class:`TrackFollower` (``rear_law="dual_speed"``).
    """
    v_mps = np.maximum(np.asarray(v_mps, dtype=np.float64), 0.1)
    k = zero_sideslip_ratio(vehicle, v_mps)
    return np.asarray(mode_weight(v_mps, speeds[0], speeds[1]) * k * np.asarray(delta_f))


@dataclass(frozen=True)
class TrackGains:
    """Gains of :class:`TrackFollower`.

    :param lookahead_time: look-ahead distance per speed [s]
    :param lookahead_min: smallest look-ahead distance [m]
    :param feedforward_time: the curvature feedforward is read this far ahead (actuator and
        vehicle lag) [s]
    :param yaw_damping: effective-steer feedback on the yaw-rate error [rad per rad/s]
    :param rear_threshold: |k| at the two critical speeds of the rear law
    :param speed_gain: acceleration per speed error with ``longitudinal`` actions [1/s]
    """

    lookahead_time: float = 0.7
    lookahead_min: float = 4.0
    feedforward_time: float = 0.25
    yaw_damping: float = 0.05
    rear_threshold: float = 0.05
    speed_gain: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            check_range(f.name, getattr(self, f.name), 0.0, 50.0)
        check_range("rear_threshold", self.rear_threshold, 0.0, 0.5, low_inclusive=False)


class TrackFollower:
    """Preview path follower (front) plus the rear steer of AnalyticFourWS.

    With the route quantities of the observation (lateral offset e_y, heading error e_psi,
    curvature at the car and ahead) and the EKF estimate (beta_hat, r_hat, vx_hat)::

        chi     = e_psi + beta_hat                       course-angle error
        d       = max(lookahead_min, lookahead_time v)   look-ahead distance
        kappa   = kappa_route(v feedforward_time) - 2 (e_y + d chi) / d^2
        delta_e = l (1 + K v^2) kappa + yaw_damping (v kappa_route(0) - r_hat)
        delta_f = delta_e + delta_r,measured

    (K the understeer gradient of the linear model; the route curvature between the
    observed preview distances is interpolated linearly.) The rear steer is AnalyticFourWS's
    law (:meth:`~fourws_gym.controllers.AnalyticFourWS.rear_command`: zero-sideslip
    feedforward of the yaw target v kappa_route, bounded as AnalyticFourWS bounds it,
    sideslip-rate feedback, the envelope-aware rear limit; without the yaw-rate feedback,
    since a route's curvature is no yaw-rate demand); ``rear_law=
    "dual_speed"`` gives the first release's delta_r = rear_steer_law(delta_f, v) and
    ``rear=False`` the same path follower with the rear wheels straight (conventional front
    steering).

    :param vehicle: nominal vehicle preset or parameters
    :param preview_distances: the env's ``observation.preview_distances`` [m]
    :param front_steer_max: the env's ``action.front_steer_max`` [rad]
    :param longitudinal: whether the env's action has the acceleration component
    :param target_speed: speed held with ``longitudinal`` actions (``None``: the observed
        target speed) [m/s]
    :param acceleration_max: the env's ``action.acceleration_max`` [m/s^2]
    :param rear: steer the rear axle (True) or keep it straight (False)
    :param gains: gains
    :param rear_law: ``"analytic"`` (AnalyticFourWS's rear law, default) or ``"dual_speed"``
    :param analytic_gains: gains of the analytic rear law (default: AnalyticGains())
    """

    def __init__(
        self,
        vehicle: str | VehicleParams = "sedan",
        preview_distances: Sequence[float] = (5.0, 10.0, 20.0, 30.0),
        front_steer_max: float = 0.5,
        longitudinal: bool = False,
        target_speed: float | None = None,
        acceleration_max: float = 4.0,
        rear: bool = True,
        gains: TrackGains | None = None,
        rear_law: str = "analytic",
        analytic_gains: AnalyticGains | None = None,
    ) -> None:
        self.vehicle = load_vehicle(vehicle)
        self.preview = np.asarray(preview_distances, dtype=np.float64)
        if self.preview.ndim != 1 or len(self.preview) < 1 or np.any(np.diff(self.preview) < 0):
            raise ValueError(f"preview_distances={preview_distances!r} must be a non-empty increasing list")
        check_range("front_steer_max", front_steer_max, 0.0, 0.7, low_inclusive=False)
        self.front_steer_max = float(front_steer_max)
        self.longitudinal = bool(longitudinal)
        self.target_speed = target_speed
        self.acceleration_max = float(acceleration_max)
        self.rear = bool(rear)
        self.rear_law = check_choice("rear_law", rear_law, ("analytic", "dual_speed"))
        self.analytic = AnalyticFourWS(self.vehicle, "front_rear", analytic_gains)
        self.gains = gains or TrackGains()
        self.speeds = critical_speeds(self.vehicle, self.gains.rear_threshold)
        self.n_obs = len(TRACK_OBS) + len(self.preview)
        self.n_act = 3 if self.longitudinal else 2

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> TrackFollower:
        """Build for the vehicle and the action/observation configuration of a FourWSTrack-v0
        env (wrapped or not)."""
        from fourws_gym.envs.track import FourWSTrackEnv

        u = getattr(env, "unwrapped", env)
        if not isinstance(u, FourWSTrackEnv):
            raise ValueError(f"{env!r} is not a FourWSTrack-v0 env")
        c = u.track_config
        return cls(
            vehicle=u.vehicle_params,
            preview_distances=c.observation.preview_distances,
            front_steer_max=c.action.front_steer_max,
            longitudinal=c.action.longitudinal,
            acceleration_max=c.action.acceleration_max,
            **kwargs,
        )

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3 interface: the action for one observation (n_obs,) or a batch (N, n_obs)."""
        o = np.asarray(observation, dtype=np.float64)
        if o.shape[-1] != self.n_obs:
            raise ValueError(f"observation has shape {o.shape}, expected (..., {self.n_obs})")
        if not np.all(np.isfinite(o)):
            raise ValueError("observation contains NaN or inf")
        veh, g = self.vehicle, self.gains
        beta = o[..., _BETA[0]] * _BETA[1]
        r = o[..., _R[0]] * _R[1]
        v = np.maximum(o[..., _VX[0]] * _VX[1], veh.min_speed)
        rmax = veh.actuators.rear_steer_max
        dr_now = o[..., _DR] * rmax
        ey = o[..., _EY[0]] * _EY[1]
        epsi = o[..., _EPSI[0]] * _EPSI[1]
        # curvature at the car, then at the preview distances (the components after the base)
        kap = (
            np.concatenate([o[..., _KAPPA[0] : _KAPPA[0] + 1], o[..., len(TRACK_OBS) : self.n_obs]], axis=-1)
            * _KAPPA[1]
        )
        dist = np.concatenate([[0.0], self.preview])

        def kappa_at(d: np.ndarray) -> np.ndarray:
            # linear interpolation of the curvature preview at distance d, per sample
            idx = np.clip(np.searchsorted(dist, d, side="right") - 1, 0, len(dist) - 2)
            d0, d1 = dist[idx], dist[idx + 1]
            w = np.clip((d - d0) / np.maximum(d1 - d0, 1e-9), 0.0, 1.0)
            k0 = np.take_along_axis(kap, np.asarray(idx)[..., None], axis=-1)[..., 0]
            k1 = np.take_along_axis(kap, np.asarray(idx + 1)[..., None], axis=-1)[..., 0]
            return np.asarray(k0 + w * (k1 - k0))

        chi = epsi + beta
        d = np.maximum(g.lookahead_min, g.lookahead_time * v)
        kappa_ff = kappa_at(g.feedforward_time * v)
        kappa_cmd = kappa_ff - 2.0 * (ey + d * np.sin(chi)) / (d * d)
        gain = veh.wheelbase * (1.0 + veh.understeer_gradient * v * v)
        delta_e = gain * kappa_cmd + g.yaw_damping * (v * kap[..., 0] - r)
        if self.rear and self.rear_law == "analytic":
            df = delta_e + dr_now
            mu = np.clip(o[..., _MU[0]] * _MU[1], 0.05, 1.5)
            ay_m, r_m = o[..., _AY[0]] * _AY[1], o[..., _RM[0]] * _RM[1]
            r_des = self.analytic.yaw_target(v * kap[..., 0], v, mu, ay_m)
            ax_m = o[..., _AX[0]] * _AX[1]
            dr, _ = self.analytic.rear_command(
                beta, r, v, df, r_des, ay_m / v - r_m, mu, ax_m, True, yaw_feedback=False
            )
            dr = np.clip(dr, -rmax, rmax)
        elif self.rear:
            df = delta_e + dr_now
            dr = np.clip(rear_steer_law(df, v, veh, self.speeds), -rmax, rmax)
        else:
            df = delta_e
            dr = np.zeros_like(df)
        a = np.zeros((*o.shape[:-1], self.n_act))
        a[..., 0] = df / self.front_steer_max
        a[..., 1] = dr / rmax if rmax > 0 else 0.0
        if self.longitudinal:
            vt = o[..., _VT[0]] * _VT[1] if self.target_speed is None else self.target_speed
            a[..., 2] = g.speed_gain * (vt - v) / self.acceleration_max
        return np.clip(a, -1.0, 1.0).astype(np.float32), state
