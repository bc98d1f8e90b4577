"""Helpers that exist for the Blender side, free of bpy: the basis as a .blend keeps it and the checks that the curve still matches it."""
