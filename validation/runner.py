"""Runs a suite: each case timed, its metrics judged, errors and skips recorded, then the report.

A case that raises is a failure with the traceback's last line as its reason (the suite goes on);
a case that raises :class:`validation.case.Skip` is skipped with its reason. The suite passes when
no case failed.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

from .case import Case, Outcome, Quality, Skip


@dataclass
class CaseRun:
    case: Case
    status: str                     # "pass", "fail", "skip" or "error"
    seconds: float
    outcome: Outcome | None = None
    reason: str = ""


@dataclass
class SuiteRun:
    suite: str
    runs: list[CaseRun] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(r.status in ("pass", "skip") for r in self.runs)


def run_case(case: Case, quality: Quality) -> CaseRun:
    t0 = time.perf_counter()
    try:
        outcome = case.run(quality)
    except Skip as e:
        return CaseRun(case, "skip", time.perf_counter() - t0, reason=str(e))
    except Exception as e:  # a crash is a failing case, reported, not the end of the suite
        tb = traceback.format_exc()
        return CaseRun(case, "error", time.perf_counter() - t0, reason=f"{type(e).__name__}: {e}\n{tb}")
    status = "pass" if all(m.passed for m in outcome.metrics) else "fail"
    return CaseRun(case, status, time.perf_counter() - t0, outcome)


def run_suite(cases: list[Case], quality: Quality, progress: Callable[[CaseRun], None] | None = None) -> SuiteRun:
    from . import render

    render.ensure_variant()
    t0 = time.perf_counter()
    suite = SuiteRun(quality.name)
    for case in cases:
        run = run_case(case, quality)
        suite.runs.append(run)
        if progress is not None:
            progress(run)
    suite.seconds = time.perf_counter() - t0
    return suite


def run_named_case(name: str, quality: str) -> CaseRun:
    """Run the case called ``name`` at suite quality ``quality`` here (on a Dask worker). The case
    goes by name, not pickled; the run comes back without it (its ``case`` is None) for the
    caller to fill in."""
    from . import render
    from .case import SUITES
    from .cases import ALL

    render.ensure_variant()
    run = run_case(next(c for c in ALL if c.name == name), SUITES[quality])
    run.case = None
    return run


def run_suite_parallel(cases: list[Case], quality: Quality, client,
                       progress: Callable[[CaseRun], None] | None = None) -> SuiteRun:
    """:func:`run_suite` with the cases as tasks of a Dask ``client``, run in parallel; the runs are
    reported as they finish and kept in the cases' order (the report is the same as a serial run's)."""
    from distributed import as_completed

    t0 = time.perf_counter()
    by_key = {}
    for case in cases:
        future = client.submit(run_named_case, case.name, quality.name, key=f"validate-{case.name}-{t0}",
                               pure=False)
        by_key[future.key] = (case, future)
    done: dict[str, CaseRun] = {}
    try:
        for future in as_completed([f for _, f in by_key.values()]):
            case = by_key[future.key][0]
            if future.status == "error":
                exc = future.exception()
                run = CaseRun(case, "error", 0.0, reason=f"{type(exc).__name__}: {exc}")
            else:
                run = future.result()
                run.case = case
            done[case.name] = run
            if progress is not None:
                progress(run)
    except BaseException:
        client.cancel([f for _, f in by_key.values()])
        raise
    suite = SuiteRun(quality.name, [done[c.name] for c in cases])
    suite.seconds = time.perf_counter() - t0
    return suite
