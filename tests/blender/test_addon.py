"""The Blender add-on, headless with the PyPI bpy module: build, install, render, compare with Cycles."""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, mean_relative_error, read_exr

# Mean relative error allowed against Cycles with the Whitted-comparable settings (docs/cycles.md,
# 'Whitted-comparable settings'):
# the lights and the delta materials are exact, what is left is Cycles' noise and antialiasing at
# 48x36 (measured about 1-2 %). The default scene's Principled BSDF has a GGX highlight that Whitted
# draws as a Blinn-Phong lobe (measured 6.6 %).
TOLERANCE = {"point": 0.03, "spot": 0.04, "area": 0.04, "sun": 0.03, "mirror": 0.03, "glass": 0.03,
             "default": 0.10}


def test_build_makes_a_linux_x64_zip_with_the_wheels(addon_zip):
    with zipfile.ZipFile(addon_zip) as z:
        names = z.namelist()
        manifest = z.read("blender_manifest.toml").decode()
        wheels = [n for n in names if n.startswith("wheels/")]
        # Blender's site-packages is shared: no bundled wheel may install a top-level `validation`.
        assert not [(w, n) for w in wheels for n in zipfile.ZipFile(io.BytesIO(z.read(w))).namelist()
                    if n.startswith("validation/")]
    assert any(w.startswith("wheels/mitsuba-3.9.1-cp311") for w in wheels), wheels
    assert any(w.startswith("wheels/drjit-1.5.0-cp311") for w in wheels), wheels
    assert any(w.startswith("wheels/whitted_plugin-") for w in wheels), wheels
    assert not any("usd_core" in w for w in wheels), "Blender has its own pxr"
    assert 'platforms = ["linux-x64"]' in manifest
    assert re.search(r'blender_version_min = "5\.0\.0"', manifest)
    for w in wheels:
        assert f'"./{w}"' in manifest
    for module in ("__init__.py", "engine.py", "properties.py", "ui.py", "operators.py", "preferences.py",
                   "export/__init__.py"):
        assert module in names


def test_installed_extension_registers_and_uses_its_own_wheels(main_job):
    assert "/extensions/.local/lib/python3.11/site-packages/whitted_plugin/" in main_job["whitted_plugin"]
    enabled = main_job["lifecycle"]["enabled"]
    assert all(enabled[k] for k in ("scene_props", "material_props", "lens_panel", "export_menu"))


def test_disabling_unregisters_cleanly_and_enabling_again_works(main_job):
    disabled = main_job["lifecycle"]["disabled"]
    assert not any(disabled.values()), disabled
    assert "WHITTED_ENGINE_OK" not in main_job["_log"]
    assert "Traceback" not in main_job["_log"].split("lifecycle")[-1]


_BLENDER_TYPE = {"int": "INT", "float": "FLOAT", "bool": "BOOLEAN", "choice": "ENUM", "rgb": "FLOAT"}
_OWN_PROPERTIES = {"samples", "preview_samples", "antialiasing", "jitter_grid", "backend", "seed"}


def test_an_old_files_integer_memory_budget_is_kept(main_job):
    assert main_job["old_file"] == {"memory_budget": 300.0, "stored": "float"}


def test_registering_loads_neither_mitsuba_nor_the_package(no_backend_job):
    """The property group reads whitted_plugin/settings.py on its own: Mitsuba loads on the first render."""
    assert no_backend_job["loaded_at_install"] == []


def test_render_settings_are_made_from_the_integrators_schema(main_job):
    """scene.whitted: the add-on's own settings, and one property per integrator setting with a
    Blender label, under the setting's name, with its label, tooltip, default and range."""
    from whitted_plugin import settings

    props = main_job["properties"]
    schema = [s for s in settings.SETTINGS if s.blender]
    assert set(props) == _OWN_PROPERTIES | {s.name for s in schema}
    assert {"min_weight", "memory_budget", "aa_threshold", "aa_max_level"} <= set(props)
    for s in schema:
        p = props[s.name]
        assert (p["type"], p["name"], p["description"]) == (_BLENDER_TYPE[s.kind], s.blender, s.doc.rstrip(".")), s.name
        if s.kind == "rgb":
            assert p["size"] == 3 and p["subtype"] == s.blender_subtype
            assert p["default"] == pytest.approx(list(s.default)), s.name
        elif s.kind == "choice":
            assert p["default"] == s.default and [i for i, _ in p["items"]] == list(s.choices)
            assert [n for _, n in p["items"]] == list(range(len(s.choices)))  # the numbers a .blend stores
        else:
            assert p["default"] == pytest.approx(s.default), s.name
        if s.minimum is not None:
            assert p["hard_min"] == pytest.approx(s.minimum), s.name
        if s.maximum is not None:
            assert p["hard_max"] == pytest.approx(s.maximum), s.name
        if s.soft_max is not None:
            assert p["soft_max"] == pytest.approx(s.soft_max), s.name
    assert props["memory_budget"]["type"] == "FLOAT"  # an IntProperty before the schema
    numbers = dict(props["antialiasing"]["items"])
    assert numbers == {"RANDOM": 3, "STRATIFIED": 2, "GRID": 1, "JITTER": 4, "ADAPTIVE": 5, "NONE": 0}


@pytest.mark.parametrize("case", ["default", "point", "spot", "area", "sun", "mirror", "glass"])
def test_render_matches_cycles(main_job, case):
    out = Path(main_job["_out"])
    whitted = read_exr(out / f"{case}_whitted.exr")
    cycles = read_exr(out / f"{case}_cycles.exr")
    w, c = layer(whitted, "Combined", "RGB"), layer(cycles, "Combined", "RGB")
    assert w.shape == c.shape == (36, 48, 3)
    assert np.isfinite(w).all()
    mre = mean_relative_error(w, c)
    ratio = float(w.mean() / c.mean())
    print(f"{case}: mean relative error {mre:.4f}, mean ratio {ratio:.4f}, "
          f"seconds {json.dumps({k: round(v, 3) for k, v in main_job['renders'][case]['seconds'].items()})}")
    assert mre < TOLERANCE[case]
    assert abs(ratio - 1) < (0.05 if case == "default" else 0.01)


@pytest.mark.parametrize("case", ["default", "point", "glass"])
def test_depth_and_normal_passes_match_cycles(main_job, case):
    out = Path(main_job["_out"])
    whitted, cycles = read_exr(out / f"{case}_whitted.exr"), read_exr(out / f"{case}_cycles.exr")
    zw, zc = layer(whitted, "Depth", "Z")[..., 0], layer(cycles, "Depth", "Z")[..., 0]
    background = zc > 1e9
    assert ((zw > 1e9) == background).mean() > 0.97  # the rest are silhouette pixels
    hit = ~background & (zw < 1e9)
    assert np.median(np.abs(zw - zc)[hit] / zc[hit]) < 0.005
    nw, nc = layer(whitted, "Normal", "XYZ"), layer(cycles, "Normal", "XYZ")
    assert np.median(np.linalg.norm(nw - nc, axis=-1)[hit]) < 0.02


def test_every_render_casts_rays(main_job):
    """Each scene rendered twice in one session (the second on compiled kernels) and cast rays;
    how long that takes is the bench's business, not a test's."""
    assert {"default", "point", "spot", "area", "sun", "mirror", "glass"} <= set(main_job["renders"])
    for case, info in main_job["renders"].items():
        assert info["last"]["rays"] > 0, case


def test_percentage_border_and_crop(main_job):
    out = Path(main_job["_out"])
    full = layer(read_exr(out / "percentage.exr"), "Combined", "RGBA")
    assert full.shape[:2] == (36, 48)  # 50 % of 96x72
    crop = layer(read_exr(out / "border_crop.exr"), "Combined", "RGBA")
    assert crop.shape[:2] == (18, 24)  # x 0.25..0.75, y 0.5..1 (from the bottom): the top half
    # The cropped window is the same pixels as the full frame's window.
    assert mean_relative_error(crop, full[0:18, 12:36]) < 0.02
    nocrop = layer(read_exr(out / "border_nocrop.exr"), "Combined", "RGBA")
    assert nocrop.shape[:2] == (36, 48)
    assert mean_relative_error(nocrop[0:18, 12:36], full[0:18, 12:36]) < 0.02
    outside = np.ones((36, 48), bool)
    outside[0:18, 12:36] = False
    assert np.abs(nocrop[outside]).max() == 0  # outside the border nothing is rendered


def test_escape_stops_within_one_pass(main_job):
    full, cancelled = main_job["cancel"]["RANDOM"]["full"], main_job["cancel"]["RANDOM"]["cancelled"]
    assert full["passes"] == full["calls"] == 4 and not full["cancelled"]
    assert cancelled["cancelled"] and cancelled["passes"] == cancelled["calls"] == 1
    assert cancelled["rays"] < full["rays"] / 2
    image = layer(read_exr(Path(main_job["_out"]) / "cancelled_RANDOM.exr"), "Combined", "RGB")
    assert image.mean() > 0  # the finished pass is shown


@pytest.mark.parametrize("mode", ["GRID", "ADAPTIVE"])
def test_escape_stops_a_grid_or_adaptive_render(main_job, mode):
    """One integrator call: its progress drives the bar, and Escape stops it after its current pass
    (nothing is finished then, so nothing is shown)."""
    full, cancelled = main_job["cancel"][mode]["full"], main_job["cancel"][mode]["cancelled"]
    pixels = 48 * 36
    assert not full["cancelled"] and full["calls"] == 1 and full["aa"] == mode.lower()
    assert cancelled["cancelled"] and "error" not in cancelled
    print(f"cancel {mode}: full {full['passes']} passes, {full['samples']} samples/px; cancelled after "
          f"{cancelled['passes']} of {cancelled['passes_total']}, {cancelled['primary']} samples")
    assert cancelled["primary"] < 0.6 * full["samples"] * pixels
    if mode == "GRID":
        assert full["passes"] == 4 and full["samples"] == 9
        assert (cancelled["passes"], cancelled["passes_total"]) == (1, 4)


def _aa_image(main_job, name):
    return layer(read_exr(Path(main_job["_out"]) / f"aa_{name}.exr"), "Combined", "RGB")


def test_every_antialiasing_mode_renders_the_same_picture(main_job):
    grid = _aa_image(main_job, "GRID")
    info = main_job["aa"]
    expected = {"RANDOM": "sampler", "STRATIFIED": "sampler", "GRID": "grid", "JITTER": "jitter",
                "ADAPTIVE": "adaptive", "NONE": "grid"}
    for mode, aa in expected.items():
        image = _aa_image(main_job, mode)
        ratio, mre = float(image.mean() / grid.mean()), mean_relative_error(image, grid)
        print(f"aa {mode}: mean {image.mean():.5f} (grid {grid.mean():.5f}, ratio {ratio:.4f}), mean relative "
              f"error {mre:.4f}, {info[mode]['samples']} samples/px, {info[mode]['rays']} rays, "
              f"{info[mode]['wall']:.3f} s")
        assert info[mode]["aa"] == aa and not info[mode]["cancelled"]
        assert abs(ratio - 1) < 0.02, mode
        assert mre < (0.15 if mode == "NONE" else 0.05), mode
    assert info["GRID"]["samples"] == info["STRATIFIED"]["samples"] == info["JITTER"]["samples"] == 16
    assert info["NONE"]["samples"] == 1


def test_adaptive_render_refines_edges_and_matches_grid(main_job):
    grid, adaptive = _aa_image(main_job, "GRID"), _aa_image(main_job, "ADAPTIVE")
    info = main_job["aa"]["ADAPTIVE"]
    assert np.isfinite(adaptive).all() and adaptive.shape == (36, 48, 3)
    assert abs(float(adaptive.mean() / grid.mean()) - 1) < 0.02
    assert info["refined"][0] > 0  # the silhouettes and shadow edges differ: some cells subdivided
    assert info["samples"] < main_job["aa"]["GRID"]["samples"]  # fewer samples than a 4x4 grid
    fine = main_job["aa"]["ADAPTIVE_fine"]
    assert len(fine["refined"]) == len(info["refined"]) + 1  # max level 3 instead of 2
    assert sum(fine["refined"]) > sum(info["refined"])  # a lower threshold subdivides more
    assert abs(float(_aa_image(main_job, "ADAPTIVE_fine").mean() / grid.mean()) - 1) < 0.02


def test_jitter_split_into_calls_is_the_same_picture(main_job):
    one, split = main_job["aa"]["JITTER"], main_job["aa"]["JITTER_split"]
    assert one["calls"] == 1 and split["calls"] == split["passes"] == 4
    assert split["samples"] == 16
    a, b = _aa_image(main_job, "JITTER"), _aa_image(main_job, "JITTER_split")
    assert abs(float(a.mean() / b.mean()) - 1) < 0.01
    assert mean_relative_error(b, a) < 0.05


def test_missing_backend_is_reported_with_what_to_install(no_backend_job):
    lines = no_backend_job["describe"]
    assert any("libLLVM 15" in line and "too old" in line for line in lines), lines
    assert any("no usable NVIDIA GPU" in line for line in lines), lines
    assert "apt-get install libllvm19" in no_backend_job["problem"]
    error = no_backend_job["render_error"]
    assert error is not None and "Whitted: No usable Dr.Jit backend" in error
    assert "apt-get install libllvm19" in error
    assert "Segmentation" not in no_backend_job["_log"]
