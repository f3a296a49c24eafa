"""Valid, unique USD prim names for Blender names (which may hold spaces, dots and Unicode)."""

from __future__ import annotations

import re

from pxr import Tf


class NameTable:
    """Hands out prim paths that are unique within one stage."""

    def __init__(self):
        self._taken: set[str] = set()

    @staticmethod
    def clean(name: str) -> str:
        name = Tf.MakeValidIdentifier(re.sub(r"\W", "_", name, flags=re.ASCII) or "_")
        return name

    def unique(self, path: str) -> str:
        candidate, n = path, 1
        while candidate in self._taken:
            candidate = f"{path}_{n}"
            n += 1
        self._taken.add(candidate)
        return candidate
