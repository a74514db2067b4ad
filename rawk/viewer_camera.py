"""The viewer's camera: an orbit camera and a fly camera, moved by the mouse and keys."""
from __future__ import annotations

import math

import numpy as np

from .scene import Camera

LOOK_DEG_PER_PIXEL = 0.25   # mouse sensitivity of orbiting and looking
MAX_PITCH = 89.0            # degrees: the view never points straight up or down (look-at up)
DOLLY = 0.9                 # one scroll step scales the orbit distance by this
SHIFT_SPEED = 4.0           # Shift multiplies the fly speed


def _turn(v: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """``v`` turned ``yaw`` degrees about world y and ``pitch`` degrees up, its elevation
    kept within MAX_PITCH."""
    r = float(np.linalg.norm(v))
    az = math.atan2(v[0], v[2]) + math.radians(yaw)
    el = math.asin(max(-1.0, min(1.0, v[1] / r))) + math.radians(pitch)
    el = max(-math.radians(MAX_PITCH), min(math.radians(MAX_PITCH), el))
    return r * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])


class CameraRig:
    """An orbit camera (around ``target``) or a fly camera (from ``position``), kept as the
    look-at pair of a :class:`Camera`; lens and clip planes stay the home camera's."""

    def __init__(self, home: Camera, speed: float) -> None:
        self.home, self.speed = home, speed   # speed: metres per second of the fly camera
        self.fly = False
        self.reset()

    def reset(self) -> None:
        self.position = np.array(self.home.position)
        self.target = np.array(self.home.target)

    def camera(self) -> Camera:
        h = self.home
        return Camera(self.position, self.target, up=h.up, fov_y=h.fov_y, near=h.near, far=h.far,
                      projection=h.projection, K=h.K, view_height=h.view_height)

    def drag(self, dx: float, dy: float) -> None:
        """Left drag: orbit around the target, or look around in fly mode."""
        if self.fly:
            self.look(dx, dy)
        else:
            k = LOOK_DEG_PER_PIXEL
            self.position = self.target + _turn(self.position - self.target, -dx * k, dy * k)

    def look(self, dx: float, dy: float) -> None:
        """Turn the view about the eye (the target moves)."""
        k = LOOK_DEG_PER_PIXEL
        self.target = self.position + _turn(self.target - self.position, -dx * k, -dy * k)

    def move(self, forward: float, right: float, up: float, seconds: float) -> None:
        """Fly (or, in orbit mode, carry the target along): along the view, to its right, and
        along world up."""
        f = self.target - self.position
        f /= np.linalg.norm(f)
        r = np.cross(f, self.home.up)
        r /= np.linalg.norm(r)
        delta = (forward * f + right * r + up * np.array([0.0, 1.0, 0.0])) * self.speed * seconds
        self.position = self.position + delta
        self.target = self.target + delta

    def zoom(self, steps: float) -> None:
        """Scroll: dolly towards the target (never reaching it), or fly forward."""
        if self.fly:
            self.move(steps, 0.0, 0.0, 0.25)
        else:
            self.position = self.target + (self.position - self.target) * DOLLY ** steps


__all__ = ["CameraRig", "LOOK_DEG_PER_PIXEL", "MAX_PITCH", "DOLLY", "SHIFT_SPEED"]
