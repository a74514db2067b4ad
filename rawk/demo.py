"""The built-in RawK demo scene: a columned hall, a few objects, a head-like skin object,
several hundred coloured point lights and a few ellipsoidal lights. Deterministic."""
from __future__ import annotations

import colorsys
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .errors import SceneError
from .meshes import primitive
from .scene import Camera, EllipsoidLight, Material, PointLight, Scene, transform_matrix

N_POINT_LIGHTS = 400
HALL = (16.0, 5.0, 16.0)   # x, y, z extent in metres
ORBIT_SPEED = 0.5          # radians per second of the point lights' orbits
_FIXED_LIGHTS = 2          # the key and rim lights come before the orbiting ones
_ELLIPSOID_LIGHTS = 4      # ... and the ellipsoidal glows after them


class _Orbit(NamedTuple):
    """A horizontal circle a point light travels around."""
    centre: tuple[float, float, float]
    phase: float
    radius: float

    def at(self, time: float) -> tuple[float, float, float]:
        a = self.phase + ORBIT_SPEED * time
        x, y, z = self.centre
        return (x + self.radius * np.cos(a), y, z + self.radius * np.sin(a))


@lru_cache(maxsize=8)
def _orbiting_lights(lights: int, seed: int) -> tuple[tuple[_Orbit, tuple, float, float], ...]:
    """(orbit, colour, intensity, radius) of each coloured point light; deterministic in seed."""
    rng = np.random.default_rng(seed)
    sx, _, sz = HALL
    phase = rng.uniform(0, 2 * np.pi, lights)
    orbit = rng.uniform(0.2, 0.8, lights)
    out = []
    for i in range(lights):
        # Small lights hovering low over the floor and along the walls, as pools of colour.
        x = rng.uniform(-sx / 2 + 0.3, sx / 2 - 0.3)
        z = rng.uniform(-sz / 2 + 0.3, sz / 2 - 0.3)
        y = rng.uniform(0.1, 1.2) if rng.uniform() < 0.7 else rng.uniform(1.2, 4.0)
        color = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.5, 0.9), 1.0)
        out.append((_Orbit((x, y, z), phase[i], orbit[i]), color, float(rng.uniform(0.8, 2.0)),
                    float(rng.uniform(0.6, 1.4))))
    return tuple(out)


def animate(scene: Scene, time: float, lights: int = N_POINT_LIGHTS, seed: int = 7) -> None:
    """Move the orbiting lights of ``scene`` (a ``demo_scene(lights=lights, seed=seed)``)
    to where they are at ``time``: the same positions as ``demo_scene(time)``, without
    building the scene again."""
    if len(scene.lights) != _FIXED_LIGHTS + lights + _ELLIPSOID_LIGHTS:
        raise SceneError(f"animate: expected a demo scene with {lights} orbiting lights, "
                         f"got a scene with {len(scene.lights)} lights")
    movers = scene.lights[_FIXED_LIGHTS:_FIXED_LIGHTS + lights]
    for light, (orbit, *_) in zip(movers, _orbiting_lights(lights, seed)):
        light.position = orbit.at(time)


def demo_scene(time: float = 0.0, lights: int = N_POINT_LIGHTS, seed: int = 7) -> Scene:
    """The demo at animation time ``time`` (seconds): the point lights orbit slowly
    (to move them between frames, :func:`animate` the scene instead of building it again)."""
    scene = Scene(camera=Camera(position=(0.0, 1.9, 4.6), target=(0.0, 1.3, -1.0), fov_y=60.0,
                                near=0.05, far=60.0),
                  ambient=(0.012, 0.012, 0.014),
                  # The bust is about five times life size: scatter accordingly.
                  settings={"sss.width": 0.15})
    sx, sy, sz = HALL
    stone = Material(albedo=(0.55, 0.52, 0.48), specular=0.15, specular_power=24, name="stone")
    floor = Material(albedo=(0.35, 0.33, 0.32), specular=0.5, specular_power=64, name="floor")
    plaster = Material(albedo=(0.6, 0.58, 0.55), specular=0.05, specular_power=8, name="plaster")
    metal = Material(albedo=(0.3, 0.3, 0.32), specular=(0.9, 0.8, 0.6), specular_power=128, name="brass")
    lacquer = Material(albedo=(0.5, 0.08, 0.06), specular=0.6, specular_power=96, name="lacquer")
    skin = Material(albedo=(0.80, 0.57, 0.47), specular=0.25, specular_power=40, kind="skin", name="skin")
    eye = Material(albedo=(0.05, 0.05, 0.06), specular=1.0, specular_power=256, name="eye")

    def add(kind, material, t=(0, 0, 0), r=(0, 0, 0), s=1.0, **params):
        scene.add_mesh(primitive(kind, **params), material=material,
                       transform=transform_matrix(t, r, s))

    # The hall: floor, three walls and a ceiling (the camera looks in through the open side).
    add("plane", floor, size=[sx, sz])
    add("box", plaster, t=(0, sy / 2, -sz / 2), extents=[sx, sy, 0.2])
    add("box", plaster, t=(-sx / 2, sy / 2, 0), extents=[0.2, sy, sz])
    add("box", plaster, t=(sx / 2, sy / 2, 0), extents=[0.2, sy, sz])
    add("box", plaster, t=(0, sy, 0), extents=[sx, 0.2, sz])
    # Two rows of columns with plinths.
    for x in (-4.0, 4.0):
        for z in np.linspace(-6.0, 4.0, 5):
            add("cylinder", stone, t=(x, sy / 2, z), radius=0.32, height=sy)
            add("box", stone, t=(x, 0.15, z), extents=[0.9, 0.3, 0.9])
    # A few objects on the floor.
    add("box", lacquer, t=(-1.8, 0.45, -1.5), r=(0, 25, 0), extents=[0.9, 0.9, 0.9])
    add("sphere", metal, t=(2.0, 0.6, -2.2), radius=0.6)
    add("capsule", stone, t=(1.4, 0.25, 0.8), r=(0, 0, 90), radius=0.25, height=1.2)
    add("box", stone, t=(0.0, 0.55, -1.0), extents=[0.8, 1.1, 0.8])   # pedestal
    # A bust on the pedestal, built from primitives in head units (1 = 0.5 m).
    k, hx, hy, hz = 1.6, 0.0, 1.1, -1.0

    def head(kind, t, s=1.0, r=(0, 0, 0), **params):
        params = {n: v * k for n, v in params.items()}
        add(kind, skin, t=(hx + t[0] * k, hy + t[1] * k, hz + t[2] * k), r=r, s=s, **params)

    head("cylinder", (0, 0.1, 0), radius=0.11, height=0.25)                      # neck
    head("sphere", (0, 0.43, 0), s=(0.92, 1.12, 1.0), radius=0.25)               # skull
    head("sphere", (0, 0.30, 0.05), s=(0.8, 0.7, 0.85), radius=0.22)             # jaw
    head("capsule", (0, 0.42, 0.24), r=(-20, 0, 0), radius=0.035, height=0.09)   # nose
    for side in (-1, 1):
        head("sphere", (side * 0.23, 0.43, 0), s=(0.35, 1.0, 0.7), radius=0.07)    # ears
        add("sphere", eye, t=(hx + side * 0.085 * k, hy + 0.48 * k, hz + 0.215 * k), radius=0.03 * k)

    # Key and rim lights for the head, then the coloured point lights.
    scene.add_light(PointLight(position=(1.0, 2.3, 0.3), color=(1.0, 0.85, 0.7), intensity=1.6, radius=3.2,
                               shadows=True))
    scene.add_light(PointLight(position=(-1.0, 1.9, -2.2), color=(0.5, 0.7, 1.0), intensity=1.5, radius=3.0,
                               shadows=True))
    for orbit, color, intensity, radius in _orbiting_lights(lights, seed):
        scene.add_light(PointLight(position=orbit.at(time), color=color, intensity=intensity, radius=radius))
    # Ellipsoidal lights: long glows along the walls and a flattened pool on the floor.
    scene.add_light(EllipsoidLight(position=(0, 4.2, -7.6), radii=(7.0, 1.2, 1.6), color=(1.0, 0.55, 0.25), intensity=0.7, shadows=True))
    scene.add_light(EllipsoidLight(position=(-7.6, 2.5, -1.0), radii=(1.4, 2.0, 6.0), rotation=(0, 0, 10), color=(0.3, 0.5, 1.0), intensity=0.6, shadows=True))
    scene.add_light(EllipsoidLight(position=(7.6, 2.5, -1.0), radii=(1.4, 2.0, 6.0), rotation=(0, 0, -10), color=(0.9, 0.3, 0.8), intensity=0.6, shadows=True))
    scene.add_light(EllipsoidLight(position=(2.0, 0.2, -2.2), radii=(2.5, 0.6, 1.2), rotation=(0, 35, 0), color=(1.0, 0.8, 0.4), intensity=1.5))
    return scene
