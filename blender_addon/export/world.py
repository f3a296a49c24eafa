"""The world's Background shader to a ``UsdLux.DomeLight`` (colour x strength is its radiance).

A USD ``DomeLight``'s latlong map has its pole on the light's local +Y and its centre on local +Z
(the OpenEXR convention). Cycles' equirectangular environment has its pole on +Z and its centre on
+X, with +Y a quarter turn to the left of the centre. So the dome is written turned onto
Blender's frame, ``Rz(90) Rx(90)`` (local +Y to +Z, local +Z to +X, local +X to +Y): any USD
reader then sees the HDRI where Cycles draws it, on the Z-up stage.

An environment texture's Mapping node (Point or Vector: the lookup direction is ``R d``;
Texture: ``R^-1 d``, with ``R`` its XYZ Euler rotation) is written into that transform; its
location and non-uniform scale cannot be, and are noted. A linked Strength, or any other node in
the colour, is read as its own value with a note.
"""

from __future__ import annotations

import math

from pxr import Gf, Sdf, UsdLux

from .camera import gf_matrix
from .material import _source


def write(stage, path: str, world, warnings: list[str]) -> bool:
    """Write ``world`` as a DomeLight at ``path``; False when it emits nothing (a black world)."""
    if world is None:
        return False
    colour, strength, texture, rotation = tuple(world.color), 1.0, None, None
    tree = world.node_tree if getattr(world, "use_nodes", True) else None
    if tree is not None:
        outputs = [n for n in tree.nodes if n.type == "OUTPUT_WORLD" and n.target in ("ALL", "CYCLES")]
        active = [n for n in outputs if n.is_active_output] or outputs
        node = _source(active[0].inputs["Surface"]) if active else None
        if node is None:
            return False
        if node.type != "BACKGROUND":
            warnings.append(f"world '{world.name}': a {node.bl_label} node is not supported")
            return False
        strength = float(node.inputs["Strength"].default_value)
        if _source(node.inputs["Strength"]) is not None:
            warnings.append(f"world '{world.name}': its linked strength is read as its own value")
        colour = tuple(node.inputs["Color"].default_value)[:3]
        src = _source(node.inputs["Color"])
        if src is not None:
            if src.type == "TEX_ENVIRONMENT" and src.image is not None and src.image.filepath:
                import bpy

                texture = bpy.path.abspath(src.image.filepath, library=src.image.library)
                rotation = _mapping_rotation(world, src, warnings)
                if src.projection != "EQUIRECTANGULAR":
                    warnings.append(f"world '{world.name}': the {src.projection.lower()} projection is "
                                    "written as equirectangular")
            else:
                warnings.append(f"world '{world.name}': its colour input is read as its own value")
    if strength <= 0 or (texture is None and max(colour) <= 0):
        return False
    dome = UsdLux.DomeLight.Define(stage, path)
    dome.CreateIntensityAttr(strength)
    dome.CreateColorAttr(Gf.Vec3f(*(1.0, 1.0, 1.0) if texture else colour))
    dome.CreateEnableColorTemperatureAttr(False)
    dome.AddTransformOp().Set(gf_matrix(_dome_matrix(rotation)))
    if texture:
        dome.CreateTextureFileAttr(Sdf.AssetPath(texture))
        dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    return True


def _dome_matrix(rotation):
    """The dome's local-to-world matrix: the Mapping's turn (a mathutils 3x3, or None) after the
    latlong-to-Blender turn ``Rz(90) Rx(90)``."""
    from mathutils import Matrix

    turn = Matrix.Rotation(math.pi / 2, 3, "Z") @ Matrix.Rotation(math.pi / 2, 3, "X")
    return ((rotation @ turn) if rotation is not None else turn).to_4x4()


def _mapping_rotation(world, texture_node, warnings: list[str]):
    """The rotation (3x3) a Mapping node feeding the texture's Vector puts on the environment, or None."""
    from mathutils import Euler

    mapping = _source(texture_node.inputs["Vector"])
    if mapping is None:
        return None
    if mapping.type != "MAPPING":
        warnings.append(f"world '{world.name}': a {mapping.bl_label} node on the environment's vector is ignored")
        return None
    feed = _source(mapping.inputs["Vector"])
    if feed is not None and not (feed.type == "TEX_COORD" and mapping.inputs["Vector"].links[0].from_socket.name
                                 in ("Generated", "Object")):
        warnings.append(f"world '{world.name}': a {feed.bl_label} node before the Mapping is ignored")
    if any(_source(mapping.inputs[k]) is not None for k in ("Location", "Rotation", "Scale") if k in mapping.inputs):
        warnings.append(f"world '{world.name}': the Mapping node's linked inputs are read as their own values")
    scale = tuple(mapping.inputs["Scale"].default_value)
    location = tuple(mapping.inputs["Location"].default_value) if "Location" in mapping.inputs else (0.0,) * 3
    if max(scale) - min(scale) > 1e-6 * max(abs(s) for s in scale) or min(scale) <= 0:
        warnings.append(f"world '{world.name}': the Mapping node's non-uniform or negative scale is ignored")
    if mapping.vector_type == "POINT" and max(abs(v) for v in location) > 0:
        warnings.append(f"world '{world.name}': the Mapping node's location is ignored")
    r = Euler(tuple(mapping.inputs["Rotation"].default_value), "XYZ").to_matrix()
    # The texture looks up R d (Point, Vector): what shows in direction d is the map turned by R^-1.
    return r if mapping.vector_type == "TEXTURE" else r.transposed()
