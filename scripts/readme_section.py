"""Replacing a generated section of README.md: the text between two marker comments, written atomically."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def replaced(text: str, begin: str, end: str, section: str, what: str) -> str:
    """``text`` with everything from ``begin`` to ``end`` (markers included) replaced by ``section``."""
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{README} has no generated {what} (its markers are missing)")
    return pattern.sub(lambda _: section, text)


def write(text: str, path: Path = README) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a failure never leaves half a README."""
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(path)
