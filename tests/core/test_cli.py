"""The ``whitted`` command line as a user runs it: real subprocesses, real files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from whitted_plugin.imageio import read_image

ROOT = Path(__file__).resolve().parents[2]
CLASSIC = ROOT / "usd_scenes" / "whitted_1980.xml"


def whitted(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_render_classic_scene_to_png_and_exr_with_aovs(tmp_path):
    png = tmp_path / "classic.png"
    r = whitted("render", CLASSIC, "-o", png, "--resolution", "64x48", "--spp", "2")
    assert r.returncode == 0, r.stderr
    assert "rays/s" in r.stdout and "64x48" in r.stdout
    pixels, names = read_image(png)
    assert pixels.shape == (48, 64, 3) and names == ["R", "G", "B"]
    assert pixels.std() > 0.05  # a picture, not a flat image

    exr = tmp_path / "classic.exr"
    r = whitted("render", CLASSIC, "-o", exr, "--resolution", "32x24", "--spp", "1", "--aov", "depth,normal,rays",
                "--max-depth", "3", "--shading", "physical", "--seed", "7")
    assert r.returncode == 0, r.stderr
    pixels, names = read_image(exr)
    assert names == ["R", "G", "B", "depth.Z", "normal.X", "normal.Y", "normal.Z", "rays.count"]
    assert pixels[..., 3].max() > 0
    rays = pixels[..., 7]
    total = int(r.stdout.split(" rays,")[0].split()[-1].replace(",", ""))
    assert rays.min() >= 1 and rays.sum() == total
    assert not list(tmp_path.glob(".*")), "temporary files were left behind"


@pytest.mark.parametrize("args, message", [
    (["render", "missing.xml", "-o", "x.png"], "no such file"),
    (["render", CLASSIC, "-o", "x.jpg"], "unknown image type"),
    (["render", CLASSIC, "-o", "x.png", "--resolution", "3by4"], "bad resolution"),
    (["render", CLASSIC, "-o", "x.png", "--shading", "glossy"], "invalid choice"),
    (["render", CLASSIC, "-o", "x.png", "--spp", "0"], "positive integer"),
    (["render", CLASSIC, "-o", "x.png", "--aov", "depth"], "need an .exr"),
    (["render", CLASSIC, "-o", "x.exr", "--aov", "speed"], "unknown AOV"),
    (["render", CLASSIC, "-o", "no/such/dir/x.png"], "does not exist"),
    (["render", CLASSIC, "-o", "x.png", "--variant", "nonsense_rgb"], "nonsense_rgb"),
])
def test_bad_input_gives_one_line_and_exit_status_2(args, message, tmp_path):
    r = whitted(*args, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("whitted: error:"), r.stderr
    assert message in lines[0]
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


def test_a_scene_that_is_not_xml_is_reported_by_name(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<scene version='3.0.0'><shape type='sphere'>")
    r = whitted("render", bad, "-o", tmp_path / "x.png")
    assert r.returncode == 2 and "bad.xml" in r.stderr and "not valid XML" in r.stderr


def test_an_existing_output_survives_a_failed_render(tmp_path):
    out = tmp_path / "keep.png"
    out.write_bytes(b"previous")
    bad = tmp_path / "broken.xml"
    bad.write_text("<scene version='3.0.0'><shape type='nosuchshape'/></scene>")
    r = whitted("render", bad, "-o", out)
    assert r.returncode == 2 and "broken.xml" in r.stderr
    assert out.read_bytes() == b"previous"


def test_classic_scene_renders_the_same_from_python_and_the_cli(tmp_path):
    import mitsuba as mi

    from whitted_plugin.scene_io import LoadOptions, load_scene

    exr = tmp_path / "a.exr"
    assert whitted("render", CLASSIC, "-o", exr, "--resolution", "24x24", "--spp", "1", "-q").returncode == 0
    scene = load_scene(CLASSIC, LoadOptions(resolution=(24, 24)))
    direct = np.array(mi.render(scene, spp=1))
    np.testing.assert_array_equal(read_image(exr)[0], direct)
