"""The writer's scenes against Cycles: instances, HDRI worlds, a black world, orthographic and
panoramic cameras, spot blend, and the export's notes (one Blender job, ``jobs_export.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from blender_helpers import layer, mean_relative_error, read_exr, run_job

JOB = Path(__file__).with_name("jobs_export.py")
# Image means against Cycles (the bar); the per-pixel error bounds catch a misplaced
# instance or a turned dome (a 90-degree turn gave 35-70 % in the mean alone), over Cycles' noise
# at 48x36 and 64 samples (1-2 % on the jobs.py scenes, more where an HDRI lights diffuse surfaces).
MEAN_TOLERANCE = 0.03
PIXEL_TOLERANCE = {"instances": 0.05, "hdri_a": 0.08, "hdri_b": 0.08, "ortho": 0.05, "panorama": 0.06,
                   "spot_blend": 0.06, "points": 0.05}


@pytest.fixture(scope="module")
def export_job(addon_zip, tmp_path_factory) -> dict:
    """Install the add-on in a throw-away user folder and run ``jobs_export.py`` in Blender."""
    result = run_job("export", tmp_path_factory.mktemp("export_scenes"), addon_zip, script=JOB)
    result["_out"] = Path(result["_out"])
    return result


def _images(job, case):
    out = job["_out"]
    whitted = layer(read_exr(out / f"{case}_whitted.exr"), "Combined", "RGB")
    cycles = layer(read_exr(out / f"{case}_cycles.exr"), "Combined", "RGB")
    assert "error" not in job["renders"][case]["last"], job["renders"][case]["last"]
    return whitted, cycles


def _check_against_cycles(job, case):
    whitted, cycles = _images(job, case)
    assert whitted.shape == cycles.shape
    ratio = whitted.mean() / cycles.mean()
    assert abs(ratio - 1) < MEAN_TOLERANCE, ratio
    assert mean_relative_error(whitted, cycles) < PIXEL_TOLERANCE[case]


def test_instances_are_rendered_as_instances_in_place_within_3_percent_of_cycles(export_job):
    usd = export_job["renders"]["instances"]["usd"]
    # 2 collection instances, 6 geometry-nodes instances (3 spheres, 3 cones), 3 vertex instances,
    # and the vertex child itself: the job exports the viewport's depsgraph, which draws it (a
    # render's hides the child of a vertex instancer, as the image shows).
    assert usd["instances"] == 12 and usd["reader_instances"] == 12
    # floor, triangle, and one prototype each: the cube, the sphere, the cone, the vertex child.
    assert usd["meshes"] == 6
    _check_against_cycles(export_job, "instances")


@pytest.mark.parametrize("case", ["hdri_a", "hdri_b"])
def test_hdri_world_is_oriented_as_in_cycles_within_3_percent(export_job, case):
    """hdri_a: the bright patch behind the scene; hdri_b: a Mapping node turns it 90 degrees and
    the strength is 1.5."""
    _check_against_cycles(export_job, case)


def test_no_light_and_a_black_world_render_black(export_job):
    whitted, cycles = _images(export_job, "black")
    assert cycles.max() == 0
    assert whitted.max() == 0


def test_orthographic_camera_renders_as_in_cycles(export_job):
    _check_against_cycles(export_job, "ortho")


def test_equirectangular_panorama_renders_as_in_cycles(export_job):
    assert export_job["renders"]["panorama"]["usd"]["projection"] == "equirectangular"
    _check_against_cycles(export_job, "panorama")


def test_spot_blend_emits_as_in_cycles_and_is_noted(export_job):
    _check_against_cycles(export_job, "spot_blend")
    assert any("spot blend 0.6" in w for w in export_job["renders"]["spot_blend"]["usd"]["warnings"])


def test_point_clouds_and_hair_render_as_spheres_and_tubes_as_in_cycles(export_job):
    usd = export_job["renders"]["points"]["usd"]
    assert usd["meshes"] == 3  # the floor, the cloud (12 spheres) and the hair (6 tubes)
    _check_against_cycles(export_job, "points")


def test_an_unsupported_panorama_is_refused_before_rendering(export_job):
    res = export_job["fisheye"]
    assert "camera 'Camera'" in res["error"] and "panorama is not supported" in res["error"]
    assert not res["rendered"]


def test_export_notes_name_the_object_or_material_and_what_is_approximated(export_job):
    notes = export_job["notes"]["warnings"]

    def has(*words):
        return any(all(w in n for w in words) for n in notes)

    assert not has("visibility")  # shadow and camera visibility are honoured (tests/blender/test_visibility.py)
    assert has("material 'mixed'", "shader mix")
    assert has("material 'mixed'", "Bump")
    assert has("'hair'", "hair curves render as round tubes", "not as ribbons")
    assert len(notes) == len(set(notes))
    assert "box2" in export_job["notes"]["objects"]  # hidden from the camera only: it still casts shadows


def test_meshes_carry_the_render_uv_map_not_the_active_one(export_job):
    assert export_job["notes"]["floor_st"] == pytest.approx([0.25, 0.75])


def test_the_exports_are_binary_usd_the_reader_reads_without_warnings(export_job):
    for case in ("instances", "hdri_a", "ortho", "panorama"):
        path = export_job["_out"] / f"{case}.usdc"
        assert path.read_bytes()[:8] == b"PXR-USDC"
        assert export_job["renders"][case]["usd"]["reader_warnings"] == [], case


def test_the_writers_triangles_are_blenders_loop_triangles(export_job):
    """Random, mostly concave quads: the writer's own vectorised split picks Blender's diagonal."""
    res = export_job["triangulation"]
    assert res["triangles"] == 2 * 300 + 100 and res["same_triangles"]


def test_normals_are_written_per_vertex_when_smooth_and_left_out_when_flat(export_job):
    assert export_job["triangulation"]["normals"] == {"quads": None, "smooth": "vertex", "flat": None}
