"""Analytic 4WS controllers with the stable-baselines3 policy interface.

They read only FourWS-v0's observation (the information an agent gets) plus design-time
knowledge of the *nominal* vehicle (geometry, stiffness, actuator limits), and work on a
single observation (16,) or a batch (N, 16) from the vector env ((17,) with the env's
``observe_innovation=True``: the controllers read the first 16 by name).

``predict`` runs the compiled kernel of :mod:`fourws_gym.controllers.kernel` (one loop over the
batch); ``predict_reference`` runs the numpy implementation below, the law as written (the
kernel repeats its operations; the tests hold the two to 1e-12).

* :class:`PassiveFWS` - the conventional car: every actuator at zero.
* :class:`DualSpeedFeedforward` - zero-sideslip feedforward with the dual-critical-speed mode
  switching of seed 000 §5 (counter-phase rear steer below a low critical speed, in-phase
  above a high one, rear steer faded out between them).
* :class:`AnalyticFourWS` - the baseline named in the docs and reports: the feedforward plus
  decoupled yaw-rate / sideslip feedback on the linear 2-DOF model and an envelope-aware
  projection that keeps both axles' estimated slip angles inside S_c, with the active yaw
  moment taking over the yaw demand the front axle can no longer deliver (seed 001).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fourws_gym.config import build, check_choice, check_range
from fourws_gym.controllers import kernel as K
from fourws_gym.params import VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics.common import GRAVITY, alpha_sat_array, axle_loads_array, lateral_capacity_array
from fourws_gym.physics.tires import brush_slip_for_force, unitire_slip_for_force
from fourws_gym.spec import (
    ACTUATOR_MODES,
    FOURWS_OBS,
    FOURWS_OBS_INNOVATION,
    action_limits,
    decode_observation,
)

__all__ = [
    "AnalyticFourWS",
    "AnalyticGains",
    "DualSpeedFeedforward",
    "PassiveFWS",
    "critical_speeds",
    "deadband",
    "mode_weight",
    "recorded_gains",
]


def _env_parts(env: Any) -> tuple[VehicleParams, str]:
    """(nominal vehicle, actuator mode) of a FourWS-v0 env, wrapped or vector."""
    core = getattr(env, "core", None)
    if core is None:
        core = getattr(getattr(env, "unwrapped", None), "core", None)
    if core is None:
        raise ValueError(f"{env!r} is not a FourWS-v0 env (no .core)")
    return core.vehicle, core.actuators


_OBS_WIDTHS = (len(FOURWS_OBS), len(FOURWS_OBS_INNOVATION))


class _ObsController:
    """Shared plumbing: decode the observation, encode the action; the compiled kernel's row."""

    _kind = K.KIND_PASSIVE

    def __init__(self, vehicle: str | VehicleParams = "sedan", actuators: str = "front_rear") -> None:
        check_choice("actuators", actuators, ACTUATOR_MODES)
        self.vehicle = load_vehicle(vehicle)
        self.actuators = actuators
        self.action_index = np.array(ACTUATOR_MODES[actuators], dtype=np.intp)
        self._limits = action_limits(self.vehicle)
        self._row_inputs: tuple[Any, ...] = ()
        self._row = np.zeros(0)
        if self._kind == K.KIND_PASSIVE:  # the others pack theirs once their own fields are set
            self._kernel_row()

    def _kernel_inputs(self) -> tuple[Any, ...]:
        """What the numpy law reads from ``self`` beyond the vehicle and the actuator mode, in
        the order of :func:`~fourws_gym.controllers.kernel.controller_row`'s arguments."""
        return ()

    def _kernel_row(self) -> np.ndarray:
        """The kernel's parameter row (:func:`~fourws_gym.controllers.kernel.controller_row`),
        packed (in ``__init__``) from the attributes the numpy law reads, and packed again
        should one of them be replaced."""
        inputs: tuple[Any, ...] = (self.vehicle, self.action_index, self._limits, *self._kernel_inputs())
        if len(inputs) != len(self._row_inputs) or not all(map(operator.is_, inputs, self._row_inputs)):
            self._row = K.controller_row(self.vehicle, self.action_index, self._limits, self._kind, *inputs[3:])
            self._row_inputs = inputs
        return self._row

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Any:
        """Build for the nominal vehicle and actuator mode of ``env`` (single, wrapped or vector)."""
        vehicle, actuators = _env_parts(env)
        return cls(vehicle=vehicle, actuators=actuators, **kwargs)

    def _decode(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        o = decode_observation(obs, self.vehicle)
        return {
            "beta": o["beta_hat"],
            "r": o["yaw_rate_hat"],
            "vx": np.maximum(o["vx_hat"], self.vehicle.min_speed),
            "dfd": o["delta_f_driver"],
            "r_ref": o["yaw_rate_ref"],
            "mu": np.clip(o["mu_observed"], 0.05, 1.5),
            "ax": o["ax_measured"],
            "ay_m": o["ay_measured"],
            "r_m": o["yaw_rate_measured"],
        }

    def _encode64(self, cmd: np.ndarray) -> np.ndarray:
        """(..., 3) commands in SI (overlay, rear, yaw moment) -> action in [-1, 1], float64."""
        lim = np.where(self._limits > 0, self._limits, 1.0)
        a = np.clip(cmd / lim, -1.0, 1.0)
        a = np.where(self._limits > 0, a, 0.0)
        return a[..., self.action_index]

    def _encode(self, cmd: np.ndarray) -> np.ndarray:
        """(..., 3) commands in SI (overlay, rear, yaw moment) -> action in [-1, 1], float32."""
        return self._encode64(cmd).astype(np.float32)

    def action_values(self, observation: np.ndarray, backend: str = "kernel") -> np.ndarray:
        """The actions as float64, before ``predict``'s float32 cast (for comparisons).

        :param observation: one observation (16,) or (17,), or a batch (..., 16) or (..., 17)
        :param backend: ``"kernel"`` (the compiled kernel, what ``predict`` runs) or ``"numpy"``
            (the numpy implementation, what ``predict_reference`` runs)
        :return: shape ``observation.shape[:-1] + (n_act,)``
        """
        if backend == "numpy":
            return self._encode64(self._commands(self._decode(observation)))
        check_choice("backend", backend, ("kernel", "numpy"))
        # float64 as decode_observation reads it (one compiled signature: a float32 batch of
        # 2080 costs ~12 us to convert, a second specialization ~8 s more to compile)
        o = np.asarray(observation, dtype=np.float64)
        if o.ndim == 0 or o.shape[-1] not in _OBS_WIDTHS:
            decode_observation(o, self.vehicle)  # raises its ValueError on the shape
        batch = o.reshape(-1, o.shape[-1])
        if not batch.flags.c_contiguous:
            batch = np.ascontiguousarray(batch)
        out = np.empty((batch.shape[0], len(self.action_index)))
        if K.controller_actions(batch, self._kernel_row(), out):
            decode_observation(o, self.vehicle)  # raises its ValueError on NaN or inf
        return out.reshape(o.shape[:-1] + out.shape[1:])

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3 interface: action for one observation (16,) or a batch (N, 16) (compiled kernel)."""
        return self.action_values(observation).astype(np.float32), state

    def predict_reference(self, observation: np.ndarray) -> np.ndarray:
        """:meth:`predict`'s action from the numpy implementation (the law as written)."""
        return self._encode(self._commands(self._decode(observation)))

    def _commands(self, d: dict[str, np.ndarray]) -> np.ndarray:
        raise NotImplementedError


class PassiveFWS(_ObsController):
    """Conventional front-wheel steering: rear steer, overlay and yaw moment all zero."""

    def _commands(self, d: dict[str, np.ndarray]) -> np.ndarray:
        return np.zeros(d["beta"].shape + (3,))


def critical_speeds(vehicle: VehicleParams, threshold: float = 0.05) -> tuple[float, float]:
    """The two critical speeds of the mode switching, (v_low, v_high) [m/s].

    The zero-sideslip ratio k(v) = (-b + a m v^2/(C_r l)) / (a + b m v^2/(C_f l)) rises
    monotonically through zero at v_0 = sqrt(C_r b l / (a m)). v_low and v_high are where
    |k| = ``threshold``: below v_low the controller steers counter-phase, above v_high
    in-phase, and between them (|k| < threshold, where a rear angle of a few hundredths of the
    front angle buys nothing but actuator wear) the rear steer is faded to zero. Solving
    k(v) = +-t for v^2: v^2 = l (b +- t a) / (m (a/C_r -+ t b/C_f)).

    :param vehicle: nominal vehicle
    :param threshold: |k| at the two speeds
    """
    check_range("threshold", threshold, 0.0, 0.5, low_inclusive=False)
    a, b, m, l = (
        vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle, vehicle.mass, vehicle.wheelbase
    )
    cf, cr = vehicle.tire.cornering_stiffness_front, vehicle.tire.cornering_stiffness_rear
    # k(0) = -b / a: a car whose CoG sits so far back that b < threshold a never needs
    # counter-phase steer (v_low = 0)
    num = b - threshold * a
    v_low = math.sqrt(l * num / (m * (a / cr + threshold * b / cf))) if num > 0 else 0.0
    den = a / cr - threshold * b / cf
    v_high = math.sqrt(l * (b + threshold * a) / (m * den)) if den > 0 else math.inf
    return v_low, v_high


def _zero_sideslip_ratio(v: np.ndarray, veh: VehicleParams) -> np.ndarray:
    a, b, m, l = veh.cg_to_front_axle, veh.cg_to_rear_axle, veh.mass, veh.wheelbase
    cf, cr = veh.tire.cornering_stiffness_front, veh.tire.cornering_stiffness_rear
    return (-b + a * m * v * v / (cr * l)) / (a + b * m * v * v / (cf * l))


def mode_weight(v_mps: np.ndarray | float, v_low_mps: float, v_high_mps: float) -> np.ndarray:
    """Mode weight of the dual-critical-speed switching: 1 below ``v_low_mps`` (counter-phase)
    and above ``v_high_mps`` (in-phase), a cosine fade to 0 at the midpoint between them (at
    ``v_low_mps`` itself when ``v_high_mps`` is infinite: no in-phase mode)."""
    v_mps = np.asarray(v_mps, dtype=np.float64)
    v0 = 0.5 * (v_low_mps + v_high_mps) if math.isfinite(v_high_mps) else v_low_mps
    below = np.clip((v0 - v_mps) / max(v0 - v_low_mps, 1.0e-6), 0.0, 1.0)
    above = (
        np.clip((v_mps - v0) / max(v_high_mps - v0, 1.0e-6), 0.0, 1.0)
        if math.isfinite(v_high_mps) else np.zeros_like(v_mps)
    )
    s = np.maximum(below, above)
    return 0.5 - 0.5 * np.cos(np.pi * s)


class DualSpeedFeedforward(_ObsController):
    """Zero-sideslip rear-steer feedforward with dual-critical-speed mode switching.

    delta_r = w(v) k(v) delta_f,driver, with k the linear zero-sideslip ratio and w the mode
    weight of :func:`critical_speeds` (1 below v_low: counter-phase; 1 above v_high:
    in-phase; cosine fade to 0 at v_0 between). Seed 000 §5 names the strategy ("dual-critical-
    speed mode-switching") without its law; this is the textbook zero-sideslip 4WS (e.g.
    Abe, *Vehicle Handling Dynamics*, ch. 8) with the two speeds derived from the vehicle.
    Alone, it makes the seed 000 case worse: at 60 km/h (below v_0 for the sedan) it steers
    counter-phase, which adds yaw demand on an already saturated front axle.

    :param vehicle: nominal vehicle preset or parameters
    :param actuators: the env's actuator mode
    :param threshold: |k| at the critical speeds
    """

    _kind = K.KIND_FEEDFORWARD

    def __init__(
        self, vehicle: str | VehicleParams = "sedan", actuators: str = "front_rear",
        threshold: float = 0.05,
    ) -> None:
        super().__init__(vehicle, actuators)
        self.v_low, self.v_high = critical_speeds(self.vehicle, threshold)
        self._kernel_row()

    def _kernel_inputs(self) -> tuple[Any, ...]:
        return self.v_low, self.v_high

    def _commands(self, d: dict[str, np.ndarray]) -> np.ndarray:
        v = d["vx"]
        k = _zero_sideslip_ratio(v, self.vehicle) * mode_weight(v, self.v_low, self.v_high)
        cmd = np.zeros(v.shape + (3,))
        cmd[..., L.A_REAR] = k * d["dfd"]
        return cmd


# Fields added to AnalyticGains after a release, with the value that reproduces the law as it
# was before them: a recorded gain set (a shipped agent's config.yaml) that lacks one is read
# with this value, not with today's default, so that an old agent keeps its base.
ADDED_GAINS: dict[str, float] = {"yaw_deadband": 0.0}


def recorded_gains(gains: Mapping[str, float] | AnalyticGains | None, name: str = "gains") -> AnalyticGains:
    """AnalyticGains from a record: None gives the defaults, a mapping its fields (unknown keys
    are errors), where a field in :data:`ADDED_GAINS` that the record lacks takes the value it
    had before it was added.

    :param gains: None, an instance, or a mapping of the fields
    :param name: the argument's name for error messages
    """
    if isinstance(gains, Mapping):
        gains = {**{k: v for k, v in ADDED_GAINS.items() if k not in gains}, **gains}
    return build(AnalyticGains, gains, name)


def deadband(e: np.ndarray, width: float) -> np.ndarray:
    """A continuous deadband: 0 for abs(e) <= width, e itself for abs(e) >= 2 width, and between
    e times a gain that rises linearly from 0 to 1 (so that a large error is fed back in full,
    with no offset) [units of e].

    :param e: the error
    :param width: the deadband's half-width (0: e unchanged)
    """
    if width <= 0.0:
        return e
    return e * np.clip(np.abs(e) / width - 1.0, 0.0, 1.0)


@dataclass(frozen=True)
class AnalyticGains:
    """Gains of :class:`AnalyticFourWS` (defaults tuned on the training distribution by
    ``fourws tune-analytic --episodes 1024 --limit-episodes 512``: random training
    episodes plus a limit-handling set of the same curriculum at large steering amplitudes;
    its record is agents/results/analytic_tuning.json); ``yaw_deadband`` is not searched but set
    from the gyro's noise and recorded with ``--amend yaw_deadband=0.005`` (the record holds the
    objective before and after).
    :meth:`v1` gives the first release's law and gains (for comparisons).

    :param k_yaw: front-overlay yaw-rate feedback [rad of road-wheel angle per rad/s]
    :param k_yaw_rear: rear-steer yaw-rate feedback (rear-only mode) [rad per rad/s]
    :param k_yaw_rear_4ws: rear-steer yaw-rate feedback when the overlay is there too
        [rad per rad/s]: in-phase rear steer when the car yaws more than r_des
    :param k_beta_rate: rear-steer sideslip-rate feedback on -(a_y / v - r) [rad per rad/s]
    :param k_beta: rear-steer sideslip feedback on -beta_hat [rad per rad]
    :param front_margin: share of alpha_f,sat the front slip is kept within
    :param rear_margin: share of alpha_r,sat the rear steer may push the rear slip to
    :param rear_release: 0: zero rear steer is always allowed by the rear limit (the first
        release's rule); 1: the rear slip is held within rear_margin alpha_r,sat also when
        that needs counter-steer of the rear (with rear_margin >= 1 the rear keeps its full
        force); between: a blend
    :param yaw_margin: share of r_max the yaw-rate target is saturated at
    :param ay_slack: the yaw-rate target is also bounded by what the tires deliver now,
        (|a_y,measured| + ay_slack mu g) / v: a friction drop shows in a_y at once, long
        before the friction estimate follows (50: off)
    :param ff_nonlinear: 0: the feedforward's axle slips from the linear tire (F / C); 1: from
        the brush tire at the estimated loads and the given friction (right at the limit,
        where the secant stiffness falls and zero sideslip needs in-phase rear steer); between:
        a blend
    :param yaw_moment_bandwidth: yaw-moment feedback I_z w (r_des - r) [rad/s]
    :param yaw_deadband: the yaw-rate error fed back (steps 3 and 6) is zero below this and
        the full error from twice this on, a gain rising linearly between [rad/s]; on a straight road the
        estimate's noise then does not steer the car (set from the sensor noise, not tuned)
    :param front_gate: front utilization where the yaw moment starts to take over [-]
    :param threshold: |k| at the critical speeds of the feedforward
    """

    k_yaw: float = 0.7
    k_yaw_rear: float = 0.1
    k_yaw_rear_4ws: float = 1.5
    k_beta_rate: float = 0.1
    k_beta: float = 0.2
    front_margin: float = 0.5
    rear_margin: float = 1.2
    rear_release: float = 0.0
    yaw_margin: float = 0.7
    ay_slack: float = 0.1
    ff_nonlinear: float = 1.0
    yaw_moment_bandwidth: float = 8.0
    front_gate: float = 0.0
    threshold: float = 0.05
    yaw_deadband: float = 0.005

    def __post_init__(self) -> None:
        for f in fields(self):
            check_range(f.name, getattr(self, f.name), 0.0, 50.0)
        check_range("front_margin", self.front_margin, 0.1, 1.5)
        check_range("rear_margin", self.rear_margin, 0.1, 1.5)
        check_range("rear_release", self.rear_release, 0.0, 1.0)
        check_range("ff_nonlinear", self.ff_nonlinear, 0.0, 1.0)
        check_range("yaw_margin", self.yaw_margin, 0.1, 1.5)
        check_range("front_gate", self.front_gate, 0.0, 1.0)
        check_range("threshold", self.threshold, 0.0, 0.5, low_inclusive=False)

    @classmethod
    def v1(cls) -> AnalyticGains:
        """The first release's AnalyticFourWS (fourws-gym 0.1): no rear yaw feedback with the
        overlay, the zero-rear-steer rule, no a_y bound on the yaw target."""
        return cls(
            k_yaw=2.0, k_yaw_rear=0.1, k_yaw_rear_4ws=0.0, k_beta_rate=0.1, k_beta=0.0, front_margin=0.7,
            rear_margin=1.2, rear_release=0.0, yaw_margin=0.95, ay_slack=50.0, ff_nonlinear=0.0,
            yaw_moment_bandwidth=16.0, front_gate=0.0, threshold=0.05, yaw_deadband=0.0,
        )


class AnalyticFourWS(DualSpeedFeedforward):
    """Feedforward + yaw-rate and sideslip-rate feedback + envelope-aware limits (+ yaw moment).

    Notation: linear 2-DOF model (seed 001 eq. 12), slip angles alpha_f = beta + a r / v -
    delta_f and alpha_r = beta - b r / v - delta_r, S_c lines L1-L6 (seed 000 §4). Estimates
    come from the observation (EKF beta_hat, r_hat, vx_hat; measured a_y and r; given mu).

    1. Target: r_des = clip(r_ref, +-yaw_margin mu g / v) (L1/L2 with a margin), and also
       within +-(|a_y,m| + ay_slack mu g) / v: the yaw rate the tires can hold is set by the
       lateral acceleration they deliver (a_y = v (beta' + r)); after a friction drop a_y
       falls at once while the given mu follows 0.3 s later, so this bound stops the yaw
       target from asking for grip that is gone (van Zanten's ESP bounds r by a_y / v).
    2. Feedforward, zero-sideslip model matching: the steady state of the linear model with
       both steer inputs reaches (beta, r) = (0, r_des) for

           delta_f* = (a / v + b m v / (C_f l)) r_des,   delta_r* = (-b / v + a m v / (C_r l)) r_des

       (their ratio is the zero-sideslip ratio k(v) of :class:`DualSpeedFeedforward`, so at the
       driver's linear yaw demand this is that feedforward with the yaw gain of the FWS
       reference kept). In general form: with beta = 0 the steady state needs the axle
       forces F_yf = m v r_des b / l, F_yr = m v r_des a / l, so delta_f* = a r_des / v -
       alpha_f(F_yf) and delta_r* = -b r_des / v - alpha_r(F_yr), with alpha(F) = -F / C for
       the linear tire (the formulas above) or, with ``ff_nonlinear``, the inverse of the
       vehicle's tire curve (brush: :func:`~fourws_gym.physics.tires.brush_slip_for_force`;
       UniTire's pure lateral slip) at the estimated axle capacities: at the limit the secant
       stiffness falls and zero sideslip
       needs in-phase rear steer where the linear formula asks for counter-phase. Both are
       weighted by the dual-critical-speed mode weight w(v)
       (counter-phase below v_low, in-phase above v_high, FWS between); the overlay is
       delta_f* - delta_f,driver. The counter-phase rear part fades out as the front
       utilization |alpha_f / alpha_f,sat| rises past ``front_gate``: counter-phase rear
       steer adds yaw demand a saturated front axle cannot answer (the seed 000 hard case).
    3. Yaw-rate feedback on the front overlay, delta_f += k_yaw (r_des - r_hat). It is the
       model-matching choice: in the linear model the front angle is the input with the
       larger yaw authority, and it is the one that must *decrease* when the car yaws more
       than the road allows. With a saturated front (the overlay's +-3 deg cannot take the
       front slip back), the rear must help: delta_r -= k_yaw_rear_4ws (r_des - r_hat), in-phase
       rear steer when the car over-rotates, which loads the rear tires before they slide
       (rear-only mode: delta_r -= k_yaw_rear (r_des - r_hat)). The error fed back (here and
       in step 6) passes a continuous deadband of ``yaw_deadband`` (the gyro's noise, 0.005
       rad/s): zero below it, the full error from twice it on. Without it the estimate's
       noise (0.0032 rad/s) steers the car on a straight road: 0.21 deg/s of mean yaw rate
       on the sedan, 0.28 on the 4WDEV, against 0.112 and 0.145 with it.
    4. Sideslip-rate feedback on the rear steer, delta_r += k_beta_rate (r_m - a_y,m / v) +
       k_beta (-beta_hat): beta' = a_y / v - r < 0 in a left turn means the car rotates faster
       than it turns (oversteer); in-phase rear steer raises the rear lateral force and
       stops it. It uses the measured a_y and r, so it does not depend on the EKF's beta,
       which is least reliable exactly at saturation (with a biased mu the filter's beta error
       reaches several degrees; the tests and benchmark show it).
    5. Envelope-aware limits: the front angle is clipped to beta_hat + a r_hat / v +-
       front_margin alpha_f,sat (L3/L4): beyond saturation more front steer adds slip but no
       force, so the driver's excess steer is taken back by the overlay. The rear steer may
       not push the rear slip past rear_margin alpha_r,sat (L5/L6). With ``rear_release`` 0
       the limit never forces a rear angle of its own (zero rear steer is always allowed;
       the first release's rule: steering the rear out of saturation *below* alpha_r,sat
       would trade away rear force); with 1 the rear slip is held within rear_margin
       alpha_r,sat also when that needs counter-steer of the rear: past alpha_r,sat the brush
       force is flat, so with rear_margin >= 1 nothing is lost and the car stays in S_c.
       Saturation angles are
       estimated from the nominal loads, the measured a_x and the given mu.
    6. Yaw moment (4WDEV, seed 001's lateral-force-saturation pre-judgement): as the front
       approaches saturation (gate from ``front_gate`` to 1), M_z = I_z w (r_des - r_hat)
       takes over the yaw demand the front can no longer deliver, plus the same sideslip-rate
       damping as the rear steer.

    Stateless (P action around the feedforward), so it vectorizes over a batch and has no
    integrator to wind up at the limit. References: Abe, M., *Vehicle Handling Dynamics*,
    2nd ed., Butterworth-Heinemann 2015, ch. 8 (4WS, zero-sideslip control); van Zanten,
    A. T., "Bosch ESP systems: 5 years of experience", SAE 2000-01-1633 (sideslip-rate
    feedback, yaw target bounded by mu g / v); seed 000 §4, seed 001 §III.C.

    :param vehicle: nominal vehicle preset or parameters
    :param actuators: the env's actuator mode
    :param gains: controller gains
    """

    _kind = K.KIND_ANALYTIC

    def __init__(
        self, vehicle: str | VehicleParams = "sedan", actuators: str = "front_rear",
        gains: AnalyticGains | None = None,
    ) -> None:
        self.gains = gains or AnalyticGains()
        super().__init__(vehicle, actuators, self.gains.threshold)

    def _kernel_inputs(self) -> tuple[Any, ...]:
        return self.v_low, self.v_high, self.gains

    def _saturation_angles(
        self, mu: np.ndarray, ax: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(alpha_f,sat, alpha_r,sat) of the nominal vehicle at the measured a_x and the given
        friction (axle loads and drive/brake split as the ECU estimates them)."""
        v = self.vehicle
        fzf, fzr = axle_loads_array(v.mass, v.cg_to_front_axle, v.cg_to_rear_axle, v.cg_height, ax)
        split = np.where(ax >= 0, v.drive_split_front, v.brake_split_front)
        fx = v.mass * ax
        return (
            alpha_sat_array(fzf, split * fx, mu, v.tire.cornering_stiffness_front),
            alpha_sat_array(fzr, (1.0 - split) * fx, mu, v.tire.cornering_stiffness_rear),
        )

    def yaw_target(self, r_ref: np.ndarray, v: np.ndarray, mu: np.ndarray, ay_m: np.ndarray) -> np.ndarray:
        """Step 1: r_des, the driver's r_ref bounded by yaw_margin mu g / v and by
        (|a_y,m| + ay_slack mu g) / v [rad/s]."""
        g = self.gains
        r_cap = np.minimum(g.yaw_margin * mu * GRAVITY / v, (np.abs(ay_m) + g.ay_slack * mu * GRAVITY) / v)
        return np.clip(r_ref, -r_cap, r_cap)

    def _ff_slips(
        self, r_des: np.ndarray, v: np.ndarray, mu: np.ndarray, ax: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The axle slip angles (alpha_f, alpha_r) [rad] of the zero-sideslip steady state of
        r_des: linear, brush, or their ``ff_nonlinear`` blend."""
        g, veh = self.gains, self.vehicle
        a, b, m, l = veh.cg_to_front_axle, veh.cg_to_rear_axle, veh.mass, veh.wheelbase
        cf, cr = veh.tire.cornering_stiffness_front, veh.tire.cornering_stiffness_rear
        fyf = m * v * r_des * b / l
        fyr = m * v * r_des * a / l
        lin_f, lin_r = -fyf / cf, -fyr / cr
        if g.ff_nonlinear <= 0.0:
            return lin_f, lin_r
        fzf, fzr = axle_loads_array(m, a, b, veh.cg_height, ax)
        split = np.where(ax >= 0, veh.drive_split_front, veh.brake_split_front)
        capf = lateral_capacity_array(fzf, split * m * ax, mu)
        capr = lateral_capacity_array(fzr, (1.0 - split) * m * ax, mu)
        if veh.tire.model == "unitire":  # the vehicle's own tire curve, pure lateral slip
            e = veh.tire.curvature_factor
            nl_f = np.arctan(unitire_slip_for_force(fyf, capf / mu, mu, cf, e))
            nl_r = np.arctan(unitire_slip_for_force(fyr, capr / mu, mu, cr, e))
        else:
            nl_f, nl_r = brush_slip_for_force(fyf, capf, cf), brush_slip_for_force(fyr, capr, cr)
        k = g.ff_nonlinear
        return (1.0 - k) * lin_f + k * nl_f, (1.0 - k) * lin_r + k * nl_r

    def rear_command(
        self, beta: np.ndarray, r: np.ndarray, v: np.ndarray, df: np.ndarray, r_des: np.ndarray,
        beta_rate: np.ndarray, mu: np.ndarray, ax: np.ndarray, with_overlay: bool, yaw_feedback: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps 2 (rear part), 3 (rear yaw feedback), 4 and 5 (rear limit): the rear steer
        command [rad] for the estimated (beta, r, v), the front road-wheel angle ``df`` the
        driver (or a path follower) asks for, the yaw target, the measured sideslip rate
        a_y,m / v - r_m, the given friction and the measured a_x. Also returns the front gate
        (front utilization past ``front_gate``, 0..1). FourWSTrack-v0's TrackFollower uses the
        same law with ``yaw_feedback=False`` (a route's curvature is not a driver's yaw-rate
        demand: it steps at every arc entry, which the path follower's preview anticipates)."""
        g, veh = self.gains, self.vehicle
        a, b = veh.cg_to_front_axle, veh.cg_to_rear_axle
        afs, ars = self._saturation_angles(mu, ax)
        c_front = beta + a * r / v  # alpha_f = c_front - delta_f
        c_rear = beta - b * r / v  # alpha_r = c_rear - delta_r
        gate = np.clip((np.abs(c_front - df) / afs - g.front_gate) / max(1.0 - g.front_gate, 1e-6), 0.0, 1.0)
        w = mode_weight(v, self.v_low, self.v_high)
        dr_star = -b * r_des / v - self._ff_slips(r_des, v, mu, ax)[1]
        dr_star = np.where(dr_star * r_des < 0.0, dr_star * (1.0 - gate), dr_star)
        e_r = deadband(r_des - r, g.yaw_deadband)
        k_r = (g.k_yaw_rear_4ws if with_overlay else g.k_yaw_rear) if yaw_feedback else 0.0
        dr = w * dr_star - k_r * e_r
        dr = dr - g.k_beta_rate * beta_rate - g.k_beta * beta
        lo_s, hi_s = c_rear - g.rear_margin * ars, c_rear + g.rear_margin * ars
        rel = g.rear_release
        lo = rel * lo_s + (1.0 - rel) * np.minimum(lo_s, 0.0)
        hi = rel * hi_s + (1.0 - rel) * np.maximum(hi_s, 0.0)
        return np.clip(dr, lo, hi), gate

    def _commands(self, d: dict[str, np.ndarray]) -> np.ndarray:
        g, veh = self.gains, self.vehicle
        a, iz = veh.cg_to_front_axle, veh.yaw_inertia
        beta, r, v, dfd, mu = d["beta"], d["r"], d["vx"], d["dfd"], d["mu"]
        r_des = self.yaw_target(d["r_ref"], v, mu, d["ay_m"])
        beta_rate = d["ay_m"] / v - d["r_m"]
        has_overlay = bool(self._limits[L.A_OVERLAY] > 0 and L.A_OVERLAY in self.action_index)
        dr, gate = self.rear_command(beta, r, v, dfd, r_des, beta_rate, mu, d["ax"], has_overlay)
        # 2. feedforward (front part): zero-sideslip model matching of r_des, mode-weighted;
        # 3. yaw-rate feedback on the overlay; 5. the front limit
        e_r = deadband(r_des - r, g.yaw_deadband)
        df = dfd
        if has_overlay:
            w = mode_weight(v, self.v_low, self.v_high)
            df_star = a * r_des / v - self._ff_slips(r_des, v, mu, d["ax"])[0]
            afs, _ = self._saturation_angles(mu, d["ax"])
            c_front = beta + a * r / v
            df = dfd + w * (df_star - dfd) + g.k_yaw * e_r
            df = np.clip(df, c_front - g.front_margin * afs, c_front + g.front_margin * afs)
        cmd = np.zeros(v.shape + (3,))
        cmd[..., L.A_OVERLAY] = df - dfd
        cmd[..., L.A_REAR] = dr
        # 6. yaw moment
        if self._limits[L.A_MZ] > 0 and L.A_MZ in self.action_index:
            cmd[..., L.A_MZ] = iz * (
                gate * g.yaw_moment_bandwidth * e_r - g.yaw_moment_bandwidth * 0.5 * beta_rate
            )
        return cmd
