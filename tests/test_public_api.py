"""rawk's own tools use rawk's public API: the viewer, ``rawk bench``, ``rawk batch``, the CLI,
the demo, every benchmark script and every example import no private name, reach into no
renderer's ``pipeline`` and touch no other object's underscore attributes (read from the
source with ``ast``, so nothing is imported or run)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# The viewer and rawk batch are split by job into modules of their own (viewer_*, batch_*).
TOOLS = sorted({*ROOT.glob("rawk/viewer*.py"), *ROOT.glob("rawk/batch*.py"), ROOT / "rawk/bench.py",
                ROOT / "rawk/cli.py", ROOT / "rawk/demo.py", *ROOT.glob("benchmarks/*.py"),
                *ROOT.glob("examples/*.py")})
# Modules of the tools written for this repository (not the benchmarks' and examples' scripts).
MODULES = [p for p in TOOLS if p.parent.name == "rawk"]

# (file, underscore name) -> why the file cannot do without it.
ALLOWED = {
    ("benchmarks/peer.py", "_platform"):
        "pyrender's OffscreenRenderer has no public way to make its context current (the "
        "benchmark times rawk against it); third-party",
}


def private(name: str) -> bool:
    """``_x`` is private; ``__x__`` (dunders) are not."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def problems(path: Path, root: Path = ROOT) -> list[str]:
    """Every private import, ``.pipeline`` and foreign underscore attribute, as file:line."""
    rel = path.relative_to(root).as_posix()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
    found = []

    def fail(node: ast.AST, what: str, name: str | None = None) -> None:
        if name is None or (rel, name) not in ALLOWED:
            found.append(f"{rel}:{node.lineno}: {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = "." * node.level + (node.module or "")
            for part in (node.module or "").split("."):
                if private(part):
                    fail(node, f"imports from the private module {module}", part)
            for alias in node.names:
                if private(alias.name):
                    fail(node, f"imports the private name {alias.name} from {module}", alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                for part in alias.name.split("."):
                    if private(part):
                        fail(node, f"imports the private module {alias.name}", part)
        elif isinstance(node, ast.Attribute):
            if node.attr == "pipeline":
                fail(node, f"reaches into .pipeline ({ast.unparse(node)}); use the Renderer's "
                           "public methods")
            elif private(node.attr) and not (isinstance(node.value, ast.Name)
                                             and node.value.id in ("self", "cls")):
                fail(node, f"uses the private attribute {ast.unparse(node)}", node.attr)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in ("getattr", "setattr", "hasattr", "delattr") \
                and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) \
                and isinstance(node.args[1].value, str):
            name = node.args[1].value
            if name == "pipeline" or private(name):
                fail(node, f"{node.func.id}(..., {name!r}) reaches a private attribute", name)
    return found


def test_the_tools_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in TOOLS}
    assert {"rawk/viewer.py", "rawk/bench.py", "rawk/batch.py", "rawk/cli.py", "rawk/demo.py",
            "benchmarks/timing.py", "examples/render_model.py"} <= names


@pytest.mark.parametrize("path", TOOLS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_tools_use_only_the_public_api(path):
    found = problems(path)
    assert not found, "\n".join(found)


def test_the_checks_catch_what_they_are_for(tmp_path):
    src = tmp_path / "rawk" / "viewer_probe.py"
    src.parent.mkdir()
    src.write_text("from rawk.renderer import _frame\n"
                   "from ._hidden import x\n"
                   "import rawk._hidden\n"
                   "r.pipeline.textures['color']\n"
                   "r.ctx._private\n"
                   "getattr(r, '_secret')\n"
                   "self._own, cls._own, x.__dict__\n"
                   "from . import __version__\n")
    found = problems(src, tmp_path)
    lines = sorted(int(f.split(":")[1]) for f in found)
    assert lines == [1, 2, 3, 4, 5, 6], found


def test_allowances_are_still_needed():
    """An allowance nothing uses any more is dropped (the list stays the real exceptions)."""
    for (rel, name), why in ALLOWED.items():
        assert why
        path = ROOT / rel
        if path.exists():
            assert f".{name}" in path.read_text(encoding="utf-8"), (rel, name)


# -- the Renderer methods the tools use instead ---------------------------------------------

def test_render_is_draw_then_read(gl_ctx):
    """``Renderer.read`` reads what ``render`` would have, from the frame ``draw`` drew."""
    import numpy as np

    import rawk
    from rawk.demo import demo_scene
    from rawk.errors import PipelineError
    scene = demo_scene()
    outputs = ("color", "hdr", "depth", "normal", "albedo")
    with rawk.Renderer(48, 32, ctx=gl_ctx, strict_gl=True) as r:
        whole = r.render(scene, outputs=outputs)
        r.draw(scene)
        split = r.read(scene, outputs=outputs)
        for name in outputs:
            assert np.array_equal(getattr(whole, name), getattr(split, name)), name
        assert split.meta == whole.meta and set(split.stats["gpu_ms"]) == set(whole.stats["gpu_ms"])
        assert set(r.finish()) == set(whole.stats["gpu_ms"])      # the GPU is done: that frame's
        with pytest.raises(PipelineError, match="gbuffer.instance"):
            r.read(scene, outputs=("instance",))                  # not drawn without keep naming it
        r.draw(scene, keep=["gbuffer.instance"])
        instance = r.read(scene, outputs=("instance",)).instance
        assert np.array_equal(instance, r.render(scene, outputs=("instance",)).instance)
        r.draw(scene)
        light = r.read(scene, outputs=("light",)).slots["light"]    # slots read the same way
        assert np.array_equal(light, r.render(scene, outputs=("light",)).slots["light"])


def test_draw_with_hands_the_stages_the_settings_given(gl_ctx):
    import numpy as np

    import rawk
    from rawk.demo import demo_scene
    scene = demo_scene()
    asked: list[str] = []

    class Asking:
        """Settings that note each key a stage asks for."""
        def __init__(self, settings):
            self.settings = settings

        def get(self, key):
            asked.append(key)
            return self.settings.get(key)

        def __getattr__(self, name):
            asked.append(name)
            return getattr(self.settings, name)

    with rawk.Renderer(48, 32, settings=rawk.Settings(preset="fast"), ctx=gl_ctx) as r:
        plain = r.render(scene, outputs=("color",)).color
        stats = r.draw_with(scene, Asking(r.effective_settings(scene)))
        assert stats["stages"] == r.plan(scene) and "settings" not in stats
        assert {"pipeline", "aa"} <= set(asked)
        assert r.settings == rawk.Settings(preset="fast")         # the renderer's are unchanged
        assert np.array_equal(r.read(scene, outputs=("color",)).color, plain)
        # Other settings than the renderer's: the stages run with them, as given (not layered
        # with the scene's).
        other = rawk.Settings(preset="fast", aa="none").layered(scene.settings)
        assert "aa" not in r.draw_with(scene, other)["stages"]
        with rawk.Renderer(48, 32, settings=other, ctx=gl_ctx) as fresh:
            assert np.array_equal(r.read(scene, outputs=("color",)).color,
                                  fresh.render(scene, outputs=("color",)).color)
