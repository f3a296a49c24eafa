"""``whitted info SCENE``: what a USD scene translates to (cameras, lights, meshes, materials,
instances) and every warning, without rendering it."""

from __future__ import annotations

import argparse

from ..scene_io import USD_SUFFIXES, SceneError


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="list what a USD scene translates to, and every warning",
                       description="Translate a USD scene and list its cameras, lights, meshes, materials, "
                                   "instances and warnings (nothing is rendered).")
    p.add_argument("scene", help="USD scene file (.usd, .usda, .usdc, .usdz)")
    p.add_argument("--camera", metavar="PRIM_PATH", help="USD camera prim to check")
    p.add_argument("--frame", type=float, help="USD time code to read")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    from .main import UsageError

    path = Path(args.scene)
    if path.suffix.lower() not in USD_SUFFIXES:
        raise UsageError(f"'{path}': 'whitted info' reads USD scenes ({', '.join(USD_SUFFIXES)})")
    import whitted_plugin  # noqa: F401  (sets the variant: meshes and BSDFs are built while translating)

    from .. import usd

    logging.getLogger("whitted_plugin.usd").setLevel(logging.ERROR)  # listed below instead
    try:
        t = usd.translate(path, frame=args.frame, camera=args.camera)
        usd.build(t)  # what Mitsuba rejects is an error here too
    except SceneError as e:
        raise UsageError(str(e)) from None
    r, ctx = t.report, t.context
    time = "default" if ctx.time.IsDefault() else f"{ctx.time.GetValue():g}"
    sensor = t.scene["sensor"]
    film = sensor["film"]
    print(f"{path}: upAxis {ctx.up_axis}, metersPerUnit {ctx.meters_per_unit:g}, time {time}, "
          f"{sensor['type']} camera, {film['width']}x{film['height']}")
    sections = [("cameras", r.cameras), ("lights", r.lights), ("meshes", r.meshes), ("materials", r.materials),
                ("instances", r.instances)]
    for title, items in sections:
        print(f"{title} ({len(items)}):")
        for item in items:
            print(f"  {item}")
    print(f"notes ({len(r.notes)}):")
    for n in r.notes:
        print(f"  {n}")
    print(f"warnings ({len(r.warnings)}):")
    for w in r.warnings:
        print(f"  [{w.kind}] {w}")
    return 0
