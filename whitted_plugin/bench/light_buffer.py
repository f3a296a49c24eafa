"""The light buffer (:mod:`whitted_plugin.integrators.light_buffer`) measured where it could pay.

Three figures per scene, the buffer on and off, in one process, alternated, medians:

* ``shadow``: the shadow segments of one frame alone: every hit of the frame's ray tree (the
  wavefront's queues, as :func:`.fixed_cost._recorded_rays` captures them) that faces the scene's
  point light, one segment to it through the scene's ``ray_test`` (off) or through the buffer (on,
  its cells filled by the previous repetition: the steady state of repeated frames). With the cached
  hits' share of the blocked segments.
* ``frames``: ``frames`` successive renders of the same view (a viewport's or a still-light
  animation's frames), the first one (which only fills the cells) apart from the rest.
* ``adaptive``: the classic scene with ``aa = adaptive``: one frame's refinement levels are traces of
  their own, so level ``l + 1`` reuses level ``l``'s cells within the frame.

Scenes: the classic one (a few spheres and a floor: Embree's test is already cheap) and a dense
opaque mesh (the meshes item's UV sphere, diffuse, casting its shadow on the floor; opaque shadows).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from .common import classic_scene, render, sync
from .fixed_cost import _recorded_rays
from .meshes import mesh_scene, uv_sphere, write_ply

LAMP = [0.55, 2.4, 3.0]


def buffered(scene: mi.Scene, on: bool = True) -> mi.Scene:
    """``scene`` with its integrator's light buffer on (``WhittedIntegrator.light_buffer``: no setting,
    as it measured slower everywhere), set before its first render builds the light table."""
    scene.integrator().light_buffer = on
    return scene


def _mesh(resolution: int, triangles: int, folder: Path, **integrator) -> mi.Scene:
    """The meshes item's scene with an opaque diffuse UV sphere of ``triangles`` and opaque shadows."""
    ply = folder / f"sphere_{triangles}.ply"
    if not ply.exists():
        write_ply(ply, *uv_sphere(triangles))
    d = mesh_scene(ply, resolution, 1)
    d["integrator"].update({"shadows": "opaque", **integrator})
    d["ball"]["bsdf"] = {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": [0.2, 0.6, 0.3]}}
    d["lamp"]["position"] = LAMP  # low behind the ball: its shadow covers most of the floor in view
    return mi.load_dict(d)


def _alternated(fns: dict, repeats: int) -> dict:
    """Each of ``fns`` (name: work that syncs) called ``repeats`` times, in turn; the seconds of each."""
    out = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[name].append(time.perf_counter() - t0)
    return out


def _ms(seconds: list[float]) -> float:
    return 1e3 * float(np.median(seconds))


def _joined(arrays: list):
    """Arrays of one type (floats or 3-vectors) end to end."""
    if dr.depth_v(arrays[0]) == 1:
        return dr.concat(arrays)
    return type(arrays[0])(*(dr.concat([a[c] for a in arrays]) for c in range(3)))


def shadow_segments(scene: mi.Scene, repeats: int) -> dict:
    """The frame's shadow segments alone, as one batch: ``ray_test`` against the buffer (see the module
    docstring); the buffer's cells filled by the run before (a repeated frame's steady state)."""
    from ..integrators.light_buffer import LightBuffer
    from ..integrators.lights import build_light_table

    light = next(e for e in scene.emitters() if mi.has_flag(e.flags(), mi.EmitterFlags.DeltaPosition))
    parts = []
    for o, d, maxt in _recorded_rays(scene):
        si = scene.ray_intersect(mi.Ray3f(o, d, maxt, 0.0, mi.Color0f()))
        ds, _ = light.sample_direction(si, mi.Point2f(0.5), si.is_valid())
        lit = si.is_valid() & (mi.Frame3f.cos_theta(si.wi) > 0) & (dr.dot(si.sh_frame.n, ds.d) > 0)
        ray = si.spawn_ray_to(ds.p)
        keep = dr.compress(lit)
        parts.append([dr.gather(type(v), v, keep) for v in (ray.o, ray.d, ray.maxt, si.p, ds.p, ds.d)])
    o, d, maxt, p, light_p, light_d = (_joined([part[i] for part in parts]) for i in range(6))
    n = dr.width(o)
    ray = mi.Ray3f(o, d, maxt, 0.0, mi.Color0f())
    si, ds = dr.zeros(mi.SurfaceInteraction3f, n), dr.zeros(mi.DirectionSample3f, n)
    si.p, ds.p, ds.d = p, light_p, light_d
    active = dr.full(mi.Bool, True, n)
    dr.eval(ray, si.p, ds.p, ds.d, active)
    buffer = LightBuffer(build_light_table([light], 1, False))
    k, result = mi.UInt32(0), {}

    def plain():
        dr.eval(scene.ray_test(ray, active))
        sync()

    def buffered():
        buffer.begin(scene)
        result["test"] = buffer.test(scene, si, ds, ray, k, active)
        dr.eval(result["test"], buffer.write)
        sync()

    plain(), buffered(), buffered()  # warm: kernels compiled, then the cells filled
    times = _alternated({"off": plain, "on": buffered}, repeats)
    cached, found = (int(dr.count(m)[0]) for m in result["test"])
    return {"segments": n, "blocked": cached + found, "cached": cached, "cached_share": cached / max(1, cached + found),
            "off_ms": _ms(times["off"]), "on_ms": _ms(times["on"]), "on_vs_off": _ms(times["on"]) / _ms(times["off"])}


def frames(make, count: int, rounds: int) -> dict:
    """``count`` successive frames of the same view with the buffer off and on (``make(light_buffer)``
    gives the scene), ``rounds`` times alternated: the first frame (cold cells) and the median of the
    rest; whether every image was the same bit for bit."""
    scenes = {"off": make(False), "on": make(True)}
    first = {name: [] for name in scenes}
    rest = {name: [] for name in scenes}
    same = True
    for s in scenes.values():  # warm: kernels compiled, frozen recordings made
        render(s, 1), render(s, 1)
    for _ in range(rounds):
        images = {}
        for name, s in scenes.items():
            buffer = s.integrator().light_table(s).buffer
            if buffer is not None:  # empty cells: the frames start cold, as a new view's do
                buffer.clear()
            times = []
            for _ in range(count):
                t0 = time.perf_counter()
                image = render(s, 1)
                times.append(time.perf_counter() - t0)
            images[name] = np.array(image)
            first[name].append(times[0])
            rest[name].extend(times[1:])
        same &= bool(np.array_equal(images["off"], images["on"]))
    out = {"frames": count, "rounds": rounds, "identical": same}
    for name in scenes:
        out[f"{name}_first_ms"] = _ms(first[name])
        out[f"{name}_ms"] = _ms(rest[name])
    out["on_vs_off"] = out["on_ms"] / out["off_ms"]
    return out


def measure(res: int = 256, triangles: int = 200_000, count: int = 10, rounds: int = 3, repeats: int = 7) -> dict:
    """Every figure of this item (see the module docstring) at ``res`` x ``res``, 1 spp."""
    t0 = time.perf_counter()
    out = {"resolution": res, "spp": 1, "triangles": triangles}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cases = {
            "classic": lambda on: buffered(classic_scene((res, res), shadows="opaque"), on),
            "mesh": lambda on: buffered(_mesh(res, triangles, folder), on),
        }
        for name, make in cases.items():
            out[name] = {"shadow": shadow_segments(make(False), repeats), "frames": frames(make, count, rounds)}
        out["classic"]["adaptive"] = frames(
            lambda on: buffered(classic_scene((res, res), shadows="opaque", aa="adaptive"), on), 2, rounds)
    out["seconds"] = time.perf_counter() - t0
    return out


def table_rows(result: dict) -> list[tuple[str, str]]:
    """The item's lines of the bench's table, as (name, value) pairs."""
    rows = []
    for name in ("classic", "mesh"):
        x = result[name]
        s, f = x["shadow"], x["frames"]
        rows.append((f"{name}: shadow segments alone, off / on",
                     f"{s['off_ms']:.2f} / {s['on_ms']:.2f} ms ({s['on_vs_off']:.2f}x) for {s['segments']:,} "
                     f"segments, {s['blocked']:,} blocked, {100 * s['cached_share']:.0f} % of those by the cached "
                     "occluder"))
        rows.append((f"{name}: {f['frames']} frames of one view, off / on",
                     f"first {f['off_first_ms']:.1f} / {f['on_first_ms']:.1f} ms, then {f['off_ms']:.1f} / "
                     f"{f['on_ms']:.1f} ms ({f['on_vs_off']:.2f}x), "
                     f"{'bit-identical' if f['identical'] else 'DIFFERENT'}"))
    a = result["classic"]["adaptive"]
    rows.append(("classic, aa = adaptive (levels reuse the cells), off / on",
                 f"{a['off_ms']:.1f} / {a['on_ms']:.1f} ms ({a['on_vs_off']:.2f}x), "
                 f"{'bit-identical' if a['identical'] else 'DIFFERENT'}"))
    return rows
