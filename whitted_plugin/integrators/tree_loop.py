"""The ray tree walked depth first, one sample's subtree per lane, in one symbolic loop.

The breadth-first wavefront (:mod:`.wavefront`) pays per depth: a compaction that reads the
queue's size back, a kernel launch, and the bottom-up gathers. Here the depths that need the
wavefront's Python-side choices (the eye rays with their first-hit values, the glossy-spawning
hits) still run as wavefront steps; from the first generic depth on, each lane of one
``dr.while_loop`` takes one live ray of that depth and walks its subtree depth first, with
:meth:`.Wavefront.step` (unevaluated) as the loop body at a per-lane depth. The pending children
wait on a per-lane stack in local memory (``dr.alloc_local``): a hit continues with its first
live child and pushes the others, in reverse, so that they come back in the order the wavefront
lists them; a leaf pops the next one.

The sums are the wavefront's, bit for bit: a node's total is ``((contrib + L(c1)) + L(c2)) + ...``
over its live children in order. A per-depth accumulator ``acc[r]`` holds the open node of
relative depth ``r`` (its contribution plus its finished children); when the walk moves from depth
``r`` to an entry of depth ``e <= r`` (or ends, ``e = 0``), the subtrees below are finished and
folded deepest first, ``acc[k - 1] += acc[k]`` for ``k = r .. max(e, 1)``. Random numbers are keyed
by (sample, depth), so every node sees the numbers it sees in the wavefront.

What the loop cannot do falls back to the wavefront (:meth:`TreeLoop.unsupported`).
"""

from __future__ import annotations

import functools
import gc
import weakref

import drjit as dr
import mitsuba as mi

from .lights import LightTable
from .lobes import DELTA, Node, SceneLobes, has_any
from .wavefront import TraceResult, Wavefront, _computed, _Level, _next_level, _queue_type

SCHEDULES = ("auto", "wavefront", "loop")
# The most stack entries a lane may hold (local memory grows with max_depth x children per hit;
# max_depth -1 would need thousands): beyond this the wavefront traces the tree.
MAX_STACK = 64


def _tree_lobes(node: Node) -> int:
    """How many lobes :func:`.lobes._expand` lists for an expanded BSDF tree."""
    if node.kind == "leaf":
        return sum(1 for k in range(node.bsdf.component_count()) if has_any(node.bsdf.flags(k), DELTA))
    if node.kind == "blend":
        return _tree_lobes(node.nested[0]) + _tree_lobes(node.nested[1])
    return _tree_lobes(node.nested[0])


def fanout(lobes: SceneLobes) -> int:
    """Children per hit at a generic depth: one per delta lobe slot, and the pass-through ray."""
    slots = max([len(lobes.components)] + [_tree_lobes(tree) for _, tree in lobes.expanded])
    return slots + (1 if lobes.null else 0)


@functools.cache
def _entry_type(variant: str, glossy: bool, kinds: bool) -> type:
    """A pending child on a lane's stack: its ray, throughput and depth (and, where they matter, its
    glossy pdf and parent position, and its kind)."""
    fields = {"o": mi.Point3f, "d": mi.Vector3f, "beta": mi.Color3f, "depth": mi.UInt32}
    if glossy:
        fields |= {"pdf": mi.Float, "ref": mi.Point3f}
    if kinds:
        fields["kind"] = mi.UInt32
    return type(f"Entry_{variant}{'_glossy' if glossy else ''}{'_kinds' if kinds else ''}", (),
                {"DRJIT_STRUCT": fields})


class TreeLoop:
    """Traces the Whitted ray tree with a :class:`.Wavefront`'s step, its generic depths in one loop."""

    def __init__(self, wavefront: Wavefront):
        self.wavefront = wavefront
        self._frozen = None  # the frozen walk, made on first use

    def start(self) -> int:
        """The first depth the loop walks: the first one past the eye rays and the glossy-spawning depths."""
        glossy = self.wavefront.lighting.glossy
        s = 1
        while glossy is not None and glossy.at(s):
            s += 1
        return s

    def capacity(self, lobes: SceneLobes) -> int:
        """Stack entries a lane needs: each depth below the start leaves at most fanout - 1 siblings."""
        return max(1, (fanout(lobes) - 1) * (self.wavefront.max_depth - 1 - self.start()))

    def unsupported(self, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f) -> str | None:
        """Why the loop cannot trace these trees (None: it can): a backend without symbolic loops,
        gradients through the rays, a light that samples eagerly (its evaluated loop cannot nest in a
        symbolic one), holdouts (their alpha share is summed by the wavefront), no generic depth, or
        a stack larger than :data:`MAX_STACK`."""
        if not dr.is_jit_v(mi.Float):
            return "a scalar variant"
        if dr.grad_enabled(ray.o, ray.d):
            return "gradients through the rays"
        if table.eager:
            return "a light that samples eagerly"
        if lobes.visibility is not None and lobes.visibility.holdout:
            return "holdouts"
        if self.start() >= self.wavefront.max_depth:
            return "no depth past the eye rays and the glossy depths"
        if self.capacity(lobes) > MAX_STACK:
            return f"a stack of {self.capacity(lobes)} entries (max_depth {self.wavefront.max_depth})"
        return None

    def trace(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f, seed: int,
              ids: mi.UInt32 | None = None, progress=None) -> TraceResult:
        """As :meth:`.Wavefront.trace` (same arguments, the same image bit for bit), for trees that
        :meth:`unsupported` accepts: the wavefront's steps up to :meth:`start`, then the loop."""
        wf = self.wavefront
        n = dr.width(ray)
        seed = dr.opaque(mi.UInt32, seed)
        vis = lobes.visibility
        Queue = _queue_type(mi.variant(), vis is not None and vis.kinds)
        slot = dr.arange(mi.UInt32, n) if ids is None else mi.UInt32(ids)
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), slot)
        frozen = wf.can_freeze(table, ray) and lobes.key not in wf._unfrozen
        step, args_in = (wf.frozen_step(), wf._frozen_inputs(table, lobes)) if frozen else (wf.step, (table, lobes))
        index_table = wf._shape_table(scene) if "shape_index" in wf.aovs else None
        start = self.start()
        levels: list[_Level] = []
        first_hit = None
        for depth in range(start):
            eye = (ray.maxt, ray.time, ray.wavelengths) if depth == 0 else None
            contrib, cast, parts, hits, _ = step(scene, *args_in, queue, seed, dr.opaque(mi.UInt32, depth),
                                                 wf.phase(depth), False, eye, index_table)
            if depth == 0:
                first_hit = hits
            queue, links = _next_level(parts, Queue)
            levels.append(_Level(contrib, cast, links))
            del parts
            if progress is not None:
                progress((depth + 1) / wf.max_depth)
            if queue is None:
                break
        if queue is not None:
            walk = self.frozen_walk() if frozen else self.walk
            L, rays = walk(scene, *args_in, queue, seed, start)
            dr.eval(L, rays)
            levels.append(_Level(L, rays, []))
        if progress is not None:
            progress(1.0)

        # Bottom-up over the wavefront's depths, as Wavefront.trace sums them.
        L, rays = levels[-1].contrib, levels[-1].cast
        for level in reversed(levels[:-1]):
            L_up, rays_up = level.contrib, level.cast
            for pos, live in level.links:
                L_up += dr.gather(mi.Color3f, L, pos, live)
                rays_up += dr.gather(mi.UInt32, rays, pos, live)
            L, rays = L_up, rays_up
            dr.eval(L, rays)
        valid, t, normal, albedo, position, uv, emission, index = first_hit
        return TraceResult(L=L, valid=valid, depth=t, normal=normal, albedo=albedo, rays=rays, position=position,
                           uv=uv, emission=emission, shape_index=index)

    def frozen_walk(self):
        """:meth:`walk` recorded once per scene and input layout and replayed (``dr.freeze``), keyed as the
        wavefront's frozen step is (:meth:`.Wavefront.frozen_state`); the collector is held off while it
        runs, for the reason given there."""
        if self._frozen is None:
            ref = weakref.ref(self)
            frozen = dr.freeze(lambda *args: _computed(ref().walk(*args), args[3].slot),
                               state_fn=lambda scene, table, lobes, queue, seed, start: ref().wavefront.frozen_state(
                                   scene, table, lobes, queue, seed, None, start, False),
                               limit=8, warn_after=8)

            def without_collection(*args):
                enabled = gc.isenabled()
                gc.disable()
                try:
                    return frozen(*args)
                finally:
                    if enabled:
                        gc.enable()

            self._frozen = without_collection
        return self._frozen

    def walk(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, queue, seed: mi.UInt32, start: int):
        """The totals (radiance, rays cast) of the subtrees rooted at ``queue``'s rays, of depth ``start``."""
        wf = self.wavefront
        n = dr.width(queue.o)
        vis = lobes.visibility
        kinds = vis is not None and vis.kinds
        glossy = wf.lighting.glossy is not None
        Queue = _queue_type(mi.variant(), kinds)
        Entry = _entry_type(mi.variant(), glossy, kinds)
        level = wf.phase(start)
        k_max = fanout(lobes)
        stack = dr.alloc_local(Entry, self.capacity(lobes))
        acc = dr.alloc_local(mi.Color3f, wf.max_depth - start)
        slot = queue.slot

        def fold(acc, run, r, e):
            """acc[k - 1] += acc[k] for k = r .. e, deepest first (``run`` is acc[r])."""
            def body(acc, run, k):
                run = acc.read(k - 1) + run
                acc.write(run, k - 1)
                return acc, run, k - 1

            acc, run, _ = dr.while_loop((acc, run, r), lambda acc, run, k: k >= e, body, label="whitted_tree_fold")
            return acc, run

        def body(ray, depth, sp, stack, acc, L, rays, active):
            q = Queue(ray.o, ray.d, ray.beta, slot, ray.pdf if glossy else None, ray.ref if glossy else None,
                      ray.kind if kinds else None)
            contrib, cast, parts, _, _ = wf.step(scene, table, lobes, q, seed, depth, level, False, evaluate=False)
            if len(parts) > k_max:
                raise RuntimeError(f"whitted: a hit spawned {len(parts)} children, the stack counted {k_max}")
            rays += cast
            r = depth - start
            acc.write(contrib, r)
            deeper = depth + 1 < wf.max_depth
            # The first live child is walked next; the later ones are pushed in reverse, so that
            # they come back in order.
            nxt = ray
            found = dr.zeros(mi.Bool, n)
            for live, child in reversed(parts):
                live &= deeper
                stack.write(nxt, sp, live & found)
                sp += dr.select(live & found, 1, 0)
                entry = Entry()
                entry.o, entry.d, entry.beta, entry.depth = child.o, child.d, child.beta, depth + 1
                if glossy:
                    entry.pdf, entry.ref = child.pdf, child.ref
                if kinds:
                    entry.kind = child.kind
                nxt = dr.select(live, entry, nxt)
                found |= live
            popped = ~found & (sp > 0)
            sp -= dr.select(popped, 1, 0)
            top = stack.read(dr.select(popped, sp, 0), popped)
            nxt = dr.select(popped, top, nxt)
            more = found | popped
            e = dr.select(more, nxt.depth - start, 0)
            acc, run = fold(acc, contrib, r, dr.maximum(e, 1))
            L = dr.select(more, L, run)
            ray = dr.select(more, nxt, ray)
            return ray, dr.select(more, nxt.depth, depth), sp, stack, acc, L, rays, more

        first = Entry()
        first.o, first.d, first.beta, first.depth = queue.o, queue.d, queue.beta, dr.full(mi.UInt32, start, n)
        if glossy:
            first.pdf, first.ref = queue.pdf, queue.ref
        if kinds:
            first.kind = queue.kind
        state = (first, first.depth, dr.zeros(mi.UInt32, n), stack, acc, dr.zeros(mi.Color3f, n),
                 dr.zeros(mi.UInt32, n), dr.full(mi.Bool, True, n))
        *_, L, rays, _ = dr.while_loop(state, lambda *s: s[-1], body, label="whitted_tree_loop")
        return L, rays
