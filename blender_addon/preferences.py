"""Add-on preferences: which Dr.Jit backends work on this machine, and what to install if none does."""

import bpy

from . import backend


class WHITTED_OT_refresh_backends(bpy.types.Operator):
    bl_idname = "whitted.refresh_backends"
    bl_label = "Check Again"
    bl_description = "Look for libLLVM and a usable NVIDIA GPU again"

    def execute(self, context):
        backend.report(refresh=True)
        return {"FINISHED"}


class WhittedPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        col.label(text="Backends")
        problem = backend.problem()
        for line in backend.describe():
            ok = line.endswith("usable") or " found at " in line
            col.label(text=line, icon="CHECKMARK" if ok else ("ERROR" if problem and line == problem else "X"))
        layout.operator(WHITTED_OT_refresh_backends.bl_idname, icon="FILE_REFRESH")


classes = (WHITTED_OT_refresh_backends, WhittedPreferences)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
