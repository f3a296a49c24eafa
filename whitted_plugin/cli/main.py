"""``whitted``: render, inspect, benchmark and validate scenes with the Whitted integrator.

User mistakes (a missing scene, a bad option value) end with one line on stderr and exit status 2,
never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from . import bench, info, render, validate
from .errors import UsageError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage dump
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="whitted", description="A deterministic Whitted ray tracer on Mitsuba 3.")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"whitted {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    render.add_parser(sub)
    validate.add_parser(sub)
    info.add_parser(sub)
    bench.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        return args.run(args)
    except UsageError as e:
        print(f"whitted: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("whitted: interrupted; no output was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
