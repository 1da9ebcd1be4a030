"""Type stubs of the compiled module ``cagegen._core`` (use the wrappers in ``cagegen``,
which convert and validate their arguments first)."""

import os
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
U32 = npt.NDArray[np.uint32]
I64 = npt.NDArray[np.int64]

class CageError(ValueError):
    """Base class of every error cagegen raises."""

class MeshError(CageError):
    """The mesh, cage or points given cannot be used."""

class MeshFileError(MeshError):
    """A mesh file cannot be read or written."""

class OptionError(CageError):
    """An option is out of range; ``option`` is the keyword."""

    option: str

class InternalError(CageError):
    """A bug in cagegen, including a Rust panic."""

class CancelledError(CageError):
    """The progress callback returned False, so the run stopped."""

def default_options() -> str: ...
def cage(
    vertices: F64,
    faces: U32,
    resolution: int | None,
    sparse_factor: float | None,
    homeomorphic: bool | None,
    target_vertices: int | None,
    target_faces: int | None,
    margin: float | None,
    smooth_iterations: int | None,
    frame: str | None,
    max_resolution: int | None,
    quads: bool | None,
    progress: Callable[[str, float | None], object] | None = None,
    min_tunnel: float | None = None,
    more_targets: list[int] = ...,
    nested: bool | None = None,
) -> list[tuple[F64, I64, I64 | None, str]]: ...
def check(
    vertices: F64, faces: U32, cage_vertices: F64, cage_faces: U32, margin: float
) -> str: ...
def mean_value_coordinates(
    points_: F64,
    cage_vertices: F64,
    cage_faces: U32,
    allow_outside: bool,
    tolerance: float | None,
) -> F64: ...
def green_coordinates(
    points_: F64, cage_vertices: F64, cage_faces: U32, tolerance: float | None
) -> tuple[F64, F64]: ...
def green_scaled_normals(
    cage_vertices: F64, cage_faces: U32, deformed_vertices: F64
) -> F64: ...
def fit(
    vertices: F64,
    faces_: U32,
    cage_vertices: F64,
    cage_faces: U32,
    levels: int,
    iterations: int,
    smoothness: float,
    minimax: float,
) -> tuple[F64, I64, F64, I64, str]: ...
def render(
    vertices: F64,
    faces_: U32,
    cage_vertices: F64 | None,
    cage_faces: U32 | None,
    width: int,
    height: int,
    view: str,
    smooth: bool,
) -> bytes: ...
def read_mesh(path: str | os.PathLike[str]) -> tuple[F64, I64]: ...
def write_mesh(
    path: str | os.PathLike[str], vertices: F64, faces_: U32
) -> None: ...
def _panic() -> None: ...
