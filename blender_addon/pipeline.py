"""From a written USD file to pixels: load it with ``whitted_plugin.usd``, render, make Blender's passes.

No ``bpy`` here: the engine hands in plain values and gets numpy arrays back (top row first), so
this part is the same in Blender, in a test and on a render node.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

DEFAULT_PASS_LANES = 1 << 22  # samples per pass: 4M lanes keep each evaluated float array at 16 MiB
BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in the Depth pass where no surface is hit


class Cancelled(Exception):
    """The user pressed Escape."""


@dataclass
class RenderOptions:
    resolution: tuple[int, int]  # the full frame, percentage applied
    crop: tuple[int, int, int, int] | None = None  # x, y from the top, width, height
    samples: int = 4
    antialiasing: str = "STRATIFIED"  # NONE | GRID | STRATIFIED | RANDOM
    seed: int = 0
    integrator: dict = field(default_factory=lambda: {"type": "whitted"})
    transparent: bool = False
    meters_per_unit: float = 1.0
    camera_rotation: list | None = None  # Blender camera-to-world rotation (3x3), for the Normal pass
    pass_lanes: int = DEFAULT_PASS_LANES


@dataclass
class Frame:
    combined: np.ndarray  # (h, w, 4) linear RGBA
    depth: np.ndarray  # (h, w) planar camera-space Z in Blender units, 1e10 on the background
    normal: np.ndarray  # (h, w, 3) world-space normals in Blender's frame
    rays: int
    passes: int
    samples: int
    seconds: float
    cancelled: bool = False  # Escape after some passes: the image holds those passes


def sampler_dict(antialiasing: str, samples: int) -> tuple[dict, int]:
    """The Mitsuba sampler for an antialiasing mode, and the samples per pixel it takes."""
    if antialiasing == "NONE":
        return {"type": "stratified", "sample_count": 1, "jitter": False}, 1
    if antialiasing in ("GRID", "STRATIFIED"):
        n = max(1, round(math.sqrt(samples))) ** 2
        return {"type": "stratified", "sample_count": n, "jitter": antialiasing == "STRATIFIED"}, n
    if antialiasing == "RANDOM":
        return {"type": "independent", "sample_count": samples}, samples
    raise ValueError(f"unknown antialiasing mode {antialiasing!r}")


def pass_plan(antialiasing: str, spp: int, pixels: int, lanes: int) -> list[int]:
    """Samples per pixel of each pass. A regular grid cannot be split (its passes would repeat)."""
    if antialiasing in ("NONE", "GRID"):
        return [spp]
    per = max(1, min(spp, lanes // max(pixels, 1)))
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
    """The Mitsuba scene of a written USD file, with the film and sampler the options ask for.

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
    sampler, spp = sampler_dict(opts.antialiasing, opts.samples)
    sensor["sampler"] = sampler
    w, h = opts.resolution
    film = {"type": "hdrfilm", "width": int(w), "height": int(h), "pixel_format": "rgba",
            "rfilter": {"type": "box"}, "sample_border": False}
    if opts.crop is not None:
        x, y, cw, ch = opts.crop
        film.update(crop_offset_x=int(x), crop_offset_y=int(y), crop_width=int(cw), crop_height=int(ch))
    sensor["film"] = film
    return mi.load_dict(scene_dict, parallel=False), spp


def render(scene, spp: int, opts: RenderOptions, progress=None, should_stop=None) -> Frame:
    """Render in passes; ``progress(fraction, text)``; ``should_stop()`` is asked after every depth."""
    start = time.perf_counter()
    sensor = scene.sensors()[0]
    integrator = scene.integrator()
    cw, ch = (int(v) for v in sensor.film().crop_size())
    plan = pass_plan(opts.antialiasing, spp, cw * ch, opts.pass_lanes)
    max_depth = int(opts.integrator.get("max_depth", 8))
    total, rays, done, cancelled = None, 0, 0, False
    for i, n in enumerate(plan):
        def on_progress(*args, i=i):
            # The integrator reports progress(fraction) (answer True to stop after its current
            # pass) or, in its first version, progress(depth, live_rays) (stop by raising).
            if len(args) == 1:
                fraction, text = float(args[0]), f"Pass {i + 1}/{len(plan)}, {float(args[0]):.0%}"
            else:
                depth, live = args
                fraction = min(depth / max_depth, 1.0)
                text = f"Pass {i + 1}/{len(plan)}, depth {depth}, {int(live)} live rays"
            if progress is not None:
                progress((i + fraction) / len(plan), text)
            if should_stop is not None and should_stop():
                if len(args) == 1:
                    return True
                raise Cancelled
            return False
        try:
            if should_stop is not None and should_stop():
                raise Cancelled
            image = integrator.render(scene, sensor, seed=opts.seed * 1000003 + i, spp=n, progress=on_progress)
        except Exception as e:
            if not isinstance(e, Cancelled) and type(e).__name__ != "RenderCancelled":
                raise
            if total is None:
                raise Cancelled from None
            cancelled = True
            break
        arr = np.array(image, dtype=np.float64) * n
        total = arr if total is None else total + arr
        rays += int(getattr(integrator, "last_ray_count", 0))
        done += n
        if progress is not None:
            progress((i + 1) / len(plan), f"Pass {i + 1}/{len(plan)} done")
    image = (total / done).astype(np.float32)
    # Channels: R, G, B, A, then the AOVs "depth,normal" in that order.
    combined = np.ascontiguousarray(image[..., :4])
    if not opts.transparent:
        combined[..., 3] = 1.0
    t = image[..., 4]
    n_mi = image[..., 5:8]
    depth, normal = _blender_depth_normal(sensor, t, n_mi, opts)
    return Frame(combined, depth, normal, rays, i + 1 - cancelled, done, time.perf_counter() - start, cancelled)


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
