"""Blender's own USD exporter against Cycles: scenes made in bpy, rendered by Cycles and exported with
``bpy.ops.wm.usd_export`` as a user would (stock settings, no add-on), in a subprocess of its own.

    python jobs_stock_export.py OUT_DIR

Writes ``OUT_DIR/NAME_cycles.exr`` and ``OUT_DIR/NAME.usda`` for each scene of :data:`SCENES` and
``OUT_DIR/stock_export.json`` (the scenes and timings, or ``job_error``); the test renders the USD
files with ``whitted render`` and compares.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import traceback
from pathlib import Path

import bpy
import jobs  # the scene helpers and Cycles' Whitted-comparable settings of the add-on's tests

CYCLES_SAMPLES = 128


def material(name, colour, metallic=0.0, roughness=0.5):
    """Blender's default Principled BSDF (Specular IOR Level 0.5, IOR 1.5) with these inputs."""
    return jobs.principled(name, colour, metallic, roughness, specular=0.5)


def studio(scene) -> None:
    """Default-roughness dielectrics (a floor, a ball, two boxes) under a point light."""
    jobs.clear_scene(scene)
    jobs.add_mesh(scene, "floor", jobs.make_mesh("plane", "floor"), material=material("floor", (0.8, 0.8, 0.8)))
    jobs.add_mesh(scene, "ball", jobs.make_mesh("sphere", "ball"), (0, 0, 1), material("grey", (0.5, 0.5, 0.5)),
                  smooth=True)
    jobs.add_mesh(scene, "box", jobs.make_mesh("cube", "box"), (1.2, 1.8, 0.5), material("red", (0.8, 0.1, 0.1)))
    jobs.add_mesh(scene, "box2", jobs.make_mesh("cube", "box2"), (-1.5, 1.5, 0.5),
                  material("blue", (0.1, 0.2, 0.8)))
    jobs.add_camera(scene, (0, -6.5, 4.0), (62, 0, 0))
    jobs.add_light(scene, "POINT", (2, -2, 4), energy=1000.0)


def glossy(scene) -> None:
    """Other roughnesses and a metal under an area light: a glossy ball (its mirror rays blended in), a
    polished gold box, a matt floor. (A rough metal reflects the lit floor in Cycles, which Whitted's
    transport does not: that is no material difference, docs/usd.md says by how much.)"""
    jobs.clear_scene(scene)
    jobs.add_mesh(scene, "floor", jobs.make_mesh("plane", "floor"),
                  material=material("floor", (0.6, 0.7, 0.5), roughness=0.8))
    jobs.add_mesh(scene, "ball", jobs.make_mesh("sphere", "ball"), (-0.3, 0, 1),
                  material("glossy", (0.2, 0.4, 0.7), roughness=0.2), smooth=True)
    jobs.add_mesh(scene, "box", jobs.make_mesh("cube", "box"), (1.4, 1.2, 0.5),
                  material("gold", (0.9, 0.6, 0.2), metallic=1.0, roughness=0.0))
    jobs.add_camera(scene, (0.5, -6.0, 3.5), (65, 0, 5))
    jobs.add_light(scene, "AREA", (0.5, -1.0, 4), energy=500.0, size=1.5)


SCENES = {"studio": studio, "glossy": glossy}


def cycles_settings(scene) -> None:
    """``jobs.comparable_settings`` without the add-on: its last line sets the add-on's own properties,
    which do not exist here, after every Cycles setting is made."""
    with contextlib.suppress(AttributeError):
        jobs.comparable_settings(scene, max_depth=8, samples=CYCLES_SAMPLES)


def job(out: Path) -> dict:
    scene = bpy.context.scene
    res: dict = {"scenes": {}}
    for name, make in SCENES.items():
        make(scene)
        cycles_settings(scene)
        seconds = jobs.render(scene, "CYCLES", str(out / f"{name}_cycles.exr"))
        t0 = time.perf_counter()
        bpy.ops.wm.usd_export(filepath=str(out / f"{name}.usda"))  # the exporter's defaults
        res["scenes"][name] = {"cycles_seconds": seconds, "export_seconds": time.perf_counter() - t0,
                               "size": [scene.render.resolution_x, scene.render.resolution_y]}
    return res


if __name__ == "__main__":
    out_dir = Path(sys.argv[1])
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        result = job(out_dir)
    except Exception:
        result = {"job_error": traceback.format_exc()}
    (out_dir / "stock_export.json").write_text(json.dumps(result, indent=1))
    os._exit(0)  # skip Blender's slow, noisy teardown
