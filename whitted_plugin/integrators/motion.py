"""Motion blur: the scene's moving shapes, and the time strata a frame is traced in.

Mitsuba 3.9 has no animated transforms, so a frame whose scene moves is traced in ``time_samples``
strata of the shutter interval. Every camera sample has a time ``u`` in [0, 1) of the shutter (a
dimension of the sampling pattern, like the lens position), and falls in stratum ``floor(u K)``.
The scene is put, in turn, in the state of each stratum's midpoint ``(k + 1/2) / K`` (shape
``to_world``, mesh ``vertex_positions`` and ``vertex_normals``, set through ``mi.traverse``, which
rebuilds the acceleration structure), and that stratum's samples are traced against it. The image
is therefore an unbiased estimate of the mean of the ``K`` static images at the midpoint times;
afterwards the scene is put back as it was loaded.

A :class:`Motion` is plain data: one :class:`Track` per moving parameter, its values at knot times
of the shutter (``u`` in [0, 1]), linear in between. The USD reader makes one from the stage
(:mod:`whitted_plugin.usd.motion`); :func:`attach` gives it to a loaded scene's ``whitted``
integrator.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .foreign_memory import owned


@dataclass
class Track:
    """One moving scene parameter: ``key`` as ``mi.traverse(scene)`` names it (``ball.to_world``: a
    4 x 4 matrix; ``box.vertex_positions`` / ``box.vertex_normals``: (v, 3) arrays), its ``values``
    at the increasing knot ``times`` (fractions of the shutter interval, in [0, 1])."""

    key: str
    times: np.ndarray  # (m,)
    values: np.ndarray  # (m, ...)

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=np.float64)
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.times.ndim != 1 or len(self.times) < 1 or len(self.values) != len(self.times):
            raise ValueError(f"motion track '{self.key}': {len(self.values)} values for {len(self.times)} times")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError(f"motion track '{self.key}': times must increase")

    def at(self, u: float) -> np.ndarray:
        """The value at shutter fraction ``u`` (linear between knots, held beyond them)."""
        t = self.times
        if len(t) == 1 or u <= t[0]:
            return self.values[0]
        if u >= t[-1]:
            return self.values[-1]
        i = int(np.searchsorted(t, u, side="right")) - 1
        w = (u - t[i]) / (t[i + 1] - t[i])
        return (1.0 - w) * self.values[i] + w * self.values[i + 1]


@dataclass
class Motion:
    """What moves during the shutter: a :class:`Track` per moving parameter."""

    tracks: list[Track]

    def __bool__(self) -> bool:
        return bool(self.tracks)


def attach(scene: mi.Scene, motion) -> None:
    """Give ``motion`` to ``scene``'s integrator (a ``whitted`` one; others render the scene as
    loaded). ``motion``: a :class:`Motion`, anything with ``tracks`` of ``key``, ``times`` and
    ``values`` (the USD reader's ``MotionSpec``), or None (nothing moves)."""
    if motion is not None and not isinstance(motion, Motion):
        motion = Motion([Track(t.key, t.times, t.values) for t in motion.tracks])
    integrator = scene.integrator()
    if integrator is not None and hasattr(integrator, "motion"):
        integrator.motion = motion if motion else None


def stratum_times(count: int) -> np.ndarray:
    """The shutter fractions of the ``count`` strata's scene states: their midpoints."""
    return (np.arange(count) + 0.5) / count


class TimeStrata:
    """A scene stepped through the states of ``count`` time strata (see the module docstring)."""

    def __init__(self, scene: mi.Scene, motion: Motion, count: int):
        self.params = mi.traverse(scene)
        keys = set(self.params.keys())
        missing = [t.key for t in motion.tracks if t.key not in keys]
        if missing:
            raise ValueError(f"whitted: motion names scene parameters that do not exist: {', '.join(missing)}")
        self.tracks, self.count = motion.tracks, count
        self.times = stratum_times(count)
        self.rest = {t.key: type(self.params[t.key])(self.params[t.key]) for t in self.tracks}
        self.current: int | None = None
        self.updates = 0  # scene states entered (each rebuilds the acceleration structure)

    def enter(self, k: int) -> None:
        """Put the scene in the state of stratum ``k``."""
        if self.current == k:
            return
        u = float(self.times[k])
        for t in self.tracks:
            self.params[t.key] = _as_param(self.params[t.key], t.at(u))
        self.params.update()
        self.current = k
        self.updates += 1

    def restore(self) -> None:
        """Put the scene back as it was loaded."""
        if self.current is None:
            return
        for key, value in self.rest.items():
            self.params[key] = value
        self.params.update()
        self.current = None


def _as_param(current, value: np.ndarray):
    """``value`` as the type of the scene parameter it replaces (an array in memory Dr.Jit owns:
    :func:`.foreign_memory.owned`)."""
    if "Transform" in type(current).__name__:
        return type(current)(value.reshape(4, 4).tolist())
    return owned(type(current)(np.ascontiguousarray(value, dtype=np.float32).ravel()))


def strata_of(time: mi.Float, count: int) -> mi.UInt32:
    """The stratum of each sample time in [0, 1)."""
    return dr.minimum(mi.UInt32(time * count), count - 1)
