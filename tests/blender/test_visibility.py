"""Object > Visibility through the add-on, against Cycles (one Blender job, ``jobs_visibility.py``): an
object hidden from camera, shadow, glossy or transmission rays, object and collection holdouts, and the
switches with no Whitted ray."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, mean_relative_error, read_exr, run_job

JOB = Path(__file__).with_name("jobs_visibility.py")
MEAN_TOLERANCE = 0.03  # the bar against Cycles
CASES = ("camera", "shadow", "glossy", "transmission", "holdout", "holdout_in_mirror", "collection_holdout")
HOLDOUTS = ("holdout", "holdout_in_mirror", "collection_holdout")


@pytest.fixture(scope="module")
def visibility_job(addon_zip, tmp_path_factory) -> dict:
    """Install the add-on in a throw-away user folder and run ``jobs_visibility.py`` in Blender."""
    result = run_job("visibility", tmp_path_factory.mktemp("visibility"), addon_zip, script=JOB)
    result["_out"] = Path(result["_out"])
    return result


def _rgba(job, case, tag) -> np.ndarray:
    return layer(read_exr(job["_out"] / f"{case}_{tag}.exr"), "Combined", "RGBA")


@pytest.mark.parametrize("case", CASES)
def test_each_visibility_switch_matches_cycles_within_3_percent(visibility_job, case):
    assert "error" not in visibility_job["renders"][case]["last"], visibility_job["renders"][case]["last"]
    whitted, cycles, plain = (_rgba(visibility_job, case, tag) for tag in ("whitted", "cycles", "plain"))
    ratio = whitted[..., :3].mean() / cycles[..., :3].mean()
    assert abs(ratio - 1) < MEAN_TOLERANCE, ratio
    # Per pixel (alpha included), the switch brought Whitted's image to Cycles': the same scene with every
    # switch on is much further from it.
    assert mean_relative_error(whitted, cycles) * 1.5 < mean_relative_error(plain, cycles)
    if case in HOLDOUTS:
        assert abs(whitted[..., 3].mean() - cycles[..., 3].mean()) < 0.01
        assert whitted[..., 3].min() == 0.0 and cycles[..., 3].min() < 0.01


def test_diffuse_and_volume_visibility_change_nothing_and_say_so(visibility_job):
    whitted, plain = (_rgba(visibility_job, "no_whitted_ray", tag) for tag in ("whitted", "plain"))
    # The same scene rebuilt (new data-blocks) differs by a rounding at most.
    np.testing.assert_allclose(whitted, plain, rtol=1e-6, atol=1e-6)
    reported = visibility_job["renders"]["no_whitted_ray"]["last"]["reported"]
    assert any("'ball'" in n and "diffuse and volume scatter visibility off changes nothing" in n
               for n in reported), reported
    assert not any("per-ray visibility" in n for c in CASES for n in visibility_job["renders"][c]["last"]["reported"])


def test_the_ray_visibility_switches_have_a_panel_under_object_visibility(visibility_job):
    assert visibility_job["panel"] == {"parent": "OBJECT_PT_visibility", "engines": ["WHITTED"], "parent_shown": True}
