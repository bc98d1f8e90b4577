"""Blender operators: thin glue that validates, calls modal_core, and writes results.

`properties` (the data a .blend keeps) registers first, then the preferences and the operators;
`tasks` (the running backend jobs and their timer) last, and it goes first on the way out, then
the solver processes (`modes`), so no process outlives the extension.
"""
import bpy

from . import animation, drive, drive_transfer, export, modes, preferences, prompt, properties, render, tasks, title_drive

classes = (
    *preferences.classes,
    *modes.classes,
    *drive.classes,
    *drive_transfer.classes,
    *title_drive.classes,
    *render.classes,
    *export.classes,
    *prompt.classes,
)


def register():
    properties.register()
    for cls in classes:
        bpy.utils.register_class(cls)
    animation.register()
    export.register()
    tasks.register()


def unregister():
    tasks.unregister()
    modes.unregister()
    export.unregister()
    animation.unregister()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    properties.unregister()
