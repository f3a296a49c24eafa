"""The bench's verdicts on the issue's targets, and the table it prints."""

from __future__ import annotations

from .adaptive import PRIMARY_TARGET
from .memory import TARGET_GIB

RAYS_TARGET = 0.60
LATENCY_TARGET_S = 1.0
EQUAL_TIME_TARGET = 20.0
# The fixed cost per frame (issue 14): rays/s against ray_intersect per (resolution, spp), the frame
# against its own rays alone, the fixed cost against path's, a warm 64 x 64 frame.
RATIO_TARGETS = {(512, 1): 0.85, (1024, 4): 1.0}
ALONE_TARGET = 1.3
A_VS_PATH_TARGET = 2.0
SMALL_FRAME_TARGET_MS = 10.0


def _verdict(met: bool | None) -> str:
    return "n/a" if met is None else ("met" if met else "NOT met")


def targets(r: dict) -> list[dict]:
    """Each target of the issue with the measured value and whether it is met (None: not judged)."""
    out = []
    t = r["throughput"]
    ratio = t["ratio_to_ray_intersect"]
    out.append({"target": "rays/s >= 60 % of ray_intersect (classic scene)", "value": ratio,
                "shown": f"{100 * ratio:.0f} %", "met": ratio >= RAYS_TARGET})
    d = r["scaling"]["max_depth"]
    out.append({"target": "compile time at most linear in max_depth", "value": d["slope_compile_vs_depth"],
                "shown": f"slope {d['slope_compile_vs_depth']:.2f}, x{d['compile_growth']:.2f} for "
                         f"x{d['depth_growth']:.0f} depth", "met": d["at_most_linear"]})
    lat = r["scaling"]["latency"]
    w = lat["warm"]["first_render_s"]
    out.append({"target": f"warm first-render latency {lat['resolution'][0]}x{lat['resolution'][1]} < 1 s",
                "value": w, "shown": f"{w:.2f} s", "met": w < LATENCY_TARGET_S and lat["resolution"] == [512, 512]})
    for row in r["adaptive"]["rows"][1:]:
        out.append({"target": f"{row['config']}: <= 35 % primary rays of grid 4x4 at <= its error",
                    "value": row["primary_vs_grid"],
                    "shown": f"{100 * row['primary_vs_grid']:.0f} % rays, error x{row['rmse_vs_grid']:.2f}",
                    "met": row["meets_target"]})
    for more in r["adaptive"].get("more", []):
        res = more["resolution"][0]
        for row in more["rows"][1:]:
            out.append({"target": f"{row['config']} at {res}^2: <= 35 % primary rays of grid 4x4 at <= its error",
                        "value": row["primary_vs_grid"],
                        "shown": f"{100 * row['primary_vs_grid']:.0f} % rays, error x{row['rmse_vs_grid']:.2f}",
                        "met": row["meets_target"]})
    f = r.get("fixed_cost")
    if f:
        for x in f["rays_vs_intersect"]:
            goal = RATIO_TARGETS.get((x["resolution"], x["spp"]))
            out.append({"target": f"rays/s at {x['resolution']}^2 {x['spp']} spp >= {goal} x ray_intersect",
                        "value": x["ratio"], "shown": f"{x['ratio']:.2f}",
                        "met": None if goal is None else x["ratio"] >= goal})
        o = f["own_rays"]
        out.append({"target": f"frame <= {ALONE_TARGET}x its own rays traced alone", "value": o["frame_vs_alone"],
                    "shown": f"{o['frame_vs_alone']:.2f}x", "met": o["frame_vs_alone"] <= ALONE_TARGET})
        k = f["fit"]["a_vs_path"]
        out.append({"target": f"fixed cost a <= {A_VS_PATH_TARGET:.0f}x path's", "value": k, "shown": f"{k:.1f}x",
                    "met": k <= A_VS_PATH_TARGET})
        w, res = f["warm_small"]["median_ms"], f["warm_small"]["resolution"]
        out.append({"target": f"warm {res}x{res} frame < {SMALL_FRAME_TARGET_MS:.0f} ms", "value": w,
                    "shown": f"{w:.1f} ms", "met": (w < SMALL_FRAME_TARGET_MS) if res == 64 else None})
    m = r["memory"]
    out.append({"target": f"3840x2160 16 spp within {TARGET_GIB:.0f} GiB peak RSS", "value": m["peak_rss_gib"],
                "shown": f"{m['peak_rss_gib']:.2f} GiB ({m['measured']})",
                "met": (m["peak_rss_gib"] <= TARGET_GIB) if m["is_target_render"] else None})
    for row in r["vs_path"]["whitted"]:
        ratio = row["equal_time"]["error_ratio"]
        out.append({"target": f"equal-time error >= 20x lower than path (whitted {row['config']})", "value": ratio,
                    "shown": f"{ratio:.1f}x", "met": ratio >= EQUAL_TIME_TARGET})
    g = r.get("gradients")
    if g is not None:
        c = g["classic"]
        out.append({"target": f"backward <= {g['target_ratio']:.0f}x forward (classic scene, max_depth 8, "
                              f"{g['res']}x{g['res']})", "value": c["ratio"],
                    "shown": f"x{c['ratio']:.1f} ({c['backward_s']:.2f} s / {c['forward_s']:.2f} s); Cornell box "
                             f"x{g['cornell_box']['whitted']['ratio']:.1f}, backward "
                             f"x{g['cornell_box']['whitted_backward_over_prb_backward']:.1f} prb's; peak memory "
                             f"backward x{g['memory']['backward_over_forward']:.2f} forward",
                    "met": g["meets_target"]})
    return out


def _m(rate: float) -> str:
    return f"{rate / 1e6:.1f} M/s"


def table(r: dict) -> str:
    """The bench as a plain-text table: one line per figure, targets with their verdict."""
    lines: list[tuple[str, str]] = []

    def row(name: str, value: str) -> None:
        lines.append((name, value))

    def head(title: str) -> None:
        lines.append(("", ""))
        lines.append((f"== {title}", ""))

    mc, v = r["machine"], r["versions"]
    row("machine", f"{mc['cpu']}, {mc['cores']} cores, {mc['ram_gib']:.1f} GiB RAM")
    row("variant / versions", f"{r['variant']}; mitsuba {v['mitsuba']}, drjit {v['drjit']}, python {v['python']}, "
                              f"whitted_plugin {v['whitted_plugin']}, LLVM {v['llvm']}")
    row("mode", f"{r['mode']} ({r['seconds']:.0f} s)")

    head("1. limit: Embree through Mitsuba, camera rays (best run)")
    for name, lim in r["limit"].items():
        row(f"{name} ({lim['rays']:,} rays, {lim['resolution'][0]}x{lim['resolution'][1]} x {lim['spp']} spp)",
            f"intersect {_m(lim['ray_intersect']['rays_per_s'])}, preliminary "
            f"{_m(lim['ray_intersect_preliminary']['rays_per_s'])}, test {_m(lim['ray_test']['rays_per_s'])}"
            + ("" if lim["sane"] else "  (SUSPICIOUS: test/intersect out of range)"))

    t = r["throughput"]
    head(f"2. whitted, classic scene {t['resolution'][0]}x{t['resolution'][1]}, {t['spp']} spp ({t['aa']})")
    row("time (median / min)", f"{t['median_s']:.3f} s / {t['min_s']:.3f} s, {t['passes']} pass(es)")
    row("rays cast (incl. shadow rays)", f"{t['rays']:,} ({t['rays_per_primary']:.2f} per primary ray)")
    ratio = t["ratio_to_ray_intersect"]
    row("rays/s (best run); ratio to ray_intersect",
        f"{_m(t['rays_per_s'])}; {100 * ratio:.0f} % (target >= 60 %: {_verdict(ratio >= RAYS_TARGET)})")
    row("kernels per render", f"{t['kernels']['launched']} launches, {t['kernels']['execution_ms']:.0f} ms executing")

    p = r["vs_path"]
    head(f"3. against Mitsuba path, Whitted-equivalent scene {p['resolution'][0]}^2 (reference: whitted grid 16x16)")
    row("path error fit", f"rmse = {p['path']['error_fit_c']:.3g} / sqrt(spp) (measured slope "
                          f"{p['path']['error_slope_measured']:.2f}); t = {p['path']['time_fit']['a_s']:.3f} s + "
                          f"{1e3 * p['path']['time_fit']['b_s_per_spp']:.3f} ms x spp")
    for w in p["whitted"]:
        eq, se = w["equal_time"], w["same_error"]
        row(f"whitted {w['config']}", f"{w['median_s']:.3f} s, rmse {w['rmse']:.2e}")
        row("  path at equal time", f"{eq['path_spp']} spp, {eq['path_s']:.3f} s, rmse {eq['path_rmse']:.2e}: "
                                    f"error ratio {eq['error_ratio']:.1f}x (target >= 20x: "
                                    f"{_verdict(eq['error_ratio'] >= EQUAL_TIME_TARGET)})")
        row("  path to whitted's error", f"{se['path_spp']:.0f} spp, {se['path_s']:.2f} s = {se['time_ratio']:.1f}x "
                                         f"whitted's time" + (" (extrapolated)" if se["extrapolated"] else ""))

    s = r["scaling"]
    res = s["resolution"]
    head(f"4. scaling (classic scene, {res['spp']} spp; first render's compile shown apart)")
    for x in res["rows"]:
        row(f"resolution {x['resolution']}^2",
            f"{x['median_s']:.3f} s warm ({x['ns_per_sample']:.0f} ns/sample), "
            f"first {x['first_s']:.3f} s incl. {x['first_compile_ms']:.0f} ms compile")
    row("  time vs pixels (log-log slope)", f"{res['slope_time_vs_pixels']:.2f}")
    tri = s["triangles"]
    for x in tri["rows"]:
        row(f"triangles {x['triangles']:,} ({tri['resolution'][0]}^2, {tri['spp']} spp)",
            f"{x['median_s']:.3f} s warm, {_m(x['rays_per_s'])} (intersect limit {_m(x['ray_intersect_rays_per_s'])}),"
            f" load+BVH {x['load_and_bvh_s']:.2f} s")
    row("  time vs triangles (log-log slope)", f"{tri['slope_time_vs_triangles']:.3f}: "
                                                f"{'sub-linear' if tri['sub_linear'] else 'NOT sub-linear'}")
    row("  note", tri["note"])
    dep = s["max_depth"]
    for x in dep["rows"]:
        row(f"max_depth {x['max_depth']} ({dep['resolution'][0]}^2, cold cache)",
            f"compile {x['compile_ms']:.0f} ms ({x['kernels_compiled']} kernels), first {x['cold_first_s']:.2f} s, "
            f"warm {x['warm_s']:.3f} s")
    row("  compile vs max_depth (log-log slope)", f"{dep['slope_compile_vs_depth']:.2f} (target at most linear: "
                                                   f"{_verdict(dep['at_most_linear'])})")
    lat = s["latency"]
    row(f"first-render latency {lat['resolution'][0]}^2 {lat['spp']} spp, cold cache",
        f"{lat['cold']['first_render_s']:.2f} s ({lat['cold']['kernels_compiled']} kernels compiled)")
    runs = ", ".join(f"{x['first_render_s']:.2f} s/{x['kernels_compiled']}" for x in lat["warm_runs"])
    warm_s = lat["warm"]["first_render_s"]
    row("first-render latency, warm cache (median process)",
        f"{warm_s:.2f} s (target < 1 s: {_verdict(warm_s < LATENCY_TARGET_S)}); "
        f"processes (s/kernels compiled): {runs}")
    row("  a second seed in the warm process", f"{lat['new_seed']['seconds']:.2f} s, "
                                               f"{lat['new_seed']['kernels_compiled']} kernels recompiled")
    nr = lat["new_resolution"]
    row(f"  warm cache, unseen resolution {nr['resolution'][0]}^2", f"{nr['first_render_s']:.2f} s, "
                                                                   f"{nr['kernels_compiled']} kernels recompiled")

    f = r.get("fixed_cost")
    if f:
        head("fixed cost per frame, classic scene, 1 spp (fit t = a + b x rays; path, direct: camera rays)")
        for name in ("whitted", "path", "direct"):
            x = f["fit"][name]
            points = ", ".join(f"{p['resolution']}^2 {p['median_ms']:.1f} ms" for p in x["points"])
            row(f"{name}: a, 1/b", f"{x['a_ms']:.1f} ms, {_m(x['rays_per_s_marginal'])} ({points})")
        row("  whitted's a against path's", f"{f['fit']['a_vs_path']:.1f}x")
        w = f["warm_small"]
        row(f"warm {w['resolution']}x{w['resolution']} frame",
            f"{w['median_ms']:.1f} ms, {w['kernels_launched']} kernel launches ({w['kernel_execution_ms']:.1f} ms "
            f"executing), {w.get('main_thread_cpu_ms', float('nan')):.1f} ms CPU in the Python thread")
        live = f["live_scenes"]["rows"]
        row(f"  with {' / '.join(str(x['scenes']) for x in live)} scenes alive",
            " / ".join(f"{x['median_ms']:.1f} ms" for x in live))
        o = f["own_rays"]
        row(f"frame against its own rays alone ({o['resolution']}^2)",
            f"{o['frame_ms']:.1f} ms against {o['alone_ms']:.1f} ms = {o['frame_vs_alone']:.2f}x "
            f"({o['rays_frame']:,} rays cast, {o['rays_alone']:,} replayed; per ray {o['per_ray_vs_alone']:.2f}x; "
            f"{o.get('intersector', 'embree')})")
        row("  shadow segments alone (a light buffer saves at most this)",
            f"{o['shadow_ms']:.1f} ms = {100 * o['shadow_share_of_frame']:.0f} % of the frame")
        for x in f["rays_vs_intersect"]:
            row(f"rays/s at {x['resolution']}^2 {x['spp']} spp (best run)",
                f"{_m(x['rays_per_s'])} against ray_intersect {_m(x['ray_intersect_rays_per_s'])}: {x['ratio']:.2f}"
                f" ({x.get('intersector', 'embree')})")
            if "embree_rays_per_s" in x:
                row("  the same frame through Embree; the small-scene tracer's own ray_intersect",
                    f"{_m(x['embree_rays_per_s'])}: {x['embree_ratio']:.2f}; {_m(x['own_intersect_rays_per_s'])} "
                    f"(the frame {x['ratio_to_own_intersect']:.2f} of it)")
        for x in f.get("lane_utilisation", []):
            row(f"  tree walk's packets busy at {x['resolution']}^2 {x['spp']} spp",
                f"{100 * x['step_16']:.0f} % of 16 lanes ({100 * x['loop_16']:.0f} % in the loop; 8 lanes: "
                f"{100 * x['step_8']:.0f} %), {x['nodes_per_tree']:.2f} nodes per tree")

    a = r["adaptive"]
    head(f"5. adaptive against grid 4x4, classic scene {a['resolution'][0]}^2 (reference: grid 16x16)")
    for x in a["rows"]:
        extra = "" if x["config"] == "grid 4x4" else (
            f"; {100 * x['primary_vs_grid']:.0f} % of grid's primary rays, error x{x['rmse_vs_grid']:.2f} "
            f"(target <= {100 * PRIMARY_TARGET:.0f} % at <= error: {_verdict(x['meets_target'])})")
        row(x["config"], f"{x['primary']:,} primary ({x['primary_per_pixel']:.2f}/px), rmse {x['rmse']:.2e}, "
                         f"{x['median_s']:.3f} s" + extra)

    for more in a.get("more", []):
        for x in more["rows"][1:]:
            row(f"  {x['config']} at {more['resolution'][0]}^2",
                f"{x['primary']:,} primary, {100 * x['primary_vs_grid']:.0f} % of grid's, "
                f"error x{x['rmse_vs_grid']:.2f}")

    m = r["memory"]
    head("6. peak memory (fresh process, default budget)")
    row(m["measured"], f"peak RSS {m['peak_rss_mib']:.0f} MiB = {m['peak_rss_gib']:.2f} GiB, {m['passes']} passes, "
                       f"{m['seconds']:.1f} s; RSS after pass 1 {m['rss_after_first_pass_mib']:.0f} MiB")
    row("  target 3840x2160 16 spp <= 3 GiB", _verdict((m["peak_rss_gib"] <= TARGET_GIB)
                                                       if m["is_target_render"] else None)
        + ("" if m["is_target_render"] else " (quick mode measures a smaller render)"))

    pi = r.get("instancers")
    if pi:
        w, h = pi["resolution"]
        head(f"7. point instancers of a {pi['prototype']} prototype, USD file to first image at {w}x{h}, "
             f"{pi['spp']} spp")
        for x in pi["rows"]:
            verdict = "" if x["target_s"] is None else (
                f" (target < {x['target_s']:.0f} s, < {pi['target_gib']:.0f} GB: {_verdict(x['meets_target'])})")
            row(f"{x['count']:,} points, {x['representation']}",
                f"{x['seconds']:.2f} s = read {x['read_s']:.2f} + build {x['build_s']:.2f} + load {x['load_s']:.2f} + "
                f"render {x['first_render_s']:.2f} (warm {x['warm_render_s']:.2f}); {x['shapes']} Mitsuba "
                f"shape{'' if x['shapes'] == 1 else 's'}; "
                f"peak RSS {x['peak_rss_mib']:.0f} MiB" + verdict)
        if pi["slope_time_vs_count"] is not None:
            row("  time vs points, flattened (log-log slope)", f"{pi['slope_time_vs_count']:.2f}")

    d = r.get("distributed")
    if d:
        w, h = d["resolution"]
        head(f"8. a {d['frames']}-frame animation at {w}x{h} ({d['aa']}) on local Dask workers, one task per frame")
        for n, x in d["runs"].items():
            row(f"{n} worker{'s' if n != '1' else ''}", f"{x['seconds']:.2f} s, {x['frames_per_s']:.1f} frames/s, "
                                                        f"{x['render_s_per_frame']:.3f} s rendering a frame")
        row("  speed-up of 2 workers against 1", f"x{d['speedup_2_vs_1']:.2f}")
        row("  per task: scheduler round trip; scene load on a warm worker",
            f"{1000 * d['round_trip_s']:.1f} ms; {1000 * d['scene_load_warm_s']:.0f} ms")

    b = r.get("blender_export")
    if b:
        head("9. a heavy Blender mesh through the add-on's writer and the reader, ready to trace")
        if "skipped" in b:
            row("skipped", b["skipped"])
        for fmt in ("usdc", "usda"):
            x = b.get(fmt)
            if x:
                row(f"{b['triangles']:,} triangles, {fmt} ({x['file_mb']:.0f} MB)",
                    f"export {x['export_seconds']:.2f} s + load {x['load_seconds']:.2f} s = ready in "
                    f"{x['ready_seconds']:.2f} s; render {x['render_seconds']:.2f} s")

    if r.get("lens_time"):
        from .lens_time import table_rows

        head(f"lens and time: depth of field and motion blur against path, {r['lens_time']['resolution'][0]}^2")
        for name, value in table_rows(r["lens_time"]):
            row(name, value)

    if r.get("glossy"):
        from .glossy import table_rows as glossy_rows

        g = r["glossy"]
        head(f"glossy rays: cost against error, and path at equal time, {g['resolution'][0]}x{g['resolution'][1]}")
        for name, value in glossy_rows(g):
            row(name, value)

    if r.get("schedule"):
        from .schedule import table_rows as schedule_rows

        head("tree schedules: wavefront against loop (median ms, rays/s against ray_intersect, best runs)")
        for name, value in schedule_rows(r["schedule"]):
            row(name, value)

    if r.get("light_buffer"):
        from .light_buffer import table_rows as light_buffer_rows

        lb = r["light_buffer"]
        head(f"light buffer (last occluder per light and cell, opaque shadows), {lb['resolution']}^2 1 spp, "
             f"medians of alternated runs")
        for name, value in light_buffer_rows(lb):
            row(name, value)

    head("targets")
    for tg in r["targets"]:
        row(tg["target"], f"{tg['shown']}: {_verdict(tg['met'])}")

    width = min(70, max(len(n) for n, _ in lines))
    return "\n".join(f"{n:<{width}}  {v}".rstrip() if not n.startswith("==") else n for n, v in lines).strip("\n")
