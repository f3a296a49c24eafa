"""Reading USD scenes: the stage as plain specs, then one builder to Mitsuba.

``read(path, frame=None, camera=None, resolution=None)`` returns a :class:`~.specs.StageSpec`: a
spec per prim (camera, meshes, spheres, lights, materials and their textures, shape groups,
instances, point instancers) in numpy arrays and Python values, with the :class:`Report` of what
was read and every warning. Reading needs no Mitsuba variant (it imports neither Mitsuba nor
Dr.Jit; textures are decoded by OpenImageIO), and specs print, compare and serialise.
``build.scene_dict(spec, integrator=None, film=None, sampler=None)`` turns a spec into the Mitsuba
scene dictionary (meshes, BSDFs and bitmaps in it are Mitsuba objects, everything else plain
dictionaries); :func:`scene_dict` and :func:`load_scene` do both steps.

The reader is split by schema family: :mod:`.stage` (units, up axis, time, visibility),
:mod:`.camera`, :mod:`.geometry` (meshes and implicit prims), :mod:`.instancing`, :mod:`.lights`
(UsdLux, proposal units), :mod:`.materials` (UsdPreviewSurface and textures, :mod:`.images`
decoding them), and the :mod:`.driver` that walks the stage; :mod:`.specs` holds the data and
:mod:`.build` the builder.

Project-specific attributes (the ``whitted:`` namespace):

* the integrator settings on the ``UsdRender.Settings`` prim (or in the root layer's
  ``customLayerData = { dictionary whitted = { ... } }``): ``whitted:NAME`` for each setting of
  :data:`whitted_plugin.settings.SETTINGS` (its ``usd_name``, of the type :func:`~whitted_plugin.
  settings.usd_type` gives), checked as the integrator checks them: a bad value is a
  :class:`UsdSceneError` naming the file and the prim. ``whitted:spp`` (int) is the sampler's
  sample count;
* Whitted's surface parameters on a ``Material`` prim or its ``UsdPreviewSurface`` shader:
  ``whitted:diffuse`` and ``whitted:specular`` (color3f, c_r and c_p), ``whitted:exponent``
  (float, p), ``whitted:reflectivity`` and ``whitted:transmittance`` (color3f or float, k_s and
  k_t), ``whitted:eta`` (float), ``whitted:fresnel`` (bool). Each one authored replaces the value
  derived from the preview surface;
* ``whitted:filter = "nearest"`` on a ``UsdUVTexture``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import build
from .diagnostics import Report, UsdSceneError
from .driver import read
from .specs import StageSpec

SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")

__all__ = ["SUFFIXES", "Report", "StageSpec", "Translation", "UsdSceneError", "build", "load_scene", "read",
           "scene_dict", "translate"]


def _spec(source, frame, camera, resolution) -> StageSpec:
    if isinstance(source, StageSpec):
        if (frame, camera, resolution) != (None, None, None):
            raise TypeError("frame, camera and resolution are read from the file: pass a path, not a StageSpec")
        return source
    return read(source, frame=frame, camera=camera, resolution=resolution)


def scene_dict(source, *, frame=None, camera=None, resolution=None, integrator=None, film=None,
               sampler=None) -> dict:
    """The Mitsuba scene dictionary of a USD file (or of a :class:`StageSpec` already read).

    ``integrator`` (default ``{"type": "whitted"}``) goes over the stage's ``whitted:*`` settings;
    ``film`` entries are merged over the reader's film; ``sampler`` replaces its sampler (see
    :func:`.build.scene_dict`). Needs a Mitsuba variant.
    """
    spec = _spec(source, frame, camera, resolution)
    return build.scene_dict(spec, integrator=integrator, film=film, sampler=sampler)


def load_scene(source, *, frame=None, camera=None, resolution=None, integrator=None, film=None, sampler=None):
    """An ``mi.Scene`` of a USD file (or a :class:`StageSpec`); what Mitsuba refuses is a
    :class:`UsdSceneError` naming the file."""
    import mitsuba as mi

    spec = _spec(source, frame, camera, resolution)
    d = build.scene_dict(spec, integrator=integrator, film=film, sampler=sampler)
    try:
        scene = mi.load_dict(d, parallel=False)
    except RuntimeError as e:
        text = str(e).strip().splitlines()
        raise UsdSceneError(spec.file, f"Mitsuba cannot build the scene: {text[-1] if text else e}") from None
    from ..integrators.motion import attach

    attach(scene, spec.motion)  # what moves in the shutter (motion blur)
    return scene


@dataclass
class Translation:
    """The scene dictionary of a file with its report and spec (what :func:`translate` returns)."""

    scene: dict
    report: Report
    spec: StageSpec


def translate(path, *, frame=None, camera=None, resolution=None, integrator=None, film=None,
              sampler=None) -> Translation:
    """:func:`read` and :func:`.build.scene_dict` in one call, keeping the spec and its report."""
    spec = read(Path(path), frame=frame, camera=camera, resolution=resolution)
    return Translation(build.scene_dict(spec, integrator=integrator, film=film, sampler=sampler), spec.report, spec)
