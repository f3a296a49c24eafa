"""The world's Background shader to a ``UsdLux.DomeLight`` (colour x strength is its radiance)."""

from __future__ import annotations

from pxr import Gf, Sdf, UsdLux

from .material import _source


def write(stage, path: str, world, warnings: list[str]) -> bool:
    if world is None:
        return False
    colour, strength, texture = tuple(world.color), 1.0, None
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
        colour = tuple(node.inputs["Color"].default_value)[:3]
        src = _source(node.inputs["Color"])
        if src is not None:
            if src.type == "TEX_ENVIRONMENT" and src.image is not None and src.image.filepath:
                import bpy

                texture = bpy.path.abspath(src.image.filepath, library=src.image.library)
            else:
                warnings.append(f"world '{world.name}': its colour input is read as its own value")
    if strength <= 0 or (texture is None and max(colour) <= 0):
        return False
    dome = UsdLux.DomeLight.Define(stage, path)
    dome.CreateIntensityAttr(strength)
    dome.CreateColorAttr(Gf.Vec3f(*(1.0, 1.0, 1.0) if texture else colour))
    dome.CreateEnableColorTemperatureAttr(False)
    if texture:
        dome.CreateTextureFileAttr(Sdf.AssetPath(texture))
        dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    return True
