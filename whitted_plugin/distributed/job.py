"""The client side of a distributed render: submit the tasks, follow them, write the manifest.

One task per frame, or per band of a frame (``tiles``); every task goes to Dask with
``retries``, and a task whose worker dies is rescheduled on another worker by Dask itself (up to
its ``distributed.scheduler.allowed-failures``). A task that reports bad input stops the job: the
other tasks are cancelled, the files of finished frames stay, and the scene's one-line error is
raised as :class:`JobInputError`. Frames finished in an earlier run of the same job are skipped
with ``resume``. Ctrl-C (``KeyboardInterrupt``) cancels every task; frames are written atomically,
so nothing partial is left, and a frame that a worker was finishing is either complete or absent.
"""

from __future__ import annotations

import time
import uuid
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

from .frames import frame_path
from .manifest import Manifest
from .tasks import FrameTask, TaskResult, render_task
from .tiles import assemble

RETRIES = 2  # re-runs of a task that raised (a worker that died is Dask's allowed-failures)


class JobInputError(ValueError):
    """A task failed on bad input; the message is the scene's one-line error."""


class JobError(RuntimeError):
    """A task failed for another reason after its retries (or its workers kept dying)."""


@dataclass
class RenderJob:
    """Frames of one scene with one set of settings (``base`` holds everything but frame and band)."""

    base: FrameTask
    frames: list  # frame numbers, or [None] for the scene's own time
    output: str  # absolute path, with '#' where the frame number goes
    manifest: Path
    tiles: int = 1
    resume: bool = False

    def description(self) -> dict:
        """What makes two runs the same job (their manifests then continue each other)."""
        b = self.base
        return {"scene": b.scene, "integrator": [list(p) for p in b.integrator], "variant": b.variant,
                "resolution": list(b.resolution) if b.resolution else None, "camera": b.camera, "seed": b.seed,
                "spp": b.spp, "output": self.output}


@dataclass
class WorkerTotals:
    tasks: int = 0
    seconds: float = 0.0
    rays: int = 0


@dataclass
class JobSummary:
    frames_done: list = field(default_factory=list)
    frames_skipped: list = field(default_factory=list)
    seconds: float = 0.0
    workers: dict = field(default_factory=lambda: defaultdict(WorkerTotals))

    @property
    def rays(self) -> int:
        return sum(w.rays for w in self.workers.values())


def _tasks(job: RenderJob, frames: list) -> list[FrameTask]:
    tasks = []
    per_frame_files = "#" in Path(job.base.scene).name
    for f in frames:
        out = str(frame_path(job.output, f)) if f is not None else job.output
        frame = replace(job.base, frame=f, scene=str(frame_path(job.base.scene, f)), still=True) \
            if per_frame_files else replace(job.base, frame=f)
        if job.tiles <= 1:
            tasks.append(replace(frame, output=out))
        else:
            tasks += [replace(frame, output=None, band=(i, job.tiles)) for i in range(job.tiles)]
    return tasks


def run(client, job: RenderJob, on_task=None) -> JobSummary:
    """Render ``job`` on ``client``'s cluster; ``on_task(result)`` is called after every task."""
    from distributed import as_completed

    from ..imageio import write_image

    t0 = time.perf_counter()
    manifest = Manifest.resume(job.manifest, job.description()) if job.resume else Manifest(job.manifest,
                                                                                             job.description())
    manifest.write()  # the job is recorded before any frame is
    summary = JobSummary()
    todo = [f for f in job.frames if not (job.resume and manifest.done(f))]
    summary.frames_skipped = [f for f in job.frames if f not in todo]
    tasks = _tasks(job, todo)
    token = uuid.uuid4().hex[:8]
    futures = [client.submit(render_task, t, key=f"whitted-{token}-{t.frame}-{t.band[0] if t.band else 'all'}",
                             retries=RETRIES, pure=False) for t in tasks]
    bands: dict = defaultdict(list)
    try:
        for future in as_completed(futures):
            if future.status == "error":
                exc = future.exception()
                last = (str(exc).strip().splitlines() or [""])[-1]
                raise JobError(f"a task of {future.key} failed: {type(exc).__name__}: {last}")
            result: TaskResult = future.result()
            if result.error is not None:
                raise JobInputError(result.error)
            task = result.task
            totals = summary.workers[result.worker]
            totals.tasks += 1
            totals.seconds += result.seconds
            totals.rays += result.rays
            if task.band is not None:
                bands[task.frame].append(result)
                if len(bands[task.frame]) == job.tiles:
                    parts = bands.pop(task.frame)
                    image = assemble([(r.task.band[0], r.pixels) for r in parts if r.pixels.shape[0]],
                                     parts[0].height)
                    out = frame_path(job.output, task.frame) if task.frame is not None else Path(job.output)
                    _finish(manifest, summary, task.frame, str(write_image(out, image, parts[0].channels)), parts)
            else:
                _finish(manifest, summary, task.frame, result.file, [result])
            if on_task is not None:
                on_task(result)
    except BaseException:
        client.cancel(futures)
        raise
    summary.seconds = time.perf_counter() - t0
    return summary


def _finish(manifest: Manifest, summary: JobSummary, frame, file: str, parts: list[TaskResult]) -> None:
    summary.frames_done.append(frame)
    manifest.add(frame, {
        "file": file, "seconds": round(sum(r.seconds for r in parts), 4), "rays": sum(r.rays for r in parts),
        "workers": sorted({r.worker for r in parts}), "tasks": len(parts)})
