"""Every PropertyGroup of the add-on: render settings (``scene.whitted``) and the material panel's
Whitted parameters (``material.whitted``)."""


import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty

ANTIALIASING = [
    ("NONE", "None", "One ray through each pixel's centre (the samples count is ignored)"),
    ("GRID", "Regular grid", "Supersampling on a regular n x n grid inside each pixel"),
    ("STRATIFIED", "Stratified", "One jittered sample in each cell of an n x n grid"),
    ("RANDOM", "Random", "Independent uniform samples"),
]
BACKENDS = [
    ("AUTO", "Automatic", "CUDA on a usable NVIDIA GPU, else the CPU (LLVM)"),
    ("CPU", "CPU (LLVM)", "Dr.Jit's LLVM backend on the CPU"),
    ("CUDA", "GPU (CUDA)", "Dr.Jit's CUDA backend on an NVIDIA GPU"),
]


class WhittedRenderSettings(bpy.types.PropertyGroup):
    samples: IntProperty(name="Samples", description="Camera rays per pixel", default=4, min=1, max=4096,
                         soft_max=256)
    preview_samples: IntProperty(name="Preview Samples", description="Camera rays per pixel in material "
                                 "previews", default=1, min=1, max=64)
    antialiasing: EnumProperty(name="Antialiasing", items=ANTIALIASING, default="STRATIFIED",
                               description="Where the samples of a pixel go")
    max_depth: IntProperty(name="Max Depth", description="Longest chain of rays, the eye ray included",
                           default=8, min=1, max=64)
    shading: EnumProperty(name="Shading", default="physical", items=[
        ("physical", "Physical", "The scene's materials and lights in physical units, as Cycles renders them"),
        ("classic", "Classic", "Whitted's 1980 formula, without the 1/pi"),
    ])
    ambient: FloatVectorProperty(name="Ambient", subtype="COLOR", size=3, min=0.0, soft_max=1.0,
                                 default=(0.0, 0.0, 0.0), description="Ambient colour added at every hit")
    shadows: EnumProperty(name="Shadows", default="opaque", items=[
        ("opaque", "Opaque", "Every surface blocks shadow rays (Whitted's, and Cycles' without caustics)"),
        ("transmissive", "Transmissive", "Shadow rays pass through glass, tinted by it"),
    ])
    area_samples: IntProperty(name="Area Light Samples", description="Stratified shadow rays per area light "
                              "and shaded point", default=16, min=1, max=1024)
    hide_emitters: BoolProperty(name="Hide Emitters", default=False,
                                description="Hide lights and the world seen directly by the camera")
    backend: EnumProperty(name="Backend", items=BACKENDS, default="AUTO")
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the sample positions")
    pass_lanes: IntProperty(name="Pass Size", default=4096, min=1, max=1 << 20, subtype="UNSIGNED",
                            description="Thousands of samples (1024) traced per pass: bounds memory, and "
                            "Escape stops the render within one pass")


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
