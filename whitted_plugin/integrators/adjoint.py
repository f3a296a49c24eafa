"""Derivatives of the ray tree: forward and reverse mode by replaying it one depth at a time.

A tree's radiance is the sum over its rays of ``β_n ⊙ c_n`` (throughput times the ray's own
emission, shadow-ray lighting and ambient term), and each child's ray ``(o, d, β, ...)`` is a
function of its parent's ray and of the scene. So the tree is a chain of per-depth steps
``queue_{k+1}, contrib_k = step_k(queue_k, θ)`` (:meth:`.wavefront.Wavefront.step`, the primal's own
code), and the derivative is the chain rule over that chain:

- reverse mode walks it deepest first. Depth ``k`` is re-run from its stored queue with derivatives
  tracked on the queue's floats (origin, direction, throughput; with glossy rays also the glossy
  pdf and parent position) and the scene parameters, and ``δL · contrib_k + Σ δqueue_{k+1} ·
  children_k`` is differentiated once: the scene parameters accumulate their share, and the
  queue's own gradients are the adjoint ``δqueue_k`` that depth ``k - 1`` needs. Only one depth's
  AD graph exists at a time; what is held for the whole tree is the primal queues (plain arrays,
  about the size of the primal's own per-depth records), never a graph over the tree.
- forward mode walks it top down, carrying the queue's tangents from depth to depth.

Directions are differentiated too: a change of ``eta`` moves the refracted ray, hence its hit
point, its lighting and its whole subtree. Visibility is not: a shadow ray's blocked/free answer,
which surface a ray hits and the compaction masks are constants of the replay (Mitsuba's ``prb``
treats them alike), so the moving edges of silhouettes and shadows carry no derivative
(``docs/differentiable.md`` measures the bias).

:class:`TreeOp` attaches a batch's radiance to the scene parameters as one ``dr.CustomOp``, so the
film, the sampling patterns and anything after the render are plain Dr.Jit AD on top of it.
"""

from __future__ import annotations

import contextlib
import logging
import weakref

import drjit as dr
import mitsuba as mi

from . import direct_calls
from .lights import INLINE_LIGHTS, LightTable
from .wavefront import FROZEN_LIMIT, Wavefront, _computed, _next_level, _queue_type, freeze

log = logging.getLogger("whitted_plugin")

# The queue's differentiable fields (the slot only keys random numbers). The glossy pdf and the parent position
# feed only the MIS weights of glossy rays (:mod:`.glossy`): without glossy rays the ray's own fields are all
# that is differentiated (the other two's adjoints are zero, and carried as arrays they cost every depth's step).
FIELDS = ("o", "d", "beta", "pdf", "ref")
RAY_FIELDS = FIELDS[:3]
# Each depth's traversal must leave the graph's edges in place: some lead from the parameters to values
# the scene keeps between depths (a bitmap's texture is an AD function of its ``data``), and the next
# depth's derivatives pass through them again. (The depth's own graph goes when its arrays do.)
KEEP_EDGES = dr.ADFlag.ClearVertices
# Depths of the recorded reverse sweep per call: each call traverses the scene and the other inputs once (a
# few tenths of a millisecond), and copies each parameter's gradient, an input it adds into, once.
RUN = 4


def _dot(a, b) -> mi.Float:
    """Per-lane dot product of two 3-vectors (colours included)."""
    return a.x * b.x + a.y * b.y + a.z * b.z if dr.size_v(a) == 3 else a * b


@contextlib.contextmanager
def _local_reductions():
    """Scatter-reductions traced meanwhile pre-sum per SIMD packet, then add atomically (``ReduceMode.Local``),
    instead of Dr.Jit's default for small targets on the LLVM backend (``Expand``: the target replicated per
    thread, then reduced). The scene parameters' adjoints are such targets (one element per channel, which
    every lane adds to), and each expanded channel costs a memset, two copies and a block reduction of its
    own per depth: on the classic scene about 100 launches a depth, next to one or two kernels."""
    threshold = dr.expand_threshold()
    dr.set_expand_threshold(0)
    try:
        yield
    finally:
        dr.set_expand_threshold(threshold)


def _leaf_queue(Queue, queue, fields: tuple):
    """A copy of ``queue`` whose float fields are detached, ``fields`` of them fresh AD leaves (its ray kinds, if
    any, kept; a queue without the glossy fields gets their defaults)."""
    pdf, ref = (None, None) if "pdf" not in Queue.DRJIT_STRUCT else (dr.detach(queue.pdf), dr.detach(queue.ref))
    q = Queue(dr.detach(queue.o), dr.detach(queue.d), dr.detach(queue.beta), queue.slot, pdf, ref, queue.kind)
    for f in fields:
        dr.enable_grad(getattr(q, f))
    return q


def _stored(pi: mi.PreliminaryIntersection3f) -> tuple:
    """A preliminary intersection's fields (plain arrays: what the primal sweep keeps of each depth)."""
    return tuple(getattr(pi, k) for k in type(pi).DRJIT_STRUCT)


def _prelim(fields: tuple | None) -> mi.PreliminaryIntersection3f | None:
    """The preliminary intersection that :func:`_stored` kept (None stays None)."""
    if fields is None:
        return None
    pi = mi.PreliminaryIntersection3f()
    for k, v in zip(type(pi).DRJIT_STRUCT, fields, strict=True):
        setattr(pi, k, v)
    return pi


class Replay:
    """Forward- and reverse-mode derivatives of a :class:`~.wavefront.Wavefront`'s trees."""

    def __init__(self, wavefront: Wavefront):
        self.wavefront = wavefront
        self.fields = FIELDS if wavefront.lighting.glossy is not None else RAY_FIELDS  # the differentiated ones
        self.peak_lanes = 0  # the most rays held by the last replay's queues (all depths together)
        self.freeze = True  # replay recorded steps where the wavefront allows (False: trace every depth)
        self._frozen: dict = {}  # the frozen sweep steps, by name (_frozen_fn)
        self._unfrozen: set = set()  # the keys of the scene lobes whose adjoint step could not be recorded
        self._states: dict = {}  # the recordings' keys of this sweep, by (phase, last) (_state)

    def _step(self, scene, table, lobes, ray, queue, hits, depth: int, seed, last: bool):
        """The primal's own per-depth step (:meth:`.wavefront.Wavefront.step`, not replayed; ``hits``: the
        queue's stored intersection or None), outputs left lazy; returns each ray's contribution and the
        children."""
        wf = self.wavefront
        eye = (ray.maxt, ray.time, ray.wavelengths) if depth == 0 else None
        index_table = wf._shape_table(scene) if "shape_index" in wf.aovs else None
        contrib, _, parts, _, _ = wf.step(scene, table, lobes, queue, seed, dr.opaque(mi.UInt32, depth), depth, last,
                                          eye, index_table, evaluate=False, prelim=_prelim(hits))
        return contrib, parts

    def _children(self, scene, table, lobes, queue, seed, depth, level: int, eye, index_table) -> tuple:
        """The children of one depth (:meth:`.wavefront.Wavefront.step`'s, before compaction) and the
        queue's preliminary intersection (:func:`_stored`; None where surfaces hidden from a ray's kind are
        passed through, which :mod:`.visibility` intersects): what the primal sweep needs, the
        intersection so that the reverse step rebuilds the surfaces instead of intersecting again; the
        lighting is traced but never evaluated."""
        hits, vis = None, lobes.visibility
        if vis is None or not vis.skips:
            maxt, time, wavelengths = eye if level == 0 else (dr.inf, 0.0, mi.Ray3f().wavelengths)  # (step's ray)
            ray = mi.Ray3f(queue.o, queue.d, maxt, time, wavelengths)
            hits = lobes.intersector(scene).ray_intersect_preliminary(ray, level == 0)
        parts = self.wavefront.step(scene, table, lobes, queue, seed, depth, level, False, eye, index_table,
                                    evaluate=False, prelim=hits)[2]
        Queue = type(queue)
        if "pdf" not in Queue.DRJIT_STRUCT:  # (the children as the queue's type: without the glossy fields)
            parts = [(live, Queue(c.o, c.d, c.beta, c.slot, kind=c.kind)) for live, c in parts]
        return parts, None if hits is None else _stored(hits)

    def _levels(self, scene, table, lobes, ray, ids, seed):
        """The primal sweep, without derivatives: per depth the queue, each ray's sample index, the
        child links and the queue's intersection (:meth:`_children`; None at the last depth), recorded
        and replayed (:meth:`_frozen_fn`) where the forward's step may be."""
        wf = self.wavefront
        wf.foreign = wf.foreign_key.of(scene.shapes())  # (the scene may have changed since the last trace)
        if lobes.tracer is not None:
            lobes.tracer.prepare()
        vis = lobes.visibility
        # Without glossy rays the queues leave out the glossy pdf and parent position (never read then).
        Queue = _queue_type(mi.variant(), vis is not None and vis.kinds, "pdf" in self.fields)
        n = dr.width(ray)
        slot = dr.arange(mi.UInt32, n) if ids is None else mi.UInt32(ids)
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), slot)
        root = dr.arange(mi.UInt32, n)
        levels = []
        self._states.clear()  # (what keys them may have changed since the last sweep: params.update())
        children, inputs = self._children, (table, lobes)
        if self.freeze and wf.can_freeze(table, ray) and lobes.key not in wf._unfrozen:
            children, inputs = self._frozen_fn("children"), wf._frozen_inputs(table, lobes)
        index_table = wf._shape_table(scene) if "shape_index" in wf.aovs else None
        with dr.suspend_grad(), direct_calls.allowed():  # (no derivatives here: direct calls pay)
            for depth in range(wf.max_depth):
                if depth + 1 == wf.max_depth:  # the last depth has no children
                    levels.append((queue, root, [], None))
                    break
                eye = (ray.maxt, ray.time, ray.wavelengths) if depth == 0 else None
                parts, hits = children(scene, *inputs, queue, seed, dr.opaque(mi.UInt32, depth), wf.phase(depth),
                                       eye, index_table)
                dr.eval(parts, hits)  # in one kernel (the compaction would evaluate each child's mask apart)
                child, links, nxt = _next_level(parts, Queue, root)  # (the roots and links in its kernels)
                levels.append((queue, root, links, hits))
                if child is None:
                    break
                queue, root = child, nxt
        self.peak_lanes = sum(dr.width(q.o) for q, *_ in levels)
        return Queue, levels

    def _adjoint(self, scene, table, lobes, queue, root, hits, dL, below, seed, depth, level: int, last: bool, eye,
                 index_table):
        """One depth of the reverse sweep: re-run depth ``depth`` from its stored ``queue`` (and its
        intersection ``hits``, or None) with its floats as AD leaves, differentiate ``δL · contrib + Σ
        δqueue_{k+1} · children`` (``below``: the depth below's adjoint and the child links, None at the
        deepest depth) and return ``δqueue`` of this depth (nothing at depth 0: the eye rays are not
        differentiated, and leaving their gradients out leaves out of the kernel the derivatives of the
        whole depth with respect to the rays). The scene parameters accumulate their share. A function
        of its arguments alone, so that it can be recorded and replayed (:meth:`_frozen_fn`)."""
        with dr.resume_grad():
            q = _leaf_queue(type(queue), queue, self.fields)
            contrib, _, parts, _, _ = self.wavefront.step(scene, table, lobes, q, seed, depth, level, last, eye,
                                                          index_table, evaluate=False, prelim=_prelim(hits))
            objective = _dot(contrib, dr.gather(mi.Color3f, dL, root))
            if below is not None:
                adjoint, links = below
                for (_, child), (pos, live) in zip(parts, links, strict=True):
                    for f in self.fields:
                        value = getattr(child, f)
                        objective += _dot(value, dr.gather(type(value), adjoint[f], pos, live))
            if dr.grad_enabled(objective):
                dr.backward(objective, flags=KEEP_EDGES)
            return () if level == 0 else tuple(dr.grad(getattr(q, f)) for f in self.fields)

    def can_freeze(self, table: LightTable, ray: mi.Ray3f) -> bool:
        """Whether the reverse sweep may replay its recorded step: where the forward's may, and with at
        most :data:`~.lights.INLINE_LIGHTS` lights (more run an evaluated loop under the replay, whose
        recording Dr.Jit's dry run rejects on every call: it would record anew each time)."""
        return self.freeze and self.wavefront.can_freeze(table, ray) and len(table.groups) <= INLINE_LIGHTS

    def _state(self, scene, table, lobes, queue, seed, depth, level: int, last: bool) -> list:
        """:meth:`.wavefront.Wavefront.frozen_state`, made once per sweep and phase: it depends on the
        phase and on what the scene's BSDFs bake in (fixed during a sweep), and asking the BSDFs at
        every call cost 0.7 ms a call (15 calls a backward pass on the classic scene)."""
        key = (level, last)
        if key not in self._states:
            self._states[key] = self.wavefront.frozen_state(scene, table, lobes, queue, seed, depth, level, last)
        return self._states[key]

    def _frozen_fn(self, name: str):
        """:meth:`_children` or :meth:`_adjoint_run` (``name``: "children" or "run") as a frozen function
        (``dr.freeze``, which records an AD traversal too), keyed as the wavefront's own frozen step is;
        made on first use.
        Literal outputs are made computed (:func:`.wavefront._computed`): a zero gradient replayed as
        recorded would keep the recording's width."""
        if name not in self._frozen:
            ref = weakref.ref(self)
            if name == "children":  # (scene, table, lobes, queue, seed, depth, level, eye, index_table)
                self._frozen[name] = freeze(lambda *a: _computed(ref()._children(*a), a[3].slot),
                                            lambda *a: ref()._state(*a[:7], False), FROZEN_LIMIT)
            else:  # "run": (scene, table, lobes, run, dL, below, seed, eye, index_table)
                def state(scene, table, lobes, run, dL, below, seed, *_):
                    return [x for queue, _, _, depth, level, last, _ in run
                            for x in ref()._state(scene, table, lobes, queue, seed, depth, level, last)]

                self._frozen[name] = freeze(lambda *a: _computed(ref()._adjoint_run(*a), a[3][-1][0].slot), state,
                                            FROZEN_LIMIT)
        return self._frozen[name]

    def backward(self, scene, table, lobes, ray: mi.Ray3f, ids, seed, dL: mi.Color3f) -> None:
        """Accumulate ``δL`` (the adjoint of each tree's radiance) into the scene parameters' gradients,
        replaying recorded steps where :meth:`can_freeze` allows (else tracing every depth)."""
        wf = self.wavefront
        seed = dr.opaque(mi.UInt32, seed)
        ray = dr.detach(ray)
        _, levels = self._levels(scene, table, lobes, ray, ids, seed)
        index_table = wf._shape_table(scene) if "shape_index" in wf.aovs else None
        dL = dr.detach(dL)
        frozen = self.can_freeze(table, ray) and lobes.key not in self._unfrozen
        inputs = wf._frozen_inputs(table, lobes) if frozen else (table, lobes)

        def at(k: int) -> tuple:  # depth k's (queue, root, intersection, depth, phase, deepest, child links)
            return (levels[k][0], levels[k][1], levels[k][3], dr.opaque(mi.UInt32, k), wf.phase(k),
                    k + 1 == len(levels), levels[k][2])

        with _local_reductions():  # (the parameters' adjoints are traced by each depth's step)
            below = None  # (δqueue, child links) of the depth below
            depth = len(levels) - 1
            while depth >= 0:
                # Recorded, RUN depths a call (one traversal of the inputs for all); else one a call.
                top = max(depth - RUN + 1, 0) if frozen else depth
                eye = (ray.maxt, ray.time, ray.wavelengths) if top == 0 else None
                try:
                    if frozen:
                        run = tuple(at(k) for k in range(depth, top - 1, -1))
                        adjoint = self._frozen_fn("run")(scene, *inputs, run, dL, below, seed, eye, index_table)
                    else:
                        queue, root, hits, k, level, deepest, _ = at(depth)
                        adjoint = self._adjoint(scene, *inputs, queue, root, hits, dL, below, seed, k, level, deepest,
                                                eye, index_table)
                except RuntimeError as e:
                    if not frozen or "record" not in str(e):
                        raise
                    log.info("whitted: the adjoint step cannot be recorded for this scene (%s); tracing it at every "
                             "depth instead", str(e).splitlines()[0][:160])
                    self._unfrozen.add(lobes.key)
                    frozen, inputs = False, (table, lobes)
                    continue
                if top == 0:  # (no queue gradients; the parameters' share evaluated now, as at the other depths)
                    dr.eval()
                    break
                adjoint = dict(zip(self.fields, adjoint, strict=True))
                dr.eval(adjoint)
                below = (adjoint, levels[top - 1][2])
                for k in range(top, depth + 1):
                    levels[k] = None  # these depths' queues are no longer needed
                depth = top - 1

    def _adjoint_run(self, scene, table, lobes, run: tuple, dL, below, seed, eye, index_table):
        """Consecutive depths of the reverse sweep in one call, deepest first: :meth:`_adjoint` of each
        of ``run``'s depths (queue, root, intersection, depth, phase, deepest, child links), each from
        the ``δqueue`` of the one before (the first from ``below``); returns the last's."""
        adjoint = None
        for i, (queue, root, hits, depth, level, last, links) in enumerate(run):
            if adjoint is not None:
                adjoint = dict(zip(self.fields, adjoint, strict=True))
                dr.eval(adjoint)
                below = (adjoint, links)
            adjoint = self._adjoint(scene, table, lobes, queue, root, hits, dL, below, seed, depth, level, last,
                                    eye if i + 1 == len(run) else None, index_table)
        return adjoint

    def forward(self, scene, table, lobes, ray: mi.Ray3f, ids, seed) -> mi.Color3f:
        """The tangent of each tree's radiance, from the tangents set on the scene parameters."""
        seed = dr.opaque(mi.UInt32, seed)
        ray = dr.detach(ray)
        Queue, levels = self._levels(scene, table, lobes, ray, ids, seed)
        dL = dr.zeros(mi.Color3f, dr.width(ray))
        tangent = None  # the tangents of this depth's queue
        for depth, (queue, root, links, hits) in enumerate(levels):
            deepest = depth + 1 == len(levels)
            # Evaluated calls and loops: Dr.Jit 1.5 cannot forward-propagate into a symbolic call or loop
            # through the BSDFs' own arrays (their parameters), which it captures from outside.
            with (dr.resume_grad(), dr.scoped_set_flag(dr.JitFlag.SymbolicCalls, False),
                  dr.scoped_set_flag(dr.JitFlag.SymbolicLoops, False)):
                q = _leaf_queue(Queue, queue, self.fields)
                if tangent is not None:
                    for f in self.fields:
                        dr.set_grad(getattr(q, f), tangent[f])
                contrib, parts = self._step(scene, table, lobes, ray, q, hits, depth, seed, deepest)
                outputs = [contrib] + [getattr(child, f) for _, child in parts for f in self.fields]
                dr.forward_to(*outputs, flags=dr.ADFlag.ClearInterior)  # keeps the parameters' tangents
                dr.scatter_add(dL, dr.grad(contrib), root)
                if not deepest:
                    width = dr.width(levels[depth + 1][0].o)
                    tangent = {}
                    for f in self.fields:
                        t = dr.zeros(type(getattr(queue, f)), width)
                        for (live, child), (pos, _) in zip(parts, links, strict=True):
                            dr.scatter(t, dr.grad(getattr(child, f)), pos, live)
                        tangent[f] = t
                dr.eval(dL, tangent)
        return dL


class TraceArgs:
    """The arguments of a batch's replay ``(scene, table, lobes, ray, ids, seed)``, held as they are:
    ``dr.custom`` copies the PyTrees among its arguments, and a copy of the light table and the lobes
    is a new pair to the replay's recordings (keyed per pair), so each call would record anew."""

    __slots__ = ("values",)

    def __init__(self, *values):
        self.values = values


class TreeOp(dr.CustomOp):
    """A batch's radiance as a function of the scene parameters (``params``: the attached ones)."""

    def eval(self, replay: Replay, trace_args: TraceArgs, L: mi.Color3f, params: dict, state=None):
        # ``state``: (time strata, the batch's stratum) in a moving scene, else None
        self.replay, self.trace_args, self.state = replay, trace_args.values, state
        return mi.Color3f(L)

    def forward(self):
        raise RuntimeError("whitted: forward-mode derivatives go through the integrator's render_forward "
                           "(mi.render's forward mode calls it)")

    def backward(self):
        if self.state is not None:
            strata, k = self.state
            strata.enter(k)
        self.replay.backward(*self.trace_args, self.grad_out())

    def name(self):
        return "WhittedTree"


def attached(params) -> dict:
    """The parameters of ``params`` (``mi.SceneParameters`` or a dict) with derivatives enabled."""
    items = params.items() if params is not None else ()
    return {k: v for k, v in items if dr.is_diff_v(v) and dr.grad_enabled(v)}
