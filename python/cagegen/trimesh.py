"""cagegen for trimesh users: ``cagegen.trimesh.cage(mesh, **options) -> trimesh.Trimesh``.

Needs the ``trimesh`` package (``pip install "cagegen[trimesh]"``).
"""

from __future__ import annotations

from typing import Any

import trimesh as _trimesh

import cagegen as _cagegen

__all__ = ["cage"]


def cage(mesh: _trimesh.Trimesh, **options: Any) -> _trimesh.Trimesh:
    """The cage of a ``trimesh.Trimesh`` as a new ``Trimesh`` (not processed or merged, so its
    vertices and faces are exactly cagegen's). ``options`` are those of :func:`cagegen.cage`.
    The run report is in ``result.metadata["cagegen"]`` and the verdict in
    ``result.metadata["cagegen_valid"]``.
    """
    if not isinstance(mesh, _trimesh.Trimesh):
        raise _cagegen.MeshError(
            f"mesh: expected a trimesh.Trimesh, got {type(mesh).__name__} "
            "(for a Scene, use scene.to_geometry() or scene.dump(concatenate=True))"
        )
    c = _cagegen.cage(mesh.vertices, mesh.faces, **options)
    return _trimesh.Trimesh(
        vertices=c.vertices,
        faces=c.faces,
        process=False,
        metadata={"cagegen": c.report, "cagegen_valid": c.valid},
    )
