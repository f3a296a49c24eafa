"""Reading the add-on's renders back (OpenImageIO) and comparing them."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio


def read_exr(path) -> dict[str, np.ndarray]:
    """Every channel of every part of a (multilayer) EXR, by name, rows top first."""
    path = str(path)
    first = oiio.ImageBuf(path)
    assert not first.has_error, first.geterror()
    channels = {}
    for part in range(max(first.nsubimages, 1)):
        buf = oiio.ImageBuf(path, part, 0)
        spec = buf.spec()
        pixels = buf.get_pixels(oiio.FLOAT).reshape(spec.height, spec.width, spec.nchannels)
        channels.update({name: pixels[..., i] for i, name in enumerate(spec.channelnames)})
    return channels


def layer(channels: dict, pass_name: str, components: str) -> np.ndarray:
    keys = [next(k for k in channels if k.endswith(f"{pass_name}.{c}")) for c in components]
    return np.stack([channels[k] for k in keys], axis=-1)


def mean_relative_error(image: np.ndarray, reference: np.ndarray) -> float:
    """sum |a - b| / sum |b| over all pixels and channels."""
    return float(np.abs(image - reference).sum() / max(np.abs(reference).sum(), 1e-12))
