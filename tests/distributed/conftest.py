"""A real Dask cluster on 127.0.0.1 (``dask scheduler`` and two ``dask worker`` processes, started
once per module and stopped by it) and small animated USD stages written with pxr."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

START_TIMEOUT_S = 60


@dataclass
class Cluster:
    scheduler_address: str
    scheduler: subprocess.Popen
    workers: list = field(default_factory=list)  # Popen of each `dask worker`
    ready: bool = False

    @property
    def address(self) -> str:
        """The scheduler's address, once both workers have joined (they start while other
        fixtures render their references)."""
        if not self.ready:
            with self.client() as client:
                client.wait_for_workers(len(self.workers), timeout=START_TIMEOUT_S)
            self.ready = True
        return self.scheduler_address

    def client(self):
        from distributed import Client

        return Client(self.scheduler_address, timeout=START_TIMEOUT_S)


def _dask(*args: str, log: Path) -> subprocess.Popen:
    env = dict(os.environ, DRJIT_NUM_THREADS="1")  # two workers share the two cores
    return subprocess.Popen([str(Path(sys.executable).with_name("dask")), *args], stdout=log.open("w"),
                            stderr=subprocess.STDOUT, env=env)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()  # nothing of theirs needs a clean shutdown, and a graceful one takes seconds
        proc.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The scheduler and two workers (no nanny: a killed worker stays dead)."""
    folder = tmp_path_factory.mktemp("dask")
    file = folder / "scheduler.json"
    scheduler = _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(file), log=folder / "scheduler.log")
    c = Cluster("", scheduler)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not file.exists() or not file.read_text().strip():
            assert scheduler.poll() is None, (folder / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        c.scheduler_address = json.loads(file.read_text())["address"]
        for i in range(2):
            # --preload: the worker imports the renderer as it starts, not at its first task.
            c.workers.append(_dask("worker", c.scheduler_address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                   "--host", "127.0.0.1", "--name", f"w{i}", "--preload",
                                   "whitted_plugin.distributed.tasks", log=folder / f"worker{i}.log"))
        yield c
    finally:
        for p in [*c.workers, scheduler]:
            _stop(p)


@pytest.fixture(scope="session")
def write_animation():
    """``write_animation(path, frames=6, area_light=False, shutter=None)`` writes the stage of
    :func:`_animation`."""
    return _animation


def _animation(path: Path, frames: int = 6, area_light: bool = False, shutter: tuple | None = None) -> Path:
    """A ball moving across a box lit by a lamp (a point, or a sphere of radius 0.3 whose shadow
    samples are keyed by the sample), time codes 1..``frames``; ``shutter`` (open, close) blurs
    the ball's motion."""
    from pxr import Gf, Usd, UsdGeom, UsdLux

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(frames)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 1, 6))
    if shutter is not None:
        cam.CreateShutterOpenAttr(shutter[0])
        cam.CreateShutterCloseAttr(shutter[1])
    move = UsdGeom.Sphere.Define(stage, "/ball").AddTranslateOp()
    for f in range(1, frames + 1):
        move.Set(Gf.Vec3d(-1.5 + 0.5 * f, 1, 0), f)
    ground = UsdGeom.Cube.Define(stage, "/ground")
    ground.AddTranslateOp().Set(Gf.Vec3d(0, -1, 0))
    ground.AddScaleOp().Set(Gf.Vec3f(5, 1, 5))
    lamp = UsdLux.SphereLight.Define(stage, "/lamp")
    lamp.CreateRadiusAttr(0.3 if area_light else 0.0)
    lamp.CreateIntensityAttr(50.0)
    lamp.AddTranslateOp().Set(Gf.Vec3d(2, 5, 3))
    stage.GetRootLayer().Save()
    return path
