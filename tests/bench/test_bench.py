"""``whitted bench`` as a user runs it, at the smallest sizes that still run every item: complete
output whose numbers agree with each other and with closed forms. Never a speed: the bench measures
speeds and memory, the tests only check that every figure was measured and judged consistently."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"

# The quick mode's items at the smallest sizes that exercise each (the CLI has no size options:
# the command line below swaps these sizes in for --quick's). The path points span 1..256 spp so
# that the equal-time fit's cost per sample is measured well above the per-render overhead.
SIZES = dict(mode="test", repeats=1, limit_repeats=1, throughput_res=64, throughput_spp=1,
             path_res=48, path_spps=[1, 16, 256], resolutions=[32, 64], resolution_spp=1,
             triangles=[1_000, 4_000], triangle_res=32, triangle_spp=1, depths=[1, 2], depth_res=32, depth_spp=1,
             latency_res=32, latency_spp=1, adaptive_res=32, memory=(64, 48, 1), fixed_sizes=[16, 32],
             fixed_ratio_points=[[32, 1]], fixed_own_res=32, fixed_small_res=16, fixed_live_counts=[1, 2],
             gradient_res=32, gradient_memory=(32, 32, 1), schedule_points=[["classic", 16, 1]],
             light_buffer=[16, 1_000, 2, 1])
WARM_RUNS = 1  # fresh processes on the filled kernel cache (the bench's default is 3)
BENCH = f"""
import dataclasses, functools, sys
from whitted_plugin.bench import runner, scaling
runner.QUICK = dataclasses.replace(runner.QUICK, **{SIZES!r})
scaling.latency = functools.partial(scaling.latency, warm_runs={WARM_RUNS})
from whitted_plugin.cli.main import main
sys.exit(main(sys.argv[1:]))
"""
VERDICT = {True: "met", False: "NOT met", None: "n/a"}


def whitted(*args, cwd=ROOT, timeout=600, code=None):
    head = ["-c", code] if code else ["-m", "whitted_plugin.cli.main"]
    return subprocess.run([sys.executable, *head, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench")
    r = whitted("bench", "--quick", "--json", folder / "bench.json", "--plots", folder / "plots", code=BENCH)
    assert r.returncode == 0, r.stderr[-3000:]
    return r, json.loads((folder / "bench.json").read_text()), folder


def positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_the_sizes_asked_for_are_the_sizes_run(quick):
    _, j, _ = quick
    config = {k: (list(v) if isinstance(v, tuple) else v) for k, v in SIZES.items()}
    assert {k: j["config"][k] for k in config} == config


def test_table_has_every_item_and_every_verdict(quick):
    r, j, _ = quick
    for heading in ("== 1. limit", "== 2. whitted", "== 3. against Mitsuba path", "== 4. scaling",
                    "== fixed cost per frame", "== 5. adaptive", "== 6. peak memory", "== targets"):
        assert heading in r.stdout, heading
    # the section's lines, up to the blank line before "figures written to"
    lines = r.stdout.split("\n== targets\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert len(lines) == len(j["targets"]) == 14
    for line, t in zip(lines, j["targets"], strict=True):
        # "<target>  <shown>: met" with the JSON's verdict, not "met" somewhere in "NOT met"
        assert line.startswith(t["target"]) and line.endswith(f"  {t['shown']}: {VERDICT[t['met']]}"), (line, t)


def test_light_buffer_item_counts_agree_and_its_images_are_bit_identical(quick):
    r, j, _ = quick
    lb = j["light_buffer"]
    assert "== light buffer" in r.stdout
    for name in ("classic", "mesh"):
        s = lb[name]["shadow"]
        assert 0 <= s["cached"] <= s["blocked"] <= s["segments"] and s["segments"] > 0
        assert s["cached_share"] == pytest.approx(s["cached"] / max(1, s["blocked"]))
        assert lb[name]["frames"]["identical"] and positive(lb[name]["frames"]["on_ms"])
    assert lb["classic"]["adaptive"]["identical"]


def test_machine_variant_and_versions(quick):
    _, j, _ = quick
    assert j["mode"] == "test" and j["variant"].endswith("_rgb")
    assert j["machine"]["cpu"] and j["machine"]["cores"] >= 1 and j["machine"]["ram_bytes"] > 2**28
    for name in ("mitsuba", "drjit", "python", "whitted_plugin"):
        assert j["versions"][name], name


def _hits(scene, spp: int, seed: int) -> tuple[int, int]:
    """Camera rays of the bench's ray set ``seed``: how many hit (nearest hit) and how many any hit."""
    import drjit as dr

    from whitted_plugin.bench.limit import primary_rays

    rays = primary_rays(scene.sensors()[0], spp, seed)
    return int(dr.count(scene.ray_intersect(rays).is_valid())[0]), int(dr.count(scene.ray_test(rays))[0])


def test_limit_queries_ran_on_the_rays_they_name(quick):
    """Every query launched kernels and counted exactly the hits of its rays: the last timed run of
    each query uses ray set base + limit_repeats (bases 1000, 2000, 3000: bench/limit.py), recast here."""
    import mitsuba as mi

    import whitted_plugin
    from whitted_plugin.bench import vs_path
    from whitted_plugin.bench.common import classic_scene

    _, j, _ = quick
    whitted_plugin.set_variant(j["variant"])
    res, spp, k = SIZES["throughput_res"], SIZES["throughput_spp"], SIZES["limit_repeats"]
    base, _, with_integrator = vs_path.scenes(res)
    scenes = {"classic": classic_scene((res, res)),
              "whitted_equivalent": mi.load_dict(with_integrator(base, {"type": "whitted"}))}
    assert set(j["limit"]) == set(scenes)
    for name, scene in scenes.items():
        lim = j["limit"][name]
        assert lim["rays"] == res * res * spp and lim["resolution"] == [res, res] and lim["spp"] == spp
        for query, seed in (("ray_intersect", 1000), ("ray_intersect_preliminary", 2000), ("ray_test", 3000)):
            assert lim[query]["kernels"] >= 1, (name, query)  # not folded away: a kernel ran
            assert positive(lim[query]["rays_per_s"]), (name, query)
            nearest, anyhit = _hits(scene, spp, seed + k)
            assert nearest == anyhit, (name, query)  # a ray hits something iff it has a nearest hit
            assert 0 < nearest < lim["rays"], (name, query)  # the view shows geometry and sky
            assert lim[query]["hits"] == nearest, (name, query)
        assert lim["test_over_intersect"] == pytest.approx(lim["ray_test"]["rays_per_s"]
                                                           / lim["ray_intersect"]["rays_per_s"])


def test_throughput_counts_the_rays_it_cast(quick):
    _, j, _ = quick
    t, res, spp = j["throughput"], SIZES["throughput_res"], SIZES["throughput_spp"]
    assert t["resolution"] == [res, res] and t["spp"] == spp and t["aa"] == "sampler"
    assert t["primary"] == res * res * spp  # one camera ray per sample
    assert t["rays"] > t["primary"] and t["rays_per_primary"] == pytest.approx(t["rays"] / t["primary"])
    assert positive(t["median_s"]) and positive(t["rays_per_s"]) and t["passes"] >= 1
    assert t["rays_per_s"] == pytest.approx(t["rays"] / t["min_s"])
    assert t["ratio_to_ray_intersect"] == pytest.approx(t["rays_per_s"]
                                                        / j["limit"]["classic"]["ray_intersect"]["rays_per_s"])
    assert t["kernels"]["launched"] > 0


def test_against_path(quick):
    _, j, _ = quick
    p = j["vs_path"]
    assert p["resolution"] == [SIZES["path_res"]] * 2
    points = p["path"]["points"]
    assert [x["spp"] for x in points] == SIZES["path_spps"]
    assert all(positive(x["rmse"]) and positive(x["median_s"]) for x in points)
    assert points[-1]["rmse"] < points[0]["rmse"]  # path converges towards the reference
    spp, err = [x["spp"] for x in points], [x["rmse"] for x in points]
    slope = np.polyfit(np.log(spp), np.log(err), 1)[0]
    assert p["path"]["error_slope_measured"] == pytest.approx(slope)
    assert -0.8 < slope < -0.2  # Monte Carlo: error ~ spp^-1/2
    c = p["path"]["error_fit_c"]
    assert c == pytest.approx(math.exp(np.mean(np.log(np.array(err) * np.sqrt(spp)))))
    assert [w["config"] for w in p["whitted"]] == ["grid 4x4", "adaptive", "sampler 4 spp"]
    for w in p["whitted"]:
        eq, same = w["equal_time"], w["same_error"]
        assert positive(w["rmse"]) and positive(w["median_s"]) and w["rays"] >= w["primary"] > 0
        assert eq["path_spp"] >= 1 and positive(eq["path_rmse"])
        assert eq["error_ratio"] == pytest.approx(eq["path_rmse"] / w["rmse"])
        assert same["path_spp"] == pytest.approx((c / w["rmse"]) ** 2)
        assert same["extrapolated"] is (same["path_spp"] > max(SIZES["path_spps"]))


def test_scaling(quick):
    _, j, _ = quick
    s = j["scaling"]
    rows = s["resolution"]["rows"]
    assert [x["resolution"] for x in rows] == SIZES["resolutions"]
    for x in rows:
        assert positive(x["median_s"]) and x["first_compile_ms"] >= 0
        assert x["primary"] == x["resolution"] ** 2 * SIZES["resolution_spp"]
    tri = s["triangles"]
    # uv_sphere(n), k = round(sqrt(n / 4)): k rings of 2k segments, two pole fans of 2k triangles and
    # k - 2 bands of 4k, 4k (k - 1) triangles (bench/meshes.py)
    ks = [round(math.sqrt(n / 4)) for n in SIZES["triangles"]]
    assert [x["triangles"] for x in tri["rows"]] == [4 * k * (k - 1) for k in ks]
    assert all(positive(x["median_s"]) and x["primary"] == SIZES["triangle_res"] ** 2 * SIZES["triangle_spp"]
               for x in tri["rows"])
    assert math.isfinite(tri["slope_time_vs_triangles"]) and tri["note"]
    depth = s["max_depth"]
    assert [x["max_depth"] for x in depth["rows"]] == SIZES["depths"]
    # one fresh process and an empty kernel cache per depth: every one compiles
    assert all(positive(x["compile_ms"]) and x["kernels_compiled"] > 0 for x in depth["rows"])
    lat = s["latency"]
    assert lat["resolution"] == [SIZES["latency_res"]] * 2 and len(lat["warm_runs"]) == WARM_RUNS
    assert lat["cache_files_after_cold"] > 0 and lat["cache_dir_honoured"]
    assert positive(lat["cold"]["first_render_s"]) and positive(lat["warm"]["first_render_s"])
    # the warm processes find the cold one's kernels on disk: fewer compile
    assert all(lat["cold"]["kernels_compiled"] > w["kernels_compiled"] for w in lat["warm_runs"])
    assert lat["new_resolution"]["resolution"] == [SIZES["latency_res"] - 3] * 2


def test_adaptive_against_grid(quick):
    _, j, _ = quick
    res = SIZES["adaptive_res"]
    rows = j["adaptive"]["rows"]
    assert [r["config"] for r in rows] == ["grid 4x4", "adaptive level 2", "adaptive level 3"]
    assert rows[0]["primary"] == 16 * res * res and rows[0]["primary_per_pixel"] == 16
    for r in rows:
        assert positive(r["rmse"]) and positive(r["primary"]) and r["rays"] >= r["primary"]
        assert r["primary_per_pixel"] == pytest.approx(r["primary"] / (res * res))
    assert rows[1]["primary"] < rows[2]["primary"]  # a deeper tree casts more


def test_memory(quick):
    _, j, _ = quick
    m, (w, h, spp) = j["memory"], SIZES["memory"]
    assert (m["width"], m["height"], m["spp"]) == (w, h, spp) and m["measured"] == f"{w}x{h} at {spp} spp"
    assert m["is_target_render"] is False
    assert m["peak_rss_mib"] >= m["rss_before_render_mib"] > 0 and m["passes"] >= 1  # a high-water mark
    assert m["peak_rss_gib"] == pytest.approx(m["peak_rss_mib"] / 1024)


def test_targets_are_judged_by_their_numbers(quick):
    """Each verdict recomputed from the figures it names, with the thresholds the names state."""
    _, j, _ = quick
    targets = {t["target"]: t for t in j["targets"]}
    assert len(targets) == len(j["targets"]) == 14

    def judged(name: str, value, met) -> None:
        t = targets.pop(name)
        assert t["met"] is met, (name, t)
        if value is not None:
            assert t["value"] == pytest.approx(value), (name, t)

    ratio = j["throughput"]["ratio_to_ray_intersect"]
    judged("rays/s >= 60 % of ray_intersect (classic scene)", ratio, ratio >= 0.60)

    rows = j["scaling"]["max_depth"]["rows"]
    d, c = [x["max_depth"] for x in rows], [x["compile_ms"] for x in rows]
    slope = np.polyfit(np.log(d), np.log(c), 1)[0]
    judged("compile time at most linear in max_depth", slope,
           bool(slope <= 1.0 and c[-1] / c[0] <= d[-1] / d[0]))

    lat = j["scaling"]["latency"]
    runs = sorted(x["first_render_s"] for x in lat["warm_runs"])
    warm = lat["warm"]["first_render_s"]
    assert warm == runs[len(runs) // 2]  # the median process
    name = f"warm first-render latency {lat['resolution'][0]}x{lat['resolution'][1]} < 1 s"
    if lat["resolution"] == [512, 512]:
        judged(name, warm, warm < 1.0)
    else:  # the target is at 512x512: a smaller render must not be called a success
        assert targets[name]["met"] is not True
        judged(name, warm, targets[name]["met"])

    grid, *adaptive = j["adaptive"]["rows"]
    for row in adaptive:
        share = row["primary"] / grid["primary"]
        judged(f"{row['config']}: <= 35 % primary rays of grid 4x4 at <= its error", share,
               bool(share <= 0.35 and row["rmse"] <= grid["rmse"]))

    m = j["memory"]
    judged("3840x2160 16 spp within 3 GiB peak RSS", m["peak_rss_mib"] / 1024,
           (m["peak_rss_mib"] / 1024 <= 3.0) if (m["width"], m["height"], m["spp"]) == (3840, 2160, 16) else None)

    for w in j["vs_path"]["whitted"]:
        ratio = w["equal_time"]["path_rmse"] / w["rmse"]
        judged(f"equal-time error >= 20x lower than path (whitted {w['config']})", ratio, ratio >= 20.0)

    f = j["fixed_cost"]
    for x in f["rays_vs_intersect"]:  # (32, 1) here: judged only at the sizes
        goal = {(512, 1): 0.85, (1024, 4): 1.0}.get((x["resolution"], x["spp"]))
        judged(f"rays/s at {x['resolution']}^2 {x['spp']} spp >= {goal} x ray_intersect", x["ratio"],
               None if goal is None else x["ratio"] >= goal)
    o = f["own_rays"]
    alone = o["frame_ms"] / o["alone_ms"]
    judged("frame <= 1.3x its own rays traced alone", alone, alone <= 1.3)
    k = f["fit"]["whitted"]["a_ms"] / f["fit"]["path"]["a_ms"]
    judged("fixed cost a <= 2x path's", k, k <= 2.0)
    w = f["warm_small"]
    judged(f"warm {w['resolution']}x{w['resolution']} frame < 10 ms", w["median_ms"],
           (w["median_ms"] < 10.0) if w["resolution"] == 64 else None)
    g = j["gradients"]
    ratio = g["classic"]["backward_s"] / g["classic"]["forward_s"]
    judged(f"backward <= 3x forward (classic scene, max_depth 8, {g['res']}x{g['res']})", ratio, ratio <= 3.0)
    assert not targets, f"targets nobody checked: {list(targets)}"


def test_fixed_cost_fits_its_points_and_counts_the_rays_it_replays(quick):
    _, j, _ = quick
    f = j["fixed_cost"]
    for name in ("whitted", "path", "direct"):
        points = f["fit"][name]["points"]
        assert [p["resolution"] for p in points] == SIZES["fixed_sizes"]
        _, a = np.polyfit([p["rays"] for p in points], [p["median_ms"] for p in points], 1)
        assert f["fit"][name]["a_ms"] == pytest.approx(a, rel=1e-6, abs=1e-9), name
    # whitted counts every ray it casts (more than its pixels); path and direct are fitted per camera ray
    assert all(p["rays"] > p["resolution"] ** 2 for p in f["fit"]["whitted"]["points"])
    assert all(p["rays"] == p["resolution"] ** 2 for p in f["fit"]["path"]["points"])
    o = f["own_rays"]
    assert o["resolution"] == SIZES["fixed_own_res"] and o["depths"] >= 2
    for u in f["lane_utilisation"]:  # a share of the packets' work; a tree has its root and more
        assert 0 < u["loop_16"] <= u["loop_8"] <= 1 and 0 < u["step_16"] <= u["step_8"] <= 1
        assert u["nodes_per_tree"] > 1
    # the replay casts the frame's camera and deeper rays, and a shadow segment from lit hits only
    assert o["resolution"] ** 2 < o["rays_alone"] <= 2 * o["rays_frame"]
    # (a timed ratio, not bounded by 1 at this test's tiny size: the replay's per-depth launches can
    # cost more than the frame's one tree kernel)
    assert o["shadow_share_of_frame"] >= 0 and o["shadow_ms"] == pytest.approx(
        1e3 * o["shadow_share_of_frame"] * o["frame_ms"] / 1e3)
    assert [x["scenes"] for x in f["live_scenes"]["rows"]] == SIZES["fixed_live_counts"]
    assert f["warm_small"]["kernels_launched"] > 0


def test_the_schedules_item_renders_both_schedules_bit_identical_with_the_same_rays(quick):
    r, j, _ = quick
    rows = j["schedule"]["rows"]
    assert [[x["scene"], x["resolution"], x["spp"]] for x in rows] == SIZES["schedule_points"]
    for x in rows:
        assert x["identical"] and x["wavefront"]["rays"] == x["loop"]["rays"] > x["resolution"] ** 2
        assert x["loop"]["kernels_launched"] < x["wavefront"]["kernels_launched"]
        assert x["loop_speedup"] == pytest.approx(x["wavefront"]["median_ms"] / x["loop"]["median_ms"])
    assert "== tree schedules" in r.stdout


def test_plots_are_pngs(quick):
    _, j, folder = quick
    for name in ("scaling.png", "adaptive.png"):
        path = folder / "plots" / name
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5000
    assert sorted(Path(p).name for p in j["plots"]) == ["adaptive.png", "scaling.png"]


def test_unwritable_json_is_a_usage_error(tmp_path):
    r = whitted("bench", "--quick", "--json", tmp_path / "no" / "such" / "bench.json", timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("whitted: error:") and "does not exist" in lines[0]


def test_gradients_item_times_backward_against_forward_and_prb(quick):
    _, data, _ = quick
    g = data["gradients"]
    for case in (g["classic"], g["cornell_box"]["whitted"], g["cornell_box"]["prb"]):
        assert positive(case["forward_s"]) and positive(case["backward_s"])
        assert case["ratio"] == pytest.approx(case["backward_s"] / case["forward_s"])
    assert g["memory"]["backward"]["mode"] == "backward" and positive(g["memory"]["backward"]["peak_rss_mib"])
    assert g["memory"]["backward"]["replay_rays"] >= 32 * 32  # every eye ray's queue entry, at least
    assert g["meets_target"] == (g["classic"]["ratio"] <= g["target_ratio"])
