"""Blender panels: the sidebar tab, the Show Parts viewport overlay and the status bar's job progress."""
import bpy

from . import overlay, sidebar, status

classes = sidebar.classes


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    overlay.register()
    status.register()


def unregister():
    status.unregister()
    overlay.unregister()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
