"""The export job: scenes that exercise the writer (instances, worlds, cameras, notes), rendered with
Whitted and Cycles in one Blender subprocess.

    python jobs_export.py export OUT_DIR ZIP

Run the way ``conftest.py`` runs ``jobs.py`` (a private ``BLENDER_USER_RESOURCES``); it writes
``OUT_DIR/export.json`` and the renders (``SCENE_whitted.exr``, ``SCENE_cycles.exr``).
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path

import bpy
import jobs
import numpy as np
from jobs import (
    ADDON,
    CYCLES_SAMPLES,
    add_camera,
    add_light,
    add_mesh,
    clear_scene,
    comparable_settings,
    engine_module,
    install,
    make_mesh,
    principled,
    render,
    studio,
)

PANORAMA_SIZE = (48, 24)


def export_module():
    import importlib

    return importlib.import_module(f"{ADDON}.export")


# -- scenes ------------------------------------------------------------------------------------

def instances_scene(scene) -> None:
    """A floor, a collection instanced twice, geometry-nodes instances of two different meshes
    on the points of a grid, and a cube instanced on the vertices of a triangle; one point light."""
    clear_scene(scene)
    add_mesh(scene, "floor", make_mesh("plane", "floor"), material=principled("floor", (0.8, 0.8, 0.8)))
    proto = bpy.data.collections.new("proto")  # not linked to the scene: drawn only through its instances
    cube = bpy.data.objects.new("proto_cube", make_mesh("cube", "proto_cube"))
    cube.data.materials.append(principled("red", (0.8, 0.1, 0.1)))
    proto.objects.link(cube)
    for i, (x, angle) in enumerate(((-2.2, 20), (2.2, -35))):
        empty = bpy.data.objects.new(f"collection_instance_{i}", None)
        empty.instance_type, empty.instance_collection = "COLLECTION", proto
        empty.location, empty.rotation_euler = (x, 1.0, 0.5), (0, 0, math.radians(angle))
        scene.collection.objects.link(empty)
    grid = add_mesh(scene, "scatter", _grid_mesh("scatter", 3, 2, 1.2), (0, -1.2, 0.35))
    grid.modifiers.new("scatter", "NODES").node_group = _two_instancer_tree()
    grid.data.materials.append(principled("blue", (0.1, 0.2, 0.8)))
    parent = add_mesh(scene, "triangle", _triangle_mesh(), (0, 2.2, 0.3))
    parent.instance_type = "VERTS"
    child = add_mesh(scene, "vertex_child", make_mesh("cube", "vertex_child"),
                     material=principled("green", (0.2, 0.7, 0.2)), scale=(0.5, 0.5, 0.5))
    child.parent = parent
    add_camera(scene, (0, -6.5, 4.0), (62, 0, 0))
    add_light(scene, "POINT", (2, -2, 4), energy=1000.0)


def _grid_mesh(name, nx, ny, step):
    me = bpy.data.meshes.new(name)
    xs, ys = np.meshgrid((np.arange(nx) - (nx - 1) / 2) * step, (np.arange(ny) - (ny - 1) / 2) * step)
    me.from_pydata([(float(x), float(y), 0.0) for x, y in zip(xs.ravel(), ys.ravel(), strict=True)], [], [])
    return me


def _triangle_mesh():
    me = bpy.data.meshes.new("triangle")
    me.from_pydata([(-1.5, 0, 0), (1.5, 0, 0), (0, 1.0, 0)], [], [(0, 1, 2)])
    return me


def _two_instancer_tree():
    """Geometry nodes: ico spheres on the even points, cones on the odd ones (two geometries, both
    evaluated meshes named "Mesh")."""
    tree = bpy.data.node_groups.new("two_instancers", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n, link = tree.nodes, tree.links.new
    gin, gout = n.new("NodeGroupInput"), n.new("NodeGroupOutput")
    index, modulo = n.new("GeometryNodeInputIndex"), n.new("ShaderNodeMath")
    modulo.operation, modulo.inputs[1].default_value = "MODULO", 2.0
    link(index.outputs[0], modulo.inputs[0])
    ico, cone = n.new("GeometryNodeMeshIcoSphere"), n.new("GeometryNodeMeshCone")
    ico.inputs["Radius"].default_value, ico.inputs["Subdivisions"].default_value = 0.35, 2
    cone.inputs["Radius Bottom"].default_value, cone.inputs["Depth"].default_value = 0.3, 0.7
    join = n.new("GeometryNodeJoinGeometry")
    for mesh, odd in ((ico, False), (cone, True)):
        inst = n.new("GeometryNodeInstanceOnPoints")
        link(gin.outputs[0], inst.inputs["Points"])
        link(mesh.outputs["Mesh"], inst.inputs["Instance"])
        if odd:
            link(modulo.outputs[0], inst.inputs["Selection"])
        else:
            invert = n.new("FunctionNodeBooleanMath")
            invert.operation = "NOT"
            link(modulo.outputs[0], invert.inputs[0])
            link(invert.outputs[0], inst.inputs["Selection"])
        link(inst.outputs[0], join.inputs[0])
    material = n.new("GeometryNodeSetMaterial")
    material.inputs["Material"].default_value = bpy.data.materials.get("blue") or principled("blue", (0.1, 0.2, 0.8))
    link(join.outputs[0], material.inputs["Geometry"])
    link(material.outputs[0], gout.inputs[0])
    return tree


def points_scene(scene) -> None:
    """Geometry nodes turn the vertices of a 4 x 3 grid into a point cloud of radius 0.3 (Cycles
    renders each point as a sphere), six hair curves of radius 0.06 in front; a floor and a point
    light."""
    clear_scene(scene)
    add_mesh(scene, "floor", make_mesh("plane", "floor"), material=principled("floor", (0.8, 0.8, 0.8)))
    grid = add_mesh(scene, "cloud", _grid_mesh("cloud", 4, 3, 1.1), (0, 0.3, 0.6))
    tree = bpy.data.node_groups.new("to_points", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n, link = tree.nodes, tree.links.new
    gin, gout, to_points = n.new("NodeGroupInput"), n.new("NodeGroupOutput"), n.new("GeometryNodeMeshToPoints")
    to_points.inputs["Radius"].default_value = 0.3
    material = n.new("GeometryNodeSetMaterial")
    material.inputs["Material"].default_value = principled("orange", (0.8, 0.4, 0.1))
    link(gin.outputs[0], to_points.inputs["Mesh"])
    link(to_points.outputs[0], material.inputs["Geometry"])
    link(material.outputs[0], gout.inputs[0])
    grid.modifiers.new("to_points", "NODES").node_group = tree
    hair = bpy.data.hair_curves.new("strands")
    hair.add_curves([5] * 6)
    x = np.repeat(np.linspace(-2.0, 2.0, 6), 5)
    z = np.tile(np.linspace(0.0, 1.6, 5), 6)
    position = np.stack([x + 0.25 * np.sin(2 * z), np.full_like(x, -1.2), z], -1).astype(np.float32)
    hair.attributes["position"].data.foreach_set("vector", position.ravel())
    hair.attributes.new("radius", "FLOAT", "POINT").data.foreach_set("value", np.full(30, 0.06, np.float32))
    hair.materials.append(principled("hair", (0.6, 0.5, 0.3)))
    strands = bpy.data.objects.new("strands", hair)
    scene.collection.objects.link(strands)
    scene.cycles_curves.shape = "THICK"  # round curves, as Whitted's tubes (Cycles' default is ribbons)
    add_camera(scene, (0, -6.5, 4.0), (62, 0, 0))
    add_light(scene, "POINT", (2, -2, 4), energy=1000.0)


def make_hdri(path: Path, centre: tuple[float, float], value: float = 12.0) -> None:
    """A 256 x 128 latlong EXR: a dim blue-grey sky and a bright warm patch around ``centre``
    (u from the left, v from the top, in [0, 1]), so that a turned dome is plain to see. The patch
    fades smoothly over many texels: the engines' texel conventions (Cycles' centres at
    (i + 1/2) / n, Mitsuba's envmap at i / (n - 1) in v) then change little."""
    import OpenImageIO as oiio

    h, w = 128, 256
    v, u = np.mgrid[0:h, 0:w]
    du = np.abs((u + 0.5) / w - centre[0])
    du = np.minimum(du, 1 - du) / 0.12
    dv = ((v + 0.5) / h - centre[1]) / 0.16
    weight = np.cos(np.clip(np.hypot(du, dv), 0, 1) * np.pi / 2) ** 2
    img = np.float32((0.15, 0.18, 0.25)) + weight[..., None] * np.float32((value, value * 0.8, value * 0.5))
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    out.write_image(img.astype(np.float32))
    out.close()


def hdri_scene(scene) -> None:
    """A floor, a ball and a box, with no light (the world lights them: :func:`set_world`)."""
    clear_scene(scene)
    add_mesh(scene, "floor", make_mesh("plane", "floor"), material=principled("floor", (0.8, 0.8, 0.8)))
    add_mesh(scene, "ball", make_mesh("sphere", "ball"), (0, 0, 1), principled("grey", (0.5, 0.5, 0.5)), smooth=True)
    add_mesh(scene, "box", make_mesh("cube", "box"), (1.2, 1.8, 0.5), principled("red", (0.8, 0.1, 0.1)))
    add_camera(scene, (0, -6.5, 4.0), (62, 0, 0))


def set_world(scene, hdri: Path | None, rotation_deg=None, strength=1.0, colour=(0.0, 0.0, 0.0)) -> None:
    """The world's Background: the HDRI (turned by a Mapping node when ``rotation_deg`` is given)
    at ``strength``, or a plain ``colour``."""
    world = scene.world
    tree = world.node_tree
    for node in [n for n in tree.nodes if n.type in ("TEX_ENVIRONMENT", "MAPPING", "TEX_COORD")]:
        tree.nodes.remove(node)
    # Cycles' world importance map costs 8 s here whatever its resolution; without it the world
    # is still direct light, found by BSDF samples: the same mean (measured 0.1 %), more noise,
    # hence the HDRI cases' 256 samples.
    world.cycles.sampling_method = "NONE"
    background = tree.nodes["Background"]
    background.inputs["Strength"].default_value = strength
    background.inputs["Color"].default_value = (*colour, 1.0)
    if hdri is None:
        return
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(hdri), check_existing=True)
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    if rotation_deg is not None:
        coords, mapping = tree.nodes.new("ShaderNodeTexCoord"), tree.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = [math.radians(a) for a in rotation_deg]
        tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
        tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])


def ortho_scene(scene) -> None:
    studio(scene, principled("grey", (0.5, 0.5, 0.5)), lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0))
    cam = scene.camera.data
    cam.type, cam.ortho_scale = "ORTHO", 9.0


def panorama_scene(scene) -> None:
    studio(scene, principled("grey", (0.5, 0.5, 0.5)), lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0))
    cam = scene.camera
    cam.location, cam.rotation_euler = (0.3, -3.0, 1.6), (math.radians(90), 0, math.radians(-10))
    cam.data.type, cam.data.panorama_type = "PANO", "EQUIRECTANGULAR"


def spot_blend_scene(scene, blend: float) -> None:
    studio(scene, principled("grey", (0.5, 0.5, 0.5)),
           lambda s: add_light(s, "SPOT", (0, 0, 5), energy=2000.0, spot_size=math.radians(70), spot_blend=blend))


# -- the job -----------------------------------------------------------------------------------

def job_export(out: Path, zip_path: str) -> dict:
    install(zip_path)
    scene = bpy.context.scene
    res: dict = {"renders": {}}
    hdri_a, hdri_b = out / "hdri_a.exr", out / "hdri_b.exr"
    make_hdri(hdri_a, (0.25, 0.45))  # Blender's u = 1/4 is +Y: behind the scene, seen from -Y
    make_hdri(hdri_b, (0.5, 0.3))  # u = 1/2 is +X; the Mapping below turns it 90 degrees about Z

    cases = {
        "instances": (instances_scene, None),
        "hdri_a": (hdri_scene, lambda s: set_world(s, hdri_a)),
        "hdri_b": (hdri_scene, lambda s: set_world(s, hdri_b, (0, 0, 90), 1.5)),
        "black": (hdri_scene, lambda s: set_world(s, None)),
        "ortho": (ortho_scene, None),
        "panorama": (panorama_scene, None),
        "spot_blend": (lambda s: spot_blend_scene(s, 0.6), None),
        "points": (points_scene, None),
    }
    for case, (build, world) in cases.items():
        build(scene)
        comparable_settings(scene, samples=CYCLES_SAMPLES["area" if case.startswith("hdri") else "default"])
        if case == "panorama":
            scene.render.resolution_x, scene.render.resolution_y = PANORAMA_SIZE
        if world is not None:
            world(scene)
        times = {}
        for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles")):
            times[tag] = render(scene, engine, str(out / f"{case}_{tag}.exr"))
            if tag == "whitted":
                res["renders"][case] = {"last": dict(engine_module().LAST_RENDER)}
        res["renders"][case]["seconds"] = times
        res["renders"][case]["usd"] = export_summary(scene, out / f"{case}.usdc")
    res["fisheye"] = fisheye(scene, out)
    res["notes"] = notes(scene, out)
    res["triangulation"] = triangulation(scene, out)
    return res


def export_summary(scene, path: Path) -> dict:
    """The writer's summary for the scene (binary USD), and what the reader makes of the file."""
    from whitted_plugin import usd

    depsgraph = bpy.context.evaluated_depsgraph_get()
    summary = export_module().write_stage(depsgraph, str(path))
    spec = usd.read(str(path))
    return {"meshes": summary.meshes, "instances": summary.instances, "warnings": summary.warnings,
            "reader_instances": len(spec.report.instances), "reader_warnings": [str(w) for w in spec.report.warnings],
            "projection": spec.camera.projection}


def fisheye(scene, out: Path) -> dict:
    """A fisheye panorama is refused before anything renders, with the camera named."""
    panorama_scene(scene)
    comparable_settings(scene)
    scene.camera.data.panorama_type = "FISHEYE_EQUISOLID"
    start = time.perf_counter()
    with contextlib.suppress(RuntimeError):  # the engine's report makes the operator raise
        render(scene, "WHITTED", str(out / "fisheye_whitted.exr"))
    return {"error": engine_module().LAST_RENDER.get("error"), "seconds": time.perf_counter() - start,
            "rendered": "render_seconds" in engine_module().LAST_RENDER}


def notes(scene, out: Path) -> dict:
    """The export's notes (visibility switches give none: they are written), a mix shader, a bump node,
    hair curves drawn as ribbons in Cycles; and the render UV map of a mesh with two."""
    studio(scene, principled("grey", (0.5, 0.5, 0.5)), lambda s: add_light(s, "POINT", (2, -2, 4), energy=1000.0))
    comparable_settings(scene)
    bpy.data.objects["box"].visible_shadow = False
    bpy.data.objects["box2"].visible_camera = False
    mix = bpy.data.materials.new("mixed")
    if mix.node_tree is None:
        mix.use_nodes = True
    nodes = mix.node_tree.nodes
    shader = nodes.new("ShaderNodeMixShader")
    mix.node_tree.links.new(nodes["Principled BSDF"].outputs[0], shader.inputs[1])
    mix.node_tree.links.new(shader.outputs[0], nodes["Material Output"].inputs["Surface"])
    bump = nodes.new("ShaderNodeBump")
    mix.node_tree.links.new(bump.outputs[0], nodes["Principled BSDF"].inputs["Normal"])
    ball = bpy.data.objects["ball"]
    ball.data.materials[0] = mix
    hair = bpy.data.hair_curves.new("hair")
    hair.add_curves([2])
    scene.collection.objects.link(bpy.data.objects.new("hair", hair))
    scene.cycles_curves.shape = "RIBBONS"
    floor = bpy.data.objects["floor"].data
    first, second = floor.uv_layers.new(name="first"), floor.uv_layers.new(name="second")
    n = len(floor.loops)
    first.uv.foreach_set("vector", np.zeros(2 * n, np.float32))
    second.uv.foreach_set("vector", np.tile(np.float32([0.25, 0.75]), n))
    floor.uv_layers.active, second.active_render = first, True
    depsgraph = bpy.context.evaluated_depsgraph_get()
    summary = export_module().write_stage(depsgraph, str(out / "notes.usda"))
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out / "notes.usda"))
    st = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/root/floor/mesh")).GetPrimvar("st").Get()
    return {"warnings": summary.warnings, "floor_st": np.asarray(st).reshape(-1, 2).mean(axis=0).tolist(),
            "objects": sorted(p.GetName() for p in stage.GetPrimAtPath("/root").GetChildren())}


def triangulation(scene, out: Path) -> dict:
    """Random (often concave, never planar) quads and triangles, exported: the written triangles
    against Blender's own ``loop_triangles``; and the normals' interpolation per shading."""
    clear_scene(scene)
    rng = np.random.default_rng(7)
    corners = [4] * 300 + [3] * 100
    verts = rng.normal(size=(sum(corners), 3))
    ends = np.cumsum(corners)
    faces = [tuple(range(e - c, e)) for e, c in zip(ends, corners, strict=True)]
    me = bpy.data.meshes.new("quads")
    me.from_pydata(verts.tolist(), [], faces)
    add_mesh(scene, "quads", me)
    add_mesh(scene, "smooth", make_mesh("sphere", "smooth"), (4, 0, 0), smooth=True)
    add_mesh(scene, "flat", make_mesh("cube", "flat"), (-4, 0, 0))
    add_camera(scene, (0, -10, 0), (90, 0, 0))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    export_module().write_stage(depsgraph, str(out / "triangulation.usdc"), integrator={})
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out / "triangulation.usdc"))
    written = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/root/quads/mesh")).GetFaceVertexIndicesAttr().Get())
    evaluated = bpy.data.objects["quads"].evaluated_get(depsgraph).data
    evaluated.calc_loop_triangles()
    blender = np.empty(3 * len(evaluated.loop_triangles), np.int32)
    evaluated.loop_triangles.foreach_get("vertices", blender)

    def interpolation(name):
        attr = UsdGeom.Mesh(stage.GetPrimAtPath(f"/root/{name}/mesh")).GetNormalsAttr()
        return attr.GetMetadata("interpolation") if attr.HasAuthoredValue() else None

    return {"same_triangles": bool(np.array_equal(written, blender)), "triangles": len(blender) // 3,
            "normals": {name: interpolation(name) for name in ("quads", "smooth", "flat")}}


JOBS = {"export": job_export}

if __name__ == "__main__":
    jobs.main(JOBS)
