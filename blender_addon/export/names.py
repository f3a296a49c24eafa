"""Valid, unique USD prim names for Blender names (which may hold spaces, dots and Unicode)."""

from __future__ import annotations

import re

from pxr import Tf


class NameTable:
    """Hands out prim paths that are unique within one stage: ``path``, then ``path_1``, ``path_2``...
    (each base remembers its next suffix, so ten thousand instances of one object cost no more
    than one each)."""

    def __init__(self):
        self._taken: set[str] = set()
        self._next: dict[str, int] = {}

    @staticmethod
    def clean(name: str) -> str:
        name = Tf.MakeValidIdentifier(re.sub(r"\W", "_", name, flags=re.ASCII) or "_")
        return name

    def unique(self, path: str) -> str:
        candidate, n = path, self._next.get(path, 1)
        if candidate in self._taken:
            candidate = f"{path}_{n}"
            while candidate in self._taken:
                n += 1
                candidate = f"{path}_{n}"
            self._next[path] = n + 1
        self._taken.add(candidate)
        return candidate
