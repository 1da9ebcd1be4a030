"""`object.cagegen_cage` in a headless Blender: cages, bound modifiers that follow the cage, and
error paths that leave the scene as it was."""

import os

import bpy
import numpy as np
import pytest
from conftest import REPO, add_mesh_object, evaluated, mesh_path, read_off, snapshot

ELK = os.path.join(REPO, "data", "elk.off")


def placed_mesh(path, name="elk"):
    """The mesh at `path` as the active object, moved, turned and scaled (so local != world)."""
    obj = add_mesh_object(name, *read_off(path))
    obj.location = (1.0, -2.0, 0.5)
    obj.rotation_euler = (0.3, -0.2, 0.7)
    obj.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    return obj


def diagonal(vertices):
    return float(np.linalg.norm(vertices.max(0) - vertices.min(0)))


def cage_arrays(cage_obj):
    mesh = cage_obj.data
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    assert all(len(p.vertices) == 3 for p in mesh.polygons)
    tris = np.empty(3 * len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("vertices", tris)
    return co.reshape(-1, 3).astype(float), tris.reshape(-1, 3)


@pytest.mark.parametrize("deform, target", [
    ('MESH_DEFORM', 150),
    ('SURFACE_DEFORM', 0),
    ('NONE', 0),
])
def test_cage_binds_and_deforms(scene, cagegen, deform, target):
    obj = placed_mesh(ELK)
    mesh_v, mesh_f = evaluated(obj)
    others = [o.name for o in bpy.data.objects]

    assert bpy.ops.object.cagegen_cage(
        target_vertices=target, homeomorphic=True, margin=0.05, deform=deform) == {'FINISHED'}

    # One new object, the cage, placed like the source, wire, not rendered.
    assert sorted(o.name for o in bpy.data.objects) == sorted(others + ["elk_cage"])
    cage_obj = bpy.data.objects["elk_cage"]
    assert cage_obj.name in scene.objects and cage_obj.type == 'MESH'
    assert cage_obj.display_type == 'WIRE' and cage_obj.hide_render
    assert np.allclose(np.array(cage_obj.matrix_world), np.array(obj.matrix_world))

    cage_v, cage_f = cage_arrays(cage_obj)
    if target:
        assert len(cage_v) == target
    else:
        # The voxel cage: the one cagegen makes for this mesh with these options.
        direct = cagegen.cage(mesh_v, mesh_f, homeomorphic=True, margin=0.05)
        assert len(cage_v) == len(direct.vertices) and len(cage_f) == len(direct.faces)
    # Valid around the mesh it was made for, both in the source's local coordinates.
    report = cagegen.check(mesh_v, mesh_f, cage_v, cage_f)
    assert report["valid"], report["failures"]
    assert report["enclosure"]["vertices_not_inside"] == 0
    assert report["cage"]["closed"] and report["cage"]["outward"]
    assert report["cage"]["self_intersecting_pairs"] == 0

    if deform == 'NONE':
        assert len(obj.modifiers) == 0
        return
    assert [m.type for m in obj.modifiers] == [deform]
    mod = obj.modifiers[0]
    assert mod.is_bound
    assert (mod.object if deform == 'MESH_DEFORM' else mod.target) == cage_obj

    # At rest the bound modifier keeps the mesh where it was.
    diag = diagonal(mesh_v)
    rest, rest_f = evaluated(obj)
    assert rest.shape == mesh_v.shape and np.array_equal(rest_f, mesh_f)
    assert np.abs(rest - mesh_v).max() < 1e-3 * diag

    # Moving the cage moves the mesh: a translation of the cage translates it.
    shift = np.array([0.2, -0.1, 0.15]) * diag
    cage_obj.data.vertices.foreach_set("co", (cage_v + shift).astype(np.float32).ravel())
    cage_obj.data.update()
    moved = evaluated(obj)[0]
    assert np.abs(moved - rest - shift).max() < 0.02 * np.linalg.norm(shift)

    # And a bend of one end (cage vertices past the middle, along the longest axis) moves that
    # end much more than the other.
    axis = int(np.argmax(mesh_v.max(0) - mesh_v.min(0)))
    mid = float(np.median(cage_v[:, axis]))
    bent = cage_v.copy()
    far = cage_v[:, axis] > mid
    bent[far, (axis + 1) % 3] += 0.2 * diag
    cage_obj.data.vertices.foreach_set("co", bent.astype(np.float32).ravel())
    cage_obj.data.update()
    moved = evaluated(obj)[0]
    lift = moved[:, (axis + 1) % 3] - rest[:, (axis + 1) % 3]
    ends = np.quantile(mesh_v[:, axis], [0.1, 0.9])
    assert lift[mesh_v[:, axis] > ends[1]].mean() > 0.15 * diag
    assert abs(lift[mesh_v[:, axis] < ends[0]].mean()) < 0.05 * diag


def test_shared_mesh_surface_deform(scene, cagegen):
    """A shared mesh (the Kitten, genus 1) at a small target, bound with Surface Deform."""
    obj = placed_mesh(mesh_path("Kitten.off"), name="Kitten")
    mesh_v, mesh_f = evaluated(obj)
    assert bpy.ops.object.cagegen_cage(target_vertices=120, deform='SURFACE_DEFORM') == {'FINISHED'}
    cage_v, cage_f = cage_arrays(bpy.data.objects["Kitten_cage"])
    assert len(cage_v) == 120
    report = cagegen.check(mesh_v, mesh_f, cage_v, cage_f)
    assert report["valid"], report["failures"]
    assert report["cage"]["genus"] == [1]
    assert obj.modifiers[0].is_bound


def test_panel_and_settings(extension):
    panel = bpy.types.VIEW3D_PT_cagegen
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ('VIEW_3D', 'UI', "Cage")
    bpy.ops.wm.read_homefile(use_empty=True)
    settings = bpy.context.scene.cagegen
    props = bpy.ops.object.cagegen_cage.get_rna_type().properties
    for name in ("target_vertices", "homeomorphic", "margin", "deform"):
        assert getattr(settings, name) == props[name].default, name
    assert props["homeomorphic"].default is True and props["target_vertices"].default == 0
    assert {i.identifier for i in props["deform"].enum_items} == {'NONE', 'MESH_DEFORM', 'SURFACE_DEFORM'}


def _refused(match, **kwargs):
    """Runs the operator expecting an error report matching `match`, the scene untouched."""
    before = snapshot()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.object.cagegen_cage(**kwargs)
    assert snapshot() == before


def test_no_active_object(scene):
    add_mesh_object("elk", *read_off(ELK))
    bpy.context.view_layer.objects.active = None
    _refused("No active object")


def test_active_object_not_a_mesh(scene):
    add_mesh_object("elk", *read_off(ELK))
    empty = bpy.data.objects.new("Empty", None)
    scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    _refused("not a mesh")


def test_empty_meshes(scene):
    add_mesh_object("nothing", np.zeros((0, 3)), [])
    _refused("has no faces")
    # Vertices and edges but no face.
    mesh = bpy.data.meshes.new("wire")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1), (1, 2)], [])
    obj = bpy.data.objects.new("wire", mesh)
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    _refused("has no faces")


def test_degenerate_mesh(scene):
    # Triangles whose corners are all on one line: nothing to enclose.
    add_mesh_object("line", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)], [(0, 1, 2), (1, 2, 3)])
    _refused("cagegen: ")


def test_bad_margin_is_a_cagegen_error(scene, monkeypatch, extension):
    """An error raised by cagegen itself reaches the UI: here cage() refuses the options."""
    add_mesh_object("elk", *read_off(ELK))
    import cagegen
    real = cagegen.cage
    monkeypatch.setattr(cagegen, "cage", lambda v, f, **kw: real(v, f, **{**kw, "margin": -1.0}))
    _refused("cagegen: .*margin")


@pytest.mark.parametrize("deform", ['MESH_DEFORM', 'SURFACE_DEFORM'])
def test_failed_bind_is_undone(scene, monkeypatch, extension, deform):
    """A bind that leaves the modifier unbound (here: bound, then toggled off again by a second
    run of Blender's bind operator) is reported, and the cage and the modifier are removed."""
    placed_mesh(ELK)
    real = extension._run_bind

    def bind_then_unbind(context, obj, mod):
        real(context, obj, mod)
        assert mod.is_bound
        real(context, obj, mod)

    monkeypatch.setattr(extension, "_run_bind", bind_then_unbind)
    _refused("binding failed: the modifier stayed unbound", target_vertices=0, deform=deform)


def test_edit_mode_is_refused(scene):
    add_mesh_object("elk", *read_off(ELK))
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        _refused("Object Mode")
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')


def torus_arrays(major=2.0, minor=0.7, n=72, m=36):
    """A closed, outward torus around z: n * m vertices (2592 by default)."""
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    u, w = 2 * np.pi * i / n, 2 * np.pi * j / m
    r = major + minor * np.cos(w)
    v = np.stack([r * np.cos(u), r * np.sin(u), minor * np.sin(w)], -1).reshape(-1, 3)
    at = lambda a, b: (a % n) * m + (b % m)  # noqa: E731
    f = [t for a in range(n) for b in range(m)
         for t in ((at(a, b), at(a + 1, b), at(a + 1, b + 1)),
                   (at(a, b), at(a + 1, b + 1), at(a, b + 1)))]
    return v, np.array(f, dtype=np.int32)


def test_margin_zero_is_cagegens_own_choice(scene, cagegen):
    # Above the capped fine start (about 280 vertices) a closed mesh's cage starts from its
    # offset and keeps 0.02 voxel when no margin is asked for: Margin 0 must give that cage,
    # not the one at 0.05.
    obj = add_mesh_object("ring", *torus_arrays())
    bpy.context.view_layer.update()
    mesh_v, mesh_f = evaluated(obj)
    assert bpy.ops.object.cagegen_cage(
        target_vertices=300, margin=0.0, deform='NONE') == {'FINISHED'}
    cage_v, _ = cage_arrays(bpy.data.objects["ring_cage"])
    auto = cagegen.cage(mesh_v, mesh_f, target_vertices=300)
    assert auto.report["margin_voxels"] == 0.02
    fixed = cagegen.cage(mesh_v, mesh_f, target_vertices=300, margin=0.05)
    assert len(cage_v) == 300
    scale = diagonal(mesh_v)
    assert np.allclose(cage_v, auto.vertices, atol=1e-6 * scale)
    assert not np.allclose(cage_v, fixed.vertices, atol=1e-6 * scale)
