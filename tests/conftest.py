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


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``make test`` runs ``-n auto --dist loadgroup``) every Blender test goes to
    one worker: they share the session's built add-on zip and its output folder."""
    for item in items:
        if item.nodeid.startswith("tests/blender/"):
            item.add_marker(pytest.mark.xdist_group("blender"))
