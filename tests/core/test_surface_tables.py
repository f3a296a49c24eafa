"""The per-BSDF table (``lobes.Surfaces``: flags and the seed model read by the BSDF pointer, the delta
components sampled in one dispatch, ``bsdf.eval`` skipped where every BSDF has the seed's model) against
the virtual calls it replaces: the same image bit for bit and the same ray counts."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin.bench.common import classic_scene

from .test_tree_loop import veiled_scene

WHITTED = {"ball": {"type": "sphere", "center": [0.2, 0.4, -1.2], "radius": 0.4,
                    "bsdf": {"type": "whitted_bsdf", "reflectivity": 0.4, "transmittance": 0.4, "fresnel": True}}}


def render(scene: mi.Scene, tables: bool) -> tuple[np.ndarray, int]:
    integrator = scene.integrator()
    lobes = integrator.scene_lobes(scene)
    assert lobes.tables is not None
    if not tables:
        lobes.tables = None  # before the first frame: every answer from the BSDFs' virtual calls
    return np.array(mi.render(scene, seed=4)), integrator.stats.rays


@pytest.mark.parametrize("make, seed", [
    (lambda: classic_scene((12, 12), max_depth=4), True),  # every BSDF has the seed's model
    (lambda: veiled_scene({"shading": "classic", "shadows": "transmissive", "max_depth": 4}, 12, WHITTED),
     None),  # some have it (and cut-outs, a mask around a mirror, Mitsuba's delta BSDFs)
])
def test_the_surface_table_renders_bit_identical_to_the_virtual_calls(make, seed):
    scene = make()
    assert scene.integrator().scene_lobes(scene).tables.seed is seed
    image, rays = render(scene, True)
    reference, rays_ref = render(make(), False)
    assert rays == rays_ref > 0
    assert np.array_equal(image, reference)
