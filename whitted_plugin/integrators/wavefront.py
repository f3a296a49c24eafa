"""The recursive ray tree, traced breadth first as a queue of live rays.

Whitted's ``trace()`` recursion splits at every surface that both reflects and transmits. Traced
as plain Python recursion in a symbolic kernel, every lane would run every branch of the 2^depth
tree. Here the tree is walked one depth at a time instead: the queue holds only the rays that are
alive (non-zero weight); each step intersects them, computes their local illumination (weighted
by their throughput), and replaces them by their mirror, refracted and pass-through children,
compacted with ``dr.compress``. The code of one step is the same at every depth, so Dr.Jit's
kernel cache makes the compile time independent of ``max_depth`` after the first two depths.

The per-sample sums are then formed bottom-up, each ray adding its children's totals by
*gathering* them through the child links recorded on the way down. No atomic scatter is involved,
so the additions happen in a fixed order and the same seed gives a bit-identical image.
"""

from __future__ import annotations

import dataclasses
import functools
import gc
import itertools
import logging
import weakref
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from . import direct_calls
from .foreign_memory import ForeignKey
from .lights import Lighting, LightTable
from .lobes import DELTA, SceneLobes
from .shape_ids import lookup, registry_id
from .visibility import child_kind

log = logging.getLogger("whitted_plugin")

# Recordings a frozen step keeps (a tree has three phases: eye rays, deeper rays, the last depth;
# glossy depths and other scenes or AOV sets add theirs); the least recently used goes beyond this.
FROZEN_LIMIT = 24

_INPUTS_SERIAL = itertools.count()  # numbers each scene's slim inputs, which key the recordings (_frozen_inputs)


@dataclass
class TraceResult:
    """Per-sample output of one wavefront: radiance, alpha, first-hit AOVs, and rays cast."""

    L: mi.Color3f
    valid: mi.Bool
    depth: mi.Float
    normal: mi.Vector3f
    albedo: mi.Color3f
    rays: mi.UInt32
    position: mi.Point3f | None = None  # first hit, world space (0 on a miss)
    uv: mi.Vector3f | None = None  # the first hit's surface (u, v, 1); 0 on a miss (Cycles' UV pass)
    emission: mi.Color3f | None = None  # emitted radiance of the first hit (the environment excluded)
    shape_index: mi.Float | None = None  # 1 + the hit shape's (or instance's) place in scene.shapes(), 0 on a miss
    alpha: mi.Float | None = None  # coverage where holdouts can show through cut-outs (else ``valid``)


class _Queue:
    """Live rays: origin, direction, throughput and the id of the sample (tree) they belong to.

    ``pdf`` and ``ref``: the glossy pdf of the ray's direction at its parent and the parent's
    position (for the MIS weight of the emission it finds, :mod:`.glossy`); pdf 0 (the default)
    for eye rays and delta children, whose emission keeps weight 1. ``kind``: the ray's kind
    (:mod:`.visibility`), a field only where the scene has visibility flags; camera by default."""

    def __init__(self, o=None, d=None, beta=None, slot=None, pdf=None, ref=None, kind=None):
        self.o, self.d, self.beta, self.slot = o, d, beta, slot
        if o is not None:
            pdf = dr.zeros(mi.Float, dr.width(o)) if pdf is None else pdf
            ref = o if ref is None else ref
            if kind is None and "kind" in self.DRJIT_STRUCT:
                kind = dr.zeros(mi.UInt32, dr.width(o))
        self.pdf, self.ref, self.kind = pdf, ref, kind


def _queue_type(variant: str, kinds: bool = False, glossy: bool = True) -> type:
    """The queue struct with the array types of ``variant`` (Dr.Jit needs them spelled out), with
    each ray's kind where ``kinds``; without ``glossy`` its glossy pdf and parent position are no
    fields (the derivatives' replay, :mod:`.adjoint`, stores such queues where no ray is glossy:
    the two are then the defaults, never read). One class per layout, however it is asked for."""
    return _queue_struct(variant, bool(kinds), bool(glossy))


@functools.cache
def _queue_struct(variant: str, kinds: bool, glossy: bool) -> type:
    """:func:`_queue_type`'s classes."""
    fields = {"o": mi.Point3f, "d": mi.Vector3f, "beta": mi.Color3f, "slot": mi.UInt32}
    if glossy:
        fields.update(pdf=mi.Float, ref=mi.Point3f)
    if kinds:
        fields["kind"] = mi.UInt32
    name = f"Queue_{variant}{'_kinds' if kinds else ''}{'' if glossy else '_delta'}"
    return type(name, (_Queue,), {"DRJIT_STRUCT": fields})


@dataclass
class _Level:
    """What one depth leaves for the bottom-up sum: each ray's own contribution and child links."""

    contrib: mi.Color3f
    cast: mi.UInt32
    links: list  # (index of the child in the next level, mask of rays that have that child)
    clear: mi.Float | None = None  # each ray's own share of the sample that sees a hole (holdout scenes)


def _next_level(parts, Queue, carried=None):
    """Concatenate the children of all kinds into the next queue, and link parents to them.

    One exclusive scan over the live masks of every kind, side by side, gives each live child its
    place (the kinds in order, each kind's rays in lane order, as compressing each would); one read
    of the total sizes the queue, and one kernel scatters every kind into it. ``carried``: a per-parent
    ``UInt32`` that each child takes along (the derivatives' replay: each ray's eye ray); then the links
    are evaluated in the scatters' kernels and the children's values come third."""
    if not parts:
        return (None, []) if carried is None else (None, [], None)
    n = dr.width(parts[0][0])
    live = dr.concat([mi.UInt32(m) for m, _ in parts])
    place = dr.prefix_sum(live)
    end = len(parts) * n - 1
    total = (dr.gather(mi.UInt32, place, end) + dr.gather(mi.UInt32, live, end))[0]  # the one read
    lane = dr.arange(mi.UInt32, n)
    links = [(dr.gather(mi.UInt32, place, lane + k * n), m) for k, (m, _) in enumerate(parts)]
    if total == 0:
        return (None, links) if carried is None else (None, links, None)
    queue = dr.empty(Queue, total)  # every element is written below
    taken = None if carried is None else dr.empty(mi.UInt32, total)
    for (pos, m), (_, child) in zip(links, parts, strict=True):
        dr.scatter(queue, child, pos, m)
        if taken is not None:
            dr.scatter(taken, carried, pos, m)
    if carried is None:
        dr.eval(queue)  # evaluate before the next kernel reads it (scatters leave it dirty)
        return queue, links
    dr.eval(queue, taken, [pos for pos, _ in links])
    return queue, links, taken


@functools.cache
def _traversed_only(cls: type, names: tuple) -> type:
    """The dataclass ``cls`` with only its fields ``names`` traversed by Dr.Jit (``DRJIT_STRUCT``
    takes precedence over the dataclass fields); the other fields stay plain Python attributes."""
    return type(cls.__name__, (cls,), {"DRJIT_STRUCT": {name: object for name in names}})


def _slim(obj, **arrays):
    """A copy of the dataclass ``obj`` with ``arrays`` (field name: value) as the only fields that
    Dr.Jit traverses: a frozen function walks its inputs on every call, and each Python value costs
    microseconds (the BSDFs and shapes these tables hold, walked again through the scene, cost more
    than the rest of a small step)."""
    fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    fields.update(arrays)
    return _traversed_only(type(obj), tuple(arrays))(**fields)


def _build_sampling_tables(emitters: list) -> None:
    """Have ``emitters`` build what they build on first use (a textured area light's texel
    distribution: Mitsuba's bitmap makes it on its first ``sample_position``). Built inside a
    recording, from texels the recording does not take as inputs, it fails the recording ("created
    before recording was started"); built before it, it is an input like any other array."""
    it = dr.zeros(mi.Interaction3f, 1)
    for emitter in emitters:
        dr.eval(emitter.sample_direction(it, mi.Point2f(0.5), True))


def summed(levels: list[_Level], first_hit) -> TraceResult:
    """The trees' result from their depths: bottom-up, each ray's total is its own contribution plus
    its children's totals, gathered through the child links in order (a fixed order of additions, so
    the same seed gives the same image); ``first_hit``: the eye rays' alpha and AOVs."""
    L, rays, clear = levels[-1].contrib, levels[-1].cast, levels[-1].clear
    for level in reversed(levels[:-1]):
        L_up, rays_up, clear_up = level.contrib, level.cast, level.clear
        for pos, live in level.links:
            L_up += dr.gather(mi.Color3f, L, pos, live)
            rays_up += dr.gather(mi.UInt32, rays, pos, live)
            if clear_up is not None:
                clear_up += dr.gather(mi.Float, clear, pos, live)
        L, rays, clear = L_up, rays_up, clear_up
        dr.eval(L, rays, clear)
    valid, t, normal, albedo, position, uv, emission, index = first_hit
    return TraceResult(L=L, valid=valid, depth=t, normal=normal, albedo=albedo, rays=rays, position=position,
                       uv=uv, emission=emission, shape_index=index, alpha=None if clear is None else 1.0 - clear)


def _computed(tree, key: mi.UInt32):
    """``tree`` (arrays, lists, tuples, queues) with every literal array replaced by a computed one.

    A frozen function replays a literal output (a constant that no kernel computed, such as the
    shadow rays of a scene without lights) at the width it was recorded with; one computed from
    ``key``, an input of the same width, follows the input's width. Values are unchanged."""
    zero = (key >> 31) >> 1  # 0, computed: Dr.Jit folds x - x, x * 0, x & 0 into literals, not this

    def fix(v):
        if v is None:
            return v
        if isinstance(v, (list, tuple)):
            return type(v)(fix(x) for x in v)
        if isinstance(v, _Queue):
            for name in type(v).DRJIT_STRUCT:
                setattr(v, name, fix(getattr(v, name)))
            return v
        if dr.depth_v(v) > 1:
            return type(v)(*(fix(v[i]) for i in range(len(v))))
        if v.state != dr.VarState.Literal:
            return v
        if dr.is_mask_v(v):
            return dr.select(zero == 0, v, ~v)
        if isinstance(v, (mi.ShapePtr, mi.BSDFPtr, mi.EmitterPtr)):  # (through the registry ids they hold)
            return dr.reinterpret_array(type(v), dr.reinterpret_array(mi.UInt32, v) + zero)
        return v + type(v)(zero)

    return fix(tree)


def freeze(fn, state_fn, limit: int):
    """``fn`` as a frozen function (``dr.freeze``, keyed besides its arguments by ``state_fn``, at most
    ``limit`` recordings), called with Python's cyclic collector held off: a collection during a
    recording frees unrelated objects (an earlier scene), whose release Dr.Jit cannot record, and the
    process aborts (``enqueue_host_func(): this function cannot be recorded``)."""
    frozen = dr.freeze(fn, state_fn=state_fn, limit=limit, warn_after=limit)

    def without_collection(*args):
        enabled = gc.isenabled()
        gc.disable()
        try:
            return frozen(*args)
        finally:
            if enabled:
                gc.enable()

    return without_collection


class Wavefront:
    """Traces the Whitted ray tree of a batch of primary rays."""

    def __init__(self, max_depth: int, lighting: Lighting, ambient, hide_emitters: bool, aovs=(),
                 min_weight: float = 0.0):
        self.max_depth = max_depth
        self.min_weight = min_weight  # rays whose throughput is at most this are not traced
        self.aovs = set(aovs)
        self.lighting = lighting
        self.ambient = mi.Color3f(ambient)
        self.has_ambient = any(float(c) > 0 for c in ambient)
        self.hide_emitters = hide_emitters
        self._index_table = None  # (shape identities, the shapes, registry id -> 1 + place): see _shape_table
        self.freeze = True  # replay the recorded step where can_freeze() allows (False: trace every depth)
        self._frozen = None  # the frozen step, made on first use
        self._unfrozen: set = set()  # the keys of the scene lobes whose step could not be recorded
        self._inputs = None  # (table, lobes, and the two as the recording takes them): see _frozen_inputs
        self._literals = None  # the Python BSDFs' literals and their string: see frozen_state
        self.foreign = ""  # the scene's mesh buffers outside Dr.Jit's memory (set per trace from foreign_key)
        self.foreign_key = ForeignKey()

    def trace(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f, seed: int,
              ids: mi.UInt32 | None = None, progress=None) -> TraceResult:
        """Trace the trees of ``ray``; ``ids`` (default: the lane index) key each tree's random numbers.

        ``lobes``: the scene's delta lobes and composites (:func:`.lobes.scene_lobes`).
        ``progress(fraction)``, when given, is called after each depth.
        Each depth runs :meth:`step`, recorded once and replayed (:meth:`frozen_step`) where
        :meth:`can_freeze` allows, else traced anew.
        """
        n = dr.width(ray)
        seed = dr.opaque(mi.UInt32, seed)
        vis = lobes.visibility  # per-ray visibility flags (None: the scene has none)
        Queue = _queue_type(mi.variant(), vis is not None and vis.kinds)
        slot = dr.arange(mi.UInt32, n) if ids is None else mi.UInt32(ids)
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), slot)
        step, plain = self.step, (table, lobes)
        if self.can_freeze(table, ray) and lobes.key not in self._unfrozen:
            step = self.frozen_step()
            table, lobes = self._frozen_inputs(table, lobes)
        index_table = self._shape_table(scene) if "shape_index" in self.aovs else None
        levels: list[_Level] = []
        first_hit = None
        for depth in range(self.max_depth):
            first = depth == 0
            last = depth + 1 == self.max_depth
            eye = (ray.maxt, ray.time, ray.wavelengths) if first else None
            args = (queue, seed, dr.opaque(mi.UInt32, depth), self.phase(depth), last, eye, index_table)
            try:
                contrib, cast, parts, hits, clear = step(scene, table, lobes, *args)
            except RuntimeError as e:
                if step == self.step or "record" not in str(e):
                    raise
                # Some scenes hold arrays that Dr.Jit cannot see as the recording's inputs: the plain
                # step traces them (same image, slower small frames). Said once per scene, as info.
                log.info("whitted: the per-depth step cannot be recorded for this scene (%s); tracing it "
                         "at every depth instead", str(e).splitlines()[0][:160])
                self._unfrozen.add(plain[1].key)
                step, (table, lobes) = self.step, plain
                contrib, cast, parts, hits, clear = step(scene, table, lobes, *args)
            if first:
                first_hit = hits
            queue, links = (None, []) if last else _next_level(parts, Queue)
            levels.append(_Level(contrib, cast, links, clear))
            if progress is not None:
                progress(1.0 if queue is None else (depth + 1) / self.max_depth)
            del parts
            if queue is None:
                break

        return summed(levels, first_hit)

    def phase(self, depth: int) -> int:
        """A representative of ``depth`` for the Python-side choices of :meth:`step` (the same
        branches are taken at both): 0 for the eye rays, ``depth`` itself where the hits spawn
        glossy rays, else one depth for all the others, so that they share one recording."""
        glossy = self.lighting.glossy
        if depth == 0 or (glossy is not None and glossy.at(depth)):
            return depth
        return 1 if glossy is None else max(1, glossy.depth)

    def can_freeze(self, table: LightTable, ray: mi.Ray3f) -> bool:
        """Whether the step may be replayed (:meth:`frozen_step`): :attr:`freeze` is set, the backend
        is a JIT one, no gradients are tracked through the rays, and no light samples eagerly
        (an evaluated loop reads its state back, which a recording cannot)."""
        return (self.freeze and dr.is_jit_v(mi.Float) and not dr.grad_enabled(ray.o, ray.d)
                and not table.eager)

    def frozen_step(self):
        """:meth:`step` as a frozen function (``dr.freeze``): traced once per input layout (a phase of
        the tree, a scene, the AOVs), then replayed as its recorded kernels, at any width.

        It holds this object only weakly: a strong reference would make a cycle through the
        recording that Python's collector cannot see, and keep the scene's arrays alive. Python's
        cyclic collector is held off while it runs (:func:`freeze`)."""
        if self._frozen is None:
            ref = weakref.ref(self)
            self._frozen = freeze(lambda *args: _computed(ref().step(*args), args[3].slot),
                                  lambda *args: ref().frozen_state(*args), FROZEN_LIMIT)
        return self._frozen

    def _frozen_inputs(self, table: LightTable, lobes: SceneLobes):
        """``table`` and ``lobes`` as the recording takes them, made once per scene: only their arrays
        are traversed (:func:`_slim`; a lightless table's are left out: empty, they are no JIT
        variables, which a recording cannot take). What the step reads of them in Python (the
        lights, the lobes, the BSDFs) is then no longer part of the recordings' key, so each new
        pair gets a number of its own that keys them instead (:meth:`frozen_state`)."""
        if self._inputs is None or self._inputs[0] is not table or self._inputs[1] is not lobes:
            _build_sampling_tables(table.emitters)
            arrays = {"emitter": table.emitter, "stratum": table.stratum, "side": table.side} if table.count else {}
            if table.buffer is not None:  # the light buffer's cells (light_buffer.py), swapped in place per trace
                arrays["buffer"] = table.buffer
            vis = lobes.visibility
            surfaces = lobes.tables
            slim_lobes = _slim(lobes, visibility=vis if vis is None else _slim(vis, table=vis.table),
                               tables=surfaces if surfaces is None else _slim(surfaces, flags=surfaces.flags),
                               tracer=lobes.tracer)
            slim_lobes.serial = next(_INPUTS_SERIAL)
            self._inputs = (table, lobes, _slim(table, **arrays), slim_lobes)
        return self._inputs[2], self._inputs[3]

    def frozen_state(self, scene, table, lobes, queue, seed, depth, level: int, last: bool, *args) -> list:
        """What keys the step's recordings besides its arguments: the phase as a string (Dr.Jit turns
        Python numbers among the arguments into values it may make opaque and replay one recording
        with, while the Python branches they chose stay baked in), the Python values a Python BSDF
        bakes into its kernels (its ``literals()``; ``params.update()`` changes them without changing
        any array's layout, so a change records anew), the glossy rays' table of spawning BSDFs,
        the number of the scene's slim inputs (:meth:`_frozen_inputs`) and the addresses of mesh buffers
        a recording cannot take as inputs (:attr:`foreign`, set per trace: :mod:`.foreign_memory`), and
        whether calls over the BSDFs are direct (:mod:`.direct_calls`). The
        Python values go in one string: Dr.Jit walks every value of the state on every call, a Python number costing
        microseconds (the classic scene's constants were 90 of them)."""
        glossy = self.lighting.glossy
        literals = [b.literals() if hasattr(b, "literals") else None for b in lobes.bsdfs]
        held = self._literals  # (the literals, as a string): the string is made anew only when they change
        if held is None or len(held[0]) != len(literals) or any(
                a is not b for a, b in zip(held[0], literals, strict=True)):
            held = self._literals = (literals, repr(literals))
        return [f"level {level}, last {last}, inputs {getattr(lobes, 'serial', None)}, literals {held[1]}, "
                f"foreign {self.foreign}, direct calls {direct_calls.enabled()}",
                None if glossy is None else glossy._allowed(lobes.bsdfs)]

    def step(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, queue, seed: mi.UInt32, depth: mi.UInt32,
             level: int, last: bool, eye=None, index_table: mi.Float | None = None, evaluate: bool = True,
             prelim: mi.PreliminaryIntersection3f | None = None):
        """One depth of the tree: intersect the live rays of ``queue``, shade them, spawn their children.

        ``depth``: the tree depth (an opaque ``UInt32``, which keys the random numbers); ``level``:
        the same depth as a Python int (or its :meth:`phase`) for the choices made in Python;
        ``last``: whether no children follow; ``eye``: the eye rays' ``(maxt, time, wavelengths)``
        at depth 0, else None; ``index_table``: see :meth:`_shape_table`. Returns each ray's own
        contribution (weighted by its throughput), the rays it cast, the children as ``(live mask,
        queue)`` pairs, uncompacted, at depth 0 the first-hit values (alpha, then the AOVs), and the
        share of each ray's sample that a holdout clears of alpha (None in scenes without holdouts).
        A function of its arguments alone, so that it can be recorded and replayed. ``evaluate``:
        evaluate the outputs before returning (the derivatives' replay leaves them lazy, to compute
        only what it uses). ``prelim``: the rays' preliminary intersection, found before (the derivatives'
        replay stores it, :mod:`.adjoint`): the surface is rebuilt from it instead of intersected again."""
        first = level == 0
        vis = lobes.visibility  # per-ray visibility flags (None: the scene has none)
        # Eye rays keep the camera's far clip (their maxt); mirror, refracted and pass-through rays have none.
        maxt, time, wavelengths = eye if first else (dr.inf, 0.0, mi.Ray3f().wavelengths)
        ray_d = mi.Ray3f(queue.o, queue.d, maxt, time, wavelengths)
        skipped = 0
        if vis is not None and vis.skips:  # surfaces hidden from the ray's kind are passed through
            si, skipped = vis.intersect(lobes.intersector(scene), ray_d, queue.kind, first)
        elif prelim is not None:  # (what scene.ray_intersect does after its preliminary intersection)
            si = prelim.compute_surface_interaction(ray_d, mi.RayFlags.All)
        else:
            si = lobes.intersector(scene).ray_intersect(ray_d, mi.RayFlags.All, first)
        hit = si.is_valid()
        held = vis.held_out(si, queue.kind, hit) if vis is not None and vis.holdout else None
        env = scene.environment() is not None and not self.hide_emitters  # Mitsuba's alpha: the world is seen
        clear = None if held is None else vis.clear(queue.kind, queue.beta, hit, held, env)
        bsdf = si.bsdf(ray_d)

        # Emission seen along the ray (area lights on a hit, the environment on escape),
        # local illumination by shadow rays, and the ambient term.
        contrib = dr.zeros(mi.Color3f, dr.width(si))
        shown = not (first and self.hide_emitters)
        emitted = self._emitted(scene, lobes, si, hit) if shown or "emission" in self.aovs else None
        if shown:
            contrib += emitted
        # The diffuse colour c_r is looked up once for the ambient term, the seed's model and the AOV.
        # In classic shading c_r comes with the seed model's c_p and p, from one dispatch (where it can).
        c_r, seed_terms = None, None
        colours = self.lighting.seed_colours(table, lobes, bsdf, si, hit)
        if colours is not None:
            c_r, seed_terms = colours
        elif self.has_ambient or self.lighting.classic or (first and "albedo" in self.aovs):
            c_r = direct_calls.diffuse_reflectance(bsdf, lobes.bsdfs, si, hit)
        local, shadow_rays = self.lighting.direct(
            scene, table, lobes, si, bsdf, queue.slot, seed, depth, hit, c_r, queue, level, seed_terms)
        contrib += local
        if self.has_ambient:
            contrib += self.ambient * c_r
        contrib *= queue.beta
        if held is not None:  # a holdout seen by the camera kind: a hole, adding and spawning nothing
            contrib, hit = dr.select(held, 0.0, contrib), hit & ~held
        cast = shadow_rays + 1 + skipped

        first_hit = None
        if first:  # alpha, and only the first-hit AOVs that were asked for
            first_hit = (hit | env if held is None else (hit | env) & ~held,
                         dr.select(hit, si.t, 0.0) if "depth" in self.aovs else None,
                         dr.select(hit, si.sh_frame.n, 0.0) if "normal" in self.aovs else None,
                         c_r if "albedo" in self.aovs else None,
                         dr.select(hit, si.p, 0.0) if "position" in self.aovs else None,
                         dr.select(hit, mi.Vector3f(si.uv.x, si.uv.y, 1.0), 0.0) if "uv" in self.aovs else None,
                         dr.select(hit, emitted, 0.0) if "emission" in self.aovs else None,
                         self._shape_index(index_table, si, hit) if "shape_index" in self.aovs else None)
        Queue = _queue_type(mi.variant(), vis is not None and vis.kinds)
        parts = [] if last else self._children(si, bsdf, ray_d, queue, hit, Queue, lobes, level, seed)
        if evaluate:
            dr.eval(contrib, cast, parts, first_hit, clear)
        return contrib, cast, parts, first_hit, clear

    @staticmethod
    def _emitted(scene: mi.Scene, lobes: SceneLobes, si: mi.SurfaceInteraction3f, hit: mi.Bool) -> mi.Color3f:
        """The emission seen along each ray (``si.emitter(scene).eval(si)``). Where no shape of the scene
        emits, only the environment can, on a miss: called directly instead of a dispatch over the emitters."""
        if lobes.emitting:
            return si.emitter(scene).eval(si)
        env = scene.environment()
        if env is None:
            return dr.zeros(mi.Color3f, dr.width(si))
        return dr.select(hit, 0.0, env.eval(si, ~hit))

    def _shape_table(self, scene: mi.Scene) -> mi.Float:
        """A table from Dr.Jit's registry ids (what a shape pointer holds in a JIT variant) to 1 +
        the place in ``scene.shapes()``, rebuilt when the scene's shapes change."""
        shapes = scene.shapes()
        key = tuple(id(s) for s in shapes)
        if self._index_table is None or self._index_table[0] != key:
            ids = np.array([registry_id(s) for s in shapes], np.uint32)
            table = np.zeros(int(ids.max(initial=0)) + 1, np.float32)
            table[ids] = np.arange(1, len(ids) + 1, dtype=np.float32)
            self._index_table = (key, shapes, mi.Float(table))
        return self._index_table[2]

    @staticmethod
    def _shape_index(table: mi.Float, si: mi.SurfaceInteraction3f, hit: mi.Bool) -> mi.Float:
        """1 + the place in ``scene.shapes()`` of the shape hit (of its instance, for a shape in a
        shape group), 0 on a miss; ``table`` from :meth:`_shape_table`."""
        return dr.select(hit, lookup(table, si.shape, si.instance, hit), 0.0)

    def _children(self, si, bsdf, ray, queue, hit, Queue, lobes: SceneLobes, depth: int = 0, seed=None):
        """The mirror, refracted, pass-through and glossy rays of each hit, with their live masks.

        Each delta lobe (:mod:`.lobes`, exact for composites) is one child; the null (cut-out) lobe
        continues the ray unchanged, weighted by the null transmission (keeping the ray's glossy
        pdf and origin: it is the same direction from the same parent); hits at ``depth`` within
        ``glossy_depth`` add their glossy rays (:mod:`.glossy`). With visibility flags each child
        gets its kind (:func:`.visibility.child_kind`; the pass-through ray keeps its parent's)."""
        children = []
        vis = lobes.visibility
        for lobe in lobes.lobes(si, bsdf, mi.TransportMode.Radiance, DELTA, hit):
            beta = queue.beta * lobe.weight
            live = lobe.valid & (dr.max(beta) > self.min_weight)
            children.append((live, Queue(si.spawn_ray(lobe.wo).o, lobe.wo, beta, queue.slot,
                                         kind=child_kind(vis, si, ray, lobe.wo, queue.kind))))
        glossy = self.lighting.glossy
        if glossy is not None and glossy.at(depth):
            spawn = glossy.spawning(lobes.bsdfs, bsdf, hit, queue.beta)
            for wo, beta, pdf, slot, live in glossy.children(si, bsdf, queue.beta, queue.slot, seed, depth, spawn):
                children.append((live, Queue(si.spawn_ray(wo).o, wo, beta, slot, pdf, si.p,
                                             child_kind(vis, si, ray, wo))))
        if not lobes.null:
            return children
        tables = lobes.tables
        active = hit & mi.has_flag(bsdf.flags() if tables is None else tables.at(bsdf, hit),
                                   mi.BSDFFlags.Null)
        beta = queue.beta * bsdf.eval_null_transmission(si, active)
        live = active & (dr.max(beta) > self.min_weight)
        children.append((live, Queue(si.spawn_ray(ray.d).o, ray.d, beta, queue.slot, queue.pdf, queue.ref,
                                     queue.kind)))
        return children
