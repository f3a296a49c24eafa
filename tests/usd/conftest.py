"""Fixtures for the USD reader's tests: small stages written into tmp_path."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def write_usda(tmp_path):
    """``write_usda(name, body, up="Y", mpu=1)`` -> path of a .usda file with that body."""

    def write(name: str, body: str, up: str = "Y", mpu: float = 1.0, header: str = "") -> Path:
        path = tmp_path / name
        path.write_text(f'#usda 1.0\n(\n    upAxis = "{up}"\n    metersPerUnit = {mpu}\n{header})\n{body}\n')
        return path

    return write


@pytest.fixture(autouse=True)
def _quiet_usd_warnings():
    logging.getLogger("whitted_plugin.usd").setLevel(logging.ERROR)
    yield
    logging.getLogger("whitted_plugin.usd").setLevel(logging.NOTSET)
