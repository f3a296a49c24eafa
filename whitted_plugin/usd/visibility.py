"""Per-prim ray visibility and holdout, inherited down the namespace hierarchy.

Read from our own attributes and from two renderers' conventions that files carry:

flag (ours, bool) / RenderMan (``primvars:ri:attributes:visibility:*``, int, 0 = off) / Arnold
(``primvars:arnold:*``, bool):

- seen by camera rays: ``whitted:visibility:camera`` / ``camera`` / ``visibility:camera``
- seen by reflected rays: ``whitted:visibility:reflection`` / ``indirect`` / ``visibility:specular_reflect``
- seen by refracted rays: ``whitted:visibility:transmission`` / ``indirect`` / ``visibility:specular_transmit``
- casts shadows: ``whitted:visibility:shadow`` / ``transmission`` / ``visibility:shadow``
- holdout: ``whitted:holdout`` / none / ``matte``

(RenderMan's ``indirect`` covers every secondary ray, its ``transmission`` is shadow rays.) Like
constant primvars, a value authored on a prim holds for its whole subtree unless a descendant
authors its own; on one prim our attribute wins over the others. The result, per prim, is the set
of integrator settings that must name its shape (``hide_camera``, ... ``holdout``:
:mod:`whitted_plugin.integrators.visibility`).
"""

from __future__ import annotations

from pxr import Usd

# The flags, each with the integrator setting it feeds and whether an attribute's true value turns it on.
FLAGS = {"camera": "hide_camera", "reflection": "hide_reflection", "transmission": "hide_transmission",
         "shadow": "hide_shadow", "holdout": "holdout"}
_RI = "primvars:ri:attributes:visibility:"
_ARNOLD = "primvars:arnold:"
# attribute -> (flags it sets, whether it is a visibility (true = visible) rather than a holdout switch);
# lowest precedence first, so that ours, applied last, wins on the same prim.
ATTRIBUTES = {
    _RI + "camera": (("camera",), True),
    _RI + "indirect": (("reflection", "transmission"), True),
    _RI + "transmission": (("shadow",), True),
    _ARNOLD + "visibility:camera": (("camera",), True),
    _ARNOLD + "visibility:specular_reflect": (("reflection",), True),
    _ARNOLD + "visibility:specular_transmit": (("transmission",), True),
    _ARNOLD + "visibility:shadow": (("shadow",), True),
    _ARNOLD + "matte": (("holdout",), False),
    **{f"whitted:visibility:{f}": ((f,), True) for f in ("camera", "reflection", "transmission", "shadow")},
    "whitted:holdout": (("holdout",), False),
}
_NAMES = frozenset(ATTRIBUTES)


class VisibilityReader:
    """The flags of prims, memoised per prim path (ancestors are read once for the whole walk)."""

    def __init__(self, time: Usd.TimeCode):
        self.time = time
        self._resolved: dict = {}

    def own(self, prim: Usd.Prim) -> dict[str, bool]:
        """The flags authored on ``prim`` itself: flag -> on (hidden from that ray kind, or holding out)."""
        names = _NAMES.intersection(prim.GetAuthoredPropertyNames())
        out: dict[str, bool] = {}
        for name in (n for n in ATTRIBUTES if n in names):
            value = prim.GetAttribute(name).Get(self.time)
            if value is None:
                continue
            flags, visibility = ATTRIBUTES[name]
            on = not bool(value) if visibility else bool(value)
            out.update((f, on) for f in flags)
        return out

    def _entry(self, prim: Usd.Prim) -> tuple[dict, frozenset]:
        """(flags in force, the settings they make) on ``prim``: its own over its parent's. A prim that
        authors none shares its parent's entry (most prims: one lookup of its authored names)."""
        path = prim.GetPath()
        got = self._resolved.get(path)
        if got is None:
            parent = prim.GetParent()
            up = self._entry(parent) if parent and not parent.IsPseudoRoot() else ({}, frozenset())
            own = self.own(prim)
            if own:
                flags = {**up[0], **own}
                got = (flags, frozenset(FLAGS[f] for f, on in flags.items() if on))
            else:
                got = up
            self._resolved[path] = got
        return got

    def settings(self, prim: Usd.Prim) -> frozenset[str]:
        """The integrator settings that must name ``prim``'s shapes (empty for most prims)."""
        return self._entry(prim)[1]
