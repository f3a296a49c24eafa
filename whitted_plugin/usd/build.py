"""The builder: a :class:`~.specs.StageSpec` to the Mitsuba scene dictionary.

The one place the USD reader meets Mitsuba (a variant must be set): meshes become ``mi.Mesh``,
textures ``bitmap`` textures over ``mi.Bitmap``, BSDFs are loaded once per material and
two-sidedness, transforms become ``mi.ScalarTransform4f``; the copies of each instanced prototype
are flattened into world-space shapes or kept as Mitsuba ``instance`` shapes, as :func:`.flatten.plan`
decides. Everything else stays a plain dictionary, so the result can still be edited before
``mi.load_dict``.

Caches are keyed by value: a BSDF by its material's key (name and BSDF description) and whether it
is two-sided, a texture by its :attr:`~.specs.TextureSpec.key` (decoded image, wrap, filter, uv
transform), a bitmap by its :attr:`~.specs.ImageSpec.key`, so two materials reading the same texture
through the same transform share one texture object.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..settings import to_mitsuba
from . import flatten
from .specs import (
    ImageSpec,
    InstanceSpec,
    LightSpec,
    MaterialSpec,
    MeshSpec,
    PointInstancerSpec,
    ShapeGroupSpec,
    SphereSpec,
    StageSpec,
    TextureSpec,
    VertexColorSpec,
)

# The BSDF of a material Mitsuba refuses: UsdPreviewSurface's fallback grey, no highlight.
GREY_BSDF = {"type": "whitted_bsdf", "diffuse_reflectance": {"type": "rgb", "value": [0.18, 0.18, 0.18]},
             "specular_reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}


def film_dict(width: int, height: int) -> dict:
    """The reader's film: HDR, box filtered."""
    return {"type": "hdrfilm", "width": int(width), "height": int(height), "rfilter": {"type": "box"}}


def scene_dict(spec: StageSpec, *, integrator: Mapping | None = None, film: Mapping | None = None,
               sampler: Mapping | None = None) -> dict:
    """The Mitsuba scene dictionary of ``spec``.

    ``integrator``: the integrator dictionary; a ``whitted`` one (the default) gets the stage's
    ``whitted:*`` settings under its own entries. ``film``: entries merged over the reader's film
    (:func:`film_dict` at the camera's resolution), e.g. ``{"pixel_format": "rgba",
    "sample_border": False, "crop_offset_x": ...}``. ``sampler``: replaces the reader's sampler
    (``independent`` with the stage's ``whitted:spp``).
    """
    return Builder(spec).scene_dict(integrator=integrator, film=film, sampler=sampler)


class Builder:
    """Builds one spec; its caches (``bsdfs``, ``textures``, ``bitmaps``) and ``hits`` (cache hits
    per kind) can be inspected afterwards."""

    def __init__(self, spec: StageSpec):
        import mitsuba as mi

        self.mi = mi
        self.spec = spec
        self.bsdfs: dict = {}
        self.textures: dict = {}
        self.bitmaps: dict = {}
        self.hits = {"bsdf": 0, "texture": 0, "bitmap": 0}
        self.analytic_spheres = flatten.ANALYTIC_SPHERES  # left for flattened instances

    # --- the scene --------------------------------------------------------------------------------

    def scene_dict(self, *, integrator=None, film=None, sampler=None) -> dict:
        scene: dict = {"type": "scene"}
        native: dict[str, list] = {}  # shape group -> the world matrices of its native instances
        for item in self.spec.items:
            if isinstance(item, InstanceSpec):
                native.setdefault(item.group, []).append(item.to_world)
        native = {g: np.asarray(m, dtype=np.float64).reshape(-1, 4, 4) for g, m in native.items()}
        flat: set[str] = set()  # groups flattened into world shapes (their instances are in them)
        flagged = self._flagged_groups()  # kept as instances: the visibility flags name instances
        for item in self.spec.items:
            if isinstance(item, (MeshSpec, SphereSpec)):
                scene[item.name] = self.shape(item)
            elif isinstance(item, LightSpec):
                scene[item.name] = self.value(item.params)
            elif isinstance(item, ShapeGroupSpec):
                matrices = native.get(item.name, np.zeros((0, 4, 4)))
                if flatten.plan(item, len(matrices)) == "flatten" and item.name not in flagged:
                    scene.update(self.flattened(item, matrices))
                    flat.add(item.name)
                else:
                    scene[item.name] = self.group(item)
            elif isinstance(item, InstanceSpec):
                if item.group not in flat:
                    scene[item.name] = self.instance(item.group, item.to_world)
            elif isinstance(item, PointInstancerSpec):
                scene.update(self.point_instancer(item))
            else:
                raise TypeError(f"not a scene item: {item!r}")
        scene["sensor"] = self.sensor(film, sampler)
        scene["integrator"] = self.integrator(integrator)
        return scene

    def _flagged_groups(self) -> set[str]:
        """The shape groups with an instance that visibility flags name (flattening would lose its id)."""
        vis = self.spec.visibility
        return {item.group for item in self.spec.items if isinstance(item, InstanceSpec) and item.name in vis}

    def point_instancer(self, pi: PointInstancerSpec) -> dict:
        """The scene entries of a point instancer: each prototype flattened or instanced (:func:`.flatten.plan`)."""
        out: dict = {}
        by_group = pi.by_group()
        for g in pi.groups:
            matrices = by_group.get(g.name)
            if matrices is None:
                continue
            if flatten.plan(g, len(matrices)) == "flatten" and not any(n in self.spec.visibility for n in pi.names):
                out.update(self.flattened(g, matrices))
            else:
                out[g.name] = self.group(g)
        for name, gid, m in zip(pi.names, pi.group_of, pi.matrices, strict=True):
            if gid in out:
                out[name] = self.instance(gid, m)
        return out

    def flattened(self, g: ShapeGroupSpec, matrices: np.ndarray) -> dict:
        """The shapes of ``g`` copied into world space by each of ``matrices`` (k, 4, 4): one mesh
        per prototype mesh, and world spheres (or one tessellated mesh) per prototype sphere. Their
        ids contain a ``:``, which reader names never do."""
        out: dict = {}
        if len(matrices) == 0:
            return out
        for s in g.shapes:
            key = f"{g.name}:{s.name}"
            if isinstance(s, MeshSpec):
                out[key] = self.shape(MeshSpec(key, s.prim, **flatten.mesh_copies(s, matrices), material=s.material,
                                               double_sided=s.double_sided))
                continue
            centers, radii, similar = flatten.sphere_copies(s, matrices)
            if similar.all() and len(matrices) <= self.analytic_spheres:
                self.analytic_spheres -= len(matrices)
                for i, (c, r) in enumerate(zip(centers, radii, strict=True)):
                    out[f"{key}:{i}"] = self.shape(SphereSpec(f"{key}:{i}", s.prim, tuple(c), float(r), s.material,
                                                              s.double_sided))
                continue
            positions, faces, normals = flatten.sphere_mesh(s.center, s.radius, flatten.sphere_segments(len(matrices)))
            proto = MeshSpec(key, s.prim, positions, faces, normals, material=s.material, double_sided=s.double_sided)
            out[key] = self.shape(MeshSpec(key, s.prim, **flatten.mesh_copies(proto, matrices), material=s.material,
                                           double_sided=s.double_sided))
        return out

    def group(self, g: ShapeGroupSpec) -> dict:
        out: dict = {"type": "shapegroup"}
        for s in g.shapes:
            out[s.name] = self.shape(s)
        return out

    def instance(self, group: str, to_world) -> dict:
        return {"type": "instance", "shapegroup": {"type": "ref", "id": group},
                "to_world": self.transform4(to_world)}

    def shape(self, s: MeshSpec | SphereSpec):
        if isinstance(s, SphereSpec):
            d = {"type": "sphere", "center": list(s.center), "radius": s.radius,
                 "bsdf": self.bsdf(s.material, s.double_sided)}
            if s.emitter is not None:
                d["emitter"] = self.value(s.emitter)
            return d
        mi = self.mi
        props = mi.Properties()
        props["bsdf"] = self.bsdf(s.material, s.double_sided)
        if s.emitter is not None:
            props["emitter"] = mi.load_dict(self.value(s.emitter))
        mesh = mi.Mesh(s.name, len(s.positions), len(s.faces), props=props,
                       has_vertex_normals=s.normals is not None, has_vertex_texcoords=s.texcoords is not None)
        from ..integrators.foreign_memory import owned  # (in Dr.Jit's memory, not the NumPy arrays': see there)

        params = mi.traverse(mesh)
        params["vertex_positions"] = owned(mi.Float(s.positions.ravel()))
        params["faces"] = owned(mi.UInt32(s.faces.ravel()))
        if s.normals is not None:
            params["vertex_normals"] = owned(mi.Float(s.normals.ravel()))
        if s.texcoords is not None:
            params["vertex_texcoords"] = owned(mi.Float(s.texcoords.ravel()))
        params.update()
        if s.colors is not None:
            mesh.add_attribute("vertex_color", 3, owned(mi.Float(s.colors.ravel())))
        return mesh

    # --- materials and textures -------------------------------------------------------------------

    def bsdf(self, key: str, double_sided: bool):
        """The loaded BSDF of material ``key``, ``twosided`` for double-sided opaque gprims."""
        mat: MaterialSpec = self.spec.materials[key]
        two = double_sided and not mat.transmissive and mat.invalid is None
        cache_key = (mat.key, two)
        if cache_key in self.bsdfs:
            self.hits["bsdf"] += 1
            return self.bsdfs[cache_key]
        mi = self.mi
        if mat.invalid is not None:  # already reported by the reader
            bsdf = mi.load_dict(GREY_BSDF)
        else:
            d = self.value(mat.bsdf)
            try:
                bsdf = mi.load_dict({"type": "twosided", "bsdf": d} if two else d)
            except RuntimeError as e:
                text = str(e).strip().splitlines()
                self.spec.report.warn("material", mat.name,
                                      f"cannot be built ({(text[-1] if text else type(e).__name__)[:200]}); grey used")
                bsdf = mi.load_dict(GREY_BSDF)
        self.bsdfs[cache_key] = bsdf
        return bsdf

    def texture(self, t: TextureSpec):
        """A loaded ``bitmap`` texture (raw linear values), shared by every user of the same value."""
        if t.key in self.textures:
            self.hits["texture"] += 1
            return self.textures[t.key]
        mi = self.mi
        tex = mi.load_dict({
            "type": "bitmap", "bitmap": self.bitmap(t.image), "raw": True, "wrap_mode": t.wrap,
            "filter_type": t.filter, "to_uv": mi.ScalarTransform3f([list(r) for r in t.to_uv]),
        })
        self.textures[t.key] = tex
        return tex

    def bitmap(self, image: ImageSpec):
        if image.key in self.bitmaps:
            self.hits["bitmap"] += 1
            return self.bitmaps[image.key]
        bmp = self.mi.Bitmap(np.array(image.pixels, dtype=np.float32, order="C"))  # a writable copy
        self.bitmaps[image.key] = bmp
        return bmp

    def value(self, v):
        """A plain spec value as it goes into a Mitsuba dictionary."""
        if isinstance(v, TextureSpec):
            return self.texture(v)
        if isinstance(v, VertexColorSpec):
            return {"type": "mesh_attribute", "name": v.name}
        if isinstance(v, ImageSpec):
            return self.bitmap(v)
        if isinstance(v, dict):
            return {k: self.transform4(x) if k == "to_world" else self.value(x) for k, x in v.items()}
        return v

    def transform4(self, m):
        return self.mi.ScalarTransform4f([list(map(float, r)) for r in np.asarray(m, dtype=np.float64)])

    # --- camera and integrator --------------------------------------------------------------------

    def sensor(self, film: Mapping | None, sampler: Mapping | None) -> dict:
        c = self.spec.camera
        mi = self.mi
        if c.look_at is not None:
            to_world = mi.ScalarTransform4f().look_at(*(list(v) for v in c.look_at))
        else:
            to_world = self.transform4(c.to_world)
        sensor: dict = {"type": c.projection}
        if c.projection == "perspective" and c.aperture_radius > 0:  # thinlens has no principal point offset
            sensor.update(type="thinlens", fov_axis=c.fov_axis, fov=c.fov, aperture_radius=c.aperture_radius,
                          focus_distance=c.focus_distance)
        elif c.projection == "perspective":
            sensor.update(fov_axis=c.fov_axis, fov=c.fov)
            if c.principal_point is not None:
                sensor.update(principal_point_offset_x=c.principal_point[0],
                              principal_point_offset_y=c.principal_point[1])
        sensor.update(c.ranges)
        if c.shutter[1] > c.shutter[0]:  # time codes relative to the frame (motion blur: usd.motion)
            sensor.update(shutter_open=c.shutter[0], shutter_close=c.shutter[1])
        film_d = film_dict(c.width, c.height)
        if film:
            film_d.update(film)
        sensor.update({
            "to_world": to_world, "near_clip": c.near_clip, "far_clip": c.far_clip, "film": film_d,
            "sampler": dict(sampler) if sampler else {"type": "independent", "sample_count": int(self.spec.spp)},
        })
        return sensor

    def integrator(self, integrator: Mapping | None) -> dict:
        """The caller's integrator; a ``whitted`` one over the stage's ``whitted:*`` settings."""
        out = dict(integrator) if integrator else {"type": "whitted"}
        if out.get("type") != "whitted":
            return out
        out = {"type": "whitted", **to_mitsuba(self.spec.integrator), **{k: v for k, v in out.items() if k != "type"}}
        for setting in sorted({s for flags in self.spec.visibility.values() for s in flags}):
            names = [name for name, flags in self.spec.visibility.items() if setting in flags]
            own = out.get(setting, "")  # the caller's own list, kept
            own = ",".join(own) if isinstance(own, (list, tuple)) else own
            out[setting] = ",".join(filter(None, [own, *names]))
        return out
