"""Splitting a render into passes of whole rows, so that peak memory stays under a budget.

One render call is one wavefront of width x height x spp lanes, and every evaluated float array
of it costs 4 bytes a lane; a ray tree keeps a few dozen of them alive. Measured on the classic
scene (llvm_ad_rgb), a wavefront costs about 330 bytes a lane at its peak; the plan below
budgets ``BYTES_PER_LANE`` to leave room for scenes whose trees grow wider than the camera's.
"""

from __future__ import annotations

import math

from .camera import Band

BYTES_PER_LANE = 450
DEFAULT_BUDGET_MB = 1024.0


def plan_bands(rows: int, width: int, samples_per_pixel: int, budget_mb: float, seed: int) -> list[Band]:
    """Rows of the image per pass, as few passes as the budget allows (at least one row each)."""
    lanes_per_row = max(1, width * samples_per_pixel)
    budget_lanes = max(1, int(budget_mb * 2**20 / BYTES_PER_LANE))
    rows_per_pass = max(1, min(rows, budget_lanes // lanes_per_row))
    count = math.ceil(rows / rows_per_pass)
    rows_per_pass = math.ceil(rows / count)  # even out the passes
    bands = []
    for i in range(count):
        y0 = i * rows_per_pass
        bands.append(Band(y0, min(rows, y0 + rows_per_pass), seed if count == 1 else _pass_seed(seed, i)))
    return bands


def _pass_seed(seed: int, i: int) -> int:
    """A distinct sampler seed per pass (Mitsuba's samplers draw per wavefront lane)."""
    return (seed * 0x9E3779B1 + (i + 1) * 0x85EBCA77) & 0xFFFFFFFF
