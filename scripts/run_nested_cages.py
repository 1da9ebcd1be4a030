#!/usr/bin/env python3
"""Nested Cages (Sacht et al. 2015; PyPI `nested-cages`) on shared meshes, for side-by-side
figures: writes each cage as OUTDIR/<mesh>.<faces>.obj and prints its CPU seconds, so that
`cagegen check MESH CAGE` measures both tools' cages the same way.

Usage: python scripts/run_nested_cages.py OUTDIR FACES MESH [MESH...]
(needs `pip install nested-cages trimesh`; the settings are issue 15's: quad_order=2,
energy_expansion="None", energy_final="Volume").
"""
import os
import sys
import time

import numpy as np
import trimesh
from nested_cages import nested_cages


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    out, faces, meshes = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    os.makedirs(out, exist_ok=True)
    for path in meshes:
        # Welded (an STL is a soup of triangles), as cagegen reads it.
        m = trimesh.load(path, force="mesh", process=True)
        v = np.asfortranarray(m.vertices, dtype=np.float64)
        f = np.asfortranarray(m.faces, dtype=np.int32)
        start = time.process_time()
        try:
            [(cv, cf)] = nested_cages(v, f, [faces], quad_order=2,
                                      energy_expansion="None", energy_final="Volume")
        except RuntimeError as e:
            print(f"{os.path.basename(path)} {faces}: failed: {e}", flush=True)
            continue
        cpu = time.process_time() - start
        name = os.path.join(out, f"{os.path.basename(path)}.{faces}.obj")
        tmp = name + ".tmp"
        with open(tmp, "w") as fh:
            fh.writelines(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in cv)
            fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in cf)
        os.replace(tmp, name)
        print(f"{os.path.basename(path)} {faces}: {len(cf)} faces, {cpu:.1f} CPU s", flush=True)


if __name__ == "__main__":
    main()
