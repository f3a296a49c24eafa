"""Direct calls over a scene's few BSDFs (:mod:`whitted_plugin.integrators.direct_calls`) give the
image that Dr.Jit's virtual calls give, in classic and physical shading."""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene
from whitted_plugin.integrators import direct_calls
from whitted_plugin.scene_io import LoadOptions, load_scene

SCENES = Path(__file__).resolve().parents[2] / "usd_scenes"


def glass_sphere() -> mi.Scene:
    return load_scene(SCENES / "analytic_glass_sphere.usda", LoadOptions(resolution=(32, 24)))


@pytest.mark.parametrize("make", [lambda: classic_scene((32, 32)), glass_sphere], ids=["classic", "physical"])
def test_direct_calls_render_the_virtual_calls_image(make, monkeypatch):
    direct = make()
    assert 1 < len(direct.integrator().scene_lobes(direct).bsdfs) <= direct_calls.MAX_DIRECT
    a = np.array(mi.render(direct, spp=2, seed=4))
    monkeypatch.setattr(direct_calls, "MAX_DIRECT", 0)
    virtual = make()  # a scene of its own: its recordings are made anew
    b = np.array(mi.render(virtual, spp=2, seed=4))
    assert a.max() > 0.1
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
