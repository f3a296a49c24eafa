"""Every PropertyGroup of the add-on: render settings (``scene.whitted``) and the material panel's
Whitted parameters (``material.whitted``)."""


import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty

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


class WhittedRenderSettings(bpy.types.PropertyGroup):
    samples: IntProperty(name="Samples", description="Camera rays per pixel", default=4, min=1, max=4096,
                         soft_max=256)
    preview_samples: IntProperty(name="Preview Samples", description="Camera rays per pixel in material "
                                 "previews", default=1, min=1, max=64)
    antialiasing: EnumProperty(name="Antialiasing", items=ANTIALIASING, default="STRATIFIED",
                               description="Where the samples of a pixel go")
    jitter_grid: IntProperty(name="Jitter Cells", description="Cells per side of a jittered grid", default=2,
                             min=1, max=16)
    aa_threshold: FloatVectorProperty(name="Threshold", size=3, min=0.0, max=1.0, default=(0.25, 0.2, 0.4),
                                      description="Adaptive: per-channel (red, green, blue) contrast "
                                      "(max - min) / (max + min) above which a cell is subdivided")
    aa_max_level: IntProperty(name="Max Level", default=3, min=0, max=6,
                              description="Adaptive: deepest subdivision, up to 2^level x 2^level samples "
                              "in a pixel")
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
    memory_budget: IntProperty(name="Memory Budget", default=1024, min=1, soft_max=16384, subtype="UNSIGNED",
                               description="Megabytes a pass may use: larger renders run in more passes "
                               "(Escape stops after the current pass)")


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
