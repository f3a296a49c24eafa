"""The engine side of the add-on (``jobs_engine.py``, one Blender subprocess): Blender's panels, the
passes against closed forms, Film > Transparent against Cycles, the reports, the viewport's core."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, read_exr, run_job

JOB = Path(__file__).with_name("jobs_engine.py")
SKIPPED = {"DATA_PT_light", "NODE_DATA_PT_light"}  # the generic Light panels (they draw the type alone)


@pytest.fixture(scope="session")
def engine_job(addon_zip, tmp_path_factory) -> dict:
    result = run_job("engine", tmp_path_factory.mktemp("engine"), addon_zip, script=JOB)
    result["_out"] = Path(result["_out"])
    print(f"engine job: {result['total_seconds']:.1f} s in Blender ({result['timings']})")
    return result


# -- panels ------------------------------------------------------------------------------------

def test_panel_list_for_whitted_contains_the_blender_render_panels(engine_job):
    p = engine_job["panels"]
    assert len(p["blender_render"]) > 250
    missing = set(p["blender_render"]) - SKIPPED - set(p["whitted"])
    assert not missing, sorted(missing)
    for name in ("DATA_PT_uv_texture", "DATA_PT_vertex_groups", "DATA_PT_shape_keys", "OBJECT_PT_visibility",
                 "PHYSICS_PT_add", "RENDER_PT_stamp", "RENDER_PT_post_processing", "RENDER_PT_simplify",
                 "DATA_PT_camera_dof", "WHITTED_VIEWLAYER_PT_passes_data", "WHITTED_RENDER_PT_film",
                 "WHITTED_RENDER_PT_motion_blur"):
        assert name in p["whitted"], name


def test_only_one_light_panel(engine_job):
    p = engine_job["panels"]
    assert p["light_panels"] == ["DATA_PT_EEVEE_light"]
    assert p["spot_parent"] == "DATA_PT_EEVEE_light"  # the spot shape is its subpanel: shown too


def test_disabling_takes_whitted_out_of_every_blender_panel(engine_job):
    p = engine_job["panels"]
    assert [n for n in p["left_after_disable"] if not n.startswith("WHITTED_")] == []
    assert p["whitted_after_enable"] == p["whitted"]


# -- passes ------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def passes(engine_job):
    """The passes render and the closed form of each pixel centre's ray meeting z = 0."""
    info = engine_job["passes"]
    assert info["error"] is None
    channels = read_exr(Path(engine_job["_out"]) / "passes.exr")
    h, w = next(iter(channels.values())).shape
    # Blender's camera: horizontal fit (w > h), sensor width over the lens, looking down from the height.
    span = info["sensor_width"] / info["lens"] * info["height"]
    ys, xs = np.mgrid[0:h, 0:w]
    x = ((xs + 0.5) / w - 0.5) * span
    y = (0.5 - (ys + 0.5) / h) * span * h / w
    half = info["half"]
    on = (np.abs(x) < half) & (np.abs(y) < half)
    assert 0.5 < on.mean() < 0.95
    return channels, x, y, on, info


def test_position_normal_and_uv_passes_are_the_planes_closed_form(passes):
    channels, x, y, on, info = passes
    pos = layer(channels, "Position", "XYZ")
    np.testing.assert_allclose(pos[on], np.stack([x, y, 0 * x], -1)[on], atol=2e-3)
    np.testing.assert_array_equal(pos[~on], 0.0)
    normal = layer(channels, "Normal", "XYZ")
    np.testing.assert_allclose(normal[on], np.broadcast_to([0.0, 0.0, 1.0], normal[on].shape), atol=1e-5)
    uv = layer(channels, "UV", "UVA")
    half = info["half"]
    expected = np.stack([(x + half) / (2 * half), (y + half) / (2 * half), np.ones_like(x)], -1)
    np.testing.assert_allclose(uv[on], expected[on], atol=5e-4)
    np.testing.assert_array_equal(uv[~on], 0.0)


def test_mist_pass_follows_blenders_mist_formula(passes):
    channels, x, y, on, info = passes
    start, depth, falloff = info["mist"]
    assert falloff == "QUADRATIC"
    d = np.sqrt(x * x + y * y + info["height"] ** 2)  # the distance from the camera
    expected = np.where(on, np.clip((d - start) / depth, 0, 1) ** 2, 1.0)
    mist = layer(channels, "Mist", "Z")[..., 0]
    np.testing.assert_allclose(mist, expected, atol=1e-4)


def test_object_index_pass_holds_each_objects_pass_index(passes):
    channels, x, _, on, info = passes
    index = layer(channels, "Object Index", "X")[..., 0]
    expected = np.where(on, np.where(x < 0, info["index"]["left"], info["index"]["right"]), 0)
    np.testing.assert_array_equal(index, expected)


def test_diffuse_color_and_emission_passes(passes):
    channels, x, _, on, info = passes
    left, right = on & (x < 0), on & (x > 0)
    diffuse = layer(channels, "Diffuse Color", "RGB")
    np.testing.assert_allclose(diffuse[left], np.broadcast_to(info["diffuse"], diffuse[left].shape), atol=1e-5)
    emission = layer(channels, "Emission", "RGB")
    np.testing.assert_allclose(emission[right], np.broadcast_to(info["emission"], emission[right].shape),
                               rtol=1e-5)
    np.testing.assert_array_equal(emission[~right], 0.0)


# -- Film > Transparent ------------------------------------------------------------------------

def test_transparent_film_alpha_matches_cycles_under_a_lit_world(engine_job):
    out = Path(engine_job["_out"])
    alpha = {tag: layer(read_exr(out / f"transparent_{tag}.exr"), "Combined", "A")[..., 0]
             for tag in ("whitted", "cycles")}
    print(f"alpha mean: Whitted {alpha['whitted'].mean():.4f}, Cycles {alpha['cycles'].mean():.4f}")
    assert alpha["cycles"].mean() < 0.95  # the world is seen, and is transparent in Cycles
    assert alpha["whitted"].mean() == pytest.approx(alpha["cycles"].mean(), abs=0.02)


# -- reports -----------------------------------------------------------------------------------

def test_every_approximation_is_reported_once_with_its_names(engine_job):
    r = engine_job["reports"]
    reported = r["reported"]
    assert len(reported) == len(set(reported))
    # Depth of field and motion blur: named where the loaded sensor has no thin lens, no open shutter.
    dof = any(f"camera '{r['camera']}'" in n and "Depth of Field is not rendered" in n for n in reported)
    assert dof == (not r["sensor"]["thin_lens"]), (r["sensor"], reported)
    blur = any("Motion Blur is not rendered" in n for n in reported)
    assert blur == (r["sensor"]["shutter"] <= 0), (r["sensor"], reported)
    assert any(f"view layer '{r['view_layer']}'" in n and "Ambient Occlusion" in n and "Cryptomatte Object" in n
               for n in reported), reported
    assert any(f"material '{r['material']}'" in n for n in reported), reported  # the export's note
    for warning in r["export_warnings"]:  # the export's and the reader's notes
        assert warning in reported, warning
    for note in reported:  # in Blender's report area (headless: printed as warnings)
        assert f"Warning: Whitted: {note}" in engine_job["_log"], note


# -- the viewport ------------------------------------------------------------------------------

def test_viewport_refines_progressively_and_moves_objects_without_rewriting(engine_job):
    v = engine_job["viewport"]
    print(f"viewport: first frame {v['cold_first_frame_seconds']:.3f} s after the first update (scene "
          f"written, loaded and compiled), {v['warm_first_frame_seconds']:.3f} s after a view change; "
          f"refined to {v['done_samples']} samples in {v['refined_seconds']:.2f} s; a 640x360 view's "
          f"coarse frame in {v['viewport_size_first_frame']['seconds']:.3f} s (its size the first time), "
          f"{v['viewport_size_first_frame']['again_seconds']:.3f} s after it moved; gpu: {v['gpu']}")
    assert v["error"] is None
    assert v["viewport_size_first_frame"]["shape"] == [90, 160, 4]
    assert v["first_frame"] == {"level": 0, "shape": [9, 12, 4]}  # a quarter of 48x36 first
    sizes = [tuple(f[1]) for f in v["frames"][:6]]
    assert sizes == [(12, 9), (24, 18), (48, 36), (48, 36), (48, 36), (48, 36)]
    assert [f[2] for f in v["frames"][:6]] == [0, 0, 1, 2, 3, 4]
    assert v["warm_first_frame_seconds"] < 0.2
    t = v["transform"]
    assert t["updates"] == [{"rewrite": False, "moved": ["right"], "reasons": []}]
    assert t["rewrites"] == 0 and t["loads"] == 1 and t["moves_applied"] == 1
    assert t["mean"] > 0.1 and t["max_difference"] < 1e-4  # the same picture as the scene written afresh
    g = v["geometry"]
    assert g["rewrites"] == 1 and g["updates"][0]["rewrite"] and "object 'left'" in g["updates"][0]["reasons"]
