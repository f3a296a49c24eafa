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
TIME_KEY = 0xFFFD


# Rounds of TEA for the eye-point and frame-time dimensions. Keys that differ in a few bits (the
# dimensions' "depths") give correlated numbers after 4 rounds: with 4, the thin lens's samples
# followed the film jitter of the same sample and a defocused edge was 2.3 times noisier (RMS z)
# than independent samples; 8 rounds measure 1.0.
DECORRELATED_ROUNDS = 8


def hash_2d(slot, seed, depth, index, rounds: int = 4) -> mi.Point2f:
    """Two uniform numbers in [0, 1) from the sample's slot, the render seed, the depth and an index."""
    key = (seed * 0x9E3779B9) ^ (depth << 24) ^ index
    a, b = mi.sample_tea_32(mi.UInt32(slot), mi.UInt32(key), rounds)
    scale = 1.0 / 16777216.0  # 24 bits: exactly representable floats below 1
    return mi.Point2f(mi.Float(a >> 8) * scale, mi.Float(b >> 8) * scale)


def jitter_position(index, seed) -> mi.Point2f:
    """Where sample ``index`` falls inside its cell, in [0, 1)^2."""
    return hash_2d(index, seed, dr.opaque(mi.UInt32, JITTER_KEY), mi.UInt32(0))


def lens_position(index, seed) -> mi.Point2f:
    """Where on the lens sample ``index`` passes, in [0, 1)^2 (the sampler-free patterns)."""
    return hash_2d(index, seed, dr.opaque(mi.UInt32, LENS_KEY), mi.UInt32(0), DECORRELATED_ROUNDS)


def time_position(index, seed) -> mi.Float:
    """When in the shutter interval sample ``index`` is taken, in [0, 1) (the sampler-free patterns
    without strata of their own: adaptive)."""
    return hash_2d(index, seed, dr.opaque(mi.UInt32, TIME_KEY), mi.UInt32(0), DECORRELATED_ROUNDS).x


def stratified_time(k, spp, pixel, index, seed) -> mi.Float:
    """Time of sample ``k`` (global id ``index``) of a pixel with ``spp`` samples, in [0, 1): one
    sample per stratum ``[j / spp, (j + 1) / spp)``, ``j`` the sample's place rotated by a per-pixel
    random shift (so that time does not follow the sample's cell), jittered inside the stratum."""
    shift = hash_2d(pixel, seed, dr.opaque(mi.UInt32, TIME_KEY), mi.UInt32(1), DECORRELATED_ROUNDS).x
    spp_f = mi.Float(spp)
    j = mi.Float(k) + dr.floor(shift * spp_f)
    j = dr.select(j >= spp_f, j - spp_f, j)
    return dr.minimum((j + time_position(index, seed)) / spp_f, 1.0 - 2.0**-24)
