"""The ``algo_kwargs`` of an ``algo: es`` config (:class:`ESSettings`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fourws_gym.config import check_int, check_range, from_dict

__all__ = ["ESSettings", "settings"]


@dataclass(frozen=True)
class ESSettings:
    """ES settings: the ``algo_kwargs`` of an ``algo: es`` config.

    :param hidden: hidden tanh units of the residual MLP (0: a linear residual)
    :param pairs: antithetic pairs per generation (population 2 pairs + 1)
    :param episodes: training episodes every member drives per generation
    :param sigma: perturbation scale at the start (parameter units)
    :param sigma_end: linear decay of sigma to this at total_timesteps (None: constant)
    :param lr: Adam step size at the start
    :param lr_end: linear decay of lr to this at total_timesteps (None: constant)
    :param l2: decoupled weight decay on theta per generation (times lr)
    :param stats_episodes: base-controller episodes for the observation statistics
    :param cvar_fraction: a member's fitness is the mean over its worst ``cvar_fraction`` of
        the generation's episodes (conditional value at risk; 1: the mean over all), so that
        the search weighs the episodes where the car is near losing it
    :param ignore_observations: FourWS-v0 observation names (:data:`fourws_gym.spec.FOURWS_OBS`)
        the residual does not see: their scale is set to infinity, so their normalized input
        is exactly 0 (e.g. ``[beta_hat]``: the EKF's sideslip, which a friction drop throws off
        while the friction estimate lags)
    :param cvar_weight: weight of the worst-``cvar_fraction`` mean in a member's fitness, the
        rest on the mean over all episodes (1: CVaR alone), so that the search still sees the
        easy episodes, where the residual should leave the base alone
    :param residual_gate: (margin_full, margin_off): the residual is multiplied by
        clip((margin_off - m) / (margin_off - margin_full), 0, 1) of the observed envelope
        margin m (``envelope_margin_hat``, 1 - the largest estimated utilization): off far
        inside S_c (m >= margin_off), whole near its edge (m <= margin_full); None: no gate.
        Even in the mirror, so the residual stays mirror-symmetric
    :param innovation_gate: (innovation_off, innovation_full) [m/s^2], with ``residual_gate``:
        the gate also opens on the ECU's low-passed a_y innovation nu (``ay_innovation``),
        gate = max(margin gate, clip((abs(nu) - innovation_off) / (innovation_full -
        innovation_off), 0, 1)), so that right after a friction drop, while the friction
        estimate still lags and the observed margin even grows (the EKF explains the lost grip
        by a wrong sideslip), the residual acts; None: the margin gate alone
    :param yaw_error_gate: (error_off, error_full) [rad/s], with ``residual_gate``: the gate
        also opens on the gap between the driver's yaw-rate reference and the estimated yaw rate
        (observations ``yaw_rate_ref`` and ``yaw_rate_hat``), gate = max(..., clip((|r_ref -
        r| - error_off) / (error_full - error_off), 0, 1)), so that the residual can act while
        the driver reverses the steer and the car has not answered yet, still well inside S_c,
        where the margin gate is shut (the foresight bound on a sine with dwell is reached by
        moving the rear steer toward the new side before the car leaves S_c); None: off
    """

    hidden: int = 16
    pairs: int = 32
    episodes: int = 32
    sigma: float = 0.05
    sigma_end: float | None = None
    lr: float = 0.02
    lr_end: float | None = None
    l2: float = 0.0
    stats_episodes: int = 256
    cvar_fraction: float = 1.0
    ignore_observations: tuple[str, ...] = ()
    cvar_weight: float = 1.0
    residual_gate: tuple[float, float] | None = None
    innovation_gate: tuple[float, float] | None = None
    yaw_error_gate: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        from fourws_gym.spec import FOURWS_OBS_INNOVATION

        for name in self.ignore_observations:
            if name not in FOURWS_OBS_INNOVATION.names:
                raise ValueError(
                    f"ignore_observations: {name!r} is not an observation; valid: {list(FOURWS_OBS_INNOVATION.names)}"
                )
        check_int("hidden", self.hidden, 0, 1024)
        check_int("pairs", self.pairs, 1, 4096)
        check_int("episodes", self.episodes, 1, 4096)
        check_range("sigma", self.sigma, 0.0, 10.0, low_inclusive=False)
        check_range("lr", self.lr, 0.0, 10.0, low_inclusive=False)
        if self.sigma_end is not None:
            check_range("sigma_end", self.sigma_end, 0.0, 10.0, low_inclusive=False)
        if self.lr_end is not None:
            check_range("lr_end", self.lr_end, 0.0, 10.0)
        check_range("l2", self.l2, 0.0, 1.0)
        check_int("stats_episodes", self.stats_episodes, 1, 1 << 16)
        check_range("cvar_fraction", self.cvar_fraction, 0.0, 1.0, low_inclusive=False)
        check_range("cvar_weight", self.cvar_weight, 0.0, 1.0)
        _check_pair("residual_gate", self.residual_gate, ("margin_full", "margin_off"), -1.0, 1.0, "")
        for name, names, unit in (
            ("innovation_gate", ("innovation_off", "innovation_full"), " [m/s^2]"),
            ("yaw_error_gate", ("error_off", "error_full"), " [rad/s]"),
        ):
            pair = getattr(self, name)
            if pair is not None and self.residual_gate is None:
                raise ValueError(f"{name} needs residual_gate (it widens the margin gate)")
            _check_pair(name, pair, names, 0.0, 10.0, unit)

    @property
    def population(self) -> int:
        return 2 * self.pairs + 1


def settings(algo_kwargs: dict[str, Any], where: str = "algo_kwargs") -> ESSettings:
    """The validated :class:`ESSettings` of a config's ``algo_kwargs`` (unknown keys raise)."""
    return from_dict(ESSettings, algo_kwargs, where)


def _check_pair(
    name: str, pair: tuple[float, float] | None, names: tuple[str, str], low: float, high: float, unit: str
) -> None:
    """A gate's (lower, upper) pair: two values in [low, high], the first below the second."""
    if pair is None:
        return
    if len(pair) != 2:
        raise ValueError(f"{name}={pair!r} must be ({names[0]}, {names[1]}){unit}")
    check_range(f"{name}[0]", pair[0], low, high)
    check_range(f"{name}[1]", pair[1], low, high)
    if not pair[0] < pair[1]:
        raise ValueError(
            f"{name}={tuple(pair)!r} must be ({names[0]}, {names[1]}) with {names[0]} < {names[1]}"
        )
