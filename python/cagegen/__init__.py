"""Automatic coarse bounding cages for dense triangle meshes.

Arrays in, arrays out: vertices are any (n, 3) float array-like, faces any (m, 3) integer
array-like (numpy arrays of any dtype, trimesh's TrackedArray, nested lists). Every call
releases the GIL for the whole computation, so other Python threads keep running and several
cages can be made at once from a thread pool.

    >>> import cagegen
    >>> v, f = cagegen.read_mesh("data/elk.off")
    >>> c = cagegen.cage(v, f, target_vertices=250)
    >>> c.vertices.shape, c.valid
    ((250, 3), True)

Errors are :class:`CageError` (a ``ValueError``) or one of its subclasses:
:class:`MeshError` (bad arrays or mesh), :class:`MeshFileError` (a file that cannot be read or
written), :class:`OptionError` (an option out of range; ``.option`` is the keyword) and
:class:`InternalError` (a bug, including a Rust panic).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, NamedTuple

import numpy as np

from . import _core
from ._core import (
    CageError,
    CancelledError,
    InternalError,
    MeshError,
    MeshFileError,
    OptionError,
)

__all__ = [
    "Cage",
    "CageError",
    "CancelledError",
    "DEFAULT_OPTIONS",
    "Fit",
    "GreenCoordinates",
    "InternalError",
    "MeshError",
    "MeshFileError",
    "OptionError",
    "cage",
    "check",
    "deform",
    "default_options",
    "fit",
    "green_coordinates",
    "mean_value_coordinates",
    "nested_cages",
    "read_mesh",
    "render",
    "write_mesh",
]

__version__ = "0.1.0"


def default_options() -> dict[str, Any]:
    """The Rust library's ``CageOptions::default()``, read at run time, as a dict."""
    return json.loads(_core.default_options())


#: ``CageOptions::default()`` as loaded with the extension (see :func:`default_options`).
DEFAULT_OPTIONS: dict[str, Any] = default_options()


# --------------------------------------------------------------------------------------------
# Array conversion and validation (done here, vectorized, so every entry point names the
# argument that is wrong).


def _option_error(keyword: str, message: str) -> OptionError:
    err = OptionError(f"{keyword}: {message}")
    err.option = keyword
    return err


def _points(a: Any, name: str, *, allow_empty: bool = False) -> np.ndarray:
    """(n, 3) C-contiguous float64, finite, from any float array-like."""
    try:
        arr = np.asarray(a)
    except Exception as e:  # ragged lists and the like
        raise MeshError(f"{name}: cannot be read as an (n, 3) array: {e}") from None
    if arr.dtype.kind not in "fiu":
        raise MeshError(f"{name}: expected numbers, got an array of dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MeshError(f"{name}: expected shape (n, 3), got {arr.shape}")
    if arr.shape[0] == 0 and not allow_empty:
        raise MeshError(f"{name}: no vertices")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MeshError(f"{name}: vertex {i} has a non-finite coordinate {arr[i].tolist()}")
    return arr


def _faces(a: Any, name: str, n_vertices: int, *, corners: tuple[int, ...] = (3,)) -> np.ndarray:
    """(m, k) C-contiguous uint32 with every index in [0, n_vertices), from any integer
    array-like (floats holding whole numbers are accepted too)."""
    try:
        arr = np.asarray(a)
    except Exception as e:
        raise MeshError(f"{name}: cannot be read as an (m, 3) array: {e}") from None
    shape = " or ".join(f"(m, {k})" for k in corners)
    if arr.ndim != 2 or arr.shape[1] not in corners:
        raise MeshError(f"{name}: expected shape {shape}, got {arr.shape}")
    if arr.shape[0] == 0:
        raise MeshError(f"{name}: no faces")
    if arr.dtype.kind == "f":
        if not (np.isfinite(arr).all() and (arr == np.round(arr)).all()):
            raise MeshError(f"{name}: indices must be whole numbers")
    elif arr.dtype.kind not in "iu":
        raise MeshError(f"{name}: expected integer indices, got dtype {arr.dtype}")
    lo, hi = arr.min(), arr.max()
    if lo < 0 or hi >= n_vertices:
        bad = np.flatnonzero(((arr < 0) | (arr >= n_vertices)).any(axis=1))[0]
        raise MeshError(
            f"{name}: face {int(bad)} {arr[bad].tolist()} indexes a vertex outside "
            f"0..{n_vertices - 1} (there are {n_vertices} vertices)"
        )
    return np.ascontiguousarray(arr, dtype=np.uint32)


def _mesh(vertices: Any, faces: Any, what: str = "") -> tuple[np.ndarray, np.ndarray]:
    v = _points(vertices, f"{what}vertices")
    return v, _faces(faces, f"{what}faces", len(v))


def _int(keyword: str, value: Any, minimum: int) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _option_error(keyword, f"expected an integer, got {value!r}")
    if value < minimum:
        raise _option_error(keyword, f"must be at least {minimum}, got {value}")
    return int(value)


def _float(keyword: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _option_error(keyword, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise _option_error(keyword, f"must be finite, got {value}")
    return float(value)


def _bool(keyword: str, value: Any) -> bool | None:
    if value is None:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise _option_error(keyword, f"expected True or False, got {value!r}")
    return bool(value)


# --------------------------------------------------------------------------------------------
# Cages.


@dataclass(frozen=True)
class Cage:
    """A checked cage.

    Attributes:
        vertices: (n, 3) float64 positions.
        faces: (m, 3) int64 triangles, outward.
        quads: (m / 2, 4) int64 voxel quads when ``quads=True`` was asked (triangle ``2k`` and
            ``2k + 1`` are quad ``k`` split along its first diagonal), else None.
        valid: the checker's verdict (every returned cage is valid; kept for symmetry with
            the report).
        report: the run report, the same JSON the CLI's ``--report`` writes (options,
            resolutions tried, voxel counts, topology, smoothing, simplification, the full
            ``check`` report and per-stage ``seconds``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    valid: bool
    report: dict[str, Any] = field(repr=False)
    quads: np.ndarray | None = None

    def __repr__(self) -> str:
        return (
            f"Cage({len(self.vertices)} vertices, {len(self.faces)} faces, "
            f"valid={self.valid}, resolution={self.report.get('resolution')})"
        )


def cage(
    vertices: Any,
    faces: Any,
    *,
    resolution: int | None = None,
    sparse_factor: float | None = None,
    homeomorphic: bool | None = None,
    target_vertices: int | None = None,
    target_faces: int | None = None,
    margin: float | None = None,
    smooth_iterations: int = 20,
    frame: str = "pca",
    max_resolution: int | None = None,
    min_tunnel: float | None = None,
    quads: bool = False,
    progress: Callable[[str, float | None], object] | None = None,
) -> Cage:
    """Builds a coarse bounding cage of a triangle mesh.

    Args:
        vertices: (n, 3) float array-like.
        faces: (m, 3) integer array-like of indices into ``vertices``.
        resolution: voxels across the mesh's longest extent: where the genus search starts,
            or the resolution itself with ``homeomorphic=False`` (16, or what a target needs,
            when neither this nor ``sparse_factor`` is given).
        sparse_factor: the paper's cage/mesh vertex ratio; sets the resolution.
        homeomorphic: raise the resolution until the cage has the mesh's genus (for open and
            non-manifold parts, the genus of the coarse closed voxel solid). None takes the
            library's default, on (``DEFAULT_OPTIONS["homeomorphic"]``); False gives the
            paper's plain voxel cage.
        target_vertices: simplify to exactly this many vertices.
        target_faces: simplify to exactly this many (an even number of) triangles.
        margin: smallest cage/mesh gap, as a fraction of the voxel edge, in (0, 0.2]; None
            takes the library's default: 0.05, or 0.02 for a target above about 280 vertices
            whose cage starts from the mesh offset.
        smooth_iterations: constrained curvature-flow iterations (0: the voxel surface).
        frame: ``"pca"`` (principal axes) or ``"axis"`` (world axes).
        max_resolution: where the homeomorphic search stops; None takes the library's default.
        min_tunnel: the narrowest tunnel the search must open, as a fraction of the diagonal
            of the mesh's box in its frame (None: the library's 0.005). Narrower ones it leaves closed are listed
            in ``report["tunnels"]["closed"]``.
        quads: also return the voxel quads (``Cage.quads``).
        progress: called as ``progress(stage, fraction)`` when each stage starts (``stage`` a
            name such as ``"voxelize"`` or ``"simplify"``) and every few dozen collapses of the
            simplification (``fraction`` of it done, else None); a false answer stops the run
            with :class:`CancelledError`. It runs on the calling thread, holding the GIL. Ctrl-C
            (a pending signal) stops the run too, raising ``KeyboardInterrupt``.

    Returns:
        A :class:`Cage` that passed the exact checker.

    Raises:
        MeshError: bad arrays (shape, NaN, index out of range, no faces) or a mesh the
            pipeline refuses (all faces degenerate, coordinates out of range).
        OptionError: an option out of range (``.option`` names the keyword).
        InternalError: a bug.
        CancelledError: ``progress`` returned a false value.
    """
    return _cages(
        vertices,
        faces,
        resolution=resolution,
        sparse_factor=sparse_factor,
        homeomorphic=homeomorphic,
        targets=[] if target_vertices is None else [target_vertices],
        target_faces=target_faces,
        margin=margin,
        smooth_iterations=smooth_iterations,
        frame=frame,
        max_resolution=max_resolution,
        min_tunnel=min_tunnel,
        quads=quads,
        progress=progress,
        nested=None,
    )[0]


def nested_cages(
    vertices: Any,
    faces: Any,
    target_vertices: Sequence[int],
    *,
    resolution: int | None = None,
    margin: float | None = None,
    smooth_iterations: int = 20,
    frame: str = "pca",
    max_resolution: int | None = None,
    min_tunnel: float | None = None,
    progress: Callable[[str, float | None], object] | None = None,
) -> list[Cage]:
    """Cages of exactly each of ``target_vertices`` vertices, largest first, each strictly
    enclosing the next finer one (and so the mesh), as ``cagegen cage --target-vertices
    1000,250,100 --nested`` makes them: the finest from the mesh, each coarser one as the cage
    of the one before. Every cage is checked against the mesh (``report["check"]``, whose
    tightness is against the mesh) and against the finer cage (``report["nesting"]``). The
    options are those of :func:`cage`.

    Raises:
        OptionError: ``target_vertices`` is not a sequence of integers of at least 4, or
            another option is out of range.
    """
    if isinstance(target_vertices, (str, bytes)) or not isinstance(target_vertices, Sequence):
        raise _option_error(
            "target_vertices", f"expected a sequence of vertex counts, got {target_vertices!r}"
        )
    counts = [_int("target_vertices", n, 4) for n in target_vertices]
    if not counts:
        raise _option_error("target_vertices", "give at least one vertex count")
    return _cages(
        vertices,
        faces,
        resolution=resolution,
        sparse_factor=None,
        homeomorphic=None,
        targets=counts,
        target_faces=None,
        margin=margin,
        smooth_iterations=smooth_iterations,
        frame=frame,
        max_resolution=max_resolution,
        min_tunnel=min_tunnel,
        quads=False,
        progress=progress,
        nested=True,
    )


def _cages(
    vertices: Any,
    faces: Any,
    *,
    resolution: int | None,
    sparse_factor: float | None,
    homeomorphic: bool | None,
    targets: list[Any],
    target_faces: int | None,
    margin: float | None,
    smooth_iterations: int,
    frame: str,
    max_resolution: int | None,
    min_tunnel: float | None,
    quads: bool,
    progress: Callable[[str, float | None], object] | None,
    nested: bool | None,
) -> list[Cage]:
    v, f = _mesh(vertices, faces)
    if progress is not None and not callable(progress):
        raise _option_error("progress", "must be callable or None")
    if frame not in ("pca", "axis"):
        raise _option_error("frame", f'must be "pca" or "axis", got {frame!r}')
    counts = [_int("target_vertices", n, 4) for n in targets]
    out = _core.cage(
        v,
        f,
        _int("resolution", resolution, 1),
        _float("sparse_factor", sparse_factor),
        _bool("homeomorphic", homeomorphic),
        counts[0] if counts else None,
        _int("target_faces", target_faces, 4),
        _float("margin", margin),
        _int("smooth_iterations", smooth_iterations, 0),
        frame,
        _int("max_resolution", max_resolution, 1),
        _bool("quads", quads),
        progress,
        min_tunnel=_float("min_tunnel", min_tunnel),
        more_targets=counts[1:],
        nested=nested,
    )
    cages = []
    for out_v, out_f, out_q, report in out:
        rep = json.loads(report)
        cages.append(
            Cage(vertices=out_v, faces=out_f, valid=bool(rep["valid"]), report=rep, quads=out_q)
        )
    return cages


def check(
    vertices: Any, faces: Any, cage_vertices: Any, cage_faces: Any, *, margin: float = 0.0
) -> dict[str, Any]:
    """Checks a cage against a mesh exactly; returns the checker's report (the JSON of
    ``cagegen check --json``): ``cage`` and ``mesh`` facts (``cage["shape"]``: the share of
    triangles under 10 degrees, the median and the least smallest angle), ``enclosure``,
    ``tightness``, ``valid`` and ``failures`` (each a dict with a ``kind``). ``margin`` is an absolute smallest gap (0: only no contact)."""
    m = _mesh(vertices, faces)
    c = _mesh(cage_vertices, cage_faces, "cage_")
    g = _float("margin", margin) or 0.0
    if g < 0:
        raise _option_error("margin", f"must be zero or positive, got {margin}")
    return json.loads(_core.check(*m, *c, g))


# --------------------------------------------------------------------------------------------
# Coordinates and deformation.


class GreenCoordinates(NamedTuple):
    """Green coordinates of points in a cage: ``phi`` (points x cage vertices, rows sum to 1)
    and ``psi`` (points x cage faces)."""

    phi: np.ndarray
    psi: np.ndarray


def _tolerance(tolerance: float | None) -> float | None:
    t = _float("tolerance", tolerance)
    if t is not None and t < 0:
        raise _option_error("tolerance", f"must be zero or positive, got {tolerance}")
    return t


def mean_value_coordinates(
    points: Any,
    cage_vertices: Any,
    cage_faces: Any,
    *,
    allow_outside: bool = False,
    tolerance: float | None = None,
) -> np.ndarray:
    """Mean value coordinates (Ju, Schaefer, Warren 2005) of ``points`` in a closed, outward
    triangle cage: a (points, cage vertices) float64 matrix whose rows sum to one, so
    ``W @ cage_vertices`` gives the points back and ``W @ moved_cage`` deforms them.

    ``allow_outside`` accepts points outside the cage (some weights may then be negative);
    ``tolerance`` is the on-cage distance as a fraction of the cage's diagonal (default 1e-12).
    """
    p = _points(points, "points", allow_empty=True)
    c = _mesh(cage_vertices, cage_faces, "cage_")
    return _core.mean_value_coordinates(
        p, *c, bool(_bool("allow_outside", allow_outside)), _tolerance(tolerance)
    )


def green_coordinates(
    points: Any, cage_vertices: Any, cage_faces: Any, *, tolerance: float | None = None
) -> GreenCoordinates:
    """Green coordinates (Lipman, Levin, Cohen-Or 2008) of ``points`` inside a closed,
    outward triangle cage: ``(phi, psi)``, see :class:`GreenCoordinates`. Points outside or
    on the cage are a :class:`MeshError`. Apply them with :func:`deform`."""
    p = _points(points, "points", allow_empty=True)
    c = _mesh(cage_vertices, cage_faces, "cage_")
    phi, psi = _core.green_coordinates(p, *c, _tolerance(tolerance))
    return GreenCoordinates(phi, psi)


def deform(
    weights: np.ndarray | GreenCoordinates,
    cage_vertices: Any,
    cage_faces: Any,
    deformed_cage_vertices: Any,
) -> np.ndarray:
    """Moves points with their cage: ``weights`` from :func:`mean_value_coordinates` or
    :func:`green_coordinates` (computed against the rest cage ``cage_vertices``,
    ``cage_faces``), applied to the moved cage ``deformed_cage_vertices`` (same vertex count
    and faces). Returns the deformed points, (points, 3) float64.

    Mean value: ``W @ V'``. Green: ``phi @ V' + psi @ (s n')``, ``n'`` the moved faces' unit
    normals and ``s`` their stretch factors against the rest faces.
    """
    rest_v, rest_f = _mesh(cage_vertices, cage_faces, "cage_")
    moved = _points(deformed_cage_vertices, "deformed_cage_vertices")
    if moved.shape != rest_v.shape:
        raise MeshError(
            f"deformed_cage_vertices: {len(moved)} vertices where the cage has {len(rest_v)}"
        )
    if isinstance(weights, GreenCoordinates) or (
        isinstance(weights, tuple) and len(weights) == 2
    ):
        phi, psi = (np.asarray(w, dtype=np.float64) for w in weights)
        if phi.ndim != 2 or phi.shape[1] != len(rest_v):
            raise MeshError(f"weights: phi has shape {phi.shape}, expected (points, {len(rest_v)})")
        if psi.shape != (phi.shape[0], len(rest_f)):
            raise MeshError(
                f"weights: psi has shape {psi.shape}, expected ({phi.shape[0]}, {len(rest_f)})"
            )
        scaled_normals = _core.green_scaled_normals(rest_v, rest_f, moved)
        return phi @ moved + psi @ scaled_normals
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != len(rest_v):
        raise MeshError(f"weights: shape {w.shape}, expected (points, {len(rest_v)})")
    return w @ moved


# --------------------------------------------------------------------------------------------
# Fitting, pictures, files.


@dataclass(frozen=True)
class Fit:
    """A subdivision surface fitted to a mesh.

    Attributes:
        control_vertices, control_faces: the fitted control mesh (the cage refined ``levels``
            times; faces have 3 columns for Loop, 4 for Catmull-Clark).
        surface_vertices, surface_faces: the fitted limit surface, triangulated.
        report: scheme, scale, ``max_error`` and ``rms_error`` (mesh normalized to
            [-1, 1]^3), per-iteration errors and seconds.
        cage_vertices, cage_faces: the cage the fit built and started from, when it was given
            none (else None).
    """

    control_vertices: np.ndarray
    control_faces: np.ndarray
    surface_vertices: np.ndarray
    surface_faces: np.ndarray
    report: dict[str, Any] = field(repr=False)
    cage_vertices: np.ndarray | None = field(default=None, repr=False)
    cage_faces: np.ndarray | None = field(default=None, repr=False)


def fit(
    vertices: Any,
    faces: Any,
    cage_vertices: Any = None,
    cage_faces: Any = None,
    *,
    levels: int = 1,
    iterations: int = 12,
    smoothness: float = 1e-3,
    minimax: float = 0.3,
    cage_sizes: Sequence[int] = (700, 1000),
    goal: float = 1e-2,
) -> Fit:
    """Fits a subdivision surface to the mesh with the cage as initial control mesh: Loop for
    a triangle cage ((k, 3) faces), Catmull-Clark for a quad cage ((k, 4) faces, e.g.
    ``Cage.quads``). ``levels`` refinements of the cage are fitted (coarser first), at most
    ``iterations`` solves each, with a ``smoothness`` weight on the Laplacian term; then up to
    half as many solves in which a share ``minimax`` (in [0, 1)) of the weight moves to where
    surface and mesh are farthest apart, for a lower max-norm error (0: least squares alone).

    Without a cage, cages of the mesh's genus are built at each of ``cage_sizes`` vertices in
    turn until a fit's max-norm error (mesh normalized to [-1, 1]^3) is at most ``goal``; the
    best fit is returned with its cage (``Fit.cage_vertices``, ``Fit.cage_faces``), its report
    listing the tries (``cage_tries``) and the cage's size (``cage_vertices``)."""
    m = _mesh(vertices, faces)
    if (cage_vertices is None) != (cage_faces is None):
        raise MeshError("cage_vertices and cage_faces: give both or neither")
    cv = cf = None
    if cage_vertices is not None:
        cv = _points(cage_vertices, "cage_vertices")
        cf = _faces(cage_faces, "cage_faces", len(cv), corners=(3, 4))
    if isinstance(cage_sizes, np.ndarray):
        cage_sizes = cage_sizes.tolist()
    if isinstance(cage_sizes, (str, bytes)) or not isinstance(cage_sizes, Sequence):
        raise _option_error("cage_sizes", f"expected a sequence of integers, got {cage_sizes!r}")
    sizes = [_int("cage_sizes", n, 4) for n in cage_sizes]
    if not sizes or None in sizes:
        raise _option_error("cage_sizes", f"give one or more integers, got {cage_sizes!r}")
    g = _float("goal", goal)
    if g is None or g < 0:
        raise _option_error("goal", f"must be zero or positive, got {goal}")
    s = _float("smoothness", smoothness)
    if s is None or s < 0:
        raise _option_error("smoothness", f"must be zero or positive, got {smoothness}")
    mm = _float("minimax", minimax)
    if mm is None or not 0 <= mm < 1:
        raise _option_error("minimax", f"must be at least 0 and below 1, got {minimax}")
    levels_, its = _int("levels", levels, 0), _int("iterations", iterations, 1)
    out = _core.fit(*m, cv, cf, levels_, its, s, mm, sizes, g)
    cage = out[5] or (None, None)
    return Fit(*out[:4], report=json.loads(out[4]), cage_vertices=cage[0], cage_faces=cage[1])


def render(
    vertices: Any,
    faces: Any,
    cage_vertices: Any = None,
    cage_faces: Any = None,
    *,
    width: int = 1024,
    height: int = 768,
    view: str = "iso",
    smooth: bool = False,
) -> bytes:
    """A picture of the mesh (and its cage, translucent with its wire, when given) as PNG
    bytes. ``view``: ``"front"``, ``"side"``, ``"top"``, ``"iso"`` or ``"all"`` (2x2)."""
    m = _mesh(vertices, faces)
    c = (None, None)
    if (cage_vertices is None) != (cage_faces is None):
        raise MeshError("cage_vertices and cage_faces: give both or neither")
    if cage_vertices is not None:
        c = _mesh(cage_vertices, cage_faces, "cage_")
    w, h = _int("width", width, 1), _int("height", height, 1)
    return _core.render(*m, *c, w, h, str(view), bool(_bool("smooth", smooth)))


def read_mesh(path: str | PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Reads an OBJ, PLY, OFF or STL file: ``(vertices (n, 3) float64, faces (m, 3) int64)``,
    polygons fan-triangulated. Raises :class:`MeshFileError` naming the file and the problem."""
    return _core.read_mesh(path)


def write_mesh(path: str | PathLike[str], vertices: Any, faces: Any) -> None:
    """Writes a mesh (OBJ, PLY binary or OFF by the extension; (m, 4) faces write quads)
    through a temporary file renamed into place, so ``path`` never holds a partial mesh."""
    v = _points(vertices, "vertices", allow_empty=True)
    f = _faces(faces, "faces", len(v), corners=(3, 4))
    _core.write_mesh(path, v, f)
