"""``whitted validate SCENE``: any scene file against Mitsuba's path with Whitted's transport.

Renders are seeded, so each verdict here is reproducible; the sizes are chosen to keep the file
under a minute on two cores (measured: see the README's "Validation" section).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from whitted_plugin.validation import scene_check

ROOT = Path(__file__).resolve().parents[2]
SCENES = Path(__file__).resolve().parent / "scenes"
LIBRARY = ROOT / "usd_scenes"


def _whitted(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", "validate", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_cornell_box_passes_and_writes_the_report(tmp_path):
    report = tmp_path / "report"
    proc = _whitted(LIBRARY / "cornell_box.usda", "--resolution", "32x24", "--spp", "1024", "--report", report)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "validation of 1 scene: PASS" in proc.stdout
    assert "approximated:" in proc.stdout
    results = json.loads((report / "results.json").read_text())
    assert results["passed"] is True and results["suite"] == "scene"
    (case,) = results["cases"]
    assert case["name"] == "cornell_box.usda" and case["status"] == "pass"
    names = {m["name"]: m for m in case["metrics"]}
    assert names["Z-test: smallest per-pixel p-value"]["passed"] is True
    assert names["mean error (whitted - path) / path"]["passed"] is True
    assert any(n.startswith("BSDFs: ") for n in case["notes"]), case["notes"]
    assert any(n.startswith("approximated: ") for n in case["notes"]), case["notes"]
    files = case["comparisons"][0]["files"]
    for key in ("test", "ref", "diff"):  # rendered, reference and the heat map
        assert (report / files[key]).stat().st_size > 0
    assert "cornell_box.usda" in (report / "index.html").read_text()


def test_a_wrong_image_fails_with_a_clear_verdict():
    # Wrong by construction: min_weight 0.95 drops every refraction of the glass sphere. (The
    # composites this test first used, mask and blendbsdf around a mirror, are right since.)
    proc = _whitted(SCENES / "glass_min_weight.xml", "--resolution", "16x12", "--spp", "256")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first.startswith("FAIL  glass_min_weight.xml"), proc.stdout
    assert "Z-test: smallest per-pixel p-value" in first and "mean error (whitted - path) / path" in first
    assert proc.stdout.rstrip().splitlines()[-1].startswith("validation of 1 scene: FAIL, 0 passed, 1 failed")


@pytest.mark.parametrize("scene", ["mask_conductor.xml", "blend_mirror.xml"])
def test_composites_around_a_mirror(scene):
    """A mask of opacity 1 and a half-and-half blend around a mirror (issue 10's silent errors)."""
    run = scene_check.run(SCENES / scene, (16, 12), 512)
    assert run.status == "pass", (run.reason, [(m.name, m.value) for m in run.outcome.metrics] if run.outcome else None)


@pytest.mark.parametrize("args, message", [
    (["no/such/scene.xml"], "cannot read scene 'no/such/scene.xml': no such file"),
    ([SCENES / "mask_conductor.xml", "--suite", "quick"], "SCENE cannot be combined with --suite"),
    ([SCENES / "mask_conductor.xml", "--resolution", "12"], "bad resolution"),
    (["--resolution", "16x12"], "--resolution applies to scene mode"),
])
def test_usage_errors_are_one_line(args, message):
    proc = _whitted(*args, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr


# Scenes of the library that do not pass today, each with what is wrong.
# (area_spot_lights.usda failed here until eye rays kept the camera's far clip; instanced_spheres.usda
# took minutes until the reader flattened small instanced prototypes.)
KNOWN: dict[str, str] = {}
LIBRARY_SCENES = sorted(p.name for p in LIBRARY.iterdir() if p.suffix in (".usda", ".xml"))


@pytest.mark.parametrize("name", LIBRARY_SCENES)
def test_every_library_scene_passes(name):
    run = scene_check.run(LIBRARY / name, (16, 12), 512)
    bad = [(m.name, m.value, m.tolerance_text()) for m in run.outcome.metrics if not m.passed] if run.outcome else \
        run.reason
    if name in KNOWN:
        if run.status == "pass":
            pytest.fail(f"{name} passes now: remove it from KNOWN ({KNOWN[name]})")
        pytest.xfail(KNOWN[name])
    assert run.status == "pass", bad


def test_the_readme_plugin_table_is_what_every_plugin_renders(tmp_path):
    """Every row of the README's plugin table, re-run: each Mitsuba plugin's tiny XML scene checked
    by ``whitted validate`` against path with Whitted's transport (about 20 s warm), and no plugin
    that renders differently unless its reference is known to be too noisy (with the evidence)."""
    readme = (ROOT / "README.md").read_text()
    out = tmp_path / "table.md"
    proc = subprocess.run([sys.executable, "scripts/plugin_table.py", "--output", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = out.read_text().strip().splitlines()
    sys.path.insert(0, str(ROOT / "scripts"))
    from plugin_table import NOISY_REFERENCE

    differs = {r.split("`")[1] for r in rows if "| differs |" in r}
    assert differs <= set(NOISY_REFERENCE), differs - set(NOISY_REFERENCE)
    assert rows[0] in readme and rows[-1] in readme
    documented = readme[readme.index(rows[0]):readme.index(rows[-1])].strip().splitlines()
    generated = "\n".join(rows[:-1]).strip().splitlines()
    assert documented == generated, "README.md's plugin table is stale: run scripts/plugin_table.py"


# The third-party corpus (109 files) takes about 3.5 minutes at 16x12: opt in with WHITTED_CORPUS=1.
# Measured at 2048 spp: 108 pass. (At 256 spp nine more fail the Z-test by a few pixel-channels:
# under a dome light a shadowed pixel's variance is underestimated from few samples.)
CORPUS = ROOT / "tests" / "data" / "usd-corpus"
# (zero_extent.usda failed here until the default camera framed the geometry read, not the zero extent.)
KNOWN_CORPUS: dict[str, str] = {
    # Its fallback preview surface is a diffuse base under a glossy layer (issue 12's reading) with
    # glossy rays (issue 13) under the default dome: the reference path lights that layer by emitter
    # samples alone, heavy-tailed (min p 8.6e-7 at 4096 spp; it passes at 65536).
    "testPreviewSurfaceFallback.usda": "the reference is too noisy at 4096 spp (passes at 65536)",
}


@pytest.mark.skipif(not os.environ.get("WHITTED_CORPUS"), reason="minutes: set WHITTED_CORPUS=1")
def test_usd_corpus():
    files = sorted(p for p in CORPUS.rglob("*") if p.suffix in (".usd", ".usda", ".usdc", ".usdz"))
    failed = {}
    for path in files:
        run = scene_check.run(path, (32, 24), 4096)
        if run.status != "pass":
            failed[path.name] = run.reason.splitlines()[0] if run.reason else \
                [(m.name, m.value) for m in run.outcome.metrics if not m.passed]
    print(f"{len(files) - len(failed)} of {len(files)} corpus files pass; failing: {sorted(failed)}")
    assert set(failed) <= set(KNOWN_CORPUS), {k: v for k, v in failed.items() if k not in KNOWN_CORPUS}


def test_an_xml_scene_with_instances_is_checked(tmp_path):
    """The XML is rewritten in memory with the wrapper around every BSDF, shape groups included (the
    loaded scene's instances hide their shapes); a mask around a mirror inside the group is expanded
    into its lobes like one outside."""
    scene = tmp_path / "instances.xml"
    scene.write_text(
        '<scene version="3.0.0"><integrator type="whitted"/>'
        '<sensor type="perspective"><float name="fov" value="40"/><transform name="to_world">'
        '<lookat origin="0, 2, -5" target="0, 0.6, 0" up="0, 1, 0"/></transform><sampler type="independent"/>'
        '<film type="hdrfilm"><integer name="width" value="16"/><integer name="height" value="12"/>'
        '<rfilter type="box"/></film></sensor>'
        '<bsdf type="diffuse" id="floor"><rgb name="reflectance" value="0.6, 0.6, 0.55"/></bsdf>'
        '<shape type="rectangle"><transform name="to_world"><scale value="6"/><rotate x="1" angle="-90"/>'
        '</transform><ref id="floor"/></shape>'
        '<shape type="shapegroup" id="g"><shape type="sphere"><float name="radius" value="0.5"/>'
        '<bsdf type="mask"><float name="opacity" value="0.5"/><bsdf type="conductor"/></bsdf></shape>'
        '<shape type="cube"><transform name="to_world"><scale value="0.3"/>'
        '<translate x="1" y="0.3"/></transform></shape></shape>'
        '<shape type="instance"><ref id="g"/><transform name="to_world"><translate y="0.6"/></transform></shape>'
        '<shape type="instance"><ref id="g"/><transform name="to_world"><translate x="-1.5" y="0.6"/></transform>'
        '</shape><emitter type="point"><point name="position" x="1.5" y="4" z="-2"/>'
        '<rgb name="intensity" value="20"/></emitter>'
        '<emitter type="constant"><rgb name="radiance" value="0.3, 0.35, 0.45"/></emitter></scene>')
    run = scene_check.run(scene, (16, 12), 2048)
    assert run.status == "pass", [(m.name, m.value) for m in run.outcome.metrics if not m.passed]
    assert not run.outcome.inventory.approximations


def test_a_scene_without_reference_says_so_and_the_next_scene_is_checked(tmp_path):
    """Mitsuba's path fails on timed_sunsky; while that failed scene was alive, the next scene's path
    failed too and was wrongly reported as having no reference."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from plugin_table import scene_xml

    (tmp_path / "timed.xml").write_text(scene_xml("emitter", "timed_sunsky"))
    (tmp_path / "sphere.xml").write_text(scene_xml("shape", "sphere"))
    proc = _whitted(tmp_path / "timed.xml", tmp_path / "sphere.xml", "--resolution", "16x12", "--spp", "256")
    lines = proc.stdout.splitlines()
    assert any(ln.startswith("ERROR timed.xml") and "no reference: Mitsuba's path cannot render" in ln
               for ln in lines), proc.stdout
    assert any(ln.startswith("PASS  sphere.xml") for ln in lines), proc.stdout
