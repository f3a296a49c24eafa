"""The validation cases, in suite order: closed forms, Mitsuba, Blender, convergence."""

from __future__ import annotations

from . import against_mitsuba, analytic, blender, convergence

ALL = analytic.CASES + against_mitsuba.CASES + blender.CASES + convergence.CASES
BY_NAME = {c.name: c for c in ALL}
