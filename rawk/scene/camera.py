"""The camera: look-at or pose placement, perspective, intrinsics or orthographic projection."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from pyrr import matrix44

from rawk.errors import SceneError
from rawk.scene.values import (Field, FieldError, Invalid, Vec3, choice, matrix4, number,
                               positive, show_value, vector)
from rawk.scene.versioned import Versioned

# OpenCV's camera axes (x right, y down, z forward) are OpenGL's (x right, y up, looking
# down -z) with y and z negated: the same diagonal converts a pose either way.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
CONVENTIONS = ("opencv", "opengl")
PROJECTIONS = ("perspective", "orthographic")


def _intrinsics(value: Any) -> np.ndarray | None:
    """None, or a pinhole K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] as a read-only array."""
    if value is None:
        return None
    expected = "expected a 3x3 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
    rows = value.tolist() if isinstance(value, np.ndarray) and value.ndim == 2 else value
    if not isinstance(rows, (list, tuple)) or len(rows) != 3:
        raise Invalid(f"{expected}, got {show_value(value)}")
    k = []
    for i, row in enumerate(rows):
        try:
            k.append(vector(3)(row))
        except Invalid as e:
            raise Invalid(e.what, f"[{i}]{e.suffix}") from None
    k = np.array(k, np.float64)
    for (i, j), want in {(0, 1): 0.0, (1, 0): 0.0, (2, 0): 0.0, (2, 1): 0.0, (2, 2): 1.0}.items():
        if k[i, j] != want:
            what = " (skew is not supported)" if (i, j) == (0, 1) else ""
            raise Invalid(f"expected {want:g}{what}, got {show_value(k[i, j])}", f"[{i}][{j}]")
    for i, name in ((0, "fx"), (1, "fy")):
        if not k[i, i] > 0.0:
            raise Invalid(f"expected a focal length {name} > 0 (pixels), got {show_value(k[i, i])}",
                          f"[{i}][{i}]")
    k.setflags(write=False)
    return k


_intrinsics.schema = {"$comment": "3×3 matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], fx and fy > 0",
                      "type": "array", "minItems": 3, "maxItems": 3,
                      "prefixItems": [{"type": "array", "minItems": 3, "maxItems": 3,
                                       "prefixItems": [{"type": "number", "exclusiveMinimum": 0},
                                                       {"const": 0}, {"type": "number"}]},
                                      {"type": "array", "minItems": 3, "maxItems": 3,
                                       "prefixItems": [{"const": 0},
                                                       {"type": "number", "exclusiveMinimum": 0},
                                                       {"type": "number"}]},
                                      {"const": [0, 0, 1]}]}


def _pose(value: Any, convention: str) -> tuple[Vec3, Vec3, Vec3]:
    """(position, target, up) of a rigid cam_to_world matrix in ``convention``."""
    m = matrix4(value)
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), rtol=0.0, atol=1e-6) or np.linalg.det(r) < 0.0:
        raise Invalid("expected a rigid pose (a rotation and a translation: orthonormal "
                      "columns, determinant +1, no scale)")
    if convention == "opencv":
        m = m @ _CV_TO_GL
    position = m[:3, 3]
    # The look-at of (position, position + forward, camera y) rebuilds this rotation.
    return tuple(position), tuple(position - m[:3, 2]), tuple(m[:3, 1])


class Camera(Versioned):
    """A pinhole or orthographic camera.

    Placed by look-at (``position``, ``target``, ``up``) or by a camera-to-world pose
    (:meth:`from_pose`, :meth:`from_intrinsics`, :meth:`orthographic`, which turn the pose
    into the same three fields). Its projection is one of: perspective with the vertical
    field of view ``fov_y`` (degrees, square pixels); perspective from intrinsics ``K``
    (pixels, OpenCV's convention: the centre of the top-left pixel is (0, 0)), for the
    render's width and height; orthographic with ``view_height`` world units from the
    bottom to the top edge of the image (the width follows the aspect ratio).
    """

    _fields = {
        "position": Field(vector(3), "The eye point.", "m",
                          default="**required**, unless `cam_to_world` places the camera"),
        "target": Field(vector(3), "The point looked at; not `position`.", "m",
                        default="**required**, unless `cam_to_world` places the camera"),
        "up": Field(vector(3), "The direction that is up in the picture; any length, not "
                    "parallel to `target` − `position`."),
        "fov_y": Field(number(0.0, 180.0, lo_open=True, hi_open=True),
                       "Vertical field of view; the horizontal one follows from the frame's "
                       "aspect ratio.", "degrees"),
        "near": Field(positive, "Distance to the near clipping plane.", "m"),
        "far": Field(positive, "Distance to the far clipping plane; more than `near`.", "m"),
        "projection": Field(choice(*PROJECTIONS), "`perspective` (by `fov_y`, or by `K`) or "
                            "`orthographic` (by `view_height`)."),
        "K": Field(_intrinsics, "Pinhole intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in "
                   "pixels of the rendered size, OpenCV's convention (the centre of the top-left "
                   "pixel is (0, 0)); replaces `fov_y`. No skew.", "pixels",
                   default="none: `fov_y` sets the projection"),
        "view_height": Field(positive, "Height of the orthographic view, bottom to top edge "
                             "(the width follows the aspect ratio).", "m"),
    }
    position: Vec3
    target: Vec3
    up: Vec3
    fov_y: float
    near: float
    far: float
    projection: str
    K: np.ndarray | None
    view_height: float

    def __init__(self, position, target, up=(0.0, 1.0, 0.0), fov_y: float = 50.0,
                 near: float = 0.05, far: float = 100.0, projection: str = "perspective",
                 K: Any = None, view_height: float = 2.0):
        super().__init__(position=position, target=target, up=up, fov_y=fov_y, near=near, far=far,
                         projection=projection, K=K, view_height=view_height)

    @classmethod
    def from_pose(cls, cam_to_world, convention: str = "opencv", **fields: Any) -> Camera:
        """A camera placed by a rigid 4×4 camera-to-world matrix: ``"opencv"`` (x right, y
        down, z forward) or ``"opengl"`` (x right, y up, looking down −z) camera axes."""
        try:
            convention = choice(*CONVENTIONS)(convention)
        except Invalid as e:
            raise FieldError(cls.__name__, "convention", e.what) from None
        try:
            position, target, up = _pose(cam_to_world, convention)
        except Invalid as e:
            raise FieldError(cls.__name__, "cam_to_world", e.what, e.suffix) from None
        return cls(position=position, target=target, up=up, **fields)

    @classmethod
    def from_intrinsics(cls, K, cam_to_world, convention: str = "opencv", near: float = 0.05,
                        far: float = 100.0) -> Camera:
        """A pinhole camera from K (fx ≠ fy and any principal point allowed) and a pose."""
        return cls.from_pose(cam_to_world, convention, K=K, near=near, far=far)

    @classmethod
    def orthographic(cls, view_height: float, position=None, target=None, up=(0.0, 1.0, 0.0),
                     cam_to_world=None, convention: str = "opencv", near: float = 0.05,
                     far: float = 100.0) -> Camera:
        """An orthographic camera ``view_height`` world units tall, by look-at or a pose."""
        fields = dict(projection="orthographic", view_height=view_height, near=near, far=far)
        if cam_to_world is not None:
            if position is not None or target is not None:
                raise FieldError(cls.__name__, "cam_to_world",
                                 "expected either cam_to_world or position/target, got both")
            return cls.from_pose(cam_to_world, convention, **fields)
        return cls(position=position, target=target, up=up, **fields)

    def _check(self, v: dict[str, Any]) -> None:
        if not v["far"] > v["near"]:
            raise Invalid(f"expected a number > near ({v['near']:g}), got {v['far']:g}",
                          field="far")
        if v["K"] is not None and v["projection"] != "perspective":
            raise Invalid("expected no K with an orthographic projection (K is a pinhole's)",
                          field="K")
        # Plain float arithmetic: numpy's overhead on 3-vectors dominated validating job lines.
        t, p = v["target"], v["position"]
        fx, fy, fz = t[0] - p[0], t[1] - p[1], t[2] - p[2]
        if not (fx or fy or fz):
            raise Invalid(f"expected a point different from position, got {show_value(v['target'])}",
                          field="target")
        ux, uy, uz = v["up"]
        if not (ux or uy or uz):
            raise Invalid("expected a non-zero direction, got [0, 0, 0]", field="up")
        cross = math.hypot(fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux)
        sine = cross / math.hypot(fx, fy, fz) / math.hypot(ux, uy, uz)
        if not sine >= 1e-6:
            raise Invalid(f"expected a direction not parallel to the view direction "
                          f"(target - position), got {show_value(v['up'])}", field="up")

    def view_matrix(self) -> np.ndarray:
        """World → view (OpenGL look-at; the camera looks down −z)."""
        # pyrr's matrix44 is laid out for row vectors (v @ M): transposed for M @ v.
        return np.ascontiguousarray(matrix44.create_look_at(
            self.position, self.target, self.up, dtype=np.float64).T)

    def cam_to_world(self, convention: str = "opencv") -> np.ndarray:
        """The rigid 4×4 camera-to-world pose, camera axes as ``convention`` names them."""
        convention = choice(*CONVENTIONS)(convention)
        m = np.linalg.inv(self.view_matrix())
        return m @ _CV_TO_GL if convention == "opencv" else m

    def world_to_cam(self, convention: str = "opencv") -> np.ndarray:
        """The inverse of :meth:`cam_to_world`."""
        return np.linalg.inv(self.cam_to_world(convention))

    def intrinsics(self, width: int, height: int) -> np.ndarray | None:
        """K of this camera at ``width`` × ``height`` pixels (OpenCV's pixel convention);
        None for an orthographic camera."""
        if self.projection == "orthographic":
            return None
        if self.K is not None:
            return np.array(self.K)
        f = height / (2.0 * math.tan(math.radians(self.fov_y) / 2.0))
        return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])

    def projection_matrix(self, aspect: float, size: tuple[int, int] | None = None) -> np.ndarray:
        """View → clip (OpenGL, depth mapped to [−1, 1], +y the image's top); aspect =
        width/height. A camera with ``K`` needs the image ``size`` (width, height)."""
        try:
            aspect = positive(aspect)
        except Invalid as e:
            raise FieldError("Camera.projection_matrix", "aspect", e.what) from None
        n, f = self.near, self.far
        # pyrr lays out its matrices for row vectors (v @ M): each is transposed for M @ v.
        if self.projection == "orthographic":
            half_h = self.view_height / 2.0
            m = matrix44.create_orthogonal_projection(-half_h * aspect, half_h * aspect, -half_h,
                                                      half_h, n, f, dtype=np.float64)
        elif self.K is None:
            m = matrix44.create_perspective_projection(self.fov_y, aspect, n, f, dtype=np.float64)
        else:
            if size is None:
                raise FieldError("Camera.projection_matrix", "size",
                                 "expected the image (width, height): K is in pixels")
            w, h = size
            (fx, _, cx), (_, fy, cy), _ = self.K
            # The near plane's edges: pixel u's centre is window x = u + 0.5, so the image's
            # left edge lies cx + 0.5 pixels left of the principal point (OpenCV's pixels).
            m = matrix44.create_perspective_projection_from_bounds(
                -n * (cx + 0.5) / fx, n * (w - cx - 0.5) / fx,
                -n * (h - cy - 0.5) / fy, n * (cy + 0.5) / fy, n, f, dtype=np.float64)
        return np.ascontiguousarray(m.T)

    def metadata(self, width: int, height: int) -> dict[str, Any]:
        """What a dataset frame records of this camera (JSON-ready, conventions named)."""
        k = self.intrinsics(width, height)
        # One look-at and its inverse for every convention (a frame records this each time).
        gl_pose = np.linalg.inv(self.view_matrix())
        poses = {c: gl_pose @ _CV_TO_GL if c == "opencv" else gl_pose for c in CONVENTIONS}
        return {
            "projection": self.projection,
            "width": width, "height": height, "near": self.near, "far": self.far,
            "K": None if k is None else k.tolist(),
            "view_height": self.view_height if self.projection == "orthographic" else None,
            "cam_to_world": {c: pose.tolist() for c, pose in poses.items()},
            "world_to_cam": {c: np.linalg.inv(pose).tolist() for c, pose in poses.items()},
            "projection_matrix_opengl": self.projection_matrix(width / height,
                                                               (width, height)).tolist(),
            "pixel_convention": "OpenCV: the centre of the top-left pixel is (0, 0), "
                                "x right, y down",
        }


# Scene-file and job-line camera keys besides the Camera fields: a pose that places it.
POSE_FIELDS = {
    "cam_to_world": Field(matrix4, "Rigid camera-to-world pose (4×4, row-major), in place of "
                          "`position`/`target`/`up`.", "m",
                          default="none: `position` and `target` place the camera"),
    "convention": Field(choice(*CONVENTIONS), "Camera axes of `cam_to_world`: `opencv` (x "
                        "right, y down, z forward) or `opengl` (x right, y up, looking down "
                        "−z); only with `cam_to_world`.", default="opencv"),
}
CAMERA_KEYS = tuple(Camera._fields) + tuple(POSE_FIELDS)


def camera_from_spec(spec: Mapping[str, Any], base: Camera | None = None) -> Camera:
    """A Camera from scene-file/job-line keys over ``base``'s fields (its placement is
    replaced whole by a ``cam_to_world``); FieldErrors name the key."""
    spec = dict(spec)
    if "convention" in spec and "cam_to_world" not in spec:
        raise FieldError("camera", "convention", "expected it only with 'cam_to_world'")
    if "cam_to_world" in spec:
        placed = [k for k in ("position", "target", "up") if k in spec]
        if placed:
            raise FieldError("camera", placed[0], "expected either 'cam_to_world' or "
                             "'position'/'target'/'up', got both")
        try:
            convention = choice(*CONVENTIONS)(spec.pop("convention", "opencv"))
        except Invalid as e:
            raise FieldError("camera", "convention", e.what) from None
        try:
            position, target, up = _pose(spec.pop("cam_to_world"), convention)
        except Invalid as e:
            raise FieldError("camera", "cam_to_world", e.what, e.suffix) from None
        spec.update(position=position, target=target, up=up)
    # A base's intrinsics do not carry over to an orthographic camera, nor past a new fov_y.
    drop_k = spec.get("projection") == "orthographic" or ("fov_y" in spec and "K" not in spec)
    if base is not None:
        # A copy of the (valid) base with only the given keys validated: a batch of 100,000
        # job lines builds one camera per line.
        unknown = [k for k in spec if k not in Camera._fields]
        if unknown:
            raise FieldError("Camera", unknown[0], f"unknown camera field; expected one of "
                             f"{', '.join(CAMERA_KEYS)}")
        camera = object.__new__(Camera)
        camera.__dict__.update(base.__dict__)   # its version is stamped anew by update()
        camera.update(**({"K": None} if drop_k and "K" not in spec else {}), **spec)
        return camera
    fields = dict(spec)
    for key in ("position", "target"):
        if key not in fields:
            raise SceneError(f"camera: missing required key '{key}' (or give 'cam_to_world')")
    return Camera(**fields)
