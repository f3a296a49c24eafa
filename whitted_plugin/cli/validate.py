"""``whitted validate [--suite quick|full] [--report DIR] [--only NAME]``: run the validation suite.

Exit status 0 only when every case passes (skipped cases, with their reason printed, do not fail
the suite), 1 when one fails, 2 on a usage error.
"""

from __future__ import annotations

import argparse

SUITES = ("quick", "full")


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="run the validation suite and write its report",
                       description="Check the renderer against closed forms, Mitsuba's integrators and Blender, "
                                   "and write an HTML report with images and results.json.")
    p.add_argument("--suite", choices=SUITES, default="quick",
                   help="quick: small images for CI; full: the same cases at report quality (default: quick)")
    p.add_argument("--report", metavar="DIR", help="folder for index.html, results.json and the images")
    p.add_argument("--only", metavar="NAME", action="append",
                   help="run only this case (repeatable; a prefix selects every case it starts)")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--variant", help="Mitsuba variant, e.g. llvm_ad_rgb or cuda_ad_rgb (default: best available)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the verdict")
    p.set_defaults(run=run)


def _select(cases, names):
    if not names:
        return cases
    chosen = [c for c in cases if any(c.name == n or c.name.startswith(n) for n in names)]
    return chosen


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .errors import UsageError, use_variant

    if args.report is not None:
        folder = Path(args.report)
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"--report {args.report!r} exists and is not a folder")
        if not (folder if folder.exists() else folder.parent if str(folder.parent) else Path(".")).exists():
            raise UsageError(f"cannot write the report to '{folder}': its parent folder does not exist")

    use_variant(args.variant)

    # The repository's validation/ folder, installed as whitted_plugin.validation (setup.py).
    from whitted_plugin.validation.case import SUITES as QUALITIES
    from whitted_plugin.validation.cases import ALL
    from whitted_plugin.validation.report import write_report
    from whitted_plugin.validation.runner import run_suite

    if args.list:
        for c in ALL:
            print(f"{c.name:28s} {c.kind:18s} {c.description}")
        return 0
    cases = _select(ALL, args.only)
    if not cases:
        raise UsageError(f"no case named {', '.join(args.only)}; see 'whitted validate --list'")

    def progress(r):
        if args.quiet:
            return
        line = f"{r.status.upper():5s} {r.case.name:28s} {r.seconds:6.2f} s"
        if r.outcome is not None:
            bad = [m for m in r.outcome.metrics if not m.passed]
            if bad:
                line += "  " + "; ".join(f"{m.name} = {m.value:.4g} (want {m.tolerance_text()})" for m in bad)
        elif r.reason:
            line += "  " + r.reason.splitlines()[0]
        print(line, flush=True)

    suite = run_suite(cases, QUALITIES[args.suite], progress)
    if args.report is not None:
        index = write_report(suite, args.report)
        if not args.quiet:
            print(f"report: {index}")
    failed = [r.case.name for r in suite.runs if r.status in ("fail", "error")]
    skipped = [r.case.name for r in suite.runs if r.status == "skip"]
    verdict = "PASS" if not failed else "FAIL"
    print(f"validation {args.suite}: {verdict}, {len(suite.runs) - len(failed) - len(skipped)} passed, "
          f"{len(failed)} failed{' (' + ', '.join(failed) + ')' if failed else ''}, {len(skipped)} skipped, "
          f"{suite.seconds:.1f} s")
    return 0 if not failed else 1
