"""Shared fixtures: small meshes built in code, the repo's elk, and the shared test meshes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
ELK = REPO / "data" / "elk.off"


def icosphere(subdivisions: int = 2, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward icosphere (12, 42, 162, ... vertices)."""
    t = (1 + 5**0.5) / 2
    v = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]
    f = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(subdivisions):
        mid: dict[tuple[int, int], int] = {}

        def m(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = verts[a] + verts[b]
                verts.append(p / np.linalg.norm(p))
                mid[key] = len(verts) - 1
            return mid[key]

        nf = []
        for a, b, c in faces:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = nf
    return np.array(verts) * radius, np.array(faces, dtype=np.int64)


def torus(major: float = 1.0, minor: float = 0.35, n: int = 32, m: int = 16):
    """A closed, outward torus of genus 1 around the z axis."""
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    u, w = 2 * np.pi * i / n, 2 * np.pi * j / m
    x = (major + minor * np.cos(w)) * np.cos(u)
    y = (major + minor * np.cos(w)) * np.sin(u)
    z = minor * np.sin(w)
    v = np.stack([x, y, z], -1).reshape(-1, 3)
    idx = lambda a, b: (a % n) * m + (b % m)  # noqa: E731
    f = []
    for a in range(n):
        for b in range(m):
            p, q, r, s = idx(a, b), idx(a + 1, b), idx(a + 1, b + 1), idx(a, b + 1)
            f += [(p, q, r), (p, r, s)]
    return v, np.array(f, dtype=np.int64)


@pytest.fixture(scope="session")
def sphere():
    return icosphere(2)


@pytest.fixture(scope="session")
def ring():
    return torus()


@pytest.fixture(scope="session")
def elk():
    import cagegen

    if not ELK.is_file():
        pytest.skip(f"{ELK} is missing (the repo's sample mesh)")
    return cagegen.read_mesh(ELK)


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    d = Path(os.environ.get("CAGEGEN_MESHES", REPO.parent / "shared" / "meshes"))
    if not d.is_dir():
        reason = f"shared meshes not found at {d} (set CAGEGEN_MESHES)"
        print(reason)
        pytest.skip(reason)
    return d
