"""Item 6: peak resident memory of a large render of the classic scene, default memory budget.

The render runs in a fresh process (:mod:`.worker`), whose own ``VmHWM`` (/proc/self/status) is its peak resident
set: the import, the scene and the render together. The resident set after each pass is kept too,
which shows whether memory stays flat from pass to pass.
"""

from __future__ import annotations

import mitsuba as mi

from .worker import run_worker

TARGET_GIB = 3.0
FULL = (3840, 2160, 16)


def measure(width: int, height: int, spp: int) -> dict:
    """Peak RSS of one ``width`` x ``height`` render at ``spp`` samples per pixel."""
    out = run_worker("memory", {"width": width, "height": height, "spp": spp, "variant": mi.variant()})
    out["measured"] = f"{width}x{height} at {spp} spp"
    out["peak_rss_gib"] = out["peak_rss_mib"] / 1024
    out["is_target_render"] = (width, height, spp) == FULL
    return out
