"""Shared test set-up: every test runs on the CPU variant with the plugins registered."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("DRJIT_NUM_THREADS", str(os.cpu_count() or 2))

import mitsuba as mi

import whitted_plugin

VARIANT = "llvm_ad_rgb"


@pytest.fixture(autouse=True)
def _variant():
    """Tests that switch variants must not leak the switch into the next test."""
    whitted_plugin.set_variant(VARIANT)
    yield
    if mi.variant() != VARIANT:
        whitted_plugin.set_variant(VARIANT)


# Blender test files that read the same session job run it on one worker.
_BLENDER_GROUPS = {"test_addon.py": "main", "test_export.py": "main"}


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``make test`` runs ``-n auto --dist loadgroup``) the tests of one Blender
    job go to one worker, so each bpy job runs once; different jobs may run side by side."""
    for item in items:
        if item.nodeid.startswith("tests/blender/"):
            name = item.nodeid.split("::")[0].rsplit("/", 1)[-1]
            item.add_marker(pytest.mark.xdist_group("blender-" + _BLENDER_GROUPS.get(name, name)))
