"""Reading plugin properties: constants and textures alike become Mitsuba textures."""

from __future__ import annotations

import mitsuba as mi


def constant_texture(value, name: str = "value") -> mi.Texture:
    """A float or an RGB triple as a Mitsuba texture."""
    if isinstance(value, (int, float)):
        return mi.load_dict({"type": "uniform", "value": float(value)})
    rgb = [float(v) for v in value]
    if len(rgb) != 3:
        raise ValueError(f"property '{name}' must be a float, an RGB triple or a texture, got {value!r}")
    return mi.load_dict({"type": "rgb", "value": rgb})


def read_texture(props: mi.Properties, name: str, default):
    """The property ``name`` as an ``mi.Texture`` (a float, an RGB triple or a nested texture).

    Returns ``None`` when the property is absent and ``default`` is ``None``.
    """
    value = props.get(name, None)
    if value is None:
        value = default
    if value is None or isinstance(value, mi.Texture):
        return value
    return constant_texture(value, name)
