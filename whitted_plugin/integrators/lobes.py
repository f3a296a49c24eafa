"""The delta lobes of a hit, each with its exact weight: what spawns the ray tree's children.

Whitted's tree follows every perfect mirror and refraction lobe of a surface with its weight. A
Mitsuba BSDF reports its lobes as *components* (``component_count()``, ``flags(k)``); composites
(``blendbsdf``, ``twosided``, ``bumpmap``, ``normalmap``) list their children's components in
order. Sampling with a context restricted to one component returns that lobe alone with its exact
weight for plain BSDFs and for ``blendbsdf`` (which scales by its blend weight), ``twosided``,
``bumpmap`` and ``normalmap`` (which pass the component on). A context restricted by lobe *type*
does not: ``blendbsdf`` then picks one child by ``sample1`` and returns its full weight.

``mask`` is the exception. With a context that does not enable its null lobe, Mitsuba 3.9's mask
forces its opacity to 0 and returns the straight-through direction with weight 1 (measured: an
opaque mask over a conductor rendered see-through). So a BSDF whose tree holds a mask around a
delta lobe is expanded here, in Python, once per scene: masks weight their child's lobes by the
opacity, blends by their weight; the null lobe's weight is
``eval_null_transmission``, which every composite computes exactly. A ``bumpmap`` or ``normalmap``
above such a mask is expanded without its perturbed frame, and named in one warning.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import drjit as dr
import mitsuba as mi

from . import direct_calls
from .shape_ids import registry_id

log = logging.getLogger("whitted_plugin")

DELTA = int(mi.BSDFFlags.DeltaReflection) | int(mi.BSDFFlags.DeltaTransmission)
TRANSMISSION = int(mi.BSDFFlags.DeltaTransmission)
# The per-BSDF table (:class:`Surfaces`): a BSDF's flags, and this bit where it answers the seed's
# classic model (``has_attribute("exponent")``); BSDFFlags use the bits below it.
SEED = 1 << 31


def has_any(flags, bits: int):
    """Whether ``flags`` (a Python int or a ``UInt32`` per lane) has any of ``bits``. (``mi.has_flag``
    takes one named flag, and ``BSDFFlags.Delta`` includes the null lobe.)"""
    if isinstance(flags, int) or not hasattr(flags, "__len__"):
        return (int(flags) & bits) != 0
    return (mi.UInt32(flags) & bits) != 0


class _Children(mi.TraversalCallback):
    """The objects a Mitsuba object hands to ``traverse`` (its nested BSDFs and textures), by name."""

    def __init__(self):
        mi.TraversalCallback.__init__(self)
        self.items: dict = {}

    def put(self, name, value, flags, cpptype=None):
        if isinstance(value, mi.Object):
            self.items[name] = value


def children(obj: mi.Object) -> dict:
    cb = _Children()
    obj.traverse(cb)
    return cb.items


def _has_delta(bsdf: mi.BSDF) -> bool:
    return any(has_any(bsdf.flags(k), DELTA) for k in range(bsdf.component_count()))


@dataclass
class Node:
    """A BSDF tree node to expand: a ``mask`` or ``blend`` composite, a ``passthrough`` (bump or normal
    map), or a ``leaf`` whose own component-restricted sampling is exact. (``twosided`` cannot hold a
    mask: Mitsuba refuses transmission, the null lobe included, inside it.)"""

    kind: str
    bsdf: mi.BSDF
    weight: mi.Texture | None = None  # mask: opacity; blend: weight of the second child
    nested: list = field(default_factory=list)


def _contains_mask(bsdf: mi.BSDF) -> bool:
    if bsdf.class_name() == "MaskBSDF":
        return _has_delta(children(bsdf)["nested_bsdf"])
    return any(_contains_mask(c) for c in children(bsdf).values() if isinstance(c, mi.BSDF))


def build_tree(bsdf: mi.BSDF, notes: list) -> Node:
    """The expansion tree of ``bsdf`` (only composites above a mask need nodes of their own)."""
    if not _contains_mask(bsdf):
        return Node("leaf", bsdf)
    name = bsdf.class_name()
    kids = children(bsdf)
    if name == "MaskBSDF":
        return Node("mask", bsdf, kids["opacity"], [build_tree(kids["nested_bsdf"], notes)])
    if name == "BlendBSDF":
        return Node("blend", bsdf, kids["weight"],
                    [build_tree(kids["bsdf_0"], notes), build_tree(kids["bsdf_1"], notes)])
    nested = [c for c in kids.values() if isinstance(c, mi.BSDF)]
    notes.append(f"{name} around a mask: its delta lobes are followed without its perturbed shading frame")
    return Node("passthrough", bsdf, None, [build_tree(nested[0], notes)])


@dataclass
class Lobe:
    """One delta lobe at a set of hits: weight, world direction and where it exists."""

    weight: mi.Color3f
    wo: mi.Vector3f
    valid: mi.Bool


def _sample_component(bsdf, k: int, si, mode, types, active) -> Lobe:
    ctx = mi.BSDFContext(mode, types, k)
    bs, w = bsdf.sample(ctx, si, 0.5, mi.Point2f(0.5), active)
    valid = active & (bs.pdf > 0) & has_any(bs.sampled_type, types)
    return Lobe(mi.Color3f(w), si.to_world(bs.wo), valid)


def _own_samples(bsdf: mi.BSDF, ks: tuple, si, mode, types: int, active) -> list:
    """One BSDF's samples of the components ``ks`` (as :func:`_sample_component` takes them, before
    the world frame): those that are not one of its lobes of ``types`` are zero (an invalid lobe)."""
    out = []
    for k in ks:
        if k < bsdf.component_count() and has_any(bsdf.flags(k), types):
            bs, w = bsdf.sample(mi.BSDFContext(mode, types, k), si, 0.5, mi.Point2f(0.5), active)
            out.append((bs.wo, bs.pdf, mi.UInt32(bs.sampled_type), mi.Color3f(w)))
        else:
            out.append((dr.zeros(mi.Vector3f), dr.zeros(mi.Float), dr.zeros(mi.UInt32), dr.zeros(mi.Color3f)))
    return out


def _sample_components(bsdf, bsdfs: list, ks: tuple, si, mode, types: int, active) -> list[Lobe]:
    """:func:`_sample_component` for each of ``ks``, the same lobes, from one dispatch over the BSDFs
    (each samples only its own delta components) instead of one virtual call per component."""
    samples = direct_calls.dispatch(bsdf, bsdfs, _own_samples, ks, si, mode, types, active)
    return [Lobe(w, si.to_world(wo), active & (pdf > 0) & has_any(sampled, types)) for wo, pdf, sampled, w in samples]


def _expand(node: Node, si, mode, types, active) -> list[Lobe]:
    if node.kind == "leaf":
        return [_sample_component(node.bsdf, k, si, mode, types, active)
                for k in range(node.bsdf.component_count()) if has_any(node.bsdf.flags(k), types)]
    if node.kind == "mask":
        opacity = node.weight.eval_1(si, active)
        lobes = _expand(node.nested[0], si, mode, types, active)
        return [Lobe(lobe.weight * opacity, lobe.wo, lobe.valid) for lobe in lobes]
    if node.kind == "blend":
        w = dr.clip(node.weight.eval_1(si, active), 0.0, 1.0)
        first = [Lobe(lobe.weight * (1.0 - w), lobe.wo, lobe.valid)
                 for lobe in _expand(node.nested[0], si, mode, types, active)]
        return first + [Lobe(lobe.weight * w, lobe.wo, lobe.valid)
                        for lobe in _expand(node.nested[1], si, mode, types, active)]
    return _expand(node.nested[0], si, mode, types, active)


@dataclass
class Surfaces:
    """What each of a scene's BSDFs answers per instance, looked up at a hit by the BSDF pointer's
    registry id instead of a virtual call (:attr:`SceneLobes.tables`).

    ``flags``: the BSDF's flags, with :data:`SEED` where it has the classic model's attributes
    (``has_attribute("exponent")``); ``seed``: whether all (True), none (False) or some (None) of
    the scene's BSDFs have it. (A parameter update that changes a BSDF's lobes changes the scene's
    :func:`surface_key`, and the tables are built anew.)"""

    flags: mi.UInt32
    seed: bool | None
    few: list | None = None  # (BSDF, its flags entry) where the scene has at most direct_calls.MAX_DIRECT

    def at(self, bsdf: mi.BSDFPtr, active) -> mi.UInt32:
        """The flags entry of each lane's BSDF (0 where ``active`` is false or there is none): with few
        BSDFs chosen among their constants by the pointer (no gather: the classic tree kernel 0.96-0.98x
        at 1024^2 4 spp), else gathered by its registry id."""
        if self.few is not None:
            out = mi.UInt32(0)
            for obj, value in self.few:
                out = dr.select(active & (bsdf == mi.BSDFPtr(obj)), value, out)
            return out
        rid = dr.reinterpret_array(mi.UInt32, bsdf)
        return dr.gather(mi.UInt32, self.flags, rid, active & (rid < dr.width(self.flags)))


def surface_key(shapes: list) -> tuple:
    """What :func:`scene_lobes` depends on: the shapes, their BSDFs and the BSDFs' flags (a parameter
    update can add or remove a lobe, e.g. a reflectivity set from 0: a cached answer would then miss
    the mirror rays)."""
    bsdfs = {id(b): b for b in (s.bsdf() for s in shapes)}
    return (tuple(id(s) for s in shapes), tuple(bsdfs),
            tuple((int(b.flags()), tuple(int(b.flags(k)) for k in range(b.component_count()))) for b in bsdfs.values()))


def build_surfaces(bsdfs: list) -> Surfaces | None:
    """The per-BSDF table of ``bsdfs`` (None for a scene without BSDFs)."""
    if not bsdfs:
        return None
    ids = [registry_id(b) for b in bsdfs]
    flags = [0] * (max(ids) + 1)
    seeds = []
    for rid, bsdf in zip(ids, bsdfs, strict=True):
        seed = bool(dr.all(mi.Bool(bsdf.has_attribute("exponent", mi.Bool(True)))))
        seeds.append(seed)
        flags[rid] = int(bsdf.flags()) | (SEED if seed else 0)
    seed = True if all(seeds) else False if not any(seeds) else None
    few = None
    if len(bsdfs) <= direct_calls.MAX_DIRECT:
        few = [(b, flags[rid]) for rid, b in zip(ids, bsdfs, strict=True)]
    return Surfaces(mi.UInt32(flags), seed, few)


@dataclass
class SceneLobes:
    """What the ray tree needs to know about a scene's surfaces, found once per scene.

    ``components``: the component indices that are a delta lobe in some plain BSDF; ``expanded``:
    (BSDF, tree) for the BSDFs expanded here; ``null``: whether any surface has a null lobe;
    ``bsdfs`` holds every BSDF looked at (so that their
    identities key a cache safely); ``notes``: what is approximated, by name.
    """

    components: tuple
    expanded: list
    null: bool
    bsdfs: list
    notes: list
    key: tuple = ()
    shapes: list = field(default_factory=list)  # held by whoever caches this under ``key``
    visibility: Any = None  # the scene's per-ray visibility flags (a .visibility.Visibility), None: none
    tables: Surfaces | None = None  # per-BSDF answers (None: a scene without BSDFs; ask them)
    emitting: bool = True  # whether some shape of the scene emits (False: only the environment can be seen)
    tracer: Any = None  # the scene's rays intersected without Embree (a .small_scene.SmallScene), None: by the scene

    def intersector(self, scene: mi.Scene):
        """What answers the tree's ray queries (``ray_intersect``, ``ray_intersect_preliminary``,
        ``ray_test``): the small-scene tracer where the scene has one, else the scene itself."""
        return scene if self.tracer is None else self.tracer

    def lobes(self, si, bsdf, mode, types, active) -> list[Lobe]:
        """The delta lobes (of ``types``) of each hit, one per child slot (invalid where a hit has fewer).

        With the per-BSDF table (:attr:`tables`) the flags come from it and the plain BSDFs' components
        from one dispatch, each BSDF sampling only its own (elsewhere the sample is invalid either way)."""
        tables = self.tables
        if tables is None:
            active = active & has_any(bsdf.flags(), types)
        else:
            active = active & has_any(tables.at(bsdf, active), types)
        plain = active
        per_bsdf = []
        for obj, tree in self.expanded:
            mine = active & (bsdf == mi.BSDFPtr(obj))
            plain = plain & ~mine
            per_bsdf.append(_expand(tree, si, mode, types, mine))
        if tables is None:
            out = [_sample_component(bsdf, k, si, mode, types, plain) for k in self.components]
        else:
            out = _sample_components(bsdf, self.bsdfs, self.components, si, mode, types, plain)
        for expansion in per_bsdf:
            for k, lobe in enumerate(expansion):
                if k == len(out):
                    out.append(Lobe(dr.zeros(mi.Color3f), dr.zeros(mi.Vector3f), mi.Bool(False)))
                o = out[k]
                out[k] = Lobe(dr.select(lobe.valid, lobe.weight, o.weight), dr.select(lobe.valid, lobe.wo, o.wo),
                              o.valid | lobe.valid)
        return out


def _instanced_shapes(scene: mi.Scene) -> list:
    """The shapes inside the scene's shape groups, which ``scene.shapes()`` hides behind their
    instances: found as the owners of the scene's traversable parameters (every shape has a
    ``to_world`` or vertex positions)."""
    params = mi.traverse(scene)
    found = {}
    for _value, _type, node, _flags in params.properties.values():
        if isinstance(node, mi.Shape) and node.class_name() not in ("Instance", "ShapeGroup"):
            found.setdefault(id(node), node)
    return list(found.values())


def scene_lobes(scene: mi.Scene) -> SceneLobes:
    """Which delta components and composites the scene's surfaces have (see :class:`SceneLobes`)."""
    bsdfs, seen = [], set()
    shapes = list(scene.shapes())
    if any(shape.class_name() == "Instance" for shape in shapes):
        shapes += _instanced_shapes(scene)
    for shape in shapes:
        if shape.class_name() == "Instance":
            continue
        bsdf = shape.bsdf()
        if bsdf is not None and id(bsdf) not in seen:
            seen.add(id(bsdf))
            bsdfs.append(bsdf)
    components, expanded, notes = set(), [], []
    null = False
    for bsdf in bsdfs:
        null |= mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
        if _contains_mask(bsdf):
            tree = build_tree(bsdf, notes)
            expanded.append((bsdf, tree))
            continue
        components |= {k for k in range(bsdf.component_count()) if has_any(bsdf.flags(k), DELTA)}
    return SceneLobes(tuple(sorted(components)), expanded, null, bsdfs, list(dict.fromkeys(notes)),
                      tables=build_surfaces(bsdfs), emitting=any(shape.emitter() is not None for shape in shapes))
