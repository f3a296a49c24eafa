"""Errors and warnings of the USD reader.

A :class:`UsdSceneError` stops the load (the file is not USD, the camera asked for does not exist);
everything a renderer can live without is a warning, recorded once per (kind, prim) in a
:class:`Report` so that ``whitted info`` can list it. Warnings are logged on the
``whitted_plugin.usd`` logger grouped: when the read ends (:meth:`Report.flush`), one line per
kind and text with the number of prims and the first few of them, so that 35 pool balls with the
same subdivision scheme make one line, not 35. A warning recorded after the flush (the builder's)
is logged at once.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import NamedTuple

from ..errors import SceneError

log = logging.getLogger("whitted_plugin.usd")


class UsdSceneError(SceneError):
    """A USD scene cannot be translated; the message names the file and, where known, the prim."""

    def __init__(self, file, message: str, prim: str | None = None):
        where = f"'{file}'" + (f", prim {prim}" if prim else "")
        super().__init__(f"{where}: {message}")
        self.file = str(file)
        self.prim = prim


@dataclass
class Warning_:
    kind: str
    prim: str
    message: str

    def __str__(self) -> str:
        return f"{self.prim}: {self.message}" if self.prim else self.message


SHOWN_PRIMS = 3  # prims named in a grouped warning line before "and N more"


class WarningGroup(NamedTuple):
    """Warnings of one kind with the same text: the prims they name, in the order met."""

    kind: str
    message: str
    prims: list[str]

    def __str__(self) -> str:
        named = [p for p in self.prims if p]
        if not named:
            return self.message
        shown = ", ".join(named[:SHOWN_PRIMS])
        more = f" and {len(named) - SHOWN_PRIMS} more" if len(named) > SHOWN_PRIMS else ""
        count = f"{len(named)} prims" if len(named) > 1 else "prim"
        return f"{self.message} ({count}: {shown}{more})"


@dataclass
class Report:
    """What a read produced, for ``whitted info``: one line per camera, light, mesh, material and
    instance, every warning, and the notes (facts worth telling). The builder adds its own warnings
    (a BSDF Mitsuba refuses) to the report of the spec it builds."""

    file: str
    cameras: list[str] = field(default_factory=list)
    lights: list[str] = field(default_factory=list)
    meshes: list[str] = field(default_factory=list)
    materials: list[str] = field(default_factory=list)
    instances: list[str] = field(default_factory=list)
    warnings: list[Warning_] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # facts worth telling (e.g. a default camera)
    _seen: set = field(default_factory=set, repr=False)
    _flushed: bool = field(default=False, repr=False)

    def warn(self, kind: str, prim, message: str) -> None:
        """Record a warning once per (kind, prim); logged grouped by :meth:`flush` (at once after it)."""
        prim = str(prim) if prim is not None else ""
        key = (kind, prim)
        if key in self._seen:
            return
        self._seen.add(key)
        w = Warning_(kind, prim, message)
        self.warnings.append(w)
        if self._flushed:
            log.warning("whitted: warning: %s: [%s] %s", self.file, kind, w)

    def grouped(self) -> list[WarningGroup]:
        """The warnings grouped by (kind, text), in the order each group was first met."""
        groups: dict[tuple[str, str], WarningGroup] = {}
        for w in self.warnings:
            groups.setdefault((w.kind, w.message), WarningGroup(w.kind, w.message, [])).prims.append(w.prim)
        return list(groups.values())

    def flush(self) -> None:
        """Log the warnings recorded so far, one line per group; later ones are logged as they come."""
        if self._flushed:
            return
        self._flushed = True
        for g in self.grouped():
            log.warning("whitted: warning: %s: [%s] %s", self.file, g.kind, g)

    def note(self, message: str) -> None:
        self.notes.append(message)
        log.warning("whitted: note: %s: %s", self.file, message)

    def to_json(self) -> dict:
        return {"file": self.file, "cameras": list(self.cameras), "lights": list(self.lights),
                "meshes": list(self.meshes), "materials": list(self.materials), "instances": list(self.instances),
                "notes": list(self.notes),
                "warnings": [{"kind": w.kind, "prim": w.prim, "message": w.message} for w in self.warnings]}
