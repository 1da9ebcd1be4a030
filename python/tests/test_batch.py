"""cagegen.batch on a local Ray (2 CPUs) and on the local engine: one row per input, outputs
written atomically, reruns skip what is done and retry what failed."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cagegen
import cagegen.batch as batch
from conftest import ELK, icosphere, torus

OPTS = {"resolution": 8}


def make_folder(d: Path) -> dict[str, bool]:
    """Meshes in `d`, and whether each should get a cage."""
    d.mkdir()
    cagegen.write_mesh(d / "sphere.obj", *icosphere(2))
    cagegen.write_mesh(d / "ring.off", *torus())
    cagegen.write_mesh(d / "ring.ply", *torus(2.0, 0.6, 24, 12))  # shares a stem with ring.off
    if ELK.is_file():
        shutil.copy(ELK, d / "elk.off")
    (d / "garbage.stl").write_bytes(b"\x00\x01 not a mesh at all" * 3)
    (d / "truncated.off").write_text("OFF\n4 2 0\n0 0 0\n1 0 0\n")
    (d / "empty.ply").write_bytes(b"")
    (d / "flat.obj").write_text("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n")  # all degenerate
    (d / "notes.txt").write_text("not a mesh, not listed")
    good = {"sphere.obj", "ring.off", "ring.ply"} | ({"elk.off"} if ELK.is_file() else set())
    return {p.name: p.name in good for p in d.iterdir() if p.suffix != ".txt"}


def read_rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def check_outputs(out: Path, rows: list[dict], expected: dict[str, bool]) -> None:
    assert sorted(Path(r["input"]).name for r in rows) == sorted(expected)
    assert read_rows(out) == rows
    for r in rows:
        assert set(r) == {"input", "ok", "cage", "report", "error", "seconds"}
        name = Path(r["input"]).name
        assert r["ok"] == expected[name], r
        if r["ok"]:
            assert r["error"] is None
            v, f = cagegen.read_mesh(r["cage"])
            rep = json.loads(Path(r["report"]).read_text())
            assert rep["valid"] and rep["cage_vertices"] == len(v)
            assert rep["input_file"] == r["input"]
            src = cagegen.read_mesh(r["input"])
            assert cagegen.check(*src, v, f)["valid"]
        else:
            assert r["cage"] is None and r["report"] is None
            assert name in r["error"], r["error"]
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    # One cage and one report per good input, nothing else.
    made = sorted(p.name for p in out.iterdir() if p.name != "results.jsonl")
    assert len(made) == 2 * sum(expected.values())


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_batch_rows_outputs_rerun(tmp_path, ray_local, capsys):
    inp, out = tmp_path / "in", tmp_path / "out"
    expected = make_folder(inp)
    rows = batch.run(inp, out, engine="ray", **OPTS)
    check_outputs(out, rows, expected)
    err = capsys.readouterr().err
    assert err.count("FAILED") == list(expected.values()).count(False)
    assert "[1/" in err
    # The shared stem got distinct names.
    assert {"ring.off.cage.obj", "ring.ply.cage.obj"} <= {p.name for p in out.iterdir()}

    # Rerun: done ones are not rewritten, failed ones retried (one now fixed).
    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.name != "results.jsonl"}
    cagegen.write_mesh(inp / "truncated.off", *icosphere(1))
    expected["truncated.off"] = True
    rows2 = batch.run(inp, out, engine="ray", **OPTS)
    check_outputs(out, rows2, expected)
    for name, t in stamps.items():
        assert (out / name).stat().st_mtime_ns == t, f"{name} was rewritten"
    before = {r["input"]: r for r in rows}
    for r in rows2:
        if before[r["input"]]["ok"]:
            assert r == before[r["input"]]  # the earlier row, kept
    err = capsys.readouterr().err
    assert f"{sum(v for k, v in expected.items() if k != 'truncated.off')} done already" in err


def test_local_engine_manifest_and_partial_outputs(tmp_path):
    inp, out = tmp_path / "in", tmp_path / "out"
    make_folder(inp)
    manifest = tmp_path / "list.txt"
    manifest.write_text(
        "# meshes\nin/sphere.obj\n\n" + f"{inp / 'garbage.stl'}\n" + "in/missing.obj\n"
    )
    out.mkdir()
    # A cage left without its report (a run killed between the two) is redone.
    (out / "sphere.cage.obj").write_text("partial")
    rows = batch.run(manifest, out, engine="local", jobs=2, quiet=True, **OPTS)
    assert [Path(r["input"]).name for r in rows] == ["sphere.obj", "garbage.stl", "missing.obj"]
    assert [r["ok"] for r in rows] == [True, False, False]
    assert "missing.obj" in rows[2]["error"]
    v, f = cagegen.read_mesh(out / "sphere.cage.obj")
    assert cagegen.check(*icosphere(2), v, f)["valid"]
    assert read_rows(out) == rows


def test_cli_local(tmp_path):
    inp, out = tmp_path / "in", tmp_path / "out"
    inp.mkdir()
    cagegen.write_mesh(inp / "a.obj", *icosphere(1))
    (inp / "b.obj").write_text("v 1 2\n")
    env = dict(os.environ, PYTHONPATH="")
    cmd = [sys.executable, "-m", "cagegen.batch", str(inp), str(out), "--engine", "local"]
    p = subprocess.run(cmd + ["-r", "6", "--target-vertices", "20"], capture_output=True,
                       text=True, env=env, timeout=120)
    assert p.returncode == 1, p.stderr  # one input failed
    rows = read_rows(out)
    assert [r["ok"] for r in rows] == [True, False]
    assert "b.obj" in p.stderr and "FAILED" in p.stderr
    assert len(cagegen.read_mesh(out / "a.cage.obj")[0]) == 20
    cagegen.write_mesh(inp / "c.obj", *icosphere(2))
    p = subprocess.run(cmd + ["--margin", "0.5"], capture_output=True, text=True, env=env,
                       timeout=120)
    rows2 = read_rows(out)
    assert p.returncode == 1 and rows2[0] == rows[0]  # a.obj done, kept
    assert [r["ok"] for r in rows2] == [True, False, False]
    assert "margin" in rows2[2]["error"] and "c.obj" in rows2[2]["error"]
    p = subprocess.run(cmd[:3] + [str(tmp_path / "nowhere"), str(out)], capture_output=True,
                       text=True, env=env, timeout=120)
    assert p.returncode == 2 and "nowhere" in p.stderr
