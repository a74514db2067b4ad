"""Back faces of closed meshes are culled in the geometry pass: never visible in the frame.
Each case renders twice, culling allowed and culling forced off, and the frames must be
bitwise equal — from outside, from inside a closed mesh, through a near plane that cuts one,
and for mirrored instances."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

import rawk
from rawk.meshes import Geometry, primitive
from rawk.scene import transform_matrix


@pytest.mark.parametrize("kind", ["box", "sphere", "cylinder", "capsule"])
def test_primitives_with_volume_are_closed(kind):
    assert primitive(kind).closed


def test_open_inside_out_and_plane_meshes_are_not_closed():
    box = primitive("box")
    assert not primitive("plane").closed
    assert not Geometry.from_arrays(box.positions, box.indices[2:]).closed          # a face missing
    assert not Geometry.from_arrays(box.positions, box.indices[:, ::-1]).closed     # inside out
    ico = trimesh.creation.icosphere(subdivisions=2)
    assert Geometry.from_arrays(ico.vertices, ico.faces).closed
    twice = np.vstack([ico.faces, ico.faces])                                        # not manifold
    assert not Geometry.from_arrays(ico.vertices, twice).closed
    # Two pieces, the small one inside-out: the total volume is positive, the mesh is not closed.
    big, small = primitive("box", extents=[4, 4, 4]), primitive("box", extents=[1, 1, 1])
    pos = np.vstack([big.positions, small.positions])
    outward = np.vstack([big.indices, small.indices + len(big.positions)])
    assert Geometry.from_arrays(pos, outward).closed
    assert not Geometry.from_arrays(pos, np.vstack([big.indices, small.indices[:, ::-1] + len(big.positions)])).closed


def frames(gl_ctx, scene, w=48, h=36):
    """(culling allowed, culling off) renders of the scene."""
    out = []
    for allow in (True, False):
        with rawk.Renderer(w, h, ctx=gl_ctx, strict_gl=True,
                           settings=rawk.Settings(specular="rgb", light_buffer="rgba32f", aa="none")) as r:
            r.draw(scene)
            culled = sum(gm.closed for gm in r.pipeline.gpu_scene.meshes.values())
            for gm in r.pipeline.gpu_scene.meshes.values():
                gm.closed = gm.closed and allow
            r.pipeline.gpu_scene._opaque = None        # rebuild the batches with the flags
            out.append(r.render(scene))
    assert culled > 0
    return out


def assert_same(a, b):
    assert np.array_equal(a.hdr, b.hdr) and np.array_equal(a.depth, b.depth)


def objects(camera):
    scene = rawk.Scene(camera=rawk.Camera(**camera), ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[10, 10]), material=rawk.Material(albedo=(0.6, 0.6, 0.6)))
    scene.add_mesh(primitive("sphere", radius=0.5), material=rawk.Material(albedo=(0.8, 0.3, 0.2), specular=0.4),
                   transform=transform_matrix((-0.8, 0.5, 0.0)))
    scene.add_mesh(primitive("box"), material=rawk.Material(albedo=(0.2, 0.6, 0.3)),
                   transform=transform_matrix((0.8, 0.5, 0.2), rotation=(0, 30, 0), scale=(-1.0, 1.0, 1.2)))
    scene.add_mesh(primitive("capsule", radius=0.2, height=1.0), material=rawk.Material(albedo=(0.3, 0.3, 0.8)),
                   transform=transform_matrix((0.0, 0.3, 1.0), rotation=(0, 0, 90), scale=(1.0, -1.0, 1.0)))
    scene.add_light(rawk.PointLight((0.3, 2.0, 1.2), radius=6.0, intensity=1.5))
    return scene


def test_culling_is_invisible_from_outside_with_mirrored_instances(gl_ctx):
    a, b = frames(gl_ctx, objects(dict(position=(0.0, 2.5, 4.0), target=(0.0, 0.4, 0.0))))
    assert np.isfinite(a.depth).mean() > 0.5 and a.hdr.max() > 0.2
    assert_same(a, b)


def test_culling_is_off_from_inside_a_closed_mesh(gl_ctx):
    scene = objects(dict(position=(-0.8, 0.5, 0.0), target=(0.0, 0.5, -1.0)))     # in the sphere
    a, b = frames(gl_ctx, scene)
    assert np.isfinite(a.depth).all()                  # its inside fills the view
    assert_same(a, b)


def test_culling_is_off_where_the_near_plane_cuts_a_closed_mesh(gl_ctx):
    # The eye just outside a unit box's bounding sphere, off its corner (0.5, 0.5, 0.5), and
    # looking at its centre: the near plane (0.84 from the centre) clips the corner (0.866),
    # so the box's inside shows through the hole.
    eye = 0.89 / np.sqrt(3.0)
    scene = rawk.Scene(camera=rawk.Camera((eye, eye, eye), (0.0, 0.0, 0.0), near=0.05, fov_y=60.0))
    scene.add_mesh(primitive("box"), material=rawk.Material(albedo=(0.6, 0.5, 0.4)))
    scene.add_light(rawk.PointLight((0.0, 0.0, 0.0), radius=3.0))
    a, b = frames(gl_ctx, scene)
    assert (a.depth > 0.5).sum() > 20                  # the far faces' inside, seen through
    assert_same(a, b)
