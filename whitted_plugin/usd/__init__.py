"""Reading USD scenes: a USD-to-Mitsuba translator.

``load_scene(path, frame=None, camera=None, resolution=None, integrator=None)`` returns an
``mi.Scene``; ``scene_dict(...)`` the Mitsuba scene dictionary it is made from (meshes and BSDFs
in it are already-built Mitsuba objects; everything else is plain dictionaries), and
``translate(...)`` that dictionary with the :class:`Report` of what was translated and every warning.

The translator is split by schema family, each returning plain Mitsuba dictionaries:
:mod:`.stage` (units, up axis, time, visibility), :mod:`.camera`, :mod:`.geometry` (meshes and
implicit prims), :mod:`.instancing`, :mod:`.lights` (UsdLux, proposal units), :mod:`.materials`
(UsdPreviewSurface and textures), and the :mod:`.driver` that walks the stage.

Project-specific attributes (the ``whitted:`` namespace):

* integrator settings on the ``UsdRender.Settings`` prim (or in the root layer's
  ``customLayerData = { dictionary whitted = { ... } }``): ``whitted:max_depth`` (int),
  ``whitted:shading`` ("physical" | "classic"), ``whitted:ambient`` (color3f),
  ``whitted:shadows`` ("opaque" | "transmissive"), ``whitted:area_samples`` (int),
  ``whitted:hide_emitters`` (bool), ``whitted:spp`` (int, samples per pixel), ``whitted:aa``
  ("sampler" | "grid" | "jitter" | "adaptive"), ``whitted:aa_grid`` (int),
  ``whitted:aa_threshold`` (color3f or float), ``whitted:aa_max_level`` (int);
* Whitted's surface parameters on a ``Material`` prim or its ``UsdPreviewSurface`` shader:
  ``whitted:diffuse`` and ``whitted:specular`` (color3f, c_r and c_p), ``whitted:exponent``
  (float, p), ``whitted:reflectivity`` and ``whitted:transmittance`` (color3f or float, k_s and
  k_t), ``whitted:eta`` (float), ``whitted:fresnel`` (bool). Each one authored replaces the value
  derived from the preview surface;
* ``whitted:filter = "nearest"`` on a ``UsdUVTexture``.
"""

from __future__ import annotations

from .diagnostics import Report, UsdSceneError
from .driver import Translation, translate

__all__ = ["Report", "Translation", "UsdSceneError", "load_scene", "scene_dict", "translate"]


def scene_dict(path, *, frame=None, camera=None, resolution=None, integrator=None) -> dict:
    """The Mitsuba scene dictionary for a USD file (see :func:`translate`)."""
    return translate(path, frame=frame, camera=camera, resolution=resolution, integrator=integrator).scene


def load_scene(path, *, frame=None, camera=None, resolution=None, integrator=None):
    """Load a USD file as an ``mi.Scene`` rendered by ``integrator`` (default: ``whitted``)."""
    t = translate(path, frame=frame, camera=camera, resolution=resolution, integrator=integrator)
    return build(t)


def build(t: Translation):
    import mitsuba as mi

    try:
        return mi.load_dict(t.scene, parallel=False)
    except RuntimeError as e:
        text = str(e).strip().splitlines()
        raise UsdSceneError(t.report.file, f"Mitsuba cannot build the scene: {text[-1] if text else e}") from None
