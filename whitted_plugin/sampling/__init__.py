"""Sampling patterns: where a frame's camera samples go, how they are filtered, how the frame is
split into passes (see :mod:`.base` for the protocol).

:func:`pattern_for` makes the pattern a :class:`~whitted_plugin.settings.Config` asks for; the
integrator renders through it and the Blender add-on asks it for its plan (``spp_per_pass``).
"""

from __future__ import annotations

from .adaptive import AdaptivePattern
from .banded import GridPattern, JitterPattern, SamplerPattern
from .base import BYTES_PER_LANE, Band, FrameStats, Pattern, budget_lanes, plan_bands

__all__ = ["BYTES_PER_LANE", "AdaptivePattern", "Band", "FrameStats", "GridPattern", "JitterPattern", "Pattern",
           "SamplerPattern", "budget_lanes", "pattern_for", "plan_bands"]


def pattern_for(config) -> Pattern:
    """The pattern of ``config.aa`` with its parameters (``aa_grid``, ``aa_threshold``, ``aa_max_level``)."""
    if config.aa == "sampler":
        return SamplerPattern()
    if config.aa == "grid":
        return GridPattern(config.aa_grid)
    if config.aa == "jitter":
        return JitterPattern(config.aa_grid)
    if config.aa == "adaptive":
        return AdaptivePattern(config.aa_threshold, config.aa_max_level)
    raise ValueError(f"unknown antialiasing pattern {config.aa!r}")
