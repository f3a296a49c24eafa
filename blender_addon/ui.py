"""Panels, chosen per engine through ``COMPAT_ENGINES``. Nothing renders here.

At registration the engine joins every panel of Blender's that is marked for any engine
(``BLENDER_RENDER`` in its ``COMPAT_ENGINES``: mesh data, object visibility, physics, output,
custom properties ...), as Cycles' and the well-known external engines do, and the EEVEE panels
of :data:`BLENDER_PANELS`; :data:`SKIPPED_PANELS` stay hidden. It leaves at unregistration the sets
it joined, and only those (some sets are shared by several panels).
"""

import bpy

from . import pipeline

ENGINE = "WHITTED"

# EEVEE's and Workbench's panels that show what this engine renders (the light with its spot
# shape, the camera's depth of field, materials, the world, the Passes parent panel).
BLENDER_PANELS = (
    "RENDER_PT_format", "RENDER_PT_format_presets", "RENDER_PT_frame_range", "RENDER_PT_output",
    "RENDER_PT_encoding", "RENDER_PT_color_management", "RENDER_PT_color_management_curves",
    "DATA_PT_context_light", "DATA_PT_preview", "DATA_PT_EEVEE_light", "NODE_DATA_PT_EEVEE_light", "DATA_PT_spot",
    "DATA_PT_context_camera", "DATA_PT_lens", "DATA_PT_camera", "DATA_PT_camera_display",
    "DATA_PT_camera_safe_areas", "DATA_PT_camera_background_image", "CAMERA_PT_presets",
    "DATA_PT_camera_dof", "DATA_PT_camera_dof_aperture",
    "MATERIAL_PT_preview", "EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface",
    "MATERIAL_PT_viewport", "WORLD_PT_context_world", "EEVEE_WORLD_PT_surface",
    "VIEWLAYER_PT_layer", "VIEWLAYER_PT_layer_passes",
)
# Marked BLENDER_RENDER but shown by a fuller panel above: the generic Light panels draw the
# light's type alone (DATA_PT_EEVEE_light draws it and everything else).
SKIPPED_PANELS = frozenset({"DATA_PT_light", "NODE_DATA_PT_light"})

_joined: list = []  # the COMPAT_ENGINES sets this add-on added ENGINE to


def _all_panels():
    seen, todo = set(), list(bpy.types.Panel.__subclasses__())
    while todo:
        cls = todo.pop()
        if cls not in seen:
            seen.add(cls)
            todo += cls.__subclasses__()
    return seen


def blender_panels() -> list:
    """Blender's panels this engine shows: the ``BLENDER_RENDER`` ones and :data:`BLENDER_PANELS`,
    less :data:`SKIPPED_PANELS` and the add-on's own."""
    named = set(BLENDER_PANELS)
    out = []
    for panel in _all_panels():
        engines = getattr(panel, "COMPAT_ENGINES", None)
        name = panel.__name__
        if not isinstance(engines, set) or name in SKIPPED_PANELS or name.startswith("WHITTED_"):
            continue
        if "BLENDER_RENDER" in engines or name in named:
            out.append(panel)
    return sorted(out, key=lambda p: p.__name__)


def _join_blender_panels() -> None:
    for panel in blender_panels():
        engines = panel.COMPAT_ENGINES
        if ENGINE not in engines:
            engines.add(ENGINE)
            _joined.append(engines)


def _leave_blender_panels() -> None:
    while _joined:
        _joined.pop().discard(ENGINE)


class WhittedButtonsPanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    COMPAT_ENGINES = {ENGINE}  # noqa: RUF012 (Blender reads class-level sets)

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class WHITTED_RENDER_PT_sampling(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Sampling"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.whitted
        col = layout.column()
        col.prop(s, "antialiasing")
        sub = col.column()
        sub.active = s.antialiasing not in ("NONE", "ADAPTIVE")
        sub.prop(s, "samples")
        if s.antialiasing == "JITTER":
            col.prop(s, "jitter_grid")
        if s.antialiasing == "ADAPTIVE":
            col.prop(s, "aa_threshold")
            col.prop(s, "aa_max_level")
        col.prop(s, "preview_samples")
        col.prop(s, "seed")


class WHITTED_RENDER_PT_tracing(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Ray Tracing"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.whitted
        col = layout.column()
        col.prop(s, "max_depth")
        col.prop(s, "min_weight")
        col.prop(s, "shading")
        col.prop(s, "ambient")
        col.prop(s, "shadows")
        col.prop(s, "area_samples")
        col.prop(s, "glossy_depth")
        col.prop(s, "glossy_samples")
        col.prop(s, "hide_emitters")


class WHITTED_RENDER_PT_performance(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Performance"
    bl_context = "render"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012

    def draw(self, context):
        from . import backend

        layout = self.layout
        layout.use_property_split = True
        s = context.scene.whitted
        layout.prop(s, "backend")
        layout.prop(s, "memory_budget")
        layout.prop(s, "schedule")
        problem = backend.problem(s.backend)
        if problem:
            layout.label(text=problem, icon="ERROR")


class WHITTED_MATERIAL_PT_whitted(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Whitted"
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        return context.material is not None and super().poll(context)

    def draw_header(self, context):
        self.layout.prop(context.material.whitted, "use_override", text="")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        m = context.material.whitted
        col = layout.column()
        col.active = m.use_override
        col.prop(m, "reflectivity")
        col.prop(m, "transmittance")
        col.prop(m, "ior")
        col.prop(m, "exponent")
        col.prop(m, "fresnel")
        col.prop(m, "glossy_reflection")


class WHITTED_RENDER_PT_film(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Film"
    bl_context = "render"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(context.scene.render, "film_transparent", text="Transparent")
        col = layout.column(align=True)
        col.label(text="Pixel Filter: Box, 1 pixel (each pixel is the mean of its own samples)")


class WHITTED_RENDER_PT_motion_blur(WhittedButtonsPanel, bpy.types.Panel):
    bl_label = "Motion Blur"
    bl_context = "render"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012

    def draw_header(self, context):
        self.layout.prop(context.scene.render, "use_motion_blur", text="")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        rd = context.scene.render
        layout.active = rd.use_motion_blur
        col = layout.column()
        col.prop(rd, "motion_blur_position", text="Position")
        col.prop(rd, "motion_blur_shutter")
        col.prop(context.scene.whitted, "time_samples")


class WHITTED_OBJECT_PT_visibility_rays(WhittedButtonsPanel, bpy.types.Panel):
    """Object > Visibility > Ray Visibility and Holdout, which Blender's panel draws for EEVEE only and
    Cycles in its own panels (written by ``export/visibility.py``)."""

    bl_label = "Ray Visibility"
    bl_context = "object"
    bl_parent_id = "OBJECT_PT_visibility"
    GEOMETRY = {"MESH", "CURVE", "SURFACE", "META", "FONT", "CURVES", "POINTCLOUD"}  # noqa: RUF012

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type in cls.GEOMETRY and super().poll(context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        ob = context.object
        col = layout.column(heading="Ray Visibility")
        col.prop(ob, "visible_camera", text="Camera", toggle=False)
        col.prop(ob, "visible_glossy", text="Glossy", toggle=False)
        col.prop(ob, "visible_transmission", text="Transmission", toggle=False)
        col.prop(ob, "visible_shadow", text="Shadow", toggle=False)
        col = layout.column(heading="Mask")
        col.prop(ob, "is_holdout", toggle=False)


class WhittedPassesPanel(WhittedButtonsPanel):
    bl_context = "view_layer"
    bl_parent_id = "VIEWLAYER_PT_layer_passes"

    def draw_switches(self, context, names):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column(heading="Include", align=True)
        for p in pipeline.PASSES:
            if p.name in names:
                col.prop(context.view_layer, p.switch, text=p.name)


class WHITTED_VIEWLAYER_PT_passes_data(WhittedPassesPanel, bpy.types.Panel):
    bl_label = "Data"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.column(heading="Include").prop(context.view_layer, "use_pass_combined")
        self.draw_switches(context, ("Depth", "Mist", "Position", "Normal", "UV", "Object Index"))


class WHITTED_VIEWLAYER_PT_passes_light(WhittedPassesPanel, bpy.types.Panel):
    bl_label = "Light"

    def draw(self, context):
        self.draw_switches(context, ("Diffuse Color", "Emission"))


classes = (WHITTED_RENDER_PT_sampling, WHITTED_RENDER_PT_tracing, WHITTED_RENDER_PT_film,
           WHITTED_RENDER_PT_motion_blur, WHITTED_RENDER_PT_performance, WHITTED_MATERIAL_PT_whitted,
           WHITTED_VIEWLAYER_PT_passes_data, WHITTED_VIEWLAYER_PT_passes_light, WHITTED_OBJECT_PT_visibility_rays)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    _join_blender_panels()


def unregister():
    _leave_blender_panels()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
