"""The GIL is released during a call: Python threads progress, thread pools make cages."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import cagegen
from conftest import icosphere, torus


def test_python_thread_runs_during_a_long_call(elk):
    v, f = elk
    count = 0
    stop = threading.Event()

    def counter():
        nonlocal count
        while not stop.is_set():
            count += 1

    t = threading.Thread(target=counter)
    t.start()
    try:
        time.sleep(0.05)
        before = count
        start = time.perf_counter()
        c = cagegen.cage(v, f, homeomorphic=True, resolution=40)
        seconds = time.perf_counter() - start
        during = count - before
    finally:
        stop.set()
        t.join()
    assert c.valid
    assert seconds > 0.2, f"the call took {seconds:.3f} s, too short to measure"
    # With the GIL held for the call the counter could not move (at most one switch interval
    # of 5 ms before the call starts); released, it counts all along.
    rate = during / seconds
    assert rate > 20_000, f"{during} increments in {seconds:.2f} s"


def test_thread_pool_makes_several_cages():
    meshes = [icosphere(2), torus(), icosphere(3, radius=2.0), torus(2.0, 0.5, 40, 20)]
    sequential = [cagegen.cage(v, f, resolution=10) for v, f in meshes]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda m: cagegen.cage(*m, resolution=10), meshes))
    for (v, f), s, p in zip(meshes, sequential, parallel):
        assert p.valid
        np.testing.assert_array_equal(p.vertices, s.vertices)
        np.testing.assert_array_equal(p.faces, s.faces)
        assert cagegen.check(v, f, p.vertices, p.faces)["valid"]
