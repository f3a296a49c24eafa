"""``examples/optimize_glass.py`` at a small size: Adam on ``mi.render``'s derivatives recovers a glass
sphere's index of refraction and colour and a light's intensity from a target image (the truth is
the target's own scene values: an independent reference)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "optimize_glass.py"


def test_glass_and_light_are_recovered_within_one_percent_and_the_loss_falls_100x():
    spec = importlib.util.spec_from_file_location("optimize_glass", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = example.optimize(res=32, iterations=60, log=None)
    losses = out["losses"]
    assert losses[0] / losses[-1] >= 100, losses[::10]
    for key, error in out["relative_errors"].items():
        assert error <= 0.01, (key, out["values"][key], example.TRUTH[key])
