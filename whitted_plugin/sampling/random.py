"""Stateless random numbers keyed by (sample, depth, index): the same tree gives the same numbers.

The wavefront reorders and compacts rays between depths, so a sampler's per-lane state cannot
follow them; a hash of the sample's slot and the position in the tree can.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

# "Depth" keys of the numbers that place a sample rather than follow its tree (no tree is this deep).
JITTER_KEY = 0xFFFF
LENS_KEY = 0xFFFE


def hash_2d(slot, seed, depth, index) -> mi.Point2f:
    """Two uniform numbers in [0, 1) from the sample's slot, the render seed, the depth and an index."""
    key = (seed * 0x9E3779B9) ^ (depth << 24) ^ index
    a, b = mi.sample_tea_32(mi.UInt32(slot), mi.UInt32(key), 4)
    scale = 1.0 / 16777216.0  # 24 bits: exactly representable floats below 1
    return mi.Point2f(mi.Float(a >> 8) * scale, mi.Float(b >> 8) * scale)


def jitter_position(index, seed) -> mi.Point2f:
    """Where sample ``index`` falls inside its cell, in [0, 1)^2."""
    return hash_2d(index, seed, dr.opaque(mi.UInt32, JITTER_KEY), mi.UInt32(0))


def lens_position(index, seed) -> mi.Point2f:
    """Where on the lens sample ``index`` passes, in [0, 1)^2 (the sampler-free patterns)."""
    return hash_2d(index, seed, dr.opaque(mi.UInt32, LENS_KEY), mi.UInt32(0))
