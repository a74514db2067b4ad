"""A small text overlay drawn by rawk itself, for the viewer's timings, settings and help.

At start-up the printable ASCII glyphs of Pillow's default font are baked into one 8-bit
coverage texture (a 16-column grid of cells, plus one solid cell for panel backgrounds);
each frame the lines of text become textured quads in window pixels, drawn in one call
with ``glsl/overlay/text.vert`` / ``text.frag``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import moderngl
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .shaders import ProgramCache

FIRST, LAST = 32, 126       # printable ASCII; anything else is drawn as "?"
SOLID = LAST - FIRST + 1    # index of the all-covered cell after the glyphs
COLUMNS = 16
PAD = 1                     # texels around each glyph in its cell (Pillow may draw at x = -1)
MARGIN = 4                  # pixels between the window edge, the panel and its text
GUTTER = 8                  # pixels between the columns of tab-separated text
PANEL = (0.0, 0.0, 0.0, 0.6)   # translucent black behind the text, for contrast on any image

RGBA = tuple[float, float, float, float]
Line = tuple[str, RGBA]


@dataclass(frozen=True)
class Font:
    """The baked atlas: coverage (rows top-down), cell size and per-glyph advance in pixels."""
    atlas: np.ndarray        # (rows * cell_h, COLUMNS * cell_w) uint8
    cell: tuple[int, int]    # (w, h)
    advance: np.ndarray      # (SOLID + 1,) int: pen advance of each glyph

    @property
    def line_height(self) -> int:
        return self.cell[1] - PAD   # cells overlap by their padding

    @classmethod
    def bake(cls) -> "Font":
        font = ImageFont.load_default()
        chars = [chr(c) for c in range(FIRST, LAST + 1)]
        boxes = [font.getbbox(c) for c in chars]
        cw = max(b[2] for b in boxes) + 2 * PAD
        ch = max(b[3] for b in boxes) + 2 * PAD
        rows = -(-(SOLID + 1) // COLUMNS)   # enough rows for the glyphs and the solid cell
        img = Image.new("L", (COLUMNS * cw, rows * ch), 0)
        draw = ImageDraw.Draw(img)
        for i, char in enumerate(chars):
            draw.text(((i % COLUMNS) * cw + PAD, (i // COLUMNS) * ch + PAD), char, font=font,
                      fill=255)
        draw.rectangle([(SOLID % COLUMNS) * cw, (SOLID // COLUMNS) * ch,
                        (SOLID % COLUMNS + 1) * cw - 1, (SOLID // COLUMNS + 1) * ch - 1], fill=255)
        advance = np.array([round(font.getlength(c)) for c in chars] + [cw], np.int32)
        return cls(np.asarray(img), (cw, ch), advance)

    def width(self, text: str) -> int:
        """Pen advance of ``text`` in pixels."""
        return int(self.advance[_glyphs(text)].sum())


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _glyphs(text: str) -> np.ndarray:
    codes = np.frombuffer(text.encode("ascii", "replace"), np.uint8).astype(np.int32)
    codes[(codes < FIRST) | (codes > LAST)] = ord("?")
    return codes - FIRST


def _quads(x0, y0, x1, y1, u0, v0, u1, v1, color) -> np.ndarray:
    """Two triangles per quad: (n * 6, 8) rows of x, y, u, v, r, g, b, a, from scalars or
    arrays of n."""
    x0, y0, x1, y1, u0, v0, u1, v1 = np.broadcast_arrays(
        *map(np.atleast_1d, (x0, y0, x1, y1, u0, v0, u1, v1)))
    corners = [(x0, y0, u0, v0), (x1, y0, u1, v0), (x0, y1, u0, v1),
               (x1, y0, u1, v0), (x1, y1, u1, v1), (x0, y1, u0, v1)]
    xyuv = np.stack([np.stack(c, -1) for c in corners], 1)   # (n, 6, 4)
    rgba = np.broadcast_to(np.asarray(color, np.float32), xyuv.shape[:2] + (4,))
    return np.concatenate([xyuv, rgba], -1).reshape(-1, 8).astype(np.float32)


class Overlay:
    """``overlay.draw(left_lines, right_lines, (width, height))`` over the bound framebuffer;
    a line is ``(text, rgba)``."""

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache) -> None:
        self.ctx = ctx
        self.font = Font.bake()
        h, w = self.font.atlas.shape
        self.texture = ctx.texture((w, h), 1, self.font.atlas.tobytes())
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)   # pixel-exact glyphs
        self.program = programs.get("overlay/text.vert", "overlay/text.frag")
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def layout(self, lines: Sequence[Line]) -> list[list[tuple[int, str]]]:
        """Each line's fields with their x offsets in pixels. A tab separates columns,
        aligned across each run of consecutive lines that have tabs; a column holding only
        numbers is right-aligned (the font's digits share one width)."""
        rows = [text.split("\t") for text, _ in lines]
        placed: list[list[tuple[int, str]]] = []
        i = 0
        while i < len(rows):
            j = i + 1
            while len(rows[i]) > 1 and j < len(rows) and len(rows[j]) > 1:
                j += 1
            block = rows[i:j]
            columns = [[r[c] for r in block if c < len(r)] for c in range(max(map(len, block)))]
            widths = [max(map(self.font.width, col)) for col in columns]
            numeric = [all(map(_is_number, col)) for col in columns]
            for r in block:
                x, fields = 0, []
                for c, text in enumerate(r):
                    pad = widths[c] - self.font.width(text) if numeric[c] else 0
                    fields.append((x + pad, text))
                    x += widths[c] + GUTTER
                placed.append(fields)
            i = j
        return placed

    def panel(self, lines: Sequence[Line]) -> tuple[np.ndarray, int]:
        """The quads of a panel of ``lines`` (its top left at the origin, in pixels) and its
        width including margins."""
        f = self.font
        cw, ch = f.cell
        ah, aw = f.atlas.shape
        placed = self.layout(lines)
        text_width = max((x + f.width(t) for fields in placed for x, t in fields), default=0)
        width = text_width + 2 * MARGIN
        height = len(lines) * f.line_height + 2 * MARGIN
        solid = ((SOLID % COLUMNS) + 0.5) * cw / aw, ((SOLID // COLUMNS) + 0.5) * ch / ah
        parts = [_quads(0, 0, width, height, *solid, *solid, PANEL)]
        for row, (fields, (_, color)) in enumerate(zip(placed, lines)):
            for x0, text in fields:
                g = _glyphs(text)
                if not len(g):
                    continue
                x = MARGIN + x0 + np.concatenate([[0], np.cumsum(f.advance[g])[:-1]]) - PAD
                y = MARGIN + row * f.line_height - PAD
                u, v = (g % COLUMNS) * cw / aw, (g // COLUMNS) * ch / ah
                parts.append(_quads(x, y, x + cw, y + ch, u, v, u + cw / aw, v + ch / ah, color))
        return np.concatenate(parts), width

    def draw(self, left: Sequence[Line], right: Sequence[Line], size: tuple[int, int],
             scale: int = 1) -> None:
        """Two panels at the top corners of the bound framebuffer of ``size`` pixels (the
        right one under the left where the window is too narrow for both), text magnified
        ``scale`` times (for high-DPI windows)."""
        (lv, lw), (rv, rw) = self.panel(left), self.panel(right)
        lv[:, :2] += MARGIN
        if lw + rw + 3 * MARGIN <= size[0] / scale:
            rv[:, :2] += (size[0] / scale - rw - MARGIN, MARGIN)
        else:
            rv[:, :2] += (MARGIN, 2 * MARGIN + lv[:, 1].max())
        verts = np.concatenate([lv, rv])
        verts[:, :2] *= scale
        data = verts.tobytes()
        if self.buffer is None or self.buffer.size < len(data):
            self._release_buffer()
            self.buffer = self.ctx.buffer(reserve=2 * len(data))   # room for longer text later
            self.vao = self.ctx.vertex_array(self.program, [(
                self.buffer, "2f 2f 4f", "in_position", "in_texcoord_0", "in_color")])
        self.buffer.write(data)
        self.program["u_viewport"].value = (float(size[0]), float(size[1]))
        self.texture.use(0)
        self.program["s_font"].value = 0
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_equation = moderngl.FUNC_ADD
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.vao.render(moderngl.TRIANGLES, vertices=len(verts))
        self.ctx.disable(moderngl.BLEND)

    def _release_buffer(self) -> None:
        if self.vao is not None:
            self.vao.release()
            self.buffer.release()
        self.vao = self.buffer = None

    def release(self) -> None:
        self._release_buffer()
        self.texture.release()
