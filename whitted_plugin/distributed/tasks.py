"""What a Dask worker runs: one frame (or one band of a frame) of a scene it loads itself.

A task carries plain data (a :class:`FrameTask`): the scene's path, the settings, the frame, the
band and where the file goes. The worker loads the scene from that path (it is never pickled)
and keeps the last few scenes it loaded, keyed by path, file time and settings, so the bands of
one frame and a re-run frame reuse them; Dr.Jit's kernel cache lives in the worker process, so
only a worker's first frame compiles. A frame is written by the worker, atomically
(:func:`whitted_plugin.imageio.write_image`); a band comes back as pixels for the client to
assemble. Bad input is not an exception (which Dask would retry and wrap) but a result carrying
the scene's one-line error.
"""

from __future__ import annotations

import os
import socket
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCENES_KEPT = 2  # scenes a worker keeps loaded (the current frame's and the one before)

_scenes: OrderedDict = OrderedDict()


@dataclass(frozen=True)
class FrameTask:
    """One frame or band to render; plain data, the same for every worker."""

    scene: str  # absolute path every worker can read
    frame: float | None
    integrator: tuple  # the whitted parameters, as sorted (name, value) pairs
    variant: str | None = None
    resolution: tuple[int, int] | None = None
    camera: str | None = None
    seed: int = 0
    spp: int | None = None
    output: str | None = None  # the frame's file; None: return the pixels (bands)
    band: tuple[int, int] | None = None  # (i, n): band i of n (tiles.split_rows); None: the whole frame
    still: bool = False  # the scene is this frame's own file (a '#' pattern): read it at its own time


@dataclass
class TaskResult:
    """What a task did (``error`` set: the scene's one-line error, nothing written)."""

    task: FrameTask
    worker: str = ""
    seconds: float = 0.0  # rendering alone
    load_seconds: float = 0.0  # 0 when the scene was already loaded
    rays: int = 0
    file: str | None = None
    pixels: object = None  # (rows, W, C) float32 for a band
    channels: list = field(default_factory=list)
    height: int = 0
    error: str | None = None


def worker_name() -> str:
    """This worker's Dask address, or host and process id outside a worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def _scene(task: FrameTask):
    """The task's scene, loaded now or kept from an earlier task; returns ``(scene, load seconds)``."""
    from ..scene_io import LoadOptions, load_scene

    path = Path(task.scene)
    mtime = path.stat().st_mtime_ns if path.is_file() else None  # a missing file: load_scene says so
    time_code = None if task.still else task.frame
    key = repr((task.scene, mtime, task.variant, task.integrator, task.resolution, task.camera, time_code))
    if key in _scenes:
        _scenes.move_to_end(key)
        return _scenes[key], 0.0
    t0 = time.perf_counter()
    options = LoadOptions(integrator=dict(task.integrator), resolution=task.resolution, camera=task.camera,
                          frame=time_code)
    scene = load_scene(path, options)
    _scenes[key] = scene
    while len(_scenes) > SCENES_KEPT:
        _scenes.popitem(last=False)
    return scene, time.perf_counter() - t0


def render_task(task: FrameTask) -> TaskResult:
    """Render ``task`` on this worker (see the module docstring)."""
    import whitted_plugin

    from ..errors import SceneError
    from ..imageio import write_image
    from ..integrators.film import channel_names

    result = TaskResult(task, worker_name())
    if task.variant is not None:
        whitted_plugin.set_variant(task.variant)
    try:
        scene, result.load_seconds = _scene(task)
    except (SceneError, OSError) as e:
        result.error = str(e)
        return result
    integrator, sensor = scene.integrator(), scene.sensors()[0]
    spp = task.spp or sensor.sampler().sample_count()
    width, result.height = (int(v) for v in sensor.film().crop_size())
    result.channels = channel_names(sensor.film(), integrator.config.aovs)
    t0 = time.perf_counter()
    if task.band is None:
        pixels = integrator.render(scene, sensor, seed=task.seed, spp=spp).numpy()
    else:
        from .tiles import render_band, split_rows

        rows = split_rows(result.height, task.band[1])
        if task.band[0] >= len(rows):  # more bands asked for than the image has rows
            result.pixels = np.zeros((0, width, len(result.channels)), np.float32)
            return result
        pixels = render_band(integrator, scene, sensor, *rows[task.band[0]], task.seed, spp)
    result.seconds = time.perf_counter() - t0
    result.rays = integrator.stats.rays
    if task.output is not None:
        result.file = str(write_image(task.output, pixels, result.channels))
    else:
        result.pixels = pixels
    return result


def ping() -> str:
    """A task that does nothing (the bench times the scheduler's round trip with it)."""
    return worker_name()
