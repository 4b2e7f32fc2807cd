"""Batched task state and configuration behind FourWS-v0 and its vector env (no gymnasium).

:class:`TaskCore` validates the env arguments, owns the arrays of N envs and calls the task
kernel (:mod:`fourws_gym.task.kernel`); for a reward other than the built-in
:class:`~fourws_gym.task.reward.StabilityReward` it computes the reward terms in Python after
the kernel. The Gymnasium adapters (:mod:`fourws_gym.envs`) are thin layers over it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from fourws_gym import instrumented as V
from fourws_gym import maneuvers as M
from fourws_gym.config import build, check_choice, check_int, check_range, to_dict
from fourws_gym.curriculum import NCU, Curriculum
from fourws_gym.params import EKFParams, SensorParams, VehicleParams, load_vehicle
from fourws_gym.physics import layout as L
from fourws_gym.physics.common import H_RHO_MAX, MAX_INTERNAL_STEPS, fastest_mode_rate
from fourws_gym.scenarios import SCENARIOS, check_steering_reach, make_scenario, maneuver_from_series
from fourws_gym.spec import ACTUATOR_MODES, MU_OBSERVATION_MODES
from fourws_gym.task import kernel as K
from fourws_gym.task.reward import RewardFunction, RewardWeights, StabilityReward, as_reward

__all__ = ["PARALLEL_MIN_ENVS", "FrictionEstimator", "TaskCore"]

# From this many sub-envs on, a step runs on numba's threads (``numba.set_num_threads`` or
# ``NUMBA_NUM_THREADS`` choose how many; the results do not depend on it); below it, the
# threads' start-up costs more than they save.
PARALLEL_MIN_ENVS = 256


@dataclass(frozen=True)
class FrictionEstimator:
    """The road-friction value the ECU (EKF, observation, controllers) is given.

    :param mode: ``"estimate"`` (default: a road-friction estimator that follows the true
        value through a first-order lag with a per-episode relative bias), ``"true"`` (exact),
        ``"nominal"`` (always ``nominal``)
    :param lag_s: time constant of the estimate's lag [s]
    :param bias: half-range of the per-episode relative bias, drawn uniformly in +-bias [-]
    :param nominal: the value given in ``"nominal"`` mode [-]
    """

    mode: str = "estimate"
    lag_s: float = 0.3
    bias: float = 0.05
    nominal: float = 1.0

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, MU_OBSERVATION_MODES)
        check_range("lag_s", self.lag_s, 1.0e-3, 10.0)
        check_range("bias", self.bias, 0.0, 0.5)
        check_range("nominal", self.nominal, 0.05, 1.5)


def check_integrable(vehicle: VehicleParams, dt: float, curriculum: Curriculum | None) -> None:
    """Refuse a vehicle whose fastest body mode would need more than MAX_INTERNAL_STEPS
    integration steps per control step ``dt`` at its minimum speed (with the worst plant
    perturbation of ``curriculum``, given only when the plant is randomized, which also
    bounds its CoG shift): a clear error instead of a blow-up."""
    m, iz, c = 1.0, 1.0, 1.0
    if curriculum is not None:
        m = 1.0 - curriculum.randomize_mass
        iz = 1.0 - curriculum.randomize_inertia
        c = 1.0 + curriculum.randomize_stiffness
    if curriculum is not None and curriculum.randomize_cg >= min(vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle):
        raise ValueError(
            f"curriculum.randomize_cg={curriculum.randomize_cg} m would move the CoG of vehicle {vehicle.name!r} "
            f"past an axle (cg_to_front_axle={vehicle.cg_to_front_axle}, cg_to_rear_axle={vehicle.cg_to_rear_axle} m): "
            f"it must be below both"
        )
    t = vehicle.tire
    rate = fastest_mode_rate.py_func(
        vehicle.mass * m, vehicle.yaw_inertia * iz, vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle,
        t.cornering_stiffness_front * c, t.cornering_stiffness_rear * c, vehicle.min_speed,
    )
    need = dt * rate / H_RHO_MAX
    if need > MAX_INTERNAL_STEPS:
        raise ValueError(
            f"vehicle {vehicle.name!r} cannot be integrated stably: its fastest body mode at min_speed="
            f"{vehicle.min_speed} m/s has a rate of {rate:.3g} 1/s (mass={vehicle.mass}, yaw_inertia="
            f"{vehicle.yaw_inertia}, cornering stiffness {t.cornering_stiffness_front:g}/"
            f"{t.cornering_stiffness_rear:g} N/rad), which needs {need:.0f} integration steps per dt={dt} s; "
            f"at most {MAX_INTERNAL_STEPS} are allowed: raise the yaw inertia or mass, lower the stiffness, "
            f"raise min_speed or lower dt"
        )


def _bool(name: str, value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name}={value!r} must be True or False")
    return bool(value)


class TaskCore:
    """N environments' arrays and the calls into :mod:`fourws_gym.task.kernel`.

    See :class:`fourws_gym.envs.FourWSEnv` for the meaning of the arguments.
    """

    def __init__(
        self,
        num_envs: int,
        vehicle: str | VehicleParams | Sequence[str | VehicleParams] | None,
        scenario: str | M.Maneuver | Mapping[str, Any] | Sequence[str | M.Maneuver],
        actuators: str,
        dt: float,
        substeps: int,
        sensors: SensorParams | Mapping[str, Any] | None,
        ekf: EKFParams | Mapping[str, Any] | None,
        mu_observation: str,
        mu_nominal: float,
        friction_estimator: FrictionEstimator | Mapping[str, Any] | None,
        observe_true_state: bool,
        randomize_vehicle: bool | None,
        reward_weights: RewardWeights | Mapping[str, float] | None,
        reward: RewardFunction | Callable[..., Mapping[str, np.ndarray]] | None,
        curriculum: Curriculum | Mapping[str, Any] | None,
        spin_beta_limit: float,
        plant: str | VehicleParams | None = None,
        observe_innovation: bool = False,
    ) -> None:
        n = check_int("num_envs", num_envs, 1, 1 << 24)
        self.num_envs = n
        self.actuators = check_choice("actuators", actuators, ACTUATOR_MODES)
        self.action_index = np.array(ACTUATOR_MODES[actuators], dtype=np.intp)
        check_choice("mu_observation", mu_observation, MU_OBSERVATION_MODES)
        self.dt = check_range("dt", dt, 1.0e-3, 0.1)
        self.substeps = check_int("substeps", substeps, 1, 100)
        check_range("spin_beta_limit", spin_beta_limit, 0.01, 0.6, low_inclusive=False)
        check_range("mu_nominal", mu_nominal, 0.05, 1.5)
        observe_true_state = _bool("observe_true_state", observe_true_state)
        self.observe_innovation = _bool("observe_innovation", observe_innovation)
        if randomize_vehicle is not None:
            randomize_vehicle = _bool("randomize_vehicle", randomize_vehicle)
        self.sensors = build(SensorParams, sensors, "sensors")
        self.ekf = build(EKFParams, ekf, "ekf")
        self.curriculum = build(Curriculum, curriculum, "curriculum")
        fe = build(FrictionEstimator, friction_estimator, "friction_estimator")
        if friction_estimator is None:
            fe = FrictionEstimator(mode=mu_observation, nominal=float(mu_nominal))
        elif mu_observation != "estimate" or float(mu_nominal) != 1.0:
            raise ValueError(
                "give the friction the ECU gets either as friction_estimator=... or as "
                "mu_observation/mu_nominal, not both"
            )
        self.friction_estimator = fe
        rew = as_reward(reward, reward_weights)
        if isinstance(rew, StabilityReward):
            rew = StabilityReward(rew.weights)
            rew.n_used = float(len(self.action_index))
        self.reward_fn = rew
        self.reward_names: tuple[str, ...] = tuple(rew.names)

        # vehicles
        default = "4wdev" if actuators == "front_rear_yaw" else "sedan"
        if isinstance(vehicle, list | tuple):
            if len(vehicle) != n:
                raise ValueError(f"vehicle list has {len(vehicle)} entries for {n} envs")
            vehicles = [load_vehicle(v) for v in vehicle]
        else:
            vehicles = [load_vehicle(default if vehicle is None else vehicle)] * n  # type: ignore[arg-type]
        if actuators == "front_rear_yaw":
            for v in vehicles:
                if not v.has_yaw_moment:
                    raise ValueError(
                        f"actuators='front_rear_yaw' needs a vehicle with a yaw-moment actuator "
                        f"(actuators.yaw_moment_max > 0); vehicle {v.name!r} has none (try vehicle='4wdev')"
                    )
        self.vehicles = vehicles
        self.vehicle = vehicles[0]
        self.random = isinstance(scenario, str) and scenario == "random"
        self.randomize_vehicle = self.random if randomize_vehicle is None else randomize_vehicle
        if self.randomize_vehicle and not self.random:
            raise ValueError("randomize_vehicle=True needs scenario='random'")
        # the curriculum's plant perturbations only where they are applied
        perturbed = self.curriculum if self.randomize_vehicle else None
        for v in {id(v): v for v in vehicles}.values():
            check_integrable(v, self.dt, perturbed)

        # scenarios
        if self.random:
            maneuvers: list[M.Maneuver | None] = [None] * n
        elif isinstance(scenario, list | tuple):
            if len(scenario) != n:
                raise ValueError(f"scenario list has {len(scenario)} entries for {n} envs")
            maneuvers = [self._maneuver(s, v) for s, v in zip(scenario, vehicles)]
        else:
            maneuvers = [self._maneuver(scenario, v) for v in vehicles]
        self.plant = None if plant is None else load_vehicle(plant)
        checked: set[tuple[int, int]] = set()
        for m, v in zip(maneuvers, vehicles):
            for veh, role in ((v, "vehicle"), (self.plant, "plant")):
                if m is not None and veh is not None and (id(m), id(veh)) not in checked:
                    checked.add((id(m), id(veh)))
                    check_steering_reach(m, veh, self.dt, role)
        self.maneuvers = maneuvers
        tlen = max([2] + [m.table_length for m in maneuvers if m is not None])
        self.template = np.zeros((n, M.NSC))
        self.tab = np.zeros((n, 3, tlen))
        for i, m in enumerate(maneuvers):
            if m is not None:
                self.template[i], self.tab[i] = m.to_arrays(tlen)
        self.pn = np.ascontiguousarray(np.stack([v.to_array() for v in vehicles]))
        if self.plant is not None:
            check_integrable(self.plant, self.dt, perturbed)
            self.pb = np.ascontiguousarray(np.stack([self.plant.to_array()] * n))
        else:
            self.pb = self.pn.copy()
        self.p = self.pb.copy()
        self.cfg = np.zeros(K.NCFG)
        self.cfg[K.C_BETA_LIMIT] = float(spin_beta_limit)
        self.cfg[K.C_TRUE_STATE] = 1.0 if observe_true_state else 0.0
        for idx, slot in ((L.A_OVERLAY, K.C_USE_OV), (L.A_REAR, K.C_USE_REAR), (L.A_MZ, K.C_USE_MZ)):
            self.cfg[slot] = 1.0 if idx in self.action_index else 0.0
        self.cfg[K.C_RANDOM] = 1.0 if self.random else 0.0
        self.cfg[K.C_BUILTIN_REWARD] = 1.0 if rew.builtin else 0.0
        self.cu = self.curriculum.to_array(self.randomize_vehicle)
        assert self.cu.shape == (NCU,)
        self.vc = V.vehicle_config(
            self.dt, self.substeps, self.sensors, self.ekf, fe.mode, fe.nominal, fe.bias, fe.lag_s
        )
        self.rw = rew.weight_row if isinstance(rew, StabilityReward) else np.zeros(1)
        self.observe_true_state = observe_true_state
        self.spin_beta_limit = float(spin_beta_limit)

        # state
        self.key = np.zeros(n, dtype=np.int64)
        self.episode = np.zeros(n, dtype=np.int64)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.scen = self.template.copy()
        self.x = np.zeros((n, L.NX))
        self.act = np.zeros((n, L.NA))
        self.xh = np.zeros((n, 4))
        self.P = np.zeros((n, 4, 4))
        self.ecu = np.zeros((n, V.NE))
        self.aux = np.zeros((n, K.NAUX))
        self.out = np.zeros((n, L.NO))
        self.env = np.zeros((n, V.NV))
        self.obs = np.zeros((n, K.NOBS + (1 if self.observe_innovation else 0)))
        self.info = np.zeros((n, K.NINFO))
        self.rew = np.zeros((n, len(self.reward_names)))
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.cmd = np.zeros((n, 3))
        self._all_active = np.ones(n, dtype=np.bool_)

    @staticmethod
    def _maneuver(s: object, vehicle: VehicleParams) -> M.Maneuver:
        if isinstance(s, M.Maneuver):
            return s
        if isinstance(s, str):
            if s == "random":
                raise ValueError("scenario='random' cannot be mixed with fixed scenarios")
            return make_scenario(s, vehicle)
        if isinstance(s, Mapping):
            return maneuver_from_series(s)
        raise ValueError(
            f"scenario={s!r} must be 'random', a name in {sorted(SCENARIOS)}, a Maneuver or a "
            f"dict of time series"
        )

    # ---- operations ----------------------------------------------------------------------
    def set_keys(self, keys: np.ndarray) -> None:
        """Seed keys per env; resets the episode counters."""
        self.key[:] = keys
        self.episode[:] = 0

    def reset(self, mask: np.ndarray) -> None:
        """Reset the masked envs (their ``episode`` counters must be set by the caller).

        Info and reward-term rows are fresh arrays (earlier ones handed out stay valid); the
        rows of envs not reset keep their last values."""
        self.info = self.info.copy()
        self.rew = self.rew.copy()
        K.env_reset(
            mask, self.key, self.episode, self.step_count, self.scen, self.tab, self.template,
            self.p, self.pb, self.pn, self.cfg, self.cu, self.vc, self.x, self.act, self.xh, self.P,
            self.ecu, self.aux, self.out, self.env, self.obs, self.info, self.rew,
        )

    def step(self, action: np.ndarray, autoreset: np.ndarray, active: np.ndarray | None = None) -> None:
        """Advance all envs (or the ``active`` ones: the others keep their state, info and
        reward-term rows, and get reward 0 and terminated/truncated False); ``action`` is (N,
        n_actions), validated (finite), clipped to [-1, 1] here; envs flagged in ``autoreset``
        reset instead (NEXT_STEP)."""
        self.cmd[:, self.action_index] = action
        builtin = self.reward_fn.builtin
        if active is not None and not builtin:
            raise ValueError("stepping a subset of the sub-envs needs the built-in reward (StabilityReward)")
        prev = None if builtin else self.aux[:, K.X_PREV_A : K.X_PREV_A + 3].copy()
        if active is None:
            active = self._all_active
            self.info = np.empty((self.num_envs, K.NINFO))
            self.rew = np.zeros((self.num_envs, len(self.reward_names))) if not builtin else np.empty_like(self.rew)
        else:
            self.info = self.info.copy()
            self.rew = self.rew.copy()
            idle = ~active
            self.reward[idle] = 0.0
            self.terminated[idle] = False
            self.truncated[idle] = False
        parallel = self.num_envs >= PARALLEL_MIN_ENVS and numba.get_num_threads() > 1
        kernel = K.env_step_parallel if parallel else K.env_step
        finite = kernel(
            self.cmd, autoreset, active, self.key, self.episode, self.step_count, self.scen, self.tab,
            self.template, self.p, self.pb, self.pn, self.cfg, self.cu, self.vc, self.rw, self.x, self.act,
            self.xh, self.P, self.ecu, self.aux, self.out, self.env, self.obs, self.info, self.rew,
            self.reward, self.terminated, self.truncated,
        )
        if not finite:
            self._raise_non_finite()
        if not builtin:
            assert prev is not None
            self._python_reward(prev, autoreset)

    def copy_rows(self, src: np.ndarray, dst: np.ndarray) -> None:
        """Sub-env ``src[k]``'s whole state into sub-env ``dst[k]`` (seed key, episode and step
        counters, scenario, plant, vehicle, actuator, EKF, task and output rows): from then on
        ``dst[k]`` continues exactly as ``src[k]`` would."""
        src = np.asarray(src, dtype=np.intp)
        dst = np.asarray(dst, dtype=np.intp)
        for name in (*self.STATE_ARRAYS, "pn", "template"):
            arr = getattr(self, name)
            arr[dst] = arr[src]
        for i, j in zip(src.tolist(), dst.tolist()):
            self.vehicles[j] = self.vehicles[i]

    def _raise_non_finite(self) -> None:
        """Name the first sub-env, its step and its first non-finite quantity."""
        bad = ~(np.isfinite(self.obs).all(axis=1) & np.isfinite(self.reward))
        i = int(np.flatnonzero(bad)[0])
        cols = [n for j, n in enumerate(K.INFO_NAMES) if not np.isfinite(self.info[i, j])]
        what = cols[0] if cols else ("reward" if not np.isfinite(self.reward[i]) else "observation")
        raise FloatingPointError(
            f"sub-env {i} (episode {int(self.episode[i])}, step {int(self.step_count[i])}, vehicle "
            f"{self.vehicles[i].name!r}) produced a non-finite {what}"
            f" (non-finite info: {cols})" + "; please report this with the env arguments"
        )

    def info_columns(self, info: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The info matrix as columns by name (views)."""
        cols = self.info if info is None else info
        return {name: cols[:, j] for j, name in enumerate(K.INFO_NAMES)}

    def _python_reward(self, prev: np.ndarray, autoreset: np.ndarray) -> None:
        terms = self.reward_fn.terms(self.info_columns(), self.cmd.copy(), prev, self.terminated.copy())
        if not self.reward_names:  # a plain function: its first call fixes the names
            self.reward_names = tuple(self.reward_fn.names or terms)
            self.rew = np.zeros((self.num_envs, len(self.reward_names)))
        if not isinstance(terms, Mapping) or set(terms) != set(self.reward_names):
            got = sorted(terms) if isinstance(terms, Mapping) else type(terms).__name__
            raise ValueError(
                f"reward {type(self.reward_fn).__name__}: terms() returned {got}, expected the "
                f"terms {list(self.reward_names)}"
            )
        rew = np.zeros((self.num_envs, len(self.reward_names)))
        for j, name in enumerate(self.reward_names):
            v = np.broadcast_to(np.asarray(terms[name], dtype=np.float64), (self.num_envs,))
            if not np.all(np.isfinite(v)):
                i = int(np.flatnonzero(~np.isfinite(v))[0])
                raise ValueError(f"reward term {name!r} is {float(v[i])!r} in sub-env {i} (must be finite)")
            rew[:, j] = v
        rew[autoreset] = 0.0  # NEXT_STEP reset rows: no reward
        self.rew = rew
        self.reward[:] = rew.sum(axis=1)

    STATE_ARRAYS = (
        "key", "episode", "step_count", "scen", "tab", "p", "x", "act", "xh", "P", "ecu", "aux", "out",
        "env", "obs", "info", "rew", "reward", "terminated", "truncated", "cmd", "pb",
    )

    def get_state(self) -> dict[str, Any]:
        """Everything that changes while the envs run (copies): with :meth:`set_state` a core
        built with the same arguments continues exactly where this one is (checkpoints)."""
        state: dict[str, Any] = {name: getattr(self, name).copy() for name in self.STATE_ARRAYS}
        state["reward_names"] = self.reward_names
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result (shapes must match this core's)."""
        for name in self.STATE_ARRAYS:
            have = getattr(self, name)
            new = np.asarray(state[name])
            if name in ("p", "pb") and new.ndim == 2 and new.shape[1] == L.P_DFMAX == have.shape[1] - 1:
                # a state saved before the parameter row had road_wheel_angle_max (its last
                # column): this env's own value, as the vehicles it was built with give it
                new = np.concatenate([new, have[:, L.P_DFMAX :]], axis=1)
            if name not in ("info", "rew", "tab") and new.shape != have.shape:
                raise ValueError(f"env state: {name} has shape {new.shape}, this env has {have.shape}")
            setattr(self, name, new.astype(have.dtype, copy=True))
        self.reward_names = tuple(state["reward_names"])

    def options_dict(self) -> dict[str, Any]:
        """The resolved configuration (for run directories and reports)."""
        return {
            "num_envs": self.num_envs,
            "vehicle": self.vehicle.name,
            "actuators": self.actuators,
            "dt": self.dt,
            "substeps": self.substeps,
            "randomize_vehicle": self.randomize_vehicle,
            "reward": self.reward_fn.describe(),
            "curriculum": to_dict(self.curriculum),
            "sensors": to_dict(self.sensors),
            "ekf": to_dict(self.ekf),
            "friction_estimator": to_dict(self.friction_estimator),
        }

