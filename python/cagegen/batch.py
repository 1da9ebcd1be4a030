"""Cages for many meshes: ``python -m cagegen.batch IN OUT [--engine ray|local] [cage options]``.

``IN`` is a folder (every ``.obj``, ``.ply``, ``.off`` and ``.stl`` in it, sorted, not
recursive), a manifest (a text file listing one mesh path a line; blank lines and lines starting
with ``#`` are skipped; relative paths are taken from the manifest's folder) or a single mesh.
For each input ``NAME.EXT``, ``OUT/NAME.cage.obj`` and ``OUT/NAME.report.json`` are written
(each to a temporary name, then renamed: a killed run leaves no partial file), and
``OUT/results.jsonl`` gets exactly one row per input, in input order::

    {"input": "/abs/elk.off", "ok": true, "cage": "OUT/elk.cage.obj",
     "report": "OUT/elk.report.json", "error": null, "seconds": 0.31}

A file that cannot be read or caged gets ``ok: false`` and its ``error``, and stops nothing. A
rerun skips inputs whose cage and report are both there (without rewriting them; the report is
written last, so its presence means the cage is complete) and retries the rest.

Engines: ``ray`` runs the meshes through Ray Data (``ray.data.from_items(...).map(...)``) on
``ray.init(num_cpus=N)`` locally or on the cluster at ``--address``; ``local`` uses a thread
pool in this process (the GIL is released while a cage is made). One line per finished mesh
goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import cagegen

__all__ = ["MESH_EXTENSIONS", "discover", "main", "process_one", "run"]

#: File extensions (lower case) read as meshes in folder mode.
MESH_EXTENSIONS = (".obj", ".ply", ".off", ".stl")

#: Keyword arguments of :func:`cagegen.cage` a batch passes on.
CAGE_OPTIONS = (
    "resolution",
    "sparse_factor",
    "homeomorphic",
    "target_vertices",
    "target_faces",
    "margin",
    "smooth_iterations",
    "frame",
    "max_resolution",
    "quads",
)

RESULTS = "results.jsonl"


def discover(inp: str | os.PathLike[str]) -> list[Path]:
    """The inputs of a batch: a folder's mesh files (sorted), a manifest's listed paths (in
    order), or a single mesh file. Raises ``FileNotFoundError`` when ``inp`` does not exist."""
    p = Path(inp)
    if p.is_dir():
        return sorted(
            (c for c in p.iterdir() if c.is_file() and c.suffix.lower() in MESH_EXTENSIONS),
            key=lambda c: c.name,
        )
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such folder or manifest")
    if p.suffix.lower() in MESH_EXTENSIONS:
        return [p]
    out = []
    for line in p.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            q = Path(line).expanduser()
            out.append(q if q.is_absolute() else p.parent / q)
    return out


def _names(inputs: list[Path]) -> list[str]:
    """Output names: the file stem, or the whole file name when two inputs share a stem, and a
    counter when even that repeats (inputs from several folders)."""
    stems: dict[str, int] = {}
    for q in inputs:
        stems[q.stem] = stems.get(q.stem, 0) + 1
    seen: dict[str, int] = {}
    names = []
    for q in inputs:
        base = q.stem if stems[q.stem] == 1 else q.name
        seen[base] = seen.get(base, 0) + 1
        names.append(base if seen[base] == 1 else f"{base}-{seen[base]}")
    return names


def _write_json_atomic(path: Path, value: Any, *, lines: bool = False) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{time.monotonic_ns()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            if lines:
                for row in value:
                    fh.write(json.dumps(row) + "\n")
            else:
                json.dump(value, fh, indent=2)
                fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def process_one(item: dict[str, Any]) -> dict[str, Any]:
    """Cages one mesh: ``item`` holds ``input``, ``cage`` and ``report`` (output paths) and
    ``options``. Returns its results row; never raises for a bad mesh or file."""
    start = time.perf_counter()
    inp, cage_path, report_path = Path(item["input"]), Path(item["cage"]), Path(item["report"])
    row: dict[str, Any] = {
        "input": item["input"],
        "ok": False,
        "cage": None,
        "report": None,
        "error": None,
        "seconds": 0.0,
    }
    try:
        for out in (cage_path, report_path):
            if _same_file(out, inp):
                raise cagegen.MeshFileError(f"{out}: the output would overwrite the input")
        v, f = cagegen.read_mesh(inp)
        c = cagegen.cage(v, f, **item["options"])
        cagegen.write_mesh(cage_path, c.vertices, c.quads if c.quads is not None else c.faces)
        report = dict(c.report, input_file=str(inp), output_file=str(cage_path))
        _write_json_atomic(report_path, report)  # last: its presence marks the mesh done
        row.update(ok=True, cage=str(cage_path), report=str(report_path))
    except Exception as e:  # noqa: BLE001 - every failure becomes this input's row
        kind = type(e).__name__
        msg = str(e)
        row["error"] = f"{kind}: {msg}" if str(inp) in msg else f"{kind}: {inp}: {msg}"
    row["seconds"] = round(time.perf_counter() - start, 4)
    return row


def _previous_rows(out: Path) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    try:
        with open(out / RESULTS, encoding="utf-8") as fh:
            for line in fh:
                try:
                    r = json.loads(line)
                    rows[r["input"]] = r
                except (ValueError, KeyError, TypeError):
                    continue
    except FileNotFoundError:
        pass
    return rows


def _progress(i: int, n: int, row: dict[str, Any], quiet: bool) -> None:
    if quiet:
        return
    name = Path(row["input"]).name
    status = "ok" if row["ok"] else f"FAILED: {row['error']}"
    print(f"[{i}/{n}] {name}: {status} ({row['seconds']:.2f} s)", file=sys.stderr, flush=True)


Todo = list[tuple[int, dict[str, Any]]]


def _run_local(todo: Todo, jobs: int | None) -> Iterator[tuple[int, dict[str, Any]]]:
    workers = jobs or os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(process_one, it): k for k, it in todo}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _ray_row(item: dict[str, Any]) -> dict[str, Any]:
    # One JSON string column: rows with and without errors then share one Arrow schema.
    return {"k": item["k"], "row": json.dumps(process_one(json.loads(item["item"])))}


def _run_ray(
    todo: Todo,
    address: str | None,
    num_cpus: int | None,
    cpus_per_mesh: int,
) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise SystemExit(
            'cagegen.batch: --engine ray needs Ray: pip install "cagegen[ray]" '
            "(or use --engine local)"
        ) from None
    if not ray.is_initialized():
        env = {"env_vars": {"RAYON_NUM_THREADS": str(cpus_per_mesh)}}
        if address:
            ray.init(address=address, runtime_env=env)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, runtime_env=env)
    ctx = ray.data.DataContext.get_current()
    ctx.enable_progress_bars = False  # one line per mesh instead
    ds = ray.data.from_items(
        [{"k": k, "item": json.dumps(it)} for k, it in todo], override_num_blocks=len(todo)
    ).map(_ray_row, num_cpus=cpus_per_mesh)
    for r in ds.iter_rows():
        yield int(r["k"]), json.loads(r["row"])


def run(
    inp: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    engine: str = "local",
    jobs: int | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_mesh: int = 1,
    quiet: bool = False,
    **options: Any,
) -> list[dict[str, Any]]:
    """Runs a batch (see the module documentation) and returns the rows of results.jsonl.

    Args:
        inp: folder, manifest or mesh file.
        out: output folder (created if missing).
        engine: ``"ray"`` (Ray Data) or ``"local"`` (thread pool).
        jobs: threads of the local engine (default: the CPU count).
        address: Ray cluster address (default: a local Ray with ``num_cpus``); an already
            initialized Ray is used as it is.
        num_cpus: CPUs of the local Ray.
        cpus_per_mesh: Ray CPUs reserved per mesh (and the Rust threads each uses).
        quiet: no progress lines.
        options: :func:`cagegen.cage` keywords.
    """
    unknown = sorted(set(options) - set(CAGE_OPTIONS))
    if unknown:
        raise TypeError(f"unknown cage option(s): {', '.join(unknown)}")
    if engine not in ("local", "ray"):
        raise ValueError(f'engine must be "local" or "ray", got {engine!r}')
    inputs = discover(inp)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    previous = _previous_rows(out)
    rows: dict[int, dict[str, Any]] = {}
    todo: list[tuple[int, dict[str, Any]]] = []
    for k, (q, name) in enumerate(zip(inputs, _names(inputs))):
        key = os.path.abspath(q)
        cage_path, report_path = out / f"{name}.cage.obj", out / f"{name}.report.json"
        if cage_path.is_file() and report_path.is_file():
            prev = previous.get(key)
            rows[k] = (
                prev
                if prev and prev.get("ok")
                else {
                    "input": key,
                    "ok": True,
                    "cage": str(cage_path),
                    "report": str(report_path),
                    "error": None,
                    "seconds": 0.0,
                }
            )
            continue
        todo.append(
            (
                k,
                {
                    "input": key,
                    "cage": str(cage_path),
                    "report": str(report_path),
                    "options": options,
                },
            )
        )
    n = len(inputs)
    if not quiet:
        print(
            f"cagegen.batch: {n} inputs, {n - len(todo)} done already, "
            f"{len(todo)} to do ({engine})",
            file=sys.stderr,
            flush=True,
        )
    results: Iterable[tuple[int, dict[str, Any]]] = []
    if todo:
        results = (
            _run_ray(todo, address, num_cpus, cpus_per_mesh)
            if engine == "ray"
            else _run_local(todo, jobs)
        )
    done = n - len(todo)
    for k, row in results:
        done += 1
        rows[k] = row
        _progress(done, n, row, quiet)
    ordered = [rows[k] for k in range(n)]
    _write_json_atomic(out / RESULTS, ordered, lines=True)
    return ordered


def main(argv: list[str] | None = None) -> int:
    """The command line; exit 0 when every input got a cage, 1 when some failed, 2 on usage
    errors."""
    ap = argparse.ArgumentParser(
        prog="python -m cagegen.batch",
        description="Cages for every mesh in a folder or manifest.",
    )
    ap.add_argument("input", help="folder of meshes, manifest file (one path a line) or mesh")
    ap.add_argument("output", help="output folder")
    ap.add_argument("--engine", choices=("ray", "local"), default="local")
    ap.add_argument("--jobs", type=int, help="threads of the local engine (default: CPUs)")
    ap.add_argument("--address", help="Ray cluster address (default: a local Ray)")
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local Ray")
    ap.add_argument("--cpus-per-mesh", type=int, default=1, help="Ray CPUs per mesh (1)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    g = ap.add_argument_group("cage options (as cagegen.cage)")
    g.add_argument("-r", "--resolution", type=int)
    g.add_argument("--sparse-factor", type=float)
    g.add_argument("--homeomorphic", action=argparse.BooleanOptionalAction, default=None)
    g.add_argument("--target-vertices", type=int)
    g.add_argument("--target-faces", type=int)
    g.add_argument("--margin", type=float)
    g.add_argument("--smooth-iterations", type=int)
    g.add_argument("--frame", choices=("pca", "axis"))
    g.add_argument("--max-resolution", type=int)
    g.add_argument("--quads", action="store_true", default=None)
    a = ap.parse_args(argv)
    options = {k: getattr(a, k) for k in CAGE_OPTIONS if getattr(a, k) is not None}
    try:
        rows = run(
            a.input,
            a.output,
            engine=a.engine,
            jobs=a.jobs,
            address=a.address,
            num_cpus=a.num_cpus,
            cpus_per_mesh=a.cpus_per_mesh,
            quiet=a.quiet,
            **options,
        )
    except (OSError, ValueError) as e:
        print(f"cagegen.batch: error: {e}", file=sys.stderr)
        return 2
    failed = sum(not r["ok"] for r in rows)
    if not a.quiet:
        print(
            f"cagegen.batch: {len(rows) - failed} ok, {failed} failed; "
            f"{Path(a.output) / RESULTS}",
            file=sys.stderr,
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
