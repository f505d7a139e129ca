"""A held-out real model: Blender 3.4's Suzanne subdivided twice (smooth), a torus, a sphere and a
cube, Lambertian, with a camera; never used to choose a parameter. Then light it:

    blender -b --python scenes/held-out/shapes_blender.py -- OUT.glb
    python3 scenes/light_model.py OUT.glb lit-shapes.glb
"""
import sys

import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_monkey_add(size=1.0, location=(0, 0, 0.6))
m = bpy.context.active_object
mod = m.modifiers.new("s", "SUBSURF"); mod.levels = 2
bpy.ops.object.modifier_apply(modifier="s")
bpy.ops.object.shade_smooth()
bpy.ops.mesh.primitive_torus_add(location=(1.6, 0.3, 0.35), major_radius=0.5, minor_radius=0.18, major_segments=64, minor_segments=24)
bpy.ops.mesh.primitive_cube_add(size=0.6, location=(-1.5, -0.2, 0.3))
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.4, location=(0.2, 1.4, 0.4), segments=48, ring_count=24)
bpy.ops.object.shade_smooth()
for i, o in enumerate([o for o in bpy.data.objects if o.type == "MESH"]):
    mat = bpy.data.materials.new(f"m{i}")
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = [(0.8, 0.3, 0.2, 1), (0.2, 0.6, 0.8, 1), (0.7, 0.7, 0.7, 1), (0.3, 0.8, 0.3, 1)][i % 4]
    bsdf.inputs["Roughness"].default_value = 1.0
    o.data.materials.append(mat)
bpy.ops.object.camera_add(location=(0.3, -4.6, 2.6))
cam = bpy.context.active_object
import mathutils
d = mathutils.Vector((0.1, 0.3, 0.4)) - cam.location
cam.rotation_euler = d.to_track_quat('-Z', 'Y').to_euler()
cam.data.angle = 0.9
bpy.context.scene.camera = cam
bpy.ops.export_scene.gltf(filepath=sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else "shapes.glb", export_format="GLB", export_lights=False, export_cameras=True)
