"""GLSL loader: ``#include`` once, a generated ``#define`` block, ``#line`` for errors.

Shaders live as files under ``glsl/`` (shipped in the wheel as the ``rawk.glsl`` package).
A source is assembled as ``#version 330 core`` (``#version 430 core`` for a compute shader,
``*.comp``), the defines, then the file with each ``#include "x.glsl"`` replaced by that file
(once per program). Every chunk starts with
``#line 1 <n>`` where n indexes the list of files, so a driver message like ``3:12(5)``
maps back to ``glsl/include/lighting.glsl`` line 12.

A name is a file of ``glsl/`` (``"post/bloom_up.frag"``) or a user's own GLSL file: a
:class:`pathlib.Path`, an absolute path, or a relative path that names no file of ``glsl/``
but a file on disk (a custom stage's shader next to its module). A user's file is read
afresh each time a program is built from it; its ``#include "include/x.glsl"`` still resolve
to rawk's includes, and driver messages name it by its path. :func:`source` gives a file's
text with its includes inlined, for a program rawk does not build (your own moderngl
program sampling rawk's shadow maps through ``include/shadow_lookup.glsl``).

A full-screen fragment pass also runs as a compute shader (setting ``screen_path``) from
the same file, by :func:`assemble_screen`: one source per pass, whichever way it runs.
"""
from __future__ import annotations

import os
import re
from enum import Enum
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Mapping

import moderngl

from . import model
from .errors import ContextError

_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)
# Mesa: "0:12(5): error: ..."; NVIDIA: "0(12) : error C1008: ..."
_LOG_LINE = re.compile(r"^\s*(\d+)[:(](\d+)")


def _root():
    try:
        return resources.files("rawk.glsl")
    except ModuleNotFoundError:  # running from a source checkout without install
        return Path(__file__).resolve().parent.parent / "glsl"


def _user_file(name: "str | os.PathLike") -> Path | None:
    """The user's file ``name`` names (made absolute), or None for a file of rawk's glsl/."""
    if isinstance(name, os.PathLike) or os.path.isabs(name):
        return Path(name).absolute()
    if not _root().joinpath(name).is_file() and Path(name).is_file():
        return Path(name).absolute()
    return None


def read(name: "str | os.PathLike") -> str:
    """The text of ``glsl/<name>``, or of a user's GLSL file (read each time: it may change)."""
    path = _user_file(name)
    if path is None:
        return _read_rawk(name)
    try:
        return path.read_text()
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise ContextError(f"shader file {path} is missing (a user's GLSL file: a Path or an "
                           "absolute path, outside rawk's glsl/)") from None


@lru_cache(maxsize=None)
def _read_rawk(name: str) -> str:
    path = _root().joinpath(name)
    try:
        return path.read_text()
    except FileNotFoundError:
        raise ContextError(f"shader file glsl/{name} is missing from the installation") from None


def _name(name: "str | os.PathLike | None") -> str | None:
    """A program's file as the loader keeps it: a Path as its absolute path."""
    return str(Path(name).absolute()) if isinstance(name, os.PathLike) else name


def _key(name: "str | os.PathLike") -> str:
    """A file's entry in the list ``#line`` numbers index: a user's file by its absolute path."""
    path = _user_file(name)
    return name if path is None else str(path)


def source(name: "str | os.PathLike") -> str:
    """The text of ``glsl/<name>`` (or a user's file) with each ``#include`` inlined once and
    no ``#version``, ``#define`` or ``#line``: to put after your own ``#version`` line in a
    program rawk does not build (``source("include/shadow_lookup.glsl")``)."""
    seen: list[str] = []

    def inline(fname) -> list[str]:
        seen.append(_key(fname))
        out = []
        for line in read(fname).splitlines():
            m = _INCLUDE.match(line)
            if m is None:
                out.append(line)
                continue
            inc = m.group(1) if m.group(1).startswith("include/") else "include/" + m.group(1)
            if inc not in seen:
                out += inline(inc)
        return out

    return "\n".join(inline(name)) + "\n"


def _define_value(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, Enum):
        return str(value.value)
    return str(value)


def assemble(name: str, defines: Mapping[str, object]) -> tuple[str, list[str]]:
    """Source text of ``glsl/<name>`` and the list of files its ``#line`` numbers index."""
    files: list[str] = []
    # Compute shaders are GL 4.3; everything else stays within the GL 3.3 baseline.
    out = ["#version 430 core" if name.endswith(".comp") else "#version 330 core"]
    out += [f"#define {k} {_define_value(v)}" for k, v in sorted({**model.GLSL, **defines}.items())]

    def emit(fname) -> None:
        index = len(files)
        files.append(_key(fname))
        out.append(f"#line 1 {index}")
        for lineno, line in enumerate(read(fname).splitlines(), start=1):
            m = _INCLUDE.match(line)
            if m:
                inc = "include/" + m.group(1) if not m.group(1).startswith("include/") else m.group(1)
                if inc not in files:
                    emit(inc)
                out.append(f"#line {lineno + 1} {index}")
            else:
                out.append(line)

    emit(name)
    return "\n".join(out) + "\n", files


# What assemble_screen rewrites: a fragment output's declaration, main, and discard.
_OUTPUT = re.compile(r"^[ \t]*(?:layout\s*\(\s*location\s*=\s*\d+\s*\)\s*)?out\s+vec4\s+(\w+)\s*;", re.M)
_MAIN = re.compile(r"\bvoid\s+main\s*\(\s*\)")
_DISCARD = re.compile(r"\bdiscard\s*;")
# Work-group side of a screen pass as compute: 256 invocations, the compute light pass's tile.
SCREEN_GROUP = 16


def assemble_screen(fragment: "str | os.PathLike", defines: Mapping[str, object],
                    outputs: tuple[tuple[str, str, bool], ...]) -> tuple[str, list[str]]:
    """A full-screen fragment pass (``fullscreen.vert`` + ``fragment``) as a GL 4.3 compute
    shader, one invocation a pixel: ``outputs`` are (output variable, image format, add) in
    location order. The fragment's outputs become globals stored to image units 0, 1, ...
    (added to what the image holds where ``add``: the draw's ONE/ONE blending),
    ``gl_FragCoord`` the pixel's centre, ``discard`` leaving the pixel unwritten (as in
    ``main`` only, where a fragment shader may discard), and ``SCREEN_COMPUTE`` is 1."""
    fragment = _name(fragment)
    text, files = assemble(fragment, {**defines, "SCREEN_COMPUTE": True})
    body = text.split("\n", 1)[1]
    declared = set(_OUTPUT.findall(body))
    missing = [var for var, _, _ in outputs if var not in declared]
    if missing:
        raise ContextError(f"{fragment} declares no fragment output {', '.join(missing)} "
                           f"(it declares {', '.join(sorted(declared)) or 'none'})")
    body = _OUTPUT.sub(lambda m: f"vec4 {m.group(1)};", body)
    body = _DISCARD.sub("{ c_kept = false; return; }", body.replace("gl_FragCoord", "c_frag_coord"))
    body, mains = _MAIN.subn("void c_fragment_main()", body)
    if mains != 1:
        raise ContextError(f"{fragment}: a screen pass needs one 'void main()', found {mains}")
    head = ["#version 430 core",
            f"layout(local_size_x = {SCREEN_GROUP}, local_size_y = {SCREEN_GROUP}) in;",
            "uniform ivec2 u_screen_size;", "vec4 c_frag_coord;", "bool c_kept = true;"]
    stores = []
    for unit, (var, fmt, add) in enumerate(outputs):
        head.append(f"layout({fmt}, binding = {unit}) {'' if add else 'writeonly '}uniform image2D c_out{unit};")
        value = f"imageLoad(c_out{unit}, texel) + {var}" if add else var
        stores.append(f"    imageStore(c_out{unit}, texel, {value});")
    tail = ["void main() {",
            "    ivec2 texel = ivec2(gl_GlobalInvocationID.xy);",
            "    if (texel.x >= u_screen_size.x || texel.y >= u_screen_size.y) return;",
            "    c_frag_coord = vec4(vec2(texel) + 0.5, 0.5, 1.0);   // a fragment's window z: 0.5",
            "    c_fragment_main();",
            "    if (!c_kept) return;", *stores, "}"]
    return "\n".join(head) + "\n" + body + "\n".join(tail) + "\n", files


def _explain(log: str, files_by_stage: dict[str, list[str]]) -> str:
    """Rewrite the driver's ``N:LINE`` prefixes as ``glsl/file:LINE``."""
    lines = []
    for line in log.strip().splitlines():
        m = _LOG_LINE.match(line)
        if m:
            idx, lineno = int(m.group(1)), m.group(2)
            # The index is per stage; report every file it could mean when ambiguous.
            names = sorted({fs[idx] for fs in files_by_stage.values() if idx < len(fs)})
            where = " or ".join(f"{n if os.path.isabs(n) else 'glsl/' + n}:{lineno}"
                                for n in names) or f"{idx}:{lineno}"
            line = f"{where}: {line[m.end():].lstrip('():, ')}"
        lines.append(line)
    return "\n".join(lines) if lines else "(no driver message)"


def _defines_key(defines: Mapping[str, object]) -> tuple:
    """A program cache key's part for ``defines``: independent of their order."""
    return tuple(sorted((k, _define_value(v)) for k, v in defines.items()))


class ProgramCache:
    """One compiled program per (files, defines); programs are built once and reused."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._cache: dict[tuple, moderngl.Program | moderngl.ComputeShader] = {}

    def get(self, vertex: str, fragment: str | None = None, geometry: str | None = None,
            defines: Mapping[str, object] | None = None, varyings: tuple[str, ...] = ()) -> moderngl.Program:
        vertex, fragment, geometry = _name(vertex), _name(fragment), _name(geometry)
        defines = dict(defines or {})
        key = (vertex, fragment, geometry, _defines_key(defines), tuple(varyings))
        prog = self._cache.get(key)
        if prog is None:
            sources, files = {}, {}
            for stage, name in (("vertex_shader", vertex), ("fragment_shader", fragment),
                                ("geometry_shader", geometry)):
                if name:
                    sources[stage], files[stage] = assemble(name, defines)
            try:
                prog = self.ctx.program(**sources, varyings=varyings)
            except moderngl.Error as e:
                names = ", ".join(n for n in (vertex, geometry, fragment) if n)
                raise ContextError(f"GLSL program ({names}) failed to build:\n"
                                   f"{_explain(str(e), files)}") from None
            self._cache[key] = prog
        return prog

    def compute(self, name: str, defines: Mapping[str, object] | None = None) -> moderngl.ComputeShader:
        """The compute shader ``glsl/<name>`` (GL 4.3), built once per set of defines."""
        name = _name(name)
        defines = dict(defines or {})
        return self._compute(("compute", name, _defines_key(defines)), lambda: assemble(name, defines),
                             f"GLSL compute shader ({name}) failed to build")

    def screen(self, fragment: str, defines: Mapping[str, object] | None,
               outputs: tuple[tuple[str, str, bool], ...]) -> moderngl.ComputeShader:
        """The full-screen pass ``fragment`` as a compute shader (:func:`assemble_screen`),
        built once per set of defines and outputs."""
        fragment = _name(fragment)
        defines = dict(defines or {})
        return self._compute(("screen", fragment, _defines_key(defines), outputs),
                             lambda: assemble_screen(fragment, defines, outputs),
                             f"GLSL screen pass ({fragment}) failed to build as a compute shader")

    def _compute(self, key: tuple, assemble_source, failure: str) -> moderngl.ComputeShader:
        """The cached compute shader ``key``, else built from ``assemble_source()`` (a
        ContextError starting with ``failure`` where the driver refuses it)."""
        prog = self._cache.get(key)
        if prog is None:
            source, files = assemble_source()
            try:
                prog = self.ctx.compute_shader(source)
            except moderngl.Error as e:
                raise ContextError(f"{failure}:\n"
                                   f"{_explain(str(e), {'compute_shader': files})}") from None
            self._cache[key] = prog
        return prog

    def release(self) -> None:
        for prog in self._cache.values():
            prog.release()
        self._cache.clear()
