//! `cagegen`: the command line over the cagegen library. Each subcommand reads its inputs with
//! `cagegen::io`, calls one library entry point and writes its outputs through a temporary file
//! and a rename. Exit codes: 0 success, 1 a cage that `check` finds invalid, 2 unreadable or bad
//! input (the message names the file and the problem), 3 an internal error.

use anyhow::{anyhow, Context, Result};
use cagegen::io::{self, Faces};
use cagegen::render::{self, RenderOptions, View};
use cagegen::FrameKind;
use cagegen::{CageOptions, CheckOptions, TriMesh};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "cagegen",
    version,
    about = "Automatic coarse bounding cages for dense triangle meshes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build a cage for a mesh (or for every mesh in a folder).
    Cage(CageArgs),
    /// Check that a cage is valid for a mesh; exit 0 when valid, 1 when not.
    Check(CheckArgs),
    /// Render a mesh, and optionally its cage, to a PNG.
    Render(RenderArgs),
    /// Deform a mesh by moving its cage (mean value or Green coordinates).
    Deform(DeformArgs),
    /// Fit a subdivision surface to a mesh, starting from its cage (Loop for a triangle cage,
    /// Catmull-Clark for a quad cage).
    Fit(FitArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum CoordsArg {
    /// Green coordinates (Lipman, Levin, Cohen-Or 2008): shape-preserving.
    Green,
    /// Mean value coordinates (Ju, Schaefer, Warren 2005): affine-exact.
    Mvc,
}

#[derive(clap::Args)]
struct DeformArgs {
    /// The dense mesh.
    mesh: PathBuf,
    /// The cage at rest (as cagegen made it; quads are split into triangles).
    #[arg(long)]
    cage: PathBuf,
    /// The moved cage: same vertices and faces as the cage, new positions.
    #[arg(long)]
    deformed: PathBuf,
    /// Which coordinates.
    #[arg(long, value_enum, default_value = "green")]
    coords: CoordsArg,
    /// The deformed mesh (same vertex order and faces as the input).
    #[arg(short, long)]
    output: PathBuf,
    /// Weights file (numpy .npy: one row per mesh vertex, a column per cage vertex, for Green
    /// then one per cage face): reused when it exists and its shape fits the mesh and the cage,
    /// written otherwise. It does not store the cage: delete it when the cage changes.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Mean value coordinates only: accept mesh points outside the cage.
    #[arg(long)]
    allow_outside: bool,
    /// Also write a picture of the deformed mesh in the deformed cage.
    #[arg(long)]
    render: Option<PathBuf>,
    /// No progress spinner.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct FitArgs {
    /// The dense mesh.
    mesh: PathBuf,
    /// The starting control mesh, usually its cage (`cagegen cage --quads` for Catmull-Clark).
    /// Without it, cages of the mesh's genus are built at the sizes of --cage-vertices.
    #[arg(long)]
    cage: Option<PathBuf>,
    /// Vertices of the cages built when no --cage is given, tried in turn (comma-separated)
    /// until a fit's max-norm error is at most --goal; the best fit is kept.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "700,1000",
        conflicts_with = "cage"
    )]
    cage_vertices: Vec<usize>,
    /// The max-norm error (mesh normalized to [-1, 1]^3) that ends the tries of --cage-vertices.
    #[arg(long, default_value_t = 1e-2, conflicts_with = "cage")]
    goal: f64,
    /// Also write the cage built when no --cage is given.
    #[arg(long, conflicts_with = "cage")]
    save_cage: Option<PathBuf>,
    /// Subdivision steps whose control points are fitted (the paper's "one subdivision" is 1).
    #[arg(long, default_value_t = 1)]
    levels: usize,
    /// The fitted limit surface, as triangles (OBJ, PLY, OFF or STL by extension).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write the fitted control mesh (the cage refined --levels times).
    #[arg(long)]
    control: Option<PathBuf>,
    /// Write the report (JSON): errors per iteration and final, normalized to [-1, 1]^3.
    #[arg(long)]
    report: Option<PathBuf>,
    /// loop, catmull-clark, or auto: Catmull-Clark when every face of the cage file is a quad.
    #[arg(long, default_value = "auto", value_parser = ["auto", "loop", "catmull-clark"])]
    scheme: String,
    /// Most fitting iterations per level.
    #[arg(long, default_value_t = 12)]
    iterations: usize,
    /// Weight of the smoothness term (a pure number; 0 turns it off).
    #[arg(long, default_value_t = 1e-3)]
    smoothness: f64,
    /// Share of the mesh's and the samples' weight that moves, iteration by iteration, to where
    /// they are farthest apart (Lawson's reweighting, for a lower max-norm error); 0 fits the
    /// mean squared distances alone. In [0, 1).
    #[arg(long, default_value_t = 0.3)]
    minimax: f64,
    /// No summary line.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum FrameArg {
    /// Principal axes of the surface (area-weighted).
    Pca,
    /// World axes.
    Axis,
}

#[derive(Clone, Copy, ValueEnum)]
enum FormatArg {
    Obj,
    Ply,
    Off,
}

#[derive(clap::Args)]
struct CageArgs {
    /// Input mesh (OBJ, PLY, OFF, STL), or a folder of meshes.
    input: PathBuf,
    /// Output cage (OBJ, PLY or OFF by extension), or a folder when the input is a folder.
    #[arg(short, long)]
    output: PathBuf,
    /// Voxels across the mesh's longest extent: where the genus search starts, or the
    /// resolution itself with --plain [default: 16, or what a target needs].
    #[arg(short, long, conflicts_with = "sparse_factor")]
    resolution: Option<usize>,
    /// The paper's sparse factor V_cage / V_mesh; sets the resolution to sqrt(V * F / 6).
    #[arg(long)]
    sparse_factor: Option<f64>,
    /// Orientation of the voxel grid.
    #[arg(long, value_enum, default_value = "pca")]
    frame: FrameArg,
    /// Smallest gap between cage and mesh, as a fraction of the voxel edge [default: 0.05, or
    /// 0.02 for a target above about 280 vertices started from the mesh offset]
    #[arg(long)]
    margin: Option<f64>,
    /// Smoothing iterations (0 keeps the voxel surface).
    #[arg(long, default_value_t = 20)]
    smooth_iterations: usize,
    /// Raise the resolution until every cage component has the genus of the mesh inside it
    /// (the default; kept for scripts that ask for it).
    #[arg(long, conflicts_with = "plain")]
    homeomorphic: bool,
    /// The paper's plain voxel cage: no genus search (the cage may close the mesh's tunnels or
    /// join its parts).
    #[arg(long)]
    plain: bool,
    /// Narrowest tunnel the genus search must open, as a fraction of the diagonal of the mesh's
    /// box along its principal axes (0 asks for every tunnel up to --max-resolution).
    #[arg(long, default_value_t = cagegen::DEFAULT_MIN_TUNNEL)]
    min_tunnel: f64,
    /// Highest resolution the genus search may reach (voxels across the longest extent; a
    /// local refinement reaches it across small tunnels).
    #[arg(long, default_value_t = cagegen::DEFAULT_MAX_RESOLUTION)]
    max_resolution: usize,
    /// Write the voxel quads instead of triangles (for Catmull-Clark users).
    #[arg(long)]
    quads: bool,
    /// Simplify to exactly this many vertices; several, comma-separated (1000,300,100), write
    /// one cage each, named OUTPUT with -N before the extension.
    #[arg(long, value_delimiter = ',', conflicts_with = "target_faces")]
    target_vertices: Vec<usize>,
    /// With several --target-vertices: each coarser cage strictly encloses the next finer one
    /// (and the mesh); each is made as the cage of the one before.
    #[arg(long)]
    nested: bool,
    /// Simplify to exactly this many triangles (an even number).
    #[arg(long)]
    target_faces: Option<usize>,
    /// Write the run report (JSON) here; in folder mode, a report per mesh goes next to each cage.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Also write a picture of the mesh in its cage.
    #[arg(long)]
    render: Option<PathBuf>,
    /// Output format in folder mode.
    #[arg(long, value_enum, default_value = "obj")]
    format: FormatArg,
    /// No progress bar or summary.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct CheckArgs {
    /// The dense mesh.
    mesh: PathBuf,
    /// The cage.
    cage: PathBuf,
    /// Write the full report (JSON) here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Smallest gap required between cage and mesh, absolute (0: they must not touch).
    #[arg(long, default_value_t = 0.0)]
    margin: f64,
}

#[derive(Clone, Copy, ValueEnum)]
enum ViewArg {
    Front,
    Side,
    Top,
    Iso,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// The mesh.
    mesh: PathBuf,
    /// A cage to draw over it.
    #[arg(long)]
    cage: Option<PathBuf>,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Viewing direction.
    #[arg(long, value_enum, default_value = "iso")]
    view: ViewArg,
    /// 1 for one view, 4 for front, side, top and iso in a 2x2 layout.
    #[arg(long, default_value_t = 1)]
    views: u8,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1024x768")]
    size: String,
    /// Smooth (vertex-normal) shading instead of flat.
    #[arg(long)]
    smooth: bool,
}

/// An error with the exit code it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

fn bad_input(e: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: 2,
        error: e.into(),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let result = match cli.command {
        Command::Cage(a) => run_cage(&a),
        Command::Check(a) => run_check(&a),
        Command::Render(a) => run_render(&a),
        Command::Deform(a) => run_deform(&a),
        Command::Fit(a) => run_fit(&a),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(f) => {
            eprintln!("cagegen: error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

fn read(path: &Path) -> Result<TriMesh, Failure> {
    io::read_mesh(path).map_err(bad_input)
}

/// Refuses to write over an input.
fn guard_output(output: &Path, inputs: &[&Path]) -> Result<(), Failure> {
    for i in inputs {
        if io::same_file(output, i) {
            return Err(bad_input(anyhow!(
                "{}: the output would overwrite the input; choose another output path",
                output.display()
            )));
        }
    }
    Ok(())
}

fn cage_options(a: &CageArgs) -> CageOptions {
    let mut o = CageOptions::default()
        .with_frame(match a.frame {
            FrameArg::Pca => FrameKind::Pca,
            FrameArg::Axis => FrameKind::Axis,
        })
        .with_smooth_iterations(a.smooth_iterations)
        .with_homeomorphic(a.homeomorphic || !a.plain)
        .with_min_tunnel(a.min_tunnel)
        .with_max_resolution(a.max_resolution)
        .with_quads(a.quads)
        .with_nested(a.nested);
    if let Some(n) = a.resolution {
        o = o.with_resolution(n);
    }
    if let Some(m) = a.margin {
        o = o.with_margin(m);
    }
    if let Some(f) = a.sparse_factor {
        o = o.with_sparse_factor(f);
    }
    for &t in &a.target_vertices {
        o = o.with_target_vertices(t);
    }
    if let Some(f) = a.target_faces {
        o = o.with_target_faces(f);
    }
    o
}

/// `cage.obj` with `-300` before the extension.
fn numbered(path: &Path, n: usize) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("cage");
    let name = match path.extension().and_then(|e| e.to_str()) {
        Some(ext) => format!("{stem}-{n}.{ext}"),
        None => format!("{stem}-{n}"),
    };
    path.with_file_name(name)
}

fn spinner(quiet: bool, what: &str) -> ProgressBar {
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden())
    } else {
        ProgressBar::new_spinner()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {prefix} {msg} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_prefix(what.to_string());
    bar.enable_steady_tick(Duration::from_millis(100));
    bar
}

fn run_cage(a: &CageArgs) -> Result<u8, Failure> {
    if a.input.is_dir() {
        return run_cage_folder(a);
    }
    guard_output(&a.output, &[&a.input])?;
    let bar = spinner(a.quiet, &a.input.display().to_string());
    bar.set_message("reading");
    let mesh = read(&a.input)?;
    let opts = cage_options(a);
    let progress = |p: &cagegen::Progress| {
        bar.set_message(match p.fraction {
            Some(f) => format!("{} {:.0}%", p.stage, 100.0 * f),
            None => p.stage.to_string(),
        });
        std::ops::ControlFlow::Continue(())
    };
    let sequence = opts.targets.len() > 1;
    let cages = cagegen::cages(&mesh, &opts, &progress).map_err(|e| lib_failure(&a.input, e))?;
    bar.set_message("writing");
    for cage in &cages {
        let n = cage.report.cage_vertices;
        let name = |p: &Path| {
            if sequence {
                numbered(p, n)
            } else {
                p.to_path_buf()
            }
        };
        let out = name(&a.output);
        guard_output(&out, &[&a.input])?;
        write_cage(&out, cage)?;
        if let Some(r) = &a.report {
            let r = name(r);
            guard_output(&r, &[&a.input])?;
            write_json(&r, &report_json(&a.input, &out, &cage.report))?;
        }
        if let Some(png) = &a.render {
            let png = name(png);
            guard_output(&png, &[&a.input])?;
            let img = render::render(&mesh, Some(&cage.mesh), &RenderOptions::default())
                .map_err(|e| bad_input(anyhow!("{}: {e}", png.display())))?;
            img.save_png(&png)
                .map_err(|e| bad_input(anyhow!("{}: {e}", png.display())))?;
        }
        if !a.quiet {
            bar.suspend(|| println!("{}", summary_line(&a.input, &cage.report)));
        }
    }
    bar.finish_and_clear();
    Ok(0)
}

fn lib_failure(input: &Path, e: cagegen::Error) -> Failure {
    let code = if matches!(e, cagegen::Error::Bug { .. }) {
        3
    } else {
        2
    };
    Failure {
        code,
        error: anyhow!("{}: {e}", input.display()),
    }
}

fn write_cage(path: &Path, cage: &cagegen::Cage) -> Result<(), Failure> {
    let faces = match &cage.quads {
        Some(q) => Faces::Quads(q),
        None => Faces::Triangles(&cage.mesh.triangles),
    };
    io::write_mesh(path, &cage.mesh.positions, faces).map_err(bad_input)
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), Failure> {
    io::write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .map_err(bad_input)
}

fn report_json(input: &Path, output: &Path, r: &cagegen::CageReport) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
    if let Some(o) = v.as_object_mut() {
        o.insert("input_file".into(), input.display().to_string().into());
        o.insert("output_file".into(), output.display().to_string().into());
        o.insert("valid".into(), r.check.valid.into());
    }
    v
}

fn summary_line(input: &Path, r: &cagegen::CageReport) -> String {
    let genus: Vec<String> = r
        .topology
        .iter()
        .map(|c| c.cage_genus.map_or("?".into(), |g| g.to_string()))
        .collect();
    // A target's cage starts from the voxel cage at a resolution, or from the mesh itself.
    let start = match r.simplification.as_ref().and_then(|s| s.offset) {
        Some(_) => "from the mesh offset".to_string(),
        None => match &r.local_refinement {
            Some(l) => format!(
                "resolution {}, refined to {} across {} tunnel(s)",
                r.resolution, l.effective_resolution, l.tunnels
            ),
            None => format!("resolution {}", r.resolution),
        },
    };
    format!(
        "{}: {} cage vertices, {} faces, {}, genus [{}]{}, {}, {:.2} s",
        input.display(),
        r.cage_vertices,
        r.cage_faces,
        start,
        genus.join(","),
        topology_note(r),
        if r.check.valid { "VALID" } else { "INVALID" },
        r.seconds.total
    )
}

/// `x` with four significant digits, in plain notation when that is short.
fn four_digits(x: f64) -> String {
    let magnitude = x.abs().log10().floor();
    if x == 0.0 || !(-3.0..6.0).contains(&magnitude) {
        return format!("{x:.3e}");
    }
    format!("{x:.*}", (3.0 - magnitude).max(0.0) as usize)
}

/// How the cage's genus stands against the mesh's: " (matches)", or which tunnels it closes
/// and why.
fn topology_note(r: &cagegen::CageReport) -> String {
    if r.topology_matches {
        return " (matches)".into();
    }
    let want: Vec<String> = r
        .topology
        .iter()
        .map(|c| c.mesh_genus.map_or("?".into(), |g| g.to_string()))
        .collect();
    let t = &r.tunnels;
    let closed: i64 = t.closed.iter().map(|c| c.count).sum();
    let mut parts = Vec::new();
    if closed > 0 {
        let why = match t.limited_by {
            cagegen::Limit::MinTunnel => "narrower than --min-tunnel asks for",
            cagegen::Limit::MaxResolution => "--max-resolution stopped the search",
            cagegen::Limit::VoxelBudget => "a finer grid exceeds the voxel budget",
            cagegen::Limit::Precision => {
                "a finer grid's gap is below what the coordinates resolve (far from the origin)"
            }
            _ => "the plain voxel cage (--plain)",
        };
        let mut s = format!(
            "{closed} tunnel{} narrower than {}",
            if closed == 1 { "" } else { "s" },
            four_digits(t.ceiling_width)
        );
        s += &format!(
            " ({:.2} % of the diagonal)",
            100.0 * t.ceiling_width / t.diagonal
        );
        s += &format!(" left closed: {why}");
        s += &located_note(t);
        // Each part's own box: the largest count, not a sum that may count a pair twice.
        let crossings = t
            .closed
            .iter()
            .filter_map(|c| c.crossings)
            .max()
            .unwrap_or(0);
        if crossings > 0 {
            s += &format!(
                "; the mesh also crosses itself in the part{} closing them ({crossings} face \
                 pair{}{}), and a tunnel its own faces shut opens at no resolution",
                if t.closed.len() == 1 { "" } else { "s" },
                if crossings == 1 { "" } else { "s" },
                if t.closed.len() == 1 {
                    ""
                } else {
                    " in one part"
                }
            );
        }
        parts.push(s);
    }
    if t.extra_handles > 0 {
        parts.push(format!(
            "{} handle(s) the mesh does not have",
            t.extra_handles
        ));
    }
    format!(" of [{}] ({})", want.join(","), parts.join("; "))
}

/// Where the closed tunnels found one by one are: " at (x, y, z) w wide, ..." for the first
/// three (the centre of the walls found across each), and how many more; empty when none was.
fn located_note(t: &cagegen::TunnelReport) -> String {
    const SHOWN: usize = 3;
    if t.located.is_empty() {
        return String::new();
    }
    let at: Vec<String> = t
        .located
        .iter()
        .take(SHOWN)
        .map(|l| {
            let c: Vec<String> = (0..3)
                .map(|k| four_digits(0.5 * (l.bounds[0][k] + l.bounds[1][k])))
                .collect();
            let n = if l.count > 1 {
                format!(", {} tunnels", l.count)
            } else {
                String::new()
            };
            format!("({}) {} wide{n}", c.join(", "), four_digits(l.width))
        })
        .collect();
    let more = t.located.len().saturating_sub(SHOWN);
    let rest = if more > 0 {
        format!(" and {more} more")
    } else {
        String::new()
    };
    format!("; at {}{rest}", at.join(", "))
}

const MESH_EXTENSIONS: [&str; 4] = ["obj", "ply", "off", "stl"];

fn run_cage_folder(a: &CageArgs) -> Result<u8, Failure> {
    std::fs::create_dir_all(&a.output)
        .with_context(|| format!("{}: cannot create the output folder", a.output.display()))
        .map_err(bad_input)?;
    let inputs = mesh_files_in(&a.input)?;
    let ext = match a.format {
        FormatArg::Obj => "obj",
        FormatArg::Ply => "ply",
        FormatArg::Off => "off",
    };
    let opts = cage_options(a);
    let results: Vec<(PathBuf, Result<cagegen::CageReport, String>)> = inputs
        .par_iter()
        .map(|input| {
            let r = cage_into_folder(a, &opts, ext, input).map_err(|f| format!("{:#}", f.error));
            if !a.quiet {
                match &r {
                    Ok(rep) => println!("{}", summary_line(input, rep)),
                    Err(e) => println!("{}: FAILED: {e}", input.display()),
                }
            }
            (input.clone(), r)
        })
        .collect();
    if !a.quiet {
        print_folder_table(&results);
    }
    let failed = results.iter().filter(|(_, r)| r.is_err()).count();
    Ok(if failed > 0 { 2 } else { 0 })
}

/// The mesh files (by extension) in `folder`, sorted; an error when there are none.
fn mesh_files_in(folder: &Path) -> Result<Vec<PathBuf>, Failure> {
    let mut inputs: Vec<PathBuf> = std::fs::read_dir(folder)
        .with_context(|| format!("{}: cannot read the folder", folder.display()))
        .map_err(bad_input)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    inputs.sort();
    if inputs.is_empty() {
        return Err(bad_input(anyhow!(
            "{}: no mesh files in the folder",
            folder.display()
        )));
    }
    Ok(inputs)
}

/// Cages one mesh of a folder run, writing `<stem>.cage.<ext>` and `<stem>.report.json` to
/// the output folder.
fn cage_into_folder(
    a: &CageArgs,
    opts: &CageOptions,
    ext: &str,
    input: &Path,
) -> Result<cagegen::CageReport, Failure> {
    let stem = input.file_stem().and_then(|s| s.to_str()).unwrap_or("mesh");
    let out = a.output.join(format!("{stem}.cage.{ext}"));
    guard_output(&out, &[input])?;
    let mesh = read(input)?;
    let cage = cagegen::cage(&mesh, opts).map_err(|e| lib_failure(input, e))?;
    write_cage(&out, &cage)?;
    let json = a.output.join(format!("{stem}.report.json"));
    write_json(&json, &report_json(input, &out, &cage.report))?;
    Ok(cage.report)
}

/// The closing table of a folder run: one line per mesh.
fn print_folder_table(results: &[(PathBuf, Result<cagegen::CageReport, String>)]) {
    println!();
    println!(
        "{:<28} {:>8} {:>8} {:>5} {:>6} {:>6} {:>8}",
        "mesh", "vertices", "faces", "res", "valid", "genus", "seconds"
    );
    for (input, r) in results {
        let name = input.file_name().and_then(|s| s.to_str()).unwrap_or("?");
        match r {
            Ok(rep) => println!(
                "{:<28} {:>8} {:>8} {:>5} {:>6} {:>6} {:>8.2}",
                name,
                rep.cage_vertices,
                rep.cage_faces,
                rep.resolution,
                if rep.check.valid { "yes" } else { "NO" },
                if rep.topology_matches {
                    "match"
                } else {
                    "differ"
                },
                rep.seconds.total
            ),
            Err(_) => println!("{name:<28} {:>8}", "failed"),
        }
    }
}

fn run_check(a: &CheckArgs) -> Result<u8, Failure> {
    let mesh = read(&a.mesh)?;
    let cage = read(&a.cage)?;
    if let Some(j) = &a.json {
        guard_output(j, &[&a.mesh, &a.cage])?;
    }
    if !(a.margin >= 0.0 && a.margin.is_finite()) {
        return Err(bad_input(anyhow!(
            "--margin {} must be zero or positive",
            a.margin
        )));
    }
    let r = cagegen::check(&mesh, &cage, &CheckOptions::default().with_margin(a.margin));
    let c = &r.cage;
    let genus: Vec<String> = c
        .genus
        .iter()
        .map(|g| g.map_or("?".into(), |g| g.to_string()))
        .collect();
    println!("cage  {}", a.cage.display());
    println!(
        "  {} vertices, {} faces, {} components, euler {}, genus [{}]",
        c.vertices,
        c.faces,
        c.components,
        c.euler,
        genus.join(",")
    );
    println!(
        "  closed {}, edge-manifold {}, vertex-manifold {}, oriented {}, outward {}",
        c.closed, c.edge_manifold, c.vertex_manifold, c.oriented, c.outward
    );
    println!(
        "  degenerate faces {}, self-intersecting face pairs {}",
        c.degenerate_faces, c.self_intersecting_pairs
    );
    let m = &r.mesh;
    println!("mesh  {}", a.mesh.display());
    println!(
        "  {} vertices, {} faces, {} components, genus {}, watertight {}",
        m.vertices,
        m.faces,
        m.components,
        m.genus.map_or("n/a".into(), |g| g.to_string()),
        m.watertight
    );
    let e = &r.enclosure;
    println!(
        "enclosure: {} mesh vertices not strictly inside, {} mesh faces touch the cage, minimum gap {:.6e}",
        e.vertices_not_inside, e.faces_touching, e.min_gap
    );
    let t = &r.tightness;
    let ratio = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{v:.4}"));
    println!(
        "tightness: volume / mesh volume {}, volume / hull volume {}, Hausdorff {:.4} (at most {}), mean distance {:.4} (of the box diagonal)",
        ratio(t.volume_ratio),
        ratio(t.hull_volume_ratio),
        t.hausdorff,
        ratio(t.hausdorff_upper),
        t.mean_distance
    );
    let sh = &r.cage.shape;
    println!(
        "triangles: {:.1}% with a smallest angle under 10 degrees, median smallest angle {:.1}, smallest {:.2} (degrees)",
        100.0 * sh.under_10_degrees,
        sh.median_smallest_angle,
        sh.smallest_angle
    );
    if r.valid {
        println!("VALID");
    } else {
        let why: Vec<String> = r.failures.iter().map(|f| f.to_string()).collect();
        println!("INVALID: {}", why.join("; "));
    }
    if let Some(j) = &a.json {
        let v = serde_json::to_value(&r).unwrap_or(serde_json::Value::Null);
        write_json(j, &v)?;
    }
    Ok(if r.valid { 0 } else { 1 })
}

fn parse_size(s: &str) -> Result<(u32, u32), Failure> {
    let err = || bad_input(anyhow!("--size {s}: expected WIDTHxHEIGHT, e.g. 1024x768"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(err)?;
    Ok((
        w.trim().parse().map_err(|_| err())?,
        h.trim().parse().map_err(|_| err())?,
    ))
}

fn run_render(a: &RenderArgs) -> Result<u8, Failure> {
    let mut inputs = vec![a.mesh.as_path()];
    if let Some(c) = &a.cage {
        inputs.push(c);
    }
    guard_output(&a.output, &inputs)?;
    let mesh = read(&a.mesh)?;
    let cage = a.cage.as_deref().map(read).transpose()?;
    let (w, h) = parse_size(&a.size)?;
    let mut opts = RenderOptions::default()
        .with_size(w, h)
        .with_smooth(a.smooth);
    opts = match a.views {
        1 => opts.with_view(match a.view {
            ViewArg::Front => View::Front,
            ViewArg::Side => View::Side,
            ViewArg::Top => View::Top,
            ViewArg::Iso => View::Iso,
        }),
        4 => opts.with_all_views(),
        n => return Err(bad_input(anyhow!("--views {n}: must be 1 or 4"))),
    };
    let img = render::render(&mesh, cage.as_ref(), &opts)
        .map_err(|e| bad_input(anyhow!("{}: {e}", a.mesh.display())))?;
    img.save_png(&a.output)
        .map_err(|e| bad_input(anyhow!("{}: {e}", a.output.display())))?;
    Ok(0)
}

fn run_deform(a: &DeformArgs) -> Result<u8, Failure> {
    use cagegen::coords::{self, CoordsOptions, GreenWeights, MeanValueWeights};
    let inputs = [a.mesh.as_path(), a.cage.as_path(), a.deformed.as_path()];
    guard_output(&a.output, &inputs)?;
    for extra in [&a.render, &a.weights].into_iter().flatten() {
        guard_output(extra, &inputs)?;
    }
    let bar = spinner(a.quiet, &a.mesh.display().to_string());
    bar.set_message("reading");
    let mesh = read(&a.mesh)?;
    let cage = read(&a.cage)?;
    let deformed = read(&a.deformed)?;
    let opts = CoordsOptions::default().with_allow_outside(a.allow_outside);
    let named = |path: &Path| {
        let p = path.display().to_string();
        move |e: coords::CoordsError| bad_input(anyhow!("{p}: {e}"))
    };
    let reuse = a.weights.as_ref().filter(|w| w.is_file());
    bar.set_message("weights");
    let moved = match a.coords {
        CoordsArg::Mvc => {
            let w = match reuse {
                Some(f) => MeanValueWeights::load(f, &cage).map_err(named(f))?,
                None => coords::mean_value_weights(&cage, &mesh.positions, &opts)
                    .map_err(named(&a.cage))?,
            };
            weights_fit_mesh(reuse, w.n_points(), &a.mesh, &mesh)?;
            if let (Some(f), None) = (&a.weights, reuse) {
                w.save(f).map_err(named(f))?;
            }
            bar.set_message("deforming");
            w.apply(&deformed.positions).map_err(named(&a.deformed))?
        }
        CoordsArg::Green => {
            let w = match reuse {
                Some(f) => GreenWeights::load(f, &cage).map_err(named(f))?,
                None => {
                    coords::green_weights(&cage, &mesh.positions, &opts).map_err(named(&a.cage))?
                }
            };
            weights_fit_mesh(reuse, w.n_points(), &a.mesh, &mesh)?;
            if let (Some(f), None) = (&a.weights, reuse) {
                w.save(f).map_err(named(f))?;
            }
            bar.set_message("deforming");
            w.apply(&deformed).map_err(named(&a.deformed))?
        }
    };
    if moved.len() != mesh.positions.len() {
        return Err(Failure {
            code: 3,
            error: anyhow!(
                "internal error: {} points in, {} out",
                mesh.positions.len(),
                moved.len()
            ),
        });
    }
    let out = TriMesh::new(moved, mesh.triangles.clone());
    io::write_mesh(&a.output, &out.positions, Faces::Triangles(&out.triangles))
        .map_err(bad_input)?;
    if let Some(png) = &a.render {
        let img = render::render(&out, Some(&deformed), &RenderOptions::default())
            .map_err(|e| bad_input(anyhow!("{}: {e}", png.display())))?;
        img.save_png(png)
            .map_err(|e| bad_input(anyhow!("{}: {e}", png.display())))?;
    }
    bar.finish_and_clear();
    Ok(0)
}

/// Loaded weights must have a row per mesh vertex (the file stores no mesh to compare).
fn weights_fit_mesh(
    loaded: Option<&PathBuf>,
    rows: usize,
    mesh_path: &Path,
    mesh: &TriMesh,
) -> Result<(), Failure> {
    match loaded {
        Some(f) if rows != mesh.positions.len() => Err(bad_input(anyhow!(
            "{}: holds weights for {rows} points, but {} has {} vertices; delete the file to \
             recompute the weights",
            f.display(),
            mesh_path.display(),
            mesh.positions.len()
        ))),
        _ => Ok(()),
    }
}

/// The control mesh of `fit`: the cage's faces as the file has them. A cage made only of quads
/// is refined by Catmull-Clark (unless `scheme` is "loop"), any other by Loop on its triangles;
/// "catmull-clark" asked of a cage that is not all quads is an error naming the cage.
fn fit_control_mesh(
    cage_path: &Path,
    scheme: &str,
) -> Result<cagegen::subdiv::ControlMesh, Failure> {
    use cagegen::subdiv::ControlMesh;
    let cage = io::read_polygons(cage_path).map_err(bad_input)?;
    match (cage.quads(), scheme) {
        (Some(quads), "auto" | "catmull-clark") => Ok(ControlMesh::Quads {
            positions: cage.positions,
            quads,
        }),
        (None, "catmull-clark") => Err(bad_input(anyhow!(
            "{}: --scheme catmull-clark needs a cage made of quads only",
            cage_path.display()
        ))),
        _ => {
            let cage = cage.into_triangles();
            Ok(ControlMesh::Triangles {
                positions: cage.positions,
                triangles: cage.triangles,
            })
        }
    }
}

/// The control mesh to fit from: the cage file given, with a warning when its genus is not
/// the mesh's.
fn given_cage(
    a: &FitArgs,
    path: &Path,
    mesh: &cagegen::TriMesh,
) -> Result<cagegen::subdiv::ControlMesh, Failure> {
    let control = fit_control_mesh(path, &a.scheme)?;
    let as_mesh = cagegen::TriMesh::new(control.positions().to_vec(), control_triangles(&control));
    if let (Some(gc), Some(gm)) = (total_genus(&as_mesh), total_genus(mesh)) {
        if gc != gm {
            eprintln!(
                "warning: {} has genus {gc} and {} genus {gm}: the fitted surface cannot have the mesh's topology (leave out --cage to fit from a cage of the mesh's genus)",
                path.display(),
                a.mesh.display()
            );
        }
    }
    Ok(control)
}

/// The summed genus of a mesh's components, when each is a closed manifold.
fn total_genus(m: &cagegen::TriMesh) -> Option<i64> {
    let f = cagegen::facts(m);
    if !f.watertight {
        return None;
    }
    f.per_component.iter().map(|p| p.genus).sum()
}

/// A control mesh's faces as triangles (quads split).
fn control_triangles(c: &cagegen::subdiv::ControlMesh) -> Vec<[u32; 3]> {
    use cagegen::subdiv::ControlMesh;
    match c {
        ControlMesh::Triangles { triangles, .. } => triangles.clone(),
        ControlMesh::Quads { quads, .. } => cagegen::stages::split_quads(quads),
    }
}

fn run_fit(a: &FitArgs) -> Result<u8, Failure> {
    use cagegen::subdiv::{self, FitOptions, SubdivError};
    let mut inputs = vec![a.mesh.as_path()];
    inputs.extend(a.cage.as_deref());
    for out in [
        Some(&a.output),
        a.control.as_ref(),
        a.report.as_ref(),
        a.save_cage.as_ref(),
    ]
    .into_iter()
    .flatten()
    {
        guard_output(out, &inputs)?;
    }
    if !(a.smoothness >= 0.0 && a.smoothness.is_finite()) {
        return Err(bad_input(anyhow!(
            "--smoothness {} must be zero or positive",
            a.smoothness
        )));
    }
    if a.cage.is_none() && a.scheme == "catmull-clark" {
        return Err(bad_input(anyhow!(
            "--scheme catmull-clark needs a quad cage: the cages fit builds are triangles (give --cage with one from `cagegen cage --quads`)"
        )));
    }
    if a.goal.is_nan() || a.goal < 0.0 {
        return Err(bad_input(anyhow!(
            "--goal {} must be zero or positive",
            a.goal
        )));
    }
    if !(0.0..1.0).contains(&a.minimax) {
        return Err(bad_input(anyhow!(
            "--minimax {} must be at least 0 and below 1",
            a.minimax
        )));
    }
    let mesh = read(&a.mesh)?;
    let opts = FitOptions::default()
        .with_levels(a.levels)
        .with_iterations(a.iterations)
        .with_smoothness(a.smoothness)
        .with_minimax(a.minimax);
    let fit_failure = |e: SubdivError, cage_path: &Path| {
        let (code, path) = match e {
            SubdivError::Bug { .. } => (3, cage_path),
            SubdivError::EmptyMesh
            | SubdivError::MeshVertexOutOfRange { .. }
            | SubdivError::NonFiniteMesh { .. }
            | SubdivError::FlatMesh => (2, a.mesh.as_path()),
            _ => (2, cage_path),
        };
        Failure {
            code,
            error: anyhow!("{}: {e}", path.display()),
        }
    };
    let (r, cage_vertices, own) = match &a.cage {
        Some(path) => {
            let control = given_cage(a, path, &mesh)?;
            let r = subdiv::fit(&mesh, &control, &opts).map_err(|e| fit_failure(e, path))?;
            (r, control.positions().len(), serde_json::json!({}))
        }
        None => {
            let own = own_cage_fit(a, &mesh, &opts, &fit_failure)?;
            let n = own.cage.mesh.positions.len();
            let extra = serde_json::json!({
                "goal": a.goal,
                "cage_tries": own.tries,
                "cage_tries_stopped": own.stopped.map(|e| e.to_string()),
            });
            (own.fit, n, extra)
        }
    };
    let scheme = r.control.scheme().name();
    write_fit(a, &r, scheme, cage_vertices, own)?;
    if !a.quiet {
        println!(
            "{}: {scheme}, level {}, {} control points: max error {:.3e}, RMS {:.3e} (mesh normalized to [-1, 1]^3), {:.2} s",
            a.mesh.display(),
            a.levels,
            r.control.positions().len(),
            r.max_error,
            r.rms_error,
            r.seconds.total
        );
    }
    Ok(0)
}

/// The fit from cages built for the mesh, at the sizes of `--cage-vertices` until one meets
/// `--goal`, each try told on stderr; the kept cage written to `--save-cage` when asked.
fn own_cage_fit(
    a: &FitArgs,
    mesh: &cagegen::TriMesh,
    opts: &cagegen::subdiv::FitOptions,
    fit_failure: &dyn Fn(cagegen::subdiv::SubdivError, &Path) -> Failure,
) -> Result<cagegen::subdiv::OwnCageFit, Failure> {
    use cagegen::subdiv::{fit_own_cage, OwnCageError, OwnCageOptions};
    let own = OwnCageOptions::default()
        .with_vertices(&a.cage_vertices)
        .with_goal(a.goal);
    let tell = |n: usize, e: f64| {
        if !a.quiet {
            eprintln!(
                "{}: the fit from a cage of {n} vertices: max error {e:.3e}",
                a.mesh.display()
            );
        }
    };
    let cage_opts = cagegen::CageOptions::default();
    let failure = |e: OwnCageError| match e {
        OwnCageError::Cage { vertices, error } => {
            let mut f = lib_failure(&a.mesh, error);
            f.error = f.error.context(format!("the cage of {vertices} vertices"));
            f
        }
        OwnCageError::Fit { error, .. } => fit_failure(error, &a.mesh),
        OwnCageError::Option { option, message } => {
            let flag = if option == "goal" {
                "--goal"
            } else {
                "--cage-vertices"
            };
            bad_input(anyhow!("{flag}: {message}"))
        }
        e => bad_input(anyhow!("{}: {e}", a.mesh.display())),
    };
    let r = fit_own_cage(mesh, &cage_opts, &own, opts, tell).map_err(failure)?;
    if let (Some(e), false) = (&r.stopped, a.quiet) {
        eprintln!(
            "warning: {}: the tries stopped at {e}; the best fit so far is kept",
            a.mesh.display()
        );
    }
    if let Some(out) = &a.save_cage {
        let c = &r.cage.mesh;
        io::write_mesh(out, &c.positions, Faces::Triangles(&c.triangles)).map_err(bad_input)?;
    }
    if !a.quiet {
        eprintln!(
            "{}: fitted from a cage of {} vertices, genus {} ({:.2} s)",
            a.mesh.display(),
            r.cage.mesh.positions.len(),
            total_genus(&r.cage.mesh).map_or("?".into(), |g| g.to_string()),
            r.cage.report.seconds.total
        );
    }
    Ok(r)
}

/// The fitted surface, the fitted control mesh and the fit report, where asked for.
fn write_fit(
    a: &FitArgs,
    r: &cagegen::subdiv::FitResult,
    scheme: &str,
    cage_vertices: usize,
    own: serde_json::Value,
) -> Result<(), Failure> {
    use cagegen::subdiv::ControlMesh;
    io::write_mesh(
        &a.output,
        &r.surface.positions,
        Faces::Triangles(&r.surface.triangles),
    )
    .map_err(bad_input)?;
    if let Some(path) = &a.control {
        let faces = match &r.control {
            ControlMesh::Triangles { triangles, .. } => Faces::Triangles(triangles),
            ControlMesh::Quads { quads, .. } => Faces::Quads(quads),
        };
        io::write_mesh(path, r.control.positions(), faces).map_err(bad_input)?;
    }
    if let Some(path) = &a.report {
        let mut v = serde_json::json!({
            "mesh_file": a.mesh.display().to_string(),
            "cage_file": a.cage.as_ref().or(a.save_cage.as_ref()).map(|p| p.display().to_string()),
            "output_file": a.output.display().to_string(),
            "control_file": a.control.as_ref().map(|p| p.display().to_string()),
            "scheme": scheme,
            "levels": a.levels,
            "iterations_per_level": a.iterations,
            "smoothness": a.smoothness,
            "minimax": a.minimax,
            "cage_vertices": cage_vertices,
            "control_vertices": r.control.positions().len(),
            "surface_vertices": r.surface.positions.len(),
            "surface_triangles": r.surface.triangles.len(),
            "normalization": "mesh bounding box centred, longest side 2 ([-1, 1]^3)",
            "scale": r.scale,
            "max_error": r.max_error,
            "rms_error": r.rms_error,
            "surface_to_mesh_max": r.surface_to_mesh_max,
            "mesh_to_surface_max": r.mesh_to_surface_max,
            "iterations": r.iterations,
            "seconds": r.seconds,
        });
        // The tries of the cages built for the fit, when it built them.
        if let (Some(o), serde_json::Value::Object(extra)) = (v.as_object_mut(), own) {
            o.extend(extra);
        }
        write_json(path, &v)?;
    }
    Ok(())
}
