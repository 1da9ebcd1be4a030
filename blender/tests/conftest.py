"""Fixtures for the Blender tests: a headless Blender (PyPI `bpy`) with the extension installed.

The extension zip is `$CAGEGEN_BLENDER_ZIP` when set (scripts/blender-tests.sh builds it), else
`blender/build.py` builds it into a temporary folder; when that fails (no Rust, no maturin, no
`python/` package) every test skips, printing why. Blender's user resources live in a temporary
folder (`BLENDER_USER_RESOURCES`, set before bpy is imported), so the user's own Blender setup is
neither read nor changed.
"""

import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
USER_RESOURCES = tempfile.mkdtemp(prefix="cagegen-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = USER_RESOURCES

import bpy  # noqa: E402  (after BLENDER_USER_RESOURCES)


def _extension_zip(tmp):
    given = os.environ.get("CAGEGEN_BLENDER_ZIP")
    if given:
        if not os.path.isfile(given):
            pytest.fail(f"CAGEGEN_BLENDER_ZIP={given} does not exist")
        return given
    run = subprocess.run([sys.executable, os.path.join(REPO, "blender", "build.py"), tmp],
                         capture_output=True, text=True)
    if run.returncode != 0:
        reason = "the extension could not be built: " + (run.stderr.strip().splitlines() or ["?"])[-1]
        print(f"SKIP: {reason}", file=sys.stderr)
        pytest.skip(reason)
    return run.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="session")
def extension(tmp_path_factory):
    """Installs and enables the extension; the extension's module (`bl_ext.user_default.cagegen`)."""
    zip_path = _extension_zip(str(tmp_path_factory.mktemp("ext")))
    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True)
    assert result == {'FINISHED'}, result
    assert hasattr(bpy.types, "OBJECT_OT_cagegen_cage")
    yield sys.modules["bl_ext.user_default.cagegen"]
    shutil.rmtree(USER_RESOURCES, ignore_errors=True)


@pytest.fixture(scope="session")
def cagegen(extension):
    """The cagegen package from the wheel bundled in the extension (installed with it)."""
    import cagegen
    assert os.path.realpath(cagegen.__file__).startswith(os.path.realpath(USER_RESOURCES)), cagegen.__file__
    return cagegen


@pytest.fixture
def scene(extension):
    """An empty scene (keeps the extension enabled, unlike read_factory_settings)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


def read_off(path):
    """Vertices (n, 3) and triangles of an OFF file (polygons fanned)."""
    with open(path) as f:
        words = [w for line in f for w in line.split("#")[0].split()]
    assert words[0] == "OFF", path
    nv, nf = int(words[1]), int(words[2])
    vertices = np.array(words[4:4 + 3 * nv], float).reshape(nv, 3)
    faces, i = [], 4 + 3 * nv
    for _ in range(nf):
        k = int(words[i])
        poly = [int(w) for w in words[i + 1:i + 1 + k]]
        faces += [(poly[0], poly[j], poly[j + 1]) for j in range(1, k - 1)]
        i += 1 + k
    return vertices, np.array(faces, int)


def mesh_path(name):
    """A shared test mesh (`$CAGEGEN_MESHES` or `../shared/meshes`), or skip saying why."""
    folder = os.environ.get("CAGEGEN_MESHES", os.path.join(REPO, "..", "shared", "meshes"))
    path = os.path.join(folder, name)
    if not os.path.isfile(path):
        reason = f"{path} is not there (set CAGEGEN_MESHES to the shared meshes)"
        print(f"SKIP: {reason}", file=sys.stderr)
        pytest.skip(reason)
    return path


def add_mesh_object(name, vertices, faces):
    """Links a new mesh object made of `vertices` and `faces` and makes it the only selected, active one."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices).tolist(), [], np.asarray(faces).tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def evaluated(obj):
    """The evaluated mesh of `obj`: vertices (n, 3) and triangles, object-local."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    try:
        mesh.calc_loop_triangles()
        co = np.empty(3 * len(mesh.vertices), np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(3 * len(mesh.loop_triangles), np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        ev.to_mesh_clear()
    return co.reshape(-1, 3).astype(float), tris.reshape(-1, 3)


def snapshot():
    """What an operator could add or change: objects (type, data, modifiers) and meshes."""
    return (
        sorted((o.name, o.type, o.data.name if o.data else None, tuple(m.name for m in o.modifiers))
               for o in bpy.data.objects),
        sorted(m.name for m in bpy.data.meshes),
        sorted(o.name for o in bpy.context.scene.objects),
    )
