"""``whitted bench --quick`` as a user runs it: complete and sane output (not a speed)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


def whitted(*args, cwd=ROOT, timeout=600):
    return subprocess.run([sys.executable, "-m", "whitted_plugin.cli.main", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench")
    r = whitted("bench", "--quick", "--json", folder / "bench.json", "--plots", folder / "plots")
    assert r.returncode == 0, r.stderr[-3000:]
    return r, json.loads((folder / "bench.json").read_text()), folder


def positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_table_has_every_item_and_the_targets(quick):
    r, _, _ = quick
    for heading in ("== 1. limit", "== 2. whitted", "== 3. against Mitsuba path", "== 4. scaling",
                    "== 5. adaptive", "== 6. peak memory", "== targets"):
        assert heading in r.stdout, heading
    assert "met" in r.stdout


def test_machine_variant_and_versions(quick):
    _, j, _ = quick
    assert j["mode"] == "quick" and j["variant"].endswith("_rgb")
    assert j["machine"]["cpu"] and j["machine"]["cores"] >= 1 and j["machine"]["ram_bytes"] > 2**28
    for name in ("mitsuba", "drjit", "python", "whitted_plugin"):
        assert j["versions"][name], name


def test_limit_is_measured_and_plausible(quick):
    _, j, _ = quick
    assert {"classic", "whitted_equivalent"} <= set(j["limit"])
    for lim in j["limit"].values():
        for query in ("ray_intersect", "ray_intersect_preliminary", "ray_test"):
            assert positive(lim[query]["rays_per_s"]) and lim[query]["hits"] > 0
        # A folded (never run) kernel would look impossibly fast next to the intersection.
        assert lim["ray_test"]["rays_per_s"] < 10 * lim["ray_intersect"]["rays_per_s"]
        assert lim["sane"]


def test_throughput_is_below_the_limit(quick):
    _, j, _ = quick
    t = j["throughput"]
    assert t["rays"] > t["primary"] > 0 and positive(t["median_s"])
    assert positive(t["rays_per_s"]) and t["rays_per_s"] < 10 * j["limit"]["classic"]["ray_intersect"]["rays_per_s"]
    assert 0 < t["ratio_to_ray_intersect"] < 10
    assert t["kernels"]["launched"] > 0


def test_against_path(quick):
    _, j, _ = quick
    p = j["vs_path"]
    points = p["path"]["points"]
    assert len(points) >= 3 and all(positive(x["rmse"]) and positive(x["median_s"]) for x in points)
    assert points[-1]["rmse"] < points[0]["rmse"]  # path converges towards the reference
    assert -0.8 < p["path"]["error_slope_measured"] < -0.2
    assert [w["config"] for w in p["whitted"]] == ["grid 4x4", "adaptive", "sampler 4 spp"]
    for w in p["whitted"]:
        assert positive(w["rmse"]) and positive(w["median_s"])
        assert positive(w["equal_time"]["error_ratio"]) and w["equal_time"]["path_spp"] >= 1
        assert positive(w["same_error"]["path_s"]) and isinstance(w["same_error"]["extrapolated"], bool)


def test_scaling(quick):
    _, j, _ = quick
    s = j["scaling"]
    res = [x["resolution"] for x in s["resolution"]["rows"]]
    assert res[0] == 256 and res[-1] == 2048
    assert all(positive(x["median_s"]) and x["first_compile_ms"] >= 0 for x in s["resolution"]["rows"])
    tri = [x["triangles"] for x in s["triangles"]["rows"]]
    assert tri[0] <= 1100 and tri[-1] >= 900_000 and tri == sorted(tri)
    assert all(positive(x["median_s"]) and x["limit_sane"] for x in s["triangles"]["rows"])
    assert math.isfinite(s["triangles"]["slope_time_vs_triangles"]) and s["triangles"]["note"]
    depths = [x["max_depth"] for x in s["max_depth"]["rows"]]
    assert depths[0] == 2 and depths[-1] == 16
    assert all(positive(x["compile_ms"]) and x["kernels_compiled"] > 0 for x in s["max_depth"]["rows"])
    lat = s["latency"]
    assert lat["resolution"] == [512, 512] and lat["cache_dir_honoured"]
    assert positive(lat["cold"]["first_render_s"]) and positive(lat["warm"]["first_render_s"])
    assert all(lat["cold"]["kernels_compiled"] > w["kernels_compiled"] for w in lat["warm_runs"])


def test_adaptive_against_grid(quick):
    _, j, _ = quick
    rows = j["adaptive"]["rows"]
    assert [r["config"] for r in rows] == ["grid 4x4", "adaptive level 2", "adaptive level 3"]
    assert rows[0]["primary_per_pixel"] == 16
    for r in rows:
        assert positive(r["rmse"]) and positive(r["primary"]) and r["rays"] >= r["primary"]
    assert rows[1]["primary"] < rows[2]["primary"] < 1.5 * rows[0]["primary"]


def test_memory(quick):
    _, j, _ = quick
    m = j["memory"]
    assert m["measured"] == "1920x1080 at 4 spp" and m["is_target_render"] is False
    assert m["peak_rss_mib"] >= m["rss_before_render_mib"] > 0 and m["passes"] >= 1  # a high-water mark


def test_targets_are_judged(quick):
    _, j, _ = quick
    names = " ".join(t["target"] for t in j["targets"])
    for word in ("ray_intersect", "max_depth", "latency", "35 %", "3840x2160", "equal-time"):
        assert word in names, word
    assert all(t["met"] in (True, False, None) for t in j["targets"])


def test_plots_are_pngs(quick):
    _, j, folder = quick
    for name in ("scaling.png", "adaptive.png"):
        path = folder / "plots" / name
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5000
    assert len(j["plots"]) == 2


def test_unwritable_json_is_a_usage_error(tmp_path):
    r = whitted("bench", "--quick", "--json", tmp_path / "no" / "such" / "bench.json", timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("whitted: error:") and "does not exist" in lines[0]
