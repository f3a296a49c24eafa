"""The validation suite through its command line, and its report in a real browser."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from whitted_plugin.validation.cases import ALL

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def quick_report():
    folder = Path(tempfile.mkdtemp(prefix="whitted-validate-"))
    proc = subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", "validate", "--suite", "quick",
                           "--report", str(folder / "report")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    yield proc, folder / "report"
    shutil.rmtree(folder, ignore_errors=True)


# Every case of the quick suite passes where the test extra is installed. The one case that may be
# skipped is blender_cycles (it renders with the add-on and with Cycles), and only where Blender's
# bpy module is not installed; it must then say why.
MAY_SKIP = {"blender_cycles": "bpy"}


def _expected_status(name: str) -> str:
    module = MAY_SKIP.get(name)
    return "skip" if module is not None and importlib.util.find_spec(module) is None else "pass"


def _judged(m: dict) -> bool:
    """A metric's verdict from its value, test and tolerance (validation/metrics.py's rule, restated)."""
    v, tol, op = m["value"], m["tolerance"], m["op"]
    if op == "info":
        return True
    if v is None or not math.isfinite(v):
        return False
    return {"<=": lambda: v <= tol, ">=": lambda: v >= tol, "==": lambda: v == tol,
            "in": lambda: tol <= v <= m["upper"]}[op]()


def test_quick_suite_passes_every_case(quick_report):
    proc, report = quick_report
    results = json.loads((report / "results.json").read_text())
    assert [c["name"] for c in results["cases"]] == [c.name for c in ALL]
    statuses = {c["name"]: c["status"] for c in results["cases"]}
    assert statuses == {c.name: _expected_status(c.name) for c in ALL}, (
        {c["name"]: c["reason"].splitlines()[-1] for c in results["cases"] if c["reason"]})
    for case in results["cases"]:
        if case["status"] == "skip":
            assert case["reason"].strip(), case["name"]
            continue
        checked = [m for m in case["metrics"] if m["op"] != "info"]
        assert checked, case["name"]
        for m in case["metrics"]:
            assert {"name", "value", "tolerance", "op", "basis", "passed"} <= set(m)
            assert m["basis"], m
            assert m["passed"] is True and _judged(m), (case["name"], m)
    assert results["passed"] is True
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_only_and_exit_status():
    ok = subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", "validate", "--only", "sphere_depth",
                         "-q"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", "validate", "--only", "no_such_case"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "no case named" in bad.stderr


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.src = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.src.append(dict(attrs)["src"])


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("Debian's chromium is not installed (scripts/bootstrap.sh installs it)")
    return exe


def _browser(exe: str, *args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="whitted-chromium-") as profile:
        return subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                               "--disable-component-update", "--disable-sync", "--no-first-run",
                               f"--user-data-dir={profile}", *args], capture_output=True, text=True, timeout=120)


def test_report_renders_in_headless_chromium(quick_report):
    exe = _chromium()
    _, report = quick_report
    url = (report / "index.html").as_uri()
    dom = _browser(exe, "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr
    assert "whitted validation report" in dom.stdout
    parser = _Images()
    parser.feed(dom.stdout)
    assert len(parser.src) >= 4 * 8, parser.src  # rendered, reference, difference, FLIP for the analytic cases
    for src in parser.src:  # every image the page shows exists beside it and decodes
        path = report / src
        assert path.is_file(), src
        buf = oiio.ImageBuf(str(path))
        assert not buf.has_error and buf.spec().width > 0, src
    shot = report.parent / "shot.png"
    out = _browser(exe, f"--screenshot={shot}", "--window-size=1200,2400", url)
    assert out.returncode == 0 and shot.is_file(), out.stderr
    pixels = oiio.ImageBuf(str(shot)).get_pixels(oiio.FLOAT)
    assert float(np.std(pixels)) > 0.02  # not a blank page: text, tables and images
