"""The JSON manifest of a distributed render: the job's settings and, per frame, its file, time,
worker and rays. Written atomically after every finished frame, so a killed job leaves a manifest
that lists exactly the frames whose files are complete."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

VERSION = 1
DEFAULT_TIME = "default"  # the key of a frame rendered at the stage's own time (no --frame)


def frame_key(frame: float | None) -> str:
    """The manifest's name of a frame: ``"12"``, ``"12.5"``, or ``"default"``."""
    return DEFAULT_TIME if frame is None else f"{float(frame):g}"


class Manifest:
    """Frames done so far (``frames[str(frame)]``) for the job described by ``job``."""

    def __init__(self, path: Path, job: dict):
        self.path, self.job = Path(path), job
        self.frames: dict[str, dict] = {}

    @classmethod
    def resume(cls, path: Path, job: dict) -> Manifest:
        """The manifest at ``path`` if it was written for the same job (scene, settings), else an empty one."""
        manifest = cls(path, job)
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError):
            return manifest
        if data.get("version") == VERSION and data.get("job") == job:
            manifest.frames = dict(data.get("frames", {}))
        return manifest

    def done(self, frame: float | None) -> bool:
        """Whether ``frame`` finished in this job and its file is still there."""
        entry = self.frames.get(frame_key(frame))
        return entry is not None and Path(entry["file"]).is_file()

    def add(self, frame: float | None, entry: dict) -> None:
        self.frames[frame_key(frame)] = entry
        self.write()

    def write(self) -> None:
        order = sorted(self.frames, key=lambda k: (k != DEFAULT_TIME, float(k) if k != DEFAULT_TIME else 0.0))
        data = {"version": VERSION, "job": self.job, "frames": {k: self.frames[k] for k in order}}
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".json", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(data, f, indent=1)
            os.replace(tmp, self.path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
