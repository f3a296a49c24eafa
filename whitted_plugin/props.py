"""Reading plugin properties: a constant or a texture, evaluated alike at a surface interaction.

Constants are not turned into texture plugins: creating plugins from inside a plugin's
constructor re-enters Mitsuba's scene parser, which breaks parallel scene loading.
"""

from __future__ import annotations

import mitsuba as mi


class Param:
    """A BSDF parameter: an ``mi.Texture`` or a constant colour."""

    def __init__(self, value, name: str = "value"):
        if isinstance(value, mi.Texture):
            self.texture, self.constant = value, None
            return
        if isinstance(value, (int, float)):
            rgb = [float(value)] * 3
        else:
            rgb = [float(v) for v in value]
            if len(rgb) != 3:
                raise ValueError(f"property '{name}' must be a float, an RGB triple or a texture, got {value!r}")
        self.texture, self.constant = None, rgb

    def eval(self, si: mi.SurfaceInteraction3f, active=True) -> mi.Color3f:
        if self.texture is not None:
            return mi.Color3f(self.texture.eval(si, active))
        return mi.Color3f(*self.constant)

    def mean(self) -> float:
        return float(self.texture.mean()) if self.texture is not None else sum(self.constant) / 3

    def is_spatially_varying(self) -> bool:
        return self.texture is not None and self.texture.is_spatially_varying()

    def traverse(self, callback, name: str) -> None:
        if self.texture is not None:
            callback.put(name, self.texture, mi.ParamFlags.Differentiable)


def read_param(props: mi.Properties, name: str, default) -> Param | None:
    """The property ``name`` (a float, an RGB triple or a nested texture), or ``None`` if absent
    and ``default`` is ``None``."""
    value = props.get(name, None)
    if value is None:
        value = default
    return None if value is None else Param(value, name)
