"""Plain data for a USD stage: what the reader makes of each prim, before anything is Mitsuba.

:func:`whitted_plugin.usd.read` returns a :class:`StageSpec`; :func:`whitted_plugin.usd.build.scene_dict`
turns one into the Mitsuba scene dictionary. Specs hold Python values and numpy arrays only (no
Mitsuba, no pxr), so reading needs no variant, and a spec prints (:meth:`StageSpec.summary`),
serialises (:meth:`StageSpec.to_json`: arrays as shape, dtype and digest) and compares: two reads of
one file compare equal. Arrays are made read-only when a spec takes them and compare by digest.

Values that go to Mitsuba as they are (light parameters, constant colours) are Mitsuba-style plain
dictionaries, ``{"type": "rgb", "value": [r, g, b]}``, with transforms as 4x4 nested tuples (column
vectors, metres). Where such a dictionary needs a texture it holds a :class:`TextureSpec` (a bitmap
texture, pixels already decoded and baked), a :class:`VertexColorSpec` (the mesh's ``vertex_color``
attribute) or an :class:`ImageSpec` (an environment map's pixels).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .diagnostics import Report

Matrix = tuple[tuple[float, ...], ...]


# --- arrays ------------------------------------------------------------------------------------------


def digest(*arrays: np.ndarray | None) -> str:
    """A short stable hash of arrays (dtype, shape and bytes; ``None`` counts as absent)."""
    h = hashlib.sha1()
    for a in arrays:
        if a is None:
            h.update(b"-")
            continue
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def frozen(a: np.ndarray | None, dtype=None) -> np.ndarray | None:
    """``a`` as a contiguous read-only array (what a spec keeps)."""
    if a is None:
        return None
    a = np.ascontiguousarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


def matrix(m) -> Matrix:
    """A matrix as nested tuples of Python floats."""
    return tuple(tuple(float(x) for x in row) for row in np.asarray(m, dtype=np.float64))


def _array_json(a: np.ndarray | None):
    if a is None:
        return None
    return {"shape": list(a.shape), "dtype": str(a.dtype), "digest": digest(a)}


def to_plain(value) -> Any:
    """``value`` as JSON-compatible data: specs by their ``to_json``, arrays summarised."""
    if hasattr(value, "to_json"):
        return value.to_json()
    if isinstance(value, np.ndarray):
        return _array_json(value)
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def freeze(value) -> Any:
    """A hashable form of a plain value (dictionaries, lists, specs), for cache keys."""
    if isinstance(value, dict):
        return tuple((k, freeze(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    if isinstance(value, TextureSpec):
        return ("texture", value.key)
    if isinstance(value, np.ndarray):
        return ("array", digest(value))
    return value


# --- textures ----------------------------------------------------------------------------------------


@dataclass(eq=False, frozen=True)
class ImageSpec:
    """Decoded pixels, float32 (height, width, channels), and how they were made.

    ``source`` is hashable and says everything the pixels are made of (the file, its decoding, the
    channels, scale, bias and value transforms), so equal sources give equal pixels: it keys caches.
    """

    source: tuple
    pixels: np.ndarray = field(repr=False)
    digest: str = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "pixels", frozen(self.pixels, np.float32))
        object.__setattr__(self, "digest", digest(self.pixels))

    @property
    def key(self) -> tuple:
        return (self.source, self.digest)

    def __eq__(self, other) -> bool:
        return isinstance(other, ImageSpec) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    def to_json(self) -> dict:
        return {"source": to_plain(self.source), **_array_json(self.pixels)}


@dataclass(frozen=True)
class TextureSpec:
    """A UsdUVTexture output baked to a Mitsuba ``bitmap`` texture of linear values.

    ``mean`` is the mean of the pixels (what a scalar input connected to the texture uses);
    ``to_uv`` maps USD st to Mitsuba uv (3x3); ``wrap`` and ``filter`` are Mitsuba's
    ``wrap_mode`` and ``filter_type``.
    """

    prim: str
    image: ImageSpec
    wrap: str = "repeat"
    filter: str = "bilinear"
    to_uv: Matrix = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    mean: float = 0.0

    @property
    def key(self) -> tuple:
        """The value the builder caches the texture by (the prim is not part of it)."""
        return (self.image.key, self.wrap, self.filter, self.to_uv)

    def scaled(self, k: float) -> TextureSpec:
        """The texture times ``k`` (the pixels are scaled in float32, as the bitmap holds them)."""
        image = ImageSpec((*self.image.source, ("scale", float(k))), self.image.pixels * k)
        return TextureSpec(self.prim, image, self.wrap, self.filter, self.to_uv, self.mean * k)

    def to_json(self) -> dict:
        return {"texture": self.prim, "image": self.image.to_json(), "wrap": self.wrap, "filter": self.filter,
                "to_uv": to_plain(self.to_uv), "mean": self.mean}


@dataclass(frozen=True)
class VertexColorSpec:
    """The mesh's per-vertex ``displayColor``: Mitsuba's ``mesh_attribute`` ``vertex_color``."""

    name: str = "vertex_color"
    mean: float = 0.5  # what a scalar input reading it uses

    def to_json(self) -> dict:
        return {"mesh_attribute": self.name}


# --- materials ---------------------------------------------------------------------------------------


@dataclass
class MaterialSpec:
    """A translated material: a plain BSDF description and what the gprim must provide.

    ``bsdf`` is a Mitsuba-style dictionary (``whitted_bsdf``, possibly inside ``normalmap`` and
    ``mask``) whose textures are :class:`TextureSpec` / :class:`VertexColorSpec`; ``emission`` the
    radiance of the area emitter the material makes (an rgb dictionary or a texture), if any.
    ``invalid`` says why Mitsuba would refuse the BSDF (the builder then uses grey).
    """

    name: str
    bsdf: dict
    emission: dict | TextureSpec | None = None
    uv_set: str = "st"
    transmissive: bool = False
    uses_vertex_color: bool = False
    whitted: dict = field(default_factory=dict)  # the project parameters that were authored
    invalid: str | None = None

    @property
    def key(self) -> tuple:
        return (self.name, freeze(self.bsdf), self.invalid)

    def textures(self) -> list[TextureSpec]:
        out: list[TextureSpec] = []

        def visit(v):
            if isinstance(v, TextureSpec):
                out.append(v)
            elif isinstance(v, dict):
                for x in v.values():
                    visit(x)

        visit(self.bsdf)
        visit(self.emission)
        return out

    def to_json(self) -> dict:
        return {"name": self.name, "bsdf": to_plain(self.bsdf), "emission": to_plain(self.emission),
                "uv_set": self.uv_set, "transmissive": self.transmissive,
                "uses_vertex_color": self.uses_vertex_color, "whitted": to_plain(self.whitted),
                "invalid": self.invalid}


# --- shapes ------------------------------------------------------------------------------------------


@dataclass(eq=False)
class MeshSpec:
    """A triangle mesh in world metres (or in its prototype's space inside a shape group).

    ``texcoords`` are USD st (origin lower left); ``colors`` per vertex displayColor; ``material``
    a key of :attr:`StageSpec.materials`; ``emitter`` an area emitter dictionary, if any.
    """

    name: str  # the Mitsuba id, unique in the scene
    prim: str
    positions: np.ndarray  # (v, 3) float32
    faces: np.ndarray  # (f, 3) uint32
    normals: np.ndarray | None = None  # (v, 3) float32
    texcoords: np.ndarray | None = None  # (v, 2) float32
    colors: np.ndarray | None = None  # (v, 3) float32
    material: str = ""
    double_sided: bool = False
    emitter: dict | None = None
    digest: str = field(init=False)

    def __post_init__(self):
        self.positions = frozen(self.positions, np.float32)
        self.faces = frozen(self.faces, np.uint32)
        self.normals = frozen(self.normals, np.float32)
        self.texcoords = frozen(self.texcoords, np.float32)
        self.colors = frozen(self.colors, np.float32)
        self.digest = digest(self.positions, self.faces, self.normals, self.texcoords, self.colors)

    @property
    def triangles(self) -> int:
        return len(self.faces)

    @property
    def bounds(self) -> tuple[list[float], list[float]]:
        return self.positions.min(axis=0).tolist(), self.positions.max(axis=0).tolist()

    def _value(self) -> tuple:
        return (self.name, self.prim, self.material, self.double_sided, freeze(self.emitter), self.digest)

    def __eq__(self, other) -> bool:
        return isinstance(other, MeshSpec) and self._value() == other._value()

    __hash__ = None

    def to_json(self) -> dict:
        lo, hi = self.bounds
        return {"mesh": self.name, "prim": self.prim, "triangles": self.triangles,
                "vertices": len(self.positions), "bounds": [lo, hi],
                "normals": self.normals is not None, "texcoords": self.texcoords is not None,
                "colors": self.colors is not None, "material": self.material, "double_sided": self.double_sided,
                "emitter": to_plain(self.emitter), "digest": self.digest}


@dataclass
class SphereSpec:
    """Mitsuba's analytic sphere (a USD ``Sphere`` under a similarity transform)."""

    name: str
    prim: str
    center: tuple[float, float, float]
    radius: float
    material: str = ""
    double_sided: bool = False
    emitter: dict | None = None

    def to_json(self) -> dict:
        return {"sphere": self.name, "prim": self.prim, "center": list(self.center), "radius": self.radius,
                "material": self.material, "double_sided": self.double_sided, "emitter": to_plain(self.emitter)}


@dataclass
class LightSpec:
    """A UsdLux light (or the default dome) as a Mitsuba-style plain dictionary.

    ``kind``: ``"emitter"`` (point, spot, directional), ``"shape"`` (an emissive shape: sphere,
    rectangle, disk, cylinder) or ``"environment"`` (constant, envmap). In ``params``, ``to_world``
    is a 4x4 nested tuple and an envmap's ``bitmap`` an :class:`ImageSpec`.
    """

    name: str
    prim: str | None  # None: the default light of a stage without lights
    kind: str
    params: dict

    @property
    def type(self) -> str:
        return self.params["type"]

    def to_json(self) -> dict:
        return {"light": self.name, "prim": self.prim, "kind": self.kind, "params": to_plain(self.params)}


Shape = MeshSpec | SphereSpec


@dataclass
class ShapeGroupSpec:
    """A prototype's shapes, in the prototype's space (Mitsuba ``shapegroup``)."""

    name: str
    prototype: str
    shapes: list[Shape]

    def to_json(self) -> dict:
        return {"group": self.name, "prototype": self.prototype, "shapes": [s.to_json() for s in self.shapes]}


@dataclass
class InstanceSpec:
    """One instance of a shape group (a native USD instance), world transform in metres."""

    name: str
    prim: str
    group: str
    to_world: Matrix

    def to_json(self) -> dict:
        return {"instance": self.name, "prim": self.prim, "group": self.group, "to_world": to_plain(self.to_world)}


@dataclass(eq=False)
class PointInstancerSpec:
    """A ``PointInstancer``: its prototypes' groups and, per instance in ``protoIndices`` order, the
    Mitsuba id, the group and the world transform in metres (``matrices``, (n, 4, 4))."""

    prim: str
    groups: list[ShapeGroupSpec]
    names: tuple[str, ...]
    group_of: tuple[str, ...]
    matrices: np.ndarray
    digest: str = field(init=False)

    def __post_init__(self):
        self.names, self.group_of = tuple(self.names), tuple(self.group_of)
        self.matrices = frozen(np.asarray(self.matrices, dtype=np.float64).reshape(-1, 4, 4))
        self.digest = digest(self.matrices)

    def by_group(self) -> dict[str, np.ndarray]:
        """Shape group -> the (k, 4, 4) transforms of its instances."""
        out: dict[str, list[int]] = {}
        for i, g in enumerate(self.group_of):
            out.setdefault(g, []).append(i)
        return {g: self.matrices[idx] for g, idx in out.items()}

    def _value(self) -> tuple:
        return (self.prim, self.groups, self.names, self.group_of, self.digest)

    def __eq__(self, other) -> bool:
        return isinstance(other, PointInstancerSpec) and self._value() == other._value()

    __hash__ = None

    def to_json(self) -> dict:
        return {"point_instancer": self.prim, "groups": [g.to_json() for g in self.groups],
                "instances": {g: len(m) for g, m in self.by_group().items()}, "matrices": _array_json(self.matrices)}


Item = MeshSpec | SphereSpec | LightSpec | ShapeGroupSpec | InstanceSpec | PointInstancerSpec


# --- the camera and the stage ------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraSpec:
    """The sensor: a USD camera (``prim``) or, with ``prim`` None, a default one framing the stage.

    ``to_world`` is the Mitsuba sensor frame in metres (it looks down its +Z, +X to the image's
    left); the default camera also keeps its ``look_at`` (origin, target, up) so that the builder
    gives Mitsuba the same call. ``fov`` is in degrees along ``fov_axis`` (perspective);
    ``principal_point`` the offsets as fractions of the film (+x right, +y down); ``ranges`` the
    ``equirectangular`` sensor's (name, degrees) pairs, ``longitude_min`` and so on.
    """

    prim: str | None
    projection: str  # "perspective" | "orthographic" | "equirectangular"
    to_world: Matrix
    near_clip: float
    far_clip: float
    width: int
    height: int
    fov: float | None = None
    fov_axis: str | None = None
    principal_point: tuple[float, float] | None = None
    ranges: tuple[tuple[str, float], ...] = ()
    look_at: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
    aperture_radius: float = 0.0  # thin lens, metres (0: a pinhole)
    focus_distance: float = 0.0  # metres, with a thin lens
    shutter: tuple[float, float] = (0.0, 0.0)  # open, close, in time codes relative to the frame

    @property
    def resolution(self) -> tuple[int, int]:
        return (self.width, self.height)

    def to_json(self) -> dict:
        out = {"prim": self.prim, "projection": self.projection, "resolution": [self.width, self.height],
               "near_clip": self.near_clip, "far_clip": self.far_clip, "to_world": to_plain(self.to_world)}
        if self.fov is not None:
            out.update(fov=self.fov, fov_axis=self.fov_axis)
        if self.principal_point is not None:
            out["principal_point"] = list(self.principal_point)
        if self.ranges:
            out["ranges"] = dict(self.ranges)
        if self.aperture_radius > 0:
            out.update(aperture_radius=self.aperture_radius, focus_distance=self.focus_distance)
        if self.shutter[1] > self.shutter[0]:
            out["shutter"] = list(self.shutter)
        return out


@dataclass
class StageSpec:
    """A whole stage as the reader understood it.

    ``items`` is the scene in the order the stage lists it (the order of the Mitsuba scene
    dictionary, so emitters keep their order); ``materials`` the materials the shapes name;
    ``integrator`` the stage's ``whitted:*`` integrator settings, coerced
    (:data:`whitted_plugin.settings.SETTINGS`); ``spp`` the sampler's sample count.
    """

    file: str
    up_axis: str
    meters_per_unit: float
    time: float | None  # None: the default time
    cameras: list[str]
    camera: CameraSpec
    items: list[Item]
    materials: dict[str, MaterialSpec]
    integrator: dict
    spp: int
    report: Report = field(compare=False, repr=False)
    motion: Any = field(default=None, compare=False, repr=False)  # a usd.motion.MotionSpec, None: static
    # item name -> the visibility settings (hide_camera, ..., holdout) that name it (usd.visibility)
    visibility: dict = field(default_factory=dict)

    # --- views ---------------------------------------------------------------------------------

    def shapes(self, *, groups: bool = True) -> list[Shape]:
        """Every mesh and analytic sphere, those inside shape groups included unless ``groups`` is false."""
        out: list[Shape] = []
        for item in self.items:
            if isinstance(item, (MeshSpec, SphereSpec)):
                out.append(item)
            elif groups and isinstance(item, ShapeGroupSpec):
                out.extend(item.shapes)
            elif groups and isinstance(item, PointInstancerSpec):
                for g in item.groups:
                    out.extend(g.shapes)
        return out

    @property
    def meshes(self) -> list[MeshSpec]:
        return [s for s in self.shapes() if isinstance(s, MeshSpec)]

    @property
    def spheres(self) -> list[SphereSpec]:
        return [s for s in self.shapes() if isinstance(s, SphereSpec)]

    @property
    def lights(self) -> list[LightSpec]:
        return [i for i in self.items if isinstance(i, LightSpec)]

    @property
    def groups(self) -> list[ShapeGroupSpec]:
        out = [i for i in self.items if isinstance(i, ShapeGroupSpec)]
        for i in self.items:
            if isinstance(i, PointInstancerSpec):
                out.extend(i.groups)
        return out

    @property
    def instances(self) -> list[InstanceSpec]:
        return [i for i in self.items if isinstance(i, InstanceSpec)]

    @property
    def instancers(self) -> list[PointInstancerSpec]:
        return [i for i in self.items if isinstance(i, PointInstancerSpec)]

    @property
    def resolution(self) -> tuple[int, int]:
        return self.camera.resolution

    # --- printing ------------------------------------------------------------------------------

    def to_json(self) -> dict:
        """Everything but the pixels and vertices themselves (those by shape and digest)."""
        return {
            "file": self.file, "upAxis": self.up_axis, "metersPerUnit": self.meters_per_unit,
            "time": self.time, "cameras": list(self.cameras), "camera": self.camera.to_json(),
            "items": [i.to_json() for i in self.items],
            "materials": {k: m.to_json() for k, m in self.materials.items()},
            "integrator": to_plain(self.integrator), "spp": self.spp, "report": self.report.to_json(),
        }

    def summary(self) -> str:
        """One line per camera, shape, light, group, instancer and material (no arrays)."""
        c = self.camera
        time = "default" if self.time is None else f"{self.time:g}"
        lines = [f"{self.file}: upAxis {self.up_axis}, metersPerUnit {self.meters_per_unit:g}, time {time}",
                 f"camera {c.prim or '(default)'}: {c.projection}, {c.width}x{c.height}"
                 + (f", fov {c.fov:.6g} ({c.fov_axis})" if c.fov is not None else "")
                 + f", clip {c.near_clip:.6g}..{c.far_clip:.6g}",
                 f"spp {self.spp}, integrator settings {json.dumps(to_plain(self.integrator), sort_keys=True)}"]

        def shape_line(s: Shape, indent: str) -> str:
            if isinstance(s, MeshSpec):
                lo, hi = s.bounds
                text = (f"mesh {s.name} ({s.prim}): {s.triangles} triangles, {len(s.positions)} vertices, "
                        f"bounds {_vec(lo)}..{_vec(hi)}, digest {s.digest}")
            else:
                text = f"sphere {s.name} ({s.prim}): centre {_vec(s.center)}, radius {s.radius:.6g}"
            text += f", material {s.material}" + (", double-sided" if s.double_sided else "")
            if s.emitter is not None:
                text += ", emissive"
            return indent + text

        for item in self.items:
            if isinstance(item, (MeshSpec, SphereSpec)):
                lines.append(shape_line(item, ""))
            elif isinstance(item, LightSpec):
                lines.append(f"light {item.name} ({item.prim or 'default'}): {item.kind} {item.type}")
            elif isinstance(item, ShapeGroupSpec):
                lines.append(f"group {item.name} ({item.prototype}): {_count(len(item.shapes), 'shape')}")
                lines += [shape_line(s, "  ") for s in item.shapes]
            elif isinstance(item, InstanceSpec):
                lines.append(f"instance {item.name} ({item.prim}) of {item.group}")
            elif isinstance(item, PointInstancerSpec):
                counts = ", ".join(f"{len(m)} of {g}" for g, m in item.by_group().items())
                lines.append(f"point instancer {item.prim}: {len(item.names)} instances ({counts or 'none'}), "
                             f"digest {item.digest}")
                for g in item.groups:
                    lines.append(f"  group {g.name} ({g.prototype}): {_count(len(g.shapes), 'shape')}")
                    lines += [shape_line(s, "    ") for s in g.shapes]
        for key, m in self.materials.items():
            text = f"material {key}: {_bsdf_text(m.bsdf)}"
            textures = m.textures()
            if textures:
                text += f", {len(textures)} texture{'s' if len(textures) > 1 else ''}"
            if m.invalid:
                text += f" (invalid: {m.invalid})"
            lines.append(text)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _vec(v) -> str:
    return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")"


def _bsdf_text(d: dict) -> str:
    kind = d.get("type", "?")
    inner = d.get("bsdf")
    return f"{kind}({_bsdf_text(inner)})" if isinstance(inner, dict) else kind
