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
    t = usd.translate(path, resolution=res)
    image = mi.render(usd.build(t), spp=1).numpy()
    assert image.shape[:2] == (res[1], res[0])
    assert np.isfinite(image).all()
    return image, t.report


def test_library_and_corpus_exist():
    assert len(SCENES) >= 11
    assert len(CORPUS) >= 100


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_library_scene_renders(path):
    image, report = _render(path)
    assert image[..., :3].mean() > 0.005, "library scenes are lit"
    assert not report.warnings, [str(w) for w in report.warnings]


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: str(p.relative_to(ROOT / "tests" / "data" / "usd-corpus")))
def test_corpus_file_renders(path):
    _render(path)


def test_usd_classic_scene_matches_xml():
    """whitted_1980.usda is the same picture as whitted_1980.xml."""
    from whitted_plugin.scene_io import LoadOptions, load_scene

    a = mi.render(load_scene(ROOT / "usd_scenes" / "whitted_1980.usda", LoadOptions(resolution=(48, 48))), spp=2)
    b = mi.render(load_scene(ROOT / "usd_scenes" / "whitted_1980.xml", LoadOptions(resolution=(48, 48))), spp=2)
    assert np.abs(a.numpy() - b.numpy()).max() < 1e-3
