"""Validation of any scene file: ``whitted`` against Mitsuba's ``path`` made to compute Whitted's transport.

``whitted validate SCENE`` (scene mode) loads a Mitsuba XML or USD scene once, as ``whitted``
renders it (:func:`whitted_plugin.scene_io.load_scene`), and renders it twice through Mitsuba's
``moment`` integrator:

* with the scene's ``whitted`` integrator, at ``spp_test`` samples per pixel;
* with ``path`` (``max_depth`` one more than whitted's, Russian roulette pushed past it, the same
  ``hide_emitters``) after every shape's BSDF has been wrapped in the Whitted-transport wrapper of
  :mod:`whitted_plugin.reference` (``Shape.set_bsdf``; the originals are put back afterwards), at
  ``spp_ref`` samples per pixel. Scenes with instances are rebuilt from their scene dictionary with
  the wrapper inside the shape groups (USD only).

The two are compared as the suite's ``mitsuba_path_*`` cases compare them (validation/metrics.py):
the per-pixel two-sample Z-test with Sidak's correction, and the relative mean error against 4
standard errors of noise. The case also lists the scene's plugins (shapes, BSDFs, emitters, sensor,
sampler, film, filter) and what the integrator approximates in them.

Settings that have no counterpart in ``path`` (``shading classic``, an ``ambient`` term,
``shadows transmissive``) are set to their physical values for the comparison, and the case says
so: those models are checked by the suite's closed-form cases, not here.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from whitted_plugin import reference

from . import render as R
from .case import Case, Outcome
from .cases.against_mitsuba import path_comparison
from .metrics import Metric, mean_relative_error
from .runner import CaseRun

ALPHA = 0.01
MAX_SIDE = 128          # default resolution: the scene's own, scaled down to this longer side
NOISE_SE = 4.0          # the mean error is within noise when within this many standard errors
# Settings whose model path cannot compute, and the value the comparison uses instead.
PHYSICAL = {"shading": "physical", "ambient": 0.0, "shadows": "opaque"}

# XYZ (the moment integrator's AOVs) to linear sRGB, for the images of the report.
_XYZ_TO_RGB = np.array([[3.240479, -1.537150, -0.498535],
                        [-0.969256, 1.875991, 0.041556],
                        [0.055648, -0.204043, 1.057311]])


@dataclass
class Inventory:
    """The plugins of a loaded scene by kind (class names, as Mitsuba reports them)."""

    shapes: list[str] = field(default_factory=list)
    bsdfs: list[str] = field(default_factory=list)
    emitters: list[str] = field(default_factory=list)
    sensor: list[str] = field(default_factory=list)
    approximations: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        def fmt(names):
            counts = {}
            for n in names:
                counts[n] = counts.get(n, 0) + 1
            return ", ".join(f"{n}" + (f" x{c}" if c > 1 else "") for n, c in counts.items()) or "none"

        out = [f"shapes: {fmt(self.shapes)}", f"BSDFs: {fmt(self.bsdfs)}", f"emitters: {fmt(self.emitters)}",
               f"sensor, sampler, film, filter: {', '.join(self.sensor)}"]
        out += [f"approximated: {a}" for a in self.approximations] or ["approximated: none known"]
        return out


def _name(obj) -> str:
    """Mitsuba's class name; for a plugin written in Python (class name "BSDF" and the like) its class."""
    name = obj.class_name()
    return type(obj).__name__ if name in ("BSDF", "Emitter", "Shape", "Integrator", "Sensor") else name


def inventory(scene: mi.Scene) -> Inventory:
    """Walk the scene's objects: shapes and their BSDFs, emitters, the first sensor and its parts,
    and the integrator's own list of approximations when it has one (``integrator.approximations``,
    a list or a function of the scene)."""
    inv = Inventory()
    for shape in scene.shapes():
        inv.shapes.append(_name(shape))
        bsdf = shape.bsdf()
        if bsdf is None:
            continue
        inv.bsdfs.append(_name(bsdf))
    for e in scene.emitters():
        inv.emitters.append(_name(e))
    sensor = scene.sensors()[0]
    film = sensor.film()
    inv.sensor = [sensor.class_name(), sensor.sampler().class_name(), film.class_name(), film.rfilter().class_name()]
    integ = scene.integrator()
    listed = getattr(integ, "approximations", None)
    if callable(listed):
        listed = listed(scene)
    if listed:  # whitted's include what its rough lobes get (glossy rays, or shadow rays only and why)
        inv.approximations += [str(a) for a in listed]
    return inv


@dataclass
class Prepared:
    scene: mi.Scene
    config: object            # the whitted integrator's parsed settings
    notes: list[str]
    source: Path
    resolution: tuple[int, int] | None


def load(path: str | Path, resolution: tuple[int, int] | None = None, integrator: dict | None = None) -> Prepared:
    """The scene as ``whitted`` renders it, with the comparison's settings (see the module)."""
    from whitted_plugin.scene_io import LoadOptions, load_scene

    R.ensure_variant()
    path = Path(path)
    overrides = dict(integrator or {})
    notes: list[str] = []

    def _load(res):
        opts = LoadOptions(integrator=overrides, resolution=res)
        scene = load_scene(path, opts)
        return scene, opts

    scene, opts = _load(resolution)
    if resolution is None:
        w, h = scene.sensors()[0].film().crop_size()
        if max(w, h) > MAX_SIDE:
            k = MAX_SIDE / max(w, h)
            resolution = (max(1, round(w * k)), max(1, round(h * k)))
            notes.append(f"rendered at {resolution[0]}x{resolution[1]} (the scene's {w}x{h} scaled down; "
                         "use --resolution)")
            scene, opts = _load(resolution)
    c = scene.integrator().config
    changed = {}
    for name, value in PHYSICAL.items():
        now = getattr(c, name)
        differs = any(float(v) != 0.0 for v in np.ravel(now)) if name == "ambient" else now != value
        if differs and name not in overrides:
            changed[name] = (now, value)
    if changed:
        overrides.update({k: v for k, (_, v) in changed.items()})
        scene, opts = _load(resolution)
        c = scene.integrator().config
        for k, (old, new) in changed.items():
            old_text = ", ".join(f"{float(v):g}" for v in np.ravel(old)) if k == "ambient" else old
            notes.append(f"{k} {old_text} -> {new} for the comparison: path has no counterpart of that model "
                         "(it is checked by the suite's closed-form cases)")
    glossy = {k: v for k, v in reference.glossy_overrides(scene).items() if k not in overrides}
    if glossy:  # path's glossy wrapper samples glossy lobes at every hit: so must whitted
        notes.append(", ".join(f"{k} {getattr(c, k)} -> {v}" for k, v in glossy.items()) + " for the comparison: "
                     "path samples the glossy lobes at every hit (one ray each, so the tree does not grow)")
        overrides.update(glossy)
        scene, opts = _load(resolution)
        c = scene.integrator().config
    notes += opts.notes
    return Prepared(scene, c, notes, path, resolution)


def _path_integrator(config) -> mi.Integrator:
    d = config.max_depth + 1
    return mi.load_dict({"type": "path", "max_depth": d, "rr_depth": 10 * d,
                         "hide_emitters": bool(config.hide_emitters)})


def _reference_scene(prep: Prepared):
    """The same scene with every BSDF wrapped: returns (scene, restore) where ``restore()`` undoes it."""
    shapes = list(prep.scene.shapes())
    glossy = reference.wraps_glossy(prep.config)
    if not any(s.class_name() == "Instance" for s in shapes):
        saved = [s.bsdf() for s in shapes]
        for s in shapes:
            s.set_bsdf(mi.load_dict(reference.wrap(s.bsdf(), glossy)))

        def restore():
            for s, b in zip(shapes, saved, strict=True):
                s.set_bsdf(b)

        return prep.scene, restore
    if prep.source.suffix.lower() == ".xml":
        from whitted_plugin.scene_io import LoadOptions, load_scene

        scene = load_scene(prep.source, LoadOptions(resolution=prep.resolution),
                           xml_edit=lambda root: wrap_xml_bsdfs(root, glossy))
        return scene, lambda: None
    from whitted_plugin import usd

    d = usd.scene_dict(prep.source, resolution=prep.resolution)
    return mi.load_dict(_wrap_dict(d, glossy), parallel=False), lambda: None


def wrap_xml_bsdfs(root, glossy: bool = False) -> None:
    """Put the wrapper around every BSDF of a Mitsuba XML ``<scene>`` (an ElementTree element), shape
    groups included: named BSDF definitions at the top (so every ``<ref>`` to one gets the wrapped
    one), each shape's own ``<bsdf>``, and a wrapped diffuse for shapes with none. ``glossy``: the
    wrapper samples glossy lobes too (:func:`whitted_plugin.reference.wrap`)."""
    import xml.etree.ElementTree as ET

    name = reference.register()

    def wrapped(bsdf):
        outer = ET.Element("bsdf", type=name)
        if glossy:
            ET.SubElement(outer, "boolean", name="glossy", value="true")
        for key in ("id", "name"):
            if key in bsdf.attrib:
                outer.set(key, bsdf.attrib.pop(key))
        bsdf.set("name", "nested")
        outer.append(bsdf)
        return outer

    for i, child in enumerate(list(root)):
        if child.tag == "bsdf":
            root.remove(child)
            root.insert(i, wrapped(child))
    for shape in root.iter("shape"):
        if shape.get("type") in ("shapegroup", "instance"):
            continue
        kids = list(shape)
        bsdfs = [k for k in kids if k.tag == "bsdf"]
        for b in bsdfs:
            shape.remove(b)
            shape.insert(kids.index(b), wrapped(b))
        if not bsdfs and not any(k.tag == "ref" for k in kids):
            shape.append(wrapped(ET.Element("bsdf", type="diffuse")))


def _wrap_dict(d: dict, glossy: bool = False) -> dict:
    """A scene dictionary with the wrapper around every shape's BSDF, shape groups included."""
    out = {}
    for key, value in d.items():
        if isinstance(value, mi.Shape):
            value.set_bsdf(mi.load_dict(reference.wrap(value.bsdf(), glossy)))
        elif isinstance(value, dict) and value.get("type") == "shapegroup":
            value = _wrap_dict(value, glossy)
        elif isinstance(value, dict) and "bsdf" in value:
            value = dict(value, bsdf=reference.wrap(value["bsdf"], glossy))
        elif isinstance(value, dict) and value.get("type") in _SHAPES:
            value = dict(value, bsdf=reference.wrap({"type": "diffuse"}, glossy))
        out[key] = value
    return out


_SHAPES = {"sphere", "rectangle", "disk", "cube", "cylinder", "obj", "ply", "serialized", "bsplinecurve",
           "linearcurve", "sdfgrid", "ellipsoids", "ellipsoidsmesh"}


def _rgb(xyz: np.ndarray) -> np.ndarray:
    return np.einsum("ij,hwj->hwi", _XYZ_TO_RGB, xyz).astype(np.float32)


class NoReference(RuntimeError):
    """Whitted rendered the scene but Mitsuba's path, the reference, fails on it."""


def check(path: str | Path, resolution: tuple[int, int] | None = None, spp: int = 256, spp_test: int | None = None,
          integrator: dict | None = None, seed: int = 0) -> Outcome:
    """The comparison of one scene file (see the module); ``spp`` is path's, ``spp_test`` whitted's
    (default ``spp // 8``, at least 4)."""
    prep = load(path, resolution, integrator)
    spp_test = spp_test or max(4, spp // 8)
    cfg = prep.config
    w = R.scene_moments(prep.scene, prep.scene.integrator(), spp_test, seed=seed)
    inv = inventory(prep.scene)  # after the render: the integrator lists what that scene needed approximated
    ref_scene, restore = _reference_scene(prep)
    failure = None
    try:
        p = R.scene_moments(ref_scene, _path_integrator(cfg), spp, seed=seed + 1)
    except Exception as exc:
        root = exc
        while root.__cause__ is not None:  # Dr.Jit's custom-op errors say "see above": the cause is the message
            root = root.__cause__
        failure = f"{type(root).__name__}: {str(root).strip().splitlines()[0]}"
        del root  # its traceback holds the scene
    finally:
        restore()
    if failure is not None:
        # While the scene of a failed Mitsuba render is alive, later renders in the process fail too
        # (measured with timed_sunsky: the next scene's path raised the same error): drop it first,
        # and raise without the traceback that would hold it.
        del prep, ref_scene, restore, w
        gc.collect()
        raise NoReference(f"no reference: Mitsuba's path cannot render this scene ({failure}); whitted rendered it")
    mean_ref = float(np.mean(p.mean))
    ratio = float(np.mean(w.mean)) / mean_ref if mean_ref else float("nan")
    width, height = prep.scene.sensors()[0].film().crop_size()
    metrics, comparisons = path_comparison(w, p, "Whitted-transport path",
                                           "path, every BSDF wrapped (Whitted's transport)", NOISE_SE, _rgb)
    metrics += [
        Metric("mean |whitted - path| / path", mean_relative_error(w.mean, p.mean), None, "info",
               "per pixel, noise of both included"),
        Metric("image mean whitted / path", ratio, None, "info", "for reading"),
    ]
    notes = [f"scene {prep.source} at {width}x{height}; whitted max_depth {cfg.max_depth} -> path max_depth "
             f"{cfg.max_depth + 1}, rr_depth {10 * (cfg.max_depth + 1)}, hide_emitters {bool(cfg.hide_emitters)}"]
    notes += prep.notes + inv.lines()
    notes.append(f"whitted {w.seconds:.1f} s, path {p.seconds:.1f} s")
    out = Outcome(metrics=metrics, comparisons=comparisons, notes=notes)
    out.inventory = inv  # for the command line and scripts/plugin_table.py
    return out


def case_for(path: str | Path, resolution=None, spp: int = 256, spp_test: int | None = None,
             integrator: dict | None = None) -> Case:
    name = Path(path).name
    return Case(name, "Mitsuba path (scene)",
                f"{path}: whitted against Mitsuba's path with every BSDF wrapped to compute Whitted's transport "
                "(per-pixel Z-test with Sidak's correction, mean error within noise).",
                lambda _q: check(path, resolution, spp, spp_test, integrator))


def run(path, resolution=None, spp: int = 256, spp_test: int | None = None, integrator: dict | None = None) -> CaseRun:
    """One scene as a suite case: a crash is an ``error`` with its reason, as in the suite."""
    from .case import QUICK
    from .runner import run_case

    t0 = time.perf_counter()
    r = run_case(case_for(path, resolution, spp, spp_test, integrator), QUICK)
    r.seconds = time.perf_counter() - t0
    return r
