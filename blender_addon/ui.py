"""Panels, chosen per engine through ``COMPAT_ENGINES``. Nothing renders here."""

import bpy

ENGINE = "WHITTED"

# Blender's own panels that make sense for this engine (lights, camera, output, materials, world).
BLENDER_PANELS = (
    "RENDER_PT_format", "RENDER_PT_format_presets", "RENDER_PT_frame_range", "RENDER_PT_output",
    "RENDER_PT_encoding", "RENDER_PT_color_management", "RENDER_PT_color_management_curves",
    "DATA_PT_context_light", "DATA_PT_preview", "DATA_PT_light", "DATA_PT_EEVEE_light", "DATA_PT_spot",
    "DATA_PT_context_camera", "DATA_PT_lens", "DATA_PT_camera", "DATA_PT_camera_display",
    "DATA_PT_camera_safe_areas", "DATA_PT_camera_background_image", "CAMERA_PT_presets",
    "MATERIAL_PT_preview", "EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface",
    "MATERIAL_PT_viewport", "WORLD_PT_context_world", "EEVEE_WORLD_PT_surface",
    "VIEWLAYER_PT_layer", "VIEWLAYER_PT_layer_passes",
)


def _blender_panels():
    for name in BLENDER_PANELS:
        panel = getattr(bpy.types, name, None)
        if panel is not None and hasattr(panel, "COMPAT_ENGINES"):
            yield panel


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


classes = (WHITTED_RENDER_PT_sampling, WHITTED_RENDER_PT_tracing, WHITTED_RENDER_PT_performance,
           WHITTED_MATERIAL_PT_whitted)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for panel in _blender_panels():
        panel.COMPAT_ENGINES.add(ENGINE)


def unregister():
    for panel in _blender_panels():
        panel.COMPAT_ENGINES.discard(ENGINE)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
