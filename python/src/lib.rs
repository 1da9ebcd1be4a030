//! `cagegen._core`: the pyo3 glue between Python and the adapter in [`core`].
//!
//! The Python package (`python/cagegen/__init__.py`) converts and validates array-likes and
//! options, then calls these functions with C-contiguous `float64` (n, 3) vertices and `uint32`
//! (m, 3) (or (m, 4)) faces. Each function copies its inputs out of numpy, releases the GIL for
//! the whole computation ([`Python::detach`]) and catches any panic there, which becomes
//! `InternalError`, never pyo3's `PanicException`.

mod core;

use crate::core::{Failure, Kind, Mesh};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

create_exception!(
    cagegen,
    CageError,
    PyValueError,
    "Base class of every error cagegen raises (a ValueError)."
);
create_exception!(
    cagegen,
    MeshError,
    CageError,
    "The mesh, cage or points given cannot be used (wrong shape, NaN, index out of range, no faces...)."
);
create_exception!(
    cagegen,
    MeshFileError,
    MeshError,
    "A mesh file cannot be read or written; the message names the file."
);
create_exception!(
    cagegen,
    OptionError,
    CageError,
    "An option is out of range; its `option` attribute is the keyword."
);
create_exception!(
    cagegen,
    CancelledError,
    CageError,
    "The progress callback returned False, so the run stopped."
);
create_exception!(
    cagegen,
    InternalError,
    CageError,
    "A bug in cagegen (including a Rust panic); please report it with the input."
);

/// The one place a [`Failure`] becomes a Python exception.
fn to_pyerr(py: Python<'_>, f: Failure) -> PyErr {
    match f.kind {
        Kind::Mesh => MeshError::new_err(f.message),
        Kind::File => MeshFileError::new_err(f.message),
        Kind::Internal => InternalError::new_err(f.message),
        Kind::Cancelled => CancelledError::new_err(f.message),
        Kind::BadOption(keyword) => {
            let err = OptionError::new_err(format!("{keyword}: {}", f.message));
            // Best effort: an exception instance always takes attributes.
            let _ = err.value(py).setattr("option", keyword);
            err
        }
    }
}

/// Runs `f` without the GIL, a panic turned into an internal error.
fn run<T: Send>(py: Python<'_>, f: impl FnOnce() -> core::Result<T> + Send) -> PyResult<T> {
    let out = py.detach(|| {
        catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(Failure {
                kind: Kind::Internal,
                message: format!(
                    "internal error (a Rust panic, please report it with the input): {what}"
                ),
            })
        })
    });
    out.map_err(|f| to_pyerr(py, f))
}

fn points(a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    let s = a
        .as_slice()
        .map_err(|e| MeshError::new_err(e.to_string()))?;
    if a.shape()[1] != 3 {
        return Err(MeshError::new_err("points must have shape (n, 3)"));
    }
    Ok(s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn faces<const N: usize>(a: &PyReadonlyArray2<'_, u32>) -> PyResult<Vec<[u32; N]>> {
    let s = a
        .as_slice()
        .map_err(|e| MeshError::new_err(e.to_string()))?;
    if a.shape()[1] != N {
        return Err(MeshError::new_err(format!(
            "faces must have shape (m, {N})"
        )));
    }
    Ok(s.chunks_exact(N)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect())
}

/// Triangles or quads, whichever the face array's columns say (4: quads).
type TrisOrQuads = (Option<Vec<[u32; 3]>>, Option<Vec<[u32; 4]>>);

fn tris_or_quads(f: &PyReadonlyArray2<'_, u32>) -> PyResult<TrisOrQuads> {
    Ok(if f.shape()[1] == 4 {
        (None, Some(faces::<4>(f)?))
    } else {
        (Some(faces::<3>(f)?), None)
    })
}

fn mesh(v: &PyReadonlyArray2<'_, f64>, f: &PyReadonlyArray2<'_, u32>) -> PyResult<Mesh> {
    Ok((points(v)?, faces::<3>(f)?))
}

fn f64_array<'py>(py: Python<'py>, rows: Vec<[f64; 3]>) -> Bound<'py, PyArray2<f64>> {
    let n = rows.len();
    Array2::from_shape_vec((n, 3), rows.into_flattened())
        .expect("n x 3 values")
        .into_pyarray(py)
}

fn flat_array<'py>(
    py: Python<'py>,
    flat: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Ok(Array2::from_shape_vec((rows, cols), flat)
        .map_err(|e| InternalError::new_err(format!("weights of the wrong size: {e}")))?
        .into_pyarray(py))
}

fn index_array<'py, const N: usize>(
    py: Python<'py>,
    rows: &[[u32; N]],
) -> Bound<'py, PyArray2<i64>> {
    let flat: Vec<i64> = rows.iter().flatten().map(|&i| i64::from(i)).collect();
    Array2::from_shape_vec((rows.len(), N), flat)
        .expect("m x N indices")
        .into_pyarray(py)
}

/// JSON of `CageOptions::default()`.
#[pyfunction]
fn default_options(py: Python<'_>) -> PyResult<String> {
    run(py, core::default_options)
}

type CageResult<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    Option<Bound<'py, PyArray2<i64>>>,
    String,
);

/// The cages asked for, largest first, each (vertices, faces, quads or None, report JSON).
/// `None` options keep the defaults; `more_targets` are vertex counts after `target_vertices`.
#[pyfunction]
#[pyo3(signature = (vertices, faces, resolution, sparse_factor, homeomorphic, target_vertices,
    target_faces, margin, smooth_iterations, frame, max_resolution, quads, progress=None,
    min_tunnel=None, more_targets=Vec::new(), nested=None))]
#[allow(clippy::too_many_arguments)]
fn cage<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, u32>,
    resolution: Option<usize>,
    sparse_factor: Option<f64>,
    homeomorphic: Option<bool>,
    target_vertices: Option<usize>,
    target_faces: Option<usize>,
    margin: Option<f64>,
    smooth_iterations: Option<usize>,
    frame: Option<String>,
    max_resolution: Option<usize>,
    quads: Option<bool>,
    progress: Option<Py<PyAny>>,
    min_tunnel: Option<f64>,
    more_targets: Vec<usize>,
    nested: Option<bool>,
) -> PyResult<Vec<CageResult<'py>>> {
    let m = mesh(&vertices, &faces)?;
    let args = core::CageArgs {
        resolution,
        sparse_factor,
        homeomorphic,
        target_vertices,
        target_faces,
        margin,
        smooth_iterations,
        frame,
        max_resolution,
        min_tunnel,
        quads,
        more_targets,
        nested,
    };
    // Called without the GIL: it takes the GIL back to look for a pending signal (Ctrl-C) and
    // to ask the Python callback, whose false answer (or exception) cancels the run.
    let raised: std::sync::Mutex<Option<PyErr>> = std::sync::Mutex::new(None);
    let tell = |stage: &str, fraction: Option<f64>| {
        Python::attach(|py| {
            let answer = py.check_signals().and_then(|()| match &progress {
                Some(cb) => cb.call1(py, (stage, fraction))?.is_truthy(py),
                None => Ok(true),
            });
            answer.unwrap_or_else(|e| {
                *raised.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                false
            })
        })
    };
    let c = run(py, || core::cage(m, &args, &tell));
    if let Some(e) = raised.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    Ok(c?
        .into_iter()
        .map(|c| {
            (
                f64_array(py, c.positions),
                index_array(py, &c.triangles),
                c.quads.as_deref().map(|q| index_array(py, q)),
                c.report_json,
            )
        })
        .collect())
}

/// The checker's report (JSON) for a cage around a mesh.
#[pyfunction]
fn check(
    py: Python<'_>,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: PyReadonlyArray2<'_, u32>,
    cage_vertices: PyReadonlyArray2<'_, f64>,
    cage_faces: PyReadonlyArray2<'_, u32>,
    margin: f64,
) -> PyResult<String> {
    let m = mesh(&vertices, &faces)?;
    let c = mesh(&cage_vertices, &cage_faces)?;
    run(py, move || core::check(m, c, margin))
}

/// Mean value coordinates, points x cage vertices.
#[pyfunction]
fn mean_value_coordinates<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    cage_vertices: PyReadonlyArray2<'py, f64>,
    cage_faces: PyReadonlyArray2<'py, u32>,
    allow_outside: bool,
    tolerance: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let p = points(&points_)?;
    let c = mesh(&cage_vertices, &cage_faces)?;
    let (np, nv) = (p.len(), c.0.len());
    let w = run(py, move || {
        core::mean_value_coordinates(&p, c, allow_outside, tolerance)
    })?;
    flat_array(py, w, np, nv)
}

type Pair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// Green coordinates: (phi, points x cage vertices; psi, points x cage faces).
#[pyfunction]
fn green_coordinates<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    cage_vertices: PyReadonlyArray2<'py, f64>,
    cage_faces: PyReadonlyArray2<'py, u32>,
    tolerance: Option<f64>,
) -> PyResult<Pair<'py>> {
    let p = points(&points_)?;
    let c = mesh(&cage_vertices, &cage_faces)?;
    let (np, nv, nf) = (p.len(), c.0.len(), c.1.len());
    let (phi, psi) = run(py, move || core::green_coordinates(&p, c, tolerance))?;
    Ok((flat_array(py, phi, np, nv)?, flat_array(py, psi, np, nf)?))
}

/// Stretch-scaled unit normals of the deformed cage's faces, cage faces x 3.
#[pyfunction]
fn green_scaled_normals<'py>(
    py: Python<'py>,
    cage_vertices: PyReadonlyArray2<'py, f64>,
    cage_faces: PyReadonlyArray2<'py, u32>,
    deformed_vertices: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rest = mesh(&cage_vertices, &cage_faces)?;
    let deformed = (points(&deformed_vertices)?, rest.1.clone());
    let n = run(py, move || core::green_scaled_normals(rest, deformed))?;
    Ok(f64_array(py, n))
}

type FitResult<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    String,
    Option<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>)>,
);

/// Fits a subdivision surface: (control vertices, control faces, surface vertices, surface
/// faces, report JSON, the cage it built or None). Cage faces with 4 columns make it Catmull-Clark; without a cage, cages
/// of `cage_sizes` vertices are built in turn until a fit's max-norm error is at most `goal`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn fit<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces_: PyReadonlyArray2<'py, u32>,
    cage_vertices: Option<PyReadonlyArray2<'py, f64>>,
    cage_faces: Option<PyReadonlyArray2<'py, u32>>,
    levels: usize,
    iterations: usize,
    smoothness: f64,
    minimax: f64,
    cage_sizes: Vec<usize>,
    goal: f64,
) -> PyResult<FitResult<'py>> {
    let m = mesh(&vertices, &faces_)?;
    let weights = [smoothness, minimax];
    let r = match (cage_vertices, cage_faces) {
        (Some(cage_vertices), Some(cage_faces)) => {
            let cv = points(&cage_vertices)?;
            let (tris, quads) = tris_or_quads(&cage_faces)?;
            run(py, move || {
                core::fit(m, cv, tris, quads, levels, iterations, weights)
            })?
        }
        (None, None) => run(py, move || {
            core::fit_own_cage(m, cage_sizes, goal, levels, iterations, weights)
        })?,
        _ => {
            return Err(MeshError::new_err(
                "cage_vertices and cage_faces: give both or neither",
            ))
        }
    };
    let k = r.control_faces.first().map_or(3, Vec::len);
    let flat: Vec<i64> = r
        .control_faces
        .iter()
        .flatten()
        .map(|&i| i.into())
        .collect();
    let control_faces = Array2::from_shape_vec((r.control_faces.len(), k), flat)
        .map_err(|e| InternalError::new_err(e.to_string()))?
        .into_pyarray(py);
    Ok((
        f64_array(py, r.control_positions),
        control_faces,
        f64_array(py, r.surface_positions),
        index_array(py, &r.surface_triangles),
        r.report_json,
        r.cage.map(|(p, t)| (f64_array(py, p), index_array(py, &t))),
    ))
}

/// A PNG picture of the mesh (and cage) as bytes.
#[pyfunction]
#[pyo3(signature = (vertices, faces_, cage_vertices, cage_faces, width, height, view, smooth))]
#[allow(clippy::too_many_arguments)]
fn render<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces_: PyReadonlyArray2<'py, u32>,
    cage_vertices: Option<PyReadonlyArray2<'py, f64>>,
    cage_faces: Option<PyReadonlyArray2<'py, u32>>,
    width: u32,
    height: u32,
    view: String,
    smooth: bool,
) -> PyResult<Bound<'py, PyBytes>> {
    let m = mesh(&vertices, &faces_)?;
    let c = match (cage_vertices, cage_faces) {
        (Some(v), Some(f)) => Some(mesh(&v, &f)?),
        _ => None,
    };
    let bytes = run(py, move || core::render(m, c, width, height, &view, smooth))?;
    Ok(PyBytes::new(py, &bytes))
}

type MeshArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>);

/// Reads a mesh file: (vertices, faces).
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<MeshArrays<'py>> {
    let (v, f) = run(py, move || core::read_mesh(&path))?;
    Ok((f64_array(py, v), index_array(py, &f)))
}

/// Writes a mesh file (format by extension), through a temporary file and a rename.
#[pyfunction]
fn write_mesh(
    py: Python<'_>,
    path: PathBuf,
    vertices: PyReadonlyArray2<'_, f64>,
    faces_: PyReadonlyArray2<'_, u32>,
) -> PyResult<()> {
    let v = points(&vertices)?;
    let (tris, quads) = tris_or_quads(&faces_)?;
    run(py, move || {
        core::write_mesh(&path, &v, tris.as_deref(), quads.as_deref())
    })
}

/// Raises a Rust panic inside the guarded section (tests use it to show that it arrives as
/// `InternalError`).
#[pyfunction]
fn _panic(py: Python<'_>) -> PyResult<()> {
    run(py, || -> core::Result<()> {
        panic!("deliberate test panic")
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CageError", py.get_type::<CageError>())?;
    m.add("MeshError", py.get_type::<MeshError>())?;
    m.add("MeshFileError", py.get_type::<MeshFileError>())?;
    m.add("OptionError", py.get_type::<OptionError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add("CancelledError", py.get_type::<CancelledError>())?;
    m.add_function(wrap_pyfunction!(default_options, m)?)?;
    m.add_function(wrap_pyfunction!(cage, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(mean_value_coordinates, m)?)?;
    m.add_function(wrap_pyfunction!(green_coordinates, m)?)?;
    m.add_function(wrap_pyfunction!(green_scaled_normals, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(write_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    Ok(())
}
