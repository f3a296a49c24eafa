"""Points and curves: ``UsdGeom.Points`` to Mitsuba analytic spheres, one per point (as Cycles
renders a Blender point cloud), and ``BasisCurves`` to round tubes (Cycles' "3D curves").

A tube follows the curve's centre line, sampled ``STEPS`` times per segment for a Catmull-Rom
cubic (``pinned``: phantom points ``2 P0 - P1`` and ``2 Pn - Pn-1`` make it reach its ends;
``nonperiodic``: it spans P1 .. Pn-1) and through the points for a linear curve; the other cubic
bases (Bezier, B-spline) are named as skipped. Its radius is half the width, interpolated; its ring of
``SIDES`` vertices turns with the curve by parallel transport (no twist), with radial normals. The
ends are open. ``NurbsCurves`` and ``HermiteCurves`` are named as skipped by the driver.

A point's sphere is centred on the point in world space with radius ``width / 2`` times the
transform's scale (``widths`` per vertex or constant; fallback 1, UsdGeom's). A transform that is
not a similarity scales by the cube root of its determinant, with a warning. The spheres take the
prim's bound material (else its displayColor) and are one-sided, as the reader's spheres are.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom

from .specs import MeshSpec, SphereSpec
from .stage import Context, uniform_scale

SIDES = 8  # vertices per ring of a tube
STEPS = 4  # samples per Catmull-Rom segment
MAX_POINTS = 100_000  # each sphere is a Mitsuba shape of its own: beyond this the scene is too slow to build


def point_spheres(ctx: Context, prim: Usd.Prim, matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """World centres (n, 3) and radii (n,) of a Points prim, or None (with a warning) when it has none."""
    points = UsdGeom.Points(prim)
    p = points.GetPointsAttr().Get(ctx.time)
    if p is None or len(p) == 0:
        ctx.warn("points", prim, "Points without points; skipped")
        return None
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    widths = points.GetWidthsAttr().Get(ctx.time)
    w = np.asarray(widths, dtype=np.float64).ravel() if widths is not None and len(widths) else np.ones(1)
    if len(w) not in (1, len(p)):
        ctx.warn("points", prim, f"{len(w)} widths for {len(p)} points; the first width is used for all")
        w = w[:1]
    if len(p) > MAX_POINTS:
        ctx.warn("points", prim, f"{len(p)} points; only the first {MAX_POINTS} are rendered")
        p = p[:MAX_POINTS]
        w = w[:MAX_POINTS] if len(w) > 1 else w
    scale, similar = uniform_scale(matrix)
    if not similar:
        ctx.warn("points", prim, "non-uniform scale on Points: the spheres take the mean scale")
    centres = p @ matrix[:3, :3].T + matrix[:3, 3]
    radii = np.broadcast_to(np.abs(w) / 2 * scale, (len(p),))
    keep = (radii > 0) & np.isfinite(radii) & np.isfinite(centres).all(axis=1)
    if not keep.all():
        ctx.warn("points", prim, f"{int((~keep).sum())} points of zero width or not finite are skipped")
    return centres[keep], radii[keep]


def read_points(reader, prim: Usd.Prim, into: list, origin: Usd.Prim | None) -> None:
    """Append the spheres of a Points prim to ``into`` (the driver's ``_Reader`` gives names,
    materials and transforms, relative to ``origin`` inside a prototype)."""
    ctx = reader.ctx
    matrix = ctx.world(prim) if origin is None else ctx.relative(prim, origin)
    spheres = point_spheres(ctx, prim, matrix)
    if spheres is None:
        return
    material = reader.material_key(reader.material_for(prim) or reader._display(prim, None, False))
    path = str(prim.GetPath())
    for c, r in zip(*spheres, strict=True):
        into.append(SphereSpec(reader.name(path), path, tuple(float(v) for v in c), float(r), material))
    ctx.report.meshes.append(f"{path} (points as spheres: {len(spheres[1])})")


def read_curves(reader, prim: Usd.Prim, into: list, origin: Usd.Prim | None) -> None:
    """Append the tube mesh of a BasisCurves prim to ``into`` (as :func:`read_points`)."""
    ctx = reader.ctx
    matrix = ctx.world(prim) if origin is None else ctx.relative(prim, origin)
    tube = curve_tubes(ctx, prim, matrix)
    if tube is None:
        return
    positions, faces, normals = tube
    material = reader.material_key(reader.material_for(prim) or reader._display(prim, None, False))
    path = str(prim.GetPath())
    into.append(MeshSpec(reader.name(path), path, positions, faces, normals, material=material, double_sided=True))
    ctx.report.meshes.append(f"{path} (curves as tubes: {len(faces)} triangles)")


def curve_tubes(ctx: Context, prim: Usd.Prim, matrix: np.ndarray):
    """(positions, faces, normals) of the tubes of a BasisCurves prim in world space, or None."""
    curves = UsdGeom.BasisCurves(prim)
    p = curves.GetPointsAttr().Get(ctx.time)
    counts = curves.GetCurveVertexCountsAttr().Get(ctx.time)
    if p is None or counts is None or len(p) == 0 or len(counts) == 0:
        ctx.warn("curves", prim, "BasisCurves without points or curveVertexCounts; skipped")
        return None
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    if counts.sum() != len(p) or counts.min() < 2:
        ctx.warn("curves", prim, "curveVertexCounts do not match the points (or a curve has fewer than 2); skipped")
        return None
    widths = curves.GetWidthsAttr().Get(ctx.time)
    w = np.asarray(widths, dtype=np.float64).ravel() if widths is not None and len(widths) else np.ones(1)
    w = np.broadcast_to(w, (len(p),)) if len(w) in (1, len(p)) else np.broadcast_to(w[:1], (len(p),))
    scale, _ = uniform_scale(matrix)
    centre = p @ matrix[:3, :3].T + matrix[:3, 3]
    radius = np.abs(w) / 2 * scale
    kind = str(curves.GetTypeAttr().Get(ctx.time) or "cubic")
    basis = str(curves.GetBasisAttr().Get(ctx.time) or "bezier")
    wrap = str(curves.GetWrapAttr().Get(ctx.time) or "nonperiodic")
    if kind == "cubic" and basis == "catmullRom":
        if wrap == "periodic":
            ctx.warn("curves", prim, "periodic curves are rendered open")
        centre, radius, counts = _catmull_rom(centre, radius, counts, pinned=wrap != "nonperiodic")
        if centre is None:
            ctx.warn("curves", prim, "every Catmull-Rom curve has fewer than 4 points (nonperiodic); skipped")
            return None
    elif kind == "cubic":
        ctx.warn("unsupported", prim, f"BasisCurves of the {basis} basis are not supported; skipped")
        return None
    return _tubes(centre, radius, counts)


def _catmull_rom(p, r, counts, pinned: bool):
    """The centre line sampled STEPS times per segment (and each curve's last point)."""
    start = np.cumsum(counts) - counts
    if pinned:  # segments P_i .. P_i+1 for i = 0 .. n-2, with phantom neighbours at the ends
        seg_counts = counts - 1
        seg_first = np.repeat(start, seg_counts) + (np.arange(seg_counts.sum()) - np.repeat(np.cumsum(seg_counts)
                                                                                          - seg_counts, seg_counts))
    else:  # segments P_i .. P_i+1 for i = 1 .. n-3
        seg_counts = np.maximum(counts - 3, 0)
        if seg_counts.sum() == 0:
            return None, None, None
        seg_first = np.repeat(start + 1, seg_counts) + (np.arange(seg_counts.sum())
                                                        - np.repeat(np.cumsum(seg_counts) - seg_counts, seg_counts))
    curve = np.repeat(np.arange(len(counts)), seg_counts)
    lo, hi = start[curve], start[curve] + counts[curve] - 1
    i1, i2 = seg_first, seg_first + 1
    p1, p2 = p[i1], p[i2]
    p0 = np.where((i1 > lo)[:, None], p[np.maximum(i1 - 1, 0)], 2 * p1 - p2)
    p3 = np.where((i2 < hi)[:, None], p[np.minimum(i2 + 1, len(p) - 1)], 2 * p2 - p1)
    t = (np.arange(STEPS) / STEPS)[None, :, None]
    line = 0.5 * (2 * p1[:, None] + (p2 - p0)[:, None] * t + (2 * p0 - 5 * p1 + 4 * p2 - p3)[:, None] * t**2
                  + (3 * p1 - p0 - 3 * p2 + p3)[:, None] * t**3)
    radius = r[i1][:, None] * (1 - t[..., 0]) + r[i2][:, None] * t[..., 0]
    # Each curve: its segments' samples, then its last point.
    keep = seg_counts > 0
    per_curve = seg_counts[keep] * STEPS + 1
    last = np.cumsum(seg_counts[keep]) - 1  # each curve's last segment
    out_p = np.empty((per_curve.sum(), 3))
    out_r = np.empty(per_curve.sum())
    ends = np.cumsum(per_curve) - 1
    body = np.ones(per_curve.sum(), bool)
    body[ends] = False
    out_p[body], out_r[body] = line.reshape(-1, 3), radius.ravel()
    out_p[ends], out_r[ends] = p2[last], r[i2[last]]
    return out_p, out_r, per_curve


def _tubes(centre: np.ndarray, radius: np.ndarray, counts: np.ndarray):
    """Rings around a polyline per curve (parallel-transported frames), joined into triangles."""
    n = len(centre)
    start = np.cumsum(counts) - counts
    curve = np.repeat(np.arange(len(counts)), counts)
    index = np.arange(n) - start[curve]
    prev = np.where(index > 0, np.arange(n) - 1, np.arange(n))
    nxt = np.where(index < counts[curve] - 1, np.arange(n) + 1, np.arange(n))
    tangent = centre[nxt] - centre[prev]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-30)
    normal = np.empty_like(tangent)
    first = tangent[start]
    ref = np.where((np.abs(first[:, 2]) < 0.9)[:, None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    n0 = np.cross(first, ref)
    normal[start] = n0 / np.linalg.norm(n0, axis=1, keepdims=True)
    for j in range(1, int(counts.max())):  # parallel transport, one step along every curve at once
        at = start[counts > j] + j
        prior = normal[at - 1]
        proj = prior - np.einsum("ij,ij->i", prior, tangent[at])[:, None] * tangent[at]
        length = np.linalg.norm(proj, axis=1, keepdims=True)
        normal[at] = np.where(length > 1e-12, proj / np.maximum(length, 1e-30), prior)
    binormal = np.cross(tangent, normal)
    angle = 2 * np.pi * np.arange(SIDES) / SIDES
    radial = np.cos(angle)[None, :, None] * normal[:, None] + np.sin(angle)[None, :, None] * binormal[:, None]
    positions = centre[:, None] + radius[:, None, None] * radial
    rows = np.flatnonzero(index < counts[curve] - 1)  # a ring with a successor
    k = np.arange(SIDES)
    a, b = rows[:, None] * SIDES + k, rows[:, None] * SIDES + (k + 1) % SIDES
    c, d = a + SIDES, b + SIDES
    # (a, b, d) turns from the normal towards the binormal, about the tangent: outward for T x N = B.
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return (positions.reshape(-1, 3).astype(np.float32), faces.astype(np.uint32),
            radial.reshape(-1, 3).astype(np.float32))
