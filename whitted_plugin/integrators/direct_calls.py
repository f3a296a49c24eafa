"""Calls over a scene's few BSDFs made as masked direct calls instead of one virtual call.

On the LLVM backend a ``dr.dispatch`` over a pointer array loops, per packet of lanes, over the
distinct targets present, and calls each indirectly, its arguments and results passed through
memory. Whitted's scenes have two or three BSDFs; calling each of them directly on its own lanes
(its code inlined into the kernel, masked) and keeping each lane's own result costs less: on the
classic scene (three BSDFs) the tree kernel took 0.89x as long with the seed colours' and the delta
lobes' dispatches made so (512^2, medians of 15 frames, three interleaved pairs of processes: 45.0
against 39.4-42.8 ms). Every lane runs every callee's code, so the gain turns into a loss as BSDFs
are added: the Cornell box's six BSDFs took 1.1-1.4x as long; above :data:`MAX_DIRECT` BSDFs the
virtual call stays.
"""

from __future__ import annotations

import contextlib

import drjit as dr
import mitsuba as mi

MAX_DIRECT = 3  # at most this many BSDFs in the scene: masked direct calls
_allowed = 0  # how many allowed() blocks are open


@contextlib.contextmanager
def allowed():
    """Where direct calls are made: inside this block (the integrator's ``render()`` and the
    derivatives' primal sweep, which trace no derivatives). Under AD each direct call adds every
    callee's graph over all lanes: the classic scene's backward took 2-3x as long, so the reverse and
    forward-mode steps keep the virtual calls. Either way the values are the same; the choice keys the
    recorded steps (:func:`enabled`). (A process-wide count: a block open in another thread only
    changes which of the two equal forms a step takes.)"""
    global _allowed
    _allowed += 1
    try:
        yield
    finally:
        _allowed -= 1


def enabled() -> bool:
    """Whether :func:`dispatch` makes direct calls here (inside :func:`allowed`)."""
    return _allowed > 0


def _select(mask, a, b):
    if isinstance(a, (tuple, list)):
        return type(a)(_select(mask, x, y) for x, y in zip(a, b, strict=True))
    return dr.select(mask, a, b)


def _zeros(a):
    if isinstance(a, (tuple, list)):
        return type(a)(_zeros(x) for x in a)
    return dr.zeros(type(a), dr.width(a))


def _direct(bsdfs: list) -> bool:
    return bool(_allowed and bsdfs and len(bsdfs) <= MAX_DIRECT)


def _masked(bsdf: mi.BSDFPtr, bsdfs: list, fn, rest, active):
    out = None
    for obj in bsdfs:
        mine = active & (bsdf == mi.BSDFPtr(obj))
        result = fn(obj, *rest, mine)
        out = _select(mine, result, _zeros(result) if out is None else out)
    return out


def dispatch(bsdf: mi.BSDFPtr, bsdfs: list, fn, *args):
    """``dr.dispatch(dr.select(active, bsdf, null), fn, *args)``, ``active`` being the last of
    ``args``: ``fn(b, *args)`` for each BSDF ``b`` on its lanes, zeros on the inactive ones.
    ``bsdfs`` must hold every BSDF that ``bsdf`` points to (the scene's: :class:`.lobes.SceneLobes`);
    outside :func:`allowed`, or with more than :data:`MAX_DIRECT` of them, this is ``dr.dispatch``."""
    *rest, active = args
    if not _direct(bsdfs):
        return dr.dispatch(dr.select(active, bsdf, dr.zeros(mi.BSDFPtr)), fn, *args)
    return _masked(bsdf, bsdfs, fn, rest, active)


def bsdf_eval(bsdf: mi.BSDFPtr, bsdfs: list, ctx: mi.BSDFContext, si: mi.SurfaceInteraction3f, wo: mi.Vector3f,
              active: mi.Bool) -> mi.Color3f:
    """``bsdf.eval(ctx, si, wo, active)``, as direct calls where :func:`dispatch` makes them (else
    Mitsuba's own virtual call on the pointers, which skips registry entries of released BSDFs: a
    Python ``dr.dispatch`` is handed None for them)."""
    if not _direct(bsdfs):
        return bsdf.eval(ctx, si, wo, active)
    return _masked(bsdf, bsdfs, lambda b, *a: b.eval(*a), (ctx, si, wo), active)


def diffuse_reflectance(bsdf: mi.BSDFPtr, bsdfs: list, si: mi.SurfaceInteraction3f, active: mi.Bool) -> mi.Color3f:
    """``bsdf.eval_diffuse_reflectance(si, active)``, as :func:`bsdf_eval` calls it."""
    if not _direct(bsdfs):
        return bsdf.eval_diffuse_reflectance(si, active)
    return _masked(bsdf, bsdfs, lambda b, *a: b.eval_diffuse_reflectance(*a), (si,), active)
