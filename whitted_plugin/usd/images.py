"""Texture images to numpy, without Mitsuba (OpenImageIO decodes them).

Values come out as Mitsuba's ``Bitmap`` gives them: integer formats are normalized to [0, 1] and
are sRGB-encoded (Mitsuba reads PNG, JPEG, BMP, TGA and PPM files as sRGB whatever their depth or
``gAMA`` chunk), float formats (EXR, HDR, PFM) are linear. :func:`read_rgba` decodes to linear
values only where asked (``linearize``) and the file is encoded; alpha is never touched (files
with unassociated alpha keep it unassociated, as Mitsuba reads them). Single-channel images give
R = G = B. Mitsuba's own conversion evaluates the sRGB curve by a rational approximation (relative
error about 2e-7); this module uses the exact curve, so 8-bit values may differ from Mitsuba's by
a few float32 ulps (under 1e-6), EXR values not at all.

Images are found through USD's asset resolver, so a texture packaged in a ``.usdz`` (resolved path
``/a/b.usdz[textures/c.png]``, which is not a file) or served by another resolver reads as a plain
file does: :func:`asset_exists` says whether the resolver can open a resolved path, and
:func:`read_rgba` takes any resolved path. A plain file is decoded where it lies; anything else is
read into memory through ``Ar.GetResolver().OpenAsset`` and decoded from a temporary copy (the
Python binding of OpenImageIO 3.0 has no in-memory ``IOProxy``), removed as soon as it is decoded.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

# OpenImageIO format names Mitsuba has no reader for still decode here; an integer format (TIFF,
# say) is treated as sRGB-encoded like Mitsuba's own 8-bit formats.
LINEAR_FORMATS = ("openexr",)


class ImageError(ValueError):
    """An image cannot be read; the message says why (one line)."""


def asset_exists(resolved: str) -> bool:
    """Whether ``resolved`` (an ``Sdf.AssetPath``'s ``resolvedPath``) is a file, or an asset USD's
    resolver can open (a file inside a ``.usdz`` package, say)."""
    if not resolved:
        return False
    return Path(resolved).is_file() or _open_asset(resolved) is not None


def read_asset(resolved: str) -> bytes:
    """The bytes of the asset at ``resolved``, read through USD's resolver; :class:`ImageError`
    when it cannot be opened."""
    asset = _open_asset(resolved)
    if asset is None:
        raise ImageError(f"USD's asset resolver cannot open '{resolved}'")
    data = asset.GetBuffer()
    if data is None:
        raise ImageError(f"USD's asset resolver cannot read '{resolved}'")
    return bytes(data)


def _open_asset(resolved: str):
    from pxr import Ar

    try:
        return Ar.GetResolver().OpenAsset(Ar.ResolvedPath(str(resolved)))
    except Exception:  # a resolver plugin may raise anything: read as "cannot open"
        return None


def read_rgba(path: str, linearize: bool) -> tuple[np.ndarray, bool]:
    """The image at ``path`` (a file, or any path USD's resolver resolved, such as a texture inside
    a ``.usdz``) as float32 RGBA, shape (height, width, 4), and whether the file is sRGB-encoded.
    With ``linearize`` an encoded file is decoded to linear values."""
    if Path(path).is_file():
        return _read_file(str(path), linearize)
    data = read_asset(path)
    inner = str(path).rstrip("]").rsplit("[", 1)[-1]  # the packaged file's name gives the format
    fd, tmp = tempfile.mkstemp(prefix="whitted-asset-", suffix=Path(inner).suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return _read_file(tmp, linearize)
    finally:
        os.unlink(tmp)


def _read_file(path: str, linearize: bool) -> tuple[np.ndarray, bool]:
    import OpenImageIO as oiio

    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # keep the file's alpha as it is (no premultiply)
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise ImageError(_oiio_error(oiio.geterror()))
    try:
        spec = inp.spec()
        base = spec.format.basetype
        integer = base in (oiio.UINT8, oiio.UINT16, oiio.UINT32, oiio.INT8, oiio.INT16, oiio.INT32)
        encoded = integer and inp.format_name() not in LINEAR_FORMATS
        if base in (oiio.UINT8, oiio.UINT16):
            native = "uint8" if base == oiio.UINT8 else "uint16"
            raw = inp.read_image(0, 0, 0, spec.nchannels, native)
            scale = 255.0 if native == "uint8" else 65535.0
        else:
            raw = inp.read_image(0, 0, 0, spec.nchannels, "float")
            scale = None
        if raw is None:
            raise ImageError(_oiio_error(inp.geterror()))
        alpha = spec.alpha_channel
        names = list(spec.channelnames)
    finally:
        inp.close()
    raw = np.asarray(raw)
    if raw.ndim == 2:
        raw = raw[..., None]
    if scale is not None:
        values = raw.astype(np.float64) / scale
        if linearize and encoded:
            colour = [i for i in range(values.shape[2]) if i != alpha]
            values[..., colour] = srgb_to_linear(values[..., colour])
        values = values.astype(np.float32)
    else:
        values = raw.astype(np.float32)
    return _to_rgba(values, names, alpha), encoded


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function, inverted (IEC 61966-2-1), in float64."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _to_rgba(values: np.ndarray, names: list[str], alpha: int) -> np.ndarray:
    """Colour channels (Y, or R, G, B) and alpha to RGBA; alpha 1 where the file has none."""
    h, w, n = values.shape
    out = np.empty((h, w, 4), dtype=np.float32)
    colour = [i for i in range(n) if i != alpha]
    if len(colour) >= 3:
        out[..., :3] = values[..., colour[:3]]
    elif colour:
        out[..., :3] = values[..., colour[:1]]
    else:
        out[..., :3] = 0.0
    out[..., 3] = values[..., alpha] if 0 <= alpha < n else 1.0
    return out


def _oiio_error(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return (lines[-1] if lines else "unreadable image")[:160]
