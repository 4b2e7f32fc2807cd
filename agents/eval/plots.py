"""Matplotlib figures shared by the benchmark and the seed 000 demonstration."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.eval.report import PASSIVE, REFERENCE, WITH_MZ
from fourws_gym.params import VehicleParams
from fourws_gym.physics.envelope import envelope_lines, envelope_polygon

COLORS = {
    PASSIVE: "#1f77b4",
    "DualSpeedFeedforward": "#9467bd",
    REFERENCE: "#d62728",
    WITH_MZ: "#ff7f0e",
}
_EXTRA = ["#2ca02c", "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"]


def color(name: str, k: int) -> str:
    """A fixed color per baseline (matched by name, longest first), others in turn."""
    for key in sorted(COLORS, key=len, reverse=True):
        if key in name:
            return COLORS[key]
    return _EXTRA[k % len(_EXTRA)]


def phase_portrait(
    path: Path,
    episodes: Mapping[str, Mapping[str, np.ndarray]],
    vehicle: VehicleParams,
    title: str,
    envelope_from: str | None = None,
    triangles: bool = True,
) -> Path:
    """(beta, r) trajectories of several controllers over the S_c polygon.

    The polygon (and the FWS rear-only lines L7/L8) is drawn at the final state of
    ``envelope_from`` (default: the first episode); end points are marked.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    names = list(episodes)
    ref = episodes[envelope_from or names[0]]
    k = -1
    vx, df, dr, mu = ref["vx"][k], ref["delta_f"][k], ref["delta_r"][k], ref["mu"][k]
    afs, ars = ref["alpha_f_sat"][k], ref["alpha_r_sat"][k]
    a, b = vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle
    poly = envelope_polygon(vx, df, dr, mu, afs, ars, a, b, mode="4ws")
    if len(poly):
        p = np.vstack([poly, poly[:1]])
        ax.fill(np.degrees(p[:, 0]), p[:, 1], color="#2ca02c", alpha=0.12, label="S_c (L1-L6)")
        ax.plot(np.degrees(p[:, 0]), p[:, 1], color="#2ca02c", lw=1.5)
    rmax = mu * 9.81 / vx
    rr = np.linspace(-rmax, rmax, 50)
    lines = envelope_lines(rr, vx, df, dr, afs, ars, a, b)
    ax.plot(np.degrees(lines["L7"]), rr, "k--", lw=1, label="FWS L7/L8")
    ax.plot(np.degrees(lines["L8"]), rr, "k--", lw=1)
    if triangles:
        up = lines["L3"] < lines["L6"]
        if up.any():
            ax.fill_betweenx(rr[up], np.degrees(lines["L3"][up]), np.degrees(lines["L6"][up]),
                             color="#d62728", alpha=0.15, label="front-saturation triangles")
        lo = lines["L4"] > lines["L5"]
        if lo.any():
            ax.fill_betweenx(rr[lo], np.degrees(lines["L5"][lo]), np.degrees(lines["L4"][lo]),
                             color="#d62728", alpha=0.15)
    ax.axhline(rmax, color="#2ca02c", lw=0.8, ls=":")
    ax.axhline(-rmax, color="#2ca02c", lw=0.8, ls=":")
    for i, (name, ep) in enumerate(episodes.items()):
        c = color(name, i)
        ax.plot(np.degrees(ep["beta"]), ep["yaw_rate"], color=c, lw=1.6, label=name)
        ax.plot(np.degrees(ep["beta"][-1]), ep["yaw_rate"][-1], "o", color=c, ms=7, mec="k")
    ax.plot(0, 0, "k+", ms=10)
    ax.set_xlabel("sideslip beta [deg]")
    ax.set_ylabel("yaw rate r [rad/s]")
    ax.set_title(title, fontsize=10)
    allb = np.concatenate([np.degrees(ep["beta"]) for ep in episodes.values()])
    allr = np.concatenate([ep["yaw_rate"] for ep in episodes.values()])
    bl = max(3.0, 1.2 * np.max(np.abs(allb)), 1.3 * np.degrees(max(afs, ars) + abs(df)))
    rl = max(1.3 * rmax, 1.15 * np.max(np.abs(allr)))
    ax.set_xlim(-bl, bl)
    ax.set_ylim(-rl, rl)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def time_histories(path: Path, episodes: Mapping[str, Mapping[str, np.ndarray]], title: str) -> Path:
    """beta, r with r_ref, steer angles and rear lateral force over time."""
    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for i, (name, ep) in enumerate(episodes.items()):
        c = color(name, i)
        t = ep["t"]
        ax[0, 0].plot(t, np.degrees(ep["beta"]), color=c, label=name)
        ax[0, 1].plot(t, ep["yaw_rate"], color=c, label=name)
        ax[1, 0].plot(t, np.degrees(ep["delta_r"]), color=c, label=f"{name} rear")
        ax[1, 0].plot(t, np.degrees(ep["delta_f"]), color=c, ls="--", lw=0.9)
        ax[1, 1].plot(t, ep["Fyr"], color=c, label=name)
    first = next(iter(episodes.values()))
    ax[0, 1].plot(first["t"], first["yaw_rate_ref"], "k:", lw=1.2, label="r_ref")
    ax[0, 0].set_ylabel("beta [deg]")
    ax[0, 1].set_ylabel("r [rad/s]")
    ax[1, 0].set_ylabel("steer [deg] (rear solid, front dashed)")
    ax[1, 1].set_ylabel("rear axle F_y [N]")
    for a in ax.flat:
        a.grid(alpha=0.3)
    for a in ax[1]:
        a.set_xlabel("t [s]")
    ax[0, 1].legend(fontsize=7)
    ax[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
