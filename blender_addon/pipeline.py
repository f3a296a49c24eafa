"""From a written USD file to pixels: load it with ``whitted_plugin.usd``, render, make Blender's passes.

No ``bpy`` here: the engine hands in plain values and gets numpy arrays back (top row first), so
this part is the same in Blender, in a test and on a render node.
"""

import contextlib
import logging
import math
import re
import time
import warnings as py_warnings
from dataclasses import dataclass, field

import numpy as np

from . import schema

BACKGROUND_DEPTH = 1.0e10  # what Cycles writes in the Depth pass where no surface is hit


@dataclass(frozen=True)
class PassSpec:
    """A Blender render pass the engine produces: its name, the view layer's switch, its
    channels (``register_pass``'s ``chan_id`` and type) and the integrator AOVs it is made from."""

    name: str
    switch: str
    chan_id: str
    kind: str
    aovs: tuple[str, ...]


# Cycles' names, channels and types (cycles/engine.py, list_render_passes). Depth and Normal are
# always traced (their conversion is in _blender_depth_normal).
PASSES = (
    PassSpec("Depth", "use_pass_z", "Z", "VALUE", ("depth",)),
    PassSpec("Mist", "use_pass_mist", "Z", "VALUE", ("depth", "uv")),
    PassSpec("Position", "use_pass_position", "XYZ", "VECTOR", ("position",)),
    PassSpec("Normal", "use_pass_normal", "XYZ", "VECTOR", ("normal",)),
    PassSpec("UV", "use_pass_uv", "UVA", "VECTOR", ("uv",)),
    PassSpec("Object Index", "use_pass_object_index", "X", "VALUE", ("shape_index",)),
    PassSpec("Diffuse Color", "use_pass_diffuse_color", "RGB", "COLOR", ("albedo",)),
    PassSpec("Emission", "use_pass_emit", "RGB", "COLOR", ("emission",)),
)
PASS_BY_NAME = {p.name: p for p in PASSES}

# View-layer passes the engine does not produce: the switch and the pass's name.
NOT_PRODUCED = (
    ("use_pass_vector", "Vector"), ("use_pass_material_index", "Material Index"),
    ("use_pass_diffuse_direct", "Diffuse Direct"), ("use_pass_diffuse_indirect", "Diffuse Indirect"),
    ("use_pass_glossy_direct", "Glossy Direct"), ("use_pass_glossy_indirect", "Glossy Indirect"),
    ("use_pass_glossy_color", "Glossy Color"), ("use_pass_transmission_direct", "Transmission Direct"),
    ("use_pass_transmission_indirect", "Transmission Indirect"),
    ("use_pass_transmission_color", "Transmission Color"), ("use_pass_environment", "Environment"),
    ("use_pass_ambient_occlusion", "Ambient Occlusion"), ("use_pass_shadow", "Shadow"),
    ("use_pass_cryptomatte_object", "Cryptomatte Object"), ("use_pass_cryptomatte_material", "Cryptomatte Material"),
    ("use_pass_cryptomatte_asset", "Cryptomatte Asset"), ("use_pass_grease_pencil", "Grease Pencil"),
)

# Blender's mist falloff (world.mist_settings.falloff) as Cycles' exponent (blender/sync.cpp).
MIST_FALLOFF = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}


def mist(distance: np.ndarray, start: float, depth: float, falloff: str) -> np.ndarray:
    """Cycles' mist at a camera distance (Blender units): ``clamp((d - start) / depth, 0, 1)`` to the
    falloff's power (quadratic 2, linear 1, inverse quadratic 1/2); 1 where nothing is hit."""
    m = np.clip((distance - start) / depth, 0.0, 1.0) if depth > 0 else (distance >= start).astype(np.float64)
    return m ** MIST_FALLOFF[falloff]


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
    passes: tuple[str, ...] = ()  # the PASSES beyond Combined, Depth and Normal to make (their names)
    mist: tuple[float, float, str] = (5.0, 25.0, "QUADRATIC")  # the world's mist start, depth, falloff
    object_index: dict = field(default_factory=dict)  # Mitsuba shape id -> Blender pass index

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
    extra: dict = field(default_factory=dict)  # the other passes asked for: name -> (h, w, channels)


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


def load(usd_path: str, opts: RenderOptions, variant: str, warnings: list | None = None,
         shape_objects: dict | None = None):
    """The Mitsuba scene of a written USD file, with the film and sampler the options ask for, and
    the integrator's spp (all calls together).

    The reader's warnings are appended to ``warnings``; ``shape_objects``, when given, is filled
    with {Mitsuba shape id: Blender object name} (:func:`blender_objects`)."""
    import mitsuba as mi

    import whitted_plugin

    whitted_plugin.set_variant(variant)
    from whitted_plugin import usd

    plan = aa_plan(opts.antialiasing, opts.samples, int(opts.integrator.get("aa_grid", 2)))
    spec = usd.read(str(usd_path), resolution=tuple(opts.resolution))
    if warnings is not None:
        warnings += [str(w) for w in spec.report.warnings]
    if shape_objects is not None:
        shape_objects.update(blender_objects(usd_path, spec))
    scene_dict = usd.scene_dict(spec, integrator=opts.integrator, film=film_entries(opts),
                                sampler=sampler_dict(opts.antialiasing, plan.spp))
    scene = mi.load_dict(scene_dict, parallel=False)
    from whitted_plugin.integrators.motion import attach

    attach(scene, spec.motion)  # what moves in the shutter, as usd.load_scene does
    return scene, plan.spp


def blender_objects(usd_path: str, spec) -> dict[str, str]:
    """{Mitsuba shape or instance id: Blender object name} for the top-level shapes of a stage the
    add-on wrote: the name is the ``userProperties:blender:object_name`` of the prim or of its
    nearest ancestor that has one."""
    from pxr import Sdf, Usd

    stage = Usd.Stage.Open(str(usd_path))
    out: dict[str, str] = {}
    for item in spec.items:
        ids = list(getattr(item, "names", ())) or [getattr(item, "name", None)]
        prim = stage.GetPrimAtPath(Sdf.Path(item.prim)) if getattr(item, "prim", None) else None
        while prim is not None and prim.IsValid():
            attr = prim.GetAttribute("userProperties:blender:object_name")
            if attr and attr.HasAuthoredValue():
                out.update(dict.fromkeys((i for i in ids if i), str(attr.Get())))
                break
            prim = prim.GetParent()
    return out


class _NoteHandler(logging.Handler):
    def __init__(self, into: list):
        super().__init__(logging.WARNING)
        self.into = into

    def emit(self, record: logging.LogRecord) -> None:
        self.into.append(record.getMessage())


@contextlib.contextmanager
def captured_notes(into: list, usd_path: str | None = None):
    """Append to ``into`` what ``whitted_plugin`` logs at WARNING or above and every Python warning
    raised inside the block, as one-line texts without the ``whitted:`` prefix (the temporary
    file's path said as "the scene")."""
    raw: list[str] = []
    handler = _NoteHandler(raw)
    logger = logging.getLogger("whitted_plugin")
    logger.addHandler(handler)
    caught: list = []
    try:
        with py_warnings.catch_warnings(record=True) as record:
            py_warnings.simplefilter("always")
            try:
                yield
            finally:
                caught = list(record)
    finally:
        logger.removeHandler(handler)
        raw += [str(w.message) for w in caught]
        for text in raw:
            text = text.removeprefix("whitted: ").removeprefix("warning: ").removeprefix("note: ")
            if usd_path:
                text = text.replace(f"{usd_path}: ", "").replace(str(usd_path), "the scene")
            into.append(text.strip().splitlines()[0] if text.strip() else text)


def _note_key(note: str) -> str:
    """A note without what only its source adds: the reader logs ``[kind] text (prim: PATH)`` for
    the warning its report holds as ``PATH: text``."""
    key = re.sub(r"^\[[^\]]*\]\s*", "", note)
    key = re.sub(r"\s*\(prim: [^)]*\)$", "", key)
    return re.sub(r"^/\S*: ", "", key)


def unique_notes(notes: list[str]) -> list[str]:
    """``notes`` once each, in order, dropping any that repeats an earlier one (the same text
    inside its own, once what only its source adds is left out)."""
    out: list[str] = []
    keys: list[str] = []
    for n in dict.fromkeys(n for n in notes if n):
        k = _note_key(n)
        if not any(o in k or k in o for o in keys):
            out.append(n)
            keys.append(k)
    return out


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
    extra = extra_passes(channels, t, opts, [s.id() for s in scene.shapes()])
    return Frame(combined, depth, normal, rays, passes, round(primary / max(cw * ch, 1), 3),
                 time.perf_counter() - start, cancelled, calls, refined, extra)


def integrator_aovs(passes) -> str:
    """The integrator's ``aovs`` for the pass names ``passes``: depth and normal always, then what
    the others are made from."""
    names = ["depth", "normal"]
    for p in passes:
        names += [a for a in PASS_BY_NAME[p].aovs if a not in names]
    return ",".join(names)


def extra_passes(channels, t: np.ndarray, opts: RenderOptions, shape_ids: list[str]) -> dict[str, np.ndarray]:
    """The passes of ``opts.passes`` other than Depth and Normal, from the integrator's AOVs (pixel
    means of the samples; ``t`` the mean camera distance of the hits, 0 for the background)."""
    out: dict[str, np.ndarray] = {}
    mpu = opts.meters_per_unit
    for name in opts.passes:
        if name == "Position":  # the reader keeps Blender's axes and scales by metersPerUnit
            out[name] = channels("position.X", "position.Y", "position.Z") / mpu
        elif name == "UV":
            out[name] = channels("uv.U", "uv.V", "uv.A")
        elif name == "Diffuse Color":
            out[name] = channels("albedo.R", "albedo.G", "albedo.B")
        elif name == "Emission":
            out[name] = channels("emission.R", "emission.G", "emission.B")
        elif name == "Mist":
            # The hits' share of the pixel (uv.A) and their mean distance: exact for one surface
            # over the background; two surfaces at different distances in one pixel share the mean.
            cover = channels("uv.A")[..., 0]
            dist = np.where(cover > 0, t / np.maximum(cover, 1e-12), 0.0) / mpu
            start, depth, falloff = opts.mist
            out[name] = (cover * mist(dist, start, depth, falloff) + (1.0 - cover))[..., None]
        elif name == "Object Index":
            out[name] = object_index(channels("shape_index.ID")[..., 0], shape_ids, opts.object_index)[..., None]
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}


def object_index(place: np.ndarray, shape_ids: list[str], index_of: dict) -> np.ndarray:
    """Blender's pass index per pixel from the ``shape_index`` AOV (1 + the place in the scene's
    shapes, 0 for the background); a pixel shared by several shapes takes the place nearest its
    mean (Cycles takes its first sample's)."""
    table = np.zeros(len(shape_ids) + 1, np.float32)
    table[1:] = [float(index_of.get(i, 0)) for i in shape_ids]
    return table[np.clip(np.rint(place).astype(np.int64), 0, len(shape_ids))]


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
    # An orthographic sensor gives one direction for all pixels: broadcast it.
    d = np.stack([np.array(ray.d.x), np.array(ray.d.y), np.array(ray.d.z)], axis=-1).reshape(-1, 3)
    d = np.broadcast_to(d, (h * w, 3)).reshape(h, w, 3)
    dr.eval()
    # Cycles' Depth is the planar distance from the near clip plane (measured: camera-space Z
    # minus clip start), and Mitsuba's camera rays start on that plane: so t times cos. For a
    # panorama Cycles writes the distance from the camera (kernel camera_z_depth); its rays start
    # near_clip out.
    z = t + sensor.near if getattr(sensor, "panoramic", False) else t * (d @ forward)
    depth = np.where(t > 0, z / opts.meters_per_unit, BACKGROUND_DEPTH).astype(np.float32)
    if opts.camera_rotation is not None:
        # Mitsuba's camera frame is (left, up, forward), Blender's (right, up, backward).
        flip = np.diag([-1.0, 1.0, -1.0])
        to_blender = np.asarray(opts.camera_rotation, dtype=np.float64) @ flip @ rot.T
        normal = (n_mi @ to_blender.T).astype(np.float32)
    else:
        normal = n_mi.astype(np.float32)
    return depth, normal
