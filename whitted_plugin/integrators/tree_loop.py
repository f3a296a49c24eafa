"""The ray tree walked depth first, one sample's subtree per lane, in one symbolic loop.

The breadth-first wavefront (:mod:`.wavefront`) pays per depth: a compaction that reads the
queue's size back, kernel launches, and the bottom-up gathers. Here only the glossy-spawning depths
before the last one (none without glossy rays) stay wavefront steps. From the *root depth* on (the eye
rays', or the last glossy-spawning depth's), each lane takes one ray of that depth: its own step, then
one ``dr.while_loop`` that walks its subtree depth first with :meth:`.Wavefront.step` (unevaluated) as
the body at a per-lane depth, all in one kernel. The pending children wait on a per-lane stack in
local memory (``dr.alloc_local``): a hit continues with its first live child and pushes the others,
in reverse, so that they come back in the order the wavefront lists them; a leaf pops the next one.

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
import logging
import weakref

import drjit as dr
import mitsuba as mi

from .lights import LightTable
from .lobes import DELTA, Node, SceneLobes, has_any
from .wavefront import TraceResult, Wavefront, _computed, _Level, _next_level, _queue_type, freeze, summed

log = logging.getLogger("whitted_plugin")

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
    slot, glossy pdf and parent position, and its kind)."""
    fields = {"o": mi.Point3f, "d": mi.Vector3f, "beta": mi.Color3f, "depth": mi.UInt32}
    if glossy:  # glossy children have slots of their own (their random numbers), and MIS weights
        fields |= {"slot": mi.UInt32, "pdf": mi.Float, "ref": mi.Point3f}
    if kinds:
        fields["kind"] = mi.UInt32
    return type(f"Entry_{variant}{'_glossy' if glossy else ''}{'_kinds' if kinds else ''}", (),
                {"DRJIT_STRUCT": fields})


class TreeLoop:
    """Traces the Whitted ray tree with a :class:`.Wavefront`'s step, its generic depths in one loop."""

    def __init__(self, wavefront: Wavefront, schedule: str = "auto"):
        self.wavefront = wavefront
        self.schedule = schedule  # the ``schedule`` setting: auto, wavefront or loop
        self._frozen = None  # the frozen walk, made on first use
        self._told: set = set()  # the fallbacks already logged (by reason)

    def tracer(self, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f):
        """What traces these trees under :attr:`schedule`: this loop, or the wavefront where the schedule
        is ``wavefront``, where ``auto`` prefers it, or where the loop cannot (said once per reason)."""
        if self.schedule == "wavefront":
            return self.wavefront
        why = self.unsupported(table, lobes, ray)
        if why is not None:
            if self.schedule == "loop" and why not in self._told:
                self._told.add(why)
                log.info("whitted: schedule 'loop' falls back to the wavefront for %s", why)
            return self.wavefront
        return self

    def root_depth(self) -> int:
        """The depth whose step the walk begins with (:meth:`walk`): the last one whose Python-side choices
        differ from the generic depths' (0, the eye rays, or the last glossy-spawning depth)."""
        glossy = self.wavefront.lighting.glossy
        root = 0
        while glossy is not None and glossy.at(root + 1):
            root += 1
        return root

    def capacity(self, lobes: SceneLobes) -> int:
        """Stack entries a lane needs: the root's children but one, then fanout - 1 siblings per depth."""
        wf, root = self.wavefront, self.root_depth()
        glossy = wf.lighting.glossy
        at_root = fanout(lobes) + (glossy.count if glossy is not None and glossy.at(root) else 0)
        return max(1, max(0, at_root - 1) + max(0, fanout(lobes) - 1) * max(0, wf.max_depth - 2 - root))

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
        if self.root_depth() + 1 >= self.wavefront.max_depth:
            return "no depth past the eye rays and the glossy depths"
        if self.capacity(lobes) > MAX_STACK:
            return f"a stack of {self.capacity(lobes)} entries (max_depth {self.wavefront.max_depth})"
        return None

    def trace(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, ray: mi.Ray3f, seed: int,
              ids: mi.UInt32 | None = None, progress=None) -> TraceResult:
        """As :meth:`.Wavefront.trace` (same arguments, the same image bit for bit), for trees that
        :meth:`unsupported` accepts: the wavefront's steps before :meth:`root_depth`, then :meth:`walk`, one
        kernel from the root depth's step to the leaves (recorded once and replayed where the step may be)."""
        wf = self.wavefront
        frozen = wf.can_freeze(table, ray) and lobes.key not in wf._unfrozen
        try:
            return self._trace(scene, table, lobes, ray, seed, ids, progress, frozen)
        except RuntimeError as e:
            if not frozen or "record" not in str(e):
                raise
            # As in Wavefront.trace: a scene whose arrays a recording cannot take is traced anew at
            # every frame (same image, slower small frames). Said once per scene, as info.
            log.info("whitted: the tree walk cannot be recorded for this scene (%s); tracing it anew instead",
                     str(e).splitlines()[0][:160])
            wf._unfrozen.add(lobes.key)
            return self._trace(scene, table, lobes, ray, seed, ids, progress, False)

    def _trace(self, scene, table, lobes, ray, seed, ids, progress, frozen: bool) -> TraceResult:
        """:meth:`trace`, with the recorded step and walk where ``frozen``."""
        wf = self.wavefront
        n = dr.width(ray)
        seed = dr.opaque(mi.UInt32, seed)
        vis = lobes.visibility
        Queue = _queue_type(mi.variant(), vis is not None and vis.kinds)
        slot = dr.arange(mi.UInt32, n) if ids is None else mi.UInt32(ids)
        queue = Queue(ray.o, ray.d, dr.full(mi.Color3f, 1.0, n), slot)
        step, args_in = (wf.frozen_step(), wf._frozen_inputs(table, lobes)) if frozen else (wf.step, (table, lobes))
        index_table = wf._shape_table(scene) if "shape_index" in wf.aovs else None
        eye = (ray.maxt, ray.time, ray.wavelengths)
        levels: list[_Level] = []
        first_hit = None
        for depth in range(self.root_depth()):  # the glossy-spawning depths before the walk's
            contrib, cast, parts, hits, _ = step(scene, *args_in, queue, seed, dr.opaque(mi.UInt32, depth),
                                                 wf.phase(depth), False, eye if depth == 0 else None, index_table)
            first_hit = hits if depth == 0 else first_hit
            queue, links = _next_level(parts, Queue)
            levels.append(_Level(contrib, cast, links))
            del parts
            if progress is not None:
                progress((depth + 1) / wf.max_depth)
            if queue is None:
                break
        if queue is not None:
            walk = self.frozen_walk() if frozen else self.walk
            L, rays, hits = walk(scene, *args_in, queue, seed, self.root_depth(), eye if not levels else None,
                                 index_table)
            dr.eval(L, rays, hits)
            first_hit = hits if not levels else first_hit
            levels.append(_Level(L, rays, []))
        if progress is not None:
            progress(1.0)

        return summed(levels, first_hit)  # bottom-up over the wavefront's depths, as Wavefront.trace sums them

    def frozen_walk(self):
        """:meth:`walk` recorded once per scene and input layout and replayed (``dr.freeze``), keyed as the
        wavefront's frozen step is (:meth:`.Wavefront.frozen_state`); the collector is held off while it
        runs, for the reason given there."""
        if self._frozen is None:
            ref = weakref.ref(self)

            def state(scene, table, lobes, queue, seed, root, *rest):
                return ref().wavefront.frozen_state(scene, table, lobes, queue, seed, None, root, False)

            self._frozen = freeze(lambda *args: _computed(ref().walk(*args), args[3].slot), state, 8)
        return self._frozen

    def walk(self, scene: mi.Scene, table: LightTable, lobes: SceneLobes, queue, seed: mi.UInt32, root: int,
             eye=None, index_table: mi.Float | None = None):
        """The trees below ``queue``'s rays, of depth ``root`` (eye rays: ``eye``, as :meth:`.Wavefront.step`
        takes it): the root's step, then one symbolic loop over the deeper rays, unevaluated. Returns
        each root's total radiance and rays cast, and the step's first-hit values (None past depth 0)."""
        wf = self.wavefront
        n = dr.width(queue.o)
        vis = lobes.visibility
        kinds = vis is not None and vis.kinds
        glossy = wf.lighting.glossy is not None
        Queue = _queue_type(mi.variant(), kinds)
        Entry = _entry_type(mi.variant(), glossy, kinds)
        level = wf.phase(root + 1)
        k_max = fanout(lobes)
        cap = self.capacity(lobes)
        stack = dr.alloc_local(Entry, cap)
        acc = dr.alloc_local(mi.Color3f, wf.max_depth - root)

        def entry(ray, depth, slot) -> Entry:
            e = Entry()
            e.o, e.d, e.beta, e.depth = ray.o, ray.d, ray.beta, depth
            if glossy:
                e.slot, e.pdf, e.ref = slot, ray.pdf, ray.ref
            if kinds:
                e.kind = ray.kind
            return e

        def branch(parts, depth, nxt, sp, stack):
            """The first live child of ``parts`` (else ``nxt``), the later live ones pushed in reverse, so
            that they come back in order."""
            found = dr.zeros(mi.Bool, n)
            deeper = depth + 1 < wf.max_depth
            for live, child in reversed(parts):
                live &= deeper
                push = live & found & (sp < cap)  # (cap bounds it already: a guard against a miscount)
                stack.write(nxt, sp, push)
                sp += dr.select(push, 1, 0)
                nxt = dr.select(live, entry(child, depth + 1, child.slot), nxt)
                found |= live
            return nxt, found, sp, stack

        def fold(acc, run, r, e):
            """acc[k - 1] += acc[k] for k = r .. e, deepest first (``run`` is acc[r])."""
            def body(acc, run, k):
                run = acc.read(k - 1) + run
                acc.write(run, k - 1)
                return acc, run, k - 1

            acc, run, _ = dr.while_loop((acc, run, r), lambda acc, run, k: k >= e, body, label="whitted_tree_fold")
            return acc, run

        def body(ray, sp, stack, acc, L, rays, active):
            slot = ray.slot if glossy else queue.slot
            q = Queue(ray.o, ray.d, ray.beta, slot, ray.pdf if glossy else None, ray.ref if glossy else None,
                      ray.kind if kinds else None)
            contrib, cast, parts, _, _ = wf.step(scene, table, lobes, q, seed, ray.depth, level, False, evaluate=False)
            if len(parts) > k_max:
                raise RuntimeError(f"whitted: a hit spawned {len(parts)} children, the stack counted {k_max}")
            rays += cast
            r = ray.depth - root
            acc.write(contrib, r)
            nxt, found, sp, stack = branch(parts, ray.depth, ray, sp, stack)
            popped = ~found & (sp > 0)
            sp -= dr.select(popped, 1, 0)
            nxt = dr.select(popped, stack.read(dr.select(popped, sp, 0), popped), nxt)
            more = found | popped
            acc, run = fold(acc, contrib, r, dr.maximum(dr.select(more, nxt.depth - root, 0), 1))
            return nxt, sp, stack, acc, dr.select(more, L, run), rays, more

        depth = dr.opaque(mi.UInt32, root)
        contrib, rays, parts, hits, _ = wf.step(scene, table, lobes, queue, seed, depth, wf.phase(root), False, eye,
                                                index_table, evaluate=False)
        acc.write(contrib, 0)
        here = entry(queue, dr.full(mi.UInt32, root, n), queue.slot)
        nxt, found, sp, stack = branch(parts, here.depth, here, dr.zeros(mi.UInt32, n), stack)
        state = (nxt, sp, stack, acc, mi.Color3f(contrib), rays, found)
        _, _, _, _, L, rays, _ = dr.while_loop(state, lambda *s: s[-1], body, label="whitted_tree_loop")
        return L, rays, hits
