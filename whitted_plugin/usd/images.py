"""Texture images to numpy, without Mitsuba (OpenImageIO decodes them).

Values come out as Mitsuba's ``Bitmap`` gives them: integer formats are normalized to [0, 1] and
are sRGB-encoded (Mitsuba reads PNG, JPEG, BMP, TGA and PPM files as sRGB whatever their depth or
``gAMA`` chunk), float formats (EXR, HDR, PFM) are linear. :func:`read_rgba` decodes to linear
values only where asked (``linearize``) and the file is encoded; alpha is never touched (files
with unassociated alpha keep it unassociated, as Mitsuba reads them). Single-channel images give
R = G = B. Mitsuba's own conversion evaluates the sRGB curve by a rational approximation (relative
error about 2e-7); this module uses the exact curve, so 8-bit values may differ from Mitsuba's by
a few float32 ulps (under 1e-6), EXR values not at all.
"""

from __future__ import annotations

import numpy as np

# OpenImageIO format names Mitsuba has no reader for still decode here; an integer format (TIFF,
# say) is treated as sRGB-encoded like Mitsuba's own 8-bit formats.
LINEAR_FORMATS = ("openexr",)


class ImageError(ValueError):
    """An image cannot be read; the message says why (one line)."""


def read_rgba(path: str, linearize: bool) -> tuple[np.ndarray, bool]:
    """The image at ``path`` as float32 RGBA, shape (height, width, 4), and whether the file is
    sRGB-encoded. With ``linearize`` an encoded file is decoded to linear values."""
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
