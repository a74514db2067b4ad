"""Settings: presets, validation with the valid range in the message, layering, the table."""
import numpy as np
import pytest

import rawk

from rawk.errors import SettingsError
from rawk.settings import Settings, options, parse_assignments, settings_table, validate_overrides


def test_presets_set_every_key():
    for preset in ("fast", "balanced", "reference"):
        s = Settings(preset=preset)
        for key, meta in options():
            assert s.get(key) == meta["presets"][preset]
    assert Settings().preset == "balanced"
    assert Settings(preset="reference").specular == "rgb"


@pytest.mark.parametrize("key,value,fragment", [
    ("specular", "hsv", "expected luminance | rgb"),
    ("light_buffer", "rgb565", "rgba8 | rgba16f | rgba32f"),
    ("exposure", -1, "number in [1e-06, 1e+06]"),
    ("exposure", "nan", "number in"),
    ("exposure", True, "number in"),
    ("preset", "ultra", "fast | balanced | reference"),
])
def test_invalid_values_list_the_valid_range(key, value, fragment):
    with pytest.raises(SettingsError, match="setting") as e:
        Settings.from_dict({key: value})
    assert fragment in str(e.value)
    assert repr(key) in str(e.value)


def test_unknown_key_suggests_the_nearest():
    with pytest.raises(SettingsError, match=r"did you mean 'light_bounds'\?"):
        validate_overrides({"light_bound": "gs"}, "scene.json: $.settings")
    with pytest.raises(SettingsError, match=r"^scene.json: \$.settings: unknown"):
        validate_overrides({"light_bound": "gs"}, "scene.json: $.settings")


def test_cli_assignments_are_parsed_by_type():
    assert parse_assignments(["exposure=2", "specular=rgb"]) == {"exposure": 2.0, "specular": "rgb"}
    with pytest.raises(SettingsError, match="expected key=value"):
        parse_assignments(["exposure"])


def test_scene_settings_sit_between_preset_and_explicit_choices():
    user = Settings(preset="fast", tonemap="linear")
    s = user.layered({"tonemap": "reinhard", "light_buffer": "rgba32f"})
    assert s.tonemap == "linear"            # the user's explicit choice wins
    assert s.light_buffer == "rgba32f"      # the scene's beats the preset
    assert s.preset == "fast"
    assert Settings().layered({"preset": "reference"}).specular == "rgb"


def test_settings_are_frozen_and_comparable():
    s = Settings()
    with pytest.raises(AttributeError):
        s.preset = "fast"
    assert Settings(specular="rgb") == Settings().replace({"specular": "rgb"})
    assert Settings(specular="rgb") != Settings()


def test_table_lists_every_key_once():
    table = settings_table()
    for key, _ in options():
        if key != "preset":
            assert table.count(f"| `{key}` |") == 1


def test_renderer_resolves_scene_settings_again_when_its_settings_change(gl_ctx):
    # Settings() and Settings(specular="luminance") compare equal but only the second one
    # overrides a scene's "specular": the renderer must not reuse the first one's result.
    from rawk.meshes import primitive
    scene = rawk.Scene(settings={"specular": "rgb"})
    scene.add_mesh(primitive("box"))
    with rawk.Renderer(8, 8, ctx=gl_ctx) as r:
        assert r.effective_settings(scene).specular == "rgb"
        r.settings = rawk.Settings(specular="luminance")
        assert r.settings == rawk.Settings()
        assert r.effective_settings(scene).specular == "luminance"
        scene.settings = {"specular": "rgb", "aa": "mlaa"}
        assert r.effective_settings(scene).aa == "mlaa"


def test_an_unchanged_scene_without_a_camera_stamps_nothing_per_frame(gl_ctx):
    # The framed camera is kept while nothing changed, so the scene sync can skip its work.
    from rawk.meshes import primitive
    from rawk.scene import last_stamp
    scene = rawk.Scene()
    box = scene.add_mesh(primitive("box"))
    with rawk.Renderer(8, 8, ctx=gl_ctx) as r:
        r.draw(scene)
        stamp = last_stamp()
        r.draw(scene)
        assert last_stamp() == stamp
        before = np.asarray(r.view(scene).camera.position)
        box.transform = np.diag([3.0, 3.0, 3.0, 1.0])          # bigger: framed from farther
        after = np.asarray(r.view(scene).camera.position)
        assert np.linalg.norm(after) > 2 * np.linalg.norm(before)
