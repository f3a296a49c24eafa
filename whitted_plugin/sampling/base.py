"""The protocol every sampling pattern follows, and what the patterns share.

A pattern decides, for one frame: how many camera samples a pixel gets, where on the film they fall
(and where on the lens, and, in a scene that moves, when in the shutter), how they are filtered into pixels,
and how the frame splits into passes that fit a memory budget. It renders the frame through a
:class:`FrameJob` that the integrator hands it (trace camera samples, write to the film, report
progress), so the patterns hold no renderer state and the integrator knows no pattern by name.

Everything random in a sample is keyed by its index in the whole image, so splitting a render into
passes does not change a bit (except in ``sampler`` mode, where Mitsuba's sampler draws per
wavefront lane and each pass is seeded anew).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

# One render pass is one wavefront of lanes, and every evaluated float array of it costs 4 bytes a
# lane; a ray tree keeps a few dozen of them alive. Measured on the classic scene (llvm_ad_rgb), a
# wavefront costs about 330 bytes a lane at its peak; the plan budgets this much to leave room for
# scenes whose trees grow wider than the camera's.
BYTES_PER_LANE = 450


@dataclass
class Band:
    """Rows ``[y0, y1)`` of the (bordered) crop window, rendered as one pass."""

    y0: int
    y1: int
    seed: int  # sampler seed of this pass (sampler mode)


@dataclass
class FrameStats:
    """What the last frame cost."""

    rays: int = 0
    passes: int = 0
    samples: int = 0
    primary: int = 0
    refined: list = field(default_factory=list)
    time_states: int = 0  # scene states entered for motion blur (time strata, per pass)


# progress(fraction_done) -> True to stop after the current pass
Progress = Callable[[float], bool | None]


def budget_lanes(budget_mb: float) -> int:
    """Wavefront lanes one pass may hold under ``budget_mb`` megabytes."""
    return max(1, int(budget_mb * 2**20 / BYTES_PER_LANE))


def plan_bands(rows: int, width: int, samples_per_pixel: int, budget_mb: float, seed: int) -> list[Band]:
    """Rows of the image per pass, as few passes as the budget allows (at least one row each)."""
    lanes_per_row = max(1, width * samples_per_pixel)
    rows_per_pass = max(1, min(rows, budget_lanes(budget_mb) // lanes_per_row))
    count = math.ceil(rows / rows_per_pass)
    rows_per_pass = math.ceil(rows / count)  # even out the passes
    bands = []
    for i in range(count):
        y0 = i * rows_per_pass
        bands.append(Band(y0, min(rows, y0 + rows_per_pass), seed if count == 1 else pass_seed(seed, i)))
    return bands


def pass_seed(seed: int, i: int) -> int:
    """A distinct sampler seed per pass (Mitsuba's samplers draw per wavefront lane)."""
    return (seed * 0x9E3779B1 + (i + 1) * 0x85EBCA77) & 0xFFFFFFFF


def resident_mb() -> float | None:
    """This process's resident memory in MiB (Linux), or None where it cannot be read (then the
    allocator is flushed after every pass)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return None


class Pattern:
    """A sampling pattern (see the module docstring). Subclasses set :attr:`name` and implement
    :meth:`samples_per_pixel` and :meth:`render`."""

    name = ""
    splittable = False  # may its spp be split over several render calls as independent sample sets?

    def samples_per_pixel(self, spp: int) -> int:
        """Camera samples a pixel gets for the render call's ``spp`` (adaptive: at least)."""
        raise NotImplementedError

    def spp_per_pass(self, width: int, height: int, budget_mb: float) -> int:
        """How many ``spp`` of this pattern fit one pass over a ``width`` x ``height`` frame (at least 1)."""
        per_spp = max(1, width * height * self.samples_per_pixel(1))
        return max(1, budget_lanes(budget_mb) // per_spp)

    def box_filtered(self, film) -> bool:
        """Whether a pixel is the plain mean of its own samples (else the film's filter splats them)."""
        return True

    def render(self, job, spp: int) -> None:
        """Trace the frame's samples through ``job`` (a :class:`~whitted_plugin.integrators.frame.FrameJob`)
        and write them to its film."""
        raise NotImplementedError

    def describe(self, spp: int) -> str:
        """A few words for progress bars and summaries."""
        return self.name
