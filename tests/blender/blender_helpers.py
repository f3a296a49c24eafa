"""Running Blender jobs, reading the add-on's renders back (OpenImageIO) and comparing them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

JOBS = Path(__file__).with_name("jobs.py")


def run_job(job: str, out: Path, zip_path: Path, env: dict | None = None, script: Path = JOBS) -> dict:
    """Run ``script JOB OUT ZIP`` (a job module: ``jobs.py`` or one of its siblings) in Blender with a
    throw-away user folder; returns its ``JOB.json`` with the log and the output folder."""
    user = out / "blender_user"
    environ = {**os.environ, "BLENDER_USER_RESOURCES": str(user), **(env or {})}
    environ.pop("PYTHONPATH", None)  # the add-on must find the whitted_plugin it bundles
    proc = subprocess.run([sys.executable, str(script), job, str(out), str(zip_path)], env=environ,
                          capture_output=True, text=True, timeout=600)
    (out / f"{job}.log").write_text(proc.stdout + proc.stderr)
    result_file = out / f"{job}.json"
    assert result_file.exists(), f"job {job} died (exit {proc.returncode}):\n{(proc.stdout + proc.stderr)[-3000:]}"
    result = json.loads(result_file.read_text())
    assert "job_error" not in result, result["job_error"]
    result["_log"] = proc.stdout + proc.stderr
    result["_out"] = str(out)
    return result


def read_exr(path) -> dict[str, np.ndarray]:
    """Every channel of every part of a (multilayer) EXR, by name, rows top first."""
    path = str(path)
    first = oiio.ImageBuf(path)
    assert not first.has_error, first.geterror()
    channels = {}
    for part in range(max(first.nsubimages, 1)):
        buf = oiio.ImageBuf(path, part, 0)
        spec = buf.spec()
        pixels = buf.get_pixels(oiio.FLOAT).reshape(spec.height, spec.width, spec.nchannels)
        channels.update({name: pixels[..., i] for i, name in enumerate(spec.channelnames)})
    return channels


def layer(channels: dict, pass_name: str, components: str) -> np.ndarray:
    keys = [next(k for k in channels if k.endswith(f"{pass_name}.{c}")) for c in components]
    return np.stack([channels[k] for k in keys], axis=-1)


def mean_relative_error(image: np.ndarray, reference: np.ndarray) -> float:
    """sum |a - b| / sum |b| over all pixels and channels."""
    return float(np.abs(image - reference).sum() / max(np.abs(reference).sum(), 1e-12))
