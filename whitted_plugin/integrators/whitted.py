"""The ``whitted`` integrator plugin."""

from __future__ import annotations

import logging

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import settings
from ..sampling import AdaptivePattern, FrameStats, pattern_for
from ..untraversed import Holder, held
from . import direct_calls, small_scene, visibility
from .adjoint import Replay, TraceArgs, TreeOp, attached
from .film import aov_channel_names, aov_values
from .frame import render_frame, widen
from .glossy import Glossy, resolve_depth, spawns_glossy
from .glossy import notes as glossy_notes
from .light_buffer import LightBuffer
from .lights import Lighting, LightTable, build_light_table
from .lobes import SceneLobes, scene_lobes, surface_key
from .motion import Motion, TimeStrata
from .tree_loop import TreeLoop
from .wavefront import TraceResult, Wavefront

log = logging.getLogger("whitted_plugin")

_DOC_HEAD = r"""
Whitted ray tracer (:monosp:`whitted`)
--------------------------------------

"""

_DOC_TAIL = r"""

The ray tree is deterministic: at a surface that both reflects and transmits, both rays are
traced with their weights, with no Russian roulette and no random lobe choice; every light is
sampled at every shaded point. Delta lobes (mirrors, dielectrics, cut-outs) spawn rays; smooth
lobes are lit by shadow rays, and the rough (glossy) lobes of the first ``glossy_depth`` hits also
spawn ``glossy_samples`` stratified rays, combined with the shadow rays by multiple importance
sampling (:mod:`whitted_plugin.integrators.glossy`). Only live branches cost time: by default
(``schedule``) each lane walks its sample's tree depth first in one symbolic loop
(:mod:`whitted_plugin.integrators.tree_loop`), else the tree is traced breadth first over a compacted
queue of live rays; both give the same image bit for bit.

``render()`` renders through the sampling pattern of ``aa`` (:mod:`whitted_plugin.sampling`) and
also takes ``progress(fraction) -> stop?``; ``sample()`` (what Mitsuba's ``aov``, ``moment`` and
the like call) traces the same trees, keyed by numbers drawn from the sampler it is given. Both go
through :meth:`trace`.
"""


# max_depth = -1: the tree is traced until no ray is alive, but never deeper than this (a ray
# between two parallel mirrors lives forever).
UNLIMITED_DEPTH = 1024


def seed_value(seed) -> int:
    """A render seed given as a Python int or a Dr.Jit / Mitsuba scalar (``mi.UInt32(3)``)."""
    if isinstance(seed, (int, np.integer)):
        return int(seed)
    if dr.is_array_v(seed) and dr.width(seed) == 1:
        return int(np.asarray(seed.numpy()).ravel()[0])
    raise TypeError(f"whitted: the seed must be an integer, got {type(seed).__name__}")


def sample_ids(sampler: mi.Sampler) -> mi.UInt32:
    """Per-lane keys for the tree's random numbers, drawn from ``sampler`` (two draws, 24 bits each)."""
    a = mi.UInt32(sampler.next_1d() * 16777216.0)
    b = mi.UInt32(sampler.next_1d() * 16777216.0)
    return a ^ (b << 8)


class _Held(Holder):
    """The integrator's state and per-scene caches, kept out of Dr.Jit's traversal: a frozen function
    that takes the scene (the wavefront's replayed step) traverses its integrator's attributes on
    every call (the caches, with every shape, BSDF and emitter again, made each call a millisecond
    longer; the settings and stats half a millisecond more; the backward replays 15 steps a frame).
    See :mod:`whitted_plugin.untraversed`."""

    table: LightTable | None = None
    lobes: SceneLobes | None = None


def _blank(n: int, aovs) -> TraceResult:
    """A trace result of ``n`` samples that saw nothing: zero radiance, alpha and rays, zero ``aovs``."""
    zeros = {"depth": mi.Float, "normal": mi.Vector3f, "albedo": mi.Color3f, "position": mi.Point3f,
             "uv": mi.Vector3f, "emission": mi.Color3f, "shape_index": mi.Float}
    return TraceResult(L=dr.zeros(mi.Color3f, n), valid=dr.zeros(mi.Bool, n), rays=dr.zeros(mi.UInt32, n),
                       **{k: dr.zeros(t, n) if k in aovs else None for k, t in zeros.items()})


def define() -> type:
    """Define the integrator class for the active Mitsuba variant."""

    class WhittedIntegrator(mi.SamplingIntegrator):
        config = held("config")
        pattern = held("pattern")
        wavefront = held("wavefront")
        stats = held("stats")
        motion = held("motion")
        replay = held("replay")
        tree = held("tree")
        light_buffer = held("light_buffer")

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self._held = _Held()  # the state below, and the scene's light table and lobes
            if not mi.is_rgb:
                raise ValueError(f"whitted: the integrator traces RGB colour; variant {mi.variant()} is not "
                                 "supported (use llvm_ad_rgb or cuda_ad_rgb)")
            self.config = settings.parse_properties(props)
            c = self.config
            self.pattern = pattern_for(c)
            depth = UNLIMITED_DEPTH if c.max_depth == -1 else c.max_depth
            glossy = Glossy(resolve_depth(c.glossy_depth, c.shading), c.glossy_samples, depth, c.shading == "classic",
                            c.min_weight)
            lighting = Lighting(c.shading, c.shadows, max_segments=max(2 * depth, 8), glossy=glossy)
            self.wavefront = Wavefront(depth, lighting, c.ambient, c.hide_emitters, c.aovs, c.min_weight)
            self.tree = TreeLoop(self.wavefront, c.schedule)  # the scheduler of the trees (schedule)
            self.stats = FrameStats()  # what the last render() cost
            self.motion: Motion | None = None  # what moves during the shutter (motion.attach)
            self.replay = Replay(self.wavefront)  # the derivatives (render_forward, render_backward)
            # The shadow cache (:mod:`.light_buffer`), for opaque shadows: measured slower than the scene's
            # ray_test in every scene tried, so no setting; the bench's light buffer item sets it before
            # the first render (the light table takes it when it is built).
            self.light_buffer = False
            # Small scenes' rays intersected in the kernel, without Embree (:mod:`.small_scene`): no setting
            # (it only ever measured faster where it applies); the bench turns it off to compare.
            self.small_scene = True

        def aov_names(self):
            return aov_channel_names(self.config.aovs)

        def light_table(self, scene: mi.Scene) -> LightTable:
            """The scene's shadow-sample table, rebuilt when the scene's emitters change.

            Keyed by the emitters themselves, which the table holds (so their identities cannot be
            reused by other objects meanwhile), and by the values it was built with.
            """
            emitters = list(scene.emitters())
            key = (tuple(id(e) for e in emitters), self.config.area_samples, self.config.shading)
            if self._held.table is None or self._held.table.key != key:
                self._held.table = build_light_table(emitters, self.config.area_samples,
                                                     self.config.shading == "physical")
                self._held.table.key = key
                if self.light_buffer and self.config.shadows == "opaque":
                    self._held.table.buffer = LightBuffer(self._held.table)
            return self._held.table

        def scene_lobes(self, scene: mi.Scene) -> SceneLobes:
            """The scene's delta lobes and composites, rebuilt when its surfaces change (keyed by the
            shapes, which the result holds, their BSDFs and the BSDFs' lobes: :func:`.lobes.surface_key`),
            with its visibility flags and its small-scene tracer. What is approximated is logged once."""
            shapes = list(scene.shapes())
            key = (surface_key(shapes), self.small_scene)
            if self._held.lobes is None or self._held.lobes.key != key:
                self._held.lobes = scene_lobes(scene)
                self._held.lobes.key, self._held.lobes.shapes = key, shapes
                self._held.lobes.visibility = visibility.build(scene, self.config)
                self._held.lobes.tracer = small_scene.build(scene) if self.small_scene else None
                for note in self._held.lobes.notes:
                    # Instances hide their BSDFs, so that note is a possibility, not a finding: info only.
                    (log.info if "instances" in note else log.warning)("whitted: %s", note)
            return self._held.lobes

        def memory_budget(self, scene: mi.Scene) -> float:
            """The budget the passes are planned with: ``memory_budget``, divided by the glossy rays'
            fan-out (a tree's widest depth holds up to ``glossy.fanout`` times the eye rays) where
            the scene has BSDFs that spawn them."""
            glossy = self.wavefront.lighting.glossy
            if glossy is None or not any(spawns_glossy(b) for b in self.scene_lobes(scene).bsdfs):
                return self.config.memory_budget
            return self.config.memory_budget / glossy.fanout

        @property
        def approximations(self) -> list[str]:
            """What the last scene rendered needed approximated (names the plugin and what), and what its
            rough lobes got (glossy rays or shadow rays only)."""
            if self._held.lobes is None:
                return []
            return list(self._held.lobes.notes) + glossy_notes(self._held.lobes.bsdfs, self.wavefront.lighting.glossy)

        @property
        def last_ray_count(self) -> int:
            """Rays cast by the last render() call."""
            return self.stats.rays

        def trace(self, scene: mi.Scene, ray: mi.Ray3f, seed: int = 0, ids=None, progress=None):
            """Trace a batch of rays; returns a :class:`~.wavefront.TraceResult` (radiance, alpha, AOVs, rays).

            ``ids`` key each tree's random numbers (default: the lane index); ``progress(fraction)``,
            when given, is called after each depth of the tree.
            """
            table, lobes = self.light_table(scene), self.scene_lobes(scene)
            self.wavefront.foreign = self.wavefront.foreign_key.of(lobes.shapes)
            if lobes.tracer is not None:
                lobes.tracer.prepare()
            if table.buffer is not None:
                table.buffer.begin(scene)
            return self.tree.tracer(table, lobes, ray).trace(scene, table, lobes, ray, seed, ids, progress)

        def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True, progress=None):
            """Render the frame (Mitsuba's ``Integrator.render``, plus ``progress(fraction) -> stop?``).

            Raises :class:`~whitted_plugin.errors.RenderCancelled` when ``progress`` returned true,
            after the pass that was running.
            """
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            seed = seed_value(seed)
            spp = int(spp) or sensor.sampler().sample_count()
            self.stats = FrameStats()
            with dr.suspend_grad(), direct_calls.allowed():
                def trace(rays, ids, on_depth):
                    return self.trace(scene, mi.Ray3f(rays), seed, ids, on_depth)

                strata = TimeStrata(scene, self.motion, self.config.time_samples) if self.motion else None
                image = self._frame(scene, trace, sensor, seed, spp, progress, develop, strata)
                if evaluate:
                    dr.eval(image)
                return image

        def render_forward(self, scene, params=None, sensor=0, seed=0, spp=0):
            """The image's tangent from the tangents set on ``params`` (Mitsuba's ``render_forward``)."""
            leaves = []

            def attach(L, trace_args):
                # Each batch's tangent δL, computed now (a CustomOp's forward runs inside an isolated AD
                # scope that the parameters' edges lie outside of), rides on a zero-valued leaf.
                dL = self.replay.forward(*trace_args)
                leaf = dr.zeros(mi.Color3f, dr.width(L))
                dr.enable_grad(leaf)
                dr.set_grad(leaf, dL)
                leaves.append(leaf)
                return L + leaf

            with dr.resume_grad():
                image, _ = self._attached_frame(scene, params, sensor, seed, spp, attach)
                dr.enqueue(dr.ADMode.Forward, leaves)
                dr.traverse(dr.ADMode.Forward)
                return dr.grad(image)

        def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
            """Accumulate the image adjoint ``grad_in`` into ``params``' gradients (Mitsuba's ``render_backward``)."""
            with dr.resume_grad():
                image, strata = self._attached_frame(scene, params, sensor, seed, spp)
                dr.set_grad(image, grad_in)
                dr.enqueue(dr.ADMode.Backward, image)
                try:
                    dr.traverse(dr.ADMode.Backward)  # (each time stratum's replays re-enter its scene state)
                finally:
                    if strata is not None:
                        strata.restore()

        def _attached_frame(self, scene, params, sensor, seed, spp, attach=None):
            """The frame, rendered as ``render()`` does, with each batch's radiance attached to the
            parameters that have derivatives enabled by a :class:`~.adjoint.TreeOp` (the replay), or
            by ``attach(L, trace_args)``; and the time strata of a moving scene (None if it
            stands still), which the op's replay re-enters.

            In a moving scene each batch is one time stratum's samples, replayed (recorded steps
            included) in that stratum's scene state."""
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            seed = seed_value(seed)
            spp = int(spp) or sensor.sampler().sample_count()
            inputs = attached(params if params is not None else mi.traverse(scene))
            table, lobes = self.light_table(scene), self.scene_lobes(scene)
            self.stats = FrameStats()
            # The replay differentiates each tree by itself; the trees' values only steer the adaptive
            # pattern's refinement (the film is linear in the radiance, and only the radiance is
            # differentiated). Elsewhere the frame's samples carry zero radiance: no primal is traced.
            primal = isinstance(self.pattern, AdaptivePattern)
            strata = TimeStrata(scene, self.motion, self.config.time_samples) if self.motion else None

            def trace(rays, ids, on_depth):
                ray = mi.Ray3f(rays)
                if primal:
                    with dr.suspend_grad():
                        result = self.trace(scene, ray, seed, ids, on_depth)
                else:
                    result = _blank(dr.width(ray), self.config.aovs)
                trace_args = (scene, table, lobes, ray, ids, seed)
                if attach is not None:
                    result.L = attach(result.L, trace_args)
                else:
                    state = None if strata is None else (strata, strata.current)
                    result.L = dr.custom(TreeOp, self.replay, TraceArgs(*trace_args), result.L, inputs, state)
                return result

            return self._frame(scene, trace, sensor, seed, spp, None, True, strata), strata

        def _frame(self, scene, trace, sensor, seed: int, spp: int, progress, develop: bool, strata):
            """:func:`.frame.render_frame` with this integrator's pattern, AOVs, budget and stats (in
            time ``strata`` when the scene moves: each stratum replays the recorded steps against its
            own scene state, see :func:`.foreign_memory.owned`)."""
            return render_frame(trace, self.pattern, self.config.aovs, sensor, seed, spp, self.memory_budget(scene),
                                progress, develop, self.stats, strata)

        def sample(self, scene, sampler, ray, medium=None, active=True):
            """One tree per lane, its random numbers keyed by the sampler (so a new sampler seed is a
            new set of samples); depth is measured from the ray's origin."""
            ids = sample_ids(sampler)
            result = self.trace(scene, widen(mi.Ray3f(ray), dr.width(ids)), 0, ids)
            return result.L, result.valid, aov_values(self.config.aovs, result)

        def to_string(self):
            return "WhittedIntegrator[" + ", ".join(f"{k}={v}" for k, v in settings.changed(self.config).items()) + "]"

    WhittedIntegrator.__doc__ = _DOC_HEAD + settings.rst_table(indent="") + _DOC_TAIL
    return WhittedIntegrator
