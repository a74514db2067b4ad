"""docs/stages.md runs as written and quotes the example it walks through verbatim, and the
README's stage table is the one the stages' declarations generate."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import rawk
from rawk.stages import OVER, Stage, Target, Value, default_stages, stage_table

from test_viewer import ROOT, rawk_env

README = ROOT / "README.md"
DOC = ROOT / "docs" / "stages.md"
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", DOC.read_text(), re.S)


def test_readme_stage_table_is_generated():
    text = README.read_text()
    m = re.search(r"<!-- stage-table:begin -->\n(.*?)<!-- stage-table:end -->", text, re.S)
    assert m, "README.md lost its stage-table markers"
    assert m.group(1).strip() == stage_table().strip(), (
        "README.md's stage table is stale: replace it with the output of "
        "python -c \"import rawk.stages as s; print(s.stage_table())\"")
    assert "[docs/stages.md](docs/stages.md)" in text


def test_the_stage_table_follows_the_declarations_and_settings():
    table = stage_table()
    rows = {line.split(" | ")[0].strip("| `"): line for line in table.splitlines()[2:]}
    assert list(rows) == [st.name for st in default_stages()]
    assert "`hdr` RGBA32F" in rows["resolve"] and "over `hdr`" in rows["transparent"]
    assert "`color` RGBA8 (in place)" in rows["aa"] and "`shadows` (ShadowMaps)" in rows["shadows"]
    assert "`gbuffer.instance` R32I (when read)" in rows["geometry"]
    assert "`post` (if written)" in rows["display"] and "`bloom.5` RGBA16F at 1/64 size" in rows["bloom"]
    other = stage_table(rawk.Settings(gbuffer="compact", specular="rgb", light_buffer="rgba32f"))
    assert "`gbuffer.normal` RG16, `gbuffer.albedo` RGBA8" in other
    assert "`light` RGBA32F, `light.specular` RGBA32F" in other

    class Mine(Stage):
        """Tints the picture."""
        name = "mine"

        def reads(self, settings):
            return ("hdr",)

        def writes(self, settings):
            return {"hdr": OVER, "mine.half": Target("rgba16f", 0.5), "mine.stats": Value("dict")}

    class Sometimes(Mine):
        name, when = "sometimes", "on Tuesdays"

        def needed(self, scene, settings):
            return False

    class Unsaid(Mine):
        name = "unsaid"

        def needed(self, scene, settings):
            return False

    table = stage_table(stages=[Mine(), Sometimes(), Unsaid()]).splitlines()
    assert table[2] == ("| `mine` | always | `hdr` | over `hdr`, `mine.half` RGBA16F at 1/2 size, "
                        "`mine.stats` (dict) | Tints the picture. |")
    assert table[3].startswith("| `sometimes` | on Tuesdays |")
    assert table[4].startswith("| `unsaid` | when its `needed` is true |")


def test_the_doc_walks_through_the_example_verbatim():
    example = (ROOT / "examples" / "custom_stage.py").read_text()
    (grade_class,) = [code for lang, code in BLOCKS if lang == "python" and "class ColorGrade" in code]
    imports, body = grade_class.split("\nGRADE = ", 1)
    assert "GRADE = " + body in example, "docs/stages.md's ColorGrade differs from the example's"
    for line in imports.splitlines():
        assert line in example.splitlines(), line
    (glsl,) = [code for lang, code in BLOCKS if lang == "glsl"]
    assert glsl == (ROOT / "examples" / "grade.frag").read_text()


def test_the_docs_python_blocks_run_in_order(tmp_path):
    """One interpreter runs every block, next to a copy of the example's shader (the
    walkthrough's ColorGrade finds it beside ``__file__``); the blocks' own asserts check
    what they show."""
    shutil.copy(ROOT / "examples" / "grade.frag", tmp_path)
    code = [c for lang, c in BLOCKS if lang == "python"]
    assert len(code) >= 6
    script = tmp_path / "stages_doc.py"
    script.write_text("\n".join(code))
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=rawk_env(), capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stderr == "", run.stderr[-3000:]
    # The errors the ordering section says it prints.
    (printed,) = [c for lang, c in BLOCKS if lang == "text"]
    for line in printed.strip().splitlines():
        assert line in run.stdout, line
    assert "'resolve', 'grade', 'bloom', 'display', 'aa'" in run.stdout
