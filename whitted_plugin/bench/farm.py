"""Item 8: rendering an animation on Dask workers (:mod:`whitted_plugin.distributed`).

A stage of ``frames`` frames (a ball crossing a lit box, written with pxr) is rendered, one task
per frame, on a local cluster of 1 and then of 2 worker processes. Each cluster is warmed first
(every worker renders one frame, so its kernels are compiled and its modules imported); the job's
wall time (the median of ``REPEATS`` jobs) is then the figure, and the speed-up is the 1-worker
time over the 2-worker time. On a machine with fewer cores than workers the workers share them
(Dr.Jit's thread pool in each), so the speed-up says what a second process buys beyond the first
one's threads.

The per-task overhead: the scheduler's round trip (a task that does nothing, submitted and its
result fetched, median of ``ROUND_TRIPS``) and the scene load on a warm worker (the frame's
stage read and the Mitsuba scene built in a process that has loaded others; median over the
job's frames).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROUND_TRIPS = 20
WORKER_COUNTS = (1, 2)
REPEATS = 3  # jobs per cluster; the median time is the figure (a shared machine only slows runs down)


def write_animation(path: Path, frames: int) -> Path:
    """A ball moving across a box under a point light, the time codes 1..``frames``."""
    from pxr import Gf, Usd, UsdGeom, UsdLux

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(frames)
    UsdGeom.Camera.Define(stage, "/cam").AddTranslateOp().Set(Gf.Vec3d(0, 1, 6))
    move = UsdGeom.Sphere.Define(stage, "/ball").AddTranslateOp()
    for f in range(1, frames + 1):
        move.Set(Gf.Vec3d(-2 + 4 * (f - 1) / max(1, frames - 1), 1, 0), f)
    ground = UsdGeom.Cube.Define(stage, "/ground")
    ground.AddTranslateOp().Set(Gf.Vec3d(0, -1, 0))
    ground.AddScaleOp().Set(Gf.Vec3f(5, 1, 5))
    lamp = UsdLux.SphereLight.Define(stage, "/lamp")
    lamp.CreateRadiusAttr(0.0)
    lamp.CreateIntensityAttr(50.0)
    lamp.AddTranslateOp().Set(Gf.Vec3d(2, 5, 3))
    stage.GetRootLayer().Save()
    return path


def round_trip_s(client, count: int = ROUND_TRIPS) -> float:
    """Median seconds of one task that does nothing, from submit to result."""
    from ..distributed.tasks import ping

    times = []
    for _ in range(count):
        t0 = time.perf_counter()
        client.submit(ping, pure=False).result()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(frames: int, res: tuple[int, int], spp: int = 1) -> dict:
    """The 24-frame (``frames``) job's time on 1 and 2 local workers, and the per-task overhead."""
    from .. import settings
    from ..distributed import cluster, job
    from ..distributed.frames import manifest_path
    from ..distributed.tasks import FrameTask, render_task

    integrator = tuple(sorted(settings.to_mitsuba({"aa": "grid", "aa_grid": 2}).items()))
    runs = {}
    with tempfile.TemporaryDirectory(prefix="whitted-bench-farm-") as tmp:
        folder = Path(tmp)
        scene = write_animation(folder / "animation.usda", frames)
        base = FrameTask(scene=str(scene), frame=None, integrator=integrator, resolution=res, spp=spp)
        for n in WORKER_COUNTS:
            with cluster.connect(None, n) as client:
                client.wait_for_workers(n)
                warm = [client.submit(render_task, replace(base, frame=1), pure=False, workers=[w])
                        for w in client.scheduler_info()["workers"]]
                client.gather(warm)
                out = folder / f"w{n}" / "frame_####.exr"
                out.parent.mkdir()
                render_job = job.RenderJob(base, list(range(1, frames + 1)), str(out), manifest_path(out))
                loads, summaries = [], []
                for _ in range(REPEATS):
                    summaries.append(job.run(client, render_job,
                                             on_task=lambda r, loads=loads: loads.append(r.load_seconds)))
                summary = sorted(summaries, key=lambda s: s.seconds)[len(summaries) // 2]
                runs[n] = {"seconds": summary.seconds, "frames_per_s": frames / summary.seconds,
                           "all_seconds": [s.seconds for s in summaries], "rays": summary.rays,
                           "workers_used": len(summary.workers),
                           "render_s_per_frame": sum(w.seconds for w in summary.workers.values()) / frames,
                           "scene_load_s": statistics.median(loads)}
                if n == max(WORKER_COUNTS):
                    runs[n]["round_trip_s"] = round_trip_s(client)
    one, two = runs[1], runs[2]
    return {"frames": frames, "resolution": list(res), "aa": "grid 2x2", "runs": {str(k): v for k, v in runs.items()},
            "speedup_2_vs_1": one["seconds"] / two["seconds"], "round_trip_s": two["round_trip_s"],
            "scene_load_warm_s": two["scene_load_s"]}
