"""cagegen for Blender: a coarse bounding cage around the active mesh, bound to a deform modifier.

`object.cagegen_cage` reads the active object's evaluated mesh (modifiers applied, object-local
coordinates), makes a cage with the cagegen Python package (bundled as a wheel), links it as
`<object>_cage` (same transform, wire display, not rendered) and, optionally, adds and binds a
Mesh Deform or Surface Deform modifier on the source object that follows the cage. On any failure
the operator reports why, returns {'CANCELLED'} and removes whatever it added.
"""

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

DEFORMS = [
    ('NONE', "None", "Only make the cage"),
    ('MESH_DEFORM', "Mesh Deform", "Bind a Mesh Deform modifier (harmonic coordinates) to the cage"),
    ('SURFACE_DEFORM', "Surface Deform", "Bind a Surface Deform modifier to the cage"),
]


def _settings(cls):
    """The operator's settings, shared by the operator and the panel's property group."""
    cls.__annotations__ = dict(
        target_vertices=IntProperty(
            name="Target Vertices", default=0, min=0, soft_max=5000,
            description="Simplify the cage to exactly this many vertices (0: the voxel cage)"),
        homeomorphic=BoolProperty(
            name="Homeomorphic", default=True,
            description="Raise the resolution until the cage has the genus of the mesh"),
        margin=FloatProperty(
            name="Margin", default=0.0, min=0.0, max=0.2, precision=4,
            description="Smallest gap between cage and mesh, as a fraction of the voxel edge "
                        "(0: cagegen's default, 0.05, or 0.02 for a target above about 280 "
                        "vertices started from the mesh offset)"),
        deform=EnumProperty(
            name="Deform", items=DEFORMS, default='MESH_DEFORM',
            description="Modifier added to the source object and bound to the cage"),
    )
    return cls


def mod_label(kind):
    return dict((k, n) for k, n, _ in DEFORMS)[kind]


def mesh_arrays(obj, depsgraph):
    """The evaluated mesh of `obj` as (vertices (n, 3) float64, triangles (m, 3) int32), local."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        co = np.empty(3 * len(mesh.vertices), np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(3 * len(mesh.loop_triangles), np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3)


def _run_bind(context, obj, mod):
    """Runs the bind operator of `mod` (a Mesh or Surface Deform modifier of `obj`)."""
    bind = bpy.ops.object.meshdeform_bind if mod.type == 'MESH_DEFORM' else bpy.ops.object.surfacedeform_bind
    with context.temp_override(object=obj, active_object=obj):
        bind(modifier=mod.name)


@_settings
class OBJECT_OT_cagegen_cage(bpy.types.Operator):
    """Make a coarse bounding cage around the active mesh and bind a deform modifier to it"""
    bl_idname = "object.cagegen_cage"
    bl_label = "Make Cage"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        obj = context.active_object
        if obj is None:
            return self._fail("No active object: select a mesh")
        if obj.type != 'MESH':
            return self._fail(f"The active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
        if obj.mode != 'OBJECT':
            return self._fail("Switch to Object Mode first")
        vertices, faces = mesh_arrays(obj, context.evaluated_depsgraph_get())
        if len(faces) == 0:
            return self._fail(f"The mesh of {obj.name!r} has no faces")
        try:
            import cagegen
        except ImportError as e:
            return self._fail(f"The cagegen package is not available: {e}")

        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._status(context, f"cagegen: caging {obj.name} ({len(vertices)} vertices)...")

        def progress(stage, fraction):
            # Told each stage and how far the simplification is: shown in the status bar and
            # the cursor's progress counter. Esc is not seen while the call blocks; Ctrl-C is.
            if fraction is not None:
                wm.progress_update(int(100 * fraction))
            self._status(context, f"cagegen: {obj.name}: {stage}"
                         + (f" {100 * fraction:.0f}%" if fraction is not None else ""))
            return True

        try:
            cage = cagegen.cage(
                vertices, faces, homeomorphic=self.homeomorphic, margin=self.margin or None,
                target_vertices=self.target_vertices or None, progress=progress)
        except Exception as e:  # cagegen.CageError (bad input) and anything unexpected
            return self._fail(f"cagegen: {e}")
        finally:
            wm.progress_end()
            self._status(context, None)
        if not cage.valid:
            failures = cage.report.get("check", {}).get("failures", [])
            return self._fail("cagegen: the cage failed its check: "
                              + "; ".join(f["kind"] for f in failures))

        mesh = bpy.data.meshes.new(obj.name + "_cage")
        mesh.from_pydata(np.asarray(cage.vertices).tolist(), [], np.asarray(cage.faces).tolist())
        mesh.update()
        cage_obj = bpy.data.objects.new(obj.name + "_cage", mesh)
        cage_obj.matrix_world = obj.matrix_world.copy()
        cage_obj.display_type = 'WIRE'
        cage_obj.hide_render = True
        (obj.users_collection[0] if obj.users_collection else context.scene.collection) \
            .objects.link(cage_obj)

        if self.deform != 'NONE':
            mod = obj.modifiers.new(name="Cage", type=self.deform)
            setattr(mod, "object" if self.deform == 'MESH_DEFORM' else "target", cage_obj)
            try:
                _run_bind(context, obj, mod)
                # A failed bind does not raise: the modifier just stays unbound.
                error = None if mod.is_bound else "the modifier stayed unbound"
            except RuntimeError as e:
                error = str(e)
            if error:
                obj.modifiers.remove(mod)
                bpy.data.objects.remove(cage_obj)
                bpy.data.meshes.remove(mesh)
                return self._fail(f"{mod_label(self.deform)} binding failed: {error}")
        self.report({'INFO'}, f"{cage_obj.name}: {len(mesh.vertices)} vertices, "
                              f"{len(mesh.polygons)} faces, resolution {cage.report.get('resolution')}")
        return {'FINISHED'}

    def _fail(self, message):
        self.report({'ERROR'}, message)
        return {'CANCELLED'}

    @staticmethod
    def _status(context, text):
        """Shows `text` in the status bar (None clears it). The cage call blocks Blender, so the
        window is redrawn once now for the text to show while it runs (not in background mode)."""
        if context.workspace is None:
            return
        context.workspace.status_text_set(text)
        if text and context.window and not bpy.app.background:
            bpy.ops.wm.redraw_timer(type='DRAW_WIN_SWAP', iterations=1)


@_settings
class CagegenSettings(bpy.types.PropertyGroup):
    """The panel's settings (`scene.cagegen`), passed to the operator."""


class VIEW3D_PT_cagegen(bpy.types.Panel):
    bl_label = "cagegen"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Cage"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = context.scene.cagegen
        for name in ("target_vertices", "homeomorphic", "margin", "deform"):
            layout.prop(settings, name)
        op = layout.operator(OBJECT_OT_cagegen_cage.bl_idname, icon='MOD_MESHDEFORM')
        for name in ("target_vertices", "homeomorphic", "margin", "deform"):
            setattr(op, name, getattr(settings, name))


CLASSES = (CagegenSettings, OBJECT_OT_cagegen_cage, VIEW3D_PT_cagegen)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.cagegen = PointerProperty(type=CagegenSettings)


def unregister():
    del bpy.types.Scene.cagegen
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
