"""File > Export > Whitted USD (.usda): the USD file the engine renders, to render it later."""

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from . import export


class WHITTED_OT_export_usd(bpy.types.Operator, ExportHelper):
    """Write the scene as the Whitted engine renders it (render with `whitted render FILE.usda`)"""

    bl_idname = "whitted.export_usd"
    bl_label = "Export Whitted USD"
    bl_options = {"PRESET"}  # noqa: RUF012 (Blender reads class-level sets)
    filename_ext = ".usda"
    filter_glob: StringProperty(default="*.usda;*.usd;*.usdc", options={"HIDDEN"})

    def execute(self, context):
        depsgraph = context.evaluated_depsgraph_get()
        try:
            # frame_set: the motion-blur time samples around the frame (when Motion Blur is on)
            summary = export.write_stage(depsgraph, self.filepath, frame_set=context.scene.frame_set)
        except Exception as e:
            self.report({"ERROR"}, f"Whitted: cannot write '{self.filepath}': {e}")
            return {"CANCELLED"}
        for warning in summary.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"Wrote {summary.meshes} meshes, {summary.instances} instances, "
                              f"{summary.lights} lights to {self.filepath}")
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(WHITTED_OT_export_usd.bl_idname, text="Whitted USD (.usda)")


def register():
    bpy.utils.register_class(WHITTED_OT_export_usd)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.utils.unregister_class(WHITTED_OT_export_usd)
