"""Fixtures for the add-on tests: the built zip and the Blender jobs, once per session.

Blender work runs in subprocesses (``jobs.py``) with a private ``BLENDER_USER_RESOURCES``, so the
extension is installed into a throw-away user folder and Blender's global state (and the add-on's
Mitsuba variant) never meets the test process's.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from blender_helpers import run_job

ROOT = Path(__file__).resolve().parents[2]

pytest.importorskip("bpy", reason="the Blender tests need the bpy module")


@pytest.fixture(scope="session")
def addon_zip() -> Path:
    """The extension zip, built once per test run: under pytest-xdist the Blender jobs run on several
    workers, and the first to take the lock builds it (the wheel cache is shared) for the others."""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid {os.getpid()}"  # without xdist: this process
    out = ROOT / "build" / "blender_addon"
    out.mkdir(parents=True, exist_ok=True)
    built = out / "built_for_run"
    with open(out / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if built.is_file() and built.read_text().split("\n")[0] == run:
            return Path(built.read_text().split("\n")[1])
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "build_addon.py"), "--output-dir", str(out)],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        path = Path(proc.stdout.strip().splitlines()[-1])
        assert zipfile.is_zipfile(path)
        built.write_text(f"{run}\n{path}")
        return path


@pytest.fixture(scope="session")
def main_job(addon_zip, tmp_path_factory) -> dict:
    """Install, render every scene with Whitted and Cycles, export, border, cancel, disable."""
    return run_job("main", tmp_path_factory.mktemp("main"), addon_zip)


@pytest.fixture(scope="session")
def no_backend_job(addon_zip, tmp_path_factory) -> dict:
    """The same add-on on a machine whose only libLLVM is too old for Dr.Jit (15: Dr.Jit loads it, and its
    first kernel would abort the process), and no GPU."""
    old = Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
    if not old.is_file():
        pytest.skip(f"{old} (Debian 12's default libLLVM) is not installed here")
    return run_job("prefs", tmp_path_factory.mktemp("prefs"), addon_zip, env={"DRJIT_LIBLLVM_PATH": str(old)})
