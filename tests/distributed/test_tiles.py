"""Bands of rows (``whitted_plugin.distributed.tiles``) rendered apart and assembled, in this
process, against the one-pass image of the same integrator: bit for bit in grid, jitter and
adaptive mode."""

from __future__ import annotations

import numpy as np
import pytest

from whitted_plugin import settings, usd
from whitted_plugin.distributed.tiles import assemble, render_band, split_rows
from whitted_plugin.scene_io import LoadOptions, load_scene


def test_split_rows_covers_every_row_once():
    assert split_rows(24, 3) == [(0, 8), (8, 16), (16, 24)]
    assert split_rows(10, 4) == [(0, 3), (3, 6), (6, 9), (9, 10)]
    assert split_rows(2, 5) == [(0, 1), (1, 2)]  # no empty bands


@pytest.mark.parametrize(("aa", "shutter"), [("grid", None), ("adaptive", None), ("jitter", (0.0, 0.5))])
def test_bands_assemble_into_the_one_pass_image(write_animation, tmp_path, aa, shutter):
    """Uneven bands (10, 10, 4 rows), an area light and AOVs, and motion blur (each sample's time
    is keyed by its pixel and index); adaptive's rays AOV is left out: the corner row two bands
    share is traced, and counted, by both (docs/distributed.md)."""
    scene_file = write_animation(tmp_path / "area.usda", area_light=True, shutter=shutter)
    values = {"aa": aa, "aa_grid": 2, "aa_max_level": 2, "area_samples": 4, "aovs": ["depth", "normal", "rays"]}
    scene = load_scene(scene_file, LoadOptions(integrator=settings.to_mitsuba(values), resolution=(24, 24),
                                               frame=3))
    integrator, sensor = scene.integrator(), scene.sensors()[0]
    one_pass = np.asarray(integrator.render(scene, sensor, seed=3, spp=1).numpy())
    if shutter is not None:
        assert tuple(usd.read(scene_file, frame=3).camera.shutter) == shutter  # the ball moves while it is open
    bands = [(y0, render_band(integrator, scene, sensor, y0, y1, 3, 1)) for y0, y1 in ((0, 10), (10, 20), (20, 24))]
    image = assemble(bands, 24)
    exact = slice(None, -1) if aa == "adaptive" else slice(None)  # the rays AOV is the last channel
    assert np.array_equal(image[..., exact], one_pass[..., exact])
    assert integrator.pattern.name == aa  # the band's pattern was put back
