"""Errors and warnings of the USD reader.

A :class:`UsdSceneError` stops the load (the file is not USD, the camera asked for does not exist);
everything a renderer can live without is a warning, logged once per (kind, prim) on the
``whitted_plugin.usd`` logger and collected in a :class:`Report` so that ``whitted info`` can list it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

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

    def warn(self, kind: str, prim, message: str) -> None:
        """Record (and log) a warning once per (kind, prim)."""
        prim = str(prim) if prim is not None else ""
        key = (kind, prim)
        if key in self._seen:
            return
        self._seen.add(key)
        w = Warning_(kind, prim, message)
        self.warnings.append(w)
        log.warning("whitted: warning: %s: %s", self.file, w)

    def note(self, message: str) -> None:
        self.notes.append(message)
        log.warning("whitted: note: %s: %s", self.file, message)

    def to_json(self) -> dict:
        return {"file": self.file, "cameras": list(self.cameras), "lights": list(self.lights),
                "meshes": list(self.meshes), "materials": list(self.materials), "instances": list(self.instances),
                "notes": list(self.notes),
                "warnings": [{"kind": w.kind, "prim": w.prim, "message": w.message} for w in self.warnings]}
