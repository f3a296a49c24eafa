"""Glossy and translucent rays: the rough lobes of the first ``glossy_depth`` hits spawn rays.

Whitted's tree follows only the delta lobes; a rough lobe (``roughconductor``, ``roughdielectric``,
``roughplastic``'s specular) is then lit by shadow rays alone, so rough metal reflects nothing of
the scene. Here each hit of the first ``glossy_depth`` depths also spawns ``glossy_samples``
children, importance-sampled by the BSDF restricted to its glossy components
(``mi.BSDFFlags.Glossy``; diffuse lobes stay shadow-ray only), each in one stratum of the BSDF's 2D
sample and weighted ``f cos / (pdf n_b)``.

Light reaching a glossy lobe straight from an emitter is then estimated twice, by the shadow
rays and by the glossy rays that hit the emitter; the two are combined by multiple importance
sampling (Veach's power heuristic, counting the samples of each strategy: ``n_l`` strata per area
light, ``n_b`` glossy rays). A glossy child carries its parent's BSDF pdf and position in the
queue, so that the emission it finds is weighted ``w_b = (n_b p_b)^2 / ((n_b p_b)^2 + (n_l p_l)^2)``,
and the shadow rays weight the glossy part of the BSDF by ``w_l = 1 - w_b`` at the same direction
(delta lights: ``w_l = 1``; a delta child carries pdf 0: its emission keeps weight 1).

In ``classic`` shading the shadow rays keep the seed's model for the whole BSDF (the highlight is
the seed's), and the glossy rays gather only the light the scene reflects (their emission weight
is 0, the environment's 1, as it is not sampled by shadow rays): the two never estimate the same light.

Only BSDFs whose every glossy node restricts its sampling and evaluation to the lobe types of the
context spawn glossy rays (:data:`HONOURS_TYPES`, and ``whitted_bsdf`` with ``glossy_reflection``:
its sampling, evaluation and pdf follow the context too, see tests/core/test_glossy.py). Mitsuba
3.9's ``principled`` ignores the context (measured: a ``Glossy``-only context still samples and
evaluates its diffuse lobe): at the top of a shape's BSDF its glossy part is the whole less its
diffuse part (:mod:`.principled`), inside a composite it spawns none. A ``mask`` forces its opacity
to 0 without its null lobe, and by default the seed's Phong highlight of ``whitted_bsdf`` is a
highlight of the lights (Whitted's model), not a reflection: those stay lit by shadow rays only.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from ..sampling.random import DECORRELATED_ROUNDS, hash_2d
from . import principled
from .lobes import children

GLOSSY = int(mi.BSDFFlags.Glossy)
# Index bits of the glossy samples' random numbers, above any light-table entry (see random.hash_2d).
GLOSSY_KEY = 1 << 22
LOBE_KEY = 1 << 21
# Plugins whose sampling and evaluation follow the context's lobe types (measured in tests/core/test_glossy.py).
HONOURS_TYPES = {"RoughConductor", "RoughDielectric", "RoughPlastic", "TwoSidedBRDF", "BlendBSDF", "BumpMap",
                 "NormalMap"}
# Physical-shading default of glossy_depth = -1 (automatic; classic: 0). Measured in docs/glossy.md.
AUTO_DEPTH = 2


def _nested(bsdf: mi.BSDF) -> list:
    return [c for c in children(bsdf).values() if isinstance(c, mi.BSDF)]


def has_glossy(bsdf: mi.BSDF) -> bool:
    """Whether any component of ``bsdf`` is a glossy lobe."""
    return any(int(bsdf.flags(k)) & GLOSSY for k in range(bsdf.component_count()))


def _honours(node: mi.BSDF) -> bool:
    """Whether ``node`` itself samples and evaluates only the context's lobe types and is meant to
    spawn glossy rays (one of :data:`HONOURS_TYPES`, or a ``whitted_bsdf`` with ``glossy_reflection``)."""
    return node.class_name() in HONOURS_TYPES or bool(getattr(node, "glossy_reflection", False))


def spawns_glossy(bsdf: mi.BSDF) -> bool:
    """Whether ``bsdf`` has glossy lobes that can be sampled and evaluated on their own: every node
    of its tree that has glossy lobes is one of :data:`HONOURS_TYPES` (or a ``whitted_bsdf`` with
    ``glossy_reflection``)."""
    if not has_glossy(bsdf):
        return False
    # principled: its glossy part as the whole less its diffuse part (.principled), at the top only
    return principled.is_principled(bsdf) or _samples_alone(bsdf)


def _samples_alone(node: mi.BSDF) -> bool:
    """Whether every node of ``node``'s tree that has glossy lobes follows the context's lobe types."""
    if not has_glossy(node):
        return True
    return _honours(node) and all(_samples_alone(c) for c in _nested(node))


def resolve_depth(glossy_depth: int, shading: str) -> int:
    """``glossy_depth`` with -1 (automatic) resolved: :data:`AUTO_DEPTH` in physical shading, 0 in classic."""
    if glossy_depth == -1:
        return AUTO_DEPTH if shading == "physical" else 0
    return glossy_depth


class Glossy:
    """The glossy rays of a frame: which hits spawn them, their directions and their MIS weights."""

    def __init__(self, depth: int, samples: int, max_depth: int, classic: bool, min_weight: float = 0.0):
        self.depth = depth
        self.side = max(1, math.ceil(math.sqrt(samples)))
        self.count = self.side * self.side  # n_b, rounded up to a square as the area-light strata are
        self.max_depth = max_depth
        self.classic = classic
        self.min_weight = min_weight
        self._table = None  # (BSDF identities, the BSDFs, registry id -> spawns, principled): see _allowed

    @property
    def fanout(self) -> int:
        """Most glossy descendants one ray can have at a depth: ``n_b`` per glossy depth."""
        return self.count ** max(0, min(self.depth, self.max_depth - 1))

    def at(self, depth: int) -> bool:
        """Whether hits at tree depth ``depth`` (0: the eye ray's) spawn glossy rays (never the last)."""
        return depth < self.depth and depth + 1 < self.max_depth

    def receives(self, depth: int) -> bool:
        """Whether rays at tree depth ``depth`` may carry a glossy pdf (their emission is MIS-weighted):
        glossy children, and the pass-through rays of cut-outs below them, at any depth."""
        return depth >= 1

    def _allowed(self, bsdfs: list) -> mi.Bool:
        """Per registry id of a BSDF, whether it spawns glossy rays; rebuilt when the BSDFs change."""
        key = tuple(id(b) for b in bsdfs)
        if self._table is None or self._table[0] != key:
            ids = np.array([dr.reinterpret_array(mi.UInt32, mi.BSDFPtr(b)).numpy()[0] for b in bsdfs], np.uint32)
            table = np.zeros(int(ids.max(initial=0)) + 1, bool)
            table[ids] = [spawns_glossy(b) for b in bsdfs]
            tops = [(int(i), b) for i, b in zip(ids, bsdfs, strict=True) if principled.is_principled(b)]
            self._table = (key, list(bsdfs), mi.Bool(table), tops)
        return self._table[2]

    def glossy_value(self, bsdf, f, si, wo, active):
        """The glossy part of the BSDF value ``f`` at ``wo``: ``f`` itself (the value under a glossy-only
        context), less the diffuse part where the lane's BSDF is a ``principled`` (:mod:`.principled`)."""
        tops = self._table[3] if self._table is not None else []
        if not tops:
            return f
        return principled.glossy_value(tops, dr.reinterpret_array(mi.UInt32, bsdf), f, si, wo, active)

    def spawning(self, bsdfs: list, bsdf: mi.BSDFPtr, hit: mi.Bool, beta: mi.Color3f) -> mi.Bool:
        """The hits (of a depth where :meth:`at` holds) that spawn glossy rays; ``bsdfs``: the scene's."""
        table = self._allowed(bsdfs)
        rid = dr.reinterpret_array(mi.UInt32, bsdf)
        active = hit & ((mi.UInt32(bsdf.flags()) & GLOSSY) != 0) & (dr.max(beta) > self.min_weight)
        return active & dr.gather(mi.Bool, table, rid, active & (rid < dr.width(table)))

    def children(self, si, bsdf, beta, slot, seed, depth: int, active):
        """The glossy rays of each hit: a list of (direction, throughput, BSDF pdf, slot, live), one per stratum.

        Each child gets a slot of its own (a hash of its parent's and its stratum), so the random
        numbers of sibling subtrees are independent."""
        ctx = mi.BSDFContext(mi.TransportMode.Radiance, GLOSSY)
        tops = self._table[3] if self._table is not None else []
        rid = dr.reinterpret_array(mi.UInt32, bsdf)
        d = dr.opaque(mi.UInt32, depth)
        inv = 1.0 / self.side
        out = []
        for j in range(self.count):
            # Keys a few bits apart give correlated numbers after TEA's 4 rounds (sampling/random.py): a
            # lobe choice that followed the direction's jitter would bias the estimate, so 8 rounds.
            u = hash_2d(slot, seed, d, GLOSSY_KEY | j, DECORRELATED_ROUNDS)
            s1 = hash_2d(slot, seed, d, LOBE_KEY | j, DECORRELATED_ROUNDS).x
            s2 = mi.Point2f((j % self.side + u.x) * inv, (j // self.side + u.y) * inv)
            bs, w = bsdf.sample(ctx, si, s1, s2, active)
            glossy = (mi.UInt32(bs.sampled_type) & GLOSSY) != 0
            if tops:  # principled: every lobe's sample, weighted (f - f_d) cos / p (see .principled)
                f = principled.glossy_value(tops, rid, w * bs.pdf, si, bs.wo, active & (bs.pdf > 0))
                mine = mi.Bool(False)
                for i, _ in tops:
                    mine |= rid == i
                w = dr.select(mine, f / dr.maximum(bs.pdf, 1e-30), w)
                glossy |= mine
            live = active & (bs.pdf > 0) & glossy
            b = beta * w * (1.0 / self.count)
            live &= dr.max(b) > 0  # not min_weight: the shadow rays count on this child (MIS)
            # d opaque: one kernel at every depth; 8 rounds: sibling slots independent.
            child_slot = mi.sample_tea_32(mi.UInt32(slot), (d << 16) | j, DECORRELATED_ROUNDS)[0]
            out.append((si.to_world(bs.wo), b, bs.pdf, child_slot, live))
        return out

    def light_weight(self, p_light, p_bsdf, n_light: int, delta):
        """MIS weight of a shadow sample of the glossy part (power heuristic with sample counts)."""
        if self.classic:
            return mi.Float(1.0)
        a, b = dr.square(p_light * n_light), dr.square(p_bsdf * self.count)
        return dr.select(delta | (b == 0), 1.0, a / (a + b))

    def emission_weight(self, scene, si, ref, p_bsdf, n_light: int, active, evaluated: bool = False):
        """MIS weight of the emission a glossy child finds at ``si`` (0 in classic shading).

        ``ref``: its parent's position; ``p_bsdf``: the parent's glossy pdf of the direction (0
        for delta children, which keep weight 1). In physical shading the shadow rays sample every
        emitter, the environment included. ``evaluated``: call the emitters' pdf in evaluated mode
        (an emitter that evaluates eagerly, :data:`.lights.EAGER_EMITTERS`, fails in a symbolic call)."""
        glossy = active & (p_bsdf > 0)
        if self.classic:  # the shadow rays light the glossy lobes alone; the environment is not sampled
            return dr.select(glossy & si.is_valid(), 0.0, 1.0)
        it = dr.zeros(mi.Interaction3f)
        it.p = ref
        ds = mi.DirectionSample3f(scene, si, it)
        emitter = si.emitter(scene)
        with dr.scoped_set_flag(dr.JitFlag.SymbolicCalls, not evaluated and dr.flag(dr.JitFlag.SymbolicCalls)):
            p_light = emitter.pdf_direction(it, ds, glossy)
        a, b = dr.square(p_bsdf * self.count), dr.square(p_light * n_light)
        return dr.select(glossy, dr.select(b == 0, 1.0, a / (a + b)), 1.0)


# Why a BSDF with glossy lobes spawns no glossy rays, by plugin class (others: not known to follow the context).
_WHY_NOT = {
    "Principled": "inside another BSDF, Mitsuba's principled samples and evaluates every lobe whatever the "
                  "context's lobe types (at the top of a shape's BSDF it sends glossy rays)",
    "PrincipledThin": "Mitsuba's principledthin samples and evaluates every lobe whatever the context's lobe types",
    "WhittedBSDF": "the seed's Phong term is a highlight of the lights, Whitted's model; glossy_reflection "
                   "true makes it a glossy lobe",
    "MaskBSDF": "a mask sampled without its null lobe is opaque",
}


def _culprit(bsdf: mi.BSDF) -> mi.BSDF:
    """The first node of ``bsdf``'s tree with glossy lobes that is not one of :data:`HONOURS_TYPES`."""
    if not _honours(bsdf):
        return bsdf
    for child in _nested(bsdf):
        if not _samples_alone(child):
            return _culprit(child)
    return bsdf


def _plugin_name(bsdf: mi.BSDF) -> str:
    name = bsdf.class_name()
    return type(bsdf).__name__ if name == "BSDF" else name  # a Python plugin (whitted_bsdf)


def notes(bsdfs: list, glossy: Glossy | None) -> list[str]:
    """What the rough lobes of ``bsdfs`` miss of their light, one line per outcome naming the plugins
    (and, for those that send none, the BSDFs' ids; nothing for those that send glossy rays at every hit)."""
    spawning, not_spawning = set(), {}
    for bsdf in bsdfs:
        if not has_glossy(bsdf):
            continue
        name = _plugin_name(bsdf)
        if glossy is not None and spawns_glossy(bsdf):
            spawning.add(name)
            continue
        inner = _plugin_name(_culprit(bsdf))
        if inner != name:
            name = f"{name} around {inner}"
        why = "glossy_depth 0" if glossy is None else _WHY_NOT.get(inner, "its glossy lobes are not known to be "
                                                                            "sampled alone")
        ids = not_spawning.setdefault(name, (why, []))[1]
        if bsdf.id() not in ("", "bsdf"):  # an inline BSDF's id is 'bsdf'
            ids.append(bsdf.id())
    out = []
    if spawning and glossy.depth < glossy.max_depth:  # glossy rays at every hit approximate nothing
        scope = "every hit" if glossy.depth >= glossy.max_depth else f"the first {glossy.depth} hits of a chain"
        deeper = "" if glossy.depth >= glossy.max_depth else "; deeper hits light them by shadow rays only"
        rays = f"{glossy.count} glossy ray{'s' if glossy.count != 1 else ''}"
        out.append(f"{', '.join(sorted(spawning))}: rough lobes send {rays} at {scope}, "
                   f"combined with the shadow rays by MIS{deeper}")
    for name, (why, ids) in sorted(not_spawning.items()):
        which = f" ({', '.join(sorted(set(ids)))})" if ids else ""
        out.append(f"{name}{which}: glossy lobes are lit by shadow rays only and gather no indirect light ({why})")
    return out
