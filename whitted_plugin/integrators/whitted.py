"""The ``whitted`` integrator plugin."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from .camera import prepare_sampler, sample_primary_rays, splat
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
         * - hide_emitters
           - |bool|
           - Hide emitters (and the environment) seen directly by the camera. (Default: false)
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
            ambient = props.get("ambient", 0.0)
            self.ambient = [float(ambient)] * 3 if isinstance(ambient, (int, float)) else [float(c) for c in ambient]
            self.aovs = parse_aovs(str(props.get("aovs", "")))
            lighting = Lighting(self.shading, self.shadows, max_segments=max(2 * self.max_depth, 8))
            self.wavefront = Wavefront(self.max_depth, lighting, self.ambient, self.hide_emitters)
            self._tables = {}
            self.last_ray_count = 0  # rays cast by the last render() call

        def aov_names(self):
            return [c for name in self.aovs for c in AOV_CHANNELS[name]]

        def light_table(self, scene: mi.Scene):
            key = id(scene)
            if key not in self._tables:
                self._tables = {key: build_light_table(scene, self.area_samples, self.shading == "physical")}
            return self._tables[key]

        def trace(self, scene: mi.Scene, ray: mi.Ray3f, seed: int = 0, progress=None):
            """Trace a batch of rays; returns a :class:`TraceResult` (radiance, alpha, AOVs, rays).

            ``progress(depth, live_rays)``, when given, is called after each depth of the tree.
            """
            return self.wavefront.trace(scene, self.light_table(scene), ray, seed, progress)

        @staticmethod
        def _count(rays) -> int:
            return int(dr.sum(mi.UInt64(rays)).numpy().item())

        def _aov_values(self, result, spp: int) -> list:
            out = []
            for name in self.aovs:
                if name == "depth":
                    out.append(result.depth)
                elif name == "normal":
                    out += [result.normal.x, result.normal.y, result.normal.z]
                elif name == "albedo":
                    out += [result.albedo.x, result.albedo.y, result.albedo.z]
                elif name == "rays":
                    out.append(mi.Float(result.rays) * spp)  # replaced by exact counts after develop
            return out

        def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True, progress=None):
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            film = sensor.film()
            with dr.suspend_grad():
                sampler, spp = prepare_sampler(sensor, int(seed), spp)
                film.prepare(self.aov_names())
                primary = sample_primary_rays(sensor, sampler, spp)
                result = self.trace(scene, primary.ray, int(seed), progress)
                # Cameras start rays on the near-clip plane: measure depth from the camera instead.
                eye = mi.Point3f(sensor.world_transform().translation())
                near = dr.dot(primary.ray.o - eye, primary.ray.d)
                result.depth = dr.select(result.depth > 0, result.depth + near, 0.0)
                self.last_ray_count = self._count(result.rays)
                block = film.create_block()
                splat(film, block, primary, result.L, result.valid, self._aov_values(result, spp))
                film.put_block(block)
                if not develop:
                    return block.tensor()
                image = film.develop()
                if "rays" in self.aovs:
                    image = self._exact_ray_counts(image, film, primary, result.rays)
                if evaluate:
                    dr.eval(image)
                return image

        @staticmethod
        def _exact_ray_counts(image, film, primary, rays):
            """Replace the filtered ray-count channel by the exact number of rays per pixel."""
            w, h = film.crop_size()
            counts = dr.zeros(mi.Float, w * h)
            dr.scatter_add(counts, mi.Float(rays), primary.pixel, primary.inside)
            channels = image.shape[2]
            data = image.array
            dr.scatter(data, counts, dr.arange(mi.UInt32, w * h) * channels + (channels - 1))
            return mi.TensorXf(data, image.shape)

        def sample(self, scene, sampler, ray, medium=None, active=True):
            result = self.trace(scene, mi.Ray3f(ray))
            return result.L, result.valid, self._aov_values(result, 1)

        def to_string(self):
            return (f"WhittedIntegrator[max_depth={self.max_depth}, shading={self.shading}, "
                    f"shadows={self.shadows}, area_samples={self.area_samples}, aovs={self.aovs}]")

    return WhittedIntegrator
