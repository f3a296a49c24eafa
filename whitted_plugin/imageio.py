"""Writing and reading images with OpenImageIO, atomically.

``.exr``: linear half/float channels (RGB, alpha, then AOVs by name); ``.png``: the RGB channels
converted to sRGB and quantised to 8 bits. A file is written to a temporary name in the same
folder and renamed into place, so a reader never sees a partial image and an interrupted write
leaves the previous file untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

FORMATS = {".exr": "linear float (all channels)", ".png": "sRGB, 8 bit (RGB)"}


class ImageWriteError(OSError):
    """The image could not be written; the message names the file."""


def _check_extension(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"cannot write '{path}': unknown image type '{ext or '(none)'}' "
                         f"(use {' or '.join(FORMATS)})")
    return ext


def check_output_path(path: str | os.PathLike) -> Path:
    """Fail early (before rendering) on an output path that cannot be written."""
    path = Path(path)
    _check_extension(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"cannot write '{path}': folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"cannot write '{path}': folder '{folder}' is not writable")
    return path


def write_image(path: str | os.PathLike, pixels: np.ndarray, channels: Sequence[str]) -> Path:
    """Write an (H, W, C) linear float image; the extension picks the format."""
    path = Path(path)
    ext = _check_extension(path)
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    if pixels.ndim != 3 or pixels.shape[2] != len(channels):
        raise ValueError(f"image of shape {pixels.shape} does not match channels {list(channels)}")
    buf = oiio.ImageBuf(pixels)
    if ext == ".png":
        buf = oiio.ImageBufAlgo.channels(buf, (0, 1, 2))
        buf = oiio.ImageBufAlgo.colorconvert(buf, "linear", "sRGB")
        fmt = oiio.UINT8
    else:
        buf.specmod().channelnames = list(channels)
        fmt = oiio.FLOAT
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=ext, dir=path.parent or ".")
    os.close(fd)
    try:
        if not buf.write(tmp, fmt):
            raise ImageWriteError(f"cannot write '{path}': {buf.geterror() or oiio.geterror()}")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return path


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, list[str]]:
    """Read any image OpenImageIO knows as (H, W, C) float32, with its channel names."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read '{path}': {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        names = list(spec.channelnames)
    finally:
        inp.close()
    if pixels is None:
        raise OSError(f"cannot read '{path}': {oiio.geterror()}")
    return np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels), names
