"""Loading Mitsuba XML scenes: the scene's folder is on the file resolver for its own load only."""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.errors import SceneError
from whitted_plugin.scene_io import load_scene

SCENE = """<scene version="3.0.0">
    <sensor type="perspective">
        <film type="hdrfilm"><integer name="width" value="4"/><integer name="height" value="4"/></film>
    </sensor>
    <shape type="rectangle">
        <bsdf type="diffuse"><texture type="bitmap" name="reflectance"><string name="filename" value="t.png"/>
        </texture></bsdf>
    </shape>
    <emitter type="point"><point name="position" x="0" y="0" z="-2"/></emitter>
</scene>
"""


def _scene(folder: Path, with_texture: bool) -> Path:
    folder.mkdir()
    if with_texture:
        mi.Bitmap(np.full((2, 2, 3), 0.5, dtype=np.float32)).convert(
            mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True).write(str(folder / "t.png"))
    path = folder / "scene.xml"
    path.write_text(SCENE)
    return path


def _paths() -> list[str]:
    return [str(p) for p in mi.file_resolver()]


def test_a_texture_missing_beside_a_scene_does_not_resolve_from_an_earlier_scenes_folder(tmp_path):
    a = _scene(tmp_path / "a", with_texture=True)
    b = _scene(tmp_path / "b", with_texture=False)
    before = _paths()
    assert isinstance(load_scene(a), mi.Scene)
    assert _paths() == before
    with pytest.raises(SceneError, match=r"scene\.xml") as err:
        load_scene(b)
    assert "t.png" in str(err.value)
    assert _paths() == before


def test_the_resolver_is_restored_exactly_after_a_load(tmp_path):
    a = _scene(tmp_path / "a", with_texture=True)
    resolver = mi.file_resolver()
    resolver.append(str(tmp_path / "extra"))  # a caller's own entry stays where it was
    try:
        before = _paths()
        for _ in range(3):
            load_scene(a)
        assert len(mi.file_resolver()) == len(before)
        assert _paths() == before
        assert mi.file_resolver() is resolver
    finally:
        resolver.clear()
        for p in before[:-1]:
            resolver.append(p)


def test_a_top_level_irradiancemeter_is_refused_by_name_instead_of_crashing(tmp_path):
    """Mitsuba 3.9 loads an irradiancemeter outside any shape and then segfaults in every integrator
    (direct included: exit 139 measured); the loader says what is wrong instead."""
    scene = tmp_path / "meter.xml"
    scene.write_text('<scene version="3.0.0"><sensor type="irradiancemeter"><film type="hdrfilm">'
                     '<integer name="width" value="1"/><integer name="height" value="1"/></film></sensor>'
                     '<shape type="sphere"/></scene>')
    with pytest.raises(SceneError, match="irradiancemeter must be nested in the <shape>"):
        load_scene(scene)
