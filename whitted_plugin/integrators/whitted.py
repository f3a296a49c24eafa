"""The ``whitted`` integrator plugin."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from .camera import AA_MODES
from .frame import AASettings, FrameStats, render_frame
from .lights import SHADINGS, SHADOWS, Lighting, build_light_table
from .wavefront import Wavefront

AOV_CHANNELS = {
    "depth": ["depth.Z"],
    "normal": ["normal.X", "normal.Y", "normal.Z"],
    "albedo": ["albedo.R", "albedo.G", "albedo.B"],
    "rays": ["rays.count"],
}


def parse_aovs(spec: str) -> list[str]:
    """``"depth,normal"`` -> ``["depth", "normal"]``, rejecting unknown names."""
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in AOV_CHANNELS]
    if unknown:
        raise ValueError(f"unknown AOV {', '.join(map(repr, unknown))}; choose from {', '.join(AOV_CHANNELS)}")
    return list(dict.fromkeys(names))


def _choice(props: mi.Properties, name: str, default: str, allowed: tuple[str, ...]) -> str:
    value = str(props.get(name, default))
    if value not in allowed:
        raise ValueError(f"whitted: '{name}' must be one of {', '.join(allowed)}, got {value!r}")
    return value


def define() -> type:
    """Define the integrator class for the active Mitsuba variant."""

    class WhittedIntegrator(mi.SamplingIntegrator):
        r"""
        Whitted ray tracer (:monosp:`whitted`)
        --------------------------------------

        .. pluginparameters::

         * - max_depth
           - |int|
           - Longest chain of rays, the eye ray included: a chain lights up to ``max_depth`` hits
             and the last spawns nothing. Equivalent to ``path`` with ``max_depth + 1``. (Default: 8)
         * - shading
           - |string|
           - ``physical``: the scene's BSDFs and emitters in their physical units (equal in
             expectation to ``path`` on scenes without diffuse interreflection). ``classic``: the
             seed's model :math:`c_r c_a + \sum_i S_i (c_r c_l \max(0, n\cdot l) + c_l c_p \max(0,
             h\cdot n)^p)` without :math:`1/\pi`; BSDFs other than ``whitted`` are evaluated times
             :math:`\pi`, and environments only colour escaping rays. (Default: physical)
         * - ambient
           - |spectrum|
           - Ambient colour :math:`c_a`, added as :math:`c_r c_a` at every hit. (Default: 0)
         * - shadows
           - |string|
           - ``opaque``: any surface blocks a shadow ray. ``transmissive``: a shadow ray passes
             through transmissive surfaces, attenuated by their transmittance, per channel, without
             bending. (Default: opaque)
         * - area_samples
           - |int|
           - Stratified shadow samples per area light or environment, rounded up to a square
             (16 = 4 x 4). (Default: 16)
         * - min_weight
           - |float|
           - Adaptive tree depth (Hall and Greenberg's): a mirror, refracted or pass-through ray whose
             throughput is at most this (in every channel) is not traced. 0 traces every live branch
             down to ``max_depth`` exactly; 1e-3 drops the long chains of faint internal reflections
             inside glass, whose light is below that fraction of the pixel. (Default: 0)
         * - hide_emitters
           - |bool|
           - Hide emitters (and the environment) seen directly by the camera. (Default: false)
         * - aa
           - |string|
           - Antialiasing. ``sampler``: ``spp`` samples per pixel placed by the scene's sampler and
             filtered by the film's filter. ``grid``: ``aa_grid x aa_grid`` samples at the cell centres
             of each pixel (``spp`` is ignored). ``jitter``: the same cells, each sample at a random
             place inside its cell, ``spp`` such grids. ``adaptive``: Whitted's adaptive
             supersampling: pixel corners (shared between neighbours) and centres first, then
             subdivision where the samples differ by more than ``aa_threshold``, down to
             ``aa_max_level``. Grid, jitter and adaptive are box filtered. (Default: sampler)
         * - aa_grid
           - |int|
           - Cells per side of the grid and jitter patterns (the seed's 3 x 3 and 4 x 4). (Default: 3)
         * - aa_threshold
           - |spectrum|
           - Per-channel contrast :math:`(max - min) / (max + min)` above which adaptive sampling
             subdivides. (Default: 0.25, 0.2, 0.4, Rayshade's)
         * - aa_max_level
           - |int|
           - Deepest subdivision of adaptive sampling: a pixel gets at most
             :math:`2^{level} \times 2^{level}` centre samples. (Default: 3: the bench found level 3
             beats grid 4 x 4 on the classic scene with a third of its primary rays, level 2 not quite)
         * - memory_budget
           - |float|
           - Megabytes the wavefront may use: larger renders are split into passes of whole rows.
             Grid, jitter and adaptive give the same image bit for bit; in sampler mode each pass
             seeds the scene's sampler anew, so the image is statistically the same but not
             identical to a single pass. (Default: 1024)
         * - aovs
           - |string|
           - Comma-separated extra channels: ``depth`` (distance from the camera to the first hit
             along the eye ray, 0 on a miss),
             ``normal`` (its world-space shading normal), ``albedo`` (its diffuse reflectance),
             ``rays`` (rays cast for the pixel, all samples and shadow rays included). (Default: none)

        The ray tree is deterministic: at a surface that both reflects and transmits, both rays are
        traced with their weights, with no Russian roulette and no random lobe choice; every light
        is sampled at every shaded point. Delta lobes (mirrors, dielectrics, cut-outs) spawn rays;
        smooth lobes are lit by shadow rays only. The tree is traced breadth first over a
        compacted queue of live rays, so only live branches cost time.
        """

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            if not mi.is_rgb or mi.is_polarized:
                raise ValueError(f"whitted: variant {mi.variant()} is not supported; use an *_rgb variant")
            self.max_depth = int(props.get("max_depth", 8))
            if self.max_depth < 1:
                raise ValueError(f"whitted: 'max_depth' must be >= 1, got {self.max_depth}")
            self.shading = _choice(props, "shading", "physical", SHADINGS)
            self.shadows = _choice(props, "shadows", "opaque", SHADOWS)
            self.area_samples = int(props.get("area_samples", 16))
            if self.area_samples < 1:
                raise ValueError(f"whitted: 'area_samples' must be >= 1, got {self.area_samples}")
            self.hide_emitters = bool(props.get("hide_emitters", False))
            self.min_weight = float(props.get("min_weight", 0.0))
            if self.min_weight < 0:
                raise ValueError(f"whitted: 'min_weight' must be >= 0, got {self.min_weight}")
            ambient = props.get("ambient", 0.0)
            self.ambient = [float(ambient)] * 3 if isinstance(ambient, (int, float)) else [float(c) for c in ambient]
            self.aovs = parse_aovs(str(props.get("aovs", "")))
            threshold = props.get("aa_threshold", [0.25, 0.2, 0.4])
            threshold = [float(threshold)] * 3 if isinstance(threshold, (int, float)) else [float(c) for c in threshold]
            self.aa = AASettings(mode=_choice(props, "aa", "sampler", AA_MODES), grid=int(props.get("aa_grid", 3)),
                                 threshold=tuple(threshold), max_level=int(props.get("aa_max_level", 3)),
                                 memory_budget_mb=float(props.get("memory_budget", 1024.0)))
            if self.aa.grid < 1 or self.aa.max_level < 0 or self.aa.memory_budget_mb <= 0:
                raise ValueError("whitted: 'aa_grid' must be >= 1, 'aa_max_level' >= 0 and 'memory_budget' > 0")
            lighting = Lighting(self.shading, self.shadows, max_segments=max(2 * self.max_depth, 8))
            self.wavefront = Wavefront(self.max_depth, lighting, self.ambient, self.hide_emitters, self.aovs,
                                       self.min_weight)
            self._tables = None  # (scene key, its light table)
            self.stats = FrameStats()  # what the last render() cost

        def aov_names(self):
            return [c for name in self.aovs for c in AOV_CHANNELS[name]]

        def light_table(self, scene: mi.Scene):
            """The scene's shadow-sample table, built once per scene (the last scene's is kept)."""
            # Not the scene itself (it holds this integrator: a cycle Python cannot see) but its id and
            # its emitters' ids; the table holds the emitters, so those ids cannot be reused meanwhile.
            key = (id(scene), *(id(e) for e in scene.emitters()))
            if self._tables is None or self._tables[0] != key:
                self._tables = (key, build_light_table(scene, self.area_samples, self.shading == "physical"))
            return self._tables[1]

        @property
        def last_ray_count(self) -> int:
            """Rays cast by the last render() call."""
            return self.stats.rays

        def trace(self, scene: mi.Scene, ray: mi.Ray3f, seed: int = 0, ids=None, progress=None):
            """Trace a batch of rays; returns a :class:`TraceResult` (radiance, alpha, AOVs, rays).

            ``ids`` key each tree's random numbers (default: the lane index); ``progress(fraction)``,
            when given, is called after each depth of the tree.
            """
            return self.wavefront.trace(scene, self.light_table(scene), ray, seed, ids, progress)

        def _aov_values(self, result) -> list:
            out = []
            for name in self.aovs:
                if name == "depth":
                    out.append(result.depth)
                elif name == "normal":
                    out += [result.normal.x, result.normal.y, result.normal.z]
                elif name == "albedo":
                    out += [result.albedo.x, result.albedo.y, result.albedo.z]
                elif name == "rays":
                    out.append(mi.Float(result.rays))  # replaced by the exact per-pixel count after develop
            return out

        def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True, progress=None):
            """Render the frame (Mitsuba's ``Integrator.render``, plus ``progress(fraction) -> stop?``).

            Raises :class:`~whitted_plugin.integrators.frame.RenderCancelled` when ``progress``
            returned true, after the pass that was running.
            """
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            spp = spp or sensor.sampler().sample_count()
            self.stats = FrameStats()
            with dr.suspend_grad():
                def trace(rays, ids, on_depth):
                    return self.trace(scene, mi.Ray3f(rays), int(seed), ids, on_depth)

                image = render_frame(trace, self.aov_names(), self._aov_values, scene, sensor, int(seed), spp,
                                     self.aa, progress, self.stats, develop)
                if evaluate:
                    dr.eval(image)
                return image

        def sample(self, scene, sampler, ray, medium=None, active=True):
            result = self.trace(scene, mi.Ray3f(ray))
            return result.L, result.valid, self._aov_values(result)

        def to_string(self):
            return (f"WhittedIntegrator[max_depth={self.max_depth}, shading={self.shading}, "
                    f"shadows={self.shadows}, area_samples={self.area_samples}, aovs={self.aovs}]")

    return WhittedIntegrator
