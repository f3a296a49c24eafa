"""Point clouds to ``UsdGeom.Points`` and hair curves to ``UsdGeom.BasisCurves``: positions and
widths (twice Blender's ``radius``), read with ``foreach_get``; the reader renders each point as a
sphere, as Cycles does, and each curve as a round tube."""

from __future__ import annotations

import numpy as np
from pxr import Gf, UsdGeom, UsdShade, Vt

DEFAULT_RADIUS = 0.01  # a point cloud without a radius attribute (Blender's own default)


def write(stage, path: str, obj, materials) -> bool:
    """Write the evaluated point cloud ``obj`` at ``path``; False when it has no points."""
    cloud = obj.data
    n = len(cloud.points)
    if n == 0:
        return False
    position = np.empty(3 * n, np.float32)
    cloud.attributes["position"].data.foreach_get("vector", position)
    position = position.reshape(-1, 3)
    radius_attr = cloud.attributes.get("radius")
    radius = np.full(n, DEFAULT_RADIUS, np.float32)
    if radius_attr is not None and radius_attr.data_type == "FLOAT" and radius_attr.domain == "POINT":
        radius_attr.data.foreach_get("value", radius)
    points = UsdGeom.Points.Define(stage, path)
    points.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(position))
    points.CreateWidthsAttr(Vt.FloatArray.FromNumpy(2 * radius))
    points.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    reach = position.max(axis=0) + radius.max(), position.min(axis=0) - radius.max()
    points.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, reach[1])), Gf.Vec3f(*map(float, reach[0]))]))
    slot = obj.material_slots[0].material if len(obj.material_slots) else None
    UsdShade.MaterialBindingAPI.Apply(points.GetPrim()).Bind(materials.get(slot))
    return True


def write_curves(stage, path: str, obj, materials, warnings: list[str]) -> bool:
    """Write the evaluated hair curves ``obj`` as ``UsdGeom.BasisCurves`` at ``path``: Catmull-Rom
    (Blender's default curve type; ``pinned``, so that each curve reaches its end points, as in
    Blender), or linear when every curve is a polyline; widths twice the radius (Blender's default
    radius 0.01 where the attribute is absent). False when there are no curves."""
    curves = obj.data
    n_points, n_curves = len(curves.points), len(curves.curves)
    if n_curves == 0:
        return False
    position = np.empty(3 * n_points, np.float32)
    curves.attributes["position"].data.foreach_get("vector", position)
    offsets = np.empty(n_curves + 1, np.int32)
    curves.curve_offset_data.foreach_get("value", offsets)
    radius = np.full(n_points, DEFAULT_RADIUS, np.float32)
    radius_attr = curves.attributes.get("radius")
    if radius_attr is not None and radius_attr.data_type == "FLOAT" and radius_attr.domain == "POINT":
        radius_attr.data.foreach_get("value", radius)
    kind = np.zeros(n_curves, np.int32)  # 0 Catmull-Rom (also where unset), 1 poly, 2 Bezier, 3 NURBS
    kinds = curves.attributes.get("curve_type")
    if kinds is not None and len(kinds.data) == n_curves:
        kinds.data.foreach_get("value", kind)
    usd = UsdGeom.BasisCurves.Define(stage, path)
    if np.all(kind == 1):
        usd.CreateTypeAttr(UsdGeom.Tokens.linear)
    else:
        if np.any(kind >= 2):
            warnings.append(f"object '{obj.original.name_full}': Bezier and NURBS hair curves are written "
                            "through their control points as Catmull-Rom curves")
        usd.CreateTypeAttr(UsdGeom.Tokens.cubic)
        usd.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
        usd.CreateWrapAttr(UsdGeom.Tokens.pinned)
    usd.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.diff(offsets).astype(np.int32)))
    p = position.reshape(-1, 3)
    usd.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(p))
    usd.CreateWidthsAttr(Vt.FloatArray.FromNumpy(2 * radius))
    usd.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    reach = float(radius.max())
    usd.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, p.min(axis=0) - reach)),
                                        Gf.Vec3f(*map(float, p.max(axis=0) + reach))]))
    slot = obj.material_slots[0].material if len(obj.material_slots) else None
    UsdShade.MaterialBindingAPI.Apply(usd.GetPrim()).Bind(materials.get(slot))
    return True
