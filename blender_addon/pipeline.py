"""From a written USD file to pixels: load it with ``whitted_plugin.usd``, render, make Blender's passes.

No ``bpy`` here: the engine hands in plain values and gets numpy arrays back (top row first), so
this part is the same in Blender, in a test and on a render node.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in the Depth pass where no surface is hit

# The add-on's antialiasing modes and the integrator's ``aa`` they use.
AA_MODES = {"RANDOM": "sampler", "STRATIFIED": "sampler", "GRID": "grid", "JITTER": "jitter",
            "ADAPTIVE": "adaptive", "NONE": "grid"}
# Modes whose samples can be split over several integrator.render calls (each call a statistically
# independent set of samples, so any prefix of calls is an image); a grid repeats, and adaptive
# sampling decides per pixel, so those are one call each.
SPLITTABLE = ("RANDOM", "STRATIFIED", "JITTER")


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
    antialiasing: str = "STRATIFIED"  # a key of AA_MODES
    seed: int = 0
    integrator: dict = field(default_factory=lambda: {"type": "whitted"})  # aa settings included
    transparent: bool = False
    meters_per_unit: float = 1.0
    camera_rotation: list | None = None  # Blender camera-to-world rotation (3x3), for the Normal pass

    @property
    def memory_budget_mb(self) -> float:
        return float(self.integrator.get("memory_budget", 1024.0))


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


def call_plan(antialiasing: str, spp: int, lanes_per_spp: int, budget_lanes: int) -> list[int]:
    """The integrator spp of each render call: as many as fit one integrator pass over the frame
    (so that Escape keeps every finished call), and one call for grid and adaptive.

    ``lanes_per_spp``: the wavefront lanes of one spp over the frame (pixels, times the cells of a
    grid for jitter); ``budget_lanes``: the lanes of one integrator pass."""
    if antialiasing not in SPLITTABLE:
        return [spp]
    per = max(1, min(spp, budget_lanes // max(lanes_per_spp, 1)))
    if antialiasing == "STRATIFIED":
        per = max(1, math.isqrt(per)) ** 2
    plan = [per] * (spp // per)
    if spp % per:
        plan.append(spp % per)
    return plan


def _find_sensor(scene_dict: dict) -> dict:
    for value in scene_dict.values():
        if isinstance(value, dict) and value.get("type") in ("perspective", "orthographic", "thinlens"):
            return value
    raise ValueError("the USD file has no camera to render from")


def load(usd_path: str, opts: RenderOptions, variant: str, warnings: list | None = None):
    """The Mitsuba scene of a written USD file, with the film and sampler the options ask for, and
    the integrator's spp (all calls together).

    The reader's warnings are appended to ``warnings``."""
    import mitsuba as mi

    import whitted_plugin

    whitted_plugin.set_variant(variant)
    from whitted_plugin import usd

    translation = usd.translate(str(usd_path), resolution=tuple(opts.resolution), integrator=opts.integrator)
    if warnings is not None:
        warnings += [str(w) for w in translation.report.warnings]
    scene_dict = translation.scene
    sensor = _find_sensor(scene_dict)
    plan = aa_plan(opts.antialiasing, opts.samples, int(opts.integrator.get("aa_grid", 2)))
    sensor["sampler"] = sampler_dict(opts.antialiasing, plan.spp)
    w, h = opts.resolution
    film = {"type": "hdrfilm", "width": int(w), "height": int(h), "pixel_format": "rgba",
            "rfilter": {"type": "box"}, "sample_border": False}
    if opts.crop is not None:
        x, y, cw, ch = opts.crop
        film.update(crop_offset_x=int(x), crop_offset_y=int(y), crop_width=int(cw), crop_height=int(ch))
    sensor["film"] = film
    return mi.load_dict(scene_dict, parallel=False), plan.spp


def render(scene, spp: int, opts: RenderOptions, progress=None, should_stop=None) -> Frame:
    """Render with the integrator's own antialiasing; ``progress(fraction, text)``.

    ``should_stop()`` is asked whenever the integrator reports progress (after each depth of the
    ray tree and each pass). Sampler and jitter modes are split into calls of fewer spp with their
    own seeds: Escape keeps the calls that finished. Grid and adaptive are one call, stopped after
    its current pass; with nothing finished that is :class:`Cancelled`."""
    from whitted_plugin import RenderCancelled
    from whitted_plugin.integrators.passes import BYTES_PER_LANE  # the integrator's own pass sizing

    start = time.perf_counter()
    sensor = scene.sensors()[0]
    integrator = scene.integrator()
    cw, ch = (int(v) for v in sensor.film().crop_size())
    mode = opts.antialiasing
    aa = AA_MODES[mode]
    grid = int(integrator.aa.grid) if aa == "jitter" else 1
    plan = call_plan(mode, spp, cw * ch * grid * grid, int(opts.memory_budget_mb * 2**20 / BYTES_PER_LANE))
    label = {"sampler": f"{spp} samples", "jitter": f"{spp} jittered {grid}x{grid} grids",
             "grid": f"{integrator.aa.grid}x{integrator.aa.grid} grid", "adaptive": "adaptive"}[aa]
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
    # Channels: R, G, B, A, then the AOVs "depth,normal" in that order.
    combined = np.ascontiguousarray(image[..., :4])
    if not opts.transparent:
        combined[..., 3] = 1.0
    t = image[..., 4]
    n_mi = image[..., 5:8]
    depth, normal = _blender_depth_normal(sensor, t, n_mi, opts)
    return Frame(combined, depth, normal, rays, passes, round(primary / max(cw * ch, 1), 3),
                 time.perf_counter() - start, cancelled, calls, refined)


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
