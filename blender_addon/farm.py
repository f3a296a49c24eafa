"""Render > Send Animation to Dask Scheduler: the file's frames rendered on a Dask cluster.

The operator writes every frame of the scene's range with the add-on's own USD writer (the stage
the engine renders, one file per frame, next to the .blend file in ``//whitted_farm/``) and starts
the ``whitted`` command line of a separate install::

    whitted render //whitted_farm/NAME_####.usdc --frames START-END:STEP --scheduler ADDRESS -o OUTPUT

in the background, its output in a log beside the frames. Blender itself loads no Dask: the
scheduler and the workers are a separate Python install of ``whitted-plugin`` with
``dask[distributed]`` (the workers need the same shared folder), so the add-on bundles nothing
more. Blender stays usable while the cluster renders; the frames land in OUTPUT as they finish.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import bpy
from bpy.props import StringProperty

from . import export

FOLDER = "whitted_farm"


def frame_files(blend_path: str) -> Path:
    """The per-frame USD files' pattern for a saved .blend file: ``DIR/whitted_farm/NAME_####.usdc``."""
    blend = Path(blend_path)
    return blend.parent / FOLDER / f"{blend.stem}_####.usdc"


def frame_path(pattern: Path, frame: int) -> Path:
    """``pattern`` with its ``####`` replaced by the zero-padded ``frame``."""
    return pattern.with_name(pattern.name.replace("####", f"{frame:04d}"))


def command(executable: str, scene_pattern: Path, frames: tuple[int, int, int], output: str,
            scheduler: str) -> list[str]:
    """The ``whitted render`` command line that renders the exported frames on ``scheduler`` (each
    file carries the size, camera and Whitted settings the engine would use)."""
    start, end, step = frames
    return [executable, "render", str(scene_pattern), "--frames", f"{start}-{end}:{step}", "-o", output,
            "--scheduler", scheduler]


class WHITTED_OT_send_to_farm(bpy.types.Operator):
    """Export every frame of the scene's range to USD and render them on a Dask scheduler with the
    whitted command line"""

    bl_idname = "whitted.send_to_farm"
    bl_label = "Send Animation to Dask Scheduler"
    bl_options = {"REGISTER"}  # noqa: RUF012 (Blender reads class-level sets)

    scheduler: StringProperty(name="Scheduler", default="tcp://127.0.0.1:8786",
                              description="Address of a running `dask scheduler`")
    output: StringProperty(name="Output", default="//render/frame_####.exr", subtype="FILE_PATH",
                           options={"PATH_SUPPORTS_BLEND_RELATIVE"},
                           description="Frames to write, '#' where the frame number goes (a folder every "
                                       "worker can write)")
    executable: StringProperty(name="whitted", default="whitted", subtype="FILE_PATH",
                               description="The whitted command of an install with dask[distributed]")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        if not bpy.data.filepath:
            self.report({"ERROR"}, "Whitted: save the .blend file first (the frames are exported beside it)")
            return {"CANCELLED"}
        if "#" not in self.output:
            self.report({"ERROR"}, f"Whitted: the output '{self.output}' needs '#' where the frame number goes")
            return {"CANCELLED"}
        exe = shutil.which(bpy.path.abspath(self.executable))
        if exe is None:
            self.report({"ERROR"}, f"Whitted: cannot run '{self.executable}': no such command")
            return {"CANCELLED"}
        scene = context.scene
        pattern = frame_files(bpy.data.filepath)
        pattern.parent.mkdir(exist_ok=True)
        output = bpy.path.abspath(self.output)
        Path(output).parent.mkdir(parents=True, exist_ok=True)
        frames = (scene.frame_start, scene.frame_end, max(1, scene.frame_step))
        current = scene.frame_current
        try:
            for f in range(frames[0], frames[1] + 1, frames[2]):
                scene.frame_set(f)
                export.write_stage(context.evaluated_depsgraph_get(), str(frame_path(pattern, f)),
                                   frame_set=scene.frame_set)
        except Exception as e:
            self.report({"ERROR"}, f"Whitted: cannot export frame {scene.frame_current}: {e}")
            return {"CANCELLED"}
        finally:
            scene.frame_set(current)
        argv = command(exe, pattern, frames, output, self.scheduler)
        # The other install's Python, not Blender's.
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        log = pattern.parent / f"{pattern.stem.rstrip('_#')}.log"
        with log.open("w") as f:
            subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True, env=env)
        n = len(range(frames[0], frames[1] + 1, frames[2]))
        self.report({"INFO"}, f"Whitted: {n} frames sent to {self.scheduler}; progress in {log}")
        return {"FINISHED"}


def menu_render(self, context):
    if context.scene.render.engine == "WHITTED":
        self.layout.operator(WHITTED_OT_send_to_farm.bl_idname, icon="NETWORK_DRIVE")


def register():
    bpy.utils.register_class(WHITTED_OT_send_to_farm)
    bpy.types.TOPBAR_MT_render.append(menu_render)


def unregister():
    bpy.types.TOPBAR_MT_render.remove(menu_render)
    bpy.utils.unregister_class(WHITTED_OT_send_to_farm)
