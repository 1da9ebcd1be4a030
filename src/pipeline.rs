//! The whole pipeline: a mesh in, a valid cage out (`docs/METHOD.md`, stages 1 to 7).
//!
//! In: a [`TriMesh`] and [`CageOptions`]. Out: a [`Cage`] (triangles, and the quads they came
//! from while the cage is still a voxel surface) with a [`CageReport`] of every stage, or an
//! [`Error`]. The cage has passed [`check`](crate::check) before it is returned; a cage that
//! fails is never returned (that would be a bug, reported as [`Error::Bug`]).

use crate::check::{check, check_prepared, CheckOptions, CheckReport};
use crate::extract::{extract, QuadSurface};
use crate::frame::{frame, Frame, FrameKind};
use crate::genus::{
    closed_tunnels, compare_topology, opening_width, ClosedTunnels, ComponentTopology, Holding,
    Limit, Required, Shortfall, TunnelReport,
};
use crate::mesh::MeshIndex;
use crate::mesh::{enclosed_volume, facts, MeshFacts, NormalWeights, TriMesh};
use crate::offset::{offset_cage, OffsetPlan};
use crate::repair::{attach_nonmanifold_edges, split_nonmanifold_vertices};
use crate::simplify::{simplify_within, SimplifyError, SimplifyStats, Within, FIRST_REACH};
use crate::smooth::{smooth, SmoothOptions, SmoothStats};
use crate::tunnels::{locate_closed_tunnels, refinement_sites, LocatedTunnel};
use crate::voxel::{mark_features, resolution_from_sparse_factor, Grid, Slab, VoxelCounts};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::time::Instant;

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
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
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// The vertex.
        vertex: usize,
    },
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
    /// An option is out of range, or two options exclude each other.
    #[error("invalid option {option}: {reason}")]
    BadOption {
        /// The option's name, as a field of [`CageOptions`] (`margin`, `resolution`, `target`, ...).
        option: &'static str,
        /// What is wrong with it.
        reason: String,
    },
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
    #[error("resolution {resolution} would need {voxels} voxels, more than the limit of {limit}")]
    TooFine {
        /// The resolution asked for or reached.
        resolution: usize,
        /// Voxels its grid would have.
        voxels: usize,
        /// The most the pipeline allocates ([`MAX_VOXELS`]).
        limit: usize,
    },
    /// No valid simplification reaches the target.
    #[error("{source}")]
    Simplify {
        /// What the simplification met.
        #[from]
        source: crate::simplify::SimplifyError,
    },
    /// The progress callback asked to stop.
    #[error("cancelled")]
    Cancelled,
    /// Something that should not happen; please report it with the input.
    #[error("internal error (this is a bug, please report it with the input mesh): {message}")]
    Bug {
        /// What went wrong.
        message: String,
    },
}

impl Error {
    /// A bad option, named as in [`CageOptions`].
    fn option(option: &'static str, reason: impl Into<String>) -> Error {
        Error::BadOption {
            option,
            reason: reason.into(),
        }
    }

    /// Whether the error is about the input mesh (as opposed to the options, a cancellation or
    /// a bug).
    pub fn is_bad_mesh(&self) -> bool {
        matches!(
            self,
            Error::NoFaces
                | Error::AllDegenerate
                | Error::BadIndex { .. }
                | Error::NonFinite { .. }
                | Error::OutOfRange { .. }
                | Error::TooSmallForPosition { .. }
        )
    }
}

/// How fine the voxel grid is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Resolution {
    /// The paper's 16 voxels across the mesh's longest extent, or, with a target, a grid fine
    /// enough for it (about 100 times its vertices).
    #[default]
    Auto,
    /// This many voxels across the mesh's longest extent (1 to 4096); in homeomorphic mode, where
    /// the genus search starts.
    Voxels(usize),
    /// The paper's sparse factor `sF = V_c / V_d`: `n ~ sqrt(V_d sF / 6)` (positive).
    SparseFactor(f64),
}

/// A size to simplify the cage to, exactly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Target {
    /// This many vertices (at least 4).
    Vertices(usize),
    /// This many triangles (even, at least 4); converted to vertices with Euler's formula and
    /// the cage's genus.
    Faces(usize),
}

/// Options of [`cage`] and [`cages`]. Build them from [`CageOptions::default`] with the `with_*`
/// methods, or deserialize them (every field is optional there; unknown fields are refused).
///
/// ```
/// use cagegen::{CageOptions, Resolution, Target};
/// let opts = CageOptions::default().with_homeomorphic(true).with_target_vertices(250);
/// assert_eq!(opts.targets, vec![Target::Vertices(250)]);
/// let json: CageOptions = serde_json::from_str(r#"{"resolution": {"voxels": 24}}"#).unwrap();
/// assert_eq!(json.resolution, Resolution::Voxels(24));
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct CageOptions {
    /// How fine the voxel grid is. Default value: [`Resolution::Auto`].
    pub resolution: Resolution,
    /// Grid orientation. Default value: [`FrameKind::Pca`].
    pub frame: FrameKind,
    /// Smallest gap between cage and mesh, as a fraction of the voxel edge, in (0, 0.2].
    /// Default value: `None`, which is [`DEFAULT_MARGIN`] (0.05), or [`OFFSET_MARGIN`] (0.02)
    /// when the cages start from the mesh offset and the largest target's fine start is capped
    /// (above about 280 vertices; every target of the run keeps it): those cages lie near the
    /// mesh everywhere, and at 1000 vertices the larger gap cost 0.005 to 0.027 of volume
    /// ratio (BENCHMARKS.md, session 12). Where 0.02 is below what the coordinates resolve,
    /// 0.05.
    pub margin: Option<f64>,
    /// Smoothing iterations; 0 keeps the voxel surface. Default value: 20.
    pub smooth_iterations: usize,
    /// Smoothing step in (0, 1]. Default value: 0.5.
    pub smooth_step: f64,
    /// Raise the resolution until every cage component has the genus of the mesh parts inside
    /// it (for open and non-manifold parts, the genus of the closed voxel solid at the coarse
    /// resolution; see [`GenusSource`](crate::GenusSource)). `false` gives the paper's plain voxel cage at the
    /// resolution asked for. Default value: true.
    pub homeomorphic: bool,
    /// The narrowest tunnel the homeomorphic search must open, as a fraction of the diagonal of
    /// the mesh's box in its frame (principal axes, so that turning the mesh changes nothing),
    /// in [0, 1]: the search goes no finer than the resolution whose
    /// cells open every tunnel this wide, and reports the narrower tunnels it leaves closed
    /// ([`TunnelReport`]). 0 asks for every tunnel up to `max_resolution`. Default value:
    /// 0.005 (half a percent).
    pub min_tunnel: f64,
    /// Highest resolution the homeomorphic search may reach, as voxels across the mesh's
    /// longest extent: the uniform search stops earlier when its grid would pass the voxel
    /// budget, a local refinement ([`LocalRefinement`]) may reach it. Default value:
    /// [`DEFAULT_MAX_RESOLUTION`] (1024).
    pub max_resolution: usize,
    /// Keep the voxel quads (for Catmull-Clark users) next to the triangles; not with a target.
    /// Default value: false.
    pub quads: bool,
    /// Sizes to simplify to, each exactly (edge collapses that keep the cage valid, then a
    /// tightening toward the mesh). Several make one cage each, all from one fine cage, largest
    /// first. Default value: none (the smoothed voxel cage).
    pub targets: Vec<Target>,
    /// With several targets, make each coarser cage strictly enclose the next finer one (and so
    /// the mesh): the finest is made from the mesh, each coarser one is the cage of the one
    /// before, and every one is checked against the mesh too. Multigrid simulation and
    /// multi-resolution deformation need such a sequence. Default value: false (all from one
    /// fine cage, each tight on the mesh but not nested).
    pub nested: bool,
}

/// The margin, in voxel edges, when none is asked for ([`CageOptions::margin`]).
pub const DEFAULT_MARGIN: f64 = 0.05;
/// The margin, in voxel edges of the capped fine start, of a target's cages started from the
/// mesh offset when none is asked for ([`CageOptions::margin`]).
pub const OFFSET_MARGIN: f64 = 0.02;
/// Resolution used when none is asked for: the paper's 16^3 grid.
pub const DEFAULT_RESOLUTION: usize = 16;
/// Largest grid, in voxels, the pipeline will allocate.
pub const MAX_VOXELS: usize = 1 << 28;
/// Default [`CageOptions::min_tunnel`]: half a percent of the bounding-box diagonal.
pub const DEFAULT_MIN_TUNNEL: f64 = 0.005;
/// Default [`CageOptions::max_resolution`].
pub const DEFAULT_MAX_RESOLUTION: usize = 1024;
/// Largest grid the homeomorphic search climbs to on its own (about 130 MB of voxel state).
const SEARCH_VOXELS: usize = 1 << 26;
/// The finest uniform grid the homeomorphic search climbs to (the default `max_resolution`
/// before local refinement); finer cells come only from a local refinement.
const UNIFORM_MAX_RESOLUTION: usize = 512;
/// The resolution from which the homeomorphic search refines the grid only across the
/// tunnels it closes, rather than everywhere (below it a uniform step is cheap).
const LOCAL_FROM: usize = 64;
/// Most rounds of local refinement (each locates the tunnels still closed and splits the
/// cells across them).
const LOCAL_ROUNDS: usize = 4;

impl Default for CageOptions {
    fn default() -> Self {
        CageOptions {
            resolution: Resolution::Auto,
            frame: FrameKind::Pca,
            margin: None,
            smooth_iterations: 20,
            smooth_step: 0.5,
            homeomorphic: true,
            min_tunnel: DEFAULT_MIN_TUNNEL,
            max_resolution: DEFAULT_MAX_RESOLUTION,
            quads: false,
            targets: Vec::new(),
            nested: false,
        }
    }
}

impl CageOptions {
    /// With each coarser cage enclosing the next finer one ([`CageOptions::nested`]).
    ///
    /// ```
    /// use cagegen::{cages, check, CageOptions, CheckOptions, TriMesh};
    /// let mesh = TriMesh::new(
    ///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    /// );
    /// let opts = CageOptions::default()
    ///     .with_target_vertices(40)
    ///     .with_target_vertices(12)
    ///     .with_nested(true);
    /// let out = cages(&mesh, &opts, &|_| std::ops::ControlFlow::Continue(()))?;
    /// let (fine, coarse) = (&out[0].mesh, &out[1].mesh);
    /// assert_eq!((fine.positions.len(), coarse.positions.len()), (40, 12));
    /// // The coarse cage holds the fine one, and so the mesh.
    /// assert!(check(fine, coarse, &CheckOptions::default()).valid);
    /// assert!(out[1].report.nesting.as_ref().is_some_and(|n| n.valid));
    /// # Ok::<(), cagegen::Error>(())
    /// ```
    pub fn with_nested(mut self, on: bool) -> Self {
        self.nested = on;
        self
    }

    /// With `n` voxels across the longest extent.
    pub fn with_resolution(mut self, n: usize) -> Self {
        self.resolution = Resolution::Voxels(n);
        self
    }
    /// With the resolution from the paper's sparse factor.
    pub fn with_sparse_factor(mut self, f: f64) -> Self {
        self.resolution = Resolution::SparseFactor(f);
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
        self.margin = Some(m);
        self
    }
    /// The margin of the voxel route, in voxel edges: the one asked for, or
    /// [`DEFAULT_MARGIN`].
    fn voxel_margin(&self) -> f64 {
        self.margin.unwrap_or(DEFAULT_MARGIN)
    }
    /// With a number of smoothing iterations.
    pub fn with_smooth_iterations(mut self, n: usize) -> Self {
        self.smooth_iterations = n;
        self
    }
    /// With a smoothing step.
    pub fn with_smooth_step(mut self, step: f64) -> Self {
        self.smooth_step = step;
        self
    }
    /// With quads kept.
    pub fn with_quads(mut self, q: bool) -> Self {
        self.quads = q;
        self
    }
    /// With one more target: exactly `n` vertices.
    pub fn with_target_vertices(mut self, n: usize) -> Self {
        self.targets.push(Target::Vertices(n));
        self
    }
    /// With one more target: exactly `n` triangles.
    pub fn with_target_faces(mut self, n: usize) -> Self {
        self.targets.push(Target::Faces(n));
        self
    }
    /// With these targets instead of any given before.
    pub fn with_targets(mut self, targets: impl IntoIterator<Item = Target>) -> Self {
        self.targets = targets.into_iter().collect();
        self
    }
    /// With a highest resolution for the homeomorphic search.
    pub fn with_max_resolution(mut self, n: usize) -> Self {
        self.max_resolution = n;
        self
    }
    /// With the narrowest tunnel the homeomorphic search must open (a fraction of the diagonal
    /// of the mesh's box in its frame).
    pub fn with_min_tunnel(mut self, fraction: f64) -> Self {
        self.min_tunnel = fraction;
        self
    }

    /// Checks every option's range; the error names the option.
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(m) = self.margin.filter(|m| !(*m > 0.0 && *m <= 0.2)) {
            return Err(Error::option(
                "margin",
                format!("{m} must be in (0, 0.2] (a fraction of the voxel edge)"),
            ));
        }
        if !(self.smooth_step > 0.0 && self.smooth_step <= 1.0) {
            return Err(Error::option(
                "smooth_step",
                format!("{} must be in (0, 1]", self.smooth_step),
            ));
        }
        match self.resolution {
            Resolution::Voxels(n) if !(1..=4096).contains(&n) => {
                return Err(Error::option(
                    "resolution",
                    format!("{n} must be in 1..=4096"),
                ));
            }
            Resolution::SparseFactor(f) if !(f > 0.0 && f.is_finite()) => {
                return Err(Error::option(
                    "sparse_factor",
                    format!("{f} must be positive"),
                ));
            }
            _ => {}
        }
        if !(0.0..=1.0).contains(&self.min_tunnel) {
            return Err(Error::option(
                "min_tunnel",
                format!(
                    "{} must be in [0, 1] (a fraction of the mesh box's diagonal)",
                    self.min_tunnel
                ),
            ));
        }
        if self.max_resolution == 0 {
            return Err(Error::option("max_resolution", "must be at least 1"));
        }
        if self.quads && !self.targets.is_empty() {
            return Err(Error::option(
                "quads",
                "quads are the voxel faces; a simplified cage is made of triangles",
            ));
        }
        for t in &self.targets {
            match *t {
                Target::Vertices(n) if n < 4 => {
                    return Err(Error::option(
                        "target_vertices",
                        format!("a target of {n} vertices: a closed cage needs at least 4"),
                    ));
                }
                Target::Faces(n) if n < 4 || n % 2 == 1 => {
                    return Err(Error::option(
                        "target_faces",
                        format!(
                            "a target of {n} faces: a closed triangle cage has an even number, at least 4"
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// A stage of the pipeline, as reported to a progress callback.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Stage {
    /// Input facts and the mesh's hierarchy.
    Prepare,
    /// The PCA frame.
    Frame,
    /// Feature voxels and the flood fill.
    Voxelize,
    /// Voxel attaching.
    Repair,
    /// Surface extraction and the vertex split.
    Extract,
    /// Genus comparison.
    Topology,
    /// The mesh pushed out along its normals, tried as a target's start ([`Stage::name`]
    /// "offset").
    Offset,
    /// The constrained curvature flow.
    Smooth,
    /// Edge collapses, tightening and descent toward a target.
    Simplify,
    /// The exact validity check of a finished cage.
    Check,
}

impl Stage {
    /// The stage's name, as in the report's `seconds`.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Prepare => "prepare",
            Stage::Frame => "frame",
            Stage::Voxelize => "voxelize",
            Stage::Repair => "repair",
            Stage::Extract => "extract",
            Stage::Topology => "topology",
            Stage::Offset => "offset",
            Stage::Smooth => "smooth",
            Stage::Simplify => "simplify",
            Stage::Check => "check",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a run is, as told to a progress callback.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Progress {
    /// The stage starting or under way.
    pub stage: Stage,
    /// The voxel resolution being worked on.
    pub resolution: usize,
    /// Within a stage that knows it (the simplification's vertices so far), a fraction in
    /// [0, 1]; otherwise `None`.
    pub fraction: Option<f64>,
}

/// A progress callback: told where the run is, it returns [`ControlFlow::Break`] to cancel the
/// run (which then ends with [`Error::Cancelled`] at the next stage or simplification step).
/// It may be called from the pipeline's worker threads, hence `Sync`.
pub type ProgressFn<'a> = dyn Fn(&Progress) -> ControlFlow<()> + Sync + 'a;

/// Seconds spent in each stage (summed over the resolutions tried).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[non_exhaustive]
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
    /// The offset start's validity checks (zero when it was not tried).
    pub offset: f64,
    /// Smoothing.
    pub smooth: f64,
    /// Simplification to the target.
    pub simplify: f64,
    /// Final validity check.
    pub check: f64,
    /// Everything.
    pub total: f64,
}

/// The run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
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
    /// The margin in edges of the finest voxel (`margin / voxel_size`): the one asked for, or
    /// the route's ([`DEFAULT_MARGIN`], [`OFFSET_MARGIN`]).
    pub margin_voxels: f64,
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
    /// The mesh's tunnels the cage leaves closed, where, and why.
    pub tunnels: TunnelReport,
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
    /// What became of the offset start.
    pub offset_start: OffsetStart,
    /// In a nested sequence, every cage but the finest: how it holds the next finer cage.
    pub nesting: Option<NestingReport>,
    /// When the homeomorphic search refined its grid only across the tunnels it closed: how.
    pub local_refinement: Option<LocalRefinement>,
}

/// What the local refinement of a homeomorphic search did ([`CageReport::local_refinement`]).
///
/// From resolution 64 on, when the voxel cage closes some of the mesh's tunnels and they are
/// found one by one (`crate::tunnels`), the search splits the cells only in slabs through each
/// tunnel, along the axes its gap runs, until the cells are narrow enough to open it or reach
/// the finest edge allowed (`min_tunnel`, at most `max_resolution` across the mesh). The grid
/// stays a tensor-product grid, so the voxels grow with the slabs' widths, not with the cube of
/// the finest resolution.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct LocalRefinement {
    /// Rounds run up to the cage kept.
    pub rounds: usize,
    /// Tunnels located and refined across, over all rounds.
    pub tunnels: usize,
    /// The coarse resolution refined.
    pub from_resolution: usize,
    /// The finest voxel edge reached (absolute).
    pub finest_voxel: f64,
    /// The mesh frame's longest extent over the finest voxel edge: the resolution a uniform
    /// grid of such cells would have.
    pub effective_resolution: usize,
    /// Voxels of the refined grid.
    pub voxels: usize,
    /// Voxels of a uniform grid of the finest edge over the same box.
    pub uniform_voxels: f64,
}

/// How a cage of a nested sequence holds the next finer one ([`CageOptions::nested`]). Its
/// [`CageReport::check`] and [`CageReport::input`] are the mesh's, like the finest cage's; its
/// topology, tunnels, sparse factor and simplification are those of its own run, whose input
/// was the finer cage (of the mesh's genus when that one's topology matched).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct NestingReport {
    /// Vertices of the next finer cage.
    pub finer_vertices: usize,
    /// The exact checker's verdict on this cage around the finer one, at this cage's margin.
    pub valid: bool,
    /// Smallest gap to the finer cage.
    pub min_gap: f64,
}

/// What became of the offset start (the mesh pushed out along its vertex normals as the fine
/// cage, `crate::offset`) in a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "outcome")]
#[non_exhaustive]
pub enum OffsetStart {
    /// Not tried: no target, an open or non-manifold mesh, a resolution asked for, the plain
    /// cage, or a mesh of too few or too many vertices for the target.
    #[default]
    NotTried,
    /// Tried, and refused by the exact checker at every distance (or of another genus): the
    /// voxel route ran.
    Refused,
    /// Valid, but its simplification could go no lower than `reached` vertices toward
    /// `target` (each closed part needs at least 4): the voxel route ran.
    Stuck {
        /// Vertices reached.
        reached: usize,
        /// The target.
        target: usize,
    },
    /// The simplification started from it, pushed out by `distance`.
    Used {
        /// How far the mesh was pushed out (absolute).
        distance: f64,
    },
}

/// What the simplification to a target did.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct SimplifyReport {
    /// The target vertex count.
    pub target_vertices: usize,
    /// Vertices of the fine cage the simplification started from.
    pub start_vertices: usize,
    /// How far the mesh was pushed out along its vertex normals when the simplification
    /// started from the mesh itself (the offset start, for a closed manifold mesh with fewer
    /// vertices than the fine voxel cage); `None` when it started from the voxel cage.
    pub offset: Option<f64>,
    /// The collapses and the tightening.
    pub stats: SimplifyStats,
}

/// A cage and how it was made.
#[derive(Clone, Debug)]
#[non_exhaustive]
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
        if let Some(&v) = t.iter().find(|&&v| v as usize >= n) {
            return Err(Error::BadIndex {
                face: f,
                vertex: v,
                count: n,
            });
        }
    }
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(Error::NonFinite { vertex: i });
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

/// Builds one cage for `mesh`: the smoothed voxel cage, or with one target in
/// [`CageOptions::targets`], that cage simplified to it. For several targets, or to follow the
/// run and cancel it, use [`cages`].
///
/// ```
/// use cagegen::{cage, CageOptions, TriMesh};
/// // A tetrahedron stands in for a dense mesh here.
/// let mesh = TriMesh::new(
///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
/// );
/// let c = cage(&mesh, &CageOptions::default().with_resolution(8))?;
/// assert!(c.report.check.valid);
/// assert_eq!(c.report.cage_vertices, c.mesh.positions.len());
/// # Ok::<(), cagegen::Error>(())
/// ```
pub fn cage(mesh: &TriMesh, opts: &CageOptions) -> Result<Cage, Error> {
    if opts.targets.len() > 1 {
        return Err(Error::option(
            "targets",
            "cage() makes one cage; use cages() for a sequence of targets",
        ));
    }
    let mut all = cages(mesh, opts, &|_| ControlFlow::Continue(()))?;
    all.pop().ok_or_else(|| Error::Bug {
        message: "the pipeline returned no cage".into(),
    })
}

/// Builds every cage `opts` asks for: one per target in [`CageOptions::targets`], largest
/// first, all simplified in turn from one fine voxel cage (the paper's multi-resolution
/// property, at exact counts), or the smoothed voxel cage alone when there is no target.
/// `progress` is told each stage as it starts and how far the simplification is; returning
/// [`ControlFlow::Break`] cancels the run with [`Error::Cancelled`].
///
/// ```
/// use cagegen::{cages, CageOptions, Progress, TriMesh};
/// use std::ops::ControlFlow;
/// let mesh = TriMesh::new(
///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
/// );
/// let opts = CageOptions::default()
///     .with_resolution(10)
///     .with_target_vertices(40)
///     .with_target_vertices(12);
/// let out = cages(&mesh, &opts, &|p: &Progress| {
///     eprintln!("{} at resolution {}", p.stage, p.resolution);
///     ControlFlow::Continue(())
/// })?;
/// let sizes: Vec<usize> = out.iter().map(|c| c.mesh.positions.len()).collect();
/// assert_eq!(sizes, [40, 12]);
/// // Cancelling at once:
/// let stop = cages(&mesh, &opts, &|_: &Progress| ControlFlow::Break(()));
/// assert_eq!(stop.unwrap_err(), cagegen::Error::Cancelled);
/// # Ok::<(), cagegen::Error>(())
/// ```
pub fn cages(
    mesh: &TriMesh,
    opts: &CageOptions,
    progress: &ProgressFn,
) -> Result<Vec<Cage>, Error> {
    let t_all = Instant::now();
    opts.validate()?;
    validate_mesh(mesh)?;
    if opts.nested && opts.targets.len() > 1 {
        return nested_cages(mesh, opts, progress);
    }
    let mut run = Run::prepare(mesh, opts, progress, t_all)?;
    run.run()
}

/// The cages of [`CageOptions::nested`]: the finest target from the mesh, then each coarser
/// target as the cage of the cage before. A cage that strictly encloses a cage that strictly
/// encloses the mesh encloses the mesh, and no farther from it than from the finer cage, so the
/// margin holds to the mesh too; the exact checker confirms both, and each report's tightness
/// is against the mesh.
fn nested_cages(
    mesh: &TriMesh,
    opts: &CageOptions,
    progress: &ProgressFn,
) -> Result<Vec<Cage>, Error> {
    let mut targets = opts.targets.clone();
    // Largest first, as the flat sequence is (a face target counted as vertices of a sphere).
    targets.sort_by_key(|t| std::cmp::Reverse(vertices_of(*t)));
    targets.dedup();
    let mut out: Vec<Cage> = Vec::with_capacity(targets.len());
    for t in targets {
        let level = CageOptions {
            targets: vec![t],
            nested: false,
            ..opts.clone()
        };
        let Some(finer) = out.last() else {
            out.extend(cages(mesh, &level, progress)?);
            continue;
        };
        let mut c = cages(&finer.mesh, &level, progress)?
            .pop()
            .ok_or_else(|| Error::Bug {
                message: "the pipeline returned no cage".into(),
            })?;
        let margin = c.report.margin;
        let around_mesh = check(
            mesh,
            &c.mesh,
            &CheckOptions::default().with_margin(margin).with_hull(false),
        );
        if !around_mesh.valid {
            let why: Vec<String> = around_mesh.failures.iter().map(|f| f.to_string()).collect();
            return Err(Error::Bug {
                message: format!(
                    "the nested cage of {} vertices failed the check against the mesh: {}",
                    c.mesh.positions.len(),
                    why.join("; ")
                ),
            });
        }
        let around_finer = std::mem::replace(&mut c.report.check, around_mesh);
        c.report.nesting = Some(NestingReport {
            finer_vertices: finer.mesh.positions.len(),
            valid: around_finer.valid,
            min_gap: around_finer.enclosure.min_gap,
        });
        c.report.input = out[0].report.input.clone();
        c.report.options = opts.clone();
        out.push(c);
    }
    Ok(out)
}

/// A target as a vertex count, a face target counted as vertices of a sphere.
fn vertices_of(t: Target) -> usize {
    match t {
        Target::Vertices(n) => n,
        Target::Faces(f) => f / 2 + 2,
    }
}

/// Voxel cages of the fine resolution needed for a simplification to `target` vertices have
/// about this many times more vertices. A fine start keeps thin parts apart (the horse's front
/// legs share one hull from resolution 41). At 250 vertices, with the simplification's present
/// constants, the five README volume ratios sum to 5.36 at 100 (resolution 92) and 5.40 at 80.
/// With the reach growing by 5% and a trust radius of 0.2 they summed to 5.52 at 20, 5.45 at
/// 60 and 5.42 at 80, and the kitten and the horse were looser at 120 than at 80.
const FINE_FACTOR: f64 = 100.0;

/// The offset start is tried only for a mesh with at least this many times the largest
/// target's vertices: the collapses need room (the Kitten's 1,850 vertices gave a tighter
/// 1000-vertex cage than its voxel start of 27k, 1.024 against 1.036).
const OFFSET_ROOM: f64 = 1.5;

/// How the offset start pushes the mesh out, for a fine start capped at
/// [`FINE_MAX_RESOLUTION`] (targets above about 280 vertices): distances in voxel edges, first
/// to last, each tried with area-weighted normals, then angle-weighted ones. A longer distance
/// folds at more concave creases (the fandisk's and the fertility's at 0.6, the elephant's at
/// 1), a shorter one leaves the collapses less room. At 1000 vertices, 0.6 first was no
/// tighter, and angle-weighted normals first put the Kitten at 0.95 % Hausdorff against 0.84 %
/// (BENCHMARKS.md, sessions 10 and 11).
const OFFSET_CAPPED: OffsetPlan = OffsetPlan {
    distances: &[0.3, 0.15],
    weights: &[NormalWeights::Area, NormalWeights::Angle],
    margin: OFFSET_MARGIN,
};

/// How the offset start pushes the mesh out for a smaller target, whose fine start is not
/// capped: farther, angle-weighted normals first (they fold less: the elephant's offset is
/// valid at 1 voxel with them, at 0.6 with area weights). At 250 vertices this gave the torus,
/// the Kitten, the fandisk and the elephant 1.035, 1.057, 1.026 and 1.106 in volume ratio,
/// against 1.037, 1.064, 1.039 and 1.104 from the voxel start, in a third to a half of the
/// time (BENCHMARKS.md, session 12).
const OFFSET_UNCAPPED: OffsetPlan = OffsetPlan {
    distances: &[1.0, 0.6, 0.3, 0.15],
    weights: &[NormalWeights::Angle, NormalWeights::Area],
    margin: DEFAULT_MARGIN,
};

/// Highest resolution a target's fine start takes: beyond it a start costs more than it gains
/// (a 1000-vertex horse from resolution 96 takes half a minute).
const FINE_MAX_RESOLUTION: usize = 96;

/// The resolution whose voxel cage has [`FINE_FACTOR`] times `target` vertices (a voxel cage
/// has about `3 n^2`), before the clamp to [`FINE_MAX_RESOLUTION`].
fn fine_resolution(target: usize) -> usize {
    (FINE_FACTOR * target as f64 / 3.0).sqrt().ceil() as usize
}

/// Whether [`Run::offset_start`] is tried for a mesh with facts `input`: a closed, manifold,
/// oriented mesh, the genus search on, the resolution automatic, a target, and the mesh's
/// vertices between [`OFFSET_ROOM`] times the largest target and the vertices of the fine
/// voxel start for it (about `3 n^2` at its resolution `n`): a mesh with more vertices than
/// the fine start keeps the voxel route, whose collapses are fewer.
fn offset_start_applies(opts: &CageOptions, input: &MeshFacts) -> bool {
    let largest = largest_target(opts);
    let closed = input.watertight && input.manifold && input.oriented;
    if !opts.homeomorphic || largest == 0 || !closed || !matches!(opts.resolution, Resolution::Auto)
    {
        return false;
    }
    let n = fine_start_resolution(largest) as f64;
    let v = input.referenced_vertices as f64;
    v <= 3.0 * n * n && v >= OFFSET_ROOM * largest as f64
}

/// The resolution of the fine voxel start for a largest target of `target` vertices.
fn fine_start_resolution(target: usize) -> usize {
    fine_resolution(target).clamp(DEFAULT_RESOLUTION, FINE_MAX_RESOLUTION)
}

/// The offset start's plan for a largest target of `target` vertices.
fn offset_plan(target: usize) -> OffsetPlan {
    if fine_resolution(target) > FINE_MAX_RESOLUTION {
        OFFSET_CAPPED
    } else {
        OFFSET_UNCAPPED
    }
}

/// One run of the pipeline: the prepared mesh, the options, and what has been measured so far.
struct Run<'a> {
    mesh: &'a TriMesh,
    index: MeshIndex,
    input: MeshFacts,
    frame: Frame,
    opts: &'a CageOptions,
    progress: &'a ProgressFn<'a>,
    t_all: Instant,
    tm: Timings,
    tried: Vec<usize>,
    /// The resolution being worked on, for the progress reports.
    resolution: usize,
    /// The genus each mesh part requires.
    required: Required,
    /// The finest resolution the homeomorphic search may reach, and what sets it.
    ceiling: (usize, Limit),
    /// The finest resolution a local refinement may reach (no voxel budget: the slabs are
    /// narrow), and what sets it.
    local_ceiling: (usize, Limit),
    /// Whether the local refinement has run.
    local_tried: bool,
    /// Its cage, when it came nearer the mesh's genus than the uniform grid it refined.
    local_best: Option<Attempt>,
    /// Whether it ended with every tunnel still closed found one by one and its cells as fine
    /// as allowed.
    local_exhausted: bool,
    /// A voxel cage made before the search (the coarse solid), for the search to reuse.
    pending: Option<Attempt>,
    /// The closed tunnels located on a grid (its dimensions) for a count closed, for the
    /// reports of its targets.
    located: Option<([usize; 3], i64, Vec<LocatedTunnel>)>,
    /// Where the mesh's own faces cross (the midpoints of the crossing pairs' centroids),
    /// once asked for.
    crossings: Option<Vec<DVec3>>,
    /// What became of the offset start.
    offset_outcome: OffsetStart,
}

/// Tells `progress` where the run is; `Err(Cancelled)` when it asks to stop.
fn ask(
    progress: &ProgressFn,
    stage: Stage,
    resolution: usize,
    fraction: Option<f64>,
) -> Result<(), Error> {
    let p = Progress {
        stage,
        resolution,
        fraction,
    };
    match progress(&p) {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => Err(Error::Cancelled),
    }
}

/// The uniform cage tried nearest the mesh's genus: its distance, resolution and size.
#[derive(Clone, Copy)]
struct Nearest {
    total: i64,
    resolution: usize,
    vertices: usize,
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
fn largest_target(opts: &CageOptions) -> usize {
    opts.targets
        .iter()
        .map(|&t| vertices_of(t))
        .max()
        .unwrap_or(0)
}

impl<'a> Run<'a> {
    /// Input facts, the mesh's hierarchy and the frame.
    fn prepare(
        mesh: &'a TriMesh,
        opts: &'a CageOptions,
        progress: &'a ProgressFn<'a>,
        t_all: Instant,
    ) -> Result<Run<'a>, Error> {
        let mut tm = Timings::default();
        let report = |stage| ask(progress, stage, 0, None);
        let clock = Instant::now();
        report(Stage::Prepare)?;
        let (index, input) = MeshIndex::with_facts(mesh);
        tm.prepare = clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        report(Stage::Frame)?;
        let frame = frame(mesh, opts.frame).ok_or(Error::AllDegenerate)?;
        tm.frame = clock.elapsed().as_secs_f64();
        let required = Required::from_mesh(&input);
        let mut run = Run {
            mesh,
            index,
            input,
            frame,
            opts,
            progress,
            t_all,
            tm,
            tried: Vec::new(),
            resolution: 0,
            required,
            ceiling: (0, Limit::Plain),
            local_ceiling: (0, Limit::Plain),
            local_tried: false,
            local_best: None,
            local_exhausted: false,
            pending: None,
            located: None,
            crossings: None,
            offset_outcome: OffsetStart::NotTried,
        };
        run.local_ceiling = run.min_tunnel_resolution();
        run.ceiling = run.search_ceiling();
        Ok(run)
    }

    /// The finest resolution the homeomorphic search needs: the one whose cells open every
    /// tunnel [`CageOptions::min_tunnel`] wide, unless `max_resolution` or the voxel budget
    /// comes first.
    fn search_ceiling(&self) -> (usize, Limit) {
        if !self.opts.homeomorphic {
            return (self.first_resolution(), Limit::Plain);
        }
        let (mut n, mut limit) = self.local_ceiling;
        if n > UNIFORM_MAX_RESOLUTION {
            (n, limit) = (UNIFORM_MAX_RESOLUTION, Limit::VoxelBudget);
        }
        let d = 2.0 * self.opts.voxel_margin();
        while n > DEFAULT_RESOLUTION && Grid::new(&self.frame, n, d).len() > SEARCH_VOXELS {
            n = n * 9 / 10;
            limit = Limit::VoxelBudget;
        }
        // The search starts where it starts, even when that is already fine enough.
        (n.max(self.first_resolution()), limit)
    }

    /// The unit of [`CageOptions::min_tunnel`]: the diagonal of the mesh's box in its frame
    /// (principal axes), so that turning a mesh does not change which tunnels are required.
    /// The world box's diagonal did: the 4-wide-hole block turned 30 degrees about z and 20
    /// about x has a world diagonal of 823 against 574, and half a percent of it, 4.1, left
    /// its hole out where the same block unturned required it (2.9).
    fn tunnel_unit(&self) -> f64 {
        self.frame.extent().length()
    }

    /// The resolution whose cells open every tunnel [`CageOptions::min_tunnel`] wide, unless
    /// `max_resolution` comes first (the plain cage's own resolution when not homeomorphic).
    fn min_tunnel_resolution(&self) -> (usize, Limit) {
        let opts = self.opts;
        if !opts.homeomorphic {
            return (self.first_resolution(), Limit::Plain);
        }
        let wanted = opts.min_tunnel * self.tunnel_unit();
        // The opening width is 2 + 2 d cells, with the dilation d in cells.
        let d = 2.0 * opts.voxel_margin();
        let lmax = self.frame.extent().max_element();
        let needed = Grid::resolution_spanning((2.0 + 2.0 * d) * lmax / wanted, d);
        if needed.is_finite() && needed < opts.max_resolution as f64 {
            (needed.ceil().max(1.0) as usize, Limit::MinTunnel)
        } else {
            (opts.max_resolution, Limit::MaxResolution)
        }
    }

    /// Fills in the genus the open and non-manifold parts require, from the voxel cage at the
    /// coarse resolution; that cage is kept for the search.
    fn require_coarse_solid(&mut self) -> Result<(), Error> {
        if !(self.opts.homeomorphic && self.required.needs_coarse_solid()) {
            return Ok(());
        }
        let mut coarse = self.voxel_cage(DEFAULT_RESOLUTION)?;
        let clock = Instant::now();
        let holding = Holding::new(&attempt_mesh(&coarse), &self.index);
        self.required.fill_from_coarse_solid(&holding, &self.input);
        coarse.topology = holding.compare(&self.required);
        coarse.matches = coarse.topology.iter().all(|c| c.matches);
        self.tm.topology += clock.elapsed().as_secs_f64();
        self.pending = Some(coarse);
        Ok(())
    }

    /// Tells the callback that `stage` starts; `Err(Cancelled)` when it asks to stop.
    fn stage(&self, stage: Stage) -> Result<(), Error> {
        self.tell(stage, None)
    }

    fn tell(&self, stage: Stage, fraction: Option<f64>) -> Result<(), Error> {
        ask(self.progress, stage, self.resolution, fraction)
    }

    /// The resolution search and the finished cages.
    fn run(&mut self) -> Result<Vec<Cage>, Error> {
        let opts = self.opts;
        let wants_target = largest_target(opts) > 0;
        let first = self.first_resolution();
        // A fine start chosen for a target may resolve what a coarse one closes: the holes of
        // an open scan let the fill into the inside, and the cage wraps both sides of the
        // surface, one handle per hole after the first. When no resolution from the start up
        // matches the mesh's genus, coarser starts are searched below it.
        // (A sparse factor is no resolution asked for: its grid, like the automatic one, may move.)
        let asked = matches!(opts.resolution, Resolution::Voxels(_));
        let descend = opts.homeomorphic && wants_target && !asked;
        match self.offset_start() {
            Ok(Some(cages)) => return Ok(cages),
            // Too tight a start for the target: the voxel route has room.
            Ok(None) => {}
            Err(Error::Simplify {
                source: SimplifyError::Stuck { reached, target },
            }) => self.offset_outcome = OffsetStart::Stuck { reached, target },
            Err(e) => return Err(e),
        }
        self.require_coarse_solid()?;
        let mut start = first;
        let mut ceiling = self.ceiling.0.max(start);
        loop {
            let range = Range {
                start,
                ceiling,
                give_up: descend && start > DEFAULT_RESOLUTION,
            };
            match self.search(range) {
                Ok(Some(cages)) => return Ok(cages),
                Ok(None) => {
                    ceiling = start - 1;
                    start = (start * 2 / 3).max(DEFAULT_RESOLUTION);
                }
                // A fine grid can split the mesh's parts into more cage components than a small
                // target leaves room for; a coarser start merges them. Only when the resolution
                // was not asked for.
                Err(Error::Simplify {
                    source: SimplifyError::Stuck { .. },
                }) if !asked && start > 8 => {
                    start = (start * 2 / 3).max(8);
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// A target's cages simplified from the mesh pushed out along its vertex normals
    /// ([`crate::offset`]), when [`offset_start_applies`], by the [`offset_plan`] of the
    /// largest target, in voxel edges of its fine start's resolution, keeping the margin asked
    /// for or the plan's. `None` when it is not tried or no offset is a valid cage of the
    /// mesh's genus.
    fn offset_start(&mut self) -> Result<Option<Vec<Cage>>, Error> {
        if !offset_start_applies(self.opts, &self.input) {
            return Ok(None);
        }
        let n = self.first_resolution();
        let clock = Instant::now();
        self.resolution = n;
        self.stage(Stage::Offset)?;
        let plan = offset_plan(largest_target(self.opts));
        let mut fraction = self.opts.margin.unwrap_or(plan.margin);
        let (grid, margin) = match self.grid(n, fraction) {
            // The plan's smaller margin, not asked for, may be below what the coordinates
            // resolve where the voxel route's is not.
            Err(Error::TooSmallForPosition { .. }) if self.opts.margin.is_none() => {
                fraction = DEFAULT_MARGIN;
                self.grid(n, fraction)?
            }
            found => found?,
        };
        let found = offset_cage(
            self.mesh,
            &self.index,
            &self.input,
            margin,
            grid.voxel,
            &plan,
        );
        self.tm.offset = clock.elapsed().as_secs_f64();
        self.offset_outcome = OffsetStart::Refused;
        let Some(o) = found else {
            return Ok(None);
        };
        let clock = Instant::now();
        let topology = compare_topology(&o.mesh, &self.index, &self.required);
        let matches = topology.iter().all(|c| c.matches);
        self.tm.topology += clock.elapsed().as_secs_f64();
        if !matches {
            return Ok(None);
        }
        self.offset_outcome = OffsetStart::Used {
            distance: o.distance,
        };
        let at = Attempt {
            resolution: n,
            grid,
            surface: QuadSurface::default(),
            positions: o.positions,
            triangles: o.mesh.triangles,
            voxels: VoxelCounts::default(),
            attached: 0,
            split: 0,
            topology,
            matches,
            offset: Some(o.distance),
            margin: fraction,
            refinement: None,
        };
        self.finish(at).map(Some)
    }

    /// The resolution asked for, or the one the targets need.
    fn first_resolution(&self) -> usize {
        match self.opts.resolution {
            Resolution::Voxels(n) => n,
            Resolution::SparseFactor(f) => {
                resolution_from_sparse_factor(self.input.referenced_vertices, f)
            }
            Resolution::Auto => match largest_target(self.opts) {
                0 => DEFAULT_RESOLUTION,
                t => fine_start_resolution(t),
            },
        }
    }

    /// Raises the resolution from `range.start` until the voxel cage is big enough for the
    /// targets and, in homeomorphic mode, of the right genus; then finishes it. At the ceiling
    /// without the right genus, the tunnels still closed are narrower than the ceiling opens:
    /// it finishes the coarsest cage tried that is as near the required genus. `None` when
    /// `range.give_up` and the cages have handles the mesh lacks (a finer grid only adds
    /// them) or none up to the ceiling had the required genus.
    fn search(&mut self, range: Range) -> Result<Option<Vec<Cage>>, Error> {
        let opts = self.opts;
        let mut n = range.start;
        let largest_target = largest_target(opts);
        let mut best: Option<Nearest> = None;
        // The last resolution whose cage was big enough for the targets.
        let mut last: Option<usize> = None;
        loop {
            self.tried.push(n);
            self.resolution = n;
            let attempt = match (self.voxel_cage(n), last) {
                // Far from the origin the coordinates resolve no finer grid: the search ends at
                // the last one, as at its ceiling, with the coarsest cage as near as any (made
                // again rather than kept, which would hold two cages in memory at every step;
                // a cage was kept for `m`, so `best` names one).
                (Err(Error::TooSmallForPosition { .. }), Some(m)) => {
                    self.tried.pop();
                    self.ceiling = (m, Limit::Precision);
                    return self.finish_nearest(None, best).map(Some);
                }
                (found, _) => found?,
            };
            let big_enough = largest_target == 0 || attempt.positions.len() >= largest_target;
            let short = Shortfall::of(&attempt.topology);
            let wrong = opts.homeomorphic && !attempt.matches;
            if range.give_up && wrong && (short.extra > 0 || n >= range.ceiling) {
                return Ok(None);
            }
            if big_enough && !wrong {
                return self.finish(attempt).map(Some);
            }
            if big_enough && best.is_none_or(|b| short.total() < b.total) {
                best = Some(Nearest {
                    total: short.total(),
                    resolution: n,
                    vertices: attempt.positions.len(),
                });
            }
            if wrong && self.may_refine_locally(&attempt) {
                if let Some(local) = self.refine_locally(&attempt)? {
                    let big = largest_target == 0 || local.positions.len() >= largest_target;
                    if local.matches && big {
                        return self.finish(local).map(Some);
                    }
                    // (Finer cells only add vertices; a target that needs more goes uniform.)
                    if big {
                        self.local_best = Some(local);
                    }
                }
            }
            // Every tunnel still closed was found and refined across down to the finest cells
            // allowed: a uniform grid, no finer than those, opens no more.
            if big_enough && (n >= range.ceiling || self.local_exhausted) {
                return self.finish_nearest(Some(attempt), best).map(Some);
            }
            if !big_enough && n >= 1024 {
                return Err(Error::option(
                    "targets",
                    format!(
                        "a target of {largest_target} vertices is more than a voxel cage at resolution {n} has ({})",
                        attempt.positions.len()
                    ),
                ));
            }
            if big_enough {
                last = Some(n);
            }
            // The paper raises the resolution step by step; a fifth more each time keeps the
            // number of tries logarithmic in the resolution reached. The homeomorphic search
            // stops at its ceiling; a target that needs more vertices may go past it.
            let step = (n / 5).max(1);
            n = if big_enough {
                (n + step).min(range.ceiling)
            } else {
                n + step
            };
        }
    }

    /// Finishes the coarsest cage tried whose genus is as near the required one as any
    /// (`best`: its distance and resolution), remaking it unless it is `last`, or the local
    /// refinement's cage when that is as near and smaller. `last` is `None` when the search
    /// kept no cage at its end (the precision stop): then only the cage finished is made.
    fn finish_nearest(
        &mut self,
        last: Option<Attempt>,
        best: Option<Nearest>,
    ) -> Result<Vec<Cage>, Error> {
        if let Some(local) = self.local_best.take() {
            let (total, size) = (
                Shortfall::of(&local.topology).total(),
                local.positions.len(),
            );
            // As near as the uniform grid's and smaller: the refined cage.
            if best.is_none_or(|b| (total, size) < (b.total, b.vertices)) {
                return self.finish(local);
            }
        }
        let other = best.filter(|b| last.as_ref().is_none_or(|l| l.resolution != b.resolution));
        if let Some(Nearest { resolution: n, .. }) = other {
            self.tried.push(n);
            self.resolution = n;
            let attempt = self.voxel_cage(n)?;
            return self.finish(attempt);
        }
        match last {
            Some(last) => self.finish(last),
            // The search keeps a `best` whenever it ends without a cage in hand.
            None => Err(Error::Bug {
                message: "the genus search ended with no cage".into(),
            }),
        }
    }

    /// The voxel cage at resolution `n`, repaired, with its genus compared to the mesh's.
    fn voxel_cage(&mut self, n: usize) -> Result<Attempt, Error> {
        if let Some(at) = self.pending.take_if(|at| at.resolution == n) {
            return Ok(at);
        }
        let (grid, margin) = self.grid(n, self.opts.voxel_margin())?;
        self.voxel_cage_on(n, grid, margin)
    }

    /// The voxel cage on `grid` (of resolution `n`, refined or not) keeping `margin`.
    fn voxel_cage_on(&mut self, n: usize, grid: Grid, margin: f64) -> Result<Attempt, Error> {
        let clock = Instant::now();
        self.stage(Stage::Voxelize)?;
        let mut field = mark_features(self.mesh, &grid);
        self.tm.voxelize += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        field.flood_fill();
        self.tm.fill += clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.stage(Stage::Repair)?;
        let attached = attach_nonmanifold_edges(&mut field);
        self.tm.repair_edges += clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.stage(Stage::Extract)?;
        let mut surface = extract(&field);
        self.tm.extract += clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        let split = split_nonmanifold_vertices(&mut surface, 0.5 * margin);
        self.tm.repair_vertices += clock.elapsed().as_secs_f64();

        let clock = Instant::now();
        self.stage(Stage::Topology)?;
        let positions: Vec<DVec3> = surface
            .positions
            .iter()
            .map(|&q| self.frame.to_world(q))
            .collect();
        let triangles = surface.triangles();
        let cage_mesh = TriMesh::new(
            positions.iter().map(|p| p.to_array()).collect(),
            triangles.clone(),
        );
        let topology = compare_topology(&cage_mesh, &self.index, &self.required);
        let matches = topology.iter().all(|c| c.matches);
        self.tm.topology += clock.elapsed().as_secs_f64();
        Ok(Attempt {
            resolution: n,
            grid,
            voxels: field.counts(),
            surface,
            positions,
            triangles,
            attached,
            split,
            topology,
            matches,
            offset: None,
            margin: self.opts.voxel_margin(),
            refinement: None,
        })
    }

    /// Whether the search should refine `at`'s grid across the tunnels it closes: once per
    /// run, from [`LOCAL_FROM`], when the cage closes tunnels and has no handles the mesh
    /// lacks, and finer cells are allowed.
    fn may_refine_locally(&self, at: &Attempt) -> bool {
        let short = Shortfall::of(&at.topology);
        self.opts.homeomorphic
            && !self.local_tried
            && at.resolution >= LOCAL_FROM
            && short.closed > 0
            && short.extra == 0
            && self.local_ceiling.0 > at.resolution
    }

    /// `at`'s grid refined in slabs across the tunnels it closes, round by round, until the
    /// genus matches, no tunnel is found to refine for, or the cells reach the local ceiling;
    /// the refined cage nearest the mesh's genus (the first of equals), or `None` when no
    /// round came nearer than `at`. Sets `local_exhausted` when it stopped with every tunnel
    /// still closed found one by one and its cells already the finest allowed.
    fn refine_locally(&mut self, at: &Attempt) -> Result<Option<Attempt>, Error> {
        self.local_tried = true;
        let fraction = self.opts.voxel_margin();
        let finest = Grid::new(&self.frame, self.local_ceiling.0, 2.0 * fraction).voxel;
        let mut best: Option<Attempt> = None;
        let start_total = Shortfall::of(&at.topology).total();
        let (mut last_total, mut tunnels) = (start_total, 0);
        for round in 0..LOCAL_ROUNDS {
            let base = best.as_ref().unwrap_or(at);
            let short = Shortfall::of(&base.topology);
            let clock = Instant::now();
            let (mesh, index, frame) = (self.mesh, &self.index, &self.frame);
            let mut sites = locate_closed_tunnels(mesh, index, frame, &base.grid, short.closed);
            let all_found = sites.iter().map(|t| t.count).sum::<i64>() >= short.closed;
            if sites.is_empty() {
                sites = refinement_sites(mesh, index, frame, &base.grid);
            }
            self.tm.topology += clock.elapsed().as_secs_f64();
            let slabs = slabs_across(&sites, &base.grid, finest, fraction);
            let grid = base.grid.refined(&slabs, finest);
            if grid.dims == base.grid.dims {
                self.local_exhausted = all_found && !sites.is_empty();
                break;
            }
            if grid.len() > SEARCH_VOXELS {
                break;
            }
            let Ok(margin) = self.margin_on(&grid, fraction) else {
                break;
            };
            let mut next = self.voxel_cage_on(at.resolution, grid, margin)?;
            tunnels += sites.len();
            let short = Shortfall::of(&next.topology);
            let total = short.total();
            if short.extra > 0 || total > last_total {
                break;
            }
            // The next round would refine the same grid for the same tunnels.
            if total == last_total && best.is_some() {
                break;
            }
            last_total = total;
            next.refinement =
                Some(self.refinement_figures(at.resolution, round + 1, tunnels, &next.grid));
            let done = next.matches;
            best = Some(next);
            if done {
                break;
            }
        }
        Ok(best.filter(|b| Shortfall::of(&b.topology).total() < start_total))
    }

    /// The report of `rounds` of refinement from resolution `from` across `tunnels` (over all
    /// rounds), which made `grid`.
    fn refinement_figures(
        &self,
        from: usize,
        rounds: usize,
        tunnels: usize,
        grid: &Grid,
    ) -> LocalRefinement {
        let ext = self.frame.extent();
        let uniform = Grid::dims_spanning(ext, grid.voxel, grid.dilation);
        LocalRefinement {
            finest_voxel: grid.voxel,
            // The resolution of the uniform grid of that edge.
            effective_resolution: Grid::resolution_spanning(
                ext.max_element() / grid.voxel,
                grid.dilation / grid.voxel,
            )
            .round() as usize,
            voxels: grid.len(),
            uniform_voxels: uniform.iter().map(|&n| n as f64).product(),
            rounds,
            tunnels,
            from_resolution: from,
        }
    }

    /// The grid at resolution `n` and the absolute margin of `fraction` of its voxel edge,
    /// when both fit in memory and in the coordinates' precision.
    fn grid(&self, n: usize, fraction: f64) -> Result<(Grid, f64), Error> {
        // Voxels are dilated by twice the margin: the vertex split may take one half of the
        // difference and the final gap keeps the margin with room to spare.
        let grid = Grid::new(&self.frame, n, 2.0 * fraction);
        if grid.len() > MAX_VOXELS {
            return Err(Error::TooFine {
                resolution: n,
                voxels: grid.len(),
                limit: MAX_VOXELS,
            });
        }
        let margin = self.margin_on(&grid, fraction)?;
        Ok((grid, margin))
    }

    /// The absolute margin of `fraction` of `grid`'s finest voxel edge, when the coordinates
    /// resolve it.
    fn margin_on(&self, grid: &Grid, fraction: f64) -> Result<f64, Error> {
        // Every decision about the gap rounds at a few ulps of the coordinates; the margin must
        // be dozens of them (1e-14 of the magnitude is about 45), or the cage cannot be told
        // apart from the mesh.
        let b = &self.index.bounds;
        let magnitude = b.min.abs().max(b.max.abs()).max_element();
        let margin = fraction * grid.voxel;
        if margin < 1e-14 * magnitude {
            return Err(Error::TooSmallForPosition { margin, magnitude });
        }
        Ok(margin)
    }

    /// Smooths the voxel cage, simplifies it to each target, and checks every cage.
    fn finish(&mut self, mut at: Attempt) -> Result<Vec<Cage>, Error> {
        let opts = self.opts;
        let clock = Instant::now();
        // On a refined grid the steps and the distance queries scale with the coarse cells,
        // and the margin with the finest.
        let mut sopts = SmoothOptions::for_voxel(at.grid.coarsest(), at.margin)
            .with_iterations(opts.smooth_iterations)
            .with_step(opts.smooth_step);
        sopts.margin = at.margin * at.grid.voxel;
        let margin = sopts.margin;
        // The offset start is the mesh's own surface: nothing to smooth.
        let smoothing = if at.offset.is_some() {
            SmoothStats::default()
        } else {
            self.stage(Stage::Smooth)?;
            smooth(&mut at.positions, &at.triangles, &self.index, &sopts)
        };
        self.tm.smooth = clock.elapsed().as_secs_f64();

        let targets = self.vertex_targets(&at)?;
        let start_vertices = at.positions.len();
        let (snapshots, stats) = if targets.is_empty() {
            let whole = (
                0,
                std::mem::take(&mut at.positions),
                std::mem::take(&mut at.triangles),
            );
            (vec![whole], None)
        } else {
            let (s, st) = self.simplify(&at, margin, &targets)?;
            (s, Some(st))
        };
        let simplification = |target| {
            stats.map(|stats| SimplifyReport {
                target_vertices: target,
                start_vertices,
                offset: at.offset,
                stats,
            })
        };
        snapshots
            .into_iter()
            .map(|(target, positions, triangles)| {
                let mesh =
                    TriMesh::new(positions.iter().map(|p| p.to_array()).collect(), triangles);
                self.checked(&at, mesh, target, margin, smoothing, simplification(target))
            })
            .collect()
    }

    /// The targets as vertex counts, largest first, without repeats.
    fn vertex_targets(&self, at: &Attempt) -> Result<Vec<usize>, Error> {
        let mut out = Vec::new();
        for t in &self.opts.targets {
            out.push(match *t {
                Target::Vertices(n) => n,
                Target::Faces(f) => faces_to_vertices(f, &at.positions, &at.triangles)?,
            });
        }
        out.sort_unstable_by(|a, b| b.cmp(a));
        out.dedup();
        Ok(out)
    }

    /// The smoothed cage simplified to each target in turn: a copy at each.
    #[allow(clippy::type_complexity)]
    fn simplify(
        &mut self,
        at: &Attempt,
        margin: f64,
        targets: &[usize],
    ) -> Result<(Vec<(usize, Vec<DVec3>, Vec<[u32; 3]>)>, SimplifyStats), Error> {
        let clock = Instant::now();
        self.stage(Stage::Simplify)?;
        let (start, last) = (at.positions.len(), *targets.last().unwrap_or(&0));
        let keep_going = |alive: usize| {
            let done =
                start.saturating_sub(alive) as f64 / start.saturating_sub(last).max(1) as f64;
            self.tell(Stage::Simplify, Some(done.clamp(0.0, 1.0)))
                .is_ok()
        };
        let mut snapshots = Vec::new();
        // The first reach is about a voxel: a coarse one on a refined grid, where the margin
        // is the finest cells'.
        let reach = FIRST_REACH * margin * (at.grid.coarsest() / at.grid.voxel);
        let stats = simplify_within(
            &at.positions,
            &at.triangles,
            &self.index,
            Within {
                margin,
                reach,
                mesh_volume: enclosed_volume(self.mesh, &self.input),
            },
            targets,
            &keep_going,
            |t, p, f| snapshots.push((t, p, f)),
        )
        .map_err(|e| match e {
            SimplifyError::Cancelled => Error::Cancelled,
            source => Error::Simplify { source },
        })?;
        self.tm.simplify = clock.elapsed().as_secs_f64();
        Ok((snapshots, stats))
    }

    /// What `cage` (made from `at`) does with the mesh's tunnels.
    fn tunnel_report(
        &mut self,
        at: &Attempt,
        cage: &TriMesh,
        topology: &[ComponentTopology],
    ) -> TunnelReport {
        let mut closed = closed_tunnels(cage, topology);
        self.count_crossings(&mut closed);
        let diagonal = self.tunnel_unit();
        // A refined grid reached past the uniform search's voxel budget.
        let (ceiling, limited_by) = if at.grid.is_refined() || self.local_exhausted {
            self.local_ceiling
        } else {
            self.ceiling
        };
        let finest = Grid::new(&self.frame, ceiling, 2.0 * self.opts.voxel_margin());
        TunnelReport {
            diagonal,
            ceiling_width: opening_width(finest.voxel, finest.dilation),
            required_width: self.opts.min_tunnel * diagonal,
            opened_width: opening_width(at.grid.coarsest(), at.grid.dilation),
            ceiling,
            limited_by,
            located: if closed.is_empty() || at.offset.is_some() {
                Vec::new()
            } else {
                self.located_tunnels(at, closed.iter().map(|c| c.count).sum())
            },
            closed,
            extra_handles: Shortfall::of(topology).extra,
        }
    }

    /// Sets each closed component's [`ClosedTunnels::crossings`]: the mesh's crossing face
    /// pairs whose midpoint (of the two centroids) lies in its box. Only for a closed,
    /// manifold mesh of at most 300,000 faces (a scan's tunnels are its voxel solid's, and its
    /// open parts cross often and harmlessly), and only when some tunnel is closed; the
    /// crossings are found once per run, on the mesh's hierarchy, and timed with the topology.
    fn count_crossings(&mut self, closed: &mut [ClosedTunnels]) {
        const MAX_FACES: usize = 300_000;
        let closed_mesh = self.input.watertight && self.input.manifold;
        if closed.is_empty() || !closed_mesh || self.mesh.triangles.len() > MAX_FACES {
            return;
        }
        let clock = Instant::now();
        let (mesh, index) = (self.mesh, &self.index);
        let at = self
            .crossings
            .get_or_insert_with(|| index.crossing_points(mesh));
        for c in closed {
            let [lo, hi] = c.bounds.map(DVec3::from);
            let inside = |p: &&DVec3| p.cmpge(lo).all() && p.cmple(hi).all();
            c.crossings = Some(at.iter().filter(inside).count());
        }
        self.tm.topology += clock.elapsed().as_secs_f64();
    }

    /// The closed tunnels of `at`'s voxel solid, one by one, found once per resolution (the
    /// targets of one run share their fine cage).
    fn located_tunnels(&mut self, at: &Attempt, closed: i64) -> Vec<LocatedTunnel> {
        if let Some((n, c, found)) = &self.located {
            if (*n, *c) == (at.grid.dims, closed) {
                return found.clone();
            }
        }
        let clock = Instant::now();
        let found = locate_closed_tunnels(self.mesh, &self.index, &self.frame, &at.grid, closed);
        self.tm.topology += clock.elapsed().as_secs_f64();
        self.located = Some((at.grid.dims, closed, found.clone()));
        found
    }

    /// The cage with its report, once the exact checker has found it valid.
    fn checked(
        &mut self,
        at: &Attempt,
        cage_mesh: TriMesh,
        target: usize,
        margin: f64,
        smoothing: SmoothStats,
        simplification: Option<SimplifyReport>,
    ) -> Result<Cage, Error> {
        let clock = Instant::now();
        self.stage(Stage::Check)?;
        let check_opts = CheckOptions::default().with_margin(margin).with_hull(false);
        let report = check_prepared(
            self.mesh,
            &self.index,
            Some(&self.input),
            &cage_mesh,
            &check_opts,
        );
        self.tm.check += clock.elapsed().as_secs_f64();
        if !report.valid {
            let why: Vec<String> = report.failures.iter().map(|f| f.to_string()).collect();
            return Err(Error::Bug {
                message: format!(
                    "the cage at resolution {} failed the validity check: {}",
                    at.grid.dims[0],
                    why.join("; ")
                ),
            });
        }
        let opts = self.opts;
        let cage_vertices = cage_mesh.positions.len();
        let keep_quads = opts.quads && target == 0;
        let topology = if target > 0 {
            compare_topology(&cage_mesh, &self.index, &self.required)
        } else {
            at.topology.clone()
        };
        let tunnels = self.tunnel_report(at, &cage_mesh, &topology);
        self.tm.total = self.t_all.elapsed().as_secs_f64();
        let report = CageReport {
            sparse_factor: cage_vertices as f64 / self.input.referenced_vertices.max(1) as f64,
            input: self.input.clone(),
            options: opts.clone(),
            resolutions_tried: self.tried.clone(),
            resolution: at.resolution,
            grid: at.grid.dims,
            voxel_size: at.grid.voxel,
            margin,
            margin_voxels: at.margin,
            voxels: at.voxels,
            attached_voxels: at.attached,
            split_vertices: at.split,
            cage_vertices,
            cage_faces: cage_mesh.triangles.len(),
            cage_quads: keep_quads.then_some(at.surface.quads.len()),
            topology_matches: topology.iter().all(|c| c.matches),
            topology,
            tunnels,
            smoothing,
            check: report,
            seconds: self.tm,
            simplification,
            offset_start: self.offset_outcome,
            nesting: None,
            local_refinement: at.refinement.clone(),
        };
        Ok(Cage {
            report,
            quads: keep_quads.then(|| at.surface.quads.clone()),
            mesh: cage_mesh,
        })
    }
}

/// The voxel cage of an attempt as a mesh.
fn attempt_mesh(at: &Attempt) -> TriMesh {
    TriMesh::new(
        at.positions.iter().map(|p| p.to_array()).collect(),
        at.triangles.clone(),
    )
}

/// The vertex count of a closed triangle cage with `f` faces and the components and genus of
/// the cage given: `F = 2V - 4c + 4g`, per component summed.
fn faces_to_vertices(
    f: usize,
    positions: &[DVec3],
    triangles: &[[u32; 3]],
) -> Result<usize, Error> {
    let cf = facts(&TriMesh::new(
        positions.iter().map(|p| p.to_array()).collect(),
        triangles.to_vec(),
    ));
    let g: i64 = cf.per_component.iter().filter_map(|p| p.genus).sum();
    let v = (f as i64 + 4 * cf.components as i64 - 4 * g) / 2;
    if v < 4 {
        return Err(Error::option(
            "target_faces",
            format!(
                "a target of {f} faces is too few for a cage with {} components of total genus {g}",
                cf.components
            ),
        ));
    }
    Ok(v as usize)
}

/// A voxel cage before smoothing.
struct Attempt {
    resolution: usize,
    grid: Grid,
    surface: QuadSurface,
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    voxels: VoxelCounts,
    attached: usize,
    split: usize,
    topology: Vec<ComponentTopology>,
    matches: bool,
    /// The distance of the offset start, when this is the mesh pushed out rather than a
    /// voxel cage.
    offset: Option<f64>,
    /// The margin its cages keep, in voxel edges of `grid`'s finest.
    margin: f64,
    /// How its grid was refined locally, when it was.
    refinement: Option<LocalRefinement>,
}

/// The slabs to split so that the cells across each of `sites` (located tunnels) on `grid` are
/// narrow enough to open it: a free column of cells needs two cells and both walls' dilation
/// (`2 * fraction` of a cell each) to fit in its width, and a tenth to spare. Where the cells
/// already are that narrow (a tunnel still closed after a round is narrower somewhere than
/// where it was measured), they are halved; none is asked finer than `finest`.
fn slabs_across(sites: &[LocatedTunnel], grid: &Grid, finest: f64, fraction: f64) -> Vec<Slab> {
    let open = 0.9 / (2.0 + 4.0 * fraction);
    sites
        .iter()
        .flat_map(|t| {
            let site = t.site;
            let wanted = open * t.width;
            // Across the gaps found, and across the tunnel where its walls are as close (the
            // gaps of a square hole may all have been measured along one of its sides).
            let narrow = move |k: usize| site.hi[k] - site.lo[k] <= 2.0 * t.width;
            (0..3)
                .filter(move |&k| site.axes[k] || narrow(k))
                .map(move |axis| {
                    let (lo, hi) = (site.lo[axis] - wanted, site.hi[axis] + wanted);
                    let now = grid.longest_cell(axis, lo, hi);
                    let cell = if now <= wanted * 1.01 {
                        0.5 * now
                    } else {
                        wanted
                    };
                    Slab {
                        axis,
                        lo,
                        hi,
                        cell: cell.max(finest),
                    }
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::common;

    #[test]
    fn the_uniform_climb_stops_at_512_where_a_refinement_may_go_to_max_resolution() {
        // A flat plate: a uniform grid of 1024 would fit the voxel budget, and every tunnel is
        // asked for.
        let plate = common::drilled_plate(30, 20, 0.5, &[(10, 10)]);
        let opts = CageOptions::default().with_min_tunnel(0.0);
        let progress = |_: &Progress| ControlFlow::Continue(());
        let run = Run::prepare(&plate, &opts, &progress, Instant::now()).unwrap();
        assert_eq!(
            run.local_ceiling,
            (DEFAULT_MAX_RESOLUTION, Limit::MaxResolution)
        );
        assert_eq!(run.ceiling, (UNIFORM_MAX_RESOLUTION, Limit::VoxelBudget));
        assert!(Grid::new(&run.frame, DEFAULT_MAX_RESOLUTION, 0.1).len() < SEARCH_VOXELS);
    }

    #[test]
    fn slabs_run_across_a_tunnel_and_halve_cells_already_as_narrow() {
        use crate::frame::{frame, FrameKind};
        use crate::tunnels::Site;
        // A hole 1 wide along z through a 10-long block: gaps measured along x only, walls
        // as close along y, far apart along z.
        let block = common::cuboid([0.0; 3], [10.0, 10.0, 10.0]);
        let fr = frame(&block, FrameKind::Axis).unwrap();
        let grid = Grid::new(&fr, 8, 0.1);
        let site = Site {
            lo: DVec3::new(4.5, 4.5, 0.0),
            hi: DVec3::new(5.5, 5.5, 10.0),
            axes: [true, false, false],
        };
        let hole = LocatedTunnel {
            bounds: [[4.5, 4.5, 0.0], [5.5, 5.5, 10.0]],
            width: 1.0,
            count: 1,
            site,
        };
        let wanted = 0.9 / (2.0 + 4.0 * 0.05);
        let slabs = slabs_across(std::slice::from_ref(&hole), &grid, 1e-3, 0.05);
        assert_eq!(slabs.iter().map(|s| s.axis).collect::<Vec<_>>(), [0, 1]);
        assert!(slabs
            .iter()
            .all(|s| s.cell == wanted && s.lo < 4.5 && s.hi > 5.5));
        // On the refined grid the cells there are as narrow: the next round halves them, down
        // to the finest allowed.
        let fine = grid.refined(&slabs, 1e-3);
        let again = slabs_across(std::slice::from_ref(&hole), &fine, 1e-3, 0.05);
        assert!(again.iter().all(|s| s.cell < 0.51 * wanted), "{again:?}");
        let floor = slabs_across(std::slice::from_ref(&hole), &fine, 0.4, 0.05);
        assert!(floor.iter().all(|s| s.cell == 0.4), "{floor:?}");
    }

    fn applies(mesh: &TriMesh, opts: &CageOptions) -> bool {
        offset_start_applies(opts, &facts(mesh))
    }

    #[test]
    fn the_offset_start_is_tried_only_where_the_fine_start_holds_the_mesh() {
        let torus = common::torus(2.0, 0.7, 72, 36);
        assert_eq!(torus.positions.len(), 2592);
        let at = |t: usize| CageOptions::default().with_target_vertices(t);
        assert!(applies(&torus, &at(250)));
        assert!(applies(&torus, &at(300)));
        // Fewer than 1.5 mesh vertices per target vertex: no room for the collapses.
        assert!(applies(&torus, &at(1700)));
        assert!(!applies(&torus, &at(1800)));
        // More vertices than the fine start for 20 vertices (resolution 26, about 2,000).
        assert!(!applies(&torus, &at(20)));
        // A resolution asked for, or the plain voxel cage, keep the voxel route.
        assert!(!applies(&torus, &at(300).with_resolution(96)));
        assert!(!applies(&torus, &at(300).with_homeomorphic(false)));
        assert!(!applies(&torus, &CageOptions::default()));
        // More vertices than the capped voxel start (3 * 96^2 = 27,648).
        let dense = common::torus(2.0, 0.7, 200, 150);
        assert!(!applies(&dense, &at(1000)));
        // An open mesh.
        let mut open = torus.clone();
        open.triangles.pop();
        assert!(!applies(&open, &at(300)));
    }

    #[test]
    fn targets_whose_fine_start_is_capped_push_the_offset_out_less_far() {
        // 276 is the largest target whose fine start is not capped.
        assert_eq!((fine_resolution(276), fine_resolution(277)), (96, 97));
        assert_eq!(offset_plan(276).distances, OFFSET_UNCAPPED.distances);
        assert_eq!(offset_plan(277).distances, OFFSET_CAPPED.distances);
        assert_eq!(offset_plan(1000).margin, OFFSET_MARGIN);
        assert_eq!(offset_plan(250).margin, DEFAULT_MARGIN);
        assert!(OFFSET_CAPPED.distances[0] < OFFSET_UNCAPPED.distances[0]);
    }
}
