"""Item 7: large PointInstancers, the time from a USD file to the first image against the instance count.

Each count is a stage written with pxr: a PointInstancer of boxes (a ``Cube`` prototype, 12
triangles) on a square grid seen from above, a distant light. One fresh process
(``python -m whitted_plugin.bench.instancers``) reads, builds, loads and renders each stage in
turn (after an unreported one-point stage, so that no count pays the process's first kernels), counts
ascending, and reports per count the seconds of each step, the first and a warm render
at ``width`` x ``height``, and its peak resident set so far (``VmHWM``; with ascending counts it is
the largest count's). ``instance_counts`` adds rows with the builder forced to keep one Mitsuba
``instance`` per point (the representation before issue 12), to show why it is not used.

Targets (issue 12): 7,000 instances in under 2 s and 100,000 in under 10 s at 640x480, under 2 GB.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS_S = {7_000: 2.0, 100_000: 10.0}
TARGET_GIB = 2.0


def write_stage(path: Path, count: int) -> None:
    """A PointInstancer of ``count`` boxes 0.6 wide on a unit grid, a camera above it, a distant light."""
    import numpy as np
    from pxr import Gf, Usd, UsdGeom, UsdLux, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    side = math.ceil(math.sqrt(count))
    pi = UsdGeom.PointInstancer.Define(stage, "/World/Boxes")
    box = UsdGeom.Cube.Define(stage, "/World/Boxes/Protos/Box")
    box.GetSizeAttr().Set(0.6)
    pi.GetPrototypesRel().SetTargets([box.GetPath()])
    i = np.arange(count)
    pos = np.stack([i % side - side / 2, np.zeros(count), i // side - side / 2], axis=1).astype(np.float32)
    pi.GetPositionsAttr().Set(Vt.Vec3fArray.FromNumpy(pos))
    pi.GetProtoIndicesAttr().Set(Vt.IntArray.FromNumpy(np.zeros(count, np.int32)))
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0.9 * side, 0.6 * side))
    cam.AddRotateXOp().Set(-55.0)
    cam.GetFocalLengthAttr().Set(18.0)
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.GetIntensityAttr().Set(2.0)
    sun.GetNormalizeAttr().Set(True)
    sun.AddRotateXYZOp().Set(Gf.Vec3f(-60, 30, 0))
    stage.GetRootLayer().Save()


def _peak_mib() -> float:
    """This process's peak resident set (``VmHWM``) in MiB."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmHWM:"))


def _one(path: Path, count: int, width: int, height: int, spp: int) -> dict:
    import drjit as dr
    import mitsuba as mi

    from whitted_plugin import usd

    from .common import sync

    t0 = time.perf_counter()
    spec = usd.read(path, resolution=(width, height))
    t1 = time.perf_counter()
    d = usd.scene_dict(spec)
    t2 = time.perf_counter()
    scene = mi.load_dict(d, parallel=False)
    t3 = time.perf_counter()
    times = []
    for _ in range(2):
        s = time.perf_counter()
        dr.eval(mi.render(scene, spp=spp))
        sync()
        times.append(time.perf_counter() - s)
    instances = sum(1 for v in d.values() if isinstance(v, dict) and v.get("type") == "instance")
    return {"count": count, "read_s": t1 - t0, "build_s": t2 - t1, "load_s": t3 - t2, "first_render_s": times[0],
            "warm_render_s": times[1], "seconds": t3 - t0 + times[0], "shapes": len(scene.shapes()),
            "mitsuba_instances": instances, "peak_rss_mib": _peak_mib()}


def _worker(args: argparse.Namespace) -> dict:
    import whitted_plugin

    whitted_plugin.set_variant(args.variant)
    from whitted_plugin.usd import flatten

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        warm_up = Path(tmp) / "warm_up.usda"  # the process's first kernels, not a count's, pay tracing
        write_stage(warm_up, 1)
        _one(warm_up, 1, args.width, args.height, args.spp)
        for representation, counts in (("instances", args.instance_counts), ("flattened", args.counts)):
            for count in sorted(int(c) for c in counts.split(",") if c):
                path = Path(tmp) / f"boxes_{count}.usda"
                write_stage(path, count)
                saved = flatten.SMALL_PROTOTYPE, flatten.SMALL_TOTAL
                if representation == "instances":  # every point a Mitsuba instance
                    flatten.SMALL_PROTOTYPE = flatten.SMALL_TOTAL = 0
                try:
                    rows.append({"representation": representation, **_one(path, count, args.width, args.height,
                                                                          args.spp)})
                finally:
                    flatten.SMALL_PROTOTYPE, flatten.SMALL_TOTAL = saved
    return {"rows": rows}


def _slope(rows: list[dict]) -> float | None:
    """Log-log slope of seconds against count from the first to the last row."""
    if len(rows) < 2 or rows[0]["count"] == rows[-1]["count"]:
        return None
    a, b = rows[0], rows[-1]
    return math.log(b["seconds"] / a["seconds"]) / math.log(b["count"] / a["count"])


def measure(counts: list[int], width: int, height: int, spp: int, instance_counts: list[int] = ()) -> dict:
    """The curve: one fresh process renders every count (see the module)."""
    import mitsuba as mi

    cmd = [sys.executable, "-m", "whitted_plugin.bench.instancers", "--variant", mi.variant(),
           "--counts", ",".join(map(str, counts)), "--instance-counts", ",".join(map(str, instance_counts)),
           "--width", str(width), "--height", str(height), "--spp", str(spp)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ), timeout=1800)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"bench instancers worker failed (exit {r.returncode}): " + " | ".join(tail))
    rows = json.loads(r.stdout.strip().splitlines()[-1])["rows"]
    flat = [x for x in rows if x["representation"] == "flattened"]
    for x in rows:
        limit = TARGETS_S.get(x["count"]) if x["representation"] == "flattened" else None
        x["target_s"] = limit
        x["meets_target"] = None if limit is None or (width, height) != (640, 480) else bool(
            x["seconds"] < limit and x["peak_rss_mib"] / 1024 < TARGET_GIB)
    return {"resolution": [width, height], "spp": spp, "prototype": "Cube (12 triangles)", "rows": rows,
            "slope_time_vs_count": _slope(flat), "target_gib": TARGET_GIB}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m whitted_plugin.bench.instancers")
    parser.add_argument("--variant", default=None)
    parser.add_argument("--counts", default="7000")
    parser.add_argument("--instance-counts", default="")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--spp", type=int, default=4)
    print(json.dumps(_worker(parser.parse_args(argv))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
