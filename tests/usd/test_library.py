"""Every USD file of the scene library and of the copied corpus loads and renders."""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import usd

ROOT = Path(__file__).resolve().parents[2]

SCENES = sorted((ROOT / "usd_scenes").glob("*.usda"))
CORPUS = sorted(p for p in (ROOT / "tests" / "data" / "usd-corpus").rglob("*")
                if p.suffix in (".usd", ".usda", ".usdc", ".usdz"))


def _render(path, res=(24, 16)):
    spec = usd.read(path, resolution=res)
    image = mi.render(usd.load_scene(spec), spp=1).numpy()
    assert image.shape[:2] == (res[1], res[0])
    assert np.isfinite(image).all()
    return image, spec.report


def test_library_and_corpus_exist():
    assert len(SCENES) >= 11
    assert len(CORPUS) >= 100


# The 400-instance scene loads in full (its small prototypes flattened, whitted_plugin/usd/flatten.py);
# the renders below cut its point instancer to one instance of each prototype, to check each in place.
INSTANCED = ROOT / "usd_scenes" / "instanced_spheres.usda"


@pytest.mark.parametrize("path", [p for p in SCENES if p != INSTANCED], ids=lambda p: p.name)
def test_library_scene_renders(path):
    image, report = _render(path)
    assert image[..., :3].mean() > 0.005, "library scenes are lit"
    assert not report.warnings, [str(w) for w in report.warnings]


def test_instanced_library_scene_loads_every_instance_and_renders_its_prototypes(tmp_path):
    from pxr import Usd, UsdGeom

    spec = usd.read(INSTANCED, resolution=(24, 16))
    assert not spec.report.warnings, [str(w) for w in spec.report.warnings]
    # point instances (spheres made world spheres), the towers (3 spheres each, flattened), the floor
    assert len(usd.load_scene(spec).shapes()) == 400 + 6 * 3 + 1
    # The same file with the point instancer cut to one instance of each prototype, the one nearest
    # the camera (+z) and the middle of the picture (x = 0); then without them, and without the towers.
    stage = Usd.Stage.Open(str(INSTANCED))
    scatter = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Scatter"))
    protos, pos = list(scatter.GetProtoIndicesAttr().Get()), scatter.GetPositionsAttr().Get()
    keep = [max((i for i, p in enumerate(protos) if p == k), key=lambda i: pos[i][2] - abs(pos[i][0]))
            for k in range(len(scatter.GetPrototypesRel().GetTargets()))]
    for attr in (scatter.GetPositionsAttr(), scatter.GetProtoIndicesAttr(), scatter.GetScalesAttr()):
        values = attr.Get()
        attr.Set(type(values)([values[i] for i in keep]))
    files = {}
    for name, inactive in (("few", None), ("no_scatter", "/World/Scatter"), ("no_towers", "/World/Towers")):
        if inactive:
            stage.GetPrimAtPath(inactive).SetActive(False)
        files[name] = tmp_path / f"{name}.usda"
        stage.GetRootLayer().Export(str(files[name]))  # the library's file is not written
        if inactive:
            stage.GetPrimAtPath(inactive).SetActive(True)
    (image, report), (no_scatter, _), (no_towers, _) = (_render(files[n]) for n in ("few", "no_scatter", "no_towers"))
    assert image[..., :3].mean() > 0.005, "library scenes are lit"
    assert not report.warnings, [str(w) for w in report.warnings]
    # Both kinds of instance show: removing either changes pixels (measured: 13 and 122 of 384).
    assert (np.abs(image - no_scatter)[..., :3].max(-1) > 1e-3).sum() >= 6
    assert (np.abs(image - no_towers)[..., :3].max(-1) > 1e-3).sum() >= 60


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: str(p.relative_to(ROOT / "tests" / "data" / "usd-corpus")))
def test_corpus_file_renders(path):
    _render(path)


def test_usd_classic_scene_matches_xml():
    """whitted_1980.usda is the same picture as whitted_1980.xml."""
    from whitted_plugin.scene_io import LoadOptions, load_scene

    a = mi.render(load_scene(ROOT / "usd_scenes" / "whitted_1980.usda", LoadOptions(resolution=(48, 48))), spp=2)
    b = mi.render(load_scene(ROOT / "usd_scenes" / "whitted_1980.xml", LoadOptions(resolution=(48, 48))), spp=2)
    assert np.abs(a.numpy() - b.numpy()).max() < 1e-3
