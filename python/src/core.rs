//! The adapter: every call into the `cagegen` crate made by the Python bindings is in this file,
//! in plain Rust (no pyo3), so a change of the crate's API is absorbed here alone.
//!
//! In: meshes as `Vec<[f64; 3]>` positions and `Vec<[u32; 3]>` triangles (the glue has checked
//! shapes, finiteness and index ranges already), options as plain values with `None` meaning
//! "the crate's default". Out: plain vectors, reports as JSON strings (serde, never field by
//! field), and errors as a [`Failure`] of one of four [`Kind`]s.

use cagegen::coords::{self, CoordsError, CoordsOptions};
use cagegen::io::{self, Faces, IoError};
use cagegen::render::{self, RenderError, RenderOptions, View};
use cagegen::subdiv::{self, ControlMesh, FitOptions, SubdivError};
use cagegen::{CageOptions, CheckOptions, FrameKind, Progress, TriMesh};
use std::ops::ControlFlow;
use std::path::Path;

/// What kind of error a [`Failure`] is; the glue maps each to one Python exception class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The mesh (or cage, or points) given cannot be used.
    Mesh,
    /// A mesh file cannot be read or written.
    File,
    /// An option is out of range; carries the Python keyword.
    BadOption(&'static str),
    /// A bug (including a caught panic).
    Internal,
    /// The progress callback (or a signal such as Ctrl-C) stopped the run.
    Cancelled,
}

/// An error for Python: its kind and a message that names what is wrong.
#[derive(Clone, Debug)]
pub struct Failure {
    /// The kind.
    pub kind: Kind,
    /// The message.
    pub message: String,
}

impl Failure {
    fn new(kind: Kind, message: impl Into<String>) -> Self {
        Failure {
            kind,
            message: message.into(),
        }
    }
}

/// Result of the adapter's functions.
pub type Result<T> = std::result::Result<T, Failure>;

/// Triangle mesh as two flat arrays.
pub type Mesh = (Vec<[f64; 3]>, Vec<[u32; 3]>);

fn tri(m: Mesh) -> TriMesh {
    TriMesh::new(m.0, m.1)
}

/// Maps the pipeline's error to a [`Failure`]: the one place that knows `cagegen::Error`.
pub fn pipeline_failure(e: cagegen::Error) -> Failure {
    use cagegen::Error as E;
    let message = e.to_string();
    let kind = match &e {
        E::BadOption { option, .. } => Kind::BadOption(option_keyword(option)),
        E::TooFine { .. } => Kind::BadOption("resolution"),
        E::Simplify { .. } => Kind::BadOption("target_vertices"),
        E::Cancelled => Kind::Cancelled,
        e if e.is_bad_mesh() => Kind::Mesh,
        _ => Kind::Internal,
    };
    Failure::new(kind, message)
}

/// The Python keyword of a `CageOptions` field named by `Error::BadOption`.
fn option_keyword(option: &str) -> &'static str {
    match option {
        "margin" => "margin",
        "resolution" => "resolution",
        "sparse_factor" => "sparse_factor",
        "max_resolution" => "max_resolution",
        "min_tunnel" => "min_tunnel",
        "quads" => "quads",
        "target_faces" => "target_faces",
        "target_vertices" | "targets" => "target_vertices",
        "smooth_step" => "smooth_iterations",
        _ => "options",
    }
}

fn coords_failure(what: &str, e: CoordsError) -> Failure {
    let kind = match e {
        CoordsError::Bug { .. } => Kind::Internal,
        CoordsError::BadOption { .. } => Kind::BadOption("on_cage_tolerance"),
        _ => Kind::Mesh,
    };
    Failure::new(kind, format!("{what}: {e}"))
}

fn subdiv_failure(e: SubdivError) -> Failure {
    let (kind, what) = match e {
        SubdivError::Bug { .. } => (Kind::Internal, "fit"),
        SubdivError::BadOption { option } => (Kind::BadOption(fit_keyword(option)), "fit"),
        SubdivError::EmptyMesh
        | SubdivError::MeshVertexOutOfRange { .. }
        | SubdivError::NonFiniteMesh { .. }
        | SubdivError::FlatMesh => (Kind::Mesh, "mesh"),
        SubdivError::TooLarge { .. } => (Kind::BadOption("levels"), "fit"),
        SubdivError::Singular { .. } => (Kind::BadOption("smoothness"), "fit"),
        _ => (Kind::Mesh, "cage"),
    };
    Failure::new(kind, format!("{what}: {e}"))
}

fn fit_keyword(name: &str) -> &'static str {
    ["levels", "iterations", "smoothness", "tolerance", "minimax"]
        .into_iter()
        .find(|k| name.contains(k))
        .unwrap_or("options")
}

fn io_failure(e: IoError) -> Failure {
    Failure::new(Kind::File, e.to_string())
}

fn render_failure(e: RenderError) -> Failure {
    let kind = match e {
        RenderError::BadSize { .. } => Kind::BadOption("size"),
        RenderError::BadViewCount { .. } => Kind::BadOption("views"),
        _ => Kind::Mesh,
    };
    Failure::new(kind, format!("render: {e}"))
}

/// The crate's default cage options, as JSON (`CageOptions::default()` serialized).
pub fn default_options() -> Result<String> {
    serde_json::to_string(&CageOptions::default())
        .map_err(|e| Failure::new(Kind::Internal, e.to_string()))
}

/// Cage options as given from Python; `None` keeps `CageOptions::default()`'s value.
#[derive(Clone, Debug, Default)]
pub struct CageArgs {
    pub resolution: Option<usize>,
    pub sparse_factor: Option<f64>,
    pub homeomorphic: Option<bool>,
    pub target_vertices: Option<usize>,
    pub target_faces: Option<usize>,
    pub margin: Option<f64>,
    pub smooth_iterations: Option<usize>,
    pub frame: Option<String>,
    pub max_resolution: Option<usize>,
    pub min_tunnel: Option<f64>,
    pub quads: Option<bool>,
    /// More targets after `target_vertices` (a sequence), and whether they nest.
    pub more_targets: Vec<usize>,
    pub nested: Option<bool>,
}

fn cage_options(a: &CageArgs) -> Result<CageOptions> {
    if a.target_vertices.is_some() && a.target_faces.is_some() {
        return Err(Failure::new(
            Kind::BadOption("target_vertices"),
            "give target_vertices or target_faces, not both",
        ));
    }
    let mut o = CageOptions::default();
    if let Some(n) = a.resolution {
        o = o.with_resolution(n);
    }
    if let Some(f) = a.sparse_factor {
        o = o.with_sparse_factor(f);
    }
    if let Some(h) = a.homeomorphic {
        o = o.with_homeomorphic(h);
    }
    if let Some(n) = a.target_vertices {
        o = o.with_target_vertices(n);
    }
    for &n in &a.more_targets {
        o = o.with_target_vertices(n);
    }
    if let Some(on) = a.nested {
        o = o.with_nested(on);
    }
    if let Some(n) = a.target_faces {
        o = o.with_target_faces(n);
    }
    if let Some(m) = a.margin {
        o = o.with_margin(m);
    }
    if let Some(n) = a.smooth_iterations {
        o = o.with_smooth_iterations(n);
    }
    if let Some(f) = &a.frame {
        o = o.with_frame(match f.as_str() {
            "pca" => FrameKind::Pca,
            "axis" => FrameKind::Axis,
            other => {
                return Err(Failure::new(
                    Kind::BadOption("frame"),
                    format!("frame {other:?} must be \"pca\" or \"axis\""),
                ))
            }
        });
    }
    if let Some(f) = a.min_tunnel {
        o = o.with_min_tunnel(f);
    }
    if let Some(n) = a.max_resolution {
        o = o.with_max_resolution(n);
    }
    if let Some(q) = a.quads {
        o = o.with_quads(q);
    }
    Ok(o)
}

/// A cage made by [`cage`].
pub struct CageOut {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub quads: Option<Vec<[u32; 4]>>,
    /// The run report as the CLI writes it (without the file names), `valid` included.
    pub report_json: String,
}

/// Told a stage's name and, within the simplification, the fraction done; false cancels.
pub type ProgressFn<'a> = dyn Fn(&str, Option<f64>) -> bool + Sync + 'a;

/// `cagegen::cages` with at most one target: the cage, `progress` told along the way.
pub fn cage(mesh: Mesh, args: &CageArgs, progress: &ProgressFn) -> Result<Vec<CageOut>> {
    let opts = cage_options(args)?;
    let tell = |p: &Progress| {
        if progress(p.stage.name(), p.fraction) {
            ControlFlow::Continue(())
        } else {
            ControlFlow::Break(())
        }
    };
    let all = cagegen::cages(&tri(mesh), &opts, &tell).map_err(|e| {
        // A target that cannot be reached is the target the caller gave.
        let stuck = matches!(e, cagegen::Error::Simplify { .. });
        let mut f = pipeline_failure(e);
        if stuck && args.target_faces.is_some() {
            f.kind = Kind::BadOption("target_faces");
        }
        f
    })?;
    all.into_iter().map(cage_out).collect()
}

/// A cage of the pipeline as the Python side takes it: the report with `valid` on top.
fn cage_out(c: cagegen::Cage) -> Result<CageOut> {
    let mut report =
        serde_json::to_value(&c.report).map_err(|e| Failure::new(Kind::Internal, e.to_string()))?;
    let valid = report
        .get("check")
        .and_then(|c| c.get("valid"))
        .cloned()
        .unwrap_or(serde_json::Value::Bool(false));
    if let Some(o) = report.as_object_mut() {
        o.insert("valid".into(), valid);
    }
    Ok(CageOut {
        positions: c.mesh.positions,
        triangles: c.mesh.triangles,
        quads: c.quads,
        report_json: report.to_string(),
    })
}

/// `cagegen::check`, its report as JSON. `margin` is absolute (0: only no contact).
pub fn check(mesh: Mesh, cage: Mesh, margin: f64) -> Result<String> {
    let r = cagegen::check(
        &tri(mesh),
        &tri(cage),
        &CheckOptions::default().with_margin(margin),
    );
    serde_json::to_string(&r).map_err(|e| Failure::new(Kind::Internal, e.to_string()))
}

fn coords_options(allow_outside: bool, tolerance: Option<f64>) -> CoordsOptions {
    let mut o = CoordsOptions::default().with_allow_outside(allow_outside);
    if let Some(t) = tolerance {
        o = o.with_on_cage_tolerance(t);
    }
    o
}

/// Mean value coordinates: a row-major points x cage-vertices matrix.
pub fn mean_value_coordinates(
    points: &[[f64; 3]],
    cage: Mesh,
    allow_outside: bool,
    tolerance: Option<f64>,
) -> Result<Vec<f64>> {
    let w = coords::mean_value_weights(
        &tri(cage),
        points,
        &coords_options(allow_outside, tolerance),
    )
    .map_err(|e| coords_failure("mean value coordinates", e))?;
    Ok(w.weights().to_vec())
}

/// Green coordinates: `phi` (points x cage vertices) and `psi` (points x cage faces), row-major.
pub fn green_coordinates(
    points: &[[f64; 3]],
    cage: Mesh,
    tolerance: Option<f64>,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let w = coords::green_weights(&tri(cage), points, &coords_options(false, tolerance))
        .map_err(|e| coords_failure("Green coordinates", e))?;
    Ok((w.phi().to_vec(), w.psi().to_vec()))
}

/// The scaled normals `s_j n'_j` Green coordinates' `psi` multiplies in a deformation: the
/// deformed faces' unit outward normals times their stretch factors against the rest cage.
pub fn green_scaled_normals(rest: Mesh, deformed: Mesh) -> Result<Vec<[f64; 3]>> {
    let deformed = tri(deformed);
    let stretch = coords::green_stretch_factors(&tri(rest), &deformed)
        .map_err(|e| coords_failure("deformed cage", e))?;
    let mut out = Vec::with_capacity(stretch.len());
    for (face, (t, s)) in deformed.triangles.iter().zip(stretch).enumerate() {
        let [a, b, c] = t.map(|i| deformed.positions[i as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if !(len.is_finite() && len > 0.0) {
            return Err(coords_failure(
                "deformed cage",
                CoordsError::DegenerateDeformedFace { face },
            ));
        }
        out.push(n.map(|x| s * x / len));
    }
    Ok(out)
}

/// A fitted subdivision surface.
pub struct FitOut {
    pub control_positions: Vec<[f64; 3]>,
    /// Control faces, 3 (Loop) or 4 (Catmull-Clark) indices each.
    pub control_faces: Vec<Vec<u32>>,
    pub surface_positions: Vec<[f64; 3]>,
    pub surface_triangles: Vec<[u32; 3]>,
    pub report_json: String,
    /// The cage built for the fit, when it built one.
    pub cage: Option<Mesh>,
}

/// The options of a fit (`levels`, `iterations`, `[smoothness, minimax]`).
fn fit_options(levels: usize, iterations: usize, [smoothness, minimax]: [f64; 2]) -> FitOptions {
    FitOptions::default()
        .with_levels(levels)
        .with_iterations(iterations)
        .with_smoothness(smoothness)
        .with_minimax(minimax)
}

/// `subdiv::fit` with the cage as control mesh: `quads` given makes it a Catmull-Clark fit.
pub fn fit(
    mesh: Mesh,
    cage_positions: Vec<[f64; 3]>,
    triangles: Option<Vec<[u32; 3]>>,
    quads: Option<Vec<[u32; 4]>>,
    levels: usize,
    iterations: usize,
    weights: [f64; 2],
) -> Result<FitOut> {
    let control = match (triangles, quads) {
        (_, Some(quads)) => ControlMesh::Quads {
            positions: cage_positions,
            quads,
        },
        (Some(triangles), None) => ControlMesh::Triangles {
            positions: cage_positions,
            triangles,
        },
        (None, None) => return Err(Failure::new(Kind::Mesh, "cage: no faces given")),
    };
    let opts = fit_options(levels, iterations, weights);
    let r = subdiv::fit(&tri(mesh), &control, &opts).map_err(subdiv_failure)?;
    fit_out(r, &opts, serde_json::json!({}), None)
}

/// `subdiv::fit_own_cage`: cages of the mesh's genus at each of `sizes` in turn, until a fit's
/// max-norm error is at most `goal`; the best fit, with the tries in its report.
pub fn fit_own_cage(
    mesh: Mesh,
    sizes: Vec<usize>,
    goal: f64,
    levels: usize,
    iterations: usize,
    weights: [f64; 2],
) -> Result<FitOut> {
    use cagegen::subdiv::{OwnCageError, OwnCageOptions};
    let opts = fit_options(levels, iterations, weights);
    let own = OwnCageOptions::default()
        .with_vertices(&sizes)
        .with_goal(goal);
    let failure = |e: OwnCageError| match e {
        OwnCageError::Cage { vertices, error } => {
            let mut f = pipeline_failure(error);
            f.message = format!("the cage of {vertices} vertices: {}", f.message);
            f
        }
        OwnCageError::Fit { error, .. } => subdiv_failure(error),
        OwnCageError::Option { option, message } => {
            let keyword = if option == "goal" {
                "goal"
            } else {
                "cage_sizes"
            };
            Failure::new(Kind::BadOption(keyword), format!("{keyword}: {message}"))
        }
        e => Failure::new(Kind::Internal, e.to_string()),
    };
    let r = subdiv::fit_own_cage(&tri(mesh), &CageOptions::default(), &own, &opts, |_, _| {})
        .map_err(failure)?;
    let extra = serde_json::json!({
        "cage_vertices": r.cage.mesh.positions.len(),
        "cage_tries": r.tries,
        "cage_tries_stopped": r.stopped.map(|e| e.to_string()),
        "goal": goal,
    });
    let cage = (r.cage.mesh.positions, r.cage.mesh.triangles);
    fit_out(r.fit, &opts, extra, Some(cage))
}

/// A fit as the Python side takes it, its report with `extra`'s entries too, and the cage it
/// built, if any.
fn fit_out(
    r: subdiv::FitResult,
    opts: &FitOptions,
    extra: serde_json::Value,
    cage: Option<Mesh>,
) -> Result<FitOut> {
    let scheme = r.control.scheme().name();
    let mut report = serde_json::json!({
        "scheme": scheme,
        "levels": opts.levels,
        "iterations_per_level": opts.iterations,
        "smoothness": opts.smoothness,
        "minimax": opts.minimax,
        "normalization": "mesh bounding box centred, longest side 2 ([-1, 1]^3)",
        "scale": r.scale,
        "max_error": r.max_error,
        "rms_error": r.rms_error,
        "surface_to_mesh_max": r.surface_to_mesh_max,
        "mesh_to_surface_max": r.mesh_to_surface_max,
        "iterations": r.iterations,
        "seconds": r.seconds,
    });
    if let (Some(o), serde_json::Value::Object(e)) = (report.as_object_mut(), extra) {
        o.extend(e);
    }
    let control_faces = match &r.control {
        ControlMesh::Triangles { triangles, .. } => triangles.iter().map(|t| t.to_vec()).collect(),
        ControlMesh::Quads { quads, .. } => quads.iter().map(|q| q.to_vec()).collect(),
    };
    Ok(FitOut {
        control_positions: r.control.positions().to_vec(),
        control_faces,
        surface_positions: r.surface.positions,
        surface_triangles: r.surface.triangles,
        report_json: report.to_string(),
        cage,
    })
}

/// `render::render`, encoded as PNG bytes. `view` is one of front, side, top, iso, or "all"
/// for the 2x2 layout.
pub fn render(
    mesh: Mesh,
    cage: Option<Mesh>,
    width: u32,
    height: u32,
    view: &str,
    smooth: bool,
) -> Result<Vec<u8>> {
    let mut opts = RenderOptions::default()
        .with_size(width, height)
        .with_smooth(smooth);
    opts = match view {
        "front" => opts.with_view(View::Front),
        "side" => opts.with_view(View::Side),
        "top" => opts.with_view(View::Top),
        "iso" => opts.with_view(View::Iso),
        "all" => opts.with_all_views(),
        other => {
            return Err(Failure::new(
                Kind::BadOption("view"),
                format!("view {other:?} must be one of front, side, top, iso, all"),
            ))
        }
    };
    let cage = cage.map(tri);
    let img = render::render(&tri(mesh), cage.as_ref(), &opts).map_err(render_failure)?;
    let mut bytes = Vec::new();
    let png_err = |e: png::EncodingError| Failure::new(Kind::Internal, format!("PNG: {e}"));
    let mut enc = png::Encoder::new(&mut bytes, img.width, img.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(&img.data).map_err(png_err)?;
    w.finish().map_err(png_err)?;
    Ok(bytes)
}

/// `io::read_mesh`.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let m = io::read_mesh(path).map_err(io_failure)?;
    Ok((m.positions, m.triangles))
}

/// `io::write_mesh` (atomic: a temporary file renamed), triangles or quads.
pub fn write_mesh(
    path: &Path,
    positions: &[[f64; 3]],
    triangles: Option<&[[u32; 3]]>,
    quads: Option<&[[u32; 4]]>,
) -> Result<()> {
    let faces = match (triangles, quads) {
        (_, Some(q)) => Faces::Quads(q),
        (Some(t), None) => Faces::Triangles(t),
        (None, None) => Faces::Triangles(&[]),
    };
    io::write_mesh(path, positions, faces).map_err(io_failure)
}
