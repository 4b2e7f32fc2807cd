"""FourWS-v0: four-wheel-steering stability control at the limit of grip."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fourws_gym import maneuvers as M
from fourws_gym.curriculum import Curriculum
from fourws_gym.envs.checks import check_action, check_seed, info_row_to_dict
from fourws_gym.params import EKFParams, SensorParams, VehicleParams
from fourws_gym.spec import ACTION_NAMES, ACTUATOR_MODES, OBS_LIMIT
from fourws_gym.task.core import FrictionEstimator, TaskCore
from fourws_gym.task.reward import RewardFunction, RewardWeights

__all__ = ["FourWSEnv"]


def check_render_size(render_size: object) -> tuple[int, int]:
    """(width, height) in pixels, each an integer in [64, 4096]."""
    ok = isinstance(render_size, Sequence) and not isinstance(render_size, str) and len(render_size) == 2
    if ok:
        sizes: list[Any] = list(render_size)  # type: ignore[call-overload]
        ok = all(isinstance(v, int | np.integer) and not isinstance(v, bool) and 64 <= v <= 4096 for v in sizes)
    if not ok:
        raise ValueError(
            f"render_size={render_size!r} must be (width, height) in pixels, each an integer in [64, 4096]"
        )
    return int(render_size[0]), int(render_size[1])  # type: ignore[index]


class FourWSEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A car is driven through a maneuver at the limit of tire grip. The driver steers the front
    wheels (a steering-wheel profile, or a path-following driver model); the agent is the
    four-wheel-steering stability controller. It commands the rear steer angle and, depending on
    ``actuators``, a bounded front-steer overlay and an active yaw moment (left/right drive-force
    difference of a four-wheel-drive EV). The plant is a 3-DOF vehicle (longitudinal, lateral,
    yaw) with nonlinear tires (brush or UniTire), load transfer and actuator dynamics; the agent
    sees what a production ECU has: Extended-Kalman-Filter estimates from noisy lateral
    acceleration and yaw-rate sensors. The goal is to keep the *true* state (sideslip beta, yaw
    rate r) inside the phase-plane stability envelope S_c (seed 000 §4) while the car still
    follows the driver's intended yaw rate.

    ```python
    import gymnasium as gym
    import fourws_gym  # noqa: F401  (or gym.make("fourws_gym:FourWS-v0"))
    env = gym.make("FourWS-v0", scenario="seed000_wet")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    ```

    ## Action Space

    ``Box(-1, 1, (n,), float32)``, scaled to each actuator's limit; values outside [-1, 1] are
    clipped, NaN/inf raise ``ValueError``. The actuator model (first-order lag, rate and angle
    limits of the vehicle preset) sits between the action and the tires.

    | actuators          | action components                                      |
    |--------------------|--------------------------------------------------------|
    | ``"rear"``         | rear steer                                             |
    | ``"front_rear"``   | front overlay, rear steer (default)                    |
    | ``"front_rear_yaw"`` | front overlay, rear steer, yaw moment (default vehicle ``"4wdev"``) |

    ## Observation Space

    ``Box(-5, 5, (16,), float32)`` (``(17,)`` with ``observe_innovation=True``), normalized,
    each component clipped to its bound:

    | Num | Observation                                   | Scale / unit              |
    |-----|-----------------------------------------------|---------------------------|
    | 0   | EKF sideslip beta_hat                         | / 10 deg                  |
    | 1   | EKF yaw rate r_hat                            | / 1 rad/s                 |
    | 2   | EKF speed vx_hat                              | / 40 m/s                  |
    | 3   | measured lateral acceleration                 | / 10 m/s^2                |
    | 4   | measured yaw rate                             | / 1 rad/s                 |
    | 5   | driver's front road-wheel angle               | / 0.15 rad                |
    | 6   | current rear steer angle                      | / rear limit              |
    | 7   | current front overlay (0 if not commanded)    | / overlay limit           |
    | 8   | current yaw moment of the actuator (0 if none) | / yaw-moment limit       |
    | 9   | driver's intended yaw rate r_ref              | / 1 rad/s                 |
    | 10  | front utilization alpha_f / alpha_f,sat       | estimated, signed         |
    | 11  | rear utilization alpha_r / alpha_r,sat        | estimated, signed         |
    | 12  | yaw utilization r / r_max                     | estimated, signed         |
    | 13  | envelope margin 1 - max(abs(10..12))          | estimated, clipped <= 1   |
    | 14  | friction value the controller is given        | [-]                       |
    | 15  | measured longitudinal acceleration            | / 10 m/s^2                |
    | 16  | EKF a_y innovation, low-passed over 0.1 s (only with ``observe_innovation``) | / 1 m/s^2 |

    Components 6-8 are the actuators' own outputs (after lag and rate limit; info ``delta_r``,
    ``front_overlay``, ``yaw_moment_actuator``), in [-1, 1]. Info ``yaw_moment`` is the moment
    the tires deliver to the body instead: on a two-track vehicle M_D of seed 001 eq. 8, which
    also holds the moment of drive forces that unequal wheel loads let the tires deliver
    unequally (not bounded by the actuator, not known to the ECU).
    Components 10-13 use the EKF estimate, the nominal vehicle and the given friction. The given
    friction (``friction_estimator``, :class:`~fourws_gym.task.FrictionEstimator`):
    ``"estimate"`` (default) follows the true value through a 0.3 s lag with a per-episode
    relative bias uniform in +-5 % (a road-friction estimator; lag and bias are settings);
    ``"true"``: exact; ``"nominal"``: always its ``nominal`` value (``mu_observation`` and
    ``mu_nominal`` are the short form). The EKF gets the same friction and the nominal
    vehicle (:mod:`fourws_gym.instrumented`). r_ref is the linear 2-DOF model (seed 001
    eq. 12, nominal parameters) driven by the driver's steer, saturated at
    mu_given g / vx_hat. ``observe_true_state=True`` swaps the true (beta, r, vx) in for the EKF
    estimate (ablation). ``observe_innovation=True`` appends the EKF's lateral-acceleration
    innovation (measured a_y minus the filter's prediction before its update; info
    ``ay_innovation_raw``) through a 0.1 s low-pass (info ``ay_innovation``): it stays near its
    noise while the filter's model holds and jumps when the tires suddenly give less than the
    given friction allows, before the friction estimate follows. Names, scales and mirror signs:
    :data:`fourws_gym.spec.FOURWS_OBS` (:data:`~fourws_gym.spec.FOURWS_OBS_INNOVATION`).

    ## Rewards

    The reward is replaceable: ``reward=`` takes a :class:`~fourws_gym.task.RewardFunction`
    (named terms over the info row, see :mod:`fourws_gym.task.reward`); it is used in
    training too. The default, :class:`~fourws_gym.task.StabilityReward`, is computed per
    step from the true state and the true envelope (weights in :class:`RewardWeights`, every
    term in ``info["reward_terms"]``)::

        alive     = violation + tracking + sideslip + effort + rate weights (constant)
        inside    = w_inside                               if (beta, r) in S_c
        violation = -w_violation min(max(-margin, 0), clip) / clip
        tracking  = -w_tracking min(((r - r_ref) / (tracking_scale r_max))^2, 1)   r_ref saturated at r_max
        sideslip  = -w_sideslip min((beta / sideslip_scale)^2, 1)
        effort    = -w_effort mean(action^2)
        rate      = -w_rate mean(((action - previous action) / 2)^2)
        termination = -w_termination on spin-out or stall

    Every per-step term is bounded, the sum lies in [0, alive + inside] before the one-off
    termination penalty. Following the driver scores better than cancelling the driver's steer
    (the tracking term), and leaving S_c is penalized by depth but not ended: ``info["cost"]``
    is 1.0 outside S_c for safe-RL methods.

    ## Starting State

    Driving straight at the maneuver's initial speed, all actuators at zero, EKF initialized at
    (0, 0, v0). ``scenario="random"`` (default) draws a new training maneuver per episode from
    the :class:`Curriculum` and, with ``randomize_vehicle`` (default on for random scenarios),
    perturbs the plant (mass, inertia, CoG, cornering stiffness); fixed scenarios are in
    :mod:`fourws_gym.scenarios`.

    ## Episode End

    Termination: |beta| > ``spin_beta_limit`` (spin-out) or v_x below the model's minimum
    speed. Truncation: the maneuver's duration (6 s for random scenarios). No TimeLimit wrapper
    is needed.

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | ``vehicle`` | ``None`` | ``"sedan"``, ``"4wdev"``, YAML path or ``VehicleParams`` (None: see below) |
    | ``scenario`` | ``"random"`` | ``"random"``, a name in ``scenarios.SCENARIOS``, a ``Maneuver``, or a dict |
    | ``actuators`` | ``"front_rear"`` | ``"rear"``, ``"front_rear"``, ``"front_rear_yaw"`` |
    | ``dt`` | 0.01 | control step [s] |
    | ``substeps`` | 1 | RK4 substeps per control step (h = dt; converged to < 3e-6, see tests) |
    | ``sensors`` | ``SensorParams()`` | sensor noise (dict or dataclass) |
    | ``ekf`` | ``EKFParams()`` | EKF Q, R, P0 (dict or dataclass) |
    | ``mu_observation`` | ``"estimate"`` | ``"estimate"``, ``"true"``, ``"nominal"`` |
    | ``mu_nominal`` | 1.0 | friction given with ``"nominal"`` |
    | ``friction_estimator`` | ``None`` | ``FrictionEstimator`` or dict (mode, lag_s, bias, nominal) |
    | ``observe_true_state`` | False | true state instead of the EKF estimate |
    | ``randomize_vehicle`` | ``None`` | plant randomization (None: on for ``"random"``) |
    | ``reward_weights`` | ``RewardWeights()`` | weights of the default reward (dict or dataclass) |
    | ``reward`` | ``None`` | a ``RewardFunction`` (or function) replacing the default reward |
    | ``curriculum`` | ``Curriculum()`` | dict or dataclass |
    | ``spin_beta_limit`` | 15 deg | spin-out sideslip [rad] |
    | ``plant`` | ``None`` | the vehicle that drives, when it differs from the ``vehicle`` the ECU knows |
    | ``observe_innovation`` | False | append the low-passed EKF a_y innovation to the observation |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` or ``"human"`` |
    | ``render_size`` | (960, 540) | frame size [px] |

    ``vehicle=None`` is ``"4wdev"`` for ``actuators="front_rear_yaw"`` (the sedan has no
    yaw-moment actuator), else ``"sedan"``. ``vehicle`` is the nominal vehicle the ECU (EKF,
    observation, reference model) and the controllers know; ``plant`` (default: the same)
    is the one that drives, for model-mismatch studies (the curriculum's randomization is
    applied on top of it). A time-series scenario is a dict with ``t_s`` and
    ``steering_wheel_deg`` arrays, and optionally ``speed_kmh`` and ``mu`` (scalars or arrays on
    ``t_s``) and ``duration`` [s]. Unknown arguments raise ``TypeError`` listing the valid
    ones; invalid values raise ``ValueError`` naming the argument and the valid values.

    ## Version History

    * v0: initial release (the reward, the friction estimator, the info columns
      ``ay_measured`` ... ``ay_innovation`` and the opt-in ``observe_innovation`` were added
      without changing the default dynamics or observation); observation 8 is the yaw-moment
      actuator's output (info ``yaw_moment_actuator``), it was the two-track body moment M_D
      (info ``yaw_moment``), which could leave the declared Box; every component is clipped to
      its bound (the sedan's observations are unchanged); ``VehicleParams.road_wheel_angle_max``
      (default 45 deg) bounds the driver's front road-wheel angle.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(
        self,
        vehicle: str | VehicleParams | None = None,
        scenario: str | M.Maneuver | Mapping[str, Any] = "random",
        actuators: str = "front_rear",
        dt: float = 0.01,
        substeps: int = 1,
        sensors: SensorParams | Mapping[str, Any] | None = None,
        ekf: EKFParams | Mapping[str, Any] | None = None,
        mu_observation: str = "estimate",
        mu_nominal: float = 1.0,
        friction_estimator: FrictionEstimator | Mapping[str, Any] | None = None,
        observe_true_state: bool = False,
        randomize_vehicle: bool | None = None,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        reward: RewardFunction | Callable[..., Mapping[str, np.ndarray]] | None = None,
        curriculum: Curriculum | Mapping[str, Any] | None = None,
        spin_beta_limit: float = math.radians(15.0),
        plant: str | VehicleParams | None = None,
        observe_innovation: bool = False,
        render_mode: str | None = None,
        render_size: Sequence[int] = (960, 540),
        **unknown: Any,
    ) -> None:
        self._renderer: Any = None  # first: close() must work after a failed init
        if unknown:
            params = inspect.signature(type(self).__init__).parameters
            valid = sorted(p for p in params if p not in ("self", "unknown"))
            raise TypeError(f"{type(self).__name__}: unknown argument(s) {sorted(unknown)}; valid: {valid}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not valid; valid: {self.metadata['render_modes']}"
            )
        self.render_size = check_render_size(render_size)
        self.core = TaskCore(
            1, vehicle, scenario, actuators, dt, substeps, sensors, ekf, mu_observation,
            mu_nominal, friction_estimator, observe_true_state, randomize_vehicle, reward_weights,
            reward, curriculum, spin_beta_limit, plant, observe_innovation,
        )
        self.render_mode = render_mode
        n_act = len(ACTUATOR_MODES[actuators])
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, self.core.obs.shape[1:], dtype=np.float32)
        self.action_names = tuple(ACTION_NAMES[int(i)] for i in self.core.action_index)
        self.metadata = {**self.metadata, "render_fps": int(round(min(30.0, 1.0 / self.core.dt)))}
        self._n_act = n_act
        self._autoreset = np.zeros(1, dtype=np.bool_)
        self._mask = np.ones(1, dtype=np.bool_)
        self._key_set = False
        self._last_info: dict[str, Any] = {}
        self._needs_reset = True

    @property
    def vehicle(self) -> VehicleParams:
        """The nominal vehicle."""
        return self.core.vehicle

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(f"options: unknown key(s) {sorted(options)}; FourWS-v0 takes none")
        core = self.core
        if seed is not None:
            core.set_keys(np.array([seed], dtype=np.int64))
            self._key_set = True
        elif not self._key_set:
            core.set_keys(self.np_random.integers(0, 2**61, size=1, dtype=np.int64))
            self._key_set = True
        else:
            core.episode += 1
        core.reset(self._mask)
        self._needs_reset = False
        info = info_row_to_dict(core.info[0], core.rew[0], core.reward_names)
        self._last_info = info
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return core.obs[0].astype(np.float32), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ended)")
        a = check_action(action, self._n_act, None, clip=False)
        core = self.core
        core.step(a[None, :], self._autoreset)
        obs = core.obs[0].astype(np.float32)
        terminated = bool(core.terminated[0])
        truncated = bool(core.truncated[0])
        self._needs_reset = terminated or truncated
        info = info_row_to_dict(core.info[0], core.rew[0], core.reward_names)
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs, float(core.reward[0]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from fourws_gym.rendering import PhasePlaneRenderer

            self._renderer = PhasePlaneRenderer(self.vehicle, self.render_size, self.render_mode)
            self._renderer.reset()
        return self._renderer.draw(self._last_info)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
