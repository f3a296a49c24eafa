"""Rewrite the README's generated parameter table from ``whitted_plugin/settings.py``.

    .venv/bin/python scripts/update_readme.py [--check]

The table sits between the markers of :data:`whitted_plugin.settings.README_BEGIN` and
``README_END``; ``--check`` exits 1 (and changes nothing) when the README's copy is stale.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from readme_section import README, replaced, write  # noqa: E402  (beside this script)

from whitted_plugin import settings  # noqa: E402  (the repository's copy, not an installed one)


def updated(text: str) -> str:
    return replaced(text, settings.README_BEGIN, settings.README_END, settings.readme_section(), "settings table")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the README's table is not the generated one")
    args = ap.parse_args(argv)
    text = README.read_text()
    new = updated(text)
    if args.check:
        if new != text:
            print("update_readme: README.md's settings table is stale; run scripts/update_readme.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        write(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
