"""``whitted validate [--suite quick|full] [--report DIR] [--only NAME]``: run the validation suite.

``whitted validate SCENE... [--report DIR] [--resolution WxH] [--spp N]`` (scene mode): render each
Mitsuba XML or USD scene with ``whitted`` and with Mitsuba's ``path`` made to compute Whitted's
transport (``validation/scene_check.py``), and report the per-pixel Z-test, the mean error, a heat
map and the plugins approximated, in the suite's HTML report.

Exit status 0 only when every case passes (skipped cases, with their reason printed, do not fail
the suite), 1 when one fails, 2 on a usage error.
"""

from __future__ import annotations

import argparse

from .render import _positive, parse_resolution

SUITES = ("quick", "full")


def add_parser(sub) -> None:
    p = sub.add_parser("validate", help="run the validation suite and write its report",
                       description="Check the renderer against closed forms, Mitsuba's integrators and Blender, "
                                   "and write an HTML report with images and results.json.")
    p.add_argument("scenes", nargs="*", metavar="SCENE",
                   help="Mitsuba XML or USD scenes to check against Mitsuba's path with Whitted's transport "
                        "(scene mode; without SCENE the suite runs)")
    p.add_argument("--suite", choices=SUITES, default=None,
                   help="quick: small images for CI; full: the same cases at report quality (default: quick)")
    p.add_argument("--resolution", type=parse_resolution, metavar="WxH",
                   help="scene mode: image size (default: the scene's, its longer side at most 128)")
    p.add_argument("--spp", type=_positive, default=1024, metavar="N",
                   help="scene mode: samples per pixel of the path reference; whitted takes N/8, at least 4 "
                        "(default: 1024)")
    p.add_argument("--report", metavar="DIR", help="folder for index.html, results.json and the images")
    p.add_argument("--only", metavar="NAME", action="append",
                   help="run only this case (repeatable; a prefix selects every case it starts)")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--variant", help="Mitsuba variant, e.g. llvm_ad_rgb or cuda_ad_rgb (default: best available)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the verdict")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the suite's cases in parallel on a running Dask scheduler (same report)")
    p.add_argument("--workers", type=_positive, metavar="N",
                   help="run the suite's cases in parallel on a local cluster of N worker processes")
    p.set_defaults(run=run)


def _select(cases, names):
    if not names:
        return cases
    chosen = [c for c in cases if any(c.name == n or c.name.startswith(n) for n in names)]
    return chosen


def _progress_line(r) -> str:
    line = f"{r.status.upper():5s} {r.case.name:28s} {r.seconds:6.2f} s"
    if r.outcome is not None:
        bad = [m for m in r.outcome.metrics if not m.passed]
        if bad:
            line += "  " + "; ".join(f"{m.name} = {m.value:.4g} (want {m.tolerance_text()})" for m in bad)
    elif r.reason:
        line += "  " + r.reason.splitlines()[0]
    return line


def _run_scenes(args: argparse.Namespace) -> int:
    import time

    from whitted_plugin.validation import scene_check
    from whitted_plugin.validation.report import write_report
    from whitted_plugin.validation.runner import SuiteRun

    t0 = time.perf_counter()
    suite = SuiteRun("scene")
    for name in args.scenes:
        r = scene_check.run(name, args.resolution, args.spp)
        suite.runs.append(r)
        if not args.quiet:
            print(_progress_line(r), flush=True)
            if r.outcome is not None:
                for m in r.outcome.metrics:
                    if m.op == "info" or not m.passed:
                        continue
                    print(f"      {m.name} = {m.value:.4g} ({m.tolerance_text()})")
                for n in r.outcome.notes[1:]:
                    print(f"      {n}")
    suite.seconds = time.perf_counter() - t0
    if args.report is not None:
        index = write_report(suite, args.report)
        if not args.quiet:
            print(f"report: {index}")
    failed = [r.case.name for r in suite.runs if r.status in ("fail", "error")]
    verdict = "PASS" if not failed else "FAIL"
    print(f"validation of {len(suite.runs)} scene{'s' if len(suite.runs) != 1 else ''}: {verdict}, "
          f"{len(suite.runs) - len(failed)} passed, {len(failed)} failed"
          f"{' (' + ', '.join(failed) + ')' if failed else ''}, {suite.seconds:.1f} s")
    return 0 if not failed else 1


def _run_parallel(args: argparse.Namespace, cases, quality, progress):
    """The cases as tasks of a Dask cluster (``--scheduler`` or ``--workers``)."""
    from whitted_plugin.distributed.cluster import ClusterError, connect, dashboard
    from whitted_plugin.validation.runner import run_suite_parallel

    from .errors import UsageError

    try:
        with connect(args.scheduler, args.workers) as client:
            link = dashboard(client)
            if link and not args.quiet:
                print(f"whitted: Dask dashboard at {link}")
            return run_suite_parallel(cases, quality, client, progress)
    except ClusterError as e:
        raise UsageError(str(e)) from None


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .errors import UsageError, use_variant

    if args.report is not None:
        folder = Path(args.report)
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"--report {args.report!r} exists and is not a folder")
        if not (folder if folder.exists() else folder.parent if str(folder.parent) else Path(".")).exists():
            raise UsageError(f"cannot write the report to '{folder}': its parent folder does not exist")

    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--scheduler and --workers cannot be combined (--workers starts a local cluster)")
    if args.scenes:
        if args.scheduler is not None or args.workers is not None:
            raise UsageError("--scheduler and --workers run the suite's cases; scene mode runs in this process")
        if args.suite is not None or args.only or args.list:
            raise UsageError("SCENE cannot be combined with --suite, --only or --list")
        for name in args.scenes:
            path = Path(name)
            if not path.is_file():
                raise UsageError(f"cannot read scene '{name}': {'not a file' if path.exists() else 'no such file'}")
        use_variant(args.variant)
        return _run_scenes(args)
    if args.resolution is not None:
        raise UsageError("--resolution applies to scene mode (give a SCENE)")
    args.suite = args.suite or "quick"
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
        if not args.quiet:
            print(_progress_line(r), flush=True)

    if args.scheduler is not None or args.workers is not None:
        suite = _run_parallel(args, cases, QUALITIES[args.suite], progress)
    else:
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
