//! The whole pipeline: a mesh in, a valid cage out (METHOD.md stages 1 to 7).
//!
//! In: a [`TriMesh`] and [`CageOptions`]. Out: a [`Cage`] (triangles, and the quads they came
//! from while the cage is still a voxel surface) with a [`CageReport`] of every stage, or an
//! [`Error`]. The cage has passed [`check`](crate::check) before it is returned; a cage that
//! fails is never returned (that would be a bug, reported as [`Error::Bug`]).

use crate::check::winding::WindingIndex;
use crate::check::{check_prepared, CheckOptions, CheckReport, MeshIndex};
use crate::extract::{extract, QuadSurface};
use crate::frame::{frame, Frame, FrameKind};
use crate::mesh::{face_components, facts, MeshFacts, TriMesh};
use crate::repair::{attach_nonmanifold_edges, split_nonmanifold_vertices};
use crate::simplify::{simplify, SimplifyStats};
use crate::smooth::{smooth, SmoothOptions, SmoothStats};
use crate::voxel::{mark_features, resolution_from_sparse_factor, Grid, VoxelCounts};
use glam::DVec3;
use serde::Serialize;
use std::time::Instant;

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum Error {
    /// The mesh has no faces (a point cloud or an empty file).
    #[error("the mesh has no faces")]
    NoFaces,
    /// No face has positive area.
    #[error("every face of the mesh has zero area")]
    AllDegenerate,
    /// A face uses a vertex that does not exist.
    #[error("face {face} uses vertex {vertex}, but the mesh has {count} vertices")]
    BadIndex {
        /// The face.
        face: usize,
        /// The vertex index it uses.
        vertex: u32,
        /// How many vertices there are.
        count: usize,
    },
    /// A vertex has a NaN or infinite coordinate.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// The mesh's size or position is outside what the exact predicates can square and cube
    /// without overflow or underflow.
    #[error(
        "the mesh's coordinates are out of the supported range: it spans {extent:e} at a largest coordinate of {magnitude:e} (supported: extents from 1e-60 to 1e60, coordinates up to 1e60); rescale it"
    )]
    OutOfRange {
        /// Largest extent of the box of the used vertices.
        extent: f64,
        /// Largest coordinate magnitude.
        magnitude: f64,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    BadOption(String),
    /// The mesh is so small next to its distance from the origin that its coordinates cannot
    /// hold a cage with a real gap: the margin would be a few units in the last place.
    #[error(
        "the mesh is too small for its position: the gap of {margin:e} is below what coordinates of size {magnitude:e} can resolve; move the mesh nearer the origin or use a coarser resolution"
    )]
    TooSmallForPosition {
        /// The absolute margin the grid asks for.
        margin: f64,
        /// The largest coordinate magnitude of the mesh.
        magnitude: f64,
    },
    /// The grid would be too large.
    #[error("resolution {0} would need {1} voxels, more than the limit of {2}")]
    TooFine(usize, usize, usize),
    /// No valid simplification reaches the target.
    #[error("{0}")]
    Simplify(#[from] crate::simplify::SimplifyError),
    /// Something that should not happen; please report it with the input.
    #[error("internal error (this is a bug, please report it with the input mesh): {0}")]
    Bug(String),
}

/// Options of [`cage`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct CageOptions {
    /// Voxels across the mesh's longest extent. When neither this nor `sparse_factor` is set,
    /// 16 (the paper's grid). Default value: `None`.
    pub resolution: Option<usize>,
    /// The paper's sparse factor `sF = V_c / V_d`; sets `n ~ sqrt(V_d sF / 6)` when
    /// `resolution` is not given. Default value: `None`.
    pub sparse_factor: Option<f64>,
    /// Grid orientation. Default value: [`FrameKind::Pca`].
    pub frame: FrameKind,
    /// Smallest gap between cage and mesh, as a fraction of the voxel edge; must be positive.
    /// Default value: 0.05.
    pub margin: f64,
    /// Smoothing iterations; 0 keeps the voxel surface. Default value: 20.
    pub smooth_iterations: usize,
    /// Smoothing step in (0, 1]. Default value: 0.5.
    pub smooth_step: f64,
    /// Raise the resolution until every cage component has the genus of the mesh parts inside
    /// it. Default value: false.
    pub homeomorphic: bool,
    /// Highest resolution the homeomorphic search may reach. Default value: 128.
    pub max_resolution: usize,
    /// Keep the voxel quads (for Catmull-Clark users) next to the triangles. Default value:
    /// false.
    pub quads: bool,
    /// Simplify to exactly this many vertices (edge collapses that keep the cage valid, then
    /// a tightening toward the mesh). Default value: `None`.
    pub target_vertices: Option<usize>,
    /// Simplify to exactly this many triangles (even, since the cage is closed); converted to a
    /// vertex count with Euler's formula. Default value: `None`.
    pub target_faces: Option<usize>,
}

/// Resolution used when none is asked for: the paper's 16^3 grid.
pub const DEFAULT_RESOLUTION: usize = 16;
/// Largest grid, in voxels, the pipeline will allocate.
pub const MAX_VOXELS: usize = 1 << 28;

impl Default for CageOptions {
    fn default() -> Self {
        CageOptions {
            resolution: None,
            sparse_factor: None,
            frame: FrameKind::Pca,
            margin: 0.05,
            smooth_iterations: 20,
            smooth_step: 0.5,
            homeomorphic: false,
            max_resolution: 128,
            quads: false,
            target_vertices: None,
            target_faces: None,
        }
    }
}

impl CageOptions {
    /// With a resolution.
    pub fn with_resolution(mut self, n: usize) -> Self {
        self.resolution = Some(n);
        self
    }
    /// With a sparse factor.
    pub fn with_sparse_factor(mut self, f: f64) -> Self {
        self.sparse_factor = Some(f);
        self
    }
    /// With homeomorphic mode on or off.
    pub fn with_homeomorphic(mut self, on: bool) -> Self {
        self.homeomorphic = on;
        self
    }
    /// With a frame kind.
    pub fn with_frame(mut self, f: FrameKind) -> Self {
        self.frame = f;
        self
    }
    /// With a margin (fraction of the voxel edge).
    pub fn with_margin(mut self, m: f64) -> Self {
        self.margin = m;
        self
    }
    /// With a number of smoothing iterations.
    pub fn with_smooth_iterations(mut self, n: usize) -> Self {
        self.smooth_iterations = n;
        self
    }
    /// With quads kept.
    pub fn with_quads(mut self, q: bool) -> Self {
        self.quads = q;
        self
    }
    /// With a target vertex count.
    pub fn with_target_vertices(mut self, n: usize) -> Self {
        self.target_vertices = Some(n);
        self
    }
    /// With a target face count.
    pub fn with_target_faces(mut self, n: usize) -> Self {
        self.target_faces = Some(n);
        self
    }
    /// With a highest resolution for the homeomorphic search.
    pub fn with_max_resolution(mut self, n: usize) -> Self {
        self.max_resolution = n;
        self
    }

    fn validate(&self) -> Result<(), Error> {
        if !(self.margin > 0.0 && self.margin <= 0.2) {
            return Err(Error::BadOption(format!(
                "margin {} must be in (0, 0.2] (a fraction of the voxel edge)",
                self.margin
            )));
        }
        if !(self.smooth_step > 0.0 && self.smooth_step <= 1.0) {
            return Err(Error::BadOption(format!(
                "smoothing step {} must be in (0, 1]",
                self.smooth_step
            )));
        }
        if let Some(n) = self.resolution {
            if !(1..=4096).contains(&n) {
                return Err(Error::BadOption(format!(
                    "resolution {n} must be in 1..=4096"
                )));
            }
        }
        if self.quads && (self.target_vertices.is_some() || self.target_faces.is_some()) {
            return Err(Error::BadOption(
                "quads are the voxel faces; a simplified cage is made of triangles".into(),
            ));
        }
        if self.target_vertices.is_some() && self.target_faces.is_some() {
            return Err(Error::BadOption(
                "give a target vertex count or a target face count, not both".into(),
            ));
        }
        if let Some(n) = self.target_vertices {
            if n < 4 {
                return Err(Error::BadOption(format!(
                    "target of {n} vertices: a closed cage needs at least 4"
                )));
            }
        }
        if let Some(n) = self.target_faces {
            if n < 4 || n % 2 == 1 {
                return Err(Error::BadOption(format!(
                    "target of {n} faces: a closed triangle cage has an even number, at least 4"
                )));
            }
        }
        if let Some(f) = self.sparse_factor {
            if !(f > 0.0 && f.is_finite()) {
                return Err(Error::BadOption(format!(
                    "sparse factor {f} must be positive"
                )));
            }
        }
        Ok(())
    }
}

/// Seconds spent in each stage (summed over the resolutions tried).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Input facts and the mesh index (hierarchy, parts).
    pub prepare: f64,
    /// PCA frame.
    pub frame: f64,
    /// Feature voxels.
    pub voxelize: f64,
    /// Flood fill.
    pub fill: f64,
    /// Voxel attaching.
    pub repair_edges: f64,
    /// Surface extraction.
    pub extract: f64,
    /// Vertex split.
    pub repair_vertices: f64,
    /// Topology comparison.
    pub topology: f64,
    /// Smoothing.
    pub smooth: f64,
    /// Simplification to the target.
    pub simplify: f64,
    /// Final validity check.
    pub check: f64,
    /// Everything.
    pub total: f64,
}

/// Genus of one cage component against the mesh parts it holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ComponentTopology {
    /// Genus of the cage component.
    pub cage_genus: Option<i64>,
    /// Sum of the genera of the mesh parts inside it, when all are known.
    pub mesh_genus: Option<i64>,
    /// Mesh parts inside it.
    pub mesh_parts: usize,
    /// Whether the two agree (true when the mesh genus is unknown).
    pub matches: bool,
}

/// The run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CageReport {
    /// Facts of the input mesh.
    pub input: MeshFacts,
    /// The options used.
    pub options: CageOptions,
    /// Resolutions tried, in order; the last is the one used.
    pub resolutions_tried: Vec<usize>,
    /// Resolution used.
    pub resolution: usize,
    /// Grid dimensions, padding included.
    pub grid: [usize; 3],
    /// Voxel edge length.
    pub voxel_size: f64,
    /// Absolute margin.
    pub margin: f64,
    /// Voxel counts by kind (after repair).
    pub voxels: VoxelCounts,
    /// Outer voxels attached to fix non-manifold edges.
    pub attached_voxels: usize,
    /// Vertex copies made to fix non-manifold vertices.
    pub split_vertices: usize,
    /// Cage vertices.
    pub cage_vertices: usize,
    /// Cage triangles.
    pub cage_faces: usize,
    /// Cage quads, when kept.
    pub cage_quads: Option<usize>,
    /// Per cage component.
    pub topology: Vec<ComponentTopology>,
    /// Every component's genus matches.
    pub topology_matches: bool,
    /// What the smoothing did.
    pub smoothing: SmoothStats,
    /// The checker's report on the returned cage.
    pub check: CheckReport,
    /// Stage times.
    pub seconds: Timings,
    /// Achieved sparse factor `V_c / V_d`.
    pub sparse_factor: f64,
    /// The simplification, when a target was given: its statistics and the vertex count of the
    /// fine cage it started from.
    pub simplification: Option<SimplifyReport>,
}

/// What the simplification to a target did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimplifyReport {
    /// The target vertex count.
    pub target_vertices: usize,
    /// Vertices of the fine cage the simplification started from.
    pub start_vertices: usize,
    /// The collapses and the tightening.
    pub stats: SimplifyStats,
}

/// A cage and how it was made.
#[derive(Clone, Debug)]
pub struct Cage {
    /// The cage as triangles, outward.
    pub mesh: TriMesh,
    /// The quads the triangles were split from (`(a, b, c, d)` -> `(a, b, c)`, `(a, c, d)`),
    /// when asked for.
    pub quads: Option<Vec<[u32; 4]>>,
    /// The report.
    pub report: CageReport,
}

/// Checks indices and coordinates of an input mesh.
pub fn validate_mesh(mesh: &TriMesh) -> Result<(), Error> {
    if mesh.triangles.is_empty() {
        return Err(Error::NoFaces);
    }
    let n = mesh.positions.len();
    for (f, t) in mesh.triangles.iter().enumerate() {
        for &v in t {
            if v as usize >= n {
                return Err(Error::BadIndex {
                    face: f,
                    vertex: v,
                    count: n,
                });
            }
        }
    }
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(Error::NonFinite(i));
    }
    // Areas, volumes and orientation determinants take squares and cubes of coordinate
    // differences; keep them far from overflow and underflow.
    let b = mesh.bounds();
    let extent = (b.max - b.min).max_element();
    let magnitude = b.min.abs().max(b.max.abs()).max_element();
    if magnitude > 1e60 || (extent > 0.0 && extent < 1e-60) {
        return Err(Error::OutOfRange { extent, magnitude });
    }
    Ok(())
}

/// Builds a cage for `mesh`.
pub fn cage(mesh: &TriMesh, opts: &CageOptions) -> Result<Cage, Error> {
    cage_with_progress(mesh, opts, &|_| {})
}

/// [`cage`], calling `progress` with the name of each stage as it starts.
pub fn cage_with_progress(
    mesh: &TriMesh,
    opts: &CageOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Cage, Error> {
    let mut all = run(mesh, opts, &[], progress)?;
    all.pop()
        .ok_or_else(|| Error::Bug("the pipeline returned no cage".into()))
}

/// Cages with each of `targets` vertices, from one fine cage simplified in turn (the paper's
/// multi-resolution property, at exact counts); in decreasing order of size. `opts` gives
/// everything else (its own target, if any, is ignored).
pub fn cage_sequence(
    mesh: &TriMesh,
    opts: &CageOptions,
    targets: &[usize],
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Vec<Cage>, Error> {
    if targets.is_empty() || targets.iter().any(|&t| t < 4) {
        return Err(Error::BadOption(
            "target vertex counts must be given and each at least 4".into(),
        ));
    }
    let mut o = *opts;
    o.target_vertices = None;
    o.target_faces = None;
    run(mesh, &o, targets, progress)
}

/// Voxel cages of the fine resolution needed for a simplification to `target` vertices have
/// about this many times more vertices. A fine start keeps thin parts apart (the horse's front
/// legs share one hull from resolution 41). At 250 vertices, with the simplification's present
/// constants, the five README volume ratios sum to 5.36 at 100 (resolution 92) and 5.40 at 80.
/// With the reach growing by 5% and a trust radius of 0.2 they summed to 5.52 at 20, 5.45 at
/// 60 and 5.42 at 80, and the kitten and the horse were looser at 120 than at 80.
const FINE_FACTOR: f64 = 100.0;

/// Highest resolution a target's fine start takes: beyond it a start costs more than it gains
/// (a 1000-vertex horse from resolution 96 takes half a minute).
const FINE_MAX_RESOLUTION: usize = 96;

fn run(
    mesh: &TriMesh,
    opts: &CageOptions,
    sequence: &[usize],
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Vec<Cage>, Error> {
    let t_all = Instant::now();
    opts.validate()?;
    validate_mesh(mesh)?;
    let mut tm = Timings::default();
    let clock = Instant::now();
    progress("prepare");
    let (index, input) = MeshIndex::with_facts(mesh);
    tm.prepare = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    progress("frame");
    let fr = frame(mesh, opts.frame).ok_or(Error::AllDegenerate)?;
    tm.frame = clock.elapsed().as_secs_f64();

    let largest_target = largest_target(opts, sequence);
    let wants_target = largest_target > 0;
    let first = opts.resolution.unwrap_or_else(|| match opts.sparse_factor {
        Some(f) => resolution_from_sparse_factor(input.referenced_vertices, f),
        None if wants_target => {
            // A voxel cage has about 3 n^2 vertices; start well above the target.
            let n = (FINE_FACTOR * largest_target as f64 / 3.0).sqrt().ceil() as usize;
            n.clamp(DEFAULT_RESOLUTION, FINE_MAX_RESOLUTION)
        }
        None => DEFAULT_RESOLUTION,
    });
    // A fine start chosen for a target may resolve what a coarse one closes: the holes of an
    // open scan let the fill into the inside, and the cage wraps both sides of the surface, one
    // handle per hole after the first. When no resolution from the start up matches the mesh's
    // genus, coarser starts are searched below it.
    let descend = opts.homeomorphic && wants_target && opts.resolution.is_none();
    let mut start = first;
    let mut ceiling = opts.max_resolution.max(start);
    let mut tried = Vec::new();
    loop {
        let search_range = Range {
            start,
            ceiling,
            give_up: descend && start > DEFAULT_RESOLUTION,
        };
        let result = search(
            mesh,
            &index,
            &input,
            &fr,
            search_range,
            opts,
            sequence,
            &mut tm,
            &mut tried,
            t_all,
            progress,
        );
        match result {
            Ok(Some(cages)) => return Ok(cages),
            Ok(None) => {
                ceiling = start - 1;
                start = (start * 2 / 3).max(DEFAULT_RESOLUTION);
            }
            // A fine grid can split the mesh's parts into more cage components than a small
            // target leaves room for; a coarser start merges them. Only when the resolution
            // was not asked for.
            Err(Error::Simplify(_)) if opts.resolution.is_none() && start > 8 => {
                start = (start * 2 / 3).max(8);
            }
            Err(e) => return Err(e),
        }
    }
}

/// Resolutions a search may try: up from `start` to `ceiling` (further only for a target's
/// vertex count). With `give_up`, a search whose cages never match the mesh's genus returns
/// nothing rather than the last of them.
#[derive(Clone, Copy)]
struct Range {
    start: usize,
    ceiling: usize,
    give_up: bool,
}

/// The largest vertex count asked for (a face target counted as vertices of a sphere), or 0.
fn largest_target(opts: &CageOptions, sequence: &[usize]) -> usize {
    sequence
        .iter()
        .copied()
        .max()
        .or(opts.target_vertices)
        .or(opts.target_faces.map(|f| f / 2 + 2))
        .unwrap_or(0)
}

/// Raises the resolution from `range.start` until the voxel cage is big enough for the targets
/// and, in homeomorphic mode, of the right genus; then finishes it. `None` when `range.give_up`
/// and no cage up to the ceiling had the mesh's genus.
#[allow(clippy::too_many_arguments)]
fn search(
    mesh: &TriMesh,
    index: &MeshIndex,
    input: &MeshFacts,
    fr: &Frame,
    range: Range,
    opts: &CageOptions,
    sequence: &[usize],
    tm: &mut Timings,
    tried: &mut Vec<usize>,
    t_all: Instant,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Option<Vec<Cage>>, Error> {
    let mut n = range.start;
    let largest_target = largest_target(opts, sequence);
    let wants_target = largest_target > 0;
    loop {
        tried.push(n);
        let attempt = voxel_cage(mesh, index, input, fr, n, opts, tm, progress)?;
        let big_enough = !wants_target || attempt.positions.len() >= largest_target;
        if range.give_up && opts.homeomorphic && !attempt.matches && n >= range.ceiling {
            return Ok(None);
        }
        let topology_done = !opts.homeomorphic || attempt.matches || n >= range.ceiling;
        if big_enough && topology_done {
            let ctx = Finish {
                mesh,
                index,
                input: input.clone(),
                opts,
                tried: tried.clone(),
                t_all,
                progress,
            };
            return ctx.finish(attempt, *tm, sequence).map(Some);
        }
        if !big_enough && n >= 1024 {
            return Err(Error::BadOption(format!(
                "a target of {largest_target} vertices is more than a voxel cage at resolution {n} has ({})",
                attempt.positions.len()
            )));
        }
        // The paper raises the resolution step by step; a fifth more each time keeps the number
        // of tries logarithmic in the resolution reached. The homeomorphic search stops at the
        // highest resolution asked; a target that needs more vertices may go past it.
        let step = (n / 5).max(1);
        n = if big_enough {
            (n + step).min(range.ceiling)
        } else {
            n + step
        };
    }
}

/// A voxel cage before smoothing.
struct Attempt {
    grid: Grid,
    surface: QuadSurface,
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    voxels: VoxelCounts,
    attached: usize,
    split: usize,
    topology: Vec<ComponentTopology>,
    matches: bool,
}

#[allow(clippy::too_many_arguments)]
fn voxel_cage(
    mesh: &TriMesh,
    index: &MeshIndex,
    input: &MeshFacts,
    fr: &Frame,
    n: usize,
    opts: &CageOptions,
    tm: &mut Timings,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Attempt, Error> {
    let clock = Instant::now();
    progress("voxelize");
    // Voxels are dilated by twice the margin: the vertex split may take one half of the
    // difference and the final gap keeps the margin with room to spare.
    let grid = Grid::new(fr, n, 2.0 * opts.margin);
    if grid.len() > MAX_VOXELS {
        return Err(Error::TooFine(n, grid.len(), MAX_VOXELS));
    }
    // Every decision about the gap rounds at a few ulps of the coordinates; the margin must be
    // dozens of them (1e-14 of the magnitude is about 45), or the cage cannot be told apart
    // from the mesh.
    let magnitude = index
        .bounds
        .min
        .abs()
        .max(index.bounds.max.abs())
        .max_element();
    let margin = opts.margin * grid.voxel;
    if margin < 1e-14 * magnitude {
        return Err(Error::TooSmallForPosition { margin, magnitude });
    }
    let mut field = mark_features(mesh, &grid);
    tm.voxelize += clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    field.flood_fill();
    tm.fill += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    progress("repair");
    let attached = attach_nonmanifold_edges(&mut field);
    tm.repair_edges += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    progress("extract");
    let mut surface = extract(&field);
    tm.extract += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let split = split_nonmanifold_vertices(&mut surface, 0.5 * opts.margin * grid.voxel);
    tm.repair_vertices += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    progress("topology");
    let positions: Vec<DVec3> = surface.positions.iter().map(|&q| fr.to_world(q)).collect();
    let triangles = surface.triangles();
    let cage_mesh = TriMesh::new(
        positions.iter().map(|p| p.to_array()).collect(),
        triangles.clone(),
    );
    let topology = compare_topology(&cage_mesh, index, input);
    let matches = topology.iter().all(|c| c.matches);
    tm.topology += clock.elapsed().as_secs_f64();
    Ok(Attempt {
        grid,
        voxels: field.counts(),
        surface,
        positions,
        triangles,
        attached,
        split,
        topology,
        matches,
    })
}

/// Per cage component: its genus, and the summed genus of the mesh parts inside it.
pub fn compare_topology(
    cage: &TriMesh,
    index: &MeshIndex,
    input: &MeshFacts,
) -> Vec<ComponentTopology> {
    let cf = facts(cage);
    let (ncomp, face_comp) = face_components(cage);
    // Each component with its own vertices only, so the split is linear in the cage size.
    let mut parts: Vec<TriMesh> = vec![TriMesh::default(); ncomp];
    let mut local = vec![u32::MAX; cage.positions.len()];
    for (t, &c) in cage.triangles.iter().zip(&face_comp) {
        let part = &mut parts[c as usize];
        let tri = t.map(|i| {
            if local[i as usize] == u32::MAX {
                local[i as usize] = part.positions.len() as u32;
                part.positions.push(cage.positions[i as usize]);
            }
            local[i as usize]
        });
        part.triangles.push(tri);
    }
    let winds: Vec<WindingIndex> = parts.iter().map(WindingIndex::new).collect();
    let mut held: Vec<Vec<usize>> = vec![Vec::new(); ncomp];
    for (m, &r) in index.representatives.iter().enumerate() {
        if let Some(c) = winds.iter().position(|w| w.inside(r)) {
            held[c].push(m);
        }
    }
    (0..ncomp)
        .map(|c| {
            let cage_genus = cf.per_component[c].genus;
            let mesh_genus: Option<i64> = held[c]
                .iter()
                .map(|&m| input.per_component.get(m).and_then(|p| p.genus))
                .sum();
            let matches = match (cage_genus, mesh_genus) {
                (Some(a), Some(b)) => a == b,
                (None, _) => false,
                (_, None) => true,
            };
            ComponentTopology {
                cage_genus,
                mesh_genus,
                mesh_parts: held[c].len(),
                matches,
            }
        })
        .collect()
}

/// What finishing a cage needs besides the voxel cage.
struct Finish<'a> {
    mesh: &'a TriMesh,
    index: &'a MeshIndex,
    input: MeshFacts,
    opts: &'a CageOptions,
    tried: Vec<usize>,
    t_all: Instant,
    progress: &'a (dyn Fn(&str) + Sync),
}

impl Finish<'_> {
    fn finish(
        self,
        mut at: Attempt,
        mut tm: Timings,
        sequence: &[usize],
    ) -> Result<Vec<Cage>, Error> {
        let opts = self.opts;
        let margin = opts.margin * at.grid.voxel;
        let clock = Instant::now();
        (self.progress)("smooth");
        let sopts = SmoothOptions {
            iterations: opts.smooth_iterations,
            step: opts.smooth_step,
            margin,
            tolerance: 1e-4 * at.grid.voxel,
            clearance_cap: at.grid.voxel,
        };
        let smoothing = smooth(&mut at.positions, &at.triangles, self.index, &sopts);
        tm.smooth = clock.elapsed().as_secs_f64();

        // The targets, largest first; none means the smoothed voxel cage itself.
        let mut targets: Vec<usize> = sequence.to_vec();
        if let Some(t) = opts.target_vertices {
            targets.push(t);
        }
        if let Some(f) = opts.target_faces {
            // Closed triangle meshes: F = 2V - 4c + 4g, per component summed.
            let cf = facts(&TriMesh::new(
                at.positions.iter().map(|p| p.to_array()).collect(),
                at.triangles.clone(),
            ));
            let g: i64 = cf.per_component.iter().filter_map(|p| p.genus).sum();
            let v = (f as i64 + 4 * cf.components as i64 - 4 * g) / 2;
            if v < 4 {
                return Err(Error::BadOption(format!(
                    "target of {f} faces is too few for a cage with {} components of total genus {g}",
                    cf.components
                )));
            }
            targets.push(v as usize);
        }
        targets.sort_unstable_by(|a, b| b.cmp(a));
        targets.dedup();

        let mut snapshots: Vec<(usize, Vec<DVec3>, Vec<[u32; 3]>)> = Vec::new();
        let mut simp_stats = None;
        let start_vertices = at.positions.len();
        if !targets.is_empty() {
            let clock = Instant::now();
            (self.progress)("simplify");
            let st = simplify(
                &at.positions,
                &at.triangles,
                self.index,
                margin,
                &targets,
                |t, p, f| snapshots.push((t, p, f)),
            )?;
            simp_stats = Some(st);
            tm.simplify = clock.elapsed().as_secs_f64();
        } else {
            snapshots.push((
                0,
                std::mem::take(&mut at.positions),
                std::mem::take(&mut at.triangles),
            ));
        }

        let mut out = Vec::new();
        for (target, positions, triangles) in snapshots {
            let clock = Instant::now();
            (self.progress)("check");
            let cage_mesh =
                TriMesh::new(positions.iter().map(|p| p.to_array()).collect(), triangles);
            let report = check_prepared(
                self.mesh,
                self.index,
                Some(&self.input),
                &cage_mesh,
                &CheckOptions::default().with_margin(margin).with_hull(false),
            );
            tm.check += clock.elapsed().as_secs_f64();
            if !report.valid {
                return Err(Error::Bug(format!(
                    "the cage at resolution {} failed the validity check: {}",
                    at.grid.dims[0],
                    report.reasons.join("; ")
                )));
            }
            tm.total = self.t_all.elapsed().as_secs_f64();
            let resolution = *self.tried.last().unwrap_or(&0);
            let cage_vertices = cage_mesh.positions.len();
            let keep_quads = opts.quads && target == 0;
            let topology = if target > 0 {
                compare_topology(&cage_mesh, self.index, &self.input)
            } else {
                at.topology.clone()
            };
            out.push(Cage {
                report: CageReport {
                    sparse_factor: cage_vertices as f64
                        / self.input.referenced_vertices.max(1) as f64,
                    input: self.input.clone(),
                    options: *opts,
                    resolutions_tried: self.tried.clone(),
                    resolution,
                    grid: at.grid.dims,
                    voxel_size: at.grid.voxel,
                    margin,
                    voxels: at.voxels,
                    attached_voxels: at.attached,
                    split_vertices: at.split,
                    cage_vertices,
                    cage_faces: cage_mesh.triangles.len(),
                    cage_quads: keep_quads.then_some(at.surface.quads.len()),
                    topology_matches: topology.iter().all(|c| c.matches),
                    topology,
                    smoothing,
                    check: report,
                    seconds: tm,
                    simplification: simp_stats.map(|stats| SimplifyReport {
                        target_vertices: target,
                        start_vertices,
                        stats,
                    }),
                },
                quads: keep_quads.then(|| at.surface.quads.clone()),
                mesh: cage_mesh,
            });
        }
        Ok(out)
    }
}
