"""Every PropertyGroup of the add-on: render settings (``scene.whitted``) and the material panel's
Whitted parameters (``material.whitted``).

The integrator's settings in ``scene.whitted`` are made from ``whitted_plugin.settings`` (one
property per setting with a Blender label, named as the setting); the export reads them back by name.
"""


import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty

from . import schema

# Explicit numbers: a .blend file stores the number, and these keep the first version's meaning.
ANTIALIASING = [
    ("RANDOM", "Random", "Sampler: independent uniform samples (Mitsuba's independent sampler), Samples per "
     "pixel", 3),
    ("STRATIFIED", "Stratified", "Sampler: one random sample in each cell of an n x n grid, n = round(sqrt("
     "Samples)) (Mitsuba's stratified sampler)", 2),
    ("GRID", "Grid", "The cell centres of an n x n grid in each pixel, n = round(sqrt(Samples)); the same "
     "samples every render", 1),
    ("JITTER", "Jitter", "Grids of Jitter Cells x Jitter Cells, each sample placed randomly in its cell; as "
     "many grids as make about Samples", 4),
    ("ADAPTIVE", "Adaptive", "Whitted's adaptive supersampling: pixel corners and centres, subdivided where "
     "they differ by more than the threshold (Samples is not used)", 5),
    ("NONE", "None", "One ray through each pixel's centre (Samples is not used)", 0),
]
BACKENDS = [
    ("AUTO", "Automatic", "CUDA on a usable NVIDIA GPU, else the CPU (LLVM)"),
    ("CPU", "CPU (LLVM)", "Dr.Jit's LLVM backend on the CPU"),
    ("CUDA", "GPU (CUDA)", "Dr.Jit's CUDA backend on an NVIDIA GPU"),
]


def _range(setting, cast) -> dict:
    out = {}
    if setting.minimum is not None:
        out["min"] = cast(setting.minimum)
    if setting.maximum is not None:
        out["max"] = cast(setting.maximum)
    if setting.soft_max is not None:
        out["soft_max"] = cast(setting.soft_max)
    return out


def setting_property(setting):
    """The Blender property of one integrator setting (``whitted_plugin.settings.Setting``): its
    label, tooltip, default and range come from the schema."""
    common = {"name": setting.blender, "description": setting.doc.rstrip(".")}
    kind = setting.kind
    if kind == "int":
        return IntProperty(default=int(setting.default), **_range(setting, int), **common)
    if kind == "float":
        return FloatProperty(default=float(setting.default), **_range(setting, float), **common)
    if kind == "bool":
        return BoolProperty(default=bool(setting.default), **common)
    if kind == "choice":
        # Explicit numbers (the choice's place in the schema): a .blend file stores the number.
        docs = setting.choice_docs or [setting.doc.rstrip(".")] * len(setting.choices)
        pairs = zip(setting.choices, docs, strict=True)
        items = [(c, c.replace("_", " ").title(), doc, i) for i, (c, doc) in enumerate(pairs)]
        return EnumProperty(items=items, default=setting.default, **common)
    if kind == "rgb":
        return FloatVectorProperty(size=3, subtype=setting.blender_subtype, default=tuple(setting.default),
                                   **_range(setting, float), **common)
    raise TypeError(f"no Blender property for the {kind} setting {setting.name!r}")


class WhittedRenderSettings(bpy.types.PropertyGroup):
    """``scene.whitted``: the add-on's own settings (samples, antialiasing, backend, seed), then one
    property per integrator setting that has a Blender label (:func:`.schema.blender_settings`)."""

    samples: IntProperty(name="Samples", description="Camera rays per pixel", default=4, min=1, max=4096,
                         soft_max=256)
    preview_samples: IntProperty(name="Preview Samples", description="Camera rays per pixel in material "
                                 "previews", default=1, min=1, max=64)
    antialiasing: EnumProperty(name="Antialiasing", items=ANTIALIASING, default="STRATIFIED",
                               description="Where the samples of a pixel go")
    jitter_grid: IntProperty(name="Jitter Cells", description="Cells per side of a jittered grid", default=2,
                             min=1, max=16)
    backend: EnumProperty(name="Backend", items=BACKENDS, default="AUTO")
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the sample positions")


def _add_integrator_properties(cls) -> None:
    for setting in schema.blender_settings():
        assert setting.name not in cls.__annotations__, setting.name
        cls.__annotations__[setting.name] = setting_property(setting)


_add_integrator_properties(WhittedRenderSettings)


class WhittedMaterialSettings(bpy.types.PropertyGroup):
    use_override: BoolProperty(name="Whitted Parameters", default=False,
                               description="Use these values instead of those derived from the node tree")
    reflectivity: FloatVectorProperty(name="Reflectivity", subtype="COLOR", size=3, min=0.0, max=1.0,
                                      default=(0.0, 0.0, 0.0), description="k_s, weight of the mirror ray")
    transmittance: FloatVectorProperty(name="Transmittance", subtype="COLOR", size=3, min=0.0, max=1.0,
                                       default=(0.0, 0.0, 0.0), description="k_t, weight of the refracted ray")
    ior: FloatProperty(name="IOR", default=1.5, min=0.01, soft_min=1.0, soft_max=3.0,
                       description="Index of refraction, inside over outside")
    exponent: FloatProperty(name="Highlight Exponent", default=32.0, min=0.0, soft_max=1000.0,
                            description="Phong exponent of the highlight")
    fresnel: BoolProperty(name="Fresnel", default=True,
                          description="Weight reflection and refraction by the exact dielectric Fresnel term")
    glossy_reflection: BoolProperty(name="Glossy Highlight", default=False,
                                    description="The Phong highlight also reflects the scene: it sends glossy "
                                                "rays (render setting Glossy Depth), not only shadow rays")


classes = (WhittedRenderSettings, WhittedMaterialSettings)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.whitted = PointerProperty(type=WhittedRenderSettings)
    bpy.types.Material.whitted = PointerProperty(type=WhittedMaterialSettings)


def unregister():
    del bpy.types.Material.whitted
    del bpy.types.Scene.whitted
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
