"""Modal Kinetic Typography: animate a letter from its own vibration modes (Blender extension).

This file only registers; the math lives in `modal_core` (no bpy), the diffusion backend in
`sds_backend` (its own process). The Blender modules are imported in `register` so the core's
test suite can import this package's subpackages without Blender.
"""


def _modules():
    from . import operators, panels
    return (operators, panels)


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
