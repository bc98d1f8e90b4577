"""Set Up Render, then a small Cycles frame: the ink is where the evaluated letter is."""
import numpy as np
import pytest

from tests.blender import harness

SIZE = 64


def render(bpy, path, engine='CYCLES', size=(SIZE, SIZE)):
    scene = bpy.context.scene
    scene.render.engine = engine
    if engine == 'CYCLES':
        scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = 'CPU', 4, False
    else:
        scene.eevee.taa_render_samples = 4
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(path))
    pixels = np.array(image.pixels[:]).reshape(size[1], size[0], 4)[::-1]  # Blender's rows run bottom-up
    bpy.data.images.remove(image)
    return pixels[..., :3].mean(axis=2) < 0.5  # dark ink on light paper


def expected_ink(bpy, obj):
    """Pixels whose centres fall inside the evaluated letter's triangles, seen by the scene camera."""
    from bpy_extras.object_utils import world_to_camera_view
    scene = bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    mesh.calc_loop_triangles()
    world = [obj.matrix_world @ v.co for v in mesh.vertices]
    xy = np.array([world_to_camera_view(scene, scene.camera, p)[:2] for p in world]) * SIZE
    xy[:, 1] = SIZE - xy[:, 1]  # image rows from the top
    tris = xy[np.array([t.vertices[:] for t in mesh.loop_triangles])]
    evaluated.to_mesh_clear()
    centres = np.stack(np.meshgrid(np.arange(SIZE) + 0.5, np.arange(SIZE) + 0.5), axis=-1).reshape(-1, 2)
    return np.array([_in_any_triangle(p, tris) for p in centres]).reshape(SIZE, SIZE)


def _in_any_triangle(p, tris):
    edges = [(tris[:, i], tris[:, (i + 1) % 3]) for i in range(3)]
    sides = np.stack([(v[:, 0] - u[:, 0]) * (p[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[0] - u[:, 0])
                      for u, v in edges])
    return bool(((sides >= 0).all(axis=0) | (sides <= 0).all(axis=0)).any())


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.fixture
def framed(bpy):
    text = harness.text_object("K")
    text.rotation_euler = (np.pi / 2, 0, 0.4)  # stood up and turned: the camera must follow
    text.location = (3, -2, 1)
    bpy.ops.mkt.compute_modes()
    obj = bpy.context.active_object
    render_settings = bpy.context.scene.render
    render_settings.resolution_x = render_settings.resolution_y = SIZE  # Set Up Render frames for this
    render_settings.resolution_percentage = 100
    assert bpy.ops.mkt.setup_render() == {'FINISHED'}
    scene = bpy.context.scene
    assert scene.camera.name == "Modal Camera" and obj.data.materials[0].name == "Modal Ink"
    assert (scene.frame_start, scene.frame_end) == (1, 48)
    return obj


def test_cycles_renders_the_ink_where_the_letter_is(bpy, framed, tmp_path):
    bpy.ops.mkt.apply_preset(preset='flap')
    bpy.context.scene.frame_set(1)
    rest = render(bpy, tmp_path / "rest.png")
    assert 150 < rest.sum() < 2000  # framed: neither lost nor filling the image
    assert iou(rest, expected_ink(bpy, framed)) > 0.8
    bpy.context.scene.frame_set(13)  # a quarter loop: the limbs have swung
    moved = render(bpy, tmp_path / "moved.png")
    assert iou(moved, expected_ink(bpy, framed)) > 0.8
    assert iou(moved, rest) < 0.75


def test_eevee_renders_it_too(bpy, framed, tmp_path):
    # EEVEE compiles its shaders through software EGL here: about 45 s on two cores, EGL warnings first.
    engines = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    # EEVEE Next took back EEVEE's engine id in Blender 5.0
    ink = render(bpy, tmp_path / "eevee.png", engine='BLENDER_EEVEE_NEXT' if 'BLENDER_EEVEE_NEXT' in engines else 'BLENDER_EEVEE')
    assert iou(ink, expected_ink(bpy, framed)) > 0.8
