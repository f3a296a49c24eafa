"""Blender's motion blur and depth of field through the add-on, against Cycles (one Blender job,
``jobs_motion.py``): a ball crossing the frame with the shutter open, and a focus object's depth of
field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, mean_relative_error, read_exr, run_job

JOB = Path(__file__).with_name("jobs_motion.py")
MEAN_TOLERANCE = 0.03  # the bar against Cycles
# Per pixel: the blurred ball at 64 samples (Whitted's 16 time strata) against Cycles' 64 was 6.5 %
# (sample noise along the streak's edges); the depth of field scene 1.7 % (the same scene through a
# pinhole: 14.5 %, so the bound sees the blur).
PIXEL_TOLERANCE = {"blur": 0.10, "dof": 0.03}
SIZE = (48, 36)
SPEED, SHUTTER, DISTANCE, RADIUS, LENS, SENSOR = 4.0, 0.5, 8.0, 0.5, 40.0, 36.0  # as jobs_motion.py


@pytest.fixture(scope="module")
def motion_job(addon_zip, tmp_path_factory) -> dict:
    """Install the add-on in a throw-away user folder and run ``jobs_motion.py`` in Blender."""
    result = run_job("motion", tmp_path_factory.mktemp("motion"), addon_zip, script=JOB)
    result["_out"] = Path(result["_out"])
    return result


def _images(job, case):
    out = job["_out"]
    assert job["renders"][case]["last"].get("error") is None, job["renders"][case]["last"]
    whitted = layer(read_exr(out / f"{case}_whitted.exr"), "Combined", "RGB")
    cycles = layer(read_exr(out / f"{case}_cycles.exr"), "Combined", "RGB")
    assert whitted.shape == cycles.shape == (SIZE[1], SIZE[0], 3)
    return whitted, cycles


def _streak(image: np.ndarray) -> tuple[int, int]:
    """First and last column of the ball's rows holding over a tenth of the brightest column."""
    profile = image.mean(axis=2)[12:24].mean(axis=0)
    cols = np.flatnonzero(profile > 0.1 * profile.max())
    return int(cols[0]), int(cols[-1])


def test_a_moving_ball_blurs_into_cycles_streak_within_3_percent(motion_job):
    whitted, cycles = _images(motion_job, "blur")
    assert abs(whitted.mean() / cycles.mean() - 1) < MEAN_TOLERANCE
    assert mean_relative_error(whitted, cycles) < PIXEL_TOLERANCE["blur"]
    (w0, w1), (c0, c1) = _streak(whitted), _streak(cycles)
    assert abs(w0 - c0) <= 1 and abs(w1 - c1) <= 1, ((w0, w1), (c0, c1))
    # The streak is the ball's travel (SPEED * SHUTTER) plus its diameter, in pixels at its depth.
    px_per_unit = SIZE[0] / (2 * DISTANCE * SENSOR / 2 / LENS)
    assert w1 - w0 + 1 >= 0.9 * (SPEED * SHUTTER + 2 * RADIUS) * px_per_unit
    assert motion_job["renders"]["blur"]["last"]["sensor"]["shutter"] == pytest.approx(SHUTTER)


def test_motion_blur_is_no_longer_reported_as_unrendered(motion_job):
    reported = motion_job["renders"]["blur"]["last"]["reported"]
    assert not any("Motion Blur" in note for note in reported), reported


def test_the_shutter_and_time_samples_around_the_frame_are_written(motion_job):
    usd = motion_job["usd"]["blur"]
    assert usd["shutter"] == pytest.approx([-SHUTTER / 2, SHUTTER / 2])  # position "center"
    assert usd["time_range"] == [1.0, 1.0]  # the frame, which the reader reads
    for times in (usd["ball_times"], usd["swelling_times"]):  # a moving and a deforming object
        assert times[0] == pytest.approx(1 - SHUTTER / 2) and times[-1] == pytest.approx(1 + SHUTTER / 2)
        assert 1.0 in times
    assert (usd["frame_after"], usd["subframe_after"]) == (1, 0.0)
    assert usd["warnings"] == []


def test_motion_blur_off_writes_no_time_samples(motion_job):
    usd = motion_job["usd"]["still"]
    assert not usd["shutter_authored"] and usd["time_range"] is None
    assert usd["ball_times"] == [] and usd["swelling_times"] == []


def test_a_focus_object_focuses_at_its_distance_along_the_view_axis(motion_job):
    usd = motion_job["usd"]["dof"]
    # The camera at (0, -8, 0) looks along +Y; the focus object is at (1, 0, 0.5): 8 along the
    # axis (Cycles' measure), not its 8.08 straight-line distance nor the camera's 2.
    assert usd["focus_distance"] == pytest.approx(DISTANCE, abs=1e-5)
    assert not math.isclose(usd["focus_distance"], math.dist((0, -8, 0), (1, 0, 0.5)), abs_tol=1e-3)
    assert usd["fstop"] == pytest.approx(0.1)


def test_focus_object_depth_of_field_renders_within_3_percent_of_cycles(motion_job):
    whitted, cycles = _images(motion_job, "dof")
    assert motion_job["renders"]["dof"]["last"]["sensor"]["thin_lens"]
    assert abs(whitted.mean() / cycles.mean() - 1) < MEAN_TOLERANCE
    assert mean_relative_error(whitted, cycles) < PIXEL_TOLERANCE["dof"]
