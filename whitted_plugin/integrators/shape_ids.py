"""Per-shape tables indexed by Dr.Jit's registry id: what a shape pointer holds in a JIT variant.

The shape-index AOV (:mod:`.wavefront`) and the visibility flags (:mod:`.visibility`) both keep a
value per shape in an array indexed by that id, and read it at a hit (the instance's id for a
shape inside a shape group).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi


def registry_id(obj: mi.Shape | mi.BSDF) -> int:
    """The registry id of a shape (its index in the per-shape tables) or of a BSDF (in the per-BSDF
    table, :class:`.lobes.Surfaces`)."""
    ptr = mi.BSDFPtr if isinstance(obj, mi.BSDF) else mi.ShapePtr
    return int(dr.reinterpret_array(mi.UInt32, ptr(obj)).numpy()[0])


def lookup(table, shape, instance, active):
    """``table``'s entry for the shape hit (``shape``/``instance`` of an interaction; the instance's
    entry where there is one), 0 where ``active`` is false or the id lies beyond the table."""
    inst = dr.reinterpret_array(mi.UInt32, instance)
    rid = dr.select(inst > 0, inst, dr.reinterpret_array(mi.UInt32, shape))
    return dr.gather(type(table), table, rid, active & (rid < dr.width(table)))
