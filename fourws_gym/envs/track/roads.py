"""The worlds of FourWSTrack-v0: highway-env roads, their reference routes and the scenario
table."""

from __future__ import annotations

import types
from dataclasses import dataclass

import numpy as np
from highway_env.road.road import Road, RoadNetwork

from fourws_gym.envs.track.route import ReferenceRoute

__all__ = [
    "SCENARIOS",
    "Scenario",
    "lane_change_road",
    "lane_change_route",
    "make_world",
    "racetrack_road",
    "racetrack_route",
]

RACETRACK_LANES = [
    ("a", "b", 0), ("b", "c", 0), ("c", "d", 0), ("d", "e", 0), ("e", "f", 0), ("f", "g", 0),
    ("g", "h", 0), ("h", "i", 0), ("i", "a", 0),
]
RACETRACK_LANE_WIDTH = 5.0  # [m]
LANE_CHANGE_ROAD_LENGTH = 260.0  # [m]
LANE_CHANGE_START = 80.0  # arc length where the lane change begins [m]
LANE_CHANGE_LANE_WIDTH = 4.0  # highway-env's StraightLane.DEFAULT_WIDTH [m]


@dataclass(frozen=True)
class Scenario:
    """Defaults of one scenario.

    :param start: arc length of the start on the route [m]
    :param target_speed: default target speed [m/s]
    :param duration: default episode duration [s]
    """

    start: float
    target_speed: float
    duration: float


SCENARIOS: dict[str, Scenario] = {
    "racetrack": Scenario(start=20.0, target_speed=12.0, duration=60.0),
    "lane_change": Scenario(start=10.0, target_speed=25.0, duration=20.0),
}


def racetrack_road(np_random: np.random.Generator | None = None) -> Road:
    """highway-env's ``racetrack-v0`` road (two 5 m lanes, one loop), built by its own code."""
    from highway_env.envs.racetrack_env import RacetrackEnv

    shim = types.SimpleNamespace(
        config={"show_trajectories": False, "neighbour_vehicles_connected_lanes": False},
        np_random=np_random if np_random is not None else np.random.default_rng(0),
    )
    RacetrackEnv._make_road(shim)
    road: Road = shim.road
    return road


def lane_change_road(length: float = LANE_CHANGE_ROAD_LENGTH,
                     np_random: np.random.Generator | None = None) -> Road:
    """A straight two-lane road, highway-env's ``RoadNetwork.straight_road_network``."""
    net = RoadNetwork.straight_road_network(lanes=2, length=length, speed_limit=30.0)
    rng = np_random if np_random is not None else np.random.default_rng(0)
    return Road(network=net, np_random=rng)


def racetrack_route(road: Road, offset: float) -> ReferenceRoute:
    """The racetrack's centerline (the line between its two lanes), shifted by ``offset`` [m]
    (left positive)."""
    half = RACETRACK_LANE_WIDTH  # two 5 m lanes: 5 m either side of the centerline
    return ReferenceRoute.from_lanes(
        road.network, RACETRACK_LANES, 0.5 * RACETRACK_LANE_WIDTH + offset, True,
        half - offset, half + offset, name="racetrack",
    )


def lane_change_route(road: Road, change_length: float, offset: float) -> ReferenceRoute:
    """Lane 0's centre, then a quintic lane change (zero curvature at both ends) over
    ``change_length`` [m] to lane 1; shifted by ``offset`` [m]."""
    w = LANE_CHANGE_LANE_WIDTH
    lane0 = road.network.get_lane(("0", "1", 0))
    s = np.arange(0.0, float(lane0.length) + 1.0e-9, 0.05)
    u = np.clip((s - LANE_CHANGE_START) / change_length, 0.0, 1.0)
    y = w * (10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5) + offset
    pts = np.stack([lane0.start[0] + s, lane0.start[1] + y], axis=1)
    # the road spans lateral -w/2 (lane 0's right edge) to 3 w/2 (lane 1's left edge)
    return ReferenceRoute.from_points(pts, False, 1.5 * w - y, y + 0.5 * w, name="lane_change")


def make_world(scenario: str, route_offset: float, lane_change_length: float,
               np_random: np.random.Generator | None = None) -> tuple[Road, ReferenceRoute]:
    """The road and the reference route of ``scenario`` (a key of :data:`SCENARIOS`)."""
    if scenario == "racetrack":
        road = racetrack_road(np_random)
        route = racetrack_route(road, route_offset)
    elif scenario == "lane_change":
        road = lane_change_road(np_random=np_random)
        route = lane_change_route(road, lane_change_length, route_offset)
    else:
        raise ValueError(f"scenario={scenario!r} is not valid; valid: {sorted(SCENARIOS)}")
    road.record_history = False
    return road, route
