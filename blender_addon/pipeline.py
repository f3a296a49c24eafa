"""From a written USD file to pixels: load it with ``whitted_plugin.usd``, render, make Blender's passes.

No ``bpy`` here: the engine hands in plain values and gets numpy arrays back (top row first), so
this part is the same in Blender, in a test and on a render node.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import schema

BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in the Depth pass where no surface is hit


class Cancelled(Exception):
    """The user pressed Escape before any image was finished."""

    def __init__(self, done: int = 0, total: int = 0, primary: int = 0):
        super().__init__(f"cancelled after pass {done} of {total}")
        self.done, self.total, self.primary = done, total, primary  # primary: camera samples traced


@dataclass
class AAPlan:
    """How an antialiasing mode and a sample count map onto the integrator."""

    aa: str  # the integrator's aa
    grid: int  # aa_grid
    spp: int  # the integrator's spp, all calls together (sampler: samples, jitter: grids; else 1)
    samples: int  # camera samples per pixel (adaptive: at least; it refines where pixels differ)


def aa_plan(antialiasing: str, samples: int, jitter_grid: int = 2) -> AAPlan:
    samples = max(1, int(samples))
    n = max(1, round(math.sqrt(samples)))
    if antialiasing == "RANDOM":
        return AAPlan("sampler", n, samples, samples)
    if antialiasing == "STRATIFIED":
        return AAPlan("sampler", n, n * n, n * n)
    if antialiasing == "GRID":
        return AAPlan("grid", n, 1, n * n)
    if antialiasing == "NONE":
        return AAPlan("grid", 1, 1, 1)
    if antialiasing == "JITTER":
        g = max(1, int(jitter_grid))
        grids = max(1, round(samples / (g * g)))
        return AAPlan("jitter", g, grids, grids * g * g)
    if antialiasing == "ADAPTIVE":
        return AAPlan("adaptive", n, 1, 2)  # a pixel's centre and its share of the corner lattice
    raise ValueError(f"unknown antialiasing mode {antialiasing!r}")


@dataclass
class RenderOptions:
    resolution: tuple[int, int]  # the full frame, percentage applied
    crop: tuple[int, int, int, int] | None = None  # x, y from the top, width, height
    samples: int = 4
    antialiasing: str = "STRATIFIED"  # the add-on's mode (see aa_plan)
    seed: int = 0
    integrator: dict = field(default_factory=lambda: {"type": "whitted"})  # aa settings included
    transparent: bool = False
    meters_per_unit: float = 1.0
    camera_rotation: list | None = None  # Blender camera-to-world rotation (3x3), for the Normal pass

    @property
    def memory_budget_mb(self) -> float:
        return float(self.integrator.get("memory_budget", schema.default("memory_budget")))


@dataclass
class Frame:
    combined: np.ndarray  # (h, w, 4) linear RGBA
    depth: np.ndarray  # (h, w) planar camera-space Z in Blender units, 1e10 on the background
    normal: np.ndarray  # (h, w, 3) world-space normals in Blender's frame
    rays: int
    passes: int  # the integrator's passes, all calls together
    samples: int  # camera samples per pixel (adaptive: on average)
    seconds: float
    cancelled: bool = False  # Escape after some calls: the image holds those calls' samples
    calls: int = 1  # integrator.render calls
    refined: list = field(default_factory=list)  # adaptive: cells refined per level


def sampler_dict(antialiasing: str, spp: int) -> dict:
    """The Mitsuba sampler: it places the samples in the two sampler modes (and seeds nothing else)."""
    if antialiasing == "STRATIFIED":
        return {"type": "stratified", "sample_count": int(spp), "jitter": True}
    return {"type": "independent", "sample_count": int(spp)}


def call_plan(pattern, antialiasing: str, spp: int, frame: tuple[int, int], budget_mb: float) -> list[int]:
    """The integrator spp of each render call: as many as the sampling ``pattern`` fits in one pass
    over the ``frame`` (width, height) under ``budget_mb``, so that Escape keeps every finished
    call; one call where the pattern's spp cannot be split into independent sample sets (grid,
    adaptive). Stratified calls are squares (each call a whole stratified grid)."""
    if not pattern.splittable:
        return [spp]
    per = max(1, min(spp, pattern.spp_per_pass(*frame, budget_mb)))
    if antialiasing == "STRATIFIED":
        per = max(1, math.isqrt(per)) ** 2
    plan = [per] * (spp // per)
    if spp % per:
        plan.append(spp % per)
    return plan


def film_entries(opts: RenderOptions) -> dict:
    """The film entries the engine needs over the reader's film: RGBA, a box filter, no border
    samples (Blender's pixels are the plain mean of their own samples), and the border's crop."""
    film = {"pixel_format": "rgba", "rfilter": {"type": "box"}, "sample_border": False}
    if opts.crop is not None:
        x, y, cw, ch = opts.crop
        film.update(crop_offset_x=int(x), crop_offset_y=int(y), crop_width=int(cw), crop_height=int(ch))
    return film


def load(usd_path: str, opts: RenderOptions, variant: str, warnings: list | None = None):
    """The Mitsuba scene of a written USD file, with the film and sampler the options ask for, and
    the integrator's spp (all calls together).

    The reader's warnings are appended to ``warnings``."""
    import mitsuba as mi

    import whitted_plugin

    whitted_plugin.set_variant(variant)
    from whitted_plugin import usd

    plan = aa_plan(opts.antialiasing, opts.samples, int(opts.integrator.get("aa_grid", 2)))
    spec = usd.read(str(usd_path), resolution=tuple(opts.resolution))
    if warnings is not None:
        warnings += [str(w) for w in spec.report.warnings]
    scene_dict = usd.scene_dict(spec, integrator=opts.integrator, film=film_entries(opts),
                                sampler=sampler_dict(opts.antialiasing, plan.spp))
    return mi.load_dict(scene_dict, parallel=False), plan.spp


def render(scene, spp: int, opts: RenderOptions, progress=None, should_stop=None) -> Frame:
    """Render with the integrator's own antialiasing; ``progress(fraction, text)``.

    ``should_stop()`` is asked whenever the integrator reports progress (after each depth of the
    ray tree and each pass). Sampler and jitter modes are split into calls of fewer spp with their
    own seeds: Escape keeps the calls that finished. Grid and adaptive are one call, stopped after
    its current pass; with nothing finished that is :class:`Cancelled`."""
    from whitted_plugin import RenderCancelled

    start = time.perf_counter()
    sensor = scene.sensors()[0]
    integrator = scene.integrator()
    pattern = integrator.pattern  # the integrator's sampling pattern: it says how its spp split
    cw, ch = (int(v) for v in sensor.film().crop_size())
    plan = call_plan(pattern, opts.antialiasing, spp, (cw, ch), opts.memory_budget_mb)
    label = pattern.describe(spp)
    total, rays, passes, primary, done, calls, cancelled = None, 0, 0, 0, 0, 0, False
    refined: list = []
    for i, n in enumerate(plan):
        def on_progress(fraction, i=i):
            fraction = min(max(float(fraction), 0.0), 1.0)
            if progress is not None:
                head = f"Pass {i + 1}/{len(plan)}, " if len(plan) > 1 else ""
                progress((i + fraction) / len(plan), f"{head}{label}, {fraction:.0%}")
            # True: the integrator stops after its current pass (or adaptive level) with RenderCancelled.
            return should_stop is not None and should_stop()

        if should_stop is not None and should_stop():
            if total is None:
                raise Cancelled(i, len(plan))
            cancelled = True
            break
        try:
            image = integrator.render(scene, sensor, seed=opts.seed * 1000003 + i, spp=n, progress=on_progress)
        except RenderCancelled as e:
            if total is None:
                raise Cancelled(e.done, e.total, int(integrator.stats.samples)) from None
            cancelled = True
            break
        except Cancelled as e:
            if total is None:
                e.primary = int(integrator.stats.primary)
                raise
            cancelled = True
            break
        arr = np.array(image, dtype=np.float64) * n
        total = arr if total is None else total + arr
        stats = integrator.stats
        rays, passes, primary = rays + int(stats.rays), passes + int(stats.passes), primary + int(stats.primary)
        refined = [int(r) for r in stats.refined]
        done += n
        calls += 1
        if progress is not None:
            progress((i + 1) / len(plan), f"Pass {i + 1}/{len(plan)} done" if len(plan) > 1 else "Done")
    image = (total / done).astype(np.float32)
    channels = _channels(image, integrator.aov_names())
    combined = np.ascontiguousarray(image[..., :4])  # R, G, B, A (the film is RGBA)
    if not opts.transparent:
        combined[..., 3] = 1.0
    t = channels("depth.Z")[..., 0]
    n_mi = channels("normal.X", "normal.Y", "normal.Z")
    depth, normal = _blender_depth_normal(sensor, t, n_mi, opts)
    return Frame(combined, depth, normal, rays, passes, round(primary / max(cw * ch, 1), 3),
                 time.perf_counter() - start, cancelled, calls, refined)


def _channels(image: np.ndarray, aov_names: list[str]):
    """``channels(name, ...)``: those AOV channels of ``image`` (the integrator's names, e.g.
    ``depth.Z``); the AOVs are its last channels, after R, G, B and A."""
    first = image.shape[-1] - len(aov_names)

    def channels(*names: str) -> np.ndarray:
        missing = [n for n in names if n not in aov_names]
        if missing:
            raise RuntimeError(f"the image has no {', '.join(missing)} channel (it has {', '.join(aov_names)})")
        return image[..., [first + aov_names.index(n) for n in names]]

    return channels


def _blender_depth_normal(sensor, t: np.ndarray, n_mi: np.ndarray, opts: RenderOptions):
    """Ray length to Cycles' planar Z; normals from the reader's world frame to Blender's."""
    import drjit as dr
    import mitsuba as mi

    h, w = t.shape
    to_world = np.array(sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
    rot = to_world[:3, :3] / np.linalg.norm(to_world[:3, :3], axis=0)
    forward = rot[:, 2]
    ys, xs = np.mgrid[0:h, 0:w]
    pos = mi.Point2f(((xs + 0.5) / w).ravel().astype(np.float32), ((ys + 0.5) / h).ravel().astype(np.float32))
    ray, _ = sensor.sample_ray(0.0, 0.0, pos, mi.Point2f(0.5, 0.5))
    d = np.stack([np.array(ray.d.x), np.array(ray.d.y), np.array(ray.d.z)], axis=-1).reshape(h, w, 3)
    dr.eval()
    # Cycles' Depth is the planar distance from the near clip plane (measured: camera-space Z
    # minus clip start), and Mitsuba's camera rays start on that plane: so t times cos.
    z = t * (d @ forward)
    depth = np.where(t > 0, z / opts.meters_per_unit, BACKGROUND_DEPTH).astype(np.float32)
    if opts.camera_rotation is not None:
        # Mitsuba's camera frame is (left, up, forward), Blender's (right, up, backward).
        flip = np.diag([-1.0, 1.0, -1.0])
        to_blender = np.asarray(opts.camera_rotation, dtype=np.float64) @ flip @ rot.T
        normal = (n_mi @ to_blender.T).astype(np.float32)
    else:
        normal = n_mi.astype(np.float32)
    return depth, normal
