"""Motion over the camera's shutter: the moving gprims read at other times of the stage.

The shutter is the camera's ``shutter:open`` .. ``shutter:close``, in time codes relative to the
frame (:func:`.camera.shutter`). A top-level gprim moves when its transform (or an ancestor's) or a
Mesh's ``points`` / a Sphere's ``radius`` is time-sampled and differs inside that interval. It is
read again at knot times: the shutter's ends, every authored time sample between them and, for a
moving transform, 16 equal steps (so that the renderer's linear interpolation between knots
follows a rotation to within about 1 - cos(angle / 32)). A rigid move of a mesh is its frame
vertices carried by ``W(t) W(frame)^-1``; a deforming mesh is triangulated again (its vertex
count must not change); an analytic sphere gets its centre and radius. The result is plain data
(:class:`MotionSpec`): for each moving shape the Mitsuba scene parameters (``NAME.to_world``,
``NAME.vertex_positions``, ``NAME.vertex_normals``) at shutter fractions ``u`` in [0, 1], which
:func:`whitted_plugin.integrators.motion.attach` gives the integrator.

A moving camera (its transform or an ancestor's time-sampled) gets the track ``sensor.to_world``:
its Mitsuba frame at the same knots (16 steps), so each time stratum's camera rays leave from the
camera at that stratum's time. A moving light is read again at the same knots too: an emissive
shape's ``to_world`` (a sphere light's centre and radius), a spot's or a dome's ``to_world``, a
point light's ``position``, a distant light's frame (``to_world`` whose +Z is its direction). Not
blurred (a warning each): the panoramic camera's motion, and motion inside instances and point
instancers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdLux

from . import geometry as geo
from .diagnostics import Report
from .lights import translate_light
from .specs import InstanceSpec, LightSpec, MeshSpec, PointInstancerSpec, SphereSpec
from .stage import Context

TRANSFORM_STEPS = 16
SENSOR_KEY = "sensor.to_world"  # the builder's sensor is the scene dictionary's "sensor"


@dataclass
class MotionTrack:
    """One moving scene parameter: its Mitsuba ``key``, the ``prim`` it comes from, its ``values`` at
    the increasing shutter fractions ``times``."""

    key: str
    prim: str
    times: np.ndarray
    values: np.ndarray


@dataclass
class MotionSpec:
    """What moves while the shutter is open (``shutter`` relative to the frame, time codes)."""

    shutter: tuple[float, float]
    tracks: list[MotionTrack] = field(default_factory=list)

    @property
    def prims(self) -> list[str]:
        """The moving prims, in stage order."""
        return list(dict.fromkeys(t.prim for t in self.tracks))

    def to_json(self) -> dict:
        return {"shutter": list(self.shutter), "prims": self.prims,
                "tracks": [{"key": t.key, "knots": len(t.times)} for t in self.tracks]}


def read_motion(ctx: Context, shutter: tuple[float, float], items: list, camera: Usd.Prim | None,
                uv_set: Callable[[Usd.Prim], str],
                camera_at: Callable[[Context], np.ndarray] | None = None) -> MotionSpec | None:
    """The motion of the stage's top-level gprims and of the camera over ``shutter`` (None when
    nothing moves or the shutter does not open). ``uv_set(prim)`` names the st primvar the prim's
    material reads (a deforming mesh is triangulated again exactly as the reader did);
    ``camera_at(ctx)`` is the camera's Mitsuba ``to_world`` at a context's time (None: its motion
    cannot be followed)."""
    if not shutter[1] > shutter[0] or ctx.time.IsDefault():
        return None
    frame = float(ctx.time.GetValue())
    t0, t1 = frame + shutter[0], frame + shutter[1]
    stage = ctx.stage
    tracks: list[MotionTrack] = []
    if camera is not None and _transform_varies(camera):
        if camera_at is None:
            ctx.warn("motion", camera, "camera motion is not blurred: the camera stays where it is at the frame")
        else:
            tracks += _camera_tracks(ctx, camera, t0, t1, camera_at)
    for item in items:
        prim = stage.GetPrimAtPath(item.prim) if getattr(item, "prim", None) else None
        if not prim:
            continue
        if isinstance(item, (InstanceSpec, PointInstancerSpec)):
            if _transform_varies(prim):
                ctx.warn("motion", prim, "motion of instances and point instancers is not blurred")
            continue
        if prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase):
            if isinstance(item, LightSpec) and _transform_varies(prim):
                tracks += _light_tracks(ctx, item, prim, t0, t1)
            continue
        if isinstance(item, (MeshSpec, SphereSpec)):
            tracks += _shape_tracks(ctx, item, prim, t0, t1, uv_set)
    return MotionSpec(shutter, tracks) if tracks else None


def _transform_varies(prim: Usd.Prim) -> bool:
    p = prim
    while p and not p.IsPseudoRoot():
        x = UsdGeom.Xformable(p)
        if x and x.TransformMightBeTimeVarying():
            return True
        p = p.GetParent()
    return False


def _xform_attrs(prim: Usd.Prim) -> list[Usd.Attribute]:
    out, p = [], prim
    while p and not p.IsPseudoRoot():
        x = UsdGeom.Xformable(p)
        if x:
            out += [op.GetAttr() for op in x.GetOrderedXformOps()]
        p = p.GetParent()
    return out


def _knots(attrs: list[Usd.Attribute], t0: float, t1: float, steps: int) -> np.ndarray:
    times = {t0, t1, *np.linspace(t0, t1, steps + 1).tolist()} if steps else {t0, t1}
    interval = Gf.Interval(t0, t1)
    for a in attrs:
        times.update(t for t in a.GetTimeSamplesInInterval(interval) if t0 < t < t1)
    return np.array(sorted(times))


def _shape_tracks(ctx: Context, item, prim: Usd.Prim, t0: float, t1: float, uv_set) -> list[MotionTrack]:
    moves = _transform_varies(prim)
    shape_attrs = [a for a in (prim.GetAttribute("points"), prim.GetAttribute("radius")) if a]
    deforms = any(a.ValueMightBeTimeVarying() for a in shape_attrs)
    if not (moves or deforms):
        return []
    knots = _knots(_xform_attrs(prim) + shape_attrs, t0, t1, TRANSFORM_STEPS if moves else 0)
    path = str(prim.GetPath())
    at = [Context(ctx.path, ctx.stage, Usd.TimeCode(float(t)), ctx.meters_per_unit, ctx.up_axis, Report(str(ctx.path)))
          for t in knots]
    u = (knots - t0) / (t1 - t0)
    if isinstance(item, SphereSpec):
        values = []
        for c in at:
            d = geo.sphere_dict(c, prim, c.world(prim))
            if d is None:
                ctx.warn("motion", prim, "the sphere's transform stops being a similarity in the shutter; not blurred")
                return []
            m = np.diag([d["radius"]] * 3 + [1.0])
            m[:3, 3] = d["center"]
            values.append(m)
        return _changing([MotionTrack(f"{item.name}.to_world", path, u, np.array(values))])
    if deforms and prim.IsA(UsdGeom.Mesh):
        parts = [_mesh_part(c, prim, item, uv_set) for c in at]
        if any(p is None for p in parts):
            ctx.warn("motion", prim, "the mesh's topology changes in the shutter; not blurred")
            return []
        positions = np.array([p.positions for p in parts])
        normals = None if item.normals is None else np.array([p.normals for p in parts])
    else:  # a rigid move: the frame's vertices carried along
        inv = np.linalg.inv(ctx.world(prim))
        moves_by = [c.world(prim) @ inv for c in at]
        positions = np.array([item.positions @ m[:3, :3].T + m[:3, 3] for m in moves_by])
        normals = None
        if item.normals is not None:
            normals = np.array([_unit(item.normals @ np.linalg.inv(m[:3, :3])) for m in moves_by])
    tracks = [MotionTrack(f"{item.name}.vertex_positions", path, u, positions)]
    if normals is not None:
        tracks.append(MotionTrack(f"{item.name}.vertex_normals", path, u, normals))
    return _changing(tracks)


def _camera_tracks(ctx: Context, camera: Usd.Prim, t0: float, t1: float, camera_at) -> list[MotionTrack]:
    """The sensor's ``to_world`` at the knots of the camera's transform over [t0, t1]."""
    knots = _knots(_xform_attrs(camera), t0, t1, TRANSFORM_STEPS)
    values = [np.asarray(camera_at(_at(ctx, t)), dtype=np.float64) for t in knots]
    return _changing([MotionTrack(SENSOR_KEY, str(camera.GetPath()), (knots - t0) / (t1 - t0), np.array(values))])


def _light_tracks(ctx: Context, item: LightSpec, prim: Usd.Prim, t0: float, t1: float) -> list[MotionTrack]:
    """The moving parameter of a light: its dictionary read again at the transform's knots."""
    knots = _knots(_xform_attrs(prim), t0, t1, TRANSFORM_STEPS)
    values, name = [], None
    for t in knots:
        same = [d for _, d in translate_light(_at(ctx, t), prim) if d.get("type") == item.params.get("type")]
        name, value = _light_value(same[0]) if len(same) == 1 else (None, None)
        if value is None:
            ctx.warn("motion", prim, "light motion is not blurred (its kind of light has no moving parameter here)")
            return []
        values.append(value)
    return _changing([MotionTrack(f"{item.name}.{name}", str(prim.GetPath()), (knots - t0) / (t1 - t0),
                                  np.array(values))])


def _light_value(d: dict) -> tuple[str | None, np.ndarray | None]:
    """The scene parameter that places a light built as ``d``, and its value."""
    if d["type"] == "sphere":
        m = np.diag([float(d["radius"])] * 3 + [1.0])
        m[:3, 3] = d["center"]
        return "to_world", m
    if "to_world" in d:
        return "to_world", np.asarray(d["to_world"], dtype=np.float64)
    if d["type"] == "point":
        return "position", np.asarray(d["position"], dtype=np.float64)
    if d["type"] == "directional":  # only the frame's +Z (the direction the light travels) matters
        z = np.asarray(d["direction"], dtype=np.float64)
        z = z / np.linalg.norm(z)
        x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
        x /= np.linalg.norm(x)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2] = x, np.cross(z, x), z
        return "to_world", m
    return None, None


def _at(ctx: Context, t: float) -> Context:
    """``ctx`` at time code ``t``, its warnings kept apart (the frame's reading reports them once)."""
    return Context(ctx.path, ctx.stage, Usd.TimeCode(float(t)), ctx.meters_per_unit, ctx.up_axis, Report(str(ctx.path)))


def _mesh_part(ctx: Context, prim: Usd.Prim, item: MeshSpec, uv_set) -> geo.TriMesh | None:
    """The reader's triangulation of ``prim`` at ``ctx``'s time, the part ``item`` is (None when its
    vertices no longer match)."""
    a = geo.mesh_arrays(ctx, prim, uv_set(prim))
    if a is None:
        return None
    subsets = geo.material_subsets(prim)
    groups = None
    if subsets:
        covered = np.unique(np.concatenate([f for f, _ in subsets]))
        groups = [f for f, _ in subsets] + [np.setdiff1d(np.arange(len(a.counts)), covered)]
    parts = [p for p in geo.triangulate(ctx, prim, a, ctx.world(prim), groups) if p is not None]
    for p in parts:
        if p.positions.shape == item.positions.shape and np.array_equal(p.faces, item.faces):
            return p
    return None


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-30)


def _changing(tracks: list[MotionTrack]) -> list[MotionTrack]:
    """The tracks whose values change inside the shutter."""
    return [t for t in tracks if not np.allclose(t.values, t.values[:1], rtol=0, atol=1e-12)]
