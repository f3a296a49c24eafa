"""The validation cases, in suite order: closed forms, Mitsuba, glossy rays, Blender, convergence, lens and time."""

from __future__ import annotations

from . import against_mitsuba, analytic, blender, convergence, glossy, lens_and_time

ALL = analytic.CASES + against_mitsuba.CASES + glossy.CASES + blender.CASES + convergence.CASES + lens_and_time.CASES
BY_NAME = {c.name: c for c in ALL}
