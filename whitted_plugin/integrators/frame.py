"""Rendering one frame: the job a sampling pattern renders through.

The pattern (:mod:`whitted_plugin.sampling`) decides where samples go and how the frame is split
into passes; the :class:`FrameJob` turns film positions into camera rays, traces their ray trees,
keeps the film, counts passes and memory, and turns a progress callback's answer into
:class:`~whitted_plugin.errors.RenderCancelled` between passes. In a scene that moves
(:mod:`.motion`) it traces each time stratum's samples against that stratum's scene state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import drjit as dr
import mitsuba as mi

from ..errors import RenderCancelled
from ..sampling.base import FrameStats, Pattern, Progress, resident_mb
from .film import Film
from .motion import TimeStrata, strata_of

# trace(rays, ids, progress) -> TraceResult: the integrator's ray trees for a batch of camera rays
TraceFn = Callable[..., object]


def widen(ray: mi.RayDifferential3f, n: int) -> mi.RayDifferential3f:
    """``ray`` with one lane per sample (``n``).

    A sensor that ignores the film position (``radiancemeter``; ``distant`` aimed at a point) gives
    one ray for every sample. Traced as is, each per-pixel reduction sees one value, and a tree
    whose random numbers are keyed per sample (area lights) mixes a width-1 ray with width-``n``
    keys in one symbolic call, for which Dr.Jit 1.5 emits invalid LLVM IR and aborts the process.
    """
    if dr.width(ray) >= n:
        return ray
    return dr.gather(type(ray), ray, dr.zeros(mi.UInt32, n))


def camera_rays(sensor: mi.Sensor, pos: mi.Point2f, lens: mi.Point2f | None = None, time: mi.Float | None = None):
    """Rays through continuous film positions, lens positions (default: the lens centre) and times
    (default: the shutter's opening); returns ``(rays, weights)``."""
    film = sensor.film()
    scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
    offset = -mi.ScalarVector2f(film.crop_offset()) * scale
    ray, weight = sensor.sample_ray_differential(
        sensor.shutter_open() if time is None else time, 0.0, dr.fma(pos, scale, offset),
        lens if lens is not None else mi.Point2f(0.5))
    n = dr.width(pos)
    ray = widen(ray, n)
    weight = mi.Color3f(weight)
    if dr.width(weight) != n:
        weight = dr.gather(mi.Color3f, weight, dr.zeros(mi.UInt32, n))
    return ray, weight


class FrameJob:
    """What a pattern needs to render a frame: tracing, the film, progress and pass bookkeeping."""

    def __init__(self, trace: TraceFn, film: Film, sensor: mi.Sensor, seed: int, budget_mb: float,
                 progress: Progress | None, stats: FrameStats, strata: TimeStrata | None = None):
        self._trace, self.film, self.sensor, self.seed, self.budget_mb = trace, film, sensor, seed, budget_mb
        self._progress = progress
        self.strata = strata
        self.stop_requested = False
        self.stats = stats
        self._start_mb = resident_mb()

    def trace(self, pos: mi.Point2f, ids: mi.UInt32, lens: mi.Point2f | None, progress=None,
              time: mi.Float | None = None):
        """Camera samples at film positions ``pos``, lens positions ``lens`` and times ``time`` (None:
        the lens centre, the shutter's opening; ids key their random numbers); returns the weighted
        radiance and the :class:`~.wavefront.TraceResult` (depth from the camera).

        In a moving scene ``time`` is each sample's fraction of the shutter interval, and each time
        stratum's samples are traced against its scene state."""
        if time is None or self.strata is None:
            return self._trace_at(pos, ids, lens, progress, time)
        strata = self.strata
        n = dr.width(pos)
        which = strata_of(time, strata.count)
        ray_time = dr.fma(time, self.sensor.shutter_open_time(), self.sensor.shutter_open())
        dr.eval(which, ray_time, pos, ids, lens)  # once, not once per stratum
        batches, lanes = [], []
        for k in range(strata.count):
            sel = dr.compress(which == dr.opaque(mi.UInt32, k))  # opaque: one kernel for every stratum
            if dr.width(sel) == 0:
                continue
            strata.enter(k)
            on_depth = None if progress is None else (lambda f, k=k: progress((k + f) / strata.count))
            L_k, r_k = self._trace_at(dr.gather(mi.Point2f, pos, sel), dr.gather(mi.UInt32, ids, sel),
                                      None if lens is None else dr.gather(mi.Point2f, lens, sel), on_depth,
                                      dr.gather(mi.Float, ray_time, sel))
            # Evaluated before the scene moves on: a lazy ray query would meet the next state.
            dr.eval(L_k, [v for _, v in _fields(r_k)])
            batches.append((L_k, r_k))
            lanes.append(sel)
        # Each sample's values gathered from its stratum's batch (the batches side by side), rather than
        # scattered into the frame's arrays stratum by stratum: in forward mode the tangents would then be
        # scatter targets inside the AD traversal, which Dr.Jit 1.5 left dirty for a later kernel of that
        # traversal (the film's splat) to read: "jit_assemble(): dirty variable ... encountered", an abort.
        where = dr.empty(mi.UInt32, n)
        dr.scatter(where, dr.arange(mi.UInt32, n), dr.concat(lanes))  # a sample's place among the batches
        first = batches[0][1]
        L = _joined([L_k for L_k, _ in batches], where)
        result = dataclasses.replace(first, **{f: _joined([getattr(r, f) for _, r in batches], where)
                                               for f, _ in _fields(first)})
        return L, result

    def _trace_at(self, pos, ids, lens, progress, time):
        """One batch of camera samples traced against the scene as it is now."""
        rays, weight = camera_rays(self.sensor, pos, lens, time)
        result = self._trace(rays, ids, progress)
        self.film.depth_from_eye(result, rays)
        return result.L * weight, result

    @property
    def moving(self) -> bool:
        """Whether samples need a time (the scene moves during the shutter)."""
        return self.strata is not None

    def report(self, fraction: float) -> None:
        """Tell the progress callback how far the frame is; remember a request to stop."""
        if self._progress is not None and self._progress(min(1.0, fraction)):
            self.stop_requested = True

    def end_pass(self, i: int, count: int, lanes: int) -> None:
        """After pass ``i`` of ``count`` (``lanes`` samples): free memory if needed, report, maybe stop."""
        resident = resident_mb()
        if count > 1 and (resident is None or self._start_mb is None or resident > self._start_mb + self.budget_mb):
            # The tree's arrays differ in size from pass to pass and Dr.Jit's allocator keeps
            # every size it has seen: give them back once they exceed the budget (not after every
            # pass: fresh pages cost a third of a pass's time).
            dr.flush_malloc_cache()
        self.stats.passes += 1
        self.stats.samples += lanes
        self.stats.primary = self.stats.samples
        self.report((i + 1) / count)
        if self.stop_requested and i + 1 < count:
            raise RenderCancelled(i + 1, count)


def _joined(parts: list, where: mi.UInt32):
    """The arrays ``parts`` (one type, flat or nested) side by side, gathered at ``where``."""
    if dr.depth_v(parts[0]) > 1:
        return type(parts[0])(*(_joined([p[i] for p in parts], where) for i in range(len(parts[0]))))
    return dr.gather(type(parts[0]), dr.concat(parts) if len(parts) > 1 else parts[0], where)


def _fields(result) -> list:
    """The (name, array) pairs of a trace result that hold arrays."""
    pairs = ((f.name, getattr(result, f.name)) for f in dataclasses.fields(result))
    return [(name, v) for name, v in pairs if v is not None]


def render_frame(trace: TraceFn, pattern: Pattern, aovs, sensor: mi.Sensor, seed: int, spp: int,
                 budget_mb: float, progress: Progress | None = None, develop: bool = True,
                 stats: FrameStats | None = None, strata: TimeStrata | None = None):
    """Render ``sensor``'s film with ``pattern`` (in time ``strata`` when the scene moves); what it
    cost goes into ``stats`` as it happens (so a cancelled render's stats say how far it got). The
    scene is put back as it was loaded afterwards, cancelled or not."""
    film = Film(sensor, aovs)
    job = FrameJob(trace, film, sensor, seed, budget_mb, progress, stats if stats is not None else FrameStats(),
                   strata)
    try:
        pattern.render(job, spp)
    finally:
        if strata is not None:
            job.stats.time_states = strata.updates
            strata.restore()
    job.stats.rays = film.total_rays()
    return film.develop(develop)
