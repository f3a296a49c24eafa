"""Item 5: Whitted's adaptive supersampling against a regular 4 x 4 grid on the classic scene.

Both are compared with a 16 x 16 grid reference (box filter): the primary rays each casts
(``stats.primary``: pixel corners, centres and refinements for adaptive), all rays (shadow rays
included), time, and RMSE. Adaptive uses the default threshold at ``aa_max_level`` 2 and 3.
"""

from __future__ import annotations

from .common import classic_scene, render, rgb, rmse, time_runs

CONFIGS = (
    ("grid 4x4", {"aa": "grid", "aa_grid": 4}),
    ("adaptive level 2", {"aa": "adaptive", "aa_max_level": 2}),
    ("adaptive level 3", {"aa": "adaptive", "aa_max_level": 3}),
)
PRIMARY_TARGET = 0.35


def measure(res: int, repeats: int) -> dict:
    """Primary rays, time and error of each configuration at ``res`` x ``res``."""
    ref_scene = classic_scene((res, res), aa="grid", aa_grid=16)
    reference = rgb(render(ref_scene, 1))
    del ref_scene
    rows = []
    for label, params in CONFIGS:
        scene = classic_scene((res, res), **params)
        timing, image = time_runs(lambda k, s=scene: render(s, 1, seed=0), repeats, warmup=1)
        stats = scene.integrator().stats
        rows.append({"config": label, "params": params, **timing.to_dict(), "primary": stats.primary,
                     "primary_per_pixel": stats.primary / (res * res), "rays": stats.rays,
                     "refined": list(stats.refined), "rmse": rmse(rgb(image), reference)})
    grid = rows[0]
    for row in rows:
        row["primary_vs_grid"] = row["primary"] / grid["primary"]
        row["rmse_vs_grid"] = row["rmse"] / grid["rmse"]
        row["meets_target"] = bool(row is not grid and row["primary_vs_grid"] <= PRIMARY_TARGET
                                   and row["rmse"] <= grid["rmse"])
    return {"scene": "classic", "resolution": [res, res], "reference": "grid 16x16", "rows": rows,
            "threshold": "default (0.25, 0.2, 0.4)"}
