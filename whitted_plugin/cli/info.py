"""``whitted info SCENE [--json]``: what a USD scene is read as (cameras, lights, meshes, materials,
instances, integrator settings) and every warning, without rendering it.

Only the reader runs (:func:`whitted_plugin.usd.read`): nothing of Mitsuba or Dr.Jit is used here,
so it runs where no backend can (the package's import then sets no variant), and what Mitsuba
itself would refuse when the scene is built is not checked beyond what the reader checks
statically (e.g. a BSDF parameter out of range).
"""

from __future__ import annotations

import argparse
import json

from .errors import UsageError


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="list what a USD scene is read as, and every warning",
                       description="Read a USD scene and list its cameras, lights, meshes, materials, "
                                   "instances, integrator settings and warnings (nothing is rendered, no "
                                   "Mitsuba variant is needed).")
    p.add_argument("scene", help="USD scene file (.usd, .usda, .usdc, .usdz)")
    p.add_argument("--camera", metavar="PRIM_PATH", help="USD camera prim to check")
    p.add_argument("--frame", type=float, help="USD time code to read")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    from .. import usd

    path = Path(args.scene)
    if path.suffix.lower() not in usd.SUFFIXES:
        raise UsageError(f"'{path}': 'whitted info' reads USD scenes ({', '.join(usd.SUFFIXES)})")
    logging.getLogger("whitted_plugin.usd").setLevel(logging.ERROR)  # listed below instead
    try:
        spec = usd.read(path, frame=args.frame, camera=args.camera)
    except usd.UsdSceneError as e:
        raise UsageError(str(e)) from None
    if args.json:
        print(json.dumps(info_json(spec), indent=1))
    else:
        print(info_text(spec))
    return 0


def info_json(spec) -> dict:
    """What ``whitted info --json`` prints."""
    r = spec.report
    c = spec.camera
    return {
        "file": spec.file,
        "upAxis": spec.up_axis,
        "metersPerUnit": spec.meters_per_unit,
        "time": spec.time,
        "camera": {"prim": c.prim, "projection": c.projection, "fov": c.fov, "fov_axis": c.fov_axis,
                   "near_clip": c.near_clip, "far_clip": c.far_clip, **_lens_json(c)},
        "camera_lenses": {p: _lens_json(k) for p, k in camera_specs(spec).items()},
        "motion": spec.motion.to_json() if spec.motion is not None else None,
        "resolution": [c.width, c.height],
        "cameras": list(spec.cameras),
        "lights": [{"id": light.name, "prim": light.prim, "kind": light.kind, "type": light.type}
                   for light in spec.lights]
        + [{"id": s.name, "prim": s.prim, "kind": "emissive shape", "type": "area"}
           for s in spec.shapes() if s.emitter is not None],
        "meshes": [{"name": s.prim, "id": s.name, "triangles": getattr(s, "triangles", None),
                    "shape": "mesh" if hasattr(s, "faces") else "sphere", "material": s.material}
                   for s in spec.shapes()],
        "materials": list(r.materials),
        "instances": list(r.instances),
        "integrator": {k: list(v) if isinstance(v, tuple) else v for k, v in spec.integrator.items()},
        "visibility": [{"prim": prim, "ids": ids, "flags": flags} for prim, ids, flags in visibility_rows(spec)],
        "spp": spec.spp,
        "notes": list(r.notes),
        "warnings": [{"kind": w.kind, "prim": w.prim, "message": w.message} for w in r.warnings],
    }


def info_text(spec) -> str:
    """What ``whitted info`` prints."""
    r = spec.report
    c = spec.camera
    time = "default" if spec.time is None else f"{spec.time:g}"
    lines = [f"{spec.file}: upAxis {spec.up_axis}, metersPerUnit {spec.meters_per_unit:g}, time {time}, "
             f"{c.projection} camera, {c.width}x{c.height}, spp {spec.spp}"]
    sections = [("cameras", r.cameras), ("lights", r.lights), ("meshes", r.meshes), ("materials", r.materials),
                ("instances", r.instances)]
    lenses = camera_specs(spec)
    for title, items in sections:
        lines.append(f"{title} ({len(items)}):")
        lines += [f"  {item}" + (f": {_lens_text(lenses[item])}" if title == "cameras" and item in lenses else "")
                  for item in items]
    moving = spec.motion.prims if spec.motion is not None else []
    lines.append(f"moving prims ({len(moving)}):")
    lines += [f"  {p} ({', '.join(t.key.rsplit('.', 1)[1] for t in spec.motion.tracks if t.prim == p)})"
              for p in moving]
    rows = visibility_rows(spec)
    lines.append(f"visibility flags ({len(rows)}):")
    lines += [f"  {prim}: {', '.join(flags)}" + (f" ({len(ids)} shapes)" if len(ids) > 1 else "")
              for prim, ids, flags in rows]
    settings = spec.integrator
    lines.append(f"integrator settings ({len(settings)}):")
    lines += [f"  {k} = {_text(v)}" for k, v in settings.items()]
    lines.append(f"notes ({len(r.notes)}):")
    lines += [f"  {n}" for n in r.notes]
    lines.append(f"warnings ({len(r.warnings)}):")
    lines += [f"  [{g.kind}] {g}" for g in r.grouped()]  # one line per kind and text, with its prims
    return "\n".join(lines)


def visibility_rows(spec) -> list[tuple[str, list[str], list[str]]]:
    """The prims with visibility flags (:mod:`whitted_plugin.usd.visibility`): (prim path, the ids of
    its shapes or instances, the integrator settings that name them), one row per prim."""
    prim_of = {}
    for item in spec.items:
        if hasattr(item, "names"):  # a point instancer: its instances, one row
            prim_of.update((name, item.prim) for name in item.names)
        elif hasattr(item, "name") and hasattr(item, "prim"):
            prim_of[item.name] = item.prim
    rows: dict = {}
    for name, flags in spec.visibility.items():
        prim = prim_of.get(name) or name
        rows.setdefault((prim, tuple(sorted(flags))), []).append(name)
    return [(prim, ids, list(flags)) for (prim, flags), ids in rows.items()]


def camera_specs(spec) -> dict:
    """Each camera of the stage as the reader reads it (lens and shutter included), by prim path."""
    from pathlib import Path

    from ..usd import camera, stage
    from ..usd.diagnostics import Report

    out = {spec.camera.prim: spec.camera} if spec.camera.prim else {}
    others = [p for p in spec.cameras if p not in out]
    if others:
        path = Path(spec.file)
        usd_stage = stage.open_stage(path)
        ctx = stage.make_context(path, usd_stage, spec.time, Report(spec.file))  # its warnings: already listed
        for p in others:
            out[p] = camera.camera_spec(ctx, usd_stage.GetPrimAtPath(p), spec.camera.resolution)
    return out


def _lens_json(c) -> dict:
    return {"aperture_radius": c.aperture_radius, "focus_distance": c.focus_distance, "shutter": list(c.shutter)}


def _lens_text(c) -> str:
    lens = (f"thin lens, aperture radius {c.aperture_radius:g} m, focus {c.focus_distance:g} m"
            if c.aperture_radius > 0 else "pinhole")
    t0, t1 = c.shutter
    return f"{c.projection}, {lens}, " + (f"shutter {t0:g} .. {t1:g}" if t1 > t0 else "shutter instant")


def _text(v) -> str:
    if isinstance(v, tuple):
        return ", ".join(f"{x:g}" if isinstance(x, float) else str(x) for x in v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:g}" if isinstance(v, float) else str(v)
