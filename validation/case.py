"""What a validation case is, what it returns, and the two suite qualities."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .metrics import Metric


@dataclass(frozen=True)
class Quality:
    """Sizes of one suite: the quick suite for CI, the full one for the report."""

    name: str
    res: int                 # side of the analytic and comparison images
    spp_test: int            # samples per pixel of the renderer under test (statistical cases)
    spp_ref: int             # samples per pixel of Mitsuba's path reference
    coverage_n: int          # n x n sub-pixel grid for the silhouette coverage
    conv_res: int            # side of the convergence images
    conv_spp: tuple[int, ...]
    conv_seeds: int          # independent repetitions per convergence point


QUICK = Quality("quick", res=48, spp_test=32, spp_ref=256, coverage_n=4, conv_res=32,
                conv_spp=(4, 16, 64, 256), conv_seeds=2)
FULL = Quality("full", res=160, spp_test=128, spp_ref=2048, coverage_n=8, conv_res=64,
               conv_spp=(4, 16, 64, 256, 1024), conv_seeds=4)
SUITES = {"quick": QUICK, "full": FULL}


@dataclass
class Comparison:
    """A rendered image against its reference, for the report (and FLIP when colour)."""

    title: str
    test: np.ndarray
    reference: np.ndarray
    scalar: bool = False                 # one channel (depth, coverage, ray counts): colour-mapped
    excluded: np.ndarray | None = None   # pixels left out of the checks (ill-conditioned), shown grey
    test_label: str = "rendered"
    reference_label: str = "reference"


@dataclass
class Plot:
    """A log-log plot of error against samples per pixel, with the expected slopes drawn."""

    title: str
    xlabel: str
    ylabel: str
    series: dict[str, tuple[list[float], list[float]]]
    expected: dict[str, float] = field(default_factory=dict)


@dataclass
class Outcome:
    metrics: list[Metric]
    comparisons: list[Comparison] = field(default_factory=list)
    plots: list[Plot] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class Skip(Exception):
    """The case cannot run here (a missing component); the message says why."""


@dataclass
class Case:
    name: str
    kind: str                      # the reference kind: closed form, Mitsuba direct, Mitsuba path, Cycles, rate
    description: str               # scene, reference and tolerance, in words
    run: Callable[[Quality], Outcome]
