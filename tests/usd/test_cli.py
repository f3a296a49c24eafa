"""``whitted info`` and ``whitted render`` on USD files, as a user runs them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

SCENE = ROOT / "usd_scenes" / "cornell_box.usda"


def _whitted(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_info_lists_what_was_translated():
    r = _whitted("info", SCENE)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for section in ("cameras (1):", "lights (1):", "meshes (7):", "materials (5):", "instances (0):", "warnings (0):"):
        assert section in out, out
    assert "/World/CeilingLight (RectLight -> rectangle)" in out


def test_info_lists_warnings(tmp_path):
    corpus = ROOT / "tests" / "data" / "usd-corpus" / "hdmitsuba" / "test_assets" / "shapes" / "curve.usda"
    r = _whitted("info", corpus)
    assert r.returncode == 0, r.stderr
    assert "warnings (1):" in r.stdout and "not supported" in r.stdout  # a bezier BasisCurves, skipped
    assert "the stage has no camera" in r.stdout or "cameras (1)" in r.stdout


def test_render_usda_to_exr(tmp_path):
    out = tmp_path / "box.exr"
    r = _whitted("render", SCENE, "-o", out, "--resolution", "32x24", "--spp", "1", "--aov", "depth", "-q")
    assert r.returncode == 0, r.stderr
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(out))
    assert (buf.spec().width, buf.spec().height) == (32, 24)
    pixels = buf.get_pixels()
    assert np.isfinite(pixels).all() and pixels[..., :3].mean() > 0.01


def test_render_with_camera_and_frame(tmp_path):
    corpus = ROOT / "tests" / "data" / "usd-corpus" / "openusd" / "pxr" / "usdImaging" / "usdAppUtils" / \
        "testenv" / "CameraTest" / "Cameras.usda"
    r = _whitted("info", corpus)
    lines = r.stdout.split("cameras (")[1].split("lights")[0].splitlines()[1:]
    cams = [ln.strip().split(":")[0] for ln in lines]  # "PATH: projection, lens, shutter"
    out = tmp_path / "c.png"
    r = _whitted("render", corpus, "-o", out, "--resolution", "16x16", "--spp", "1", "-q",
                 "--camera", cams[-1], "--frame", "1")
    assert r.returncode == 0, r.stderr
    assert out.is_file()


def test_errors_are_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text("not usd at all")
    for args in (("info", bad), ("render", bad, "-o", tmp_path / "x.png"),
                 ("render", SCENE, "-o", tmp_path / "x.png", "--camera", "/World/NoSuchCamera"),
                 ("info", tmp_path / "missing.usda")):
        r = _whitted(*args)
        assert r.returncode == 2, (args, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("whitted:")]
        assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
        assert str(args[1]) in lines[0]
