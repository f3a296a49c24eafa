"""Blender follow-ups of issues 11 and 13 (one Blender job, ``jobs_followups.py``): camera and light
motion blur against Cycles, the Rendered viewport re-exporting on visibility switches, and a holdout
seen through a cut-out with Cycles' alpha."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, mean_relative_error, read_exr, run_job

JOB = Path(__file__).with_name("jobs_followups.py")
MEAN_TOLERANCE = 0.03  # the issues' bar against Cycles
SHUTTER, PAN, LIGHT_SPEED, SUBFRAMES, VEIL_ALPHA = 0.5, 2.0, 3.0, 8, 0.4  # as jobs_followups.py
# Per pixel against Cycles (measured: the pan 0.9 %, the light 1.2 %; without motion blur 4.1 % and
# 18.8 %): the bound is well under the unblurred render's error, so it sees the blur.
PIXEL_TOLERANCE = {"pan": 0.025, "light": 0.04}


@pytest.fixture(scope="module")
def followups_job(addon_zip, tmp_path_factory) -> dict:
    """Install the add-on in a throw-away user folder and run ``jobs_followups.py`` in Blender."""
    result = run_job("followups", tmp_path_factory.mktemp("followups"), addon_zip, script=JOB)
    result["_out"] = Path(result["_out"])
    return result


def _rgba(job, name) -> np.ndarray:
    return layer(read_exr(job["_out"] / f"{name}.exr"), "Combined", "RGBA")


def _motion(job, case):
    m = job["motion"][case]
    for tag in ("whitted", "whitted_still"):
        assert m[f"last_{tag}"].get("error") is None, m[f"last_{tag}"]
    blurred, still = (_rgba(job, f"{case}_{tag}")[..., :3] for tag in ("whitted", "whitted_still"))
    return m, blurred, still


def test_a_panning_camera_blurs_a_still_scene_as_cycles_does(followups_job):
    m, blurred, still = _motion(followups_job, "pan")
    cycles = _rgba(followups_job, "pan_cycles")[..., :3]
    assert abs(blurred.mean() / cycles.mean() - 1) < MEAN_TOLERANCE
    error = mean_relative_error(blurred, cycles)
    assert error < PIXEL_TOLERANCE["pan"] and error * 2 < mean_relative_error(still, cycles)
    assert m["last_whitted"]["sensor"]["shutter"] == pytest.approx(SHUTTER)


def test_a_moving_point_light_blurs_as_cycles_sub_frames_average(followups_job):
    # Cycles blurs no light (its motion-blurred render is the frame's); the reference is its renders at
    # the centres of SUBFRAMES equal parts of the shutter, averaged.
    _, blurred, still = _motion(followups_job, "light")
    reference = np.mean([_rgba(followups_job, f"light_sub{i}")[..., :3] for i in range(SUBFRAMES)], axis=0)
    assert abs(blurred.mean() / reference.mean() - 1) < MEAN_TOLERANCE
    error = mean_relative_error(blurred, reference)
    assert error < PIXEL_TOLERANCE["light"] and error * 2 < mean_relative_error(still, reference)


def test_the_camera_and_light_transforms_get_time_samples_over_the_shutter(followups_job):
    times = [1 - SHUTTER / 2, 1 - SHUTTER / 4, 1.0, 1 + SHUTTER / 4, 1 + SHUTTER / 2]
    for case, key, speed in (("pan", "camera", PAN), ("light", "light", LIGHT_SPEED)):
        usd = followups_job["motion"][case]["usd"][key]
        assert usd["times"] == pytest.approx(times)
        assert usd["x"] == pytest.approx([speed * (t - 1) for t in times], abs=1e-5)
    assert followups_job["motion"]["light"]["usd"]["camera"]["times"] == []  # the still camera: none


@pytest.mark.parametrize("switch", ["visible_camera=False", "visible_shadow=False", "is_holdout=True",
                                    "collection_holdout=True"])
def test_a_visibility_switch_rewrites_the_viewport_scene_and_changes_its_frame(followups_job, switch):
    vp = followups_job["viewport"]
    assert vp["error"] is None
    step = vp[switch]
    assert step["rewrites"] == 1, step
    assert step["difference"] > 0.1, step  # the ball vanished, lost its shadow, or became a hole
    name = switch.split("=")[0]
    back = vp[f"{name}={switch.split('=')[1] == 'False'}"]
    assert back["rewrites"] == 1, back
    if back["difference"] is not None:  # the last one turned back: the first picture again
        assert back["difference"] == 0.0


def test_a_holdout_behind_a_cut_out_has_cycles_alpha(followups_job):
    whitted, cycles = _rgba(followups_job, "veil_whitted"), _rgba(followups_job, "veil_cycles")
    assert followups_job["veil"]["last"].get("error") is None
    assert abs(whitted[..., 3].mean() - cycles[..., 3].mean()) < 0.01
    veiled = np.abs(cycles[..., 3] - VEIL_ALPHA) < 0.03  # the cut-out over the hole (and over the empty world)
    assert veiled.sum() > 50
    np.testing.assert_allclose(whitted[veiled][:, 3], VEIL_ALPHA, atol=0.03)
    assert abs(whitted[..., :3].mean() / cycles[..., :3].mean() - 1) < MEAN_TOLERANCE


def test_the_viewport_export_defers_the_usd_writing_and_writes_the_same_file(followups_job):
    d = followups_job["deferred"]
    assert d["finish_True"] and not d["finish_False"]
    assert not d["complete_before_finish_True"] and d["complete_before_finish_False"]  # saved by finish()
    assert d["same_bytes"]
