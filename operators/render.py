"""Set Up Render: a camera square on the letter, a light, an ink material and a plain world,
shown with the Standard view transform.

Plain Principled BSDF, a sun and a world colour render alike in Cycles and EEVEE. Running it again
reuses the same camera, light, material and world, so it only re-frames.
"""
import math

import bpy
from mathutils import Euler, Vector

from . import animation
from .curve_operator import ModalCurveOperator

CAMERA, LIGHT, INK, WORLD = "Modal Camera", "Modal Light", "Modal Ink", "Modal World"
MARGIN = 1.4  # frame wider than the rest shape: the drive moves parts past it
INK_COLOUR = (0.02, 0.04, 0.18, 1.0)
PAPER_COLOUR = (0.92, 0.91, 0.87)


def _object(name, data):
    obj = bpy.data.objects.get(name)
    if obj is None:
        obj = bpy.data.objects.new(name, data)
    return obj


def _link(scene, obj):
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)


def _ink():
    material = bpy.data.materials.get(INK)
    if material is None:
        material = bpy.data.materials.new(INK)
        material.use_nodes = True
        bsdf = material.node_tree.nodes["Principled BSDF"]
        bsdf.inputs["Base Color"].default_value = INK_COLOUR
        bsdf.inputs["Roughness"].default_value = 0.6
        material.diffuse_color = INK_COLOUR  # the viewport's solid colour
    return material


def _world():
    world = bpy.data.worlds.get(WORLD)
    if world is None:
        world = bpy.data.worlds.new(WORLD)
        world.use_nodes = True
        world.node_tree.nodes["Background"].inputs["Color"].default_value = (*PAPER_COLOUR, 1.0)
        world.color = PAPER_COLOUR
    return world


def frame_letters(scene, objects) -> None:
    """Camera, light, material and world for the letters (one, or a title's glyphs, facing the way
    the first faces); the scene's frame range becomes one loop (whole frames covering it, for a loop
    that fills none; a Once: its action, a strike: its ring-down). ValueError, before anything is written, for settings that cannot play."""
    try:
        frames, _ = animation.played_frames(objects)
    except animation.NoWholeLoops as exc:  # a tempo's loop at 29.97 fps: the range covers one loop
        frames = range(exc.start, exc.start + math.ceil(exc.length))
    except ValueError:  # glyphs edited to loop differently: the first one's loop, as shown in its panel
        frames, _ = animation.played_frames(objects[:1])  # settings that cannot play raise here
    corners = [obj.matrix_world @ Vector(c) for obj in objects for c in obj.bound_box]
    centre = sum(corners, Vector()) / len(corners)
    rotation = objects[0].matrix_world.to_quaternion()
    # Extents along the letter's own x and y, whatever way it faces.
    axes = [rotation @ Vector(v) for v in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]
    width, height, depth = (max(c.dot(a) for c in corners) - min(c.dot(a) for c in corners) for a in axes)
    x, y = scene.render.resolution_x, scene.render.resolution_y
    # An orthographic camera's scale spans the wider side of the image.
    span = max(width, height * x / y) if x >= y else max(width * y / x, height)

    camera = _object(CAMERA, bpy.data.cameras.get(CAMERA) or bpy.data.cameras.new(CAMERA))
    camera.data.type = 'ORTHO'
    camera.data.ortho_scale = MARGIN * span
    distance = 2 * max(width, height) + depth
    camera.data.clip_end = 4 * distance
    camera.rotation_mode = 'QUATERNION'
    camera.rotation_quaternion = rotation
    camera.location = centre + axes[2] * distance
    _link(scene, camera)
    scene.camera = camera

    light = _object(LIGHT, bpy.data.lights.get(LIGHT) or bpy.data.lights.new(LIGHT, 'SUN'))
    light.data.energy = 1.5
    light.rotation_mode = 'QUATERNION'
    # From the upper left, in front: a bevel or extrude catches some shading, the face stays lit.
    light.rotation_quaternion = rotation @ Euler((-0.4, -0.4, 0.0)).to_quaternion()
    light.location = camera.location
    _link(scene, light)

    for obj in objects:
        if not obj.data.materials:
            obj.data.materials.append(_ink())
    scene.world = _world()
    # Graphic, not photographic: colours as chosen, paper stays paper (Filmic/AgX would grey it).
    scene.view_settings.view_transform = 'Standard'
    scene.frame_start, scene.frame_end = frames[0], frames[-1]


class MKT_OT_setup_render(ModalCurveOperator, bpy.types.Operator):
    """Frame the letter with a camera and a light, give it an ink material if it has none, and set the
    frame range to one loop, a Once's action or a strike's ring-down (Cycles and EEVEE)"""
    bl_idname = "mkt.setup_render"
    bl_label = "Set Up Render"

    def apply(self, context, obj):
        try:
            frame_letters(context.scene, [obj])
        except ValueError as problem:
            self.report({'ERROR'}, f"'{obj.name}': {problem}")
            return {'CANCELLED'}
        return {'FINISHED'}


classes = (
    MKT_OT_setup_render,
)
