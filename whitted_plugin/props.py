"""Reading plugin properties: a constant or a texture, evaluated alike at a surface interaction.

Constants are not turned into texture plugins: creating plugins from inside a plugin's
constructor re-enters Mitsuba's scene parser, which breaks parallel scene loading. A constant is
kept instead as a Dr.Jit array member (``mi.Color3f`` or ``mi.Float`` of width 1) that
``mi.traverse`` exposes and ``params.update()`` changes in place, plus a Python copy of its value.

Evaluation uses the Python copy as a literal (the kernel is exactly the one a plain constant gives:
Dr.Jit folds it and ``dr.power`` with an integral literal exponent multiplies) unless the member
has gradients enabled (even inside ``dr.suspend_grad()``: see ``_tracked``); then it uses the member
itself, so derivatives reach it.
"""

from __future__ import annotations

from typing import ClassVar

import drjit as dr
import mitsuba as mi


def _per_lane(dtype, value, si):
    """``value`` (one element) gathered for every lane of ``si``: its adjoint is then a scatter-add
    reduced inside the kernel that differentiates the lanes, not a broadcast's separate sum (Dr.Jit
    reduces a broadcast's adjoint with kernels of their own, several launches per channel)."""
    return dr.gather(dtype, value, dr.zeros(mi.UInt32, dr.width(si.p)), mode=dr.ReduceMode.Local)


def _tracked(value) -> bool:
    """Whether derivatives were enabled on the member ``value``, even inside ``dr.suspend_grad()`` (where
    ``dr.grad_enabled`` says no, but the member keeps its AD index). A tracked member is used as a
    variable in the primal too, so that an optimisation step's new value does not recompile the kernels."""
    parts = (value.x, value.y, value.z) if isinstance(value, mi.Color3f) else (value,)
    return any(p.index_ad != 0 for p in parts)


def _rgb(value, name: str) -> list[float]:
    if isinstance(value, (int, float)):
        return [float(value)] * 3
    try:
        rgb = [float(v) for v in value]
    except TypeError:
        rgb = []
    if len(rgb) != 3:
        raise ValueError(f"property '{name}' must be a float, an RGB triple or a texture, got {value!r}")
    return rgb


class Param:
    """A spectrum parameter: an ``mi.Texture`` or a constant colour (a differentiable ``mi.Color3f``).

    ``mi.traverse`` names a constant ``name`` and a texture's own parameters ``name.*`` (e.g.
    ``name.data`` for a bitmap). (Not ``name.value``: Mitsuba tells a node only the last part of a
    dotted key, so a member must have a name without dots.)

    ``DRJIT_STRUCT`` makes it a PyTree that Dr.Jit traverses inside the BSDF that holds it: a frozen
    function (the integrator's replayed step) must find every array and texture that the BSDFs of
    every live scene use, since a virtual call traces all of them.
    """

    DRJIT_STRUCT: ClassVar[dict] = {"texture": mi.Texture, "value": mi.Color3f}

    def __init__(self, value, name: str = "value"):
        self.name = name
        if isinstance(value, mi.Texture):
            self.texture, self.value, self.constant = value, None, None
            return
        self.texture = None
        self.constant = _rgb(value, name)
        self.value = mi.Color3f(*self.constant)

    def eval(self, si: mi.SurfaceInteraction3f, active=True) -> mi.Color3f:
        if self.texture is not None:
            return mi.Color3f(self.texture.eval(si, active))
        if _tracked(self.value):
            return _per_lane(mi.Color3f, self.value, si)
        return mi.Color3f(*self.constant)

    def grad_enabled(self) -> bool:
        return self.texture is None and dr.grad_enabled(self.value)

    def tracked(self) -> bool:
        """Whether kernels read the member as a variable (derivatives enabled on it; see ``_tracked``)."""
        return self.texture is None and _tracked(self.value)

    def literal(self) -> tuple | None:
        """The constant that kernels hold (None for a texture, or where :meth:`eval` uses the member)."""
        return None if self.constant is None or _tracked(self.value) else tuple(self.constant)

    def kernel_arrays(self) -> list:
        """What :meth:`eval` reads in a kernel: the texture, or the value where it is tracked (a
        constant is a Python value, baked into the kernel)."""
        if self.texture is not None:
            return [self.texture]
        return [self.value] if _tracked(self.value) else []

    def max(self) -> float | None:
        """The largest channel of a constant; ``None`` for a texture (no scalar summary is taken of it)."""
        return None if self.texture is not None else max(self.constant)

    def may_be_positive(self) -> bool:
        """Conservative: a texture may be positive somewhere (its lobe must stay in the flags)."""
        return self.texture is not None or max(self.constant) > 0

    def is_spatially_varying(self) -> bool:
        return self.texture is not None and self.texture.is_spatially_varying()

    def set_constant(self, rgb) -> None:
        """Change a constant in place (the traversed member stays the same object)."""
        rgb = _rgb(rgb, self.name)
        self.value.x, self.value.y, self.value.z = (mi.Float(c) for c in rgb)
        self.constant = rgb

    def changed(self, keys) -> bool:
        """Whether ``parameters_changed(keys)`` concerns this parameter; re-reads a constant's value."""
        hit = self.name in keys
        if hit and self.texture is None:
            rgb = [float(c) for c in self.value.numpy().reshape(3, -1)[:, 0]]
            if rgb != self.constant:
                self.constant = rgb
        return hit

    def traverse(self, callback, flags=mi.ParamFlags.Differentiable) -> None:
        if self.texture is not None:
            callback.put(self.name, self.texture, flags)
        else:
            callback.put(self.name, self.value, flags)


class ScalarParam:
    """A float parameter kept as a differentiable ``mi.Float`` member (``mi.traverse`` key ``name``),
    traversable by Dr.Jit as :class:`Param` is."""

    DRJIT_STRUCT: ClassVar[dict] = {"value": mi.Float}

    def __init__(self, value: float, name: str):
        self.name = name
        self.constant = float(value)
        self.value = mi.Float(self.constant)

    def eval(self, si: mi.SurfaceInteraction3f | None = None):
        """The value: a Python float (a literal in the kernel) unless gradients are enabled on it (then
        one per lane of ``si`` where given, see ``_per_lane``)."""
        if not _tracked(self.value):
            return self.constant
        return mi.Float(self.value) if si is None else _per_lane(mi.Float, self.value, si)

    def grad_enabled(self) -> bool:
        return dr.grad_enabled(self.value)

    def tracked(self) -> bool:
        """Whether kernels read the member as a variable (derivatives enabled on it; see ``_tracked``)."""
        return _tracked(self.value)

    def literal(self) -> float | None:
        """The constant that kernels hold (None where :meth:`eval` uses the member)."""
        return None if _tracked(self.value) else self.constant

    def kernel_arrays(self) -> list:
        """What :meth:`eval` reads in a kernel: the value where it is tracked, else nothing."""
        return [self.value] if _tracked(self.value) else []

    def changed(self, keys) -> bool:
        hit = self.name in keys
        if hit:
            self.constant = float(self.value.numpy().ravel()[0])
        return hit

    def traverse(self, callback, flags=mi.ParamFlags.Differentiable) -> None:
        callback.put(self.name, self.value, flags)


def read_param(props: mi.Properties, name: str, default) -> Param | None:
    """The property ``name`` (a float, an RGB triple or a nested texture), or ``None`` if absent
    and ``default`` is ``None``."""
    value = props.get(name, None)
    if value is None:
        value = default
    return None if value is None else Param(value, name)
