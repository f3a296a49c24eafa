"""``whitted bench [--quick] [--json FILE] [--plots DIR]``: measure the renderer against the machine's limit.

Prints a table of every figure with the issue's targets marked met or not met; ``--json`` writes
every figure with the machine, variant and versions; ``--plots`` writes ``scaling.png`` and
``adaptive.png``. ``--quick`` runs every item at smaller sizes (under two minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path

from .errors import UsageError, use_variant


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmark the renderer against the ray-casting limit",
                       description="Measure ray-casting limits, whitted's throughput, error against Mitsuba's "
                                   "path at equal time, scaling, adaptive sampling and peak memory.")
    p.add_argument("--quick", action="store_true", help="smaller sizes and fewer repeats (every item, < 2 minutes)")
    p.add_argument("--json", metavar="FILE", help="write every figure, the machine and versions as JSON")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots of the scaling and adaptive items")
    p.add_argument("--variant", help="Mitsuba variant, e.g. llvm_ad_rgb or cuda_ad_rgb (default: best available)")
    p.set_defaults(run=run)


def _check_output(json_path: str | None, plots: str | None) -> tuple[Path | None, Path | None]:
    """Refuse, before hours of measuring, outputs that cannot be written."""
    out = Path(json_path) if json_path else None
    if out is not None:
        if out.is_dir():
            raise UsageError(f"--json '{out}' is a folder")
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise UsageError(f"cannot write '{out}': its folder does not exist")
    folder = Path(plots) if plots else None
    if folder is not None:
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"--plots '{folder}' exists and is not a folder")
        if not folder.exists() and not (folder.parent if str(folder.parent) else Path(".")).is_dir():
            raise UsageError(f"cannot write plots to '{folder}': its parent folder does not exist")
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("--plots needs matplotlib (pip install matplotlib)") from None
    return out, folder


def _finite(value):
    """JSON without NaN or infinity (they are not JSON): such values become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _write_json(path: Path, results: dict) -> None:
    """Write atomically: a temporary file in the same folder, then a rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(_finite(results), f, indent=1, allow_nan=False)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def run(args: argparse.Namespace) -> int:
    out, folder = _check_output(args.json, args.plots)

    use_variant(args.variant)

    from ..bench import runner

    results = runner.run(runner.QUICK if args.quick else runner.FULL)
    if folder is not None:
        results["plots"] = [str(p) for p in runner.write_plots(results, folder)]
    print(runner.table(results), flush=True)
    if out is not None:
        _write_json(out, results)
        print(f"\nwhitted bench: figures written to {out}")
    return 0
