"""Migrations of the add-on's settings in files saved by older versions, as Cycles' ``version_update.py``.

``do_versions`` runs after every file load (``load_post``). Each scene remembers the settings
version it was last migrated to (``scene.whitted["settings_version"]``); each migration runs on the
scenes below its version, and is written so that running it twice changes nothing (a scene made
before the version key existed has none, whatever it holds).
"""

import bpy

from . import schema


def _float_settings_from_integers(scene) -> None:
    """A float setting stored as an integer (``memory_budget`` was an IntProperty before the
    schema) would be ignored by Blender, which reads a stored value only where its type matches:
    keep the user's value as a float."""
    w = scene.whitted
    for name in (s.name for s in schema.blender_settings() if s.kind == "float"):
        raw = w.get(name)
        if isinstance(raw, int):
            del w[name]
            setattr(w, name, float(raw))


# (version, migration), in order: a scene at a lower version gets every later migration.
MIGRATIONS = ((1, _float_settings_from_integers),)
VERSION = MIGRATIONS[-1][0]


@bpy.app.handlers.persistent
def do_versions(_=None) -> None:
    """Bring every scene's Whitted settings up to :data:`VERSION`."""
    for scene in bpy.data.scenes:
        w = getattr(scene, "whitted", None)
        if w is None or scene.library is not None:  # linked scenes are read-only
            continue
        stored = int(w.get("settings_version", 0))
        for version, migrate in MIGRATIONS:
            if stored < version:
                migrate(scene)
        if stored < VERSION:
            w["settings_version"] = VERSION


def register():
    bpy.app.handlers.load_post.append(do_versions)


def unregister():
    if do_versions in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(do_versions)
