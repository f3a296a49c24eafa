"""The time read without ``--frame``: the authored start time code, else the earliest time sample,
else the default time."""

from __future__ import annotations

import math

import pytest

from whitted_plugin import usd

LAMP = 'def DistantLight "sun"\n{\n    float inputs:intensity = 1\n}\n'


def _camera(focal: str) -> str:
    return f"""
def Camera "cam"
{{
    float horizontalAperture = 36
    float verticalAperture = 24
    float focalLength {focal}
}}
"""


def _fov(focal: float) -> float:
    """The horizontal field of view of a 36 mm aperture (docs/usd.md, Cameras)."""
    return math.degrees(2 * math.atan(36 / (2 * focal)))


def test_time_sample_wins_over_the_default(write_usda):
    """A Maya/Solaris-style file: default 50, one time sample 29.1 at frame 1, no time range."""
    spec = usd.read(write_usda("shot.usda", LAMP + _camera("= 50\n    float focalLength.timeSamples = { 1: 29.1 }")))
    assert spec.time == 1.0
    assert spec.camera.fov == pytest.approx(_fov(29.1), rel=1e-6)


def test_earliest_sample_of_any_attribute(write_usda):
    """A transform sampled from frame 3 sets the time for a camera with no samples of its own."""
    body = LAMP + _camera("= 50") + """
def Xform "rig"
{
    double3 xformOp:translate.timeSamples = { 3: (0, 0, 0), 7: (1, 0, 0) }
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    assert usd.read(write_usda("rig.usda", body)).time == 3.0


def test_authored_start_time_code(write_usda):
    body = LAMP + _camera("= 50\n    float focalLength.timeSamples = { 1: 20, 11: 40 }")
    spec = usd.read(write_usda("range.usda", body, header="    startTimeCode = 6\n    endTimeCode = 11\n"))
    assert spec.time == 6.0
    assert spec.camera.fov == pytest.approx(_fov(30.0), rel=1e-6)  # linear between the samples


def test_frame_overrides_and_no_samples_read_default(write_usda):
    path = write_usda("shot.usda", LAMP + _camera("= 50\n    float focalLength.timeSamples = { 1: 29.1, 5: 50 }"))
    assert usd.read(path, frame=5).camera.fov == pytest.approx(_fov(50.0), rel=1e-6)
    still = usd.read(write_usda("still.usda", LAMP + _camera("= 35")))
    assert still.time is None and still.camera.fov == pytest.approx(_fov(35.0), rel=1e-6)
