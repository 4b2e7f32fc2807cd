"""The reference route of FourWSTrack-v0: a polyline sampled at uniform arc length, and the
numba kernels that project the car onto it and read it at an arc length.

No gymnasium, pygame or highway-env imports (:meth:`ReferenceRoute.from_lanes` takes a
highway-env ``RoadNetwork``, typed by the one method it calls).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fourws_gym.physics._jit import jit

__all__ = [
    "NR",
    "R_EDGE_L",
    "R_EDGE_R",
    "R_KAPPA",
    "R_PSI",
    "R_S",
    "R_X",
    "R_Y",
    "ReferenceRoute",
    "route_at",
    "route_project",
]

# ---- route table rows (ReferenceRoute.table) ---------------------------------------------
R_X = 0  # x [m]
R_Y = 1  # y [m]
R_S = 2  # arc length [m]
R_PSI = 3  # heading [rad], unwrapped
R_KAPPA = 4  # curvature [1/m], left positive
R_EDGE_L = 5  # distance from the route to the left road edge [m]
R_EDGE_R = 6  # distance from the route to the right road edge [m]
NR = 7


class LaneNetwork(Protocol):
    """What :meth:`ReferenceRoute.from_lanes` needs of a highway-env ``RoadNetwork``."""

    def get_lane(self, index: tuple[str, str, int]) -> Any:
        """The lane (``position(s, lateral)``, ``heading_at(s)``, ``length``) of ``index``."""


_FINE_DS = 0.25  # spacing of the intermediate resampling [m]
_LOCAL_SEARCH_M2 = 25.0  # the local search accepts a nearest sample within 5 m


@jit(inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


@jit
def route_project(
    R: np.ndarray, closed: bool, nseg: np.int64, hint: np.int64, px: float, py: float
) -> tuple[np.int64, float, float]:
    """Nearest point of the route polyline to (px, py), searched around segment ``hint``
    (the whole route when the local search finds nothing within 5 m).

    :return: (segment index, fraction along it, signed lateral offset [m], left positive)
    """
    best = np.int64(-1)
    bd = 1.0e300
    for off in range(-4, 9):
        j = hint + off
        if closed:
            j = j % nseg
        elif j < 0 or j > nseg:
            continue
        d = (R[R_X, j] - px) ** 2 + (R[R_Y, j] - py) ** 2
        if d < bd:
            bd = d
            best = j
    if bd > _LOCAL_SEARCH_M2:
        for j in range(nseg + 1):
            d = (R[R_X, j] - px) ** 2 + (R[R_Y, j] - py) ** 2
            if d < bd:
                bd = d
                best = j
    seg = np.int64(0)
    useg = 0.0
    lat = 0.0
    bd2 = 1.0e300
    for c in range(best - 1, best + 1):
        i = c
        if closed:
            i = i % nseg
        elif i < 0 or i >= nseg:
            continue
        x0 = R[R_X, i]
        y0 = R[R_Y, i]
        dx = R[R_X, i + 1] - x0
        dy = R[R_Y, i + 1] - y0
        l2 = dx * dx + dy * dy
        u = ((px - x0) * dx + (py - y0) * dy) / l2
        lo = -1.0e9 if (not closed and i == 0) else 0.0
        hi = 1.0e9 if (not closed and i == nseg - 1) else 1.0
        u = _clip(u, lo, hi)
        qx = x0 + u * dx - px
        qy = y0 + u * dy - py
        d2 = qx * qx + qy * qy
        if d2 < bd2:
            bd2 = d2
            seg = i
            useg = u
            lat = (dx * (py - y0) - dy * (px - x0)) / math.sqrt(l2)
    return seg, useg, lat


@jit
def route_at(R: np.ndarray, closed: bool, nseg: np.int64, length: float, s: float,
             row: int) -> float:
    """Row ``row`` of the route table at arc length ``s`` (wrapped on a loop, clamped on an
    open route), linearly interpolated."""
    ds = length / nseg
    if closed:
        s = s % length
    else:
        s = _clip(s, 0.0, length)
    i = min(int(s / ds), nseg - 1)
    u = s / ds - i
    return R[row, i] + u * (R[row, i + 1] - R[row, i])


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2.0 * math.pi) - math.pi)


def resample(points: np.ndarray, ds: float, closed: bool) -> np.ndarray:
    """Points at uniform arc-length spacing (about ``ds`` [m]) along a polyline (M, 2)."""
    q = np.vstack([points, points[:1]]) if closed else points
    d = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(d)])
    n = max(round(s[-1] / ds), 2)
    si = np.linspace(0.0, s[-1], n + 1)
    if closed:
        si = si[:-1]
    return np.stack([np.interp(si, s, q[:, 0]), np.interp(si, s, q[:, 1])], axis=1)


def smooth(points: np.ndarray, sigma: float, ds: float, closed: bool) -> np.ndarray:
    """Gaussian smoothing (standard deviation ``sigma`` [m]) of a polyline sampled every
    ``ds`` [m]: periodic on a loop; an open line is padded by odd reflection about its end
    points, which keeps straight ends straight."""
    if sigma <= 0.0:
        return points
    sig = sigma / ds
    half = math.ceil(4.0 * sig)
    k = np.arange(-half, half + 1)
    w = np.exp(-0.5 * (k / sig) ** 2)
    w /= w.sum()
    n = points.shape[0]
    out = np.empty_like(points)
    for c in range(2):
        v = points[:, c]
        if closed:
            pad = np.concatenate([v[n - half :], v, v[:half]])
        else:
            pad = np.concatenate(
                [2.0 * v[0] - v[1 : half + 1][::-1], v, 2.0 * v[-1] - v[-half - 1 : -1][::-1]]
            )
        out[:, c] = np.convolve(pad, w, mode="valid")
    return out


@dataclass(frozen=True, eq=False)
class ReferenceRoute:
    """The fixed reference path of an episode, sampled at uniform arc length.

    Lateral error, heading error, curvature preview, progress and the off-road test are
    computed against it (not against whichever lane highway-env finds nearest).

    :param table: (7, N + 1) rows x, y [m], s [m], psi [rad] (unwrapped), curvature [1/m]
        (positive to the left), distance to the left and to the right road edge [m]; a loop
        repeats its first point at the end (with psi advanced by its total turning)
    :param closed: whether the route is a loop
    :param name: label
    """

    table: np.ndarray
    closed: bool
    name: str = "route"

    @property
    def length(self) -> float:
        """Route length [m] (a loop: one lap)."""
        return float(self.table[R_S, -1])

    @property
    def n_segments(self) -> int:
        """Number of polyline segments."""
        return int(self.table.shape[1] - 1)

    @property
    def points(self) -> np.ndarray:
        """(N + 1, 2) route points [m]."""
        return self.table[[R_X, R_Y]].T

    @classmethod
    def from_points(
        cls, points: np.ndarray, closed: bool, edge_left: float | np.ndarray,
        edge_right: float | np.ndarray, ds: float = 0.5, smoothing: float = 0.0,
        name: str = "route",
    ) -> ReferenceRoute:
        """Route through a polyline: resampled at ``ds``, optionally smoothed (Gaussian of
        ``smoothing`` [m]), heading and curvature by central differences.

        :param points: (M, 2) points [m], densely sampled
        :param closed: whether the polyline is a loop (do not repeat the first point)
        :param edge_left: distance from the route to the left road edge [m], scalar or per
            input point
        :param edge_right: same, to the right edge [m]
        :param ds: spacing of the route samples [m]
        :param smoothing: standard deviation of the Gaussian smoothing [m] (0: none)
        :param name: label
        """
        pts = np.asarray(points, dtype=np.float64)
        fine = smooth(resample(pts, _FINE_DS, closed), smoothing, _FINE_DS, closed)
        q = resample(fine, ds, closed)
        n = q.shape[0]
        if closed:
            d = np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)
            length = float(np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1).sum())
            h = length / n
        else:
            d = np.gradient(q, axis=0)
            length = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
            h = length / (n - 1)
        psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        if closed:
            turn = psi[-1] - psi[0] + _wrap(psi[0] - psi[-1])
            psi_ext = np.concatenate([psi[-1:] - turn, psi, psi[:1] + turn])
            kappa = (psi_ext[2:] - psi_ext[:-2]) / (2.0 * h)
            q = np.vstack([q, q[:1]])
            psi = np.concatenate([psi, psi[:1] + turn])
            kappa = np.concatenate([kappa, kappa[:1]])
            s = np.arange(n + 1) * h
        else:
            kappa = np.gradient(psi, h)
            s = np.arange(n) * h

        def edge(e: float | np.ndarray) -> np.ndarray:
            arr = np.asarray(e, dtype=np.float64)
            if arr.ndim == 0:
                return np.full(q.shape[0], float(arr))
            if arr.shape != (pts.shape[0],):
                raise ValueError(f"edge distances have shape {arr.shape}, expected "
                                 f"({pts.shape[0]},) (one per input point) or a scalar")
            # per input point: interpolate on the input polyline's normalized arc length
            qq = np.vstack([pts, pts[:1]]) if closed else pts
            dd = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(qq, axis=0), axis=1))])
            ee = np.concatenate([arr, arr[:1]]) if closed else arr
            return np.interp(s / s[-1], dd / dd[-1], ee)

        table = np.ascontiguousarray(
            np.stack([q[:, 0], q[:, 1], s, psi, kappa, edge(edge_left), edge(edge_right)])
        )
        assert table.shape[0] == NR
        return cls(table=table, closed=closed, name=name)

    @classmethod
    def from_lanes(
        cls, network: LaneNetwork, lanes: Sequence[tuple[str, str, int]], lateral: float,
        closed: bool, edge_left: float, edge_right: float, ds: float = 0.5,
        smoothing: float = 1.5, name: str = "route",
    ) -> ReferenceRoute:
        """Route along a sequence of highway-env lanes (a highway-env ``Route``) at a lateral
        offset from their centerlines.

        Consecutive lanes of a highway-env network need not meet exactly (the racetrack's arcs
        overshoot their successors by up to 1.2 m and leave gaps of up to 0.8 m): the part of
        each lane beyond the start of the next one is dropped, and the joined polyline is
        smoothed with a Gaussian of ``smoothing`` [m] (the racetrack route then stays within
        0.26 m of the lane geometry).

        :param network: the road network
        :param lanes: lane indices in driving order
        :param lateral: lateral offset from the lane centerlines [m], left positive
        :param closed: whether the last lane leads back into the first
        :param edge_left: distance from the route to the left road edge [m]
        :param edge_right: distance from the route to the right road edge [m]
        :param ds: spacing of the route samples [m]
        :param smoothing: Gaussian smoothing [m]
        :param name: label
        """
        objs = [network.get_lane(li) for li in lanes]
        segs = []
        for lane in objs:
            n = max(math.ceil(lane.length / _FINE_DS), 1)
            ss = np.linspace(0.0, lane.length, n + 1)
            segs.append(np.array([lane.position(si, lateral) for si in ss]))
        m = len(objs)
        for k in range(m if closed else m - 1):
            nxt = objs[(k + 1) % m]
            q0 = nxt.position(0.0, lateral)
            h0 = nxt.heading_at(0.0)
            ahead = (segs[k] - q0) @ np.array([math.cos(h0), math.sin(h0)])
            keep = ahead < -1.0e-3
            keep[0] = True
            segs[k] = segs[k][keep]
        pts = np.concatenate(segs)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1.0e-6])
        pts = pts[keep]
        if closed and np.linalg.norm(pts[-1] - pts[0]) < 1.0e-6:
            pts = pts[:-1]
        return cls.from_points(pts, closed, edge_left, edge_right, ds, smoothing, name)

    def locate(self, position: np.ndarray | Sequence[float]) -> tuple[int, float, float]:
        """Global nearest-point search: (segment, arc length s [m], lateral offset [m])."""
        p = np.asarray(position, dtype=np.float64)
        d = np.hypot(self.table[R_X] - p[0], self.table[R_Y] - p[1])
        hint = int(np.argmin(d))
        seg, u, lat = route_project(
            self.table, self.closed, np.int64(self.n_segments), np.int64(hint), float(p[0]),
            float(p[1]),
        )
        s = self.table[R_S, seg] + u * (self.table[R_S, seg + 1] - self.table[R_S, seg])
        return int(seg), float(s), float(lat)

    def at(self, s: float) -> dict[str, float]:
        """Route quantities at arc length ``s`` [m]: x, y, psi, kappa, edge_left, edge_right."""
        args = (self.table, self.closed, np.int64(self.n_segments), self.length, float(s))
        return {
            name: float(route_at(*args, row))
            for name, row in (
                ("x", R_X), ("y", R_Y), ("psi", R_PSI), ("kappa", R_KAPPA),
                ("edge_left", R_EDGE_L), ("edge_right", R_EDGE_R),
            )
        }
