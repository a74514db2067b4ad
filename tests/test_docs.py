"""The README's settings table is the one the settings metadata generates."""
import re
from pathlib import Path

from rawk.settings import settings_table

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_settings_table_is_generated():
    text = README.read_text()
    m = re.search(r"<!-- settings-table:begin -->\n(.*?)<!-- settings-table:end -->", text, re.S)
    assert m, "README.md lost its settings-table markers"
    assert m.group(1).strip() == settings_table().strip(), (
        "README.md's settings table is stale: replace it with the output of "
        "python -c \"import rawk.settings as s; print(s.settings_table())\"")


def test_readme_test_command_is_what_ci_runs():
    ci = (README.parent / ".ci" / "run").read_text()
    command = "pip install -e .[test] && python -m pytest -q"
    assert command in README.read_text() and command in ci


def test_readme_scene_example_loads_and_renders(render):
    import json

    import numpy as np

    from rawk.scene import Scene
    block = re.search(r"```json\n(.*?)```", README.read_text(), re.S).group(1)
    scene = Scene.from_dict(json.loads(block), base_dir=README.parent, source="README.md")
    assert len(scene.meshes) == 2 and len(scene.lights) == 2
    assert scene.settings == {"specular": "rgb"}
    frame = render(scene, 32, 18)
    assert frame.stats["settings"]["specular"] == "rgb"
    assert np.isfinite(frame.hdr).all() and frame.hdr.max() > 0.1
