"""TrackViewer: highway-env's viewer for FourWSTrack-v0, with our car drawn on top."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pygame
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.graphics import RoadGraphics, WorldSurface
from highway_env.vehicle.graphics import VehicleGraphics

from fourws_gym.physics import layout as L

if TYPE_CHECKING:
    from fourws_gym.envs.track.env import FourWSTrackEnv
    from fourws_gym.envs.track.vehicle import FourWSVehicle

__all__ = ["TrackViewer", "draw_fourws_vehicle"]

ROUTE_C = (120, 180, 255)
TRAIL_C = (255, 200, 60)
TEXT_FG = (255, 255, 255)
TEXT_BG = (40, 40, 40)
BODY_LINE = (60, 60, 60)
TIRE_C = (20, 20, 20)
VEL_C = (200, 30, 30)
TIRE_LEN, TIRE_WID = 0.9, 0.35  # drawn tire size, larger than life [m]
VEL_SCALE = 0.15  # drawn velocity vector [m per m/s], before the vehicle scale


class TrackViewer(EnvViewer):
    """highway-env's viewer for FourWSTrack-v0.

    Draws the road (highway-env's ``RoadGraphics``), the reference route and the driven path
    (``show_trajectories``), other road objects and vehicles (highway-env's graphics), our car
    with its four wheels at their road-wheel angles (angles drawn ``wheel_angle_scale`` times
    larger and the wheels larger than life, so that the few degrees of rear steer are
    visible), the velocity vector, a text line, and FourWS-v0's phase plane in the top-left
    corner (``phase_plane_inset``). Unlike highway-env's viewer it also draws under
    ``SDL_VIDEODRIVER=dummy`` (highway-env returns black frames there), and an off-screen
    viewer initializes no video driver.

    :param env: the env (its ``road``, ``vehicle``, ``route``, ``track_config`` are read)
    """

    def __init__(self, env: FourWSTrackEnv) -> None:
        # EnvViewer.__init__ without its unconditional pygame.display.init()
        cfg = env.track_config
        self.env = env
        self.config = env.config
        self.offscreen = bool(env.config["offscreen_rendering"])
        self.observer_vehicle = None
        self.agent_surface = None
        self.vehicle_trajectory = None
        self.frame = 0
        self.directory = None
        pygame.font.init()
        panel = (cfg.screen_width, cfg.screen_height)
        if not self.offscreen:
            pygame.display.init()
            pygame.display.set_caption("FourWSTrack-v0")
            self.screen = pygame.display.set_mode(panel)
        self.sim_surface = WorldSurface(panel, 0, pygame.Surface(panel))
        self.sim_surface.scaling = float(cfg.scaling)
        self.sim_surface.centering_position = list(cfg.centering_position)
        self.clock = pygame.time.Clock()
        self.enabled = True
        self._font = pygame.font.Font(None, 20)

    def handle_events(self) -> None:
        """Window events: closing the window closes the env; zoom keys as highway-env."""
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self.env.close()
            self.sim_surface.handle_event(event)

    def get_image(self) -> np.ndarray:
        """The frame (height, width, 3) uint8: the window with ``render_agent`` when one is
        open, else the off-screen surface."""
        use_screen = self.env.track_config.render_agent and not self.offscreen
        surface = self.screen if use_screen else self.sim_surface
        return np.moveaxis(pygame.surfarray.array3d(surface), 0, 1)

    def close(self) -> None:
        """Close the window (fonts and other pygame modules stay initialized)."""
        if not self.offscreen and pygame.display.get_init():
            pygame.display.quit()

    def display(self) -> None:
        """Draw the scene onto the surface (and the window in human mode)."""
        env: FourWSTrackEnv = self.env
        cfg = env.track_config
        surf = self.sim_surface
        surf.move_display_window_to(self.window_position())
        RoadGraphics.display(env.road, surf)
        if cfg.show_trajectories:
            pts = [surf.pos2pix(x, y) for x, y in env.route.points[::2]]
            pygame.draw.lines(surf, ROUTE_C, env.route.closed, pts, 1)
            if len(env.trail) > 1:
                trail = [surf.pos2pix(x, y) for x, y in env.trail]
                pygame.draw.lines(surf, TRAIL_C, False, trail, 2)
        RoadGraphics.display_road_objects(env.road, surf, offscreen=self.offscreen)
        for v in env.road.vehicles:
            if v is not env.vehicle:
                VehicleGraphics.display(v, surf, offscreen=self.offscreen)
        if env.vehicle is not None:
            draw_fourws_vehicle(env.vehicle, surf, cfg.wheel_angle_scale, cfg.vehicle_scale)
            self._draw_text(surf, env.last_info)
            if cfg.phase_plane_inset:
                self._draw_inset(surf, env.inset_image(cfg.inset_size), cfg.inset_size)
        if not self.offscreen:
            self.screen.blit(surf, (0, 0))
            if cfg.real_time_rendering:
                self.clock.tick(cfg.policy_frequency)
            pygame.display.flip()

    def _draw_text(self, surf: Any, info: dict[str, Any]) -> None:
        text = (
            f"t {info.get('t', 0.0):5.1f} s   v {info.get('vx', 0.0) * 3.6:5.1f} km/h   "
            f"df {math.degrees(info.get('delta_f', 0.0)):+5.1f} deg   "
            f"dr {math.degrees(info.get('delta_r', 0.0)):+4.1f} deg   "
            f"e_y {info.get('lateral_error', 0.0):+4.2f} m"
        )
        label = self._font.render(text, True, TEXT_FG, TEXT_BG)
        surf.blit(label, (4, surf.get_height() - label.get_height() - 4))

    @staticmethod
    def _draw_inset(surf: Any, img: np.ndarray, h: int) -> None:
        w = max(round(img.shape[1] * h / img.shape[0]), 1)
        w = min(w, surf.get_width() // 2)
        inset = pygame.surfarray.make_surface(np.ascontiguousarray(np.swapaxes(img, 0, 1)))
        inset = pygame.transform.smoothscale(inset, (w, h))
        surf.blit(inset, (4, 4))
        pygame.draw.rect(surf, TEXT_BG, (4, 4, w, h), 1)


def draw_fourws_vehicle(v: FourWSVehicle, surf: Any, wheel_scale: float,
                        size_scale: float) -> None:
    """Body, four wheels at their (``wheel_scale`` times) road-wheel angles and the velocity
    vector, everything ``size_scale`` times larger than life around the CoG."""
    p = v.params
    x, y, psi = float(v.x[L.X_X]), float(v.x[L.X_Y]), float(v.x[L.X_PSI])
    c, s = math.cos(psi), math.sin(psi)
    k = size_scale

    def world(xb: float, yb: float) -> tuple[int, int]:
        xb, yb = k * xb, k * yb
        px, py = surf.pos2pix(x + xb * c - yb * s, y + xb * s + yb * c)
        return int(px), int(py)

    a, b, half = p.cg_to_front_axle, p.cg_to_rear_axle, 0.5 * p.track
    front, rear, hw = a + v.OVERHANG_FRONT, b + v.OVERHANG_REAR, 0.5 * v.WIDTH
    body = [world(front, hw), world(front, -hw), world(-rear, -hw), world(-rear, hw)]
    pygame.draw.polygon(surf, v.color, body)
    pygame.draw.polygon(surf, BODY_LINE, body, 1)
    # windscreen, so that front and rear are told apart
    pygame.draw.line(surf, BODY_LINE, world(0.35 * a, 0.8 * hw), world(0.35 * a, -0.8 * hw), 2)
    corners = ((TIRE_LEN / 2, TIRE_WID / 2), (TIRE_LEN / 2, -TIRE_WID / 2),
               (-TIRE_LEN / 2, -TIRE_WID / 2), (-TIRE_LEN / 2, TIRE_WID / 2))
    for xa, ang in ((a, v.front_steering), (-b, v.rear_steering)):
        da = wheel_scale * ang
        cd, sd = math.cos(da), math.sin(da)
        for ya in (half, -half):
            pts = [world(xa + dx * cd - dy * sd, ya + dx * sd + dy * cd) for dx, dy in corners]
            pygame.draw.polygon(surf, TIRE_C, pts)
    vx, vy = float(v.x[L.X_VX]), float(v.x[L.X_VY])
    pygame.draw.line(surf, VEL_C, world(0.0, 0.0), world(VEL_SCALE * vx, VEL_SCALE * vy), 2)
