"""What the film stores per pixel of a box-filtered frame: the developed image (``Film.put_rows`` writes
it beside the block) against Mitsuba's ``hdrfilm.develop()`` of the same block, bit for bit; the ray
counts against the atomic per-sample sums of a splatting filter."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

import whitted_plugin  # noqa: F401  (registers the plugins)
from whitted_plugin.integrators.film import Film

T = mi.ScalarTransform4f


def _scene(pixel_format: str, aovs: str, aa: str, rfilter: str = "box") -> mi.Scene:
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "whitted", "max_depth": 4, "aovs": aovs, "aa": aa},
        "sensor": {"type": "perspective", "to_world": T().look_at(origin=[0, 1, -4], target=[0, 0.5, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 20, "height": 12, "pixel_format": pixel_format,
                            "rfilter": {"type": rfilter}}},
        "ball": {"type": "sphere", "center": [0.3, 0.6, 0.5], "radius": 0.6,
                 "bsdf": {"type": "whitted_bsdf", "reflectivity": 0.3, "transmittance": 0.6, "fresnel": True}},
        "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(3),
                  "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.7}},
        "light": {"type": "point", "position": [1, 4, -2], "intensity": 20},
    })


AOVS = "depth,normal,uv,rays"  # (one AOV set for every test here: one set of kernels to compile)


@pytest.mark.parametrize("pixel_format, direct", [("rgba", True), ("luminance", False)])
def test_developed_image_equals_hdrfilm_develop(pixel_format, direct):
    scene = _scene(pixel_format, AOVS, "sampler")
    assert Film(scene.sensors()[0], AOVS.split(","))._develops_here() == direct
    image = np.array(mi.render(scene, spp=2, seed=1))
    reference = np.array(scene.sensors()[0].film().develop())  # Mitsuba's develop of the block the frame stored
    assert image.shape == reference.shape
    # (the last channel, rays: the image holds the pixel's integer count, Mitsuba's develop the block's value)
    assert image[..., :-1].tobytes() == reference[..., :-1].tobytes()


def test_ray_counts_stored_per_pixel_equal_the_atomic_sums():
    # A box filter stores each pixel's count (its samples are consecutive lanes); a tent filter adds
    # each sample's count atomically. The samples, hence the rays, are the same.
    stored, added = (np.array(mi.render(_scene("rgba", AOVS, "sampler", f), spp=3, seed=2))[..., -1]
                     for f in ("box", "tent"))
    assert stored.sum() > 3 * stored.size
    assert np.array_equal(stored, added)
