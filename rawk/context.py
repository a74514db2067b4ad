"""OpenGL contexts (headless EGL, or a GLFW window's) and the raw-GL gaps of moderngl.

moderngl wraps almost all of GL 3.3 but not layered attachments (``glFramebufferTexture``,
needed to render all six cube faces in one pass), the stencil state, nor GL_MIRRORED_REPEAT
(its ``repeat_x``/``repeat_y`` give REPEAT or CLAMP_TO_EDGE only). Those few entry
points are fetched here through the platform's ``GetProcAddress`` and called by ctypes;
nothing else in rawk touches ctypes but rawk.devices (EGL device queries).
"""
from __future__ import annotations

import ctypes
import ctypes.util
from typing import Callable

import moderngl

from .errors import ContextError

GL_REQUIRED = 330
GL_COMPUTE = 430      # compute shaders: light_bounds=compute, screen_path=compute


def compute_available(ctx: moderngl.Context) -> bool:
    """Whether ``ctx`` runs compute shaders (OpenGL 4.3)."""
    return ctx.version_code >= GL_COMPUTE


_DEBIAN_HINT = "install the Debian packages libegl1 and libgl1-mesa-dri (or your GPU vendor's EGL driver)"


def create_headless(gpu: int | None = None) -> moderngl.Context:
    """A standalone OpenGL core context on EGL device ``gpu`` (default: the first): 4.3
    (compute shaders) where the driver offers it, else 3.3, the baseline."""
    kwargs = {"backend": "egl", "require": GL_REQUIRED}
    if gpu is not None:
        if not isinstance(gpu, int) or isinstance(gpu, bool) or gpu < 0:
            raise ContextError(f"gpu: expected a device index >= 0, got {gpu!r}")
        kwargs["device_index"] = gpu
    try:
        # A driver may hand a 3.3 request exactly 3.3 (as the spec allows): ask for 4.3 first.
        ctx = moderngl.create_standalone_context(**{**kwargs, "require": GL_COMPUTE})
    except Exception:  # noqa: BLE001 - no 4.3 here (or no EGL): the 3.3 request says which
        ctx = None
    if ctx is not None:
        return _checked(ctx)
    try:
        ctx = moderngl.create_standalone_context(**kwargs)
    except Exception as e:  # glcontext raises bare Exception with the driver's words
        msg = str(e)
        if "not loaded" in msg or "libEGL" in msg:
            raise ContextError(f"EGL is missing: could not load libEGL.so.1; {_DEBIAN_HINT}") from e
        if "device index" in msg:
            raise ContextError(f"EGL: {msg}") from e
        raise ContextError(f"could not create an OpenGL {GL_REQUIRED // 100}.{GL_REQUIRED % 100 // 10} "
                           f"core context through EGL ({msg}); {_DEBIAN_HINT}") from e
    return _checked(ctx)


def _checked(ctx: moderngl.Context) -> moderngl.Context:
    if ctx.version_code < GL_REQUIRED:
        version = ctx.info.get("GL_VERSION", ctx.version_code)
        ctx.release()
        raise ContextError(f"OpenGL 3.3 is required but the driver offers {version}; {_DEBIAN_HINT}")
    return ctx


def _egl_loader() -> Callable[[bytes], int]:
    lib = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    get = lib.eglGetProcAddress
    get.restype, get.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
    return lambda name: get(name) or 0


class RawGL:
    """The handful of GL entry points moderngl does not wrap."""

    FRAMEBUFFER = 0x8D40
    COLOR_ATTACHMENT0 = 0x8CE0
    STENCIL_TEST = 0x0B90

    def __init__(self, loader: Callable[[bytes], int] | None = None) -> None:
        loader = loader or _egl_loader()
        self._fns: dict[str, Callable] = {}
        self._loader = loader

    def _fn(self, name: str, *argtypes) -> Callable:
        fn = self._fns.get(name)
        if fn is None:
            addr = self._loader(name.encode())
            if not addr:
                raise ContextError(f"the GL driver does not export {name}")
            fn = ctypes.CFUNCTYPE(None, *argtypes)(addr)
            self._fns[name] = fn
        return fn

    def framebuffer_texture(self, fbo_glo: int, attachment: int, texture_glo: int, level: int = 0) -> None:
        """``glFramebufferTexture`` on framebuffer ``fbo_glo``: attaches every layer (all six
        faces of a cube map), so a geometry shader can pick one with ``gl_Layer``."""
        bind = self._fn("glBindFramebuffer", ctypes.c_uint, ctypes.c_uint)
        attach = self._fn("glFramebufferTexture", ctypes.c_uint, ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        bind(self.FRAMEBUFFER, fbo_glo)
        attach(self.FRAMEBUFFER, attachment, texture_glo, level)
        bind(self.FRAMEBUFFER, 0)

    def framebuffer_texture_layer(self, fbo_glo: int, attachment: int, texture_glo: int, layer: int,
                                  level: int = 0) -> None:
        """``glFramebufferTextureLayer``: attach one layer of an array texture."""
        bind = self._fn("glBindFramebuffer", ctypes.c_uint, ctypes.c_uint)
        attach = self._fn("glFramebufferTextureLayer", ctypes.c_uint, ctypes.c_uint, ctypes.c_uint,
                          ctypes.c_int, ctypes.c_int)
        bind(self.FRAMEBUFFER, fbo_glo)
        attach(self.FRAMEBUFFER, attachment, texture_glo, level, layer)
        bind(self.FRAMEBUFFER, 0)

    # -- texture wrap: GL_REPEAT, GL_CLAMP_TO_EDGE, GL_MIRRORED_REPEAT
    WRAPS = {"repeat": 0x2901, "clamp_to_edge": 0x812F, "mirrored_repeat": 0x8370}

    def texture_wrap(self, texture_glo: int, wrap_s: str, wrap_t: str) -> None:
        """GL_TEXTURE_WRAP_S/T of a 2D texture (``WRAPS`` names), bound on the active unit
        and that unit's binding restored: moderngl's bindings stay as it left them."""
        get = self._fn("glGetIntegerv", ctypes.c_uint, ctypes.POINTER(ctypes.c_int))
        bind = self._fn("glBindTexture", ctypes.c_uint, ctypes.c_uint)
        param = self._fn("glTexParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        bound = ctypes.c_int(0)
        get(0x8069, ctypes.byref(bound))            # GL_TEXTURE_BINDING_2D
        bind(0x0DE1, texture_glo)                   # GL_TEXTURE_2D
        param(0x0DE1, 0x2802, self.WRAPS[wrap_s])   # GL_TEXTURE_WRAP_S
        param(0x0DE1, 0x2803, self.WRAPS[wrap_t])   # GL_TEXTURE_WRAP_T
        bind(0x0DE1, bound.value)

    def flush(self) -> None:
        """``glFlush``: hand the queued commands to the GPU now (moderngl has only finish)."""
        self._fn("glFlush")()

    # -- timer queries: 64-bit results and a non-blocking availability test, both of which
    # moderngl's Query lacks (its 32-bit result wraps after 4.29 s on slow software GL).
    TIME_ELAPSED, QUERY_RESULT, QUERY_RESULT_AVAILABLE = 0x88BF, 0x8866, 0x8867

    def gen_query(self) -> int:
        out = ctypes.c_uint(0)
        self._fn("glGenQueries", ctypes.c_int, ctypes.POINTER(ctypes.c_uint))(1, ctypes.byref(out))
        return out.value

    def delete_query(self, q: int) -> None:
        self._fn("glDeleteQueries", ctypes.c_int, ctypes.POINTER(ctypes.c_uint))(1, ctypes.byref(ctypes.c_uint(q)))

    def begin_timer(self, q: int) -> None:
        self._fn("glBeginQuery", ctypes.c_uint, ctypes.c_uint)(self.TIME_ELAPSED, q)

    def end_timer(self) -> None:
        self._fn("glEndQuery", ctypes.c_uint)(self.TIME_ELAPSED)

    def timestamp(self, q: int) -> None:
        """``glQueryCounter(GL_TIMESTAMP)``: allowed while a time-elapsed query runs."""
        self._fn("glQueryCounter", ctypes.c_uint, ctypes.c_uint)(q, 0x8E28)

    def query_ready(self, q: int) -> bool:
        out = ctypes.c_uint(0)
        self._fn("glGetQueryObjectuiv", ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint))(
            q, self.QUERY_RESULT_AVAILABLE, ctypes.byref(out))
        return bool(out.value)

    def query_ns(self, q: int) -> int:
        out = ctypes.c_uint64(0)
        self._fn("glGetQueryObjectui64v", ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint64))(
            q, self.QUERY_RESULT, ctypes.byref(out))
        return out.value

    # -- depth-stencil: moderngl allocates depth textures only as DEPTH_COMPONENT24 and its
    # clears leave the stencil alone.
    STENCIL_ATTACHMENT = 0x8D20

    def make_depth_stencil(self, texture_glo: int, width: int, height: int) -> None:
        """Re-specify a 2D texture's storage as DEPTH24_STENCIL8 (GL_TEXTURE_2D, unit 0)."""
        self._fn("glActiveTexture", ctypes.c_uint)(0x84C0)
        self._fn("glBindTexture", ctypes.c_uint, ctypes.c_uint)(0x0DE1, texture_glo)
        self._fn("glTexImage2D", ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                 ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p)(
            0x0DE1, 0, 0x88F0, width, height, 0, 0x84F9, 0x84FA, None)   # DEPTH24_STENCIL8, UNSIGNED_INT_24_8

    def clear_stencil(self, value: int = 0) -> None:
        """Clear the bound framebuffer's stencil to ``value`` (all bits writable)."""
        self._fn("glStencilMask", ctypes.c_uint)(0xFF)
        self._fn("glClearBufferiv", ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int))(
            0x1802, 0, ctypes.byref(ctypes.c_int(value)))   # GL_STENCIL, draw buffer 0

    def clear_color_int(self, value: int, draw_buffer: int = 0) -> None:
        """Clear one integer colour attachment of the bound framebuffer to ``value`` (glClear
        leaves integer attachments undefined)."""
        ints = (ctypes.c_int * 4)(value, value, value, value)
        self._fn("glClearBufferiv", ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int))(
            0x1800, draw_buffer, ints)   # GL_COLOR

    def stencil(self, enable: bool, func: int = 0x0207, ref: int = 0, mask: int = 0xFF,
                op: tuple[int, int, int] = (0x1E00, 0x1E00, 0x1E00), write_mask: int = 0xFF) -> None:
        """Stencil test state (defaults: GL_ALWAYS, keep/keep/keep)."""
        enable_fn = self._fn("glEnable" if enable else "glDisable", ctypes.c_uint)
        enable_fn(self.STENCIL_TEST)
        if enable:
            self._fn("glStencilFunc", ctypes.c_uint, ctypes.c_int, ctypes.c_uint)(func, ref, mask)
            self._fn("glStencilOp", ctypes.c_uint, ctypes.c_uint, ctypes.c_uint)(*op)
            self._fn("glStencilMask", ctypes.c_uint)(write_mask)
