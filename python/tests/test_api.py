"""The array API: shapes, dtypes, counts, validity, array-likes, defaults, errors."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

import cagegen
from conftest import icosphere, torus


def assert_valid(v, f, c):
    rep = cagegen.check(v, f, c.vertices, c.faces)
    assert rep["valid"], rep["failures"]
    assert rep["enclosure"]["vertices_not_inside"] == 0
    return rep


def test_cage_shapes_dtypes_and_report(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, resolution=8)
    assert c.vertices.ndim == 2 and c.vertices.shape[1] == 3
    assert c.vertices.dtype == np.float64
    assert c.faces.ndim == 2 and c.faces.shape[1] == 3
    assert np.issubdtype(c.faces.dtype, np.integer)
    assert c.faces.min() >= 0 and c.faces.max() < len(c.vertices)
    assert c.valid is True
    assert c.quads is None
    r = c.report
    assert r["cage_vertices"] == len(c.vertices)
    assert r["cage_faces"] == len(c.faces)
    assert r["resolution"] == 8
    assert r["valid"] == r["check"]["valid"] is True
    assert r["input"]["vertices"] == len(v)
    for stage in ("voxelize", "smooth", "check", "total"):
        assert r["seconds"][stage] >= 0
    # A closed sphere-like cage: Euler characteristic 2.
    assert len(c.vertices) - len(c.faces) // 2 == 2
    rep = assert_valid(v, f, c)
    assert rep["cage"]["closed"] and rep["cage"]["outward"]


@pytest.mark.parametrize("target", [40, 90])
def test_target_vertices_exact(target):
    v, f = torus(n=24, m=12)
    c = cagegen.cage(v, f, target_vertices=target, homeomorphic=True)
    assert len(c.vertices) == target
    assert c.report["simplification"]["target_vertices"] == target
    assert_valid(v, f, c)
    # genus 1 kept: V - E + F = 0 with E = 3F/2.
    assert len(c.vertices) - len(c.faces) // 2 == 0


def test_nested_cages_hold_each_other():
    v, f = torus(n=48, m=16)
    out = cagegen.nested_cages(v, f, [120, 50])
    assert [len(c.vertices) for c in out] == [120, 50]
    for c in out:
        assert_valid(v, f, c)
        assert c.report["topology_matches"]
    fine, coarse = out
    assert fine.report["nesting"] is None
    assert coarse.report["nesting"]["finer_vertices"] == 120
    rep = cagegen.check(fine.vertices, fine.faces, coarse.vertices, coarse.faces)
    assert rep["valid"], rep["failures"]
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.nested_cages(v, f, 120)
    assert e.value.option == "target_vertices"
    with pytest.raises(cagegen.OptionError):
        cagegen.nested_cages(v, f, [120, 2])


def test_target_faces_exact(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, target_faces=80)
    assert len(c.faces) == 80
    assert_valid(v, f, c)


def test_elk_default_cage_valid(elk):
    v, f = elk
    c = cagegen.cage(v, f)
    assert c.valid
    # The default searches for the genus: the elk (genus 1) is matched at 19, above the 16 the
    # search starts at.
    assert c.report["resolutions_tried"][0] == 16
    assert c.report["topology_matches"]
    assert sum(t["cage_genus"] for t in c.report["topology"]) == 1
    assert_valid(v, f, c)


def test_quads(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, resolution=6, smooth_iterations=0, quads=True)
    assert c.quads.shape == (len(c.faces) // 2, 4)
    # Triangles 2k, 2k+1 are quad k split along its first diagonal.
    q = c.quads
    np.testing.assert_array_equal(c.faces[0::2], q[:, [0, 1, 2]])
    np.testing.assert_array_equal(c.faces[1::2], q[:, [0, 2, 3]])


def test_defaults_come_from_rust(sphere):
    v, f = sphere
    d = cagegen.default_options()
    assert d == cagegen.DEFAULT_OPTIONS
    assert isinstance(d["homeomorphic"], bool) and d["max_resolution"] >= 16
    c = cagegen.cage(v, f, resolution=6)
    opts = c.report["options"]
    assert opts["homeomorphic"] == d["homeomorphic"]
    assert opts["max_resolution"] == d["max_resolution"]
    flipped = cagegen.cage(v, f, resolution=6, homeomorphic=not d["homeomorphic"])
    assert flipped.report["options"]["homeomorphic"] == (not d["homeomorphic"])
    assert cagegen.cage(v, f, resolution=6, margin=0.1).report["options"]["margin"] == 0.1


def test_margin_none_is_the_librarys_choice():
    # 2592 vertices at 300 (above the capped fine start): the offset start and its 0.02 voxel;
    # asked for, 0.05 is kept.
    v, f = torus(2.0, 0.7, n=72, m=36)
    assert cagegen.DEFAULT_OPTIONS["margin"] is None
    auto = cagegen.cage(v, f, target_vertices=300).report
    assert auto["options"]["margin"] is None
    assert auto["simplification"]["offset"] is not None
    assert auto["margin"] == pytest.approx(0.02 * auto["voxel_size"], rel=1e-9)
    assert auto["margin_voxels"] == 0.02
    asked = cagegen.cage(v, f, target_vertices=300, margin=0.05).report
    assert asked["margin"] == pytest.approx(0.05 * asked["voxel_size"], rel=1e-9)
    assert asked["margin_voxels"] == 0.05


def test_array_likes(sphere):
    v, f = sphere
    ref = cagegen.cage(v, f, resolution=6)
    variants = [
        (v.tolist(), f.tolist()),
        (v, f.astype(np.int32)),
        (np.asfortranarray(v), np.asfortranarray(f.astype(np.uint64))),
        (v[::1], f.astype(np.float64)),  # whole-number float indices
    ]
    try:
        import trimesh

        tm = trimesh.Trimesh(v, f, process=False)
        variants.append((tm.vertices, tm.faces))  # TrackedArray, int64
    except ImportError:
        pass
    for vv, ff in variants:
        c = cagegen.cage(vv, ff, resolution=6)
        np.testing.assert_array_equal(c.vertices, ref.vertices)
        np.testing.assert_array_equal(c.faces, ref.faces)
    # float32 vertices are accepted (converted to float64)
    c = cagegen.cage(v.astype(np.float32), f, resolution=6)
    assert c.valid


def _bad_meshes(v, f):
    nan = v.copy()
    nan[5, 1] = np.nan
    inf = v.copy()
    inf[0, 0] = np.inf
    out = f.copy()
    out[3, 2] = len(v)
    neg = f.copy()
    neg[0, 0] = -1
    return {
        "vertices 2 columns": (v[:, :2], f),
        "vertices 1-d": (v.ravel(), f),
        "faces 4 columns": (v, np.hstack([f, f[:, :1]])),
        "faces 1-d": (v, f.ravel()),
        "NaN": (nan, f),
        "inf": (inf, f),
        "index out of range": (v, out),
        "negative index": (v, neg),
        "fractional index": (v, f + 0.5),
        "no faces": (v, np.zeros((0, 3), np.int64)),
        "no vertices": (np.zeros((0, 3)), f),
        "empty lists": ([], []),
        "strings": (v.astype(str), f),
        "ragged": ([[0, 0, 0], [1, 1]], f),
        "all degenerate": (np.zeros((3, 3)), [[0, 1, 2]]),
    }


@pytest.mark.parametrize("case", list(_bad_meshes(*icosphere(1))))
def test_bad_mesh_raises_mesh_error(case):
    v, f = _bad_meshes(*icosphere(1))[case]
    with pytest.raises(cagegen.MeshError) as e:
        cagegen.cage(v, f, resolution=6)
    assert isinstance(e.value, cagegen.CageError) and isinstance(e.value, ValueError)
    assert not isinstance(e.value, cagegen.InternalError)
    assert str(e.value)


def test_bad_mesh_messages_name_the_problem(sphere):
    v, f = sphere
    bad = f.copy()
    bad[7, 1] = 10**6
    with pytest.raises(cagegen.MeshError, match=r"faces: face 7 .*1000000"):
        cagegen.cage(v, bad)
    nan = v.copy()
    nan[9] = np.nan
    with pytest.raises(cagegen.MeshError, match="vertices: vertex 9"):
        cagegen.cage(nan, f)
    with pytest.raises(cagegen.MeshError, match="cage_faces"):
        cagegen.check(v, f, v, bad)


@pytest.mark.parametrize(
    "kwargs, keyword",
    [
        ({"margin": 0.5}, "margin"),
        ({"margin": -1.0}, "margin"),
        ({"margin": float("nan")}, "margin"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": 5000}, "resolution"),
        ({"resolution": 2.5}, "resolution"),
        ({"resolution": "16"}, "resolution"),
        ({"target_faces": 31}, "target_faces"),
        ({"target_vertices": 3}, "target_vertices"),
        ({"target_vertices": 50, "target_faces": 96}, "target_vertices"),
        ({"sparse_factor": -0.5}, "sparse_factor"),
        ({"frame": "world"}, "frame"),
        ({"smooth_iterations": -1}, "smooth_iterations"),
        ({"homeomorphic": "yes"}, "homeomorphic"),
        ({"quads": True, "target_vertices": 50}, "quads"),
    ],
)
def test_bad_option_names_keyword(sphere, kwargs, keyword):
    v, f = sphere
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.cage(v, f, **kwargs)
    assert e.value.option == keyword
    assert keyword in str(e.value)
    assert isinstance(e.value, cagegen.CageError)


def test_unknown_keyword_is_type_error(sphere):
    with pytest.raises(TypeError):
        cagegen.cage(*sphere, resolutoin=8)


def test_panic_becomes_internal_error():
    with pytest.raises(cagegen.InternalError, match="panic") as e:
        cagegen._core._panic()
    assert isinstance(e.value, cagegen.CageError)
    assert type(e.value).__name__ == "InternalError"


def test_check_reports_invalid_cage(sphere):
    v, f = sphere
    # The mesh itself is not a cage of itself (it touches every mesh face); a shrunken copy
    # leaves every vertex outside.
    rep = cagegen.check(v, f, 0.5 * v, f)
    assert rep["valid"] is False
    assert rep["enclosure"]["vertices_not_inside"] == len(v)
    assert any(x["kind"] == "vertices_not_inside" for x in rep["failures"])
    ok = cagegen.check(v, f, 2.0 * v, f)
    assert ok["valid"], ok["failures"]
    assert ok["enclosure"]["min_gap"] > 0.5
    # The triangle shape figures agree with numpy's smallest angles of the same triangles.
    c = 2.0 * v
    a, b, d = c[f[:, 0]], c[f[:, 1]], c[f[:, 2]]

    def angle(p, q, r):
        u, w = q - p, r - p
        cos = (u * w).sum(1) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    smallest = np.minimum(np.minimum(angle(a, b, d), angle(b, d, a)), angle(d, a, b))
    shape = ok["cage"]["shape"]
    assert shape["under_10_degrees"] == pytest.approx((smallest < 10.0).mean())
    assert shape["median_smallest_angle"] == pytest.approx(np.median(smallest), abs=1e-6)
    assert shape["smallest_angle"] == pytest.approx(smallest.min(), abs=1e-6)


# ------------------------------------------------------------------------------------------
# Coordinates and deformation.


def _inner_points(rng, n=200):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d * rng.uniform(0.05, 0.8, size=(n, 1))


def test_mean_value_coordinates_reproduce_affine_maps():
    rng = np.random.default_rng(1)
    cv, cf = icosphere(1)
    p = _inner_points(rng)
    w = cagegen.mean_value_coordinates(p, cv, cf)
    assert w.shape == (len(p), len(cv)) and w.dtype == np.float64
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert (w > 0).all()  # convex cage, points inside
    np.testing.assert_allclose(w @ cv, p, atol=1e-12)
    a = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    t = rng.normal(size=3)
    moved = cagegen.deform(w, cv, cf, cv @ a.T + t)
    np.testing.assert_allclose(moved, p @ a.T + t, atol=1e-10)


def test_green_coordinates_reproduce_similarities():
    rng = np.random.default_rng(2)
    cv, cf = icosphere(1)
    p = _inner_points(rng)
    g = cagegen.green_coordinates(p, cv, cf)
    assert g.phi.shape == (len(p), len(cv)) and g.psi.shape == (len(p), len(cf))
    np.testing.assert_allclose(g.phi.sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(cagegen.deform(g, cv, cf, cv), p, atol=1e-10)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    s, t = 1.7, rng.normal(size=3)
    moved = cagegen.deform(g, cv, cf, s * cv @ q.T + t)
    np.testing.assert_allclose(moved, s * p @ q.T + t, atol=1e-9)
    # A plain tuple works as well.
    np.testing.assert_allclose(cagegen.deform((g.phi, g.psi), cv, cf, cv), p, atol=1e-10)


def test_coordinates_errors():
    cv, cf = icosphere(1)
    outside = np.array([[0.0, 0.0, 3.0]])
    with pytest.raises(cagegen.MeshError, match="outside"):
        cagegen.mean_value_coordinates(outside, cv, cf)
    w = cagegen.mean_value_coordinates(outside, cv, cf, allow_outside=True)
    np.testing.assert_allclose(w @ cv, outside, atol=1e-9)
    with pytest.raises(cagegen.MeshError, match="outside"):
        cagegen.green_coordinates(outside, cv, cf)
    with pytest.raises(cagegen.MeshError, match="not closed"):
        cagegen.mean_value_coordinates([[0, 0, 0]], cv, cf[:-1])
    with pytest.raises(cagegen.MeshError, match="outward"):
        cagegen.green_coordinates([[0, 0, 0]], cv, cf[:, ::-1])
    w = cagegen.mean_value_coordinates([[0, 0, 0]], cv, cf)
    with pytest.raises(cagegen.MeshError, match="deformed_cage_vertices"):
        cagegen.deform(w, cv, cf, cv[:-1])
    with pytest.raises(cagegen.MeshError, match="weights"):
        cagegen.deform(w[:, :-1], cv, cf, cv)
    with pytest.raises(cagegen.OptionError):
        cagegen.mean_value_coordinates([[0, 0, 0]], cv, cf, tolerance=-1)


def test_deform_mesh_with_its_cage(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, resolution=6)
    g = cagegen.green_coordinates(v, c.vertices, c.faces)
    moved = cagegen.deform(g, c.vertices, c.faces, 2.0 * c.vertices)
    np.testing.assert_allclose(moved, 2.0 * v, atol=1e-9)


# ------------------------------------------------------------------------------------------
# Fitting, rendering, files.


def test_fit_loop_and_catmull_clark(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, resolution=6, quads=True)
    for faces, scheme, k in ((c.faces, "loop", 3), (c.quads, "catmull-clark", 4)):
        r = cagegen.fit(v, f, c.vertices, faces, levels=1, iterations=3)
        assert r.report["scheme"] == scheme
        assert r.cage_vertices is None and r.cage_faces is None
        assert r.control_faces.shape[1] == k
        assert len(r.control_vertices) > len(c.vertices)
        assert r.surface_vertices.shape[1] == 3 and r.surface_faces.shape[1] == 3
        errs = [it["max_error"] for it in r.report["iterations"]]
        # The fitted surface is much closer than the cage it starts from.
        assert r.report["max_error"] < 0.5 * errs[0]
        # Surface points lie near the unit sphere (the mesh is inscribed in it).
        radius = np.linalg.norm(r.surface_vertices, axis=1)
        assert np.abs(radius - 1).max() < 0.05
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.fit(v, f, c.vertices, c.faces, levels=-1)
    assert e.value.option == "levels"
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(cagegen.OptionError) as e:
            cagegen.fit(v, f, c.vertices, c.faces, minimax=bad)
        assert e.value.option == "minimax"


def test_fit_without_a_cage_builds_its_own(sphere):
    v, f = sphere
    # A goal of 0 is never met: every size is tried, and the best fit is kept.
    r = cagegen.fit(v, f, cage_sizes=(40, 60), goal=0.0, iterations=3)
    tries = r.report["cage_tries"]
    assert [t["vertices"] for t in tries] == [40, 60]
    best = min(tries, key=lambda t: t["max_error"])
    assert r.report["max_error"] == best["max_error"]
    assert r.report["cage_vertices"] == best["vertices"]
    assert r.report["scheme"] == "loop" and r.report["goal"] == 0.0
    assert len(r.control_vertices) > best["vertices"]
    # The kept cage comes back, valid around the mesh and of the size reported.
    assert r.cage_vertices.shape == (best["vertices"], 3) and r.cage_faces.shape[1] == 3
    assert cagegen.check(v, f, r.cage_vertices, r.cage_faces)["valid"]
    # A goal the first fit meets ends the tries there (sizes as a numpy array too).
    one = cagegen.fit(v, f, cage_sizes=np.array([40, 60]), goal=1.0, iterations=3)
    assert [t["vertices"] for t in one.report["cage_tries"]] == [40]
    assert one.report["cage_tries_stopped"] is None
    for bad, option in (((), "cage_sizes"), ((3,), "cage_sizes"), ("40", "cage_sizes")):
        with pytest.raises(cagegen.OptionError) as e:
            cagegen.fit(v, f, cage_sizes=bad)
        assert e.value.option == option
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.fit(v, f, goal=-1.0)
    assert e.value.option == "goal"
    with pytest.raises(cagegen.MeshError):
        cagegen.fit(v, f, v)
    with pytest.raises(cagegen.MeshError):
        cagegen._core.fit(v, f.astype(np.uint32), v, None, 1, 3, 1e-3, 0.3, [40], 1e-2)


def test_fit_minimax_reweighting_is_passed_through(sphere):
    # Least squares alone stop at the iteration budget; the reweighting adds solves after
    # them, and the report says which share was used.
    v, f = sphere
    c = cagegen.cage(v, f, resolution=6)
    plain = cagegen.fit(v, f, c.vertices, c.faces, iterations=4, minimax=0.0)
    mixed = cagegen.fit(v, f, c.vertices, c.faces, iterations=4)
    assert plain.report["minimax"] == 0.0 and mixed.report["minimax"] == 0.3
    assert len(mixed.report["iterations"]) > len(plain.report["iterations"])
    # The least-squares states come first in both, and the best is kept: on the fitting
    # samples the reweighted fit is never worse.
    best = [min(it["max_error"] for it in r.report["iterations"]) for r in (plain, mixed)]
    assert best[1] <= best[0]


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    assert zlib.crc32(data[12:16 + length]) == struct.unpack(">I", data[16 + length:20 + length])[0]
    return w, h


def test_render_png(sphere):
    v, f = sphere
    c = cagegen.cage(v, f, resolution=6)
    png = cagegen.render(v, f, c.vertices, c.faces, width=120, height=90)
    assert isinstance(png, bytes)
    assert _png_size(png) == (120, 90)
    alone = cagegen.render(v, f, width=64, height=64, view="all")
    assert _png_size(alone) == (64, 64) and alone != png
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.render(v, f, view="back")
    assert e.value.option == "view"
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.render(v, f, width=10**6)
    assert e.value.option == "size"


@pytest.mark.parametrize("ext", ["obj", "ply", "off"])
def test_write_read_roundtrip(tmp_path, ring, ext):
    v, f = ring
    p = tmp_path / f"ring.{ext}"
    cagegen.write_mesh(p, v, f)
    v2, f2 = cagegen.read_mesh(str(p))
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(f2, f)
    assert f2.dtype == np.int64 and v2.dtype == np.float64
    assert [q.name for q in tmp_path.iterdir()] == [p.name]  # no temporary left


def test_read_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.obj"
    with pytest.raises(cagegen.MeshFileError, match="nope.obj") as e:
        cagegen.read_mesh(missing)
    assert isinstance(e.value, cagegen.MeshError)
    junk = tmp_path / "junk.off"
    junk.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(cagegen.MeshFileError, match="junk.off"):
        cagegen.read_mesh(junk)
    with pytest.raises(cagegen.MeshFileError, match="extension"):
        cagegen.read_mesh(tmp_path / "mesh.xyz")
    with pytest.raises(cagegen.MeshFileError, match="no_dir"):
        cagegen.write_mesh(tmp_path / "no_dir" / "a.obj", *icosphere(0))


def test_trimesh_adapter(sphere):
    trimesh = pytest.importorskip("trimesh")
    import cagegen.trimesh as ct

    v, f = sphere
    mesh = trimesh.Trimesh(v, f)
    out = ct.cage(mesh, resolution=8, frame="axis")
    assert isinstance(out, trimesh.Trimesh)
    assert out.is_watertight and out.is_winding_consistent and out.volume > mesh.volume
    assert out.metadata["cagegen"]["cage_vertices"] == len(out.vertices)
    assert out.metadata["cagegen"]["options"]["frame"] == "axis"
    assert out.metadata["cagegen_valid"] is True
    ref = cagegen.cage(v, f, resolution=8, frame="axis")
    np.testing.assert_array_equal(out.vertices, ref.vertices)
    np.testing.assert_array_equal(out.faces, ref.faces)
    with pytest.raises(cagegen.MeshError):
        ct.cage(trimesh.Scene())


def test_shared_meshes(shared_meshes):
    names = ["torus.STL", "Kitten.off", "fandisk.obj"]
    found = [shared_meshes / n for n in names if (shared_meshes / n).is_file()]
    if not found:
        pytest.skip(f"none of {names} in {shared_meshes}")
    for p in found:
        v, f = cagegen.read_mesh(p)
        c = cagegen.cage(v, f, resolution=10)
        assert c.valid, p
        assert cagegen.check(v, f, c.vertices, c.faces)["valid"], p


def test_torus_genus_kept_homeomorphic():
    v, f = torus(n=24, m=12)
    c = cagegen.cage(v, f, homeomorphic=True, resolution=8)
    assert c.report["topology_matches"]
    assert len(c.vertices) - len(c.faces) // 2 == 0


def test_the_default_searches_for_the_genus_and_reports_the_tunnels():
    # A thin torus: its hole closes in the plain cage at resolution 4.
    v, f = torus(n=24, m=12)
    default = cagegen.cage(v, f, resolution=4)
    plain = cagegen.cage(v, f, resolution=4, homeomorphic=False)
    assert default.report["options"]["homeomorphic"] is True
    assert default.report["topology_matches"], default.report["topology"]
    assert default.report["resolution"] > 4
    assert plain.report["resolutions_tried"] == [4]
    assert not plain.report["topology_matches"], "the premise: resolution 4 closes the hole"
    t = plain.report["tunnels"]
    assert t["limited_by"] == "plain"
    closed = sum(c["count"] for c in t["closed"])
    want = sum(c["mesh_genus"] for c in plain.report["topology"])
    got = sum(c["cage_genus"] for c in plain.report["topology"])
    assert closed == want - got
    # min_tunnel is checked and named.
    with pytest.raises(cagegen.OptionError) as e:
        cagegen.cage(v, f, min_tunnel=-1.0)
    assert e.value.option == "min_tunnel"
    # Asking only for tunnels as wide as the whole mesh leaves the hole out, and says so.
    loose = cagegen.cage(v, f, resolution=4, min_tunnel=1.0)
    assert loose.report["tunnels"]["limited_by"] == "min_tunnel"
    assert loose.report["resolution"] <= loose.report["tunnels"]["ceiling"]


def test_stubs_cover_the_compiled_module():
    import ast
    from importlib import resources

    pkg = resources.files("cagegen")
    assert pkg.joinpath("py.typed").is_file()
    tree = ast.parse(pkg.joinpath("_core.pyi").read_text())
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    public = {n for n in dir(cagegen._core) if not n.startswith("__")}
    assert public == stubbed
    for name in cagegen.__all__:
        assert getattr(cagegen, name).__doc__ or name == "DEFAULT_OPTIONS", name


def test_progress_is_told_every_stage_and_can_cancel(sphere):
    v, f = sphere
    seen = []

    def tell(stage, fraction):
        seen.append((stage, fraction))
        return True

    c = cagegen.cage(v, f, resolution=12, target_vertices=40, progress=tell)
    assert len(c.vertices) == 40
    stages = [s for s, _ in seen]
    for stage in ("prepare", "voxelize", "smooth", "simplify", "check"):
        assert stage in stages, stages
    fractions = [x for s, x in seen if x is not None]
    assert fractions and all(0.0 <= x <= 1.0 for x in fractions)
    assert fractions == sorted(fractions), "the simplification's fraction only grows"

    # A false answer stops the run at the next report: here, at the simplification.
    def stop_at_simplify(stage, fraction):
        return stage != "simplify"

    with pytest.raises(cagegen.CancelledError):
        cagegen.cage(v, f, resolution=12, target_vertices=40, progress=stop_at_simplify)

    # An exception in the callback cancels the run and reaches the caller as itself.
    def boom(stage, fraction):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        cagegen.cage(v, f, resolution=8, progress=boom)
    with pytest.raises(cagegen.OptionError):
        cagegen.cage(v, f, resolution=8, progress=42)
