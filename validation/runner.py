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
