"""The EKF's sideslip error when the plant's cornering stiffness differs from the ECU's model.

    fourws ekf-mismatch [--seeds 3] [--vehicle sedan] [--friction true|estimate]
                                  [--filter adaptive|fixed|previous] [--theta] [--tune]
                                  [--curriculum N]

The ECU's EKF uses the nominal vehicle; the plant (``FourWSEnv(plant=...)``) has both axles'
cornering stiffness scaled by 0.8, 1.0 and 1.2. The test set: sines from the linear range to
the limit (60-100 km/h, 2-8 m/s^2 peak), ISO 7401 step steer, the ISO 3888-2 lane change,
FMVSS 126 at 5 A, the seed 000 steps and a low-friction sine. The car is driven without rear
steer (PassiveFWS). The friction the ECU is given is the true one by default, so that the
stiffness mismatch is the only model error; ``--friction estimate`` gives it the friction
estimator's value instead (0.3 s lag, +-5 % per-episode bias). Prints the beta RMSE [deg]
(true beta vs beta_hat, over the whole maneuver, mean over the noise seeds) per maneuver and
stiffness factor.

The EKF adapts a cornering-stiffness scale theta (``EKFParams.stiffness_process_noise_std``);
``--filter fixed`` runs the fixed-stiffness filter (noise 0) with today's other noise,
``--filter previous`` the filter as it was before the adaptation (fixed stiffness, beta
process noise 2e-3: bit for bit the former 3-state filter); ``--theta`` adds a table of
theta at the end of each maneuver (its spread over the noise seeds in brackets).
``--tune`` prints instead the grid the filter's noise defaults were chosen on (beta's process
noise, theta's process noise and initial std): sines of the training curriculum's kind
(:func:`tuning_set`), not the test set; ``--curriculum N`` the beta RMSE over N episodes of
the training curriculum itself (randomized plant, each axle's stiffness on its own).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

import fourws_gym as fw
from agents.common.cli import add_seeds, add_vehicle, parser, run_main
from fourws_gym import maneuvers as M
from fourws_gym.evaluation import rollout
from fourws_gym.physics.common import GRAVITY
from fourws_gym.scenarios import steer_for_lateral_accel_deg

FACTORS = (0.8, 1.0, 1.2)
FRICTION_MODES = ("true", "estimate")
# the filter before the stiffness adaptation, exactly (zero stiffness noise: the 3-state filter)
PREVIOUS = fw.EKFParams(process_noise_std=(2.0e-3, 5.0e-3, 2.0e-2), stiffness_process_noise_std=0.0)
FILTERS = {
    "adaptive": fw.EKFParams(),
    "fixed": fw.EKFParams(stiffness_process_noise_std=0.0),
    "previous": PREVIOUS,
}


def test_set(vehicle: fw.VehicleParams) -> list[M.Maneuver]:
    """The EKF's test maneuvers for ``vehicle``."""
    out = []
    for kmh, ay, f in ((60.0, 2.0, 0.5), (80.0, 5.0, 0.5), (100.0, 7.5, 0.4), (100.0, 8.0, 0.7)):
        amp = steer_for_lateral_accel_deg(vehicle, kmh, ay)
        out.append(
            M.Maneuver(
                M.sine_steer(amp, f, 0.5),
                M.SpeedProfile.from_kmh(kmh),
                M.FrictionProfile(1.0),
                6.0,
                name=f"sine_{kmh:.0f}kmh_{ay:g}mps2_{f:g}Hz",
            )
        )
    for name in (
        "iso7401_step",
        "iso3888_2_lane_change",
        "fmvss126_swd_5a",
        "seed000_dry",
        "seed000_wet",
        "low_mu_sine",
    ):
        out.append(fw.make_scenario(name, vehicle))
    return out


def tuning_set(vehicle: fw.VehicleParams, n: int = 24, seed: int = 0) -> list[M.Maneuver]:
    """Sines of the training curriculum's kind (``Curriculum``: 0.2-1.5 Hz, 30-130 km/h,
    friction 0.3-1.0, random sign and start 0.3-1.3 s, 6 s), drawn once from ``seed``, with
    peak steering 0.2-1.0 x the angle whose linear steady state reaches mu g: the range where
    the tires carry information on their stiffness (the curriculum goes further, up to 4.5 x;
    beyond the limit theta only random-walks)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        kmh = float(rng.uniform(30.0, 130.0))
        f = float(rng.uniform(0.2, 1.5))
        mu = float(rng.uniform(0.3, 1.0))
        scale = float(rng.uniform(0.2, 1.0))
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        start = float(rng.uniform(0.3, 1.3))
        amp = sign * scale * steer_for_lateral_accel_deg(vehicle, kmh, mu * GRAVITY)
        out.append(
            M.Maneuver(
                M.sine_steer(amp, f, start),
                M.SpeedProfile.from_kmh(kmh),
                M.FrictionProfile(mu),
                6.0,
                name=f"tune{i:02d}_{kmh:.0f}kmh_{f:.2f}Hz_mu{mu:.2f}_x{scale:.2f}",
            )
        )
    return out


class _ThetaRecorder:
    """PassiveFWS that also records the EKF's theta of every sub-env at every step
    (:attr:`~fourws_gym.FourWSVectorEnv.filter_state`: theta is not in ``info``)."""

    def __init__(self, policy: Any, env: fw.FourWSVectorEnv) -> None:
        self.policy = policy
        self.env = env
        self.theta: list[np.ndarray] = []

    def predict(self, obs: np.ndarray, **kwargs: Any) -> tuple[np.ndarray, Any]:
        self.theta.append(self.env.filter_state[:, 3])
        return self.policy.predict(obs, **kwargs)


def scaled_plant(vehicle: fw.VehicleParams, factor: float) -> fw.VehicleParams:
    """``vehicle`` with both axles' cornering stiffness x ``factor``."""
    t = vehicle.tire
    return vehicle.with_changes(
        tire={
            "cornering_stiffness_front": t.cornering_stiffness_front * factor,
            "cornering_stiffness_rear": t.cornering_stiffness_rear * factor,
        }
    )


def run_set(
    vehicle: fw.VehicleParams,
    factor: float,
    seeds: Sequence[int],
    ekf: fw.EKFParams | None = None,
    friction: str = "true",
    maneuvers: list[M.Maneuver] | None = None,
) -> dict[str, dict[str, list[float]]]:
    """beta RMSE [deg] and final theta per maneuver (lists over the noise seeds) with the
    plant's stiffness x ``factor``: ``{"rmse": {name: [...]}, "theta": {name: [...]}}``."""
    mans = test_set(vehicle) if maneuvers is None else maneuvers
    names = [m.name for m in mans for _ in seeds]
    env = fw.FourWSVectorEnv(
        len(names),
        vehicle=vehicle,
        plant=scaled_plant(vehicle, factor),
        scenario=[m for m in mans for _ in seeds],
        friction_estimator={"mode": friction},
        ekf=ekf,
    )
    rec = _ThetaRecorder(fw.PassiveFWS(vehicle), env)
    roll = rollout(rec, env, seed=[s for _ in mans for s in seeds])
    theta = np.stack(rec.theta)  # theta[k] = after step k (k = 0: the reset)
    out: dict[str, dict[str, list[float]]] = {"rmse": {}, "theta": {}}
    for i, name in enumerate(names):
        ep = roll.episode(i)
        err = np.degrees(ep["beta"][1:] - ep["beta_hat"][1:])
        out["rmse"].setdefault(name, []).append(float(np.sqrt(np.mean(err**2))))
        k = min(int(roll.length[i]), theta.shape[0] - 1)
        out["theta"].setdefault(name, []).append(float(theta[k, i]))
    env.close()
    return out


def beta_rmse(
    vehicle: fw.VehicleParams,
    factor: float,
    seeds: Sequence[int],
    ekf: fw.EKFParams | None = None,
    friction: str = "true",
    maneuvers: list[M.Maneuver] | None = None,
) -> dict[str, float]:
    """beta RMSE [deg] per maneuver (mean over the noise seeds) with the plant's stiffness
    x ``factor``, the test set by default."""
    res = run_set(vehicle, factor, seeds, ekf, friction, maneuvers)
    return {k: float(np.mean(v)) for k, v in res["rmse"].items()}


def _print_table(title: str, table: dict[float, dict[str, str]], worst: dict[float, str] | None) -> None:
    names = list(table[FACTORS[0]])
    print(title)
    print("| maneuver | " + " | ".join(f"x{f:g}" for f in FACTORS) + " |")
    print("|---|" + "---|" * len(FACTORS))
    for n in names:
        print(f"| {n} | " + " | ".join(table[f][n] for f in FACTORS) + " |")
    if worst is not None:
        print("| worst | " + " | ".join(worst[f] for f in FACTORS) + " |")


def tune(veh: fw.VehicleParams, seeds: Sequence[int], friction: str) -> None:
    """The grid the defaults were chosen on: beta's process noise x (theta process noise,
    theta initial std) on :func:`tuning_set`; mean and worst beta RMSE [deg] over the tuning
    sines per stiffness factor (r's and v_x's noise and R at their defaults)."""
    mans = tuning_set(veh)
    print(
        f"tuning grid, {veh.name}, {len(mans)} training-like sines x {len(seeds)} seeds, "
        f"friction {friction!r}; beta RMSE [deg]"
    )
    head = " | ".join(f"mean x{f:g} | worst x{f:g}" for f in FACTORS)
    print(f"| beta noise | theta noise | theta std0 | {head} | mean of means |")
    print("|---|---|---|" + "---|---|" * len(FACTORS) + "---|")
    base = fw.EKFParams()
    pairs = [(0.0, 0.0)] + [(q, s) for q in (2.5e-4, 1e-3, 4e-3) for s in (0.05, 0.1, 0.15, 0.2)]
    for qb in (2e-3, 5e-4, 2e-4, 1e-4):
        for q, s in pairs:
            ekf = dataclasses.replace(
                base,
                process_noise_std=(qb, *base.process_noise_std[1:]),
                stiffness_process_noise_std=q,
                stiffness_initial_std=s,
            )
            cells, means = [], []
            for f in FACTORS:
                r = list(beta_rmse(veh, f, seeds, ekf, friction, mans).values())
                means.append(float(np.mean(r)))
                cells.append(f"{np.mean(r):.3f} | {np.max(r):.3f}")
            print(f"| {qb:g} | {q:g} | {s:g} | " + " | ".join(cells) + f" | {np.mean(means):.3f} |", flush=True)


def curriculum_check(veh: fw.VehicleParams, n: int, friction: str) -> None:
    """beta RMSE [deg] over ``n`` episodes of the training curriculum (``scenario="random"``:
    randomized plant, each axle's stiffness +-20 % on its own, mass, inertia and CoG; friction
    jumps; the analytic 4WS controller driving): the previous defaults, the fixed-stiffness
    filter with today's noise, and today's adaptive filter."""
    cands = {
        "previous (fixed stiffness, beta noise 2e-3)": FILTERS["previous"],
        "fixed stiffness, today's noise": FILTERS["fixed"],
        "adaptive stiffness (today's defaults)": FILTERS["adaptive"],
    }
    print(f"training curriculum, {veh.name}, {n} episodes, AnalyticFourWS, friction {friction!r}; beta RMSE [deg]")
    print("| filter | mean | median | p90 | max | episodes > previous + 0.2 |")
    print("|---|---|---|---|---|---|")
    ref = None
    for name, ekf in cands.items():
        env = fw.FourWSVectorEnv(
            n, vehicle=veh, scenario="random", randomize_vehicle=True, friction_estimator={"mode": friction}, ekf=ekf
        )
        roll = rollout(fw.AnalyticFourWS(veh), env, seed=1000)
        r = np.array(
            [
                math.sqrt(float(np.mean(np.degrees(ep["beta"][1:] - ep["beta_hat"][1:]) ** 2)))
                for ep in (roll.episode(i) for i in range(n))
            ]
        )
        env.close()
        ref = r if ref is None else ref
        print(
            f"| {name} | {r.mean():.3f} | {np.median(r):.3f} | {np.percentile(r, 90):.3f} | {r.max():.2f} | "
            f"{np.mean(r > ref + 0.2):.1%} |",
            flush=True,
        )


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = parser(prog, __doc__)
    add_seeds(p, "3")
    add_vehicle(p, ("sedan",))
    p.add_argument(
        "--friction",
        choices=FRICTION_MODES,
        default="true",
        help="friction the ECU is given: the true one, or the friction estimator's",
    )
    p.add_argument(
        "--filter",
        choices=tuple(FILTERS),
        default="adaptive",
        help="adaptive: EKFParams(); fixed: stiffness_process_noise_std = 0; previous: the filter before "
        "the stiffness adaptation (fixed stiffness, beta process noise 2e-3)",
    )
    p.add_argument("--theta", action="store_true", help="also print theta at the end of each maneuver")
    p.add_argument("--tune", action="store_true", help="print the tuning grid instead")
    p.add_argument(
        "--curriculum",
        type=int,
        default=0,
        metavar="N",
        help="print instead the beta RMSE over N training-curriculum episodes",
    )
    return p


def main(argv: Sequence[str] | None = None, prog: str = "fourws ekf-mismatch") -> int:
    return run_main(build_parser, run, argv, prog)


def run(args: argparse.Namespace) -> int:
    status = 0
    for name in args.vehicle or ["sedan"]:
        status = max(status, run_vehicle(args, name))
    return status


def run_vehicle(args: argparse.Namespace, vehicle: str) -> int:
    veh = fw.load_vehicle(vehicle)
    seeds = args.seeds
    if args.tune:
        tune(veh, seeds, args.friction)
        return 0
    if args.curriculum:
        curriculum_check(veh, args.curriculum, args.friction)
        return 0
    ekf = FILTERS[args.filter]
    res = {f: run_set(veh, f, seeds, ekf, args.friction) for f in FACTORS}
    rmse = {f: {k: float(np.mean(v)) for k, v in res[f]["rmse"].items()} for f in FACTORS}
    worst = {f: max(rmse[f].values()) for f in FACTORS}
    _print_table(
        f"{args.filter} EKF beta RMSE [deg], {vehicle}, plant cornering stiffness x factor, "
        f"friction {args.friction!r}, {len(args.seeds)} noise seeds",
        {f: {k: f"{v:.3f}" for k, v in rmse[f].items()} for f in FACTORS},
        {f: f"{worst[f]:.3f}" for f in FACTORS},
    )
    if args.theta:
        print()
        _print_table(
            "theta at the end of the maneuver (mean [min, max] over the seeds)",
            {
                f: {k: f"{np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]" for k, v in res[f]["theta"].items()}
                for f in FACTORS
            },
            None,
        )
    return 0 if all(math.isfinite(w) for w in worst.values()) else 1


if __name__ == "__main__":
    sys.exit(main(prog="python -m agents.tools.ekf_mismatch"))
