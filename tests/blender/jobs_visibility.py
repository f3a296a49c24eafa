"""The visibility job: Object > Visibility (ray visibility and holdout) through the add-on, against
Cycles, every variant in one Blender subprocess.

    python jobs_visibility.py visibility OUT_DIR ZIP

Run the way ``conftest.py`` runs ``jobs.py`` (a private ``BLENDER_USER_RESOURCES``); it writes
``OUT_DIR/visibility.json`` and the renders (``CASE_whitted.exr``, ``CASE_cycles.exr``).
"""

from __future__ import annotations

from pathlib import Path

import bpy
import jobs
from jobs import SCENES, comparable_settings, engine_module, install, render


def _camera_hidden(scene):
    bpy.data.objects["ball"].visible_camera = False  # its shadow stays, and it still shows in nothing else


def _shadow_hidden(scene):
    bpy.data.objects["ball"].visible_shadow = False


def _glossy_hidden(scene):  # the mirror ball no longer reflects the floor (the biggest thing in it)
    bpy.data.objects["floor"].visible_glossy = False


def _transmission_hidden(scene):  # behind the glass ball the floor is gone
    bpy.data.objects["floor"].visible_transmission = False


def _holdout(scene):
    bpy.data.objects["ball"].is_holdout = True
    scene.render.film_transparent = True


def _holdout_in_mirror(scene):  # the floor is a hole to the camera; the mirror ball still reflects it
    bpy.data.objects["floor"].is_holdout = True
    scene.render.film_transparent = True


def _collection_holdout(scene):  # View Layer > Holdout on the collection holding the box
    coll = bpy.data.collections.new("held")
    scene.collection.children.link(coll)
    box = bpy.data.objects["box"]
    scene.collection.objects.unlink(box)
    coll.objects.link(box)
    scene.view_layers[0].layer_collection.children["held"].holdout = True
    scene.render.film_transparent = True


def _no_whitted_ray(scene):  # diffuse and volume visibility: no Whitted ray, so nothing changes
    ball = bpy.data.objects["ball"]
    ball.visible_diffuse = ball.visible_volume_scatter = False


# case -> (base scene of jobs.SCENES, the switches it turns)
VARIANTS = {
    "camera": ("point", _camera_hidden),
    "shadow": ("point", _shadow_hidden),
    "glossy": ("mirror", _glossy_hidden),
    "transmission": ("glass", _transmission_hidden),
    "holdout": ("point", _holdout),
    "holdout_in_mirror": ("mirror", _holdout_in_mirror),
    "collection_holdout": ("point", _collection_holdout),
    "no_whitted_ray": ("point", _no_whitted_ray),
}


def job_visibility(out: Path, zip_path: str) -> dict:
    install(zip_path)
    scene = bpy.context.scene
    panel = getattr(bpy.types, "WHITTED_OBJECT_PT_visibility_rays", None)
    res: dict = {"renders": {}, "panel": None if panel is None else {
        "parent": panel.bl_parent_id, "engines": sorted(panel.COMPAT_ENGINES),
        "parent_shown": "WHITTED" in bpy.types.OBJECT_PT_visibility.COMPAT_ENGINES}}
    for case, (base, switch) in VARIANTS.items():
        SCENES[base](scene)
        comparable_settings(scene)
        switch(scene)
        seconds = {}
        for engine, tag in (("WHITTED", "whitted"), ("CYCLES", "cycles")):
            seconds[tag] = render(scene, engine, str(out / f"{case}_{tag}.exr"))
            if tag == "whitted":
                last = dict(engine_module().LAST_RENDER)
        res["renders"][case] = {"last": last, "seconds": seconds}
        SCENES[base](scene)  # the same scene with every switch on: what the switches changed
        comparable_settings(scene)
        scene.render.film_transparent = switch in (_holdout, _holdout_in_mirror, _collection_holdout)
        render(scene, "WHITTED", str(out / f"{case}_plain.exr"))
    return res


JOBS = {"visibility": job_visibility}

if __name__ == "__main__":
    jobs.main(JOBS)
