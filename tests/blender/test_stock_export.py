"""Blender's stock USD export (``bpy.ops.wm.usd_export``) rendered by ``whitted render`` against Cycles
on the original scene: ``UsdPreviewSurface`` read as Cycles' Principled BSDF (docs/usd.md, "Materials
as Cycles reads them"). The job (Cycles renders, exports) runs in a subprocess, as Blender keeps global state."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from blender_helpers import layer, read_exr

from whitted_plugin import usd
from whitted_plugin.cli.main import main

JOB = Path(__file__).with_name("jobs_stock_export.py")
# Mean of the image against Cycles' mean: the bound. What is left is Cycles' noise at 128 spp
# (about 0.1 % of the mean at 48x36), antialiasing, and the reading's constant layer albedo where
# Cycles uses the albedo towards the viewer (measured 0.6-0.7 % darker with shadow rays alone, 0.2 % with
# glossy rays).
TOLERANCE = 0.02


@pytest.fixture(scope="module")
def stock_export(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("stock_export")
    environ = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(JOB), str(out)], env=environ, capture_output=True, text=True,
                          timeout=300, cwd=JOB.parent)
    result_file = out / "stock_export.json"
    assert result_file.exists(), f"the job died (exit {proc.returncode}):\n{(proc.stdout + proc.stderr)[-3000:]}"
    result = json.loads(result_file.read_text())
    assert "job_error" not in result, result["job_error"]
    result["_out"] = out
    return result




@pytest.mark.parametrize("scene", ["studio", "glossy"])
def test_stock_blender_export_renders_within_2_percent_of_cycles_in_the_mean(stock_export, scene):
    out: Path = stock_export["_out"]
    usda, image = out / f"{scene}.usda", out / f"{scene}_whitted.exr"
    warnings = usd.read(usda).report.warnings
    assert not [str(w) for w in warnings if w.prim.startswith("/root/_materials")]  # every material read as it is
    w, h = stock_export["scenes"][scene]["size"]
    start = time.perf_counter()
    # The command line's own entry point, in this process (a process of its own costs 2 s of imports).
    status = main(["render", str(usda), "-o", str(image), "--resolution", f"{w}x{h}", "--spp", "8",
                   "--variant", "llvm_ad_rgb", "-q"])
    seconds = time.perf_counter() - start
    assert status == 0
    channels = read_exr(image)
    ours = np.stack([channels[c] for c in "RGB"], axis=-1)
    cycles = layer(read_exr(out / f"{scene}_cycles.exr"), "Combined", "RGB")
    assert ours.shape == cycles.shape
    assert np.isfinite(ours).all(), f"{np.count_nonzero(~np.isfinite(ours))} pixel-channels are not finite"
    ratio = float(ours.mean() / cycles.mean())
    print(f"{scene}: whitted / cycles mean {ratio:.4f} (render {seconds:.1f} s)")
    assert abs(ratio - 1.0) < TOLERANCE, ratio
