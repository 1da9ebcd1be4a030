"""Remakes docs/deformed.png and docs/rest.png: the elk caged and bound (Mesh Deform, 250 cage
vertices) by the extension in a headless Blender, the cage twisted, the evaluated mesh drawn in
its cage with cagegen's renderer.

Usage: python blender/docs/make_picture.py EXTENSION_ZIP   (a Python with bpy 5.x)
"""

import os
import sys
import tempfile

os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="cagegen-picture-")
import bpy  # noqa: E402
import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


def arrays(mesh):
    mesh.calc_loop_triangles()
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    tris = np.empty(3 * len(mesh.loop_triangles), np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return co.reshape(-1, 3).astype(float), tris.reshape(-1, 3)


def evaluated(obj):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    try:
        return arrays(ev.to_mesh())
    finally:
        ev.to_mesh_clear()


def main():
    assert bpy.ops.extensions.package_install_files(
        filepath=sys.argv[1], repo="user_default", enable_on_install=True) == {'FINISHED'}
    import cagegen
    bpy.ops.wm.read_homefile(use_empty=True)
    v, f = cagegen.read_mesh(os.path.join(REPO, "data", "elk.off"))
    mesh = bpy.data.meshes.new("elk")
    mesh.from_pydata(v.tolist(), [], f.tolist())
    obj = bpy.data.objects.new("elk", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.cagegen_cage(target_vertices=250, deform='MESH_DEFORM') == {'FINISHED'}
    cage = bpy.data.objects["elk_cage"]
    rest_v, rest_f = evaluated(obj)
    cage_v, cage_f = arrays(cage.data)
    with open(os.path.join(HERE, "rest.png"), "wb") as out:
        out.write(cagegen.render(rest_v, rest_f, cage_v, cage_f, width=800, height=600))

    # Twist the cage about its longest axis: the far 70% turns, by up to 60 degrees.
    axis = int(np.argmax(np.ptp(cage_v, axis=0)))
    a, b = (axis + 1) % 3, (axis + 2) % 3
    lo, hi = cage_v[:, axis].min(), cage_v[:, axis].max()
    t = np.clip(((cage_v[:, axis] - lo) / (hi - lo) - 0.3) / 0.7, 0, 1)
    angle = np.radians(60) * t
    centre = cage_v.mean(0)
    moved = cage_v.copy()
    da, db = cage_v[:, a] - centre[a], cage_v[:, b] - centre[b]
    moved[:, a] = centre[a] + np.cos(angle) * da - np.sin(angle) * db
    moved[:, b] = centre[b] + np.sin(angle) * da + np.cos(angle) * db
    cage.data.vertices.foreach_set("co", moved.astype(np.float32).ravel())
    cage.data.update()
    deformed_v, deformed_f = evaluated(obj)
    assert np.abs(deformed_v - rest_v).max() > 0.05 * np.linalg.norm(np.ptp(rest_v, axis=0))
    with open(os.path.join(HERE, "deformed.png"), "wb") as out:
        out.write(cagegen.render(deformed_v, deformed_f, moved, cage_f, width=800, height=600))
    print("wrote", os.path.join(HERE, "deformed.png"), "and rest.png")


if __name__ == "__main__":
    main()
