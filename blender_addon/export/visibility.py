"""An object's ray visibility and holdout, written as the reader's ``whitted:`` attributes.

Blender's Object > Visibility > Ray Visibility switches map onto the ray kinds Whitted traces
(``whitted_plugin.usd.visibility`` reads them back; ``whitted_plugin.integrators.visibility``
honours them): Camera -> camera, Glossy -> reflection (mirror and glossy rays), Transmission ->
transmission (refracted rays), Shadow -> shadow. Diffuse and Volume Scatter have no Whitted ray
(there are no diffuse bounces or volumes), so turning them off changes nothing, and a note says so.
Holdout is the object's own switch or its collection's (View Layer > Holdout, which holds the
collection's nested objects out too, as in Cycles).
"""

from __future__ import annotations

from pxr import Sdf

RAYS = {"camera": "camera", "glossy": "reflection", "transmission": "transmission", "shadow": "shadow"}
NO_RAY = {"diffuse": "diffuse", "volume_scatter": "volume scatter"}
HOLDOUT = "whitted:holdout"


def held_out_objects(view_layer) -> set[str]:
    """``name_full`` of the objects in the collections the view layer holds out."""
    out: set[str] = set()

    def walk(layer_collection, held: bool) -> None:
        held = held or bool(getattr(layer_collection, "holdout", False))
        if held:
            out.update(o.name_full for o in layer_collection.collection.objects)
        for child in layer_collection.children:
            walk(child, held)

    if view_layer is not None:
        walk(view_layer.layer_collection, False)
    return out


def attributes(obj, name: str, held_out: set[str], warnings: list[str]) -> list[tuple[str, bool]]:
    """The ``whitted:visibility:*`` and ``whitted:holdout`` attributes of ``obj`` (only those that differ
    from the defaults: visible to every ray, no holdout); ``name`` is its unique name. Switches with no
    Whitted ray are noted when they are off."""
    out = [(f"whitted:visibility:{ours}", False) for blender, ours in RAYS.items()
           if not getattr(obj, f"visible_{blender}", True)]
    if getattr(obj, "is_holdout", False) or name in held_out:
        out.append((HOLDOUT, True))
    off = [text for blender, text in NO_RAY.items() if not getattr(obj, f"visible_{blender}", True)]
    if off:
        warnings.append(f"object '{name}': {' and '.join(off)} visibility off changes nothing "
                        "(Whitted traces no diffuse or volume rays)")
    return out


def author(prim, attrs: list[tuple[str, bool]]) -> None:
    """Write ``attrs`` on a Usd prim."""
    for attr, value in attrs:
        prim.CreateAttribute(attr, Sdf.ValueTypeNames.Bool).Set(value)


def author_spec(prim_spec: Sdf.PrimSpec, attrs: list[tuple[str, bool]]) -> None:
    """Write ``attrs`` on a prim spec (the instances, written straight into the layer)."""
    for attr, value in attrs:
        Sdf.AttributeSpec(prim_spec, attr, Sdf.ValueTypeNames.Bool).default = value
