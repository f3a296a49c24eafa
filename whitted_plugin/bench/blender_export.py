"""Blender export speed: a heavy mesh from Blender's depsgraph to a Mitsuba scene ready to trace.

The Blender add-on's writer (``blender_addon/export``) writes the evaluated depsgraph to USD and
the reader loads it; issue 11 measured 8.3 s for a 786k-triangle mesh through a 185 MB text
``.usda``. :func:`measure` times the same path, binary ``.usdc`` against text ``.usda``: export,
load (USD read and ``mi.load_dict``, the scene then ready to trace) and one small render.

Blender runs in a subprocess of its own (``python -m whitted_plugin.bench.blender_export OUT``):
the ``bpy`` module keeps global state and must not meet the bench's Mitsuba variant. Skipped, with
the reason, when ``bpy`` is not installed or the add-on's sources are not beside the package (an
installed wheel has no ``blender_addon``).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRID = (768, 512)  # quads: 2 x 768 x 512 = 786,432 triangles
RESOLUTION = (160, 120)


def addon_root() -> Path | None:
    """The checkout holding ``blender_addon/`` beside this package, or None."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "blender_addon" / "export" / "__init__.py").is_file() else None


def measure(timeout: float = 600.0) -> dict:
    """The timings (seconds, MB) of the child run, or ``{"skipped": reason}``."""
    if importlib.util.find_spec("bpy") is None:
        return {"skipped": "bpy is not installed: the Blender export timing needs the bpy module"}
    if addon_root() is None:
        return {"skipped": "blender_addon/ is not beside whitted_plugin (run the bench from a checkout)"}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "blender_export.json"
        proc = subprocess.run([sys.executable, "-m", "whitted_plugin.bench.blender_export", str(out)],
                              capture_output=True, text=True, timeout=timeout)
        if not out.is_file():
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-5:]
            return {"skipped": "the Blender child failed: " + " | ".join(tail)}
        return json.loads(out.read_text())


def _grid_mesh(bpy, nx: int, ny: int):
    """A gently waved grid of nx x ny quads, built with ``foreach_set`` (no Python loop per face)."""
    import numpy as np

    xs, ys = np.meshgrid(np.linspace(-2, 2, nx + 1), np.linspace(-1.4, 1.4, ny + 1))
    co = np.stack([xs, ys, 0.1 * np.sin(4 * xs) * np.cos(4 * ys)], -1).reshape(-1, 3).astype(np.float32)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    v0 = (j * (nx + 1) + i).ravel()
    quads = np.stack([v0, v0 + 1, v0 + nx + 2, v0 + nx + 1], -1).astype(np.int32)
    me = bpy.data.meshes.new("heavy")
    me.vertices.add(len(co))
    me.vertices.foreach_set("co", co.ravel())
    me.loops.add(quads.size)
    me.loops.foreach_set("vertex_index", quads.ravel())
    me.polygons.add(len(quads))
    me.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    me.update(calc_edges=True)
    me.validate()
    return me


def _child(out: Path) -> None:
    """In Blender: the heavy mesh under a camera and a light, exported, loaded and rendered."""
    import math

    import bpy

    sys.path.insert(0, str(addon_root()))
    import whitted_plugin
    from blender_addon import export, pipeline

    scene = bpy.context.scene
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    heavy = bpy.data.objects.new("heavy", _grid_mesh(bpy, *GRID))
    scene.collection.objects.link(heavy)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.location, cam.rotation_euler = (0, -4.5, 3.0), (math.radians(55), 0, 0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    scene.collection.objects.link(sun)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    whitted_plugin.register()
    import mitsuba as mi

    res: dict = {"triangles": 2 * GRID[0] * GRID[1], "resolution": list(RESOLUTION), "variant": mi.variant()}
    with tempfile.TemporaryDirectory(dir=bpy.app.tempdir or None) as folder:
        for fmt in ("usdc", "usda"):
            path = Path(folder) / f"heavy.{fmt}"
            t0, c0 = time.perf_counter(), time.process_time()
            summary = export.write_stage(depsgraph, str(path), resolution=RESOLUTION, integrator={})
            t1, c1 = time.perf_counter(), time.process_time()
            opts = pipeline.RenderOptions(resolution=RESOLUTION, samples=1,
                                          integrator={"type": "whitted", "aovs": "depth,normal"},
                                          meters_per_unit=summary.meters_per_unit)
            loaded, spp = pipeline.load(str(path), opts, mi.variant())
            t2, c2 = time.perf_counter(), time.process_time()
            frame = pipeline.render(loaded, spp, opts)
            # CPU seconds (all threads) beside the wall clock: on a shared machine the wall clock
            # also counts other processes' turns.
            res[fmt] = {"export_seconds": t1 - t0, "load_seconds": t2 - t1, "ready_seconds": t2 - t0,
                        "export_cpu_seconds": c1 - c0, "load_cpu_seconds": c2 - c1,
                        "render_seconds": frame.seconds, "file_mb": path.stat().st_size / 2**20}
    out.write_text(json.dumps(res, indent=1))


def describe(res: dict) -> str:
    """One line per format, for the bench's log."""
    if "skipped" in res:
        return f"blender export: skipped ({res['skipped']})"
    lines = [f"blender export of {res['triangles']:,} triangles ({res['variant']}):"]
    for fmt in ("usdc", "usda"):
        r = res[fmt]
        lines.append(f"  {fmt}: export {r['export_seconds']:.2f} s + load {r['load_seconds']:.2f} s = ready in "
                     f"{r['ready_seconds']:.2f} s (CPU {r['export_cpu_seconds']:.2f} + {r['load_cpu_seconds']:.2f} s; "
                     f"{r['file_mb']:.0f} MB); render {r['render_seconds']:.2f} s")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        import os

        _child(Path(sys.argv[1]))
        os._exit(0)  # skip Blender's slow teardown
    print(describe(measure()))
