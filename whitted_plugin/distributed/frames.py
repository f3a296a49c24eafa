"""Frame ranges (``1-240``, ``1-9:2,20``) and the file name of each frame (``OUT_####.exr``)."""

from __future__ import annotations

import re
from pathlib import Path

_HASHES = re.compile(r"#+")


def parse_frames(text: str) -> list[int]:
    """``"1-240"``, ``"1-9:2"`` (every second frame), ``"3,7,10-12"`` -> sorted distinct frame numbers."""
    frames: set[int] = set()
    for part in text.replace(" ", "").split(","):
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+)(?::(\d+))?)?", part)
        if m is None:
            raise ValueError(f"bad frame range {text!r}: expected e.g. 1-240, 1-240:2 or 1,5,9")
        first = int(m[1])
        last = int(m[2]) if m[2] is not None else first
        step = int(m[3]) if m[3] is not None else 1
        if last < first or step < 1:
            raise ValueError(f"bad frame range {part!r}: the end is before the start or the step is below 1")
        frames.update(range(first, last + 1, step))
    return sorted(frames)


def check_pattern(output: str, frames: list[int]) -> None:
    """An output name for several frames must say where the frame number goes (``####``)."""
    name = Path(output).name
    runs = _HASHES.findall(name)
    if len(runs) > 1:
        raise ValueError(f"output '{output}' has {len(runs)} runs of '#': use one, e.g. frame_####.exr")
    if not runs and len(frames) > 1:
        raise ValueError(f"output '{output}' needs '#' where the frame number goes (e.g. frame_####.exr) "
                         f"for {len(frames)} frames")


def frame_path(output: str | Path, frame: float) -> Path:
    """The file of ``frame``: the run of ``#`` in the name replaced by the zero-padded frame number
    (a time code between frames keeps its fraction: ``12.5`` in ``####`` is ``0012.5``)."""
    path = Path(output)
    whole = float(frame).is_integer()
    text = str(int(frame)) if whole else f"{float(frame):g}"
    name = _HASHES.sub(lambda m: text.zfill(len(m[0]) + (0 if whole else len(text.split(".")[1]) + 1)),
                       path.name, count=1)
    return path.with_name(name)


def manifest_path(output: str | Path) -> Path:
    """Where the manifest of a render to ``output`` goes: beside the frames, named after them."""
    path = Path(output)
    stem = _HASHES.sub("", path.stem).rstrip("._-") or "frames"
    return path.with_name(f"{stem}.manifest.json")
