"""Blender operators: thin glue that validates, calls modal_core, and writes results.

`properties` (the data a .blend keeps) registers first; the operator modules after it.
"""
import bpy

from . import drive, modes, properties, render

classes = (
    *modes.classes,
    *drive.classes,
    *render.classes,
)


def register():
    properties.register()
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    properties.unregister()
